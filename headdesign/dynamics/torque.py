"""Torque studies with Pinocchio: RNEA along a trajectory, peak, RMS, work and readouts.

No dynamics are written by hand here: joint torques are ``pin.rnea``; the load each studied
joint carries is :mod:`headdesign.dynamics.load_properties`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from ..errors import StudyError
from .load_properties import LoadProperties, compute_load_properties
from .model import RobotModel
from .trajectory import Trajectory


@dataclass
class TorqueResult:
    """Joint torques along a trajectory, with summary figures per joint.

    Attributes:
        name: The design or robot.
        trajectory: The motion.
        t_s, q_rad, v_rad_s, a_rad_s2, tau_Nm: Samples (K) and (K x n) arrays.
        peak_Nm, rms_Nm, energy_J: Per joint: max |tau|, RMS over the run, and the mechanical
            work the actuator does, integral of tau * qdot dt (J; negative when it brakes).
        readouts: ``{joint: {angle_deg: torque_Nm}}``, the torque at the instant the joint
            first passes each angle.
        load: Load properties of the studied joint(s) at the start posture.
    """

    name: str
    trajectory: Trajectory
    t_s: np.ndarray
    q_rad: np.ndarray
    v_rad_s: np.ndarray
    a_rad_s2: np.ndarray
    tau_Nm: np.ndarray
    peak_Nm: dict[str, float]
    rms_Nm: dict[str, float]
    energy_J: dict[str, float]
    readouts: dict[str, dict[str, float]] = field(default_factory=dict)
    load: dict[str, LoadProperties] = field(default_factory=dict)
    title: str = ""
    source: str = ""

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self.trajectory.joint_names

    def torque(self, joint: str) -> np.ndarray:
        return self.tau_Nm[:, self.trajectory.column(joint)]

    def angle(self, joint: str) -> np.ndarray:
        return self.q_rad[:, self.trajectory.column(joint)]

    def to_dict(self) -> dict:
        out = {
            "schema_version": 1,
            "units": "SI (s, rad, N·m, J, kg, m)",
            "name": self.name,
            "title": self.title,
            "source": self.source,
            "trajectory": self.trajectory.name,
            "duration_s": self.trajectory.duration_s,
            "joints": {
                j: {
                    "peak_Nm": self.peak_Nm[j],
                    "rms_Nm": self.rms_Nm[j],
                    "energy_J": self.energy_J[j],
                    **({"torque_at_deg": self.readouts[j]} if j in self.readouts else {}),
                    **({"load": self.load[j].to_dict()} if j in self.load else {}),
                }
                for j in self.joint_names
            },
        }
        return out

    def plot(self, joint: str, ax=None, against: str = "angle", scale: float = 1.0, unit: str = "N·m", **kw):
        """Torque of ``joint`` against its angle (deg) or time (s). Returns the figure."""
        import matplotlib.pyplot as plt

        if ax is None:
            fig, ax = plt.subplots(figsize=(6, 4))
        else:
            fig = ax.figure
        x = np.degrees(self.angle(joint)) if against == "angle" else self.t_s
        ax.plot(x, self.torque(joint) * scale, label=kw.pop("label", self.name), **kw)
        ax.set_xlabel(f"{joint} angle (deg)" if against == "angle" else "time (s)")
        ax.set_ylabel(f"{joint} torque ({unit})")
        ax.grid(True, alpha=0.3)
        return fig


    def plot_all(self, axes=None):
        """The driven joints' angles (top) and every joint's torque (bottom) against time.
        Returns the figure."""
        import matplotlib.pyplot as plt

        if axes is None:
            fig, axes = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True, gridspec_kw={"height_ratios": [1, 2]})
        fig = axes[0].figure
        moving = [j for j in self.joint_names if np.ptp(self.angle(j)) > 1e-9]
        for j in moving:
            axes[0].plot(self.t_s, np.degrees(self.angle(j)), label=j)
        axes[0].set_ylabel("angle (deg)")
        if moving:  # a held posture moves nothing: no angle to label
            axes[0].legend(fontsize=8)
        axes[0].grid(True, alpha=0.3)
        axes[0].set_title(self.title or self.name, fontsize=10)
        for j in self.joint_names:
            axes[1].plot(self.t_s, self.torque(j), label=j)
        axes[1].set_xlabel("time (s)")
        axes[1].set_ylabel("joint torque (N·m)")
        axes[1].grid(True, alpha=0.3)
        axes[1].legend(fontsize=8)
        fig.tight_layout()
        return fig


def check_within_limits(head: RobotModel, traj: Trajectory, file=None) -> None:
    """Raise :class:`StudyError` if the trajectory leaves a joint's position range."""
    perm = head.trajectory_columns(traj)
    t = traj.sample_times(1e-3)
    q = traj.q(t)[:, perm]
    lo, hi = head.model.lowerPositionLimit, head.model.upperPositionLimit
    for i in range(1, head.model.njoints):
        idx = head.model.joints[i].idx_q
        name = head.model.names[i]
        qmin, qmax = q[:, idx].min(), q[:, idx].max()
        if qmin < lo[idx] - 1e-9 or qmax > hi[idx] + 1e-9:
            raise StudyError(file, "profile", f"joint {name!r} moves over [{math.degrees(qmin):.1f}, {math.degrees(qmax):.1f}] deg, "
                                              f"outside its range [{math.degrees(lo[idx]):.1f}, {math.degrees(hi[idx]):.1f}] deg")


def compute_torques(head: RobotModel, q, v, a) -> np.ndarray:
    """RNEA at each row of (q, v, a) given in the trajectory's joint order == model order."""
    model, data = head.model, head.data
    q, v, a = (np.atleast_2d(x) for x in (q, v, a))
    out = np.empty_like(v)
    for k in range(q.shape[0]):
        out[k] = pin.rnea(model, data, q[k], v[k], a[k])
    return out


def compute_readouts(head: RobotModel, traj: Trajectory, joint: str, angles_deg) -> dict[str, float]:
    """Torque of ``joint`` at the first instant it passes each angle (exact state, no
    interpolation of torques).

    Raises:
        StudyError: for an angle the run never reaches."""
    perm = head.trajectory_columns(traj)
    k = traj.column(joint)
    out = {}
    for ang in angles_deg:
        t = traj.time_at_angle(joint, math.radians(ang))
        if t is None:
            raise StudyError(None, "readout", f"joint {joint!r} never reaches {ang:g} deg in this run")
        tau = compute_torques(head, traj.q(t)[:, perm], traj.v(t)[:, perm], traj.a(t)[:, perm])[0]
        out[_deg_key(ang)] = float(tau[list(perm).index(k)])
    return out


def _deg_key(ang: float) -> str:
    return f"{ang:g}"


def compute_torque_study(head: RobotModel, traj: Trajectory, readout_joint: str | None = None, readout_deg=(),
                         dt_s: float = 1e-3, name: str | None = None, load_joints=(), solids_for=None) -> TorqueResult:
    """RNEA along ``traj``; peak, RMS and work per joint; readouts; load properties.

    Args:
        head: The model; its free joints must be the trajectory's joints.
        traj: The motion.
        readout_joint: Joint whose torque is read at ``readout_deg`` (deg).
        dt_s: Sampling step for the stored curves and the peak.
        load_joints: Joints whose load properties are reported (at the start posture).
        solids_for: Optional callable ``(joint, q) -> solids`` for an exact upper/lower split.
    """
    perm = head.trajectory_columns(traj)
    inv = np.argsort(perm)
    t = traj.peak_times(dt_s)
    q, v, a = traj.q(t), traj.v(t), traj.a(t)
    tau = compute_torques(head, q[:, perm], v[:, perm], a[:, perm])[:, inv]

    # RMS and work: Gauss-Legendre on each polynomial piece (the integrands are smooth there).
    tn, wn = traj.quadrature(dt_s)
    qq, vv, aa = traj.q(tn), traj.v(tn), traj.a(tn)
    tt = compute_torques(head, qq[:, perm], vv[:, perm], aa[:, perm])[:, inv]
    sq = wn @ tt**2
    work = wn @ (tt * vv)
    T = traj.duration_s
    names = traj.joint_names
    peak = {j: float(np.max(np.abs(tau[:, i]))) for i, j in enumerate(names)}
    rms = {j: float(math.sqrt(sq[i] / T)) for i, j in enumerate(names)}
    energy = {j: float(work[i]) for i, j in enumerate(names)}
    readouts = {readout_joint: compute_readouts(head, traj, readout_joint, readout_deg)} if readout_joint else {}
    q0 = traj.q(traj.breakpoints_s[0])[0, perm]
    load = {}
    for j in load_joints:
        solids = solids_for(j, q0) if solids_for else None
        load[j] = compute_load_properties(head, j, q0, solids)
    return TorqueResult(name or head.name, traj, t, q, v, a, tau, peak, rms, energy, readouts, load)
