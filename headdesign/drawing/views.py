"""Orthographic views of a design: front, side and top at its initial position, and the side at
each end of the tilt's range, with what a reviewer checks first marked on them.

Conventions (the base frame: x forward, y left, z up; third-angle projection):

- front: seen from ahead (from +x): y to the right, z up;
- side: seen from the head's right (from −y): x (forward) to the right, z up;
- top: seen from above: y to the right, forward (+x) down the page, toward the front view.

Every link's visual geometry is projected triangle by triangle and painted far to near, each
face shaded by how squarely it faces the viewer (matplotlib only: no OpenGL context, so CI and
any laptop draw it). Marked: the joint axes (a line, or a circled dot where an axis points at
the viewer), the tilt load's centre of mass (Pinocchio's subtree CoM) and its distance D to the
tilt axis, each camera's optical frame and viewing direction, the smallest clearance between the
parts that may collide (coal's nearest points) and the pan offset and tilt-shaft height as
dimensions (the tilt shaft above the inner face of the transmission frame's bottom bar, as the
design file and the paper give it). Lengths are drawn in mm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from ..collision import collision_model_for_design
from ..design.scene3d import assembled_scene
from ..dynamics import build_head_model, compute_load_com, compute_load_properties

VIEWS = {
    # name: (right, up, toward the viewer), unit vectors of the base frame
    "front": (np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0])),
    "side": (np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0]), np.array([0.0, -1.0, 0.0])),
    "top": (np.array([0.0, 1.0, 0.0]), np.array([-1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])),
}
MM = 1e3
COLOURS = ("#9aa7b8", "#c9b28f", "#8fb3a0", "#b59ab8", "#c0c0c0", "#a8b88f")


@dataclass
class Posture:
    """What one posture's views show (base frame, SI)."""

    q: dict
    com_m: np.ndarray
    clearance_m: float
    clearance_pair: tuple
    nearest_m: tuple
    axes: dict
    """{joint: (point, direction)} of each joint axis."""
    optical: dict = field(default_factory=dict)
    """{side: (origin, viewing direction)}"""


@dataclass
class Drawing:
    """A design's drawing and the numbers on it (SI).

    Attributes:
        figure: The matplotlib figure.
        D_m: The tilt load's CoM distance to the tilt axis at the initial position.
        com_m: That CoM, base frame.
        tilt_axis: (point, direction) of the tilt axis at the initial position.
        pan_offset_m: Half the distance between the pan axes.
        tilt_height_m: Height of the tilt axis above the inner face of the transmission frame's
            bottom bar (the design's ``layout.tilt_axis_height_m``), read off the geometry;
            above the base frame's origin for a design without that link.
        postures: {"initial", "tilt at min", "tilt at max"}: :class:`Posture`.
    """

    figure: object
    D_m: float
    com_m: np.ndarray
    tilt_axis: tuple
    pan_offset_m: float
    tilt_height_m: float
    postures: dict


def _posture(head, cm, q_rad: dict) -> Posture:
    q = _q_of(head, q_rad)
    data = head.model.createData()
    com = compute_load_com(head, "tilt", q) if "tilt" in head.joint_names else np.array(pin.centerOfMass(head.model, data, q))
    pin.framesForwardKinematics(head.model, data, q)
    optical = {}
    for s in ("left", "right"):
        f = head.model.getFrameId(f"{s}_camera_optical")
        if f < head.model.nframes:
            M = data.oMf[f]
            optical[s] = (M.translation.copy(), M.rotation[:, 2].copy())
    axes = {j: head.joint_axis_world(j, q) for j in head.joint_names}
    cq = cm.neutral()
    for j, v in q_rad.items():
        if j in cm.joint_names:
            cq[cm.q_index(j)] = v
    d, pair, near = cm.closest(cq)
    return Posture(q_rad, com, d, pair, near, axes, optical)


def draw_design(design) -> Drawing:
    """The drawing of ``design`` (a Design or a UrdfDesign with a tilt role)."""
    import matplotlib.pyplot as plt

    head = build_head_model(design)
    cm = collision_model_for_design(design)
    tilt = "tilt" in head.joint_names
    lo = hi = 0.0
    if tilt:
        i = head.q_index("tilt")
        lo, hi = float(head.model.lowerPositionLimit[i]), float(head.model.upperPositionLimit[i])
    states = {"initial": {}}
    if tilt:
        states["tilt at min"] = {"tilt": lo}
        states["tilt at max"] = {"tilt": hi}
    postures = {name: _posture(head, cm, q) for name, q in states.items()}
    axes_of = postures["initial"].axes
    D = compute_load_properties(head, "tilt").D_m if tilt else math.nan
    pans = [axes_of[j][0] for j in ("left_pan", "right_pan") if j in axes_of]
    pan_offset = abs(pans[0][1] - pans[1][1]) / 2 if len(pans) == 2 else math.nan
    scenes = {name: assembled_scene(design, q) for name, q in states.items()}
    # The tilt shaft's height as the design gives it: above the inner face of the transmission
    # frame's bottom bar (the paper's 180 mm): the frame's lowest drawn point plus the bar's
    # thickness; without that link, above the base frame.
    frame_bottom = _lowest(scenes["initial"], "transmission_frame")
    if frame_bottom and hasattr(design, "catalogue"):
        frame_bottom += design.catalogue.transmission_frame.bar_thickness_m
    tilt_height = float(axes_of["tilt"][0][2]) - frame_bottom if tilt else math.nan

    fig, axs = plt.subplots(2, 3, figsize=(15, 10.5))
    panels = [("front", "initial"), ("side", "initial"), ("top", "initial")]
    if tilt:
        panels += [("side", "tilt at min"), ("side", "tilt at max")]
    for ax, (view, state) in zip(axs.flat, panels):
        _draw_panel(ax, view, scenes[state], postures[state], D if state == "initial" else None, pan_offset if (view == "front" and state == "initial") else None,
                    (frame_bottom, tilt_height) if (view == "side" and state == "initial") else None)
        q_txt = ", ".join(f"{j} {math.degrees(v):+.0f}°" for j, v in states[state].items()) or "every joint at 0°"
        ax.set_title(f"{view} ({state}: {q_txt})", fontsize=10)
    text_ax = axs.flat[len(panels)] if len(panels) < 6 else None
    for ax in axs.flat[len(panels) + 1:]:
        ax.axis("off")
    if text_ax is not None:
        text_ax.axis("off")
        lines = [f"{design.name}", ""]
        if tilt:
            lines.append(f"tilt load's CoM to the tilt axis: D = {D * MM:.2f} mm")
        if not math.isnan(pan_offset):
            lines.append(f"pan axes {pan_offset * MM:.1f} mm each side of the centre")
        if tilt:
            lines.append(f"tilt shaft {tilt_height * MM:.1f} mm above the "
                         + ("transmission frame's inner bottom" if frame_bottom else "base frame"))
        for name, p in postures.items():
            if math.isfinite(p.clearance_m):
                what = "clearance" if p.clearance_m > 0 else "INTERFERENCE"
                lines.append(f"smallest {what}, {name}: {p.clearance_m * MM:.1f} mm")
                lines.append(f"    {p.clearance_pair[0]} – {p.clearance_pair[1]}")
        lines += ["", "dash-dot: joint axes (⊙ toward the viewer)", "●: tilt load's centre of mass",
                  "arrows: optical axes (viewing direction)", "red: smallest clearance", "lengths in mm"]
        text_ax.text(0.0, 1.0, "\n".join(lines), va="top", ha="left", fontsize=9, family="monospace", transform=text_ax.transAxes)
    fig.suptitle(f"{design.name}: orthographic views (third-angle), from its URDF's own geometry", fontsize=12)
    fig.tight_layout()
    return Drawing(fig, D, postures["initial"].com_m, axes_of.get("tilt"), pan_offset, tilt_height, postures)


def _lowest(scene, link: str) -> float:
    """The lowest z of a link's drawn geometry (0 when the scene has no such link)."""
    if link not in scene.graph.nodes_geometry:
        return 0.0
    T, geom = scene.graph[link]
    m = scene.geometry[geom].copy()
    m.apply_transform(T)
    return float(m.bounds[0, 2])


def _q_of(head, q_rad: dict) -> np.ndarray:
    q = head.neutral()
    for j, v in q_rad.items():
        q[head.q_index(j)] = v
    return q


def _draw_panel(ax, view, scene, posture: Posture, D, pan_offset, tilt_height) -> None:
    from matplotlib.collections import PolyCollection
    from matplotlib.colors import to_rgb

    right, up, toward = VIEWS[view]
    polys, depth, colours = [], [], []
    for k, node in enumerate(scene.graph.nodes_geometry):
        T, geom = scene.graph[node]
        mesh = scene.geometry[geom].copy()
        mesh.apply_transform(T)
        V = mesh.vertices[mesh.faces]  # (F, 3, 3)
        n = mesh.face_normals
        shade = 0.45 + 0.55 * np.abs(n @ toward)
        base = np.array(to_rgb(COLOURS[k % len(COLOURS)]))
        polys.append(np.stack([V @ right, V @ up], axis=-1) * MM)
        depth.append((V @ toward).mean(axis=1))
        colours.append(np.clip(shade[:, None] * base, 0, 1))
    P, Z, C = np.concatenate(polys), np.concatenate(depth), np.concatenate(colours)
    order = np.argsort(Z, kind="stable")  # far first
    ax.add_collection(PolyCollection(P[order], facecolors=C[order], edgecolors=C[order] * 0.8, linewidths=0.3))
    lo, hi = P.reshape(-1, 2).min(axis=0), P.reshape(-1, 2).max(axis=0)
    pad = 0.08 * (hi - lo).max()
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_aspect("equal")
    ax.grid(True, alpha=0.2)
    ax.set_xlabel({"front": "y (mm)", "side": "x, forward (mm)", "top": "y (mm)"}[view])
    ax.set_ylabel({"front": "z (mm)", "side": "z (mm)", "top": "−x, backward (mm)"}[view])

    def proj(p):
        return np.array([p @ right, p @ up]) * MM

    span = (hi - lo).max()
    joint_axes = posture.axes
    for j, (p, a) in joint_axes.items():
        if abs(a @ toward) > 0.99:
            c = proj(p)
            ax.plot(*c, marker="o", ms=9, mfc="none", mec="k", mew=1.0, zorder=5)
            ax.plot(*c, marker=".", ms=4, color="k", zorder=5)
        else:
            d = np.array([a @ right, a @ up])
            d /= np.linalg.norm(d)
            c = proj(p)
            seg = np.array([c - d * span, c + d * span])
            ax.plot(seg[:, 0], seg[:, 1], ls="-.", lw=0.8, color="k", zorder=4)
        ax.annotate(j, proj(p), xytext=(4, 4), textcoords="offset points", fontsize=7, zorder=6)
    com = proj(posture.com_m)
    ax.plot(*com, marker="o", ms=7, color="tab:red", mec="k", zorder=7)
    if D is not None and "tilt" in joint_axes:
        p, a = joint_axes["tilt"]
        foot = p + a * ((posture.com_m - p) @ a)  # the axis point nearest the CoM
        f = proj(foot)
        ax.plot([f[0], com[0]], [f[1], com[1]], color="tab:red", lw=1.2, zorder=7)
        ax.annotate(f"D = {D * MM:.2f} mm", com, xytext=(8, -12), textcoords="offset points", color="tab:red", fontsize=8, zorder=8)
    for s, (o, z) in posture.optical.items():
        a, b = proj(o), proj(o + 0.06 * z)
        ax.annotate("", b, a, arrowprops=dict(arrowstyle="->", color="tab:blue", lw=1.2), zorder=8)
    if posture.nearest_m[0] is not None and math.isfinite(posture.clearance_m):
        a, b = proj(posture.nearest_m[0]), proj(posture.nearest_m[1])
        ax.plot([a[0], b[0]], [a[1], b[1]], color="red", lw=2.0, zorder=9)
        ax.plot([a[0], b[0]], [a[1], b[1]], "o", color="red", ms=3, zorder=9)
        ax.annotate(f"{posture.clearance_m * MM:.1f} mm" + (" (interference)" if posture.clearance_m <= 0 else ""), a, xytext=(6, 6), textcoords="offset points", color="red", fontsize=8, zorder=9)
    if pan_offset is not None and not math.isnan(pan_offset):
        y0 = lo[1] - pad * 0.5
        for sgn in (-1, 1):
            x1 = sgn * pan_offset * MM
            ax.annotate("", (x1, y0), (0.0, y0), arrowprops=dict(arrowstyle="<->", lw=0.8), zorder=6)
            ax.text(x1 / 2, y0, f"{pan_offset * MM:.1f}", ha="center", va="bottom", fontsize=7)
    if tilt_height is not None and not math.isnan(tilt_height[1]):
        z0, h = tilt_height[0] * MM, tilt_height[1] * MM
        x0 = lo[0] - pad * 0.5
        ax.annotate("", (x0, z0 + h), (x0, z0), arrowprops=dict(arrowstyle="<->", lw=0.8), zorder=6)
        ax.plot([x0, 0.0], [z0, z0], lw=0.5, color="k", ls=":", zorder=6)
        ax.text(x0, z0 + h / 2, f"{h:.1f}", ha="left", va="center", rotation=90, fontsize=7)
