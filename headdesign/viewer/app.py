"""The web viewer: a design served by viser on 127.0.0.1.

The head is its URDF's own visual geometry, drawn by viser's ``ViserUrdf`` from yourdfpy's load
of it (the meshes a CAD export ships included) and posed by yourdfpy's forward kinematics. Beside
it, from the Pinocchio model of the same URDF: each camera's frustum at its optical frame
(``<side>_camera_optical``: z forward, x right, y down, as viser draws frusta; vertical field of
view and aspect from the intrinsics), the tilt load's centre of mass and the tilt axis; from the
collision model (coal), the smallest clearance at the pose, its nearest points joined. The GUI
has a slider per joint (degrees), and a motion list: the motion selected is played back (or
scrubbed with its time slider) with its joint torques read out, in N·m; between motions the
torques shown are the holding torques (gravity) at the sliders' pose.
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pinocchio as pin

from ..collision import collision_model_for_design
from ..design.scene3d import loaded_urdf
from ..dynamics import build_head_model, compute_load_com, compute_load_properties
from ..errors import InputError
from ..gaze.camera import Intrinsics
from .motions import Motion

HOST = "127.0.0.1"
FRUSTUM_RGB = (20, 170, 60)
COM_RGB = (220, 30, 30)
AXIS_RGB = (230, 140, 0)
CLEARANCE_RGB = (200, 0, 200)
FRAME_S = 1 / 30
"""Playback: one pose every 1/30 s of wall time, the motion in real time."""


class PortInUse(InputError):
    """The port asked for is taken (viser would move to the next one: refused instead)."""


class HeadViewer:
    """A design served as an interactive 3-D view.

    Args:
        design: A Design or UrdfDesign.
        motions: What the motion list offers (:mod:`~.motions`).
        port: The TCP port on 127.0.0.1; 0: any free one (read :attr:`url`).
        intrinsics: The cameras' (frusta); default Sec. 6.1's 640 x 480, f = 532 px.
        notes: Lines shown under the motion list (e.g. the motions this head cannot make).
    """

    def __init__(self, design, motions=(), *, port: int = 8080, intrinsics: Intrinsics | None = None, notes=()):
        import viser
        from viser.extras import ViserUrdf

        self.design = design
        self.head = build_head_model(design)
        self.motions: dict[str, Motion] = {m.name: m for m in motions}
        urdf, urdf_name = loaded_urdf(design)
        role_of = {u: r for r, u in urdf_name.items()}
        # the browser's configuration, in yourdfpy's order: each joint's role's index in q, or
        # None for a joint the design does not map (held at 0, as the model locks it)
        self._cfg_index = [self.head.q_index(role_of[n]) if n in role_of else None for n in urdf.actuated_joint_names]
        self._bounds = urdf.scene.bounds  # every joint at 0
        self._centre, self._size = self._bounds.mean(axis=0), float(np.max(self._bounds[1] - self._bounds[0]))
        self._lock = threading.RLock()
        self._data = self.head.model.createData()
        self._cm = collision_model_for_design(design)
        self._play_thread: threading.Thread | None = None
        self._playing = threading.Event()
        self._driver = None  # the thread setting the sliders from a motion (their callbacks then ignored)

        with _quiet():  # viser prints its own banner; the command prints one line
            server = viser.ViserServer(host=HOST, port=port, label=f"headdesign · {design.name}", verbose=False)
        if port and server.get_port() != port:
            with _quiet():
                server.stop()
            raise PortInUse(None, "--port", f"{HOST}:{port} is in use; give another port (or --port 0 for any free one)")
        self.server = server
        try:
            self._build_scene(ViserUrdf(server, urdf, root_node_name="/head"), intrinsics or Intrinsics())
            self._build_gui(notes)
            self._on_joint_slider(None)
        except BaseException:
            with _quiet():
                server.stop()
            raise

    # ------------------------------------------------------------------ public
    @property
    def port(self) -> int:
        return self.server.get_port()

    @property
    def url(self) -> str:
        return f"http://{HOST}:{self.port}"

    def show(self, q_rad: dict, torque_Nm: dict | None = None, source: str = "") -> None:
        """Pose the head at ``q_rad`` ({joint: rad}, the others at 0) and read out
        ``torque_Nm`` (default: the holding torque there)."""
        with self._lock:
            q = self.head.neutral()
            for j, v in q_rad.items():
                q[self.head.q_index(j)] = v
            self.q = q
            cfg = [0.0 if i is None else q[i] for i in self._cfg_index]
            self._viser_urdf.update_cfg(np.array(cfg))
            model, data = self.head.model, self._data
            pin.framesForwardKinematics(model, data, q)
            for side, (fid, frustum) in self._frusta.items():
                M = data.oMf[fid]
                frustum.position = M.translation.copy()
                frustum.wxyz = _wxyz(M.rotation)
            if torque_Nm is None:
                tau = pin.computeGeneralizedGravity(model, data, q)
                torque_Nm = {j: float(tau[self.head.v_index(j)]) for j in self.head.joint_names}
                source = "holding torque (gravity) at this pose"
            self.torque_Nm = dict(torque_Nm)
            for j, h in self._torque_fields.items():
                h.value = round(torque_Nm[j], 6)
            self._source_md.content = f"*{source}*"
            self._update_load(q)
            self._update_clearance()

    def play(self, name: str) -> None:
        """Play the motion ``name`` from its start, in real time, in the background."""
        self.stop_playback()
        self._motion_dd.value = name
        self._time.value = 0.0
        self._playing.set()
        self._play_button.label = "Stop"
        self._play_thread = threading.Thread(target=self._play_loop, daemon=True, name="headdesign-playback")
        self._play_thread.start()

    def stop_playback(self) -> None:
        self._playing.clear()
        t = self._play_thread
        if t is not None and t is not threading.current_thread():
            t.join()
        self._play_thread = None
        self._play_button.label = "Play"

    @property
    def playing(self) -> bool:
        return self._playing.is_set()

    def close(self) -> None:
        """Stop the playback and the server (the port is free again)."""
        self.stop_playback()
        with _quiet():
            self.server.stop()

    # ------------------------------------------------------------------ scene
    def _build_scene(self, viser_urdf, K: Intrinsics) -> None:
        sc = self.server.scene
        sc.set_up_direction("+z")
        c, s = self._centre, self._size
        sc.add_grid("/ground", width=2.5 * s, height=2.5 * s, plane="xy", cell_size=0.02, section_size=0.1,
                    position=(c[0], c[1], float(self._bounds[0, 2])))
        self._viser_urdf = viser_urdf
        fov = 2 * math.atan(K.height_px / 2 / K.fy_px)
        self._frusta = {}
        for side in ("left", "right"):
            fid = self.head.model.getFrameId(f"{side}_camera_optical")
            if fid < self.head.model.nframes:
                h = sc.add_camera_frustum(f"/cameras/{side}", fov=fov, aspect=K.width_px / K.height_px, scale=0.2 * s,
                                          color=FRUSTUM_RGB, thickness=0.004 * s)
                self._frusta[side] = (fid, h)
        self._tilt = "tilt" in self.head.joint_names
        if self._tilt:
            self._com = sc.add_icosphere("/tilt_load_com", radius=0.025 * s, color=COM_RGB)
            self._axis = sc.add_line_segments("/tilt_axis", np.zeros((1, 2, 3)), AXIS_RGB, thickness=0.006 * s)
            self._com_label = sc.add_label("/tilt_load_com/label", "tilt load's CoM", position=(0.0, 0.0, 0.04 * s))
        self._clearance = sc.add_line_segments("/clearance", np.zeros((1, 2, 3)), CLEARANCE_RGB, thickness=0.006 * s)
        # The initial view: from the front-left, above, at the head's centre.
        ahead = self._ahead()
        side = np.cross(np.array([0.0, 0.0, 1.0]), ahead)
        eye = c + 2.0 * s * _unit(1.0 * ahead + 0.45 * side + 0.45 * np.array([0.0, 0.0, 1.0]))
        self.server.initial_camera.position = tuple(eye)
        self.server.initial_camera.look_at = tuple(c)
        self.server.initial_camera.up = (0.0, 0.0, 1.0)

    def _ahead(self) -> np.ndarray:
        """The mean viewing direction at the neutral pose (+x without cameras)."""
        data = self.head.model.createData()
        pin.framesForwardKinematics(self.head.model, data, self.head.neutral())
        zs = [data.oMf[fid].rotation[:, 2] for fid, _ in self._frusta.values()]
        a = np.mean(zs, axis=0) if zs else np.array([1.0, 0.0, 0.0])
        a[2] = 0.0
        return _unit(a) if np.linalg.norm(a) > 1e-9 else np.array([1.0, 0.0, 0.0])

    def _update_load(self, q) -> None:
        if not self._tilt:
            self._load_md.content = "no tilt joint: no tilt load"
            return
        lp = compute_load_properties(self.head, "tilt", q)
        com = compute_load_com(self.head, "tilt", q)
        self.com_m, self.D_m = com, lp.D_m
        self._com.position = com
        p, u = self.head.joint_axis_world("tilt", q)
        half = 0.6 * self._size
        self._axis.points = np.array([[p - half * u, p + half * u]])
        self._load_md.content = (f"**tilt load** {lp.mass_kg:.3f} kg, its CoM **D = {lp.D_m * 1e3:.2f} mm** from the tilt axis "
                                 f"({'above' if lp.com_height_m > 0 else 'below'} it by {abs(lp.com_height_m) * 1e3:.2f} mm)")

    def _update_clearance(self) -> None:
        """The smallest clearance at the pose (coal, over the collision model's checked pairs)."""
        cm = self._cm
        cq = cm.neutral()
        for j in cm.joint_names:
            cq[cm.q_index(j)] = float(self.q[self.head.q_index(j)]) if j in self.head.joint_names else 0.0
        d, pair, near = cm.closest(cq)
        self.clearance_m, self.clearance_pair = d, pair
        if near[0] is None:
            self._clearance.visible = False
            self._clearance_md.content = "no collision geometry: no clearance"
            return
        self._clearance.points = np.array([[near[0], near[1]]])
        self._clearance.visible = True
        what = "smallest clearance" if d > 0 else "**INTERFERENCE**"
        self._clearance_md.content = f"{what} **{abs(d) * 1e3:.2f} mm**: {pair[0]} – {pair[1]}"

    # ------------------------------------------------------------------ GUI
    def _build_gui(self, notes) -> None:
        gui = self.server.gui
        gui.add_markdown(f"**{self.design.name}** · lengths in mm, angles in degrees, torques in N·m")
        self._load_md = gui.add_markdown("")
        self._clearance_md = gui.add_markdown("")
        self._sliders = {}
        with gui.add_folder("Joints (deg)"):
            for j in self.head.joint_names:
                i = self.head.q_index(j)
                lo, hi = (math.degrees(float(x)) for x in (self.head.model.lowerPositionLimit[i], self.head.model.upperPositionLimit[i]))
                s = gui.add_slider(j, min=round(lo, 3), max=round(hi, 3), step=0.1, initial_value=min(max(0.0, round(lo, 3)), round(hi, 3)))
                s.on_update(self._on_joint_slider)
                self._sliders[j] = s
        with gui.add_folder("Torque (N·m)"):
            self._source_md = gui.add_markdown("")
            self._torque_fields = {j: gui.add_number(j, 0.0, step=1e-6, disabled=True) for j in self.head.joint_names}
        with gui.add_folder("Motion"):
            names = list(self.motions) or ["(none)"]
            self._motion_dd = gui.add_dropdown("motion", names, initial_value=names[0], disabled=not self.motions)
            self._play_button = gui.add_button("Play", disabled=not self.motions)
            first = self.motions.get(names[0])
            self._time = gui.add_slider("time (s)", min=0.0, max=round(first.duration_s, 3) if first else 1.0, step=0.001,
                                        initial_value=0.0, disabled=not self.motions)
            self._plot = None
            if first:
                self._plot = self._torque_plot(first)
            for line in notes:
                gui.add_markdown(f"*{line}*")
        self._motion_dd.on_update(self._on_motion_selected)
        self._play_button.on_click(lambda _: self.stop_playback() if self.playing else self.play(self._motion_dd.value))
        self._time.on_update(self._on_time)

    def _torque_plot(self, motion: Motion):
        t, curves = motion.torque_curves()
        series = ({"label": "t (s)"},) + tuple({"label": f"{j} (N·m)", "stroke": c, "width": 2}
                                               for j, c in zip(curves, ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#8c564b")))
        return self.server.gui.add_uplot(data=(t, *curves.values()), series=series, title="joint torque (N·m) against time (s)",
                                         scales={"x": {"time": False}}, aspect=1.6)

    def _on_joint_slider(self, _event) -> None:
        if self._driver == threading.get_ident():
            return
        self.stop_playback()
        self.show({j: math.radians(s.value) for j, s in self._sliders.items()})

    def _on_motion_selected(self, _event) -> None:
        self.stop_playback()
        m = self.motions.get(self._motion_dd.value)
        if m is None:
            return
        self._time.max = round(m.duration_s, 3)
        if self._plot is not None:
            t, curves = m.torque_curves()
            self._plot.data = (t, *curves.values())
        self._time.value = 0.0
        self._on_time(None)

    def _on_time(self, _event) -> None:
        m = self.motions.get(self._motion_dd.value)
        if m is None:
            return
        t = float(self._time.value)
        q, tau = m.state(t)
        with self._lock:
            self._driver = threading.get_ident()
            try:
                for j, s in self._sliders.items():
                    s.value = round(math.degrees(q[j]), 1)
            finally:
                self._driver = None
            self.show(q, tau, f"{m.name}, t = {t:.3f} s (RNEA at this instant)")

    def _play_loop(self) -> None:
        m = self.motions[self._motion_dd.value]
        start = time.monotonic()
        while self._playing.is_set():
            t = time.monotonic() - start
            if t >= m.duration_s:
                self._time.value = round(m.duration_s, 3)
                break
            self._time.value = round(t, 3)
            time.sleep(FRAME_S)
        self._playing.clear()
        self._play_button.label = "Play"


def _quiet():
    """stdout set aside (viser's banner and its "server stopped", printed by rich)."""
    import contextlib
    import io

    return contextlib.redirect_stdout(io.StringIO())


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def _wxyz(R) -> np.ndarray:
    qt = pin.Quaternion(np.asarray(R))
    return np.array([qt.w, qt.x, qt.y, qt.z])
