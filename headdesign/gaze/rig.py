"""The virtual binocular rig: the design's cameras placed by Pinocchio forward kinematics, with
the assembly errors a real head has.

Each camera sits at its URDF frame ``left_camera_optical`` / ``right_camera_optical`` (z forward,
x right, y down). A camera mounted upside down (the BBCPD's right camera, which hangs from the
top bar) delivers its images rotated by 180 deg, as its driver would: every pixel coordinate
here is of the upright image, in the *upright* camera frame (the optical frame turned by pi
about z when the frame's y points up at the initial position).

Errors (:class:`RigErrors`), as Sec. 4 of the paper finds them on a real head:

- per camera a rotation and an offset of the optical centre relative to its frame:
  ``T_camera = T_frame · (R_err, o_err)``, ``R_err = Rz(rz)·Ry(ry)·Rx(rx)`` about the upright
  camera frame's own axes (the Z-Y-X order of Eq. 6), ``o_err`` in that frame (x right, y down,
  z forward), m. The pose modules' adjustment (:meth:`Rig.adjusted`) turns the camera about its
  optical centre and moves it, in the module's steps (0.01 deg, 0.01 mm: Sec. 6.1);
- per servo a zero offset: the joint stands at ``q = q_commanded + zero`` (rad);
- the servos' static error: the joint reaches where the servo simulation with the shipped gains
  leaves it (:class:`ServoDrive`), not the command.

The *ideal initial position* is the joint state q = 0 (the frames square to the base). The
paper calibrates the camera poses there (Sec. 4.1), before the servo zeros (Sec. 4.2): a camera's
yaw on its pose module and its pan servo's zero are one and the same rotation (about the pan
axis) unless the head is first put at its initial position by other means — the paper's order
and ours.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from .camera import Intrinsics

SIDES = ("left", "right")
JOINTS = ("tilt", "left_pan", "right_pan")
ADJUST_ROTATION_STEP_RAD = math.radians(0.01)
ADJUST_OFFSET_STEP_M = 1e-5
"""The pose adjustment module's resolution (Sec. 6.1: 0.01 deg and 0.01 mm)."""


def rot_zyx(angles_rad) -> np.ndarray:
    """``Rz(rz)·Ry(ry)·Rx(rx)`` of ``(rx, ry, rz)``."""
    rx, ry, rz = (float(a) for a in angles_rad)
    cx, sx, cy, sy, cz, sz = math.cos(rx), math.sin(rx), math.cos(ry), math.sin(ry), math.cos(rz), math.sin(rz)
    Rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    Ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    Rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def zyx_angles(R: np.ndarray) -> np.ndarray:
    """``(rx, ry, rz)`` with ``R = Rz(rz)·Ry(ry)·Rx(rx)``, |ry| < 90 deg (Eq. 6: unique for the
    small errors of an assembly)."""
    R = np.asarray(R, dtype=float)
    ry = -math.asin(max(-1.0, min(1.0, R[2, 0])))
    return np.array([math.atan2(R[2, 1], R[2, 2]), ry, math.atan2(R[1, 0], R[0, 0])])


@dataclass(frozen=True)
class CameraError:
    """A camera's pose error relative to its frame: ZYX rotation (rad) and offset (m), both in
    the upright camera frame."""

    rotation_rad: tuple[float, float, float] = (0.0, 0.0, 0.0)
    offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def R(self) -> np.ndarray:
        return rot_zyx(self.rotation_rad)

    @property
    def o(self) -> np.ndarray:
        return np.asarray(self.offset_m, dtype=float)


@dataclass(frozen=True)
class RigErrors:
    """Everything about a built head that differs from its design (see the module docstring)."""

    left: CameraError = field(default_factory=CameraError)
    right: CameraError = field(default_factory=CameraError)
    servo_zero_rad: dict = field(default_factory=lambda: {j: 0.0 for j in JOINTS})

    def camera(self, side: str) -> CameraError:
        return self.left if side == "left" else self.right

    @staticmethod
    def from_units(errors: dict) -> "RigErrors":
        """From a study file's ``[errors]`` (degrees and millimetres)."""
        cams = {s: CameraError(tuple(math.radians(a) for a in errors.get(f"{s}_camera_rotation_deg", (0, 0, 0))),
                               tuple(x * 1e-3 for x in errors.get(f"{s}_camera_offset_mm", (0, 0, 0)))) for s in SIDES}
        zero = {j: math.radians(errors.get("servo_zero_deg", {}).get(j, 0.0)) for j in JOINTS}
        return RigErrors(cams["left"], cams["right"], zero)


class Rig:
    """Two cameras on the design's kinematic chain, with errors; poses and projections.

    Args:
        head: The design's :class:`~headdesign.dynamics.model.RobotModel` (joints tilt,
            left_pan, right_pan).
        intrinsics: Both cameras' (the paper's by default).
        errors: What the built head gets wrong.
    """

    def __init__(self, head, intrinsics: Intrinsics | None = None, errors: RigErrors | None = None):
        import pinocchio as pin

        self.head = head
        self.intrinsics = intrinsics or Intrinsics()
        self.errors = errors or RigErrors()
        missing = [j for j in JOINTS if j not in head.joint_names]
        if missing:
            raise ValueError(f"the rig needs the joints {', '.join(JOINTS)}; {head.name} lacks {', '.join(missing)}")
        self._q_index = [head.q_index(j) for j in JOINTS]
        self._frame = {s: head.model.getFrameId(f"{s}_camera_optical") for s in SIDES}
        for s, f in self._frame.items():
            if f >= head.model.nframes:
                raise ValueError(f"{head.name} has no frame {s}_camera_optical")
        self._data = head.model.createData()
        pin.framesForwardKinematics(head.model, self._data, head.neutral())
        flip = np.diag([-1.0, -1.0, 1.0])  # Rz(pi)
        self._upright = {s: (flip if self._data.oMf[f].rotation[2, 1] > 0 else np.eye(3)) for s, f in self._frame.items()}

    @property
    def joint_signs(self) -> np.ndarray:
        """(tilt, left_pan, right_pan): +1 where a positive angle raises the gaze (tilt) or turns
        the camera left (pans), −1 where the design's drive turns it the other way — read from
        the model's kinematics (:func:`headdesign.dynamics.gaze_shift.joint_signs`, what the
        optimal-gaze motions use), never assumed."""
        if "_signs" not in self.__dict__:
            from ..dynamics.gaze_shift import joint_signs

            signs = joint_signs(self.head)
            self._signs = np.array([signs[j] for j in JOINTS])
        return self._signs.copy()

    def upside_down(self, side: str) -> bool:
        """The camera is mounted upside down (its image is delivered rotated by 180 deg)."""
        return bool(self._upright[side][0, 0] < 0)

    def with_errors(self, errors: RigErrors) -> "Rig":
        r = Rig.__new__(Rig)
        r.__dict__.update(self.__dict__)
        r.errors = errors
        return r

    def _q(self, joints) -> np.ndarray:
        q = self.head.neutral().copy()
        for i, v in zip(self._q_index, np.asarray(joints, dtype=float)):
            q[i] = v
        return q

    def frame_pose(self, side: str, joints) -> tuple[np.ndarray, np.ndarray]:
        """The upright camera frame the design intends, (R, p) in the base frame, at physical
        joint angles ``joints`` = (tilt, left_pan, right_pan), rad."""
        import pinocchio as pin

        pin.framesForwardKinematics(self.head.model, self._data, self._q(joints))
        M = self._data.oMf[self._frame[side]]
        return M.rotation @ self._upright[side], M.translation.copy()

    def camera_pose(self, side: str, joints) -> tuple[np.ndarray, np.ndarray]:
        """The camera as built: (R, p) of its upright camera frame in the base frame."""
        R, p = self.frame_pose(side, joints)
        e = self.errors.camera(side)
        return R @ e.R, p + R @ e.o

    def world_to_camera(self, side: str, joints) -> tuple[np.ndarray, np.ndarray]:
        """(R_cw, t_cw): x_cam = R_cw · x_world + t_cw."""
        R, p = self.camera_pose(side, joints)
        return R.T, -R.T @ p

    def project(self, side: str, joints, points_world) -> np.ndarray:
        """Pixels (N, 2) of world points (N, 3); NaN for points behind the camera."""
        R, t = self.world_to_camera(side, joints)
        P = np.atleast_2d(np.asarray(points_world, float)) @ R.T + t
        px = self.intrinsics.project(np.where(P[:, 2:3] > 1e-9, P, np.nan))
        return px

    def physical(self, commanded) -> np.ndarray:
        """Where the joints stand for a command, before the servos' static error: + zeros."""
        return np.asarray(commanded, float) + np.array([self.errors.servo_zero_rad.get(j, 0.0) for j in JOINTS])

    def adjusted(self, estimates: dict, rotation: bool = True, offset: bool = True) -> "Rig":
        """The rig after the pose modules are turned and moved by the negated estimates
        (``{side: CameraError}``), in the modules' steps: the camera turns about its optical
        centre, then moves."""
        cams = {}
        for s in SIDES:
            e, est = self.errors.camera(s), estimates.get(s)
            if est is None:
                cams[s] = e
                continue
            R, o = e.R, e.o
            if rotation:
                q_rot = np.round(np.asarray(est.rotation_rad) / ADJUST_ROTATION_STEP_RAD) * ADJUST_ROTATION_STEP_RAD
                R = rot_zyx(q_rot).T @ R  # the module sits between the frame and the camera
            if offset:
                o = o - np.round(np.asarray(est.offset_m) / ADJUST_OFFSET_STEP_M) * ADJUST_OFFSET_STEP_M
            cams[s] = CameraError(tuple(zyx_angles(R)), tuple(o))
        return self.with_errors(replace(self.errors, left=cams["left"], right=cams["right"]))

    def rezeroed(self, estimates_rad: dict) -> "Rig":
        """The rig after each servo's zero is reset by its estimated offset."""
        zero = {j: self.errors.servo_zero_rad.get(j, 0.0) - estimates_rad.get(j, 0.0) for j in JOINTS}
        return self.with_errors(replace(self.errors, servo_zero_rad=zero))
