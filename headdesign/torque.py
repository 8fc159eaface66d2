"""Torque and inertia studies with Pinocchio: RNEA along a trajectory, CRBA, load properties.

No dynamics are written by hand here: joint torques are ``pin.rnea``, the inertia the tilt
servo moves is the CRBA mass-matrix entry, the load's mass and centre of mass are Pinocchio's
subtree quantities. The one thing Pinocchio cannot give is the paper's split of the load
into the parts above and below the tilt axis (Fig. 4: m_u, m_d, r_u, r_d), because it merges
fixed bodies; that split is computed from the design's solids (:func:`compute_axis_split`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from .inertia import Solid, split_by_plane
from .model import HeadModel
from .trajectory import Trajectory


@dataclass(frozen=True)
class LoadProperties:
    """The load a joint carries: every body beyond it, at a posture (Fig. 4, Eq. 1).

    Attributes:
        joint: The joint.
        mass_kg: m, the load's mass.
        D_m: Distance from the load's centre of mass to the joint axis, in m.
        com_height_m: Height of the centre of mass above the axis (negative: hanging below), m.
        J_kgm2: J, the load's inertia about the axis (CRBA diagonal), in kg·m^2.
        Jc_kgm2: J_c = J - m D^2, about the parallel axis through the centre of mass.
        m_up_kg, m_down_kg: Mass above / below the horizontal plane through the axis.
        r_up_m, r_down_m: Heights of the upper part's CoM above, and the lower part's below, the axis.
        split_exact: True when every solid could be cut exactly by that plane.
    """

    joint: str
    mass_kg: float
    D_m: float
    com_height_m: float
    J_kgm2: float
    Jc_kgm2: float
    m_up_kg: float | None = None
    m_down_kg: float | None = None
    r_up_m: float | None = None
    r_down_m: float | None = None
    split_exact: bool | None = None

    def to_dict(self) -> dict:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


def _subtree_joints(model: pin.Model, jid: int) -> list[int]:
    return [i for i in range(1, model.njoints) if i == jid or jid in _ancestors(model, i)]


def _ancestors(model, i):
    out = []
    while i > 0:
        i = model.parents[i]
        out.append(i)
    return out


def compute_load_properties(head: HeadModel, joint: str, q: np.ndarray | None = None, solids=None) -> LoadProperties:
    """Mass, CoM distance D, J and J_c of the load beyond ``joint`` at posture ``q``.

    Args:
        head: The model.
        joint: A revolute joint.
        q: Posture (default: neutral).
        solids: Solids of the load in the root frame at ``q`` for the upper/lower split
            (see :func:`headdesign.torque.design_load_solids`); without them the split is
            made body by body, each body whole on the side of its own CoM.
    """
    model, data = head.model, head.data
    q = head.neutral() if q is None else np.asarray(q, dtype=float)
    jid = head.joint_id(joint)
    pin.forwardKinematics(model, data, q)
    # The subtree's spatial inertia in the root frame, by pin.Inertia algebra.
    Y = pin.Inertia.Zero()
    for i in _subtree_joints(model, jid):
        Y = Y + data.oMi[i].act(model.inertias[i])
    m = float(Y.mass)
    com = np.array(Y.lever)
    point, axis = head.joint_axis_world(joint, q)
    rel = com - point
    perp = rel - axis * (rel @ axis)
    D = float(np.linalg.norm(perp))
    up = _up_perpendicular(head, axis)
    M = pin.crba(model, data, q)
    iv = head.v_index(joint)
    J = float(M[iv, iv])
    # J_c from the subtree's own rotational inertia about its CoM, independent of the CRBA
    # entry: Eq. 1 (J = J_c + m D^2) is then a check, not a definition.
    Jc = float(axis @ Y.inertia @ axis)
    props = dict(joint=joint, mass_kg=m, D_m=D, com_height_m=float(rel @ up), J_kgm2=J, Jc_kgm2=Jc)
    if solids is None:
        pin.forwardKinematics(model, data, q)
        solids = []
        for i in _subtree_joints(model, jid):
            Y = model.inertias[i]
            if Y.mass > 0:
                oM = data.oMi[i]
                solids.append(Solid(oM.act(Y.lever), np.zeros(3), float(Y.mass), np.eye(3), oM.rotation @ Y.inertia @ oM.rotation.T))
    props.update(compute_axis_split(solids, point, up))
    return LoadProperties(**props)


def _up_perpendicular(head: HeadModel, axis: np.ndarray) -> np.ndarray:
    g = head.gravity_m_s2
    up = -g / np.linalg.norm(g)
    up = up - axis * (up @ axis)
    n = np.linalg.norm(up)
    if n < 1e-9:  # a vertical axis: gravity does not act about it; use any perpendicular
        up = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
        n = np.linalg.norm(up)
    return up / n


def compute_axis_split(solids, point, up) -> dict:
    """Split solids by the horizontal plane through the axis (Fig. 4).

    Returns:
        ``m_up_kg, m_down_kg, r_up_m, r_down_m, split_exact``; r are the heights of each
        part's CoM above (upper) and below (lower) the axis, both >= 0.
    """
    point = np.asarray(point, dtype=float)
    offset = float(up @ point)
    above, below = split_by_plane(solids, up, offset)
    exact = all(s.lump_inertia is None for s in solids)

    def mass_height(parts):
        mass = sum(s.mass_kg for s in parts)
        if mass == 0:
            return 0.0, 0.0
        return float(mass), float(sum(s.mass_kg * (up @ s.center_m - offset) for s in parts) / mass)

    m_u, h_u = mass_height(above)
    m_d, h_d = mass_height(below)
    return dict(m_up_kg=m_u, m_down_kg=m_d, r_up_m=h_u, r_down_m=0.0 - h_d, split_exact=exact)


def design_load_solids(head: HeadModel, assembly, joint: str = "tilt", q: np.ndarray | None = None) -> list[Solid]:
    """The design's solids beyond ``joint``, in the root frame at posture ``q``."""
    model, data = head.model, head.data
    q = head.neutral() if q is None else q
    pin.forwardKinematics(model, data, q)
    jid = head.joint_id(joint)
    subtree = set(_subtree_joints(model, jid))
    out = []
    for link in sorted({p.link for p in assembly.parts}):
        if link == "base":
            continue
        fid = model.getFrameId(link)
        if model.frames[fid].parentJoint not in subtree:
            continue
        oMf = pin.updateFramePlacement(model, data, fid)
        out.extend(s.moved(oMf) for p in assembly.link_parts(link) for s in p.solids)
    return out


# --------------------------------------------------------------------------------------------
# Torques along a trajectory
# --------------------------------------------------------------------------------------------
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


def check_within_limits(head: HeadModel, traj: Trajectory, file=None) -> None:
    """Raise :class:`StudyError` if the trajectory leaves a joint's position range."""
    from .errors import StudyError

    perm = _order(head, traj)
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


def compute_torques(head: HeadModel, q, v, a) -> np.ndarray:
    """RNEA at each row of (q, v, a) given in the trajectory's joint order == model order."""
    model, data = head.model, head.data
    q, v, a = (np.atleast_2d(x) for x in (q, v, a))
    out = np.empty_like(v)
    for k in range(q.shape[0]):
        out[k] = pin.rnea(model, data, q[k], v[k], a[k])
    return out


def _order(head: HeadModel, traj: Trajectory) -> np.ndarray:
    """Column permutation from the trajectory's joints to the model's velocity order."""
    if set(traj.joint_names) != set(head.joint_names) or len(traj.joint_names) != head.model.nv:
        from .errors import StudyError

        raise StudyError(None, "trajectory", f"trajectory joints {traj.joint_names} do not match the model's free joints {head.joint_names}")
    return np.array([traj.joint_names.index(head.model.names[i]) for i in range(1, head.model.njoints)])


def compute_readouts(head: HeadModel, traj: Trajectory, joint: str, angles_deg) -> dict[str, float]:
    """Torque of ``joint`` at the first instant it passes each angle (exact state, no
    interpolation of torques).

    Raises:
        StudyError: for an angle the run never reaches."""
    from .errors import StudyError

    perm = _order(head, traj)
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


def compute_torque_study(head: HeadModel, traj: Trajectory, readout_joint: str | None = None, readout_deg=(),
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
    perm = _order(head, traj)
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
