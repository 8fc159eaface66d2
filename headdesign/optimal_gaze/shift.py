"""Minimum-energy gaze shifts on LBIN (seed 002, Sec. 4, Eq. 20-30): the two-point boundary
value problem of Pontryagin's principle, solved by :func:`scipy.integrate.solve_bvp` in place of
COMSOL, and the initial value problem (Eq. 30) that replays a torque history.

The problem: from fixating C at rest to fixating D at rest in the unit time interval,
minimising ``∫₀¹ ½|T|² dt`` (Eq. 21) subject to the Euler-Lagrange equations with ``τ = Mᵀ T``.
With the covariant acceleration ``a = Θ̈ + Γ(Θ̇, Θ̇)`` the dynamics are ``G a = Mᵀ T``; the least
torque that gives ``a`` is ``T = ¼ M a`` (``MᵀM = 4G``), so ``½|T|² = ⅛ aᵀ G a``. The Hamiltonian
(Eq. 24, 26) with costates ``Λ1`` (of Θ) and ``Λ2`` (of Θ̇) is maximised by ``a = 4 G⁻¹ Λ2``
(Eq. 27-28: ``T = M G⁻¹ Λ2``, ``τ = 4 Λ2``), which leaves

    H* = Λ1·Θ̇ + 2 Λ2ᵀ G⁻¹ Λ2 − Λ2·Γ(Θ̇, Θ̇),
    Θ̈ = 4 G⁻¹ Λ2 − Γ(Θ̇, Θ̇),   Λ̇1 = −∂H*/∂Θ,   Λ̇2 = −Λ1 + 2 Λ2ᵢ Γⁱ_jk Θ̇_k,

twelve first-order equations with the twelve conditions Θ(0) = Θ_C, Θ(1) = Θ_D, Θ̇(0) = Θ̇(1) =
0 (Eq. 29). ``∂H*/∂Θ`` (which holds the metric's second derivatives) is taken by central
differences of H*; everything else is exact (the Christoffel symbols by the complex step). The
cost is a thirteenth state, integrated with the same collocation. solve_bvp's Newton iteration
is given the right-hand side's Jacobian (:func:`_rhs_jac`) and the boundary conditions' (they
are linear) in place of its own forward differences: the same solution, for a fraction of the cost.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .lbin import Chart, Model, PaperChart, angular_velocity_matrix


def _inv(G):
    return np.moveaxis(np.linalg.inv(np.moveaxis(G, (0, 1), (-2, -1))), (-2, -1), (0, 1))


@dataclass
class GazeShift:
    """One optimal gaze shift (see the module docstring)."""

    C: np.ndarray
    D: np.ndarray
    chart: Chart
    x0: np.ndarray
    x1: np.ndarray
    sol: object = field(repr=False)
    """solve_bvp's solution: ``sol.sol(t)`` -> (13, n): Θ, Θ̇, Λ1, Λ2, cost so far."""
    cost: float = 0.0
    nodes: int = 0

    @property
    def model(self) -> Model:
        return Model(self.chart)

    def state(self, t):
        y = self.sol.sol(np.atleast_1d(np.asarray(t, float)))
        return y[0:3], y[3:6], y[6:9], y[9:12]

    def torque(self, t) -> np.ndarray:
        """T(t) (6, n): Eq. 28, ``T = M G⁻¹ Λ2``."""
        x, _, _, L2 = self.state(t)
        q, J = self.chart.q_dq(x)
        Gi = _inv(np.einsum("ai...,aj...->ij...", J, J))
        return np.einsum("ai...,i...->a...", angular_velocity_matrix(q, J), np.einsum("ij...,j...->i...", Gi, L2))

    @property
    def T0(self) -> np.ndarray:
        return self.torque(0.0)[:, 0]

    @property
    def T1(self) -> np.ndarray:
        return self.torque(1.0)[:, 0]

    def linearity_error(self, samples: int = 1001) -> float:
        """``max_t |T(t) − T(0)(1 − 2t)| / max_t |T(t)|`` (Euclidean norms of the 6-vector)."""
        t = np.linspace(0.0, 1.0, samples)
        T = self.torque(t)
        lin = self.T0[:, None] * (1 - 2 * t)
        return float(np.max(np.linalg.norm(T - lin, axis=0)) / np.max(np.linalg.norm(T, axis=0)))


def _guess(model: Model, x0, x1, t):
    """The smoothstep between the ends, its costates from the same equations."""
    s, ds, dds = 3 * t**2 - 2 * t**3, 6 * t - 6 * t**2, 6 - 12 * t
    d = (x1 - x0)[:, None]
    x, dx, ddx = x0[:, None] + d * s, d * ds, d * dds
    _, G, Gi, Gam = model.connection(x)
    a = ddx + np.einsum("ijk...,j...,k...->i...", Gam, dx, dx)
    L2 = 0.25 * np.einsum("ij...,j...->i...", G, a)
    dL2 = np.gradient(L2, t, axis=1)
    L1 = -dL2 + 2 * np.einsum("i...,ijk...,k...->j...", L2, Gam, dx)
    half_T2 = 2 * np.einsum("i...,ij...,j...->...", L2, Gi, L2)  # ½|T|² = 2 Λ2ᵀ G⁻¹ Λ2
    cost = np.concatenate(([0.0], np.cumsum(np.diff(t) * 0.5 * (half_T2[1:] + half_T2[:-1]))))
    return np.vstack((x, dx, L1, L2, cost[None]))


def _h_terms(Gi, Gam, dx, L1, L2):
    """H* (Eq. 26 at the optimal control) from G⁻¹ and Γ at the point."""
    return (np.einsum("i...,i...->...", L1, dx) + 2 * np.einsum("i...,ij...,j...->...", L2, Gi, L2)
            - np.einsum("i...,ijk...,j...,k...->...", L2, Gam, dx, dx))


def _hamiltonian(model: Model, x, dx, L1, L2):
    _, _, Gi, Gam = model.connection(x)
    return _h_terms(Gi, Gam, dx, L1, L2)


def _rhs(model: Model, h: float):
    # ∂H*/∂Θ by central differences: the six shifted points, in one vectorized call with the point itself
    steps = np.concatenate((np.zeros((3, 1)), np.eye(3), -np.eye(3)), axis=1) * h  # (3, 7)

    def f(t, y):
        x, dx, L1, L2 = y[0:3], y[3:6], y[6:9], y[9:12]
        _, _, Gi_all, Gam_all = model.connection(x[:, None] + steps[..., None])
        Gi, Gam = Gi_all[:, :, 0], Gam_all[:, :, :, 0]
        ddx = 4 * np.einsum("ij...,j...->i...", Gi, L2) - np.einsum("ijk...,j...,k...->i...", Gam, dx, dx)
        Hs = _h_terms(Gi_all[:, :, 1:], Gam_all[:, :, :, 1:], dx[:, None], L1[:, None], L2[:, None])  # (6, m)
        dH = (Hs[:3] - Hs[3:]) / (2 * h)
        dL2 = -L1 + 2 * np.einsum("i...,ijk...,k...->j...", L2, Gam, dx)
        cost = 2 * np.einsum("i...,ij...,j...->...", L2, Gi, L2)
        return np.vstack((dx, ddx, -dH, dL2, cost[None]))
    return f


JAC_STEP = 1e-4
"""The step of the differences in :func:`_rhs_jac` (about eps^¼: the second differences there
are then good to ~1e-8, as solve_bvp's own forward differences are)."""


def _rhs_jac(model: Model, h: float = JAC_STEP):
    """``∂f/∂y`` (13, 13, m) of :func:`_rhs` for solve_bvp's Newton iteration (its ``fun_jac``).
    The right-hand side is polynomial in (Θ̇, Λ1, Λ2) with coefficients G⁻¹(Θ), Γ(Θ) and their
    derivatives, so those columns are exact given the coefficients; the coefficients' Θ-derivatives
    are central differences, the Hessian of H* (the Θ-columns of ∂H*/∂Θ) second differences: 19
    points, one vectorized evaluation, in place of the 13 right-hand sides (7 points each) of
    solve_bvp's forward differences."""
    E = np.eye(3)
    pairs = [(0, 1), (0, 2), (1, 2)]
    mixed = [sa * E[a] + sb * E[b] for a, b in pairs for sa, sb in ((1, 1), (1, -1), (-1, 1), (-1, -1))]
    steps = np.column_stack((np.zeros(3), E, -E, *mixed)) * h  # (3, 19): centre, +e_l, −e_l, the 12 diagonals

    def jac(t, y):
        x, v, L2 = y[0:3], y[3:6], y[9:12]
        m = y.shape[1]
        _, _, Gi_all, Gam_all = model.connection(x[:, None] + steps[..., None])
        Gi, Gam = Gi_all[:, :, 0], Gam_all[:, :, :, 0]
        dGi = (Gi_all[:, :, 1:4] - Gi_all[:, :, 4:7]) / (2 * h)  # [i, j, l]: ∂_l G⁻¹_ij
        dGam = (Gam_all[:, :, :, 1:4] - Gam_all[:, :, :, 4:7]) / (2 * h)  # [i, j, k, l]: ∂_l Γ^i_jk
        # the part of H* that depends on Θ, at every point, for its Hessian
        Hx = (2 * np.einsum("i...,ij...,j...->...", L2[:, None], Gi_all, L2[:, None])
              - np.einsum("i...,ijk...,j...,k...->...", L2[:, None], Gam_all, v[:, None], v[:, None]))  # (19, m)
        Hxx = np.empty((3, 3, m))
        for l in range(3):
            Hxx[l, l] = (Hx[1 + l] - 2 * Hx[0] + Hx[4 + l]) / h**2
        for n, (a, b) in enumerate(pairs):
            pp, pm, mp, mm = Hx[7 + 4 * n:11 + 4 * n]
            Hxx[a, b] = Hxx[b, a] = (pp - pm - mp + mm) / (4 * h**2)
        I = np.broadcast_to(np.eye(3)[..., None], (3, 3, m))
        Gam_s = Gam + np.swapaxes(Gam, 1, 2)
        J = np.zeros((13, 13, m))
        J[0:3, 3:6] = I
        # Θ̈ = 4 G⁻¹ Λ2 − Γ(Θ̇, Θ̇)
        J[3:6, 0:3] = 4 * np.einsum("ijl...,j...->il...", dGi, L2) - np.einsum("ijkl...,j...,k...->il...", dGam, v, v)
        J[3:6, 3:6] = -np.einsum("imk...,k...->im...", Gam_s, v)
        J[3:6, 9:12] = 4 * Gi
        # Λ̇1 = −∂H*/∂Θ
        J[6:9, 0:3] = -Hxx
        J[6:9, 3:6] = np.einsum("i...,imkl...,k...->lm...", L2, dGam + np.swapaxes(dGam, 1, 2), v)
        J[6:9, 9:12] = (-2 * np.einsum("jkl...,k...->lj...", dGi + np.swapaxes(dGi, 0, 1), L2)
                        + np.einsum("ijkl...,j...,k...->li...", dGam, v, v))
        # Λ̇2 = −Λ1 + 2 Λ2ᵢ Γⁱ_jk Θ̇_k
        J[9:12, 0:3] = 2 * np.einsum("i...,ijkl...,k...->jl...", L2, dGam, v)
        J[9:12, 3:6] = 2 * np.einsum("i...,ijk...->jk...", L2, Gam)
        J[9:12, 6:9] = -I
        J[9:12, 9:12] = 2 * np.einsum("ijk...,k...->ji...", Gam, v)
        # the cost's rate 2 Λ2ᵀ G⁻¹ Λ2
        J[12, 0:3] = 2 * np.einsum("i...,ijl...,j...->l...", L2, dGi, L2)
        J[12, 9:12] = 2 * np.einsum("jk...,k...->j...", Gi + np.swapaxes(Gi, 0, 1), L2)
        return J
    return jac


def _bc_jac():
    """The boundary conditions' Jacobians (constant: they are linear)."""
    a, b = np.zeros((13, 13)), np.zeros((13, 13))
    a[0:6, 0:6] = np.eye(6)
    b[6:12, 0:6] = np.eye(6)
    a[12, 12] = 1.0
    return lambda ya, yb: (a, b)


def solve_shift(C, D, chart: Chart | None = None, tol: float = 1e-7, nodes: int = 41, max_nodes: int = 20000,
                fd_step: float = 1e-5) -> GazeShift:
    """The optimal gaze shift from fixating ``C`` to fixating ``D`` (eye separations, Fig. 2).

    Args:
        C, D: The fixation points before and after.
        chart: The coordinates the BVP is posed in (the paper's by default).
        tol: solve_bvp's tolerance on the collocation residual.
        nodes: The initial mesh.

    Raises:
        ValueError: the BVP did not converge (its message says why).
    """
    from .._shared import once

    chart = chart or PaperChart()
    C, D = np.asarray(C, float), np.asarray(D, float)
    # The shift is posed on the unit interval (a duration only rescales time): one solve per
    # run for each pair of points, whichever study or motion asks for it first.
    key = (type(chart).__name__, tuple(C.tolist()), tuple(D.tolist()), tol, nodes, max_nodes, fd_step)
    return once("gaze_shift", key, lambda: _solve_shift(C, D, chart, tol, nodes, max_nodes, fd_step))


def _solve_shift(C, D, chart, tol, nodes, max_nodes, fd_step) -> GazeShift:
    from scipy.integrate import solve_bvp

    model = Model(chart)
    x0, x1 = chart.from_point(C), chart.from_point(D)

    def bc(ya, yb):
        return np.concatenate((ya[0:3] - x0, ya[3:6], yb[0:3] - x1, yb[3:6], ya[12:13]))

    t = np.linspace(0.0, 1.0, nodes)
    sol = solve_bvp(_rhs(model, fd_step), bc, t, _guess(model, x0, x1, t), tol=tol, max_nodes=max_nodes,
                    fun_jac=_rhs_jac(model), bc_jac=_bc_jac())
    if not sol.success:
        raise ValueError(f"the gaze shift {C.tolist()} -> {D.tolist()} did not converge: {sol.message}")
    return GazeShift(C, D, chart, x0, x1, sol, float(sol.y[12, -1]), int(sol.x.size))


def replay(C, torque, chart: Chart | None = None, rtol: float = 1e-10, atol: float = 1e-12):
    """Eq. 30: the eye pair at rest fixating ``C``, driven by ``torque(t)`` (a 6-vector, the
    inertial frame) over the unit interval; returns (t, Θ(t), Θ̇(t)) of
    :func:`scipy.integrate.solve_ivp` (DOP853) as a dense solution's samples, and the pair's
    final quaternions: ``(solution, q(1))``."""
    from scipy.integrate import solve_ivp

    chart = chart or PaperChart()
    model = Model(chart)
    x0 = chart.from_point(np.asarray(C, float))

    def f(t, y):
        x, dx = y[:3], y[3:]
        q, J = chart.q_dq(x)
        tau = angular_velocity_matrix(q, J).T @ np.asarray(torque(t), float)
        return np.concatenate((dx, model.acceleration(x, dx, tau, J)))

    sol = solve_ivp(f, (0.0, 1.0), np.concatenate((x0, np.zeros(3))), method="DOP853", rtol=rtol, atol=atol, dense_output=True)
    if not sol.success:
        raise ValueError(f"the replay from {np.asarray(C).tolist()} failed: {sol.message}")
    return sol, chart.q(sol.y[:3, -1])
