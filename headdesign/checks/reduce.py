"""The motion metrics of a block of designs, reduced without evaluating every sample of every design.

A design's joint torques are affine in its base parameters ``β`` (the regressor,
:mod:`headdesign.dynamics.regressor`): ``τ_k = U_k · β + σ_k`` at sample ``k`` (``σ_k``: what the
servo spends on itself there, the same for every design). Every metric is a reduction over the
samples, and each kind is reduced exactly by the cheapest means that keeps it exact:

- *Integrals of a square* (the RMS torque over the Gauss-Legendre rows, the copper loss of a
  motion) are quadratic forms of ``β``: ``Σ_k w_k τ_k² = ‖R β + d‖² + c`` with ``R`` the
  triangular factor of the weighted rows (``√w · U = Q R``), ``d = Qᵀ √w σ``, ``c`` the rest of
  ``‖√w σ‖²``: r² operations per design, and as well conditioned as the torques themselves.
- *Maxima* (peak torque, torque-speed use, holding power) are taken over the samples that can
  hold the maximum of some design of the block. Over the block's box of ``β`` (its smallest
  and largest value of each base parameter) a sample's torque lies in ``c_k ± ρ_k``
  (``c_k = U_k·β_mid + σ_k``, ``ρ_k = |U_k|·β_half``): a sample whose upper bound is below the
  largest lower bound of any sample cannot be any design's maximum and is not evaluated. The
  maximum over the samples kept is the maximum over all of them.
- *The energy a motion takes from the supply* integrates the positive part of the electrical
  power ``p = cR τ² + e q̇ τ`` (braking energy is burnt, not returned). ``Σ w max(p, 0) =
  Σ w p − Σ w min(p, 0)``: the first sum is a quadratic form, the second is zero at every sample
  where ``p ≥ 0`` for the whole box (τ's interval misses the regenerating band between 0 and
  ``−e q̇ / cR``), so only the samples where it may not be are evaluated.

The bounds are widened by ``1e-11`` of each sample's scale ``|U_k|·|β|max`` (round-off in
computing them), and the keep thresholds lowered by ``1e-9``, so the pruning never drops a
sample that could hold a maximum. A test holds the result to a dense evaluation of every
sample and to a loop of ``pin.rnea``.

Everything is SI; the output is :class:`headdesign.checks.metrics.MotionMetrics`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._frozen import freeze_fields

_WIDEN = 1e-11
"""Relative widening of every bound (round-off in the bounds and in the torques)."""
_KEEP = 1e-9
"""Relative lowering of every keep threshold."""
FLOOR = 1e-12
"""Maxima below this fraction of the block's torque scale (the largest ``|U_k|·|β| + |σ_k|`` of any
row of any joint: round-off in the base parameters is relative to the whole regressor, see
:func:`torque_floor`) are reported as their bound, not evaluated: a
joint the motion does not load (a pan whose camera's CoM is on its axis, in a tilt-only run)
has torques of pure round-off at every sample, and every sample would tie for the maximum."""


@dataclass(frozen=True)
class SquareForm:
    """``Σ_k w_k (U_k β + σ_k)² = ‖R β + d‖² + c`` for one servo on one joint over one set of
    weighted rows. ``R``: (r, r); ``d``: (r,); ``c``: a float ≥ 0."""

    R: np.ndarray
    d: np.ndarray
    c: float

    def __post_init__(self):
        freeze_fields(self)

    def value(self, beta: np.ndarray) -> np.ndarray:
        y = self.R @ beta + self.d[:, None]
        return np.einsum("ij,ij->j", y, y) + self.c


def square_form(U: np.ndarray, w: np.ndarray, sigma: np.ndarray) -> SquareForm:
    """The form of ``Σ w (U β + σ)²``."""
    sw = np.sqrt(w)
    Q, R = np.linalg.qr(sw[:, None] * U)
    ws = sw * sigma
    d = Q.T @ ws
    return SquareForm(R, d, max(0.0, float(ws @ ws - d @ d)))


@dataclass(frozen=True)
class ServoRows:
    """One servo on one joint along the grid rows: its own torque and what it can give.

    Attributes:
        sigma: (Kg,) the servo's own torque, ``N² J_rotor q̈ + b q̇ + τ_c sign(q̇)``, N·m.
        avail_motoring, avail_braking: (Kg,) torque available at each row's speed, N·m.
        unbounded: (Kg,) rows where motoring has no torque left (speed past no-load): use = inf.
        torque: (Kg, r+1) ``[U σ]``: the servo's torque is ``torque @ [β; 1]``.
        use_a, use_b: (Kg, r+1) ``torque`` scaled per row so that the torque-speed use is
            ``max(use_a @ [β; 1], use_b @ [β; 1])``: the available torque depends on whether
            the servo drives or brakes, i.e. on the sign of τ q̇, and of the two scalings
            the one of the true case is the larger (0 on unbounded rows).
        copper: N·m⁻²·W: ``R / k_t²`` (power per squared torque).
        emf: W per N·m per rad/s: ``k_e / k_t``.
        energy_square: per motion, the form of ``Σ w τ²`` on its rows (the copper loss ÷ cR).
        energy_linear: per motion, ``(g, g0)`` with ``e Σ w q̇ τ = g·β + g0``.
        rms_square: the form of ``Σ w τ²`` over the quadrature rows (all motions).
    """

    sigma: np.ndarray
    avail_motoring: np.ndarray
    avail_braking: np.ndarray
    unbounded: np.ndarray
    torque: np.ndarray
    use_a: np.ndarray
    use_b: np.ndarray
    copper: float
    emf: float
    energy_square: tuple
    energy_linear: tuple
    rms_square: SquareForm

    def __post_init__(self):
        freeze_fields(self)


@dataclass(frozen=True)
class JointRows:
    """One joint's rows of the regressor, split by what they are for.

    Attributes:
        grid: (Kg, r) rows of the dense time grids of every motion, back to back.
        grid_abs: ``|grid|`` (for the bounds).
        v: (Kg,) the joint's speed at each grid row.
        weight: (Kg,) trapezoid weight of each grid row within its motion, s.
        motion: (Kg,) which motion each grid row belongs to.
        dwell: (motions, r) rows of each motion's end posture at rest.
        postures: (Kp, r) rows of the holding-posture grid; ``postures_abs`` their ``|.|``.
        load: (3, r) unit acceleration, gravity at 0 and at 90 deg (the servo's load).
        servos: {set name: ServoRows} for the servo on this joint of each set.
    """

    grid: np.ndarray
    grid_abs: np.ndarray
    v: np.ndarray
    weight: np.ndarray
    motion: np.ndarray
    dwell: np.ndarray
    postures: np.ndarray
    postures_abs: np.ndarray
    load: np.ndarray
    servos: dict

    def __post_init__(self):
        freeze_fields(self)


def _trapezoid_weights(t: np.ndarray) -> np.ndarray:
    w = np.zeros(len(t))
    if len(t) > 1:
        dt = np.diff(t)
        w[:-1] += dt / 2
        w[1:] += dt / 2
    return w


def build_joint_rows(U: np.ndarray, samples, joints: tuple, servo_sets: dict) -> dict:
    """``{joint: JointRows}`` from the regressor ``U`` (K·nv, r) of ``samples`` (a
    :class:`~headdesign.checks.metrics.SampleSet`), joints in model order."""
    ss = samples
    nv = len(joints)
    U3 = U.reshape(-1, nv, U.shape[1])
    q, v, a = ss.arrays()
    grid = np.concatenate(ss.grid)
    weight = np.concatenate([_trapezoid_weights(t) for t in ss.grid_t])
    motion = np.concatenate([np.full(len(g), i) for i, g in enumerate(ss.grid)])
    of_motion = [motion == m_i for m_i in range(len(ss.grid))]
    qrows = np.concatenate([r for r, _ in ss.quadrature])
    qw = np.concatenate([w for _, w in ss.quadrature])
    out = {}
    for k, j in enumerate(joints):
        Ug = np.ascontiguousarray(U3[grid, k])
        vg = v[grid, k]
        Up = np.ascontiguousarray(U3[ss.postures, k])
        servos = {}
        for set_name, servo_map in servo_sets.items():
            sv = servo_map.get(j)
            if sv is None:
                continue

            def own(rows, sv=sv):
                return sv.armature_kgm2 * a[rows, k] + sv.viscous_Nms_rad * v[rows, k] + sv.coulomb_Nm * np.sign(v[rows, k])

            sigma = own(grid)
            w_abs = np.abs(vg)
            mot = np.minimum(sv.stall_torque_Nm * (1 - w_abs / sv.no_load_speed_rad_s), sv.max_torque_Nm)
            brk = np.minimum(sv.stall_torque_Nm * (1 + w_abs / sv.no_load_speed_rad_s), sv.max_torque_Nm)
            e = sv.emf_Vs_rad / sv.torque_per_amp_Nm_A
            e_sq, e_lin = [], []
            for sel in of_motion:
                w = weight[sel]
                e_sq.append(square_form(Ug[sel], w, sigma[sel]))
                wv = e * w * vg[sel]
                e_lin.append((Ug[sel].T @ wv, float(wv @ sigma[sel])))
            torque = np.column_stack([Ug, sigma])
            unbounded = mot <= 0
            inv_m = np.where(unbounded, 0.0, 1 / np.where(unbounded, 1.0, mot))
            # q̇ > 0: drives when τ ≥ 0 (τ / motoring), brakes when τ < 0 (−τ / braking);
            # q̇ < 0 the mirror; q̇ = 0 drives either way (|τ| / motoring).
            sa = np.where(vg >= 0, inv_m, -inv_m)
            sb = np.where(vg > 0, -1 / brk, np.where(vg < 0, 1 / brk, -inv_m))
            sb = np.where(unbounded, 0.0, sb)
            servos[set_name] = ServoRows(sigma, mot, brk, unbounded, torque, sa[:, None] * torque, sb[:, None] * torque,
                                         sv.resistance_ohm / sv.torque_per_amp_Nm_A**2, e,
                                         tuple(e_sq), tuple(e_lin), square_form(U3[qrows, k], qw, own(qrows)))
        ra, r0, r90 = ss.load_rows[j]
        out[j] = JointRows(Ug, np.abs(Ug), vg, weight, motion, np.ascontiguousarray(U3[list(ss.dwell), k]), Up, np.abs(Up),
                           np.ascontiguousarray(U3[[ra, r0, r90], k]), servos)
    return out


@dataclass(frozen=True)
class Box:
    """Where a block's base parameters lie: ``β_n = center + E z_n + res_n`` with ``E`` (r, q)
    the block's principal directions (its centred parameters' SVD, directions above 1e-9 of
    the largest), ``|z_n| ≤ z_half`` and ``|res_n| ≤ res`` componentwise. A design sweep's block
    moves along one or two directions (one mass, one CoM): a sample's bound along them is its
    exact range over the block, and a joint the varied part does not load has ``U E = 0``."""

    center: np.ndarray
    E: np.ndarray
    z_half: np.ndarray
    res: np.ndarray
    scale: np.ndarray
    """(r,) the largest |β| of each base parameter."""

    def bounds(self, U: np.ndarray, U_abs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(c, ρ): every design's ``U β`` lies in ``c ± ρ`` (rows of U)."""
        rho = U_abs @ self.res
        if self.E.shape[1]:
            rho += np.abs(U @ self.E) @ self.z_half
        return U @ self.center, rho


def block_box(beta: np.ndarray) -> Box:
    """The :class:`Box` of the designs ``beta`` (r, B)."""
    lo, hi = beta.min(axis=1), beta.max(axis=1)
    mid = (lo + hi) / 2
    scale = np.maximum(np.abs(lo), np.abs(hi))
    widen = _WIDEN * scale
    X = beta - mid[:, None]
    if beta.shape[1] < 2 or not np.any(X):
        return Box(mid, np.zeros((beta.shape[0], 0)), np.zeros(0), (hi - lo) / 2 + widen, scale)
    u, sv, _ = np.linalg.svd(X, full_matrices=False)
    E = u[:, sv > 1e-9 * sv[0]]
    z = E.T @ X
    zlo, zhi = z.min(axis=1), z.max(axis=1)
    zmid = (zlo + zhi) / 2
    center = mid + E @ zmid
    res = np.max(np.abs(X - E @ z), axis=1)
    return Box(center, E, (zhi - zlo) / 2, res + widen, scale)


def _abs_bounds(lo: np.ndarray, hi: np.ndarray):
    """Bounds of |x| for x in [lo, hi]."""
    return np.where(lo > 0, lo, np.where(hi < 0, -hi, 0.0)), np.maximum(np.abs(lo), np.abs(hi))


def _keep_max(lower: np.ndarray, upper: np.ndarray, floor: float) -> tuple[np.ndarray, float]:
    """Rows that can hold the maximum of some design (upper bound at least the largest lower
    bound), and the largest upper bound of the rows dropped for being below ``floor`` (-inf if
    none): a maximum below the floor is reported as that bound (never less than the truth)."""
    finite = lower[np.isfinite(lower)]
    threshold = finite.max() * (1 - _KEEP) if finite.size else -np.inf
    keep = upper >= max(threshold, floor)
    below = ~keep & (upper >= threshold)
    return keep, float(upper[below].max()) if below.any() else -np.inf


def _max_rows(M: np.ndarray, b1: np.ndarray, keep: np.ndarray, bound: float, sign: bool = False) -> np.ndarray:
    """Per design, the largest of ``M[keep] @ b1`` (and of its negation if ``sign``) and ``bound``."""
    B = b1.shape[1]
    if not keep.any():
        return np.full(B, bound)
    T = M[keep] @ b1
    out = np.maximum(T.max(axis=0), -T.min(axis=0)) if sign else T.max(axis=0)
    return np.maximum(out, bound)


@dataclass
class JointReduction:
    """One joint's reduced metrics for the block, per servo set (arrays (B,))."""

    peak: dict
    use: dict
    energy: dict
    """{set: (motions, B)} energy the joint's servo takes from the supply per motion, J."""
    rms_square: dict
    end_square: dict
    load: np.ndarray
    """(3, B) the load rows' torques (unit acceleration, gravity at 0 and at 90 deg)."""


def torque_floor(joint_rows: dict, box: Box) -> float:
    """:data:`FLOOR` times the largest torque any row of the regressor can reach for the block
    (round-off in the base parameters is relative to the whole regressor, not to one joint)."""
    reach = [float(np.max(r.grid_abs @ box.scale)) + max([float(np.max(np.abs(sr.sigma))) for sr in r.servos.values()], default=0.0)
             for r in joint_rows.values() if len(r.grid)]
    return FLOOR * max(reach, default=0.0)


def reduce_joint(rows: JointRows, beta: np.ndarray, box: Box, n_motions: int, floor: float) -> JointReduction:
    """The metrics of one joint for a block of designs ``beta`` (r, B); maxima below ``floor``
    (N·m, :func:`torque_floor`) are reported as their bound."""
    c0, rho = box.bounds(rows.grid, rows.grid_abs)
    need = np.zeros(len(c0), bool)
    plans = {}
    for s, sr in rows.servos.items():
        lo, hi = c0 + sr.sigma - rho, c0 + sr.sigma + rho
        alo, ahi = _abs_bounds(lo, hi)
        keep_peak = _keep_max(alo, ahi, floor)
        v = rows.v
        motoring = (v == 0) | ((v > 0) & (lo >= 0)) | ((v < 0) & (hi <= 0))
        braking = ((v > 0) & (hi < 0)) | ((v < 0) & (lo > 0))
        a_lo = np.where(motoring, sr.avail_motoring, np.where(braking, sr.avail_braking, np.minimum(sr.avail_motoring, sr.avail_braking)))
        a_hi = np.where(motoring, sr.avail_motoring, np.where(braking, sr.avail_braking, np.maximum(sr.avail_motoring, sr.avail_braking)))
        bounded = ~sr.unbounded
        use_lo = np.where(bounded, alo / np.where(bounded, a_hi, 1.0), -np.inf)
        use_hi = np.where(bounded & (a_lo > 0), ahi / np.where(a_lo > 0, a_lo, 1.0), np.inf)
        keep_use, use_bound = _keep_max(use_lo, use_hi, floor / float(np.max(sr.avail_braking)) if len(c0) else 0.0)
        keep_use |= sr.unbounded
        # Rows where the power may be negative for some design of the block: τ in (0, τ*) or (τ*, 0).
        star = -sr.emf * v / sr.copper
        band_lo, band_hi = np.minimum(0.0, star), np.maximum(0.0, star)
        maybe_negative = (v != 0) & (hi > band_lo) & (lo < band_hi)
        plans[s] = (keep_peak, (keep_use, use_bound), maybe_negative)
        need |= maybe_negative
    idx = np.flatnonzero(need)
    F = rows.grid[idx] @ beta  # (|idx|, B): the load's torque where the energy needs it
    b1 = np.vstack([beta, np.ones((1, beta.shape[1]))])
    peak, use, energy, rms_sq, end_sq = {}, {}, {}, {}, {}
    end = rows.dwell @ beta
    for s, sr in rows.servos.items():
        (keep_peak, peak_bound), (keep_use, use_bound), maybe_negative = plans[s]
        peak[s] = _max_rows(sr.torque, b1, keep_peak, peak_bound, sign=True)
        use[s] = np.maximum(_max_rows(sr.use_a, b1, keep_use, use_bound), _max_rows(sr.use_b, b1, keep_use, use_bound))
        ub = np.flatnonzero(sr.unbounded & keep_use)
        if ub.size:  # driving with no torque left: use = inf; braking there is bounded
            tu = sr.torque[ub] @ b1
            drives = tu * rows.v[ub][:, None] >= 0
            use[s] = np.maximum(use[s], np.where(drives, np.inf, np.abs(tu) / sr.avail_braking[ub][:, None]).max(axis=0))
        # Energy per motion: the quadratic form of all of its power, less its negative part.
        ineg = np.flatnonzero(maybe_negative)
        fn = F[np.searchsorted(idx, ineg)] + sr.sigma[ineg, None]
        p = sr.copper * fn**2 + sr.emf * rows.v[ineg][:, None] * fn
        neg = rows.weight[ineg][:, None] * np.minimum(p, 0.0)
        E = np.empty((n_motions, beta.shape[1]))
        for m_i in range(n_motions):
            g, g0 = sr.energy_linear[m_i]
            E[m_i] = sr.copper * sr.energy_square[m_i].value(beta) + g @ beta + g0
            E[m_i] -= neg[rows.motion[ineg] == m_i].sum(axis=0)
        energy[s] = E
        rms_sq[s] = sr.rms_square.value(beta)
        end_sq[s] = np.sum(end**2, axis=0)  # at rest: the servo adds nothing (q̇ = q̈ = 0)
    return JointReduction(peak, use, energy, rms_sq, end_sq, rows.load @ beta)


def holding_power(joint_rows: dict, sets, beta: np.ndarray, box: Box) -> dict:
    """``{set: ((B,) the largest copper loss of its servos over the holding postures, W; (B,) the
    first posture within 1e-9 of it)}`` (postures the head's symmetry makes equal must not be
    chosen between by round-off). The torques at rest are the load's, the same for every set."""
    B = beta.shape[1]
    bounds = {j: box.bounds(r.postures, r.postures_abs) for j, r in joint_rows.items()}
    keep = {}
    for s in sets:
        driven = [j for j, r in joint_rows.items() if s in r.servos]
        if not driven:
            continue
        lo_sum = hi_sum = 0.0
        for j in driven:
            c, rho = bounds[j]
            alo, ahi = _abs_bounds(c - rho, c + rho)
            cu = joint_rows[j].servos[s].copper
            lo_sum, hi_sum = lo_sum + cu * alo**2, hi_sum + cu * ahi**2
        keep[s] = hi_sum >= lo_sum.max() * (1 - 1e-8)
    union = np.flatnonzero(np.logical_or.reduce(list(keep.values()))) if keep else np.zeros(0, int)
    F = {j: r.postures[union] @ beta for j, r in joint_rows.items() if any(s in r.servos for s in keep)}
    out = {}
    for s in sets:
        if s not in keep:
            out[s] = (np.zeros(B), np.zeros(B, int))
            continue
        rows = np.flatnonzero(keep[s][union])
        hold = sum(r.servos[s].copper * F[j][rows] ** 2 for j, r in joint_rows.items() if s in r.servos)
        worst = np.max(hold, axis=0)
        first = np.argmax(hold >= worst * (1 - 1e-9), axis=0)
        out[s] = (worst, union[rows[first]])
    return out
