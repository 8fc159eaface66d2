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


def loop_step(c: LoopConstants, theta, omega, integ, e_prev, r, jitter=0.0):
    """One firmware sample of a batch of closed loops.

    Returns (theta, omega, integ, e) after the sample and (y, duty, current) during it."""
    p = c.p
    y = np.round((theta + jitter) / c.count_rad) * c.count_rad
    e = r - y
    d = (e - e_prev) / c.Ts
    integ_new = integ + e * c.Ts
    u_raw = c.kp * e + c.ki * integ_new + c.kd * d
    windup = (np.abs(u_raw) > 1.0) & (np.sign(u_raw) == np.sign(e))
    integ = np.where(windup, integ, integ_new)
    u = np.minimum(np.maximum(c.kp * e + c.ki * integ + c.kd * d, -1.0), 1.0)
    u_eff = np.where(np.abs(u) < p["pwm_deadband"], 0.0, u)
    N, Kt, R = p["gear_ratio"], p["torque_constant_Nm_A"], p["resistance_ohm"]
    i0 = (p["supply_voltage_V"] * u_eff - Kt * N * omega) / R
    limited = np.abs(i0) > p["current_limit_A"]
    i = np.minimum(np.maximum(i0, -p["current_limit_A"]), p["current_limit_A"])
    tau_g = c.gA * np.sin(theta + c.gphi)
    # Drive torque is affine in omega in each regime: w - b_reg * omega.
    w_drive = np.where(limited, p["gear_efficiency"] * N * Kt * p["current_limit_A"] * np.sign(i0), c.kv * u_eff)
    moving = np.abs(omega) > 1e-12
    net_at_rest = w_drive - tau_g  # on a body at rest there is no viscous or EMF term
    stuck = ~moving & (np.abs(net_at_rest) <= p["static_friction_Nm"])
    fric = np.where(moving, p["coulomb_friction_Nm"] * np.sign(omega), p["coulomb_friction_Nm"] * np.sign(net_at_rest))
    w = w_drive - tau_g - fric
    c1, c2, c3, c4 = (np.where(limited, cl, cf) for cl, cf in zip(c.coef_limited, c.coef_free))
    th_new, om_new = theta + c1 * omega + c2 * w, c3 * omega + c4 * w
    # The velocity crosses zero within the sample: the body comes to rest there, then sticks
    # or sets off the other way, as the net drive at rest and static friction decide (friction
    # turns with the motion, so the rest of the sample is a second exact ZOH piece).
    reversed_ = moving & (np.sign(om_new) != np.sign(omega))
    if np.any(reversed_):
        b_reg = np.where(limited, p["viscous_friction_Nms_rad"], p["viscous_friction_Nms_rad"] + c.be)
        t_rest = np.where(reversed_, _time_to_rest(omega, w, b_reg, c.J, c.Ts), c.Ts)
        z1, z2, _, _ = zoh_coefficients(b_reg, c.J, t_rest)
        th_rest = theta + z1 * omega + z2 * w
        i_rest = p["supply_voltage_V"] * u_eff / R
        limited_rest = np.abs(i_rest) > p["current_limit_A"]
        net_rest = np.where(limited_rest, p["gear_efficiency"] * N * Kt * p["current_limit_A"] * np.sign(i_rest), c.kv * u_eff) - tau_g
        sticks = np.abs(net_rest) <= p["static_friction_Nm"]
        w_go = net_rest - p["coulomb_friction_Nm"] * np.sign(net_rest)
        b_go = np.where(limited_rest, p["viscous_friction_Nms_rad"], p["viscous_friction_Nms_rad"] + c.be)
        _, y2, _, y4 = zoh_coefficients(b_go, c.J, c.Ts - t_rest)
        th_new = np.where(reversed_, np.where(sticks, th_rest, th_rest + y2 * w_go), th_new)
        om_new = np.where(reversed_, np.where(sticks, 0.0, y4 * w_go), om_new)
    om_new = np.where(stuck, 0.0, om_new)
    th_new = np.where(stuck, theta, th_new)
    return th_new, om_new, integ, e, y, u, i


def _time_to_rest(omega, w, b, J, Ts):
    """When ``J·ω' = w − b·ω`` brings ``ω`` from ``omega`` to 0 (where it does within a sample):
    ``ln(1 − ω₀·b/w)·J/b``, or ``−ω₀·J/w`` without damping; clipped to [0, Ts]."""
    with np.errstate(divide="ignore", invalid="ignore"):
        damped = np.log(1.0 - omega * b / w) * J / b
        undamped = -omega * J / w
    t = np.where(b * Ts / J < 1e-9, undamped, damped)
    return np.clip(np.nan_to_num(t, nan=Ts, posinf=Ts, neginf=0.0), 0.0, Ts)


def settled_start(c: LoopConstants, command0):
    """Settled state before the step: (position, integrator). With integral action the
    integrator holds gravity at the command; without it the servo sags until Kp·e holds it."""
    hold = c.gA * np.sin(command0 + c.gphi) / c.kv  # duty that holds gravity
    has_i = c.ki > 0
    integ = np.where(has_i, hold / np.where(has_i, c.ki, 1.0), 0.0)
    sag = np.where(~has_i & (c.kp > 0), hold / np.where(c.kp > 0, c.kp, 1.0), 0.0)
    return command0 - sag, integ
