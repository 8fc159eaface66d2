"""The independent check of :mod:`headdesign.optimal_gaze.shift`: the same optimal control
problem by direct transcription, in the other chart, with no costates.

The trajectory is a polynomial in the plane chart (:class:`~headdesign.optimal_gaze.lbin.PlaneChart`)
that meets the end conditions by construction, ``Ψ(t) = Ψ_C + (Ψ_D − Ψ_C)(3t² − 2t³) + t²(1 − t)²
p(t)`` with ``p`` a Legendre series, and the cost ``∫ ½|T|² = ∫ ⅛ |P q̈|²`` — the quaternions'
acceleration in R⁸ projected on LBIN's tangent space (the covariant acceleration; ``P = J (JᵀJ)⁻¹
Jᵀ``) — is summed by Gauss-Legendre quadrature and minimised by
:func:`scipy.optimize.least_squares` over p's coefficients. ``q̈ = J Ψ̈ + (dJ/dt) Ψ̇`` with
``dJ/dt`` by the complex step. The torque is read off the same projection:
``T_eye = ½ vec((P q̈)_eye • q_eye*)``. Nothing of the BVP's machinery (Hamiltonian, Christoffel
symbols, solve_bvp, the paper's chart) is used.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .lbin import PlaneChart, qconj, qmul


def _basis(degree: int, t: np.ndarray):
    """Values, first and second derivatives (k, n) of ``b(t) L_k(2t−1)``, ``b = t²(1−t)²``, k <
    degree (the Legendre factor evaluated as a Legendre series: well conditioned)."""
    from numpy.polynomial import Legendre, Polynomial

    b = Polynomial([0.0, 0.0, 1.0, -2.0, 1.0])
    b0, b1, b2 = b(t), b.deriv(1)(t), b.deriv(2)(t)
    out = [[], [], []]
    for k in range(degree):
        L = Legendre.basis(k, domain=[0.0, 1.0])
        l0, l1, l2 = L(t), L.deriv(1)(t), L.deriv(2)(t)
        out[0].append(b0 * l0)
        out[1].append(b1 * l0 + b0 * l1)
        out[2].append(b2 * l0 + 2 * b1 * l1 + b0 * l2)
    return [np.array(o) for o in out]


@dataclass
class Transcribed:
    C: np.ndarray
    D: np.ndarray
    coefficients: np.ndarray
    cost: float
    T0: np.ndarray
    T1: np.ndarray
    degree: int


def _curve(psi0, psi1, c, t, B):
    """Ψ, Ψ̇, Ψ̈ (3, n) at times t of the polynomial with coefficients c (3, degree)."""
    b0, b1, b2 = B
    d = (psi1 - psi0)[:, None]
    return (psi0[:, None] + d * (3 * t**2 - 2 * t**3) + c @ b0, d * (6 * t - 6 * t**2) + c @ b1, d * (6 - 12 * t) + c @ b2)


def _accel(chart, psi, dpsi, ddpsi, h=1e-30):
    """q, J, the tangential part of q̈ (8, n)."""
    J = chart.dq(psi)
    dJ = chart.dq(psi + 1j * h * dpsi).imag / h  # d/dt J along the curve
    qdd = np.einsum("ai...,i...->a...", J, ddpsi) + np.einsum("ai...,i...->a...", dJ, dpsi)
    G = np.einsum("ai...,aj...->ij...", J, J)
    Jt_qdd = np.einsum("ai...,a...->i...", J, qdd)
    coef = np.linalg.solve(np.moveaxis(G, (0, 1), (-2, -1)), np.moveaxis(Jt_qdd, 0, -1)[..., None])[..., 0]
    return chart.q(psi), np.einsum("ai...,i...->a...", J, np.moveaxis(coef, -1, 0))


def _torque(q, tangent_acc):
    out = [0.5 * qmul(tangent_acc[s], qconj(q[s]))[1:] for s in (slice(0, 4), slice(4, 8))]
    return np.concatenate(out, axis=0)


def transcribe(C, D, degree: int = 18, quadrature: int = 60) -> Transcribed:
    """The optimal gaze shift C -> D by direct transcription (see the module docstring)."""
    from scipy.optimize import least_squares

    chart = PlaneChart()
    psi0, psi1 = chart.from_point(C), chart.from_point(D)
    xg, wg = np.polynomial.legendre.leggauss(quadrature)
    t, w = (xg + 1) / 2, wg / 2
    B = _basis(degree, t)
    ends = np.array([0.0, 1.0])
    Be = _basis(degree, ends)

    def residual(c):
        psi, dpsi, ddpsi = _curve(psi0, psi1, c.reshape(3, degree), t, B)
        _, a = _accel(chart, psi, dpsi, ddpsi)
        return (np.sqrt(w / 8) * a).ravel()

    sol = least_squares(residual, np.zeros(3 * degree), jac="3-point", method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=20000)
    c = sol.x.reshape(3, degree)
    psi, dpsi, ddpsi = _curve(psi0, psi1, c, ends, Be)
    q, a = _accel(chart, psi, dpsi, ddpsi)
    T = _torque(q, a)
    return Transcribed(np.asarray(C, float), np.asarray(D, float), c, float(np.sum(sol.fun**2)), T[:, 0], T[:, 1], degree)
