"""Self-collision and clearance of a design along a motion set, nominal and over the Monte Carlo
placements of its parts: the ``no_self_collision`` and ``min_clearance`` requirements, a sweep's
``min_clearance_mm`` column, and each joint's usable range (where the first contact happens).

The distances are the collision stage's (:mod:`headdesign.collision`: Pinocchio's geometry model,
coal's signed distances, the pairs worth checking). A motion is sampled so that no joint moves
more than 0.1° between two samples, and each variant's minimum is refined between the samples
around it. A Monte Carlo sample moves each part on its link by its drawn ``assembly_offset_m``
(the same draw the torque requirements use); a part's mass and CoM do not move its shape.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from .._frozen import freeze_fields
from ..design import UrdfDesign
from ..collision import clearance_of_variants, collision_model_for_design, collision_scene, path_configurations, usable_range


@dataclass(frozen=True)
class MotionSetClearance:
    """The clearance of variants of one design over a motion set.

    Attributes:
        min_distance_m: (S,) each variant's smallest signed distance over every motion, m.
        pair: (S,) its pair of parts (collision object names).
        motion: (S,) the motion where it occurs.
        time_s: (S,) when in that motion (at the sample nearest the minimum), s.
        per_motion: ``{motion: (min distance m, pair, time s)}`` of variant 0.
    """

    min_distance_m: np.ndarray
    pair: tuple
    motion: tuple
    time_s: np.ndarray
    per_motion: dict

    def __post_init__(self):
        freeze_fields(self)


def part_of_object(name: str, part_names) -> int:
    """The index of the part a collision object belongs to: the URDF names a part's boxes
    ``<part>`` or ``<part>_<k>`` (:mod:`headdesign.design.urdf`)."""
    names = list(part_names)
    if name in names:
        return names.index(name)
    m = re.fullmatch(r"(.+)_(\d+)", name)
    if m and m.group(1) in names:
        return names.index(m.group(1))
    raise KeyError(f"collision object {name!r} is not a part of the design ({', '.join(names)})")


def object_offsets(cm, basis, assembly_offset_m: np.ndarray, by_link: bool = False) -> np.ndarray:
    """(S, G, 3) translation of each collision object in its joint's frame from the parts'
    placement offsets on their links (S, P, 3), as :mod:`headdesign.dynamics.inertial_basis`
    applies them to the inertias (rotated by the link's placement in its joint). ``by_link``:
    the parts are links (a URDF design's), each object moves with the link it is on; an object
    on a link without mass (no part) stays where the URDF puts it."""
    ao = np.asarray(assembly_offset_m, dtype=float)
    out = np.zeros((ao.shape[0], len(cm.geom_model.geometryObjects), 3))
    for g, obj in enumerate(cm.geom_model.geometryObjects):
        if by_link:
            link = cm.model.frames[obj.parentFrame].name
            if link not in basis.names:
                continue
            p = list(basis.names).index(link)
        else:
            p = part_of_object(obj.name, basis.names)
        out[:, g] = ao[:, p] @ basis.link_rotation[p].T
    return out


def motion_set_clearance(design, motions, offsets_m: np.ndarray | None = None, cm=None) -> MotionSetClearance:
    """Each variant's clearance over the motions (:class:`~headdesign.checks.motions.Motion`);
    ``offsets_m`` (S, G, 3) from :func:`object_offsets`, default the nominal alone."""
    cm = cm or collision_model_for_design(design)
    G = len(cm.geom_model.geometryObjects)
    offsets = np.zeros((1, G, 3)) if offsets_m is None else offsets_m
    S = offsets.shape[0]
    best = np.full(S, np.inf)
    pair = [("", "")] * S
    where = [""] * S
    when = np.zeros(S)
    per_motion = {}
    for m in motions:
        Q = path_configurations(cm, m.trajectory)
        v = clearance_of_variants(cm, Q, offsets)
        t = np.linspace(0.0, m.trajectory.duration_s, len(Q))
        per_motion[m.name] = (float(v.min_distance_m[0]), cm.pairs[v.pair[0]] if v.pair[0] >= 0 else ("", ""), float(t[v.sample[0]]))
        better = v.min_distance_m < best
        for s in np.flatnonzero(better):
            best[s] = v.min_distance_m[s]
            pair[s] = cm.pairs[v.pair[s]]
            where[s] = m.name
            when[s] = t[v.sample[s]]
    return MotionSetClearance(best, tuple(pair), tuple(where), when, per_motion)


def usable_ranges(design, cm=None) -> dict:
    """Each joint alone from the neutral posture toward its limits: where the first contact
    happens (or the limit). ``{joint: UsableRange.to_dict()}``."""
    cm = cm or collision_model_for_design(design)
    out = {}
    for j in cm.joint_names:
        lim = design.joints[j]
        out[j] = usable_range(cm, j, lim.lower_rad, lim.upper_rad).to_dict()
    return out


def clearance_summary(design, motions, basis=None, assembly_offset_m=None, samples: int = 0) -> tuple[dict, MotionSetClearance]:
    """The envelope's clearance of a design: the nominal and the first ``samples`` Monte Carlo
    placements (rows 1.. of ``assembly_offset_m``) along the motions, and the usable ranges.
    Returns the report's dict and the :class:`MotionSetClearance` (variant 0 the nominal)."""
    cm = collision_model_for_design(design)
    offsets = None
    if samples and assembly_offset_m is not None:
        rows = np.asarray(assembly_offset_m)[: 1 + samples]
        offsets = object_offsets(cm, basis, rows, by_link=isinstance(design, UrdfDesign))
    msc = motion_set_clearance(design, motions, offsets, cm)
    summary = {
        "pairs_checked": len(cm.pairs),
        "pairs_excluded": {why: sum(1 for *_, w in cm.excluded if w == why) for why in sorted({w for *_, w in cm.excluded})},
        "nominal_min_m": float(msc.min_distance_m[0]), "nominal_pair": list(msc.pair[0]), "nominal_motion": msc.motion[0],
        "nominal_time_s": float(msc.time_s[0]),
        "per_motion": {k: {"min_m": d, "pair": list(p), "time_s": t} for k, (d, p, t) in msc.per_motion.items()},
        "monte_carlo_samples": int(len(msc.min_distance_m) - 1),
        "worst_m": float(np.min(msc.min_distance_m)), "worst_pair": list(msc.pair[int(np.argmin(msc.min_distance_m))]),
        "usable_ranges": usable_ranges(design, cm),
    }
    if not math.isfinite(summary["nominal_min_m"]):
        summary["nominal_min_m"] = None
    return summary, msc


def worst_clearance_model(design, motions, clearance: MotionSetClearance, basis=None, assembly_offset_m=None, cm=None):
    """(trimesh Scene, caption) of the variant whose clearance is the smallest over the motions:
    its parts at its placements (row ``s`` of ``assembly_offset_m``, the variant's), at the
    instant of the motion where it is smallest, its pair's nearest points drawn
    (:func:`headdesign.collision.collision_scene`)."""
    import pinocchio as pin

    cm = cm or collision_model_for_design(design)
    s = int(np.argmin(clearance.min_distance_m))
    motion = next(m for m in motions if m.name == clearance.motion[s])
    t = float(clearance.time_s[s])
    q = cm.neutral()
    for k, j in enumerate(motion.trajectory.joint_names):
        q[cm.q_index(j)] = motion.trajectory.q(t)[0, k]
    offsets = np.zeros((len(cm.geom_model.geometryObjects), 3))
    if s and assembly_offset_m is not None:
        offsets = object_offsets(cm, basis, np.asarray(assembly_offset_m)[s:s + 1], by_link=isinstance(design, UrdfDesign))[0]
    k = cm.pairs.index(tuple(clearance.pair[s]))
    cm.place(q, offsets)
    r = pin.computeDistance(cm.geom_model, cm.geom_data, k)
    nearest = (np.array(r.getNearestPoint1()), np.array(r.getNearestPoint2()))
    scene = collision_scene(cm, q, offsets, nearest)
    what = "nominal design" if s == 0 else f"Monte Carlo sample {s}"
    caption = (f"{design.name}: smallest clearance {r.min_distance * 1e3:.2f} mm ({what}), {clearance.pair[s][0]} – "
               f"{clearance.pair[s][1]}, motion {motion.name} at t = {t:.3f} s")
    return scene, caption, float(r.min_distance)
