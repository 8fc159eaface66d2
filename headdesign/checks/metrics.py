"""What a servo must deliver along a motion set, for many designs at once (shared by the
envelope check and the sweep).

The servo torque is the load's inverse dynamics (Pinocchio, batched through the regressor,
:mod:`headdesign.dynamics.regressor`) plus what the servo spends on itself, from its model
(:mod:`headdesign.servo.parameters`): ``tau_servo = tau_load + N^2 J_rotor · qdd + b · qd + tau_c ·
sign(qd)``. The motor current is ``tau_servo / (eta N Kt)``, the electrical power ``i^2 R +
Kt N qd · i`` (copper loss plus mechanical power at the motor). The supply takes no energy
back: braking energy is burnt in the winding, so the electrical energy integrates the positive
part of that power. The torque the servo *can* give at speed ``w`` is its torque-speed line,
``k_v (1 -+ |w| / w_0)`` (motoring / braking), capped by the current limit.

Every quantity is SI. A metric's name carries its unit (``peak_torque_Nm``); the requirements
that hold the metrics to limits are :mod:`headdesign.checks.requirements`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from .._frozen import freeze_fields
from ..dynamics import InertialBasis, Regressor, RobotModel, build_regressor
from .reduce import block_box, build_joint_rows, holding_power, reduce_joint, torque_floor

BLOCK = 256
"""Designs reduced together: the box their bounds are taken over (:mod:`headdesign.checks.reduce`)."""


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
class SampleSet:
    """Rows (q, v, a) in model order for one regressor, and what each row is for.

    Attributes:
        q, v, a: (K, nv) every row's state, in model order.
        grid: Per motion, row indices of its dense time grid (peaks, torque-speed, energy), and
            ``grid_t`` their times.
        quadrature: Per motion, Gauss-Legendre rows and weights (exact RMS on each polynomial piece).
        dwell: Per motion, the row of its end posture at rest (the duty cycle's dwell).
        durations_s: Per motion.
        motions: The motions.
        postures: Rows of the holding-posture grid (v = a = 0), and ``posture_q`` their angles.
        load_rows: Per joint, rows (unit acceleration, gravity at 0, gravity at 90 deg) at the
            neutral posture, for the servo's load ``J``, ``A sin(theta + phi)``.
    """

    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    grid: tuple
    grid_t: tuple
    quadrature: tuple
    dwell: tuple
    durations_s: tuple
    motions: tuple
    postures: np.ndarray
    posture_q: np.ndarray
    load_rows: dict

    def __post_init__(self):
        freeze_fields(self)

    def arrays(self):
        """(q, v, a) of every row, (K, nv) each."""
        return self.q, self.v, self.a


class _Rows:
    """Collects the rows of a sample set, then joins them once."""

    def __init__(self):
        self.q, self.v, self.a, self.n = [], [], [], 0

    def add(self, q, v, a) -> np.ndarray:
        q, v, a = (np.atleast_2d(x) for x in (q, v, a))
        self.q.append(q), self.v.append(v), self.a.append(a)
        self.n += len(q)
        return np.arange(self.n - len(q), self.n)


def build_sample_set(head: RobotModel, motions, dt_s: float = 1e-3, posture_steps: int = 41) -> SampleSet:
    """Samples of ``motions`` (each a :class:`Motion` over the model's joints), of a holding
    posture grid over the joint ranges (``posture_steps`` per revolute joint on the tilt; the
    pans at their ends and centre), and of each joint's load."""
    rows = _Rows()
    grid, grid_t, quadrature, dwell = [], [], [], []
    for mo in motions:
        traj = mo.trajectory
        perm = head.trajectory_columns(traj)
        t = traj.peak_times(dt_s)
        grid.append(rows.add(traj.q(t)[:, perm], traj.v(t)[:, perm], traj.a(t)[:, perm]))
        grid_t.append(t)
        tn, wn = traj.quadrature(dt_s)
        quadrature.append((rows.add(traj.q(tn)[:, perm], traj.v(tn)[:, perm], traj.a(tn)[:, perm]), wn))
        qe = traj.q(traj.breakpoints_s[-1])[:, perm]
        dwell.append(int(rows.add(qe, np.zeros_like(qe), np.zeros_like(qe))[0]))
    model = head.model
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    axes = []
    for i in range(model.nq):
        n = posture_steps if head.joint_names[i] == "tilt" or model.nq == 1 else 3
        axes.append(np.linspace(lo[i], hi[i], n))
    posture_q = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, model.nq)
    postures = rows.add(posture_q, np.zeros_like(posture_q), np.zeros_like(posture_q))
    q0 = head.neutral()
    load_rows = {}
    for j in head.joint_names:
        iv, iq = head.v_index(j), head.q_index(j)
        e = np.zeros(model.nv)
        e[iv] = 1.0
        q90 = q0.copy()
        q90[iq] = math.pi / 2
        z = np.zeros(model.nv)
        load_rows[j] = tuple(int(r) for r in rows.add(np.stack([q0, q0, q90]), np.stack([z, z, z]), np.stack([e, z, z])))
    q, v, a = (np.concatenate(x) for x in (rows.q, rows.v, rows.a))
    return SampleSet(q, v, a, tuple(grid), tuple(grid_t), tuple(quadrature), tuple(dwell),
                     tuple(m.trajectory.duration_s for m in motions), tuple(motions), postures, posture_q, load_rows)


@dataclass(frozen=True)
class SubtreeMap:
    """For a joint: which bodies its load is made of and where they sit in the joint's frame at
    the neutral posture, so the load's mass and CoM distance are linear maps of the parameters."""

    bodies: np.ndarray
    rotation: np.ndarray
    translation: np.ndarray
    axis: np.ndarray

    def __post_init__(self):
        freeze_fields(self)


def build_subtree_map(head: RobotModel, joint: str) -> SubtreeMap:
    model, data = head.model, head.data
    jid = head.joint_id(joint)
    pin.forwardKinematics(model, data, head.neutral())
    bodies = head.subtree_joint_ids(joint)
    oMj = data.oMi[jid]
    rel = [oMj.actInv(data.oMi[b]) for b in bodies]
    return SubtreeMap(np.array(bodies), np.array([r.rotation for r in rel]), np.array([r.translation for r in rel]),
                      head.joint_axis_local(joint))


@dataclass
class Metrics:
    """Named metrics of N designs, arrays (N,), SI (each name carries its unit).

    Attributes:
        scalars: ``{name: values}`` of metrics once per design (``total_mass_kg``,
            ``holding_power_W``, ``gaze_shift_energy_J``).
        per_joint: ``{name: {joint: values}}`` of metrics per servo (``peak_torque_Nm`` ...).
    """

    scalars: dict[str, np.ndarray] = field(default_factory=dict)
    per_joint: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)

    def value(self, name: str, joint: str | None = None) -> np.ndarray:
        """The values of one metric (of ``joint`` for a per-servo metric)."""
        return self.per_joint[name][joint] if joint is not None else self.scalars[name]

    def has(self, name: str) -> bool:
        return name in self.scalars or name in self.per_joint

    def set(self, name: str, joint: str | None, values: np.ndarray) -> None:
        if joint is None:
            self.scalars[name] = values
        else:
            self.per_joint.setdefault(name, {})[joint] = values


@dataclass
class DutyCycle:
    """The pieces of the duty-cycle metrics that do not depend on the dwell, per design.

    Attributes:
        torque_sq_integral: ``{joint: (N,)}`` integral of the servo torque squared over every
            motion, in N²·m²·s.
        end_torque_sq: ``{joint: (N,)}`` sum over the motions of the servo torque squared at
            each motion's end posture at rest (what a dwell there costs per second), in N²·m².
        motion_energy_J: (motions, N) electrical energy of each motion, all servos, in J.
        motions_duration_s: Duration of the motions back to back, in s.
    """

    torque_sq_integral: dict[str, np.ndarray]
    end_torque_sq: dict[str, np.ndarray]
    motion_energy_J: np.ndarray
    motions_duration_s: float


@dataclass
class ServoSetMetrics:
    """What one set of servos delivers along the motions, for N designs.

    Attributes:
        metrics: ``peak_torque_Nm``, ``torque_speed_use`` (torque over the available torque,
            a fraction), ``peak_speed_rad_s`` per joint; ``holding_power_W``.
        holding_posture: (N,) index of each design's worst holding posture in the sample set's
            posture grid.
        duty: What the RMS torque and the energy per gaze shift are finished from.
    """

    metrics: Metrics
    holding_posture: np.ndarray
    duty: DutyCycle


@dataclass
class MotionMetrics:
    """The evaluator's output for N designs: their loads and masses, and per servo set what
    the servos deliver.

    Attributes:
        design: ``total_mass_kg``; per joint ``load_inertia_kgm2``, ``gravity_amplitude_Nm``,
            ``gravity_phase_rad`` (the servo's load ``J``, ``A sin(theta + phi)``) and, for joints
            with a load, ``load_mass_kg`` and ``com_distance_m`` (D).
        servo_sets: ``{set name: ServoSetMetrics}``.
    """

    design: Metrics
    servo_sets: dict[str, ServoSetMetrics]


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
        rows: ``{joint: JointRows}``: the regressor's rows by use, and the quadratic forms of
            the integrals (:mod:`headdesign.checks.reduce`).
    """

    basis: InertialBasis
    regressor: Regressor
    samples: SampleSet
    joints: tuple[str, ...]
    servo_sets: dict
    subtrees: dict
    rows: dict

    def __post_init__(self):
        freeze_fields(self)

    def parameters(self, mass_scale=None, com_offset_m=None, assembly_offset_m=None) -> np.ndarray:
        return self.basis.dynamic_parameters(mass_scale, com_offset_m, assembly_offset_m)

    def designs_per_chunk(self, target_elements: float = 4e6) -> int:
        """Designs per task so that one task's arrays stay near ``target_elements``."""
        return int(max(16, target_elements // max(1, self.regressor.U.shape[0])))

    def __call__(self, mass_scale=None, com_offset_m=None, assembly_offset_m=None, block: int = BLOCK) -> MotionMetrics:
        """Metrics of N designs, reduced ``block`` designs at a time (memory: the block's, not N's)."""
        params = self.parameters(mass_scale, com_offset_m, assembly_offset_m)
        total = (self.basis.total_mass_kg(mass_scale) if mass_scale is not None
                 else np.full(params.shape[0], self.basis.mass_kg.sum()))
        parts = [self.metrics(params[i:i + block], total[i:i + block]) for i in range(0, params.shape[0], block)]
        return parts[0] if len(parts) == 1 else concat_metrics(parts)

    def metrics(self, params: np.ndarray, total_mass: np.ndarray) -> MotionMetrics:
        """Metrics of the designs of ``params`` (N, 10·n_bodies), reduced together."""
        beta = self.regressor.base_parameters(params)  # (r, N)
        box = block_box(beta)
        ss = self.samples
        n_motions = len(ss.motions)
        floor = torque_floor(self.rows, box)
        red = {j: reduce_joint(self.rows[j], beta, box, n_motions, floor) for j in self.joints}
        design = Metrics({"total_mass_kg": total_mass})
        for j in ss.load_rows:
            ta, g0, g90 = red[j].load
            design.set("load_inertia_kgm2", j, ta - g0)
            A = np.hypot(g0, g90)
            design.set("gravity_amplitude_Nm", j, A)
            design.set("gravity_phase_rad", j, np.where(A > 0, np.arctan2(g0, g90), 0.0))
            st = self.subtrees.get(j)
            if st is not None:
                P = params.reshape(params.shape[0], -1, 10)[:, st.bodies - 1]
                m = P[..., 0].sum(axis=1)
                h = np.einsum("bij,nbj->ni", st.rotation, P[..., 1:4]) + np.einsum("bi,nb->ni", st.translation, P[..., 0])
                c = h / m[:, None]
                perp = c - np.outer(c @ st.axis, st.axis)
                design.set("load_mass_kg", j, m)
                design.set("com_distance_m", j, np.linalg.norm(perp, axis=1))
        out = MotionMetrics(design, {})
        total_T = sum(ss.durations_s)
        N = beta.shape[1]
        holding = holding_power(self.rows, tuple(self.servo_sets), beta, box)
        for set_name, servos in self.servo_sets.items():
            res = Metrics()
            energy = np.zeros((n_motions, N))
            for j in servos:
                r = red[j]
                res.set("peak_torque_Nm", j, r.peak[set_name])
                res.set("torque_speed_use", j, r.use[set_name])
                res.set("peak_speed_rad_s", j, np.full(N, float(np.max(np.abs(self.rows[j].v)))))
                energy += r.energy[set_name]
            hold, posture = holding[set_name]
            res.set("holding_power_W", None, hold)
            duty = DutyCycle({j: red[j].rms_square[set_name] for j in servos}, {j: red[j].end_square[set_name] for j in servos},
                             energy, total_T)
            out.servo_sets[set_name] = ServoSetMetrics(res, posture, duty)
        return out


def finish_metrics(raw: MotionMetrics, motions, dwell_s: float) -> dict[str, Metrics]:
    """Fold the duty-cycle pieces (which depend on the dwell) into the RMS torques and the
    energy per gaze shift.

    Returns:
        ``{"design": the design metrics, set name: that servo set's metrics}``; a set's adds
        ``rms_torque_Nm`` per joint (the motions back to back, each followed by ``dwell_s`` at
        its end posture) and ``gaze_shift_energy_J`` (the costliest gaze-shift motion).
    """
    out = {"design": raw.design}
    shifts = [i for i, m in enumerate(motions) if m.gaze_shift]
    for name, res in raw.servo_sets.items():
        r = Metrics(dict(res.metrics.scalars), {k: dict(v) for k, v in res.metrics.per_joint.items()})
        duty = res.duty
        T = duty.motions_duration_s + dwell_s * len(motions)
        for j in duty.torque_sq_integral:
            r.set("rms_torque_Nm", j, np.sqrt((duty.torque_sq_integral[j] + dwell_s * duty.end_torque_sq[j]) / T))
        e = duty.motion_energy_J
        r.set("gaze_shift_energy_J", None, np.max(e[shifts], axis=0) if shifts else np.full(e.shape[1], np.nan))
        out[name] = r
    return out


def _concat(parts: list[Metrics]) -> Metrics:
    return Metrics({k: np.concatenate([p.scalars[k] for p in parts]) for k in parts[0].scalars},
                   {k: {j: np.concatenate([p.per_joint[k][j] for p in parts]) for j in v} for k, v in parts[0].per_joint.items()})


def concat_metrics(parts: list[MotionMetrics]) -> MotionMetrics:
    """Join the metrics of consecutive chunks of designs (same keys) along the design axis."""
    sets = {}
    for name, first in parts[0].servo_sets.items():
        chunk = [p.servo_sets[name] for p in parts]
        duty = [c.duty for c in chunk]
        sets[name] = ServoSetMetrics(
            _concat([c.metrics for c in chunk]),
            np.concatenate([c.holding_posture for c in chunk]),
            DutyCycle({j: np.concatenate([d.torque_sq_integral[j] for d in duty]) for j in first.duty.torque_sq_integral},
                      {j: np.concatenate([d.end_torque_sq[j] for d in duty]) for j in first.duty.end_torque_sq},
                      np.concatenate([d.motion_energy_J for d in duty], axis=1), first.duty.motions_duration_s))
    return MotionMetrics(_concat([p.design for p in parts]), sets)


def build_evaluator(basis: InertialBasis, motions, servo_sets: dict, dt_s: float = 1e-3, posture_steps: int = 41) -> Evaluator:
    """Sample the motions on the basis's model, build the regressor once for all rows."""
    head = basis.head
    ss = build_sample_set(head, motions, dt_s, posture_steps)
    q, v, a = ss.arrays()
    reg = build_regressor(head, q, v, a)
    subtrees = {j: build_subtree_map(head, j) for j in head.joint_names}
    joints = tuple(head.model.names[i] for i in range(1, head.model.njoints))
    return Evaluator(basis.without_model(), reg, ss, joints, servo_sets, subtrees, build_joint_rows(reg.U, ss, joints, servo_sets))
