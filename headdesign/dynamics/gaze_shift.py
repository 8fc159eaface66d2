"""Human-like gaze shifts as design motions: the optimal binocular gaze of seed 002 mapped onto a
head's tilt and two pans (the ``optimal_gaze`` profile kind).

The fixation points are in metres in the head's base frame (x forward, y left, z up, as the
URDF). They go into the paper's units and frame (:mod:`headdesign.optimal_gaze.lbin`): lengths
in the design's camera baseline (the distance between the two cameras' optical frames at the
neutral posture), origin at the left camera, x' up, y' from the left camera to the right, z'
forward. The minimum-energy shift is solved in the regular plane chart ``(β, γL, γR)`` — the
paper's chart is singular for a gaze level with the eyes, where a head's targets usually are —
and that chart is an ideal gimbal's inverse kinematics: a common tilt about the line between
the cameras turns both gaze lines' plane (β), and each pan turns its camera within it (γ). A
real head's optical centres are not on its axes (the low-CoG assembly hangs them 72.6 mm below
the tilt axis, by forward kinematics; the ideal gimbal's tilt then misses a target raised by β by
r·(1 − cos β) at 1 m, 2.5 cm at 49°, nothing for a level one), so the motion is the optimal *fixation-point* trajectory (where the gaze lines
meet, at the optimal timing), each sample aimed at exactly through the model's kinematics
(:func:`aim_joints`, from the ideal gimbal's angles). The joints' signs are read from the model.

Duration: the human main sequence of saccades, ``D = 2.2 ms/deg · A + 21 ms`` with A the larger
of the two cameras' optical-axis rotations (Carpenter, *Movements of the Eyes*, 2nd ed., Pion 1988: the linear
fit of saccade duration to amplitude), unless the profile gives ``duration_s``. The unit
interval of the paper is scaled to it; the shape of the motion (and of its torques) is the
optimal one, its torques on the head are the multibody model's.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.interpolate import CubicSpline, PPoly

from ..errors import StudyError
from .trajectory import Trajectory

JOINTS = ("tilt", "left_pan", "right_pan")
MAIN_SEQUENCE_S_PER_DEG = 2.2e-3
MAIN_SEQUENCE_INTERCEPT_S = 0.021
"""Carpenter (1988): saccade duration ≈ 2.2 ms per degree of amplitude + 21 ms."""


def main_sequence_duration_s(amplitude_rad: float) -> float:
    return MAIN_SEQUENCE_S_PER_DEG * math.degrees(amplitude_rad) + MAIN_SEQUENCE_INTERCEPT_S


def head_frame(head):
    """(left camera origin, baseline m, rotation whose rows are the paper's x', y', z' in the
    base frame) at the neutral posture; StudyError when the model has no camera frames."""
    import pinocchio as pin

    ids = {}
    for s in ("left", "right"):
        f = head.model.getFrameId(f"{s}_camera_optical")
        if f >= head.model.nframes:
            raise StudyError(None, "profile.kind", f"an optimal_gaze profile needs the frames left_camera_optical and "
                                                   f"right_camera_optical; {head.name} has no {s}_camera_optical")
        ids[s] = f
    missing = [j for j in JOINTS if j not in head.joint_names]
    if missing:
        raise StudyError(None, "profile.kind", f"an optimal_gaze profile drives the joints {', '.join(JOINTS)}; "
                                               f"{head.name} lacks {', '.join(missing)}")
    data = head.model.createData()
    pin.framesForwardKinematics(head.model, data, head.neutral())
    L, R = (data.oMf[ids[s]].translation.copy() for s in ("left", "right"))
    b = float(np.linalg.norm(R - L))
    y = (R - L) / b
    x = np.array([0.0, 0.0, 1.0]) - y * y[2]
    x /= np.linalg.norm(x)
    return L, b, np.vstack((x, y, np.cross(x, y)))


def joint_signs(head) -> dict:
    """+1 or −1 per joint: whether a positive angle raises the gaze (tilt) or turns it left
    (pans), from the model's own kinematics."""
    import pinocchio as pin

    data = head.model.createData()
    out = {}
    for j, frame, want in (("tilt", "left_camera_optical", np.array([0.0, 0.0, 1.0])),
                           ("left_pan", "left_camera_optical", np.array([0.0, 1.0, 0.0])),
                           ("right_pan", "right_camera_optical", np.array([0.0, 1.0, 0.0]))):
        q = head.neutral().copy()
        q[head.q_index(j)] += 1e-3
        pin.framesForwardKinematics(head.model, data, q)
        axis = data.oMf[head.model.getFrameId(frame)].rotation[:, 2]  # the optical axis
        out[j] = 1.0 if axis @ want > 0 else -1.0
    return out


def _optical_axes(head, joints) -> list:
    """Both cameras' optical axes (base frame) at (tilt, left_pan, right_pan)."""
    import pinocchio as pin

    q = head.neutral().copy()
    q[[head.q_index(j) for j in JOINTS]] = joints
    data = head.model.createData()
    pin.framesForwardKinematics(head.model, data, q)
    return [data.oMf[head.model.getFrameId(f"{s}_camera_optical")].rotation[:, 2].copy() for s in ("left", "right")]


def aim_joints(head, points, guess) -> np.ndarray:
    """(tilt, left_pan, right_pan) (n, 3) that put both cameras' optical axes through each point
    (n, 3) of the base frame, by least squares through Pinocchio's forward kinematics (the
    angular miss of each axis, in its camera's x and y), from ``guess`` (n, 3)."""
    import pinocchio as pin
    from scipy.optimize import least_squares

    data = head.model.createData()
    idx = [head.q_index(j) for j in JOINTS]
    frames = [head.model.getFrameId(f"{s}_camera_optical") for s in ("left", "right")]
    q = head.neutral().copy()

    def miss(x, P):
        q[idx] = x
        pin.framesForwardKinematics(head.model, data, q)
        out = []
        for f in frames:
            M = data.oMf[f]
            r = (P - M.translation) @ M.rotation  # the point in the camera frame
            out.extend((r[0] / r[2], r[1] / r[2]))
        return out

    out = np.empty_like(guess)
    x = guess[0]
    for k, P in enumerate(points):
        sol = least_squares(miss, guess[k] if k == 0 else x, args=(P,), xtol=1e-14, ftol=1e-14, gtol=1e-14)
        if max(abs(v) for v in sol.fun) > 1e-6:
            raise StudyError(None, "profile.to_m", f"the cameras cannot both aim at {P.round(4).tolist()} (miss "
                                                   f"{max(abs(v) for v in sol.fun):.1e} rad): the head's kinematics do not allow it")
        x = out[k] = sol.x
    return out


def build_optimal_gaze(from_m, to_m, head, duration_s: float | None = None, hold_rad=None, samples: int = 201,
                       name: str = "optimal_gaze") -> Trajectory:
    """The optimal gaze shift from fixating ``from_m`` to fixating ``to_m`` (see the module
    docstring) as a trajectory of the head's joints; other joints held at ``hold_rad``."""
    from ..optimal_gaze.lbin import PlaneChart
    from ..optimal_gaze.shift import solve_shift
    from ..optimal_gaze.study import AXIS_REASON, MIN_AXIS_DISTANCE

    L, b, Rp = head_frame(head)
    pts = []
    for key, P in (("from_m", from_m), ("to_m", to_m)):
        p = Rp @ (np.asarray(P, float) - L) / b
        if p[2] <= 0.05:
            raise StudyError(None, f"profile.{key}", f"a fixation point ahead of the cameras, got {list(P)}")
        near = math.hypot(p[0], p[2])
        if near < MIN_AXIS_DISTANCE:
            raise StudyError(None, f"profile.{key}", f"{list(P)} is {near * b:.3g} m ({near:.3g} eye separations) from the line "
                                                     f"through the cameras; at least {MIN_AXIS_DISTANCE:g} separations "
                                                     f"({MIN_AXIS_DISTANCE * b:.3g} m): {AXIS_REASON}")
        pts.append(p)
    chart = PlaneChart()
    try:
        shift = solve_shift(pts[0], pts[1], chart=chart)
    except ValueError as e:
        raise StudyError(None, "profile.to_m", str(e)) from None
    u = np.linspace(0.0, 1.0, samples)
    psi = shift.state(u)[0]
    sign = joint_signs(head)
    # the ideal gimbal's angles (β raises the gaze plane; γ turns a gaze towards the right
    # camera, y'), then each sample solved exactly through the model's kinematics
    guess = np.column_stack((sign["tilt"] * psi[0], -sign["left_pan"] * psi[1], -sign["right_pan"] * psi[2]))
    fixation = np.array([L + b * Rp.T @ chart.point(x) for x in psi.T])
    solved = aim_joints(head, fixation, guess)
    # the amplitude: the larger of the two cameras' optical-axis rotations, end to end
    axes = [_optical_axes(head, solved[k]) for k in (0, -1)]
    amplitude = max(math.acos(max(-1.0, min(1.0, float(a @ b)))) for a, b in zip(*axes))
    T = duration_s if duration_s is not None else main_sequence_duration_s(amplitude)
    hold = hold_rad or {}
    columns = {j: solved[:, k] for k, j in enumerate(JOINTS)}
    q = np.column_stack([columns[j] if j in columns else np.full(samples, hold.get(j, 0.0)) for j in head.joint_names])
    spline = CubicSpline(u * T, q, axis=0, bc_type="clamped")  # at rest at both ends
    return Trajectory(tuple(head.joint_names), PPoly(spline.c, spline.x), name)
