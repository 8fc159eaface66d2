"""What a servo must deliver along a motion set, for many designs at once, and the requirements
that hold it to its ratings (shared by the envelope check and the sweep).

The servo torque is the load's inverse dynamics (Pinocchio, batched through the regressor,
:mod:`headdesign.batch`) plus what the servo spends on itself, from its model
(:mod:`headdesign.servo.model`): ``tau_servo = tau_load + N^2 J_rotor · qdd + b · qd + tau_c ·
sign(qd)``. The motor current is ``tau_servo / (eta N Kt)``, the electrical power ``i^2 R +
Kt N qd · i`` (copper loss plus mechanical power at the motor). The supply takes no energy
back: braking energy is burnt in the winding, so the electrical energy integrates the positive
part of that power. The torque the servo *can* give at speed ``w`` is its torque-speed line,
``k_v (1 -+ |w| / w_0)`` (motoring / braking), capped by the current limit.

Every quantity is SI. Each requirement is ``value <= limit``; its margin is ``1 - value/limit``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from .batch import InertialBasis, Regressor, build_regressor
from .model import HeadModel


@dataclass(frozen=True)
class ServoTerms:
    """What the motion metrics need of one servo model (SI, at the output shaft)."""

    name: str
    armature_kgm2: float
    viscous_Nms_rad: float
    coulomb_Nm: float
    stall_torque_Nm: float
    no_load_speed_rad_s: float
    max_torque_Nm: float
    torque_per_amp_Nm_A: float
    emf_Vs_rad: float
    resistance_ohm: float

    @classmethod
    def from_model(cls, name: str, model) -> "ServoTerms":
        p = model.parameters
        return cls(name, p.armature_kgm2, p.viscous_friction_Nms_rad, p.coulomb_friction_Nm, p.stall_torque_Nm,
                   p.no_load_speed_rad_s, p.max_torque_Nm, p.gear_efficiency * p.gear_ratio * p.torque_constant_Nm_A,
                   p.gear_ratio * p.torque_constant_Nm_A, p.resistance_ohm)


@dataclass(frozen=True)
class Motion:
    """One motion of a motion set. ``gaze_shift``: counts for the energy per gaze shift."""

    name: str
    trajectory: object
    gaze_shift: bool = False


@dataclass
class SampleSet:
    """Rows (q, v, a) in model order for one regressor, and what each row is for.

    Attributes:
        grid: Per motion, row indices of its dense time grid (peaks, torque-speed, energy), and
            ``grid_t`` their times.
        gl: Per motion, Gauss-Legendre rows and weights (exact RMS on each polynomial piece).
        dwell: Per motion, the row of its end posture at rest (the duty cycle's dwell).
        durations_s: Per motion.
        postures: Rows of the holding-posture grid (v = a = 0), and ``posture_q`` their angles.
        load_rows: Per joint, rows (unit acceleration, gravity at 0, gravity at 90 deg) at the
            neutral posture, for the servo's load ``J``, ``A sin(theta + phi)``.
    """

    q: list = field(default_factory=list)
    v: list = field(default_factory=list)
    a: list = field(default_factory=list)
    grid: list = field(default_factory=list)
    grid_t: list = field(default_factory=list)
    gl: list = field(default_factory=list)
    dwell: list = field(default_factory=list)
    durations_s: list = field(default_factory=list)
    motions: list = field(default_factory=list)
    postures: np.ndarray | None = None
    posture_q: np.ndarray | None = None
    load_rows: dict = field(default_factory=dict)
    _states: tuple | None = None

    def add(self, q, v, a) -> np.ndarray:
        q, v, a = (np.atleast_2d(x) for x in (q, v, a))
        start = sum(len(x) for x in self.q)
        self.q.append(q), self.v.append(v), self.a.append(a)
        self._states = None
        return np.arange(start, start + len(q))

    def arrays(self):
        """(q, v, a) of every row, (K, nv) each (joined once, then kept)."""
        if self._states is None:
            self._states = tuple(np.concatenate(x) for x in (self.q, self.v, self.a))
        return self._states


def build_sample_set(head: HeadModel, motions, dt_s: float = 1e-3, posture_steps: int = 41) -> SampleSet:
    """Samples of ``motions`` (each a :class:`Motion` over the model's joints), of a holding
    posture grid over the joint ranges (``posture_steps`` per revolute joint on the tilt; the
    pans at their ends and centre), and of each joint's load."""
    from .torque import _order

    ss = SampleSet()
    for mo in motions:
        traj = mo.trajectory
        perm = _order(head, traj)
        t = traj.peak_times(dt_s)
        ss.grid.append(ss.add(traj.q(t)[:, perm], traj.v(t)[:, perm], traj.a(t)[:, perm]))
        ss.grid_t.append(t)
        tn, wn = traj.quadrature(dt_s)
        ss.gl.append((ss.add(traj.q(tn)[:, perm], traj.v(tn)[:, perm], traj.a(tn)[:, perm]), wn))
        qe = traj.q(traj.breakpoints_s[-1])[:, perm]
        ss.dwell.append(int(ss.add(qe, np.zeros_like(qe), np.zeros_like(qe))[0]))
        ss.durations_s.append(traj.duration_s)
        ss.motions.append(mo)
    model = head.model
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    axes = []
    for i in range(model.nq):
        n = posture_steps if head.joint_names[i] == "tilt" or model.nq == 1 else 3
        axes.append(np.linspace(lo[i], hi[i], n))
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, model.nq)
    ss.posture_q = grid
    ss.postures = ss.add(grid, np.zeros_like(grid), np.zeros_like(grid))
    q0 = head.neutral()
    for j in head.joint_names:
        iv, iq = head.v_index(j), head.q_index(j)
        e = np.zeros(model.nv)
        e[iv] = 1.0
        q90 = q0.copy()
        q90[iq] = math.pi / 2
        z = np.zeros(model.nv)
        rows = ss.add(np.stack([q0, q0, q90]), np.stack([z, z, z]), np.stack([e, z, z]))
        ss.load_rows[j] = tuple(int(r) for r in rows)
    return ss


@dataclass(frozen=True)
class SubtreeMap:
    """For a joint: which bodies its load is made of and where they sit in the joint's frame at
    the neutral posture, so the load's mass and CoM distance are linear maps of the parameters."""

    bodies: np.ndarray
    rotation: np.ndarray
    translation: np.ndarray
    axis: np.ndarray


def build_subtree_map(head: HeadModel, joint: str) -> SubtreeMap:
    from .torque import _subtree_joints

    model, data = head.model, head.data
    jid = head.joint_id(joint)
    pin.forwardKinematics(model, data, head.neutral())
    bodies = _subtree_joints(model, jid)
    oMj = data.oMi[jid]
    rel = [oMj.actInv(data.oMi[b]) for b in bodies]
    return SubtreeMap(np.array(bodies), np.array([r.rotation for r in rel]), np.array([r.translation for r in rel]),
                      head.joint_axis_local(joint))


@dataclass(frozen=True)
class Evaluator:
    """Motion metrics of N designs of one kinematic variant, from their part variations.

    Plain arrays only, so it can be shipped to worker processes or a Dask cluster.

    Attributes:
        basis: The variant's parts (without the Pinocchio model).
        regressor: The stacked regressor of ``samples``.
        samples: What each regressor row is for (index bookkeeping and the rows' q, v, a).
        joints: Joint names in model (velocity) order.
        servo_sets: ``{set name: {joint: ServoTerms}}``: the same torques are held to each
            set of servos (the sweep's servo choice); the envelope has one set, named "servos".
        subtrees: ``{joint: SubtreeMap}`` for the load mass and CoM distance.
        gravity_m_s2: |g|.
    """

    basis: InertialBasis
    regressor: Regressor
    samples: SampleSet
    joints: tuple[str, ...]
    servo_sets: dict
    subtrees: dict
    gravity_m_s2: float

    def parameters(self, mass_scale=None, com_offset_m=None, assembly_offset_m=None) -> np.ndarray:
        return self.basis.dynamic_parameters(mass_scale, com_offset_m, assembly_offset_m)

    def __call__(self, mass_scale=None, com_offset_m=None, assembly_offset_m=None) -> dict:
        """Metrics of N designs: ``{"design": {...}, servo set name: {...}}``, arrays (N,)."""
        params = self.parameters(mass_scale, com_offset_m, assembly_offset_m)
        tau = self.regressor.torques(params)  # (K, nv, N)
        return self.metrics(tau, params, self.basis.total_mass_kg(mass_scale) if mass_scale is not None
                            else np.full(params.shape[0], self.basis.mass_kg.sum()))

    def metrics(self, tau: np.ndarray, params: np.ndarray, total_mass: np.ndarray) -> dict:
        ss = self.samples
        q, v, a = ss.arrays()
        common = {"total_mass_kg": total_mass}
        for j, (ra, r0, r90) in ss.load_rows.items():
            k = self.joints.index(j)
            g0, g90 = tau[r0, k], tau[r90, k]
            common[f"load_inertia_kgm2.{j}"] = tau[ra, k] - g0
            A = np.hypot(g0, g90)
            common[f"gravity_amplitude_Nm.{j}"] = A
            common[f"gravity_phase_rad.{j}"] = np.where(A > 0, np.arctan2(g0, g90), 0.0)
            st = self.subtrees.get(j)
            if st is not None:
                P = params.reshape(params.shape[0], -1, 10)[:, st.bodies - 1]
                m = P[..., 0].sum(axis=1)
                h = np.einsum("bij,nbj->ni", st.rotation, P[..., 1:4]) + np.einsum("bi,nb->ni", st.translation, P[..., 0])
                c = h / m[:, None]
                perp = c - np.outer(c @ st.axis, st.axis)
                common[f"load_mass_kg.{j}"] = m
                common[f"com_distance_m.{j}"] = np.linalg.norm(perp, axis=1)
        out = {"design": common}
        total_T = sum(ss.durations_s)
        grid = np.concatenate(ss.grid)
        for set_name, servos in self.servo_sets.items():
            res = {}
            hold_power = 0.0
            energy = np.zeros((len(ss.motions), tau.shape[2]))
            for j, sv in servos.items():
                k = self.joints.index(j)
                tj = tau[:, k, :] + (sv.armature_kgm2 * a[:, k] + sv.viscous_Nms_rad * v[:, k]
                                     + sv.coulomb_Nm * np.sign(v[:, k]))[:, None]
                tg, vg = tj[grid], v[grid, k][:, None]
                res[f"peak_torque_Nm.{j}"] = np.max(np.abs(tg), axis=0)
                w = np.abs(vg)
                motoring = tg * vg >= 0
                avail = np.minimum(np.where(motoring, sv.stall_torque_Nm * (1 - w / sv.no_load_speed_rad_s),
                                            sv.stall_torque_Nm * (1 + w / sv.no_load_speed_rad_s)), sv.max_torque_Nm)
                use = np.where(avail > 0, np.abs(tg) / np.where(avail > 0, avail, 1.0), np.inf)
                res[f"torque_speed_use.{j}"] = np.max(use, axis=0)
                res[f"peak_speed_rad_s.{j}"] = np.full(tau.shape[2], float(np.max(np.abs(vg))))
                res[f"_sq.{j}"] = sum(wts @ tj[rows] ** 2 for rows, wts in ss.gl)
                res[f"_dwellsq.{j}"] = sum(tj[d] ** 2 for d in ss.dwell)
                for m_i, g in enumerate(ss.grid):
                    cur = tj[g] / sv.torque_per_amp_Nm_A
                    power = cur**2 * sv.resistance_ohm + sv.emf_Vs_rad * v[g, k][:, None] * cur
                    energy[m_i] += np.trapezoid(np.maximum(power, 0.0), ss.grid_t[m_i], axis=0)
                cur_hold = tj[ss.postures] / sv.torque_per_amp_Nm_A
                hold_power = hold_power + cur_hold**2 * sv.resistance_ohm
            res["holding_power_W"] = np.max(hold_power, axis=0) if servos else np.zeros(tau.shape[2])
            res["holding_posture"] = np.argmax(hold_power, axis=0) if servos else np.zeros(tau.shape[2], int)
            res["_energy_J"] = energy
            res["_total_T"] = total_T
            out[set_name] = res
        return out


def finish_metrics(raw: dict, motions, dwell_s: float) -> dict:
    """Fold the duty-cycle pieces (which depend on the dwell) into RMS torques and the
    energy per gaze shift; drops the private entries."""
    out = {"design": dict(raw["design"])}
    for name, res in raw.items():
        if name == "design":
            continue
        r = {k: v for k, v in res.items() if not k.startswith("_")}
        T = res["_total_T"] + dwell_s * len(motions)
        for key in [k for k in res if k.startswith("_sq.")]:
            j = key[4:]
            r[f"rms_torque_Nm.{j}"] = np.sqrt((res[key] + dwell_s * res[f"_dwellsq.{j}"]) / T)
        shifts = [i for i, m in enumerate(motions) if m.gaze_shift]
        e = res["_energy_J"]
        r["gaze_shift_energy_J"] = np.max(e[shifts], axis=0) if shifts else np.full(e.shape[1], np.nan)
        out[name] = r
    return out


def concat_metrics(parts: list[dict]) -> dict:
    """Join the metrics of consecutive chunks (same keys) along the design axis."""
    out = {}
    for name in parts[0]:
        out[name] = {}
        for k, v0 in parts[0][name].items():
            if isinstance(v0, np.ndarray) and v0.ndim == 1:
                out[name][k] = np.concatenate([p[name][k] for p in parts])
            elif isinstance(v0, np.ndarray) and v0.ndim == 2:
                out[name][k] = np.concatenate([p[name][k] for p in parts], axis=1)
            else:
                out[name][k] = v0
    return out


def build_evaluator(basis: InertialBasis, motions, servo_sets: dict, dt_s: float = 1e-3, posture_steps: int = 41) -> Evaluator:
    """Sample the motions on the basis's model, build the regressor once for all rows."""
    head = basis.head
    ss = build_sample_set(head, motions, dt_s, posture_steps)
    q, v, a = ss.arrays()
    reg = build_regressor(head, q, v, a)
    subtrees = {j: build_subtree_map(head, j) for j in head.joint_names}
    return Evaluator(basis.without_model(), reg, ss, tuple(head.model.names[i] for i in range(1, head.model.njoints)),
                     servo_sets, subtrees, float(np.linalg.norm(head.gravity_m_s2)))
