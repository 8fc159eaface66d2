"""Tait-Bryan angles, the pan-tilt gimbal, the torque transformer (seed 002, Sec. 7-8,
Eq. 43-65), and the false torsion of gimbals against Listing's law.

**Axes, as the paper's own equations fix them.** Eq. 53 (the pan-tilt quaternion) and Eq. 49
(M_TB, whose columns are the joint axes in the inertial frame) agree on one composition:
``q = q_y(φ1) • q_x(φ2) • q_z(φ3)`` — the outer joint turns about the inertial y-axis, the
middle about x as the outer joint carries it, the axial joint about the gaze z. Eq. 43 as
extracted is not self-consistent (its first component repeats sin φ2/2 for sin φ3/2, its second
cos φ2/2 for cos φ3/2, its third carries an extra cos φ2/2 factor); the quaternion here is the
product above, which is Eq. 53 at φ3 = 0 and gives Eq. 49 exactly.

In Fig. 2's frame y is the line between the eyes (x is up): the paper's "pan" φ1 about y is an
elevation and its "tilt" φ2 an azimuth about the turned vertical — physically the Helmholtz
order (interocular axis outer), the BBCPD's (common tilt outer, each pan inner). The classical
Fick order (vertical axis outer) is ``q_x(φ1) • q_y(φ2)``. Both are here.

**M_FG.** As printed, ``[[0, 1], [1, 0], [0, 0]]`` is the pan-tilt's M at φ1 = 0 only: the
inner axis turns with the outer joint, ``(cos φ1, 0, −sin φ1)``. Hence ``τ_φ1 = T_y`` but
``τ_φ2 = cos φ1 T_x − sin φ1 T_z``, not T_x (Eq. 61). The metric is ¼·I either way (the columns
stay orthonormal), so Eq. 58 holds: ``φ̈ = 4 τ``. The torque transformer (Eq. 64) therefore gives
the joints' generalized torques (what the motors apply), ``τ_FG = F_TB + H_TB M_TBᵀ T``; the
paper's ``T_FG = (T2, T1)`` equals them only at φ1 = 0.
"""

from __future__ import annotations

import math

import numpy as np

from .lbin import gaze, listing, qconj, qmul, rot


def _axis_q(axis: int, angle):
    c, s = np.cos(angle / 2), np.sin(angle / 2)
    q = [c, 0 * c, 0 * c, 0 * c]
    q[1 + axis] = s
    return np.array(q)


def tb_quaternion(phi) -> np.ndarray:
    """The Tait-Bryan quaternion ``q_y(φ1) • q_x(φ2) • q_z(φ3)`` (Eq. 43, decided: see the module
    docstring)."""
    p1, p2, p3 = phi
    return qmul(qmul(_axis_q(1, p1), _axis_q(0, p2)), _axis_q(2, p3))


def M_TB(phi) -> np.ndarray:
    """Eq. 49: the joint axes in the inertial frame (ω = M_TB φ̇)."""
    p1, p2, _ = phi
    return np.array([[0.0, math.cos(p1), math.cos(p2) * math.sin(p1)],
                     [1.0, 0.0, -math.sin(p2)],
                     [0.0, -math.sin(p1), math.cos(p1) * math.cos(p2)]])


def G_TB(phi) -> np.ndarray:
    """Eq. 45: ``¼ M_TBᵀ M_TB``."""
    s = math.sin(phi[1])
    return 0.25 * np.array([[1.0, 0.0, -s], [0.0, 1.0, 0.0], [-s, 0.0, 1.0]])


def tb_acceleration(phi, dphi, tau) -> np.ndarray:
    """Eq. 46-47: φ̈ of the free eye (inertia ¼) under generalized torques τ."""
    p2 = phi[1]
    d1, d2, d3 = dphi
    sec, tan = 1 / math.cos(p2), math.tan(p2)
    dd1 = (tan * d1 + sec * d3) * d2 + 4 * sec**2 * (tau[0] + math.sin(p2) * tau[2])
    dd3 = (sec * d1 + tan * d3) * d2 + 4 * sec**2 * (math.sin(p2) * tau[0] + tau[2])
    dd2 = -math.cos(p2) * d1 * d3 + 4 * tau[1]
    return np.array([dd1, dd2, dd3])


def M_FG(phi1: float) -> np.ndarray:
    """The pan-tilt's M, decided (the printed one is this at φ1 = 0)."""
    return np.array([[0.0, math.cos(phi1)], [1.0, 0.0], [0.0, -math.sin(phi1)]])


def fick_acceleration(tau) -> np.ndarray:
    """Eq. 58: ``¼ φ̈ = τ`` (the metric of the pan-tilt is ¼·I)."""
    return 4 * np.asarray(tau, float)


def transformer(phi, dphi, dphi3: float, T) -> np.ndarray:
    """Eq. 64: the pan-tilt joints' torques that make (φ1, φ2) follow the free eye driven by
    the external torque T (3,), ``τ_FG = F_TB + H_TB M_TBᵀ T`` (φ = (φ1, φ2, φ3) of the eye)."""
    p2 = phi[1]
    d1, d2 = dphi[0], dphi[1]
    sec, tan = 1 / math.cos(p2), math.tan(p2)
    F = 0.25 * np.array([tan * d1 * d2 + sec * dphi3 * d2, -math.cos(p2) * d1 * dphi3])
    H = np.array([[sec**2, 0.0, sec**2 * math.sin(p2)], [0.0, 1.0, 0.0]])
    return F + H @ M_TB(phi).T @ np.asarray(T, float)


def phi3_listing(phi1, phi2):
    """Eq. 50: the axial angle Listing's law gives, ``tan(φ3/2) = tan(φ1/2) tan(φ2/2)``."""
    return 2 * np.arctan(np.tan(phi1 / 2) * np.tan(phi2 / 2))


def dphi3_listing(phi1, phi2, d1, d2):
    """Eq. 65: φ̇3 on LIST from the pan and tilt and their rates."""
    t1, t2 = math.tan(phi1 / 2), math.tan(phi2 / 2)
    den = 1 + t1**2 * t2**2
    return (t1 / math.cos(phi2 / 2) ** 2 * d2 + t2 / math.cos(phi1 / 2) ** 2 * d1) / den


# --------------------------------------------------------------------------------------------
def false_torsion_rad(order: str, g) -> float:
    """The roll a roll-free gimbal's camera has about its gaze ``g``, against Listing's law's
    orientation for the same gaze (signed, rad): the angle of ``R_Listingᵀ R_gimbal``, a
    rotation about the primary axis z."""
    d = qmul(qconj(listing(np.asarray(g, float))), gimbal_for_gaze(order, g))
    return float(2 * math.atan2(d[3], d[0]))


def torsion_map(order: str, limit_deg: float = 30.0, n: int = 25):
    """False torsion (deg) over a grid of gaze directions within ±limit of the primary position
    (azimuth and elevation of the gaze vector itself, so both gimbals are compared on the same
    gazes): (az_deg, el_deg, torsion_deg (n, n))."""
    a = np.linspace(-limit_deg, limit_deg, n)
    out = np.empty((n, n))
    for i, az in enumerate(a):
        for j, el in enumerate(a):
            out[i, j] = math.degrees(false_torsion_rad(order, gaze_of(math.radians(az), math.radians(el))))
    return a, a, out


def gaze_of(azimuth, elevation) -> np.ndarray:
    """The unit gaze of a direction given by its azimuth (towards +y) and elevation (towards
    +x), measured as longitude and latitude about the vertical x."""
    return np.array([math.sin(elevation), math.cos(elevation) * math.sin(azimuth), math.cos(elevation) * math.cos(azimuth)])


def gimbal_for_gaze(order: str, g) -> np.ndarray:
    """The roll-free gimbal's quaternion whose gaze is ``g`` (the gimbal's inverse kinematics)."""
    gx, gy, gz = g
    if order == "fick":
        # R_x(a) R_y(e) z = R_x(a) (sin e, 0, cos e) = (sin e, -sin a cos e, cos a cos e)
        e = math.asin(max(-1.0, min(1.0, gx)))
        a = math.atan2(-gy, gz)
        q = qmul(_axis_q(0, a), _axis_q(1, e))
    elif order == "helmholtz":
        # R_y(e) R_x(a) z = R_y(e) (0, -sin a, cos a) = (cos a sin e, -sin a, cos a cos e)
        a = math.asin(max(-1.0, min(1.0, -gy)))
        e = math.atan2(gx, gz)
        q = qmul(_axis_q(1, e), _axis_q(0, a))
    else:
        raise ValueError(f"order: fick or helmholtz, got {order!r}")
    assert np.allclose(rot(q)[:, 2], g, atol=1e-9)
    return q


# --------------------------------------------------------------------------------------------
def free_eye_replay(shift, eye: str) -> dict:
    """Example 6's claim, measured: one eye alone, free on SO(3) (inertia ¼: ``¼ ω̇ = T``),
    driven by its part of the LBIN optimal torque from the same start at rest. Returns the
    largest angle between its gaze and the LBIN eye's over the shift and at the end (deg),
    and its largest axial rotation off Listing's law (deg, ``2 asin|q3|``); and the same eye
    driven by the whole torque the constrained motion needs (``¼ ω̇`` of the LBIN eye,
    reactions of the coplanarity included), which must follow to the integration's accuracy."""
    from scipy.integrate import solve_ivp

    from .lbin import qmul as _qmul

    sl, ts = (slice(0, 4), slice(0, 3)) if eye == "left" else (slice(4, 8), slice(3, 6))
    chart, model = shift.chart, shift.model
    q0 = chart.q(shift.x0)[sl]

    def whole(t):
        x, dx, _, L2 = shift.state(t)
        x, dx, L2 = x[:, 0], dx[:, 0], L2[:, 0]
        ddx = 4 * np.linalg.solve(model.G(x), L2) - np.einsum("ijk,j,k->i", model.christoffel(x), dx, dx)
        return 0.25 * (model.M(x) @ ddx + _dM(model, x, dx) @ dx)[ts]

    out = {}
    t = np.linspace(0, 1, 101)
    x_ref = shift.state(t)[0]
    g_ref = gaze(chart.q(x_ref)[sl])
    for name, torque in (("optimal_torque", lambda tt: shift.torque(tt)[ts, 0]), ("with_reactions", whole)):
        def f(tt, y, torque=torque):
            return np.concatenate((0.5 * _qmul(np.concatenate(([0.0], y[4:])), y[:4]), 4 * torque(tt)))

        sol = solve_ivp(f, (0.0, 1.0), np.concatenate((q0, np.zeros(3))), method="DOP853", rtol=1e-11, atol=1e-12, dense_output=True)
        q = sol.sol(t)[:4]
        ang = np.degrees(np.arccos(np.clip(np.sum(gaze(q) * g_ref, axis=0), -1, 1)))
        out[name] = {"max_gaze_deviation_deg": float(ang.max()), "final_gaze_deviation_deg": float(ang[-1]),
                     "max_torsion_deg": float(np.degrees(2 * np.arcsin(np.max(np.abs(q[3]) / np.linalg.norm(q, axis=0)))))}
    return out


def _dM(model, x, dx, h: float = 1e-6) -> np.ndarray:
    """dM/dt along (x, ẋ) by central differences."""
    return (model.M(x + h * dx) - model.M(x - h * dx)) / (2 * h)
