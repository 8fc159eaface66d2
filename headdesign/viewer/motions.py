"""The motions the viewer plays back, each with its joint torques at any instant.

A :class:`Motion` is a trajectory on the head's joints (exact piecewise polynomials,
:mod:`headdesign.dynamics.trajectory`); its torques are Pinocchio's RNEA at the instant shown,
not an interpolation of stored samples. The defaults are the two motions the papers study:

- the Fig. 12 run of seed 000 (Sec. 6.1): the tilt servo from rest at 0, its speed ramped to
  pi/3 rad/s in 0.5 s, cruising to 90 deg (to the tilt's upper limit when that is lower);
- the Example 2 gaze shift of seed 002 (Sec. 6.2, Fig. 9): the minimum-energy shift from the
  fixation point C = (1, 2, 1) to D = (5.7, -0.5, 2.3) eye separations (the paper's frame: x up,
  y from the left eye to the right, z forward), placed on this head's own cameras.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..dynamics import RobotModel, Trajectory, build_ramp_cruise, check_within_limits, compute_torques
from ..dynamics.gaze_shift import build_optimal_gaze, head_frame
from ..errors import StudyError

FIG12_SPEED_RAD_S = math.pi / 3
FIG12_ACCEL_TIME_S = 0.5
FIG12_END_RAD = math.pi / 2
"""Seed 000, Sec. 6.1: 0 -> 90 deg, the speed ramped linearly to pi/3 rad/s in 0.5 s."""

EXAMPLE_2_C = (1.0, 2.0, 1.0)
EXAMPLE_2_D = (5.7, -0.5, 2.3)
"""Seed 002, Sec. 6.2, Example 2: the fixation points, in eye separations (x up, y left to right
eye, z forward)."""

PLOT_SAMPLES = 400


@dataclass
class Motion:
    """A trajectory on a head, with its torques at any instant.

    Attributes:
        name: What it is, for the viewer's list.
        trajectory: The joints' angles against time (rad, s).
        head: The model the torques are computed on.
    """

    name: str
    trajectory: Trajectory
    head: RobotModel
    _perm: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        self._perm = self.head.trajectory_columns(self.trajectory)

    @property
    def duration_s(self) -> float:
        return self.trajectory.duration_s

    def state(self, t_s: float) -> tuple[dict, dict]:
        """({joint: angle rad}, {joint: torque N·m}) at ``t_s`` (clipped to the motion)."""
        tr = self.trajectory
        t = min(max(float(t_s), 0.0), self.duration_s)
        q, v, a = tr.q(t), tr.v(t), tr.a(t)
        tau = compute_torques(self.head, q[:, self._perm], v[:, self._perm], a[:, self._perm])[0]
        names = self.head.joint_names
        return ({j: float(q[0, i]) for i, j in enumerate(tr.joint_names)},
                {names[k]: float(tau[k]) for k in range(len(names))})

    def torque_curves(self, samples: int = PLOT_SAMPLES) -> tuple[np.ndarray, dict]:
        """(t_s, {joint: torque N·m}) on ``samples`` instants, for the plot."""
        t = np.linspace(0.0, self.duration_s, samples)
        tr = self.trajectory
        tau = compute_torques(self.head, *(x[:, self._perm] for x in (tr.q(t), tr.v(t), tr.a(t))))
        return t, {j: tau[:, k] for k, j in enumerate(self.head.joint_names)}


def default_motions(head: RobotModel) -> tuple[list[Motion], list[str]]:
    """The papers' two motions on ``head``, and a line for each that this head cannot make."""
    out, skipped = [], []
    if "tilt" in head.joint_names:
        i = head.q_index("tilt")
        end = min(FIG12_END_RAD, float(head.model.upperPositionLimit[i]))
        try:
            traj = build_ramp_cruise("tilt", FIG12_SPEED_RAD_S, FIG12_ACCEL_TIME_S, end, 0.0, head.joint_names)
            check_within_limits(head, traj)
            out.append(Motion(f"Fig. 12 run: tilt 0 → {math.degrees(end):.0f}°, ramped to 60°/s in 0.5 s", traj, head))
        except StudyError as e:
            skipped.append(f"Fig. 12 run: {e.reason}")
    else:
        skipped.append("Fig. 12 run: the head has no tilt joint")
    try:
        L, b, Rp = head_frame(head)
        C, D = (L + b * Rp.T @ np.asarray(p) for p in (EXAMPLE_2_C, EXAMPLE_2_D))
        traj = build_optimal_gaze(C, D, head)
        check_within_limits(head, traj)
        out.append(Motion("seed 002 Example 2: optimal gaze shift C → D", traj, head))
    except StudyError as e:
        skipped.append(f"seed 002 Example 2: {e.reason}")
    return out, skipped


def study_motion(study, head: RobotModel) -> Motion:
    """A torque study's profile (``kind = "torque"``) played on ``head``; StudyError (naming the
    study's file) when its joints are not the head's or it leaves their ranges."""
    traj = study.profile.build(head.joint_names, head)
    try:
        check_within_limits(head, traj, study.path)
    except StudyError as e:
        raise StudyError(study.path, "profile", f"on {head.name}: {e.reason}") from None
    return Motion(f"{study.title} ({study.path.name})", traj, head)
