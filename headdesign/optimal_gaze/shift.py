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
cost is a thirteenth state, integrated with the same collocation.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .lbin import Chart, Model, PaperChart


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
        m = self.model
        return np.einsum("ai...,i...->a...", m.M(x), np.einsum("ij...,j...->i...", _inv(m.G(x)), L2))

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
    Gam = model.christoffel(x)
    a = ddx + np.einsum("ijk...,j...,k...->i...", Gam, dx, dx)
    L2 = 0.25 * np.einsum("ij...,j...->i...", model.G(x), a)
    dL2 = np.gradient(L2, t, axis=1)
    L1 = -dL2 + 2 * np.einsum("i...,ijk...,k...->j...", L2, Gam, dx)
    half_T2 = _half_T2(model, x, L2)
    cost = np.concatenate(([0.0], np.cumsum(np.diff(t) * 0.5 * (half_T2[1:] + half_T2[:-1]))))
    return np.vstack((x, dx, L1, L2, cost[None]))


def _half_T2(model: Model, x, L2):
    """½|T|² = 2 Λ2ᵀ G⁻¹ Λ2."""
    return 2 * np.einsum("i...,ij...,j...->...", L2, _inv(model.G(x)), L2)


def _hamiltonian(model: Model, x, dx, L1, L2):
    Gam = model.christoffel(x)
    return (np.einsum("i...,i...->...", L1, dx) + _half_T2(model, x, L2)
            - np.einsum("i...,ijk...,j...,k...->...", L2, Gam, dx, dx))


def _rhs(model: Model, h: float):
    def f(t, y):
        x, dx, L1, L2 = y[0:3], y[3:6], y[6:9], y[9:12]
        Gam = model.christoffel(x)
        Gi = _inv(model.G(x))
        ddx = 4 * np.einsum("ij...,j...->i...", Gi, L2) - np.einsum("ijk...,j...,k...->i...", Gam, dx, dx)
        # ∂H*/∂Θ by central differences, the six shifted points in one vectorized call
        steps = np.concatenate((np.eye(3), -np.eye(3)), axis=1) * h  # (3, 6)
        X = x[:, None] + steps[..., None]
        Hs = _hamiltonian(model, X, dx[:, None], L1[:, None], L2[:, None])  # (6, m)
        dH = (Hs[:3] - Hs[3:]) / (2 * h)
        dL2 = -L1 + 2 * np.einsum("i...,ijk...,k...->j...", L2, Gam, dx)
        cost = 2 * np.einsum("i...,ij...,j...->...", L2, Gi, L2)
        return np.vstack((dx, ddx, -dH, dL2, cost[None]))
    return f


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
    from scipy.integrate import solve_bvp

    chart = chart or PaperChart()
    model = Model(chart)
    C, D = np.asarray(C, float), np.asarray(D, float)
    x0, x1 = chart.from_point(C), chart.from_point(D)

    def bc(ya, yb):
        return np.concatenate((ya[0:3] - x0, ya[3:6], yb[0:3] - x1, yb[3:6], ya[12:13]))

    t = np.linspace(0.0, 1.0, nodes)
    sol = solve_bvp(_rhs(model, fd_step), bc, t, _guess(model, x0, x1, t), tol=tol, max_nodes=max_nodes)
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
        tau = model.M(x).T @ np.asarray(torque(t), float)
        return np.concatenate((dx, model.acceleration(x, dx, tau)))

    sol = solve_ivp(f, (0.0, 1.0), np.concatenate((x0, np.zeros(3))), method="DOP853", rtol=rtol, atol=atol, dense_output=True)
    if not sol.success:
        raise ValueError(f"the replay from {np.asarray(C).tolist()} failed: {sol.message}")
    return sol, chart.q(sol.y[:3, -1])
