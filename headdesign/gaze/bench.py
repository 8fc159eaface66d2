"""The bench in emulation: a gaze study's two cameras as built (its ``[errors]``) on emulated
servos, rendered at the angles the servos really stand at when each frame is taken.

The emulator (:mod:`headdesign.servo.emulator`) moves each servo by the firmware loop; its shaft
angle is the servo's truth, which the bus reports through the encoder. The joint then stands at
``direction · shaft angle`` plus the servo's zero error (the study's ``servo_zero_deg``, which the
encoder does not see: :meth:`headdesign.gaze.rig.Rig.physical`), and each camera is where its
pose error puts it on that joint. What the cameras see is the calibration bench of Sec. 4, one
scene at a time (:meth:`VirtualBench.show`): the checkerboard held where each camera looks at its
initial position (:func:`headdesign.gaze.calibrate._in_view`), or the rings
``calibration_distance_m`` in front of the head.
"""

from __future__ import annotations

import zlib

import numpy as np

from ..design import JOINTS
from . import calibrate as C
from . import scene as S
from .rig import Rig

SIDES = ("left", "right")


class VirtualBench:
    """Two virtual cameras on a head of emulated servos.

    Args:
        study: A :class:`~headdesign.gaze.study.GazeStudy` (its design, cameras, errors, board).
        servos: ``{joint: EmulatedServo}`` of the design's joints.
        head: The design's :class:`~headdesign.dynamics.model.RobotModel`.
        directions: ``{joint: +1 or -1}``, each servo's drive direction (the design's).
        seed: The rendering noise's generator seed.
    """

    def __init__(self, study, servos: dict, head, directions: dict, calibration_distance_m: float, seed: int = 0):
        self.study = study
        self.servos = dict(servos)
        self.directions = {j: int(directions.get(j, 1)) for j in JOINTS}
        self.truth = Rig(head, study.intrinsics, study.rig_errors)
        self._seed = int(seed)
        board = C.Board(square_m=study.board_square_m, distance_m=study.board_distance_m)
        rings = C.ring_planes(self.truth, calibration_distance_m)
        self.scenes = {"board": {side: [board.plane(C._in_view(self.truth, side, board.distance_m))] for side in SIDES},
                       "rings": {side: rings for side in SIDES}}
        """What the bench can show, as in Sec. 4: the checkerboard held in front of each camera
        (4.1, the cameras' poses), the rings on their posts (4.2, the servos' zeros)."""
        self.showing = "board"
        self._eye = None
        self._last = {}

    RANDOM_SCENES = 100
    """How many random scenes the bench can put up (``show/scene/0`` ... ``show/scene/99``)."""

    def scene(self, k: int) -> dict:
        """The bench's random scene ``k`` (:func:`~headdesign.gaze.study.random_scene`, seeded by
        ``k``): one natural image on a plane 0.8-3 m ahead, ``{side: planes}``."""
        from .study import eye_point, random_scene

        name = f"scene/{int(k)}"
        if name not in self.scenes:
            if self._eye is None:
                self._eye = eye_point(Rig(self.truth.head, self.truth.intrinsics))
            planes = random_scene(np.random.default_rng(1000 + int(k)), self._eye, self.study.depth_m, int(k))
            self.scenes[name] = {side: planes for side in SIDES}
        return self.scenes[name]

    def reported_q(self) -> np.ndarray:
        """(tilt, left_pan, right_pan), rad: the joint angles the servos' shafts stand at, as the
        encoders see them before any ``position_offset`` (a servo the design does not have stays
        at 0)."""
        q = np.zeros(len(JOINTS))
        for k, j in enumerate(JOINTS):
            s = self.servos.get(j)
            if s is not None:
                s.advance()
                with s.lock:
                    q[k] = self.directions[j] * s._theta
        return q

    def true_q(self) -> np.ndarray:
        """The physical joint angles: the reported ones plus the servos' hidden zero errors."""
        return self.truth.physical(self.reported_q())

    def place_at_initial(self) -> None:
        """Put the head at its ideal initial position by hand (Sec. 4.1's "other means": the
        joints at 0, the cameras square to the base), each servo left holding there."""
        zeros = self.truth.physical(np.zeros(len(JOINTS)))  # where the joints stand when the shafts read 0
        for k, j in enumerate(JOINTS):
            s = self.servos.get(j)
            if s is not None:
                s.place(-self.directions[j] * zeros[k])

    def adjust(self, estimates: dict) -> None:
        """Turn and move the pose modules by what a calibration estimated (``{side:
        CameraError}``), in the modules' steps: what the person at the bench does with the
        adjustment ``headdesign calibrate`` prints."""
        self.truth = self.truth.adjusted(estimates)
        self._last.clear()

    def optical_axes(self) -> dict:
        """``{side: unit vector}``: each camera's optical axis in the base frame, now."""
        q = self.true_q()
        return {side: self.truth.camera_pose(side, q)[0][:, 2] for side in SIDES}

    def forward(self) -> dict:
        """``{side: unit vector}``: the optical axes of the design's cameras at the ideal initial position."""
        model = Rig(self.truth.head, self.truth.intrinsics)
        return {side: model.camera_pose(side, np.zeros(len(JOINTS)))[0][:, 2] for side in SIDES}

    def show(self, scene: str) -> None:
        """Put up ``board`` or ``rings`` (what a person at the bench does between Sec. 4.1 and 4.2)."""
        if scene.startswith("scene/") and scene[6:].isdigit() and int(scene[6:]) < self.RANDOM_SCENES:
            self.scene(int(scene[6:]))
        if scene not in self.scenes:
            raise ValueError(f"the bench shows {' or '.join(self.scenes)}, not {scene!r}")
        self.showing = scene

    def render(self, side: str) -> np.ndarray:
        """The ``side`` camera's frame now, RGB ``uint8``: the bench seen from where the head
        stands. Its sensor noise is drawn from the view itself (the bench's seed, the scene, the
        shafts' true angles, the side): the same view gives the same frame, however many frames
        the streams took while the head moved (a count that changes with the host's load, and
        with it every later draw of a shared generator). While nothing changes the last frame is
        given again, and the emulator spends no CPU on a bench at rest."""
        q = self.true_q()
        key = (self.showing, q.tobytes())
        last = self._last.get(side)
        if last is not None and last[0] == key:
            return last[1]
        view = zlib.crc32(repr((self.showing, side)).encode() + q.tobytes())
        kw = self.study.render_kw(np.random.default_rng([self._seed, view]))
        img = S.render(self.scenes[self.showing][side], self.truth.intrinsics, *self.truth.world_to_camera(side, q), **kw)
        self._last[side] = (key, img)
        return img

    def cameras(self) -> dict:
        """``{side: callable}`` for :class:`~headdesign.gaze.stream.FrameStream`."""
        return {side: (lambda side=side: self.render(side)) for side in SIDES}

    def controls(self) -> dict:
        """``{path: callable}`` for :class:`~headdesign.gaze.stream.FrameStream`: ``show/board`` and
        ``show/rings`` put up the scene (``show/scene/K`` a random one), ``place/initial`` puts the
        head at its ideal initial position, ``adjust/<side>?rotation_deg=..&offset_mm=..`` turns a
        pose module (a GET on the stream's server, from any process)."""
        out = {f"show/{name}": (lambda name=name: self.show(name)) for name in ("board", "rings")}
        out |= {f"show/scene/{k}": (lambda k=k: self.show(f"scene/{k}")) for k in range(self.RANDOM_SCENES)}
        out["place/initial"] = self.place_at_initial
        for side in SIDES:
            out[f"adjust/{side}"] = lambda side=side, **kw: self.adjust_by(side, **kw)
        return out

    def adjust_by(self, side: str, rotation_deg: str, offset_mm: str) -> None:
        """The ``adjust/<side>`` control: turn and move that camera's pose module by what the
        calibration estimated (``rotation_deg=rx,ry,rz&offset_mm=x,y,z``, the estimate: the module
        undoes it, :meth:`adjust`)."""
        from .rig import CameraError

        rot, off = (np.array([float(v) for v in text.split(",")]) for text in (rotation_deg, offset_mm))
        if rot.shape != (3,) or off.shape != (3,) or not (np.all(np.isfinite(rot)) and np.all(np.isfinite(off))):
            raise ValueError("rotation_deg and offset_mm: three finite numbers each")
        self.adjust({side: CameraError(tuple(np.radians(rot)), tuple(off * 1e-3))})
