"""The firmware loop of a batch of servos, one sample at a time (private to the servo stage).

Between the firmware's sample instants the duty is held (ZOH) and the plant is linear in each
regime (current-limited or not), so each sample uses the exact ZOH solution
(:func:`zoh_coefficients`). :func:`make_loop` gathers the constants of a batch,
:func:`loop_step` advances it by one sample; the simulator, the python-control ``nlsys`` and
the emulator all call these two.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from .parameters import ServoParameters


def _broadcast(B, *arrays):
    return [np.broadcast_to(np.asarray(a, dtype=float), (B,)).astype(float) for a in arrays]


def zoh_coefficients(b, J, Ts):
    """Exact one-sample solution of ``J·ω̇ = w − b·ω``, ``θ̇ = ω`` with w held:
    ``θ' = θ + c1·ω + c2·w``, ``ω' = c3·ω + c4·w``. Broadcasts; ``b = 0`` by its limit."""
    b = np.asarray(b, dtype=float)
    a = b / J
    small = a * Ts < 1e-9
    a_safe = np.where(small, 1.0, a)
    b_safe = np.where(small, 1.0, b)
    e = np.exp(-a_safe * Ts)
    c1 = np.where(small, Ts, (1 - e) / a_safe)
    c2 = np.where(small, Ts**2 / (2 * J), (Ts - (1 - e) / a_safe) / b_safe)
    c3 = np.where(small, 1.0, e)
    c4 = np.where(small, Ts / J, (1 - e) / b_safe)
    return c1, c2, c3, c4


def zoh_step(theta, omega, w, b, J, Ts):
    """One exact sample of ``J·ω̇ = w − b·ω`` (see :func:`zoh_coefficients`)."""
    c1, c2, c3, c4 = zoh_coefficients(b, J, Ts)
    return theta + c1 * omega + c2 * w, c3 * omega + c4 * w


_PARAM_NAMES = tuple(f.name for f in fields(ServoParameters))
_LOAD_NAMES = ("inertia_kgm2", "gravity_amplitude_Nm", "gravity_phase_rad")


@dataclass
class LoopConstants:
    """Constants of a batch of closed loops, arrays (B,).

    Attributes:
        kp, ki, kd: Gains, SI (duty/rad, duty/(rad·s), duty·s/rad).
        p: The servo parameters by name, arrays (B,), SI.
        J: Inertia at the output (load + armature), kg·m².
        kv: Output torque at stall per unit duty, N·m.
        be: Back-EMF damping at the output, N·m·s/rad.
        count_rad: One encoder count (the quantisation step of the measured position), rad.
        gA, gphi: Gravity torque ``gA·sin(θ + gphi)``, N·m and rad.
        Ts: Firmware sample period, s.
        coef_free, coef_limited: ZOH coefficients (:func:`zoh_coefficients`) with and without
            the back-EMF damping (the current limit removes it).
        derived: Products of the parameters :func:`loop_step` uses every sample, computed once
            by :func:`make_loop` (each as the sample would compute it, so the numbers are the
            same); filled in by ``__post_init__`` when not given.
    """

    kp: np.ndarray
    ki: np.ndarray
    kd: np.ndarray
    p: dict
    J: np.ndarray
    kv: np.ndarray
    be: np.ndarray
    count_rad: np.ndarray
    gA: np.ndarray
    gphi: np.ndarray
    Ts: float
    coef_free: tuple = ()
    coef_limited: tuple = ()
    derived: _Derived | None = None

    def __post_init__(self):
        if self.derived is None:
            self.derived = _derive(self)


@dataclass
class _Derived:
    """Per-batch constants of :func:`loop_step` (see :func:`_derive`). The thresholds are
    arrays (B,) of the numbers the formulas use: numpy compares and selects faster against
    an array than against a Python float, and the result is the same."""

    V: np.ndarray
    R: np.ndarray
    ktn: np.ndarray
    ilim: np.ndarray
    neg_ilim: np.ndarray
    t_lim: np.ndarray
    deadband: np.ndarray
    has_deadband: bool
    static: np.ndarray
    coul: np.ndarray
    coef_free: np.ndarray
    coef_limited: np.ndarray
    rest: np.ndarray
    """Rows J, viscous b, viscous b + back-EMF, R, current limit, limited torque, static and
    Coulomb friction: gathered at once for the columns whose velocity reverses."""
    Ts: np.ndarray
    one: np.ndarray
    neg_one: np.ndarray
    zero: np.ndarray
    at_rest: np.ndarray
    undamped: bool
    """Whether any column's damping (either regime) is below :func:`_time_to_rest`'s threshold."""


def _derive(c: LoopConstants) -> _Derived:
    p = c.p
    N, Kt, R, eta = p["gear_ratio"], p["torque_constant_Nm_A"], p["resistance_ohm"], p["gear_efficiency"]
    ilim = p["current_limit_A"]
    t_lim = eta * N * Kt * ilim  # the current-limited torque per sign, as the sample computes it
    db = p["pwm_deadband"]
    bv = p["viscous_friction_Nms_rad"]
    rest = np.stack([c.J, bv, bv + c.be, R, ilim, t_lim, p["static_friction_Nm"], p["coulomb_friction_Nm"]])
    full = lambda v: np.full(c.J.shape, v)  # noqa: E731
    return _Derived(p["supply_voltage_V"], R, Kt * N, ilim, -ilim, t_lim, db, bool(np.any(db > 0)), p["static_friction_Nm"],
                    p["coulomb_friction_Nm"], np.stack(c.coef_free) if c.coef_free else None,
                    np.stack(c.coef_limited) if c.coef_limited else None, rest,
                    full(c.Ts), full(1.0), full(-1.0), full(0.0), full(1e-12),
                    bool(np.any(bv * c.Ts / c.J < 1e-9) or np.any((bv + c.be) * c.Ts / c.J < 1e-9)))


def make_loop(params, load, gains, B: int | None = None) -> LoopConstants:
    P = params if isinstance(params, dict) else {n: getattr(params, n) for n in _PARAM_NAMES}
    L = load if isinstance(load, dict) else {n: getattr(load, n) for n in _LOAD_NAMES}
    kp, ki, kd = (np.asarray(g, dtype=float) for g in gains)
    if B is None:
        B = int(np.prod(np.broadcast_shapes(kp.shape, ki.shape, kd.shape, *[np.shape(P[n]) for n in _PARAM_NAMES],
                                            *[np.shape(L[n]) for n in _LOAD_NAMES]) or (1,)))
    kp, ki, kd = _broadcast(B, kp, ki, kd)
    p = dict(zip(_PARAM_NAMES, _broadcast(B, *[P[n] for n in _PARAM_NAMES])))
    Jl, gA, gphi = _broadcast(B, *[L[n] for n in _LOAD_NAMES])
    Ts = p["sample_period_s"]
    if not np.allclose(Ts, Ts[0]):
        raise ValueError("a batch must share one sample period")
    N, Kt, R, eta, V = p["gear_ratio"], p["torque_constant_Nm_A"], p["resistance_ohm"], p["gear_efficiency"], p["supply_voltage_V"]
    J = Jl + N**2 * p["rotor_inertia_kgm2"]
    be = eta * N**2 * Kt**2 / R
    Ts0 = float(Ts[0])
    b = p["viscous_friction_Nms_rad"]
    return LoopConstants(kp, ki, kd, p, J, eta * N * Kt * V / R, be, 2 * np.pi / p["encoder_counts"], gA, gphi, Ts0,
                 zoh_coefficients(b + be, J, Ts0), zoh_coefficients(b, J, Ts0))


def loop_step(c: LoopConstants, theta, omega, integ, e_prev, r, jitter=0.0, current=True):
    """One firmware sample of a batch of closed loops.

    Returns (theta, omega, integ, e) after the sample and (y, duty, current) during it
    (current None with ``current=False``: it feeds nothing back).

    Written for few numpy operations per sample (the tuner runs millions of samples): the
    constants come from :attr:`LoopConstants.derived`, a regime's selection (anti-windup,
    deadband, current limit, stiction) is skipped when no column is in it, and the velocity
    reversal is solved for the reversing columns only. Every number is the one the plain
    element-wise formulas give."""
    k = c.derived
    cr = c.count_rad
    y = np.rint((theta + jitter) / cr) * cr
    e = r - y
    d = (e - e_prev) / k.Ts
    integ_new = integ + e * k.Ts
    kpe, kdd = c.kp * e, c.kd * d
    u_raw = kpe + c.ki * integ_new + kdd
    u = np.minimum(np.maximum(u_raw, k.neg_one), k.one)
    # Conditional integration: hold the integrator while the duty saturates (u clipped, or
    # NaN, which the sign test rejects) the way the error pushes.
    windup = (u != u_raw) & (u_raw * e > k.zero)
    if np.count_nonzero(windup):
        integ = np.where(windup, integ, integ_new)
        u = np.minimum(np.maximum(kpe + c.ki * integ + kdd, k.neg_one), k.one)
    else:
        integ = integ_new
    u_eff = np.where(np.abs(u) < k.deadband, k.zero, u) if k.has_deadband else u
    Vu = k.V * u_eff
    i0 = (Vu - k.ktn * omega) / k.R
    limited = np.abs(i0) > k.ilim
    i = np.minimum(np.maximum(i0, k.neg_ilim), k.ilim) if current else None
    tau_g = c.gA * np.sin(theta + c.gphi)
    # Drive torque is affine in omega in each regime: w - b_reg * omega.
    kvu = c.kv * u_eff
    any_limited = np.count_nonzero(limited)
    w_drive = np.where(limited, k.t_lim * np.sign(i0), kvu) if any_limited else kvu
    s_om = np.sign(omega)
    moving = np.abs(omega) > k.at_rest
    net_at_rest = w_drive - tau_g  # on a body at rest there is no viscous or EMF term
    stuck = (np.abs(net_at_rest) <= k.static) > moving  # (booleans: a > b is a & ~b)
    w = net_at_rest - k.coul * np.where(moving, s_om, np.sign(net_at_rest))  # less Coulomb friction
    c1, c2, c3, c4 = np.where(limited, k.coef_limited, k.coef_free) if any_limited else k.coef_free
    th_new, om_new = theta + c1 * omega + c2 * w, c3 * omega + c4 * w
    # The velocity crosses zero within the sample: the body comes to rest there, then sticks
    # or sets off the other way, as the net drive at rest and static friction decide (friction
    # turns with the motion, so the rest of the sample is a second exact ZOH piece).
    reversed_ = moving & (np.sign(om_new) != s_om)
    if np.count_nonzero(reversed_):
        n = reversed_.nonzero()[0]
        J, bv, bfree, R, ilim, t_lim, static, coul = k.rest[:, n]
        om, wn = omega[n], w[n]
        b_reg = np.where(limited[n], bv, bfree)
        t_rest = _time_to_rest(om, wn, b_reg, J, c.Ts, k.undamped)
        i_rest = Vu[n] / R
        limited_rest = np.abs(i_rest) > ilim
        # The two ZOH pieces (to rest, then on) in one evaluation.
        z1, z2, y2, y4 = _zoh_two_pieces(b_reg, np.where(limited_rest, bv, bfree), J, t_rest, c.Ts - t_rest)
        th_rest = theta[n] + z1 * om + z2 * wn
        net_rest = np.where(limited_rest, t_lim * np.sign(i_rest), kvu[n]) - tau_g[n]
        sticks = np.abs(net_rest) <= static
        w_go = net_rest - coul * np.sign(net_rest)
        th_new[n] = np.where(sticks, th_rest, th_rest + y2 * w_go)
        om_new[n] = np.where(sticks, 0.0, y4 * w_go)
    if np.count_nonzero(stuck):
        om_new = np.where(stuck, k.zero, om_new)
        th_new = np.where(stuck, theta, th_new)
    return th_new, om_new, integ, e, y, u, i


def _zoh_two_pieces(b1, b2, J, t1, t2):
    """``c1, c2`` of :func:`zoh_coefficients` (b1, J, t1) and ``c2, c4`` of (b2, J, t2), the
    same operations on the two pieces side by side (the unused coefficients left out)."""
    b = np.concatenate((b1, b2))
    JJ = np.concatenate((J, J))
    t = np.concatenate((t1, t2))
    a = b / JJ
    small = a * t < 1e-9
    if np.count_nonzero(small):
        c1, c2, _, c4 = zoh_coefficients(b, JJ, t)
    else:
        one_e = 1 - np.exp(-a * t)
        c1 = one_e / a
        c2, c4 = (t - c1) / b, one_e / b
    m = len(b1)
    return c1[:m], c2[:m], c2[m:], c4[m:]


def _time_to_rest(omega, w, b, J, Ts, undamped_possible=True):
    """When ``J·ω' = w − b·ω`` brings ``ω`` from ``omega`` to 0 (where it does within a sample):
    ``ln(1 − ω₀·b/w)·J/b``, or ``−ω₀·J/w`` without damping; clipped to [0, Ts] (NaN: Ts).

    ``undamped_possible`` False: every ``b`` is known to be above the damping threshold (so
    b > 0); the velocity reverses only against the drive (ω₀·w < 0), so the logarithm's
    argument exceeds 1 and nothing divides by zero: no floating-point state to set aside."""
    if undamped_possible:
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.log(1.0 - omega * b / w) * J / b
            undamped = b * Ts / J < 1e-9
            if np.count_nonzero(undamped):
                t = np.where(undamped, -omega * J / w, t)
    else:
        t = np.log(1.0 - omega * b / w) * J / b
    t = t.clip(0.0, Ts)  # +inf -> Ts, -inf -> 0
    return np.where(np.isnan(t), Ts, t)


def settled_start(c: LoopConstants, command0):
    """Settled state before the step: (position, integrator). With integral action the
    integrator holds gravity at the command; without it the servo sags until Kp·e holds it."""
    hold = c.gA * np.sin(command0 + c.gphi) / c.kv  # duty that holds gravity
    has_i = c.ki > 0
    integ = np.where(has_i, hold / np.where(has_i, c.ki, 1.0), 0.0)
    sag = np.where(~has_i & (c.kp > 0), hold / np.where(c.kp > 0, c.kp, 1.0), 0.0)
    return command0 - sag, integ
