"""LBIN: the binocular eye pair under Listing's law and binocular coplanarity (seed 002,
Sec. 2-4, Eq. 1-19).

Conventions are the paper's (Fig. 2): lengths in units of the eye separation, the left eye at
(0, 0, 0) and the right at (0, 1, 0); x up, y from the left eye to the right, z forward. A unit
quaternion ``q = (q0, q1, q2, q3)`` is an eye's orientation, ``rot(q)`` (Eq. 2) the matrix
whose third column is the gaze direction (Eq. 3). Listing's law is ``q3 = 0``: the primary
position looks along +z.

Two charts of the same 3-dimensional manifold LBIN ⊂ S³ × S³:

- :class:`PaperChart`, the paper's ``Θ = (θ^L, φ^L, θ^R)`` (Eq. 5-13): each eye turned by φ
  about the Listing axis ``(cos θ, sin θ, 0)``, the right eye's φ^R fixed by coplanarity
  (Eq. 13). It is the paper's, and it is singular where the gaze is level with the eyes
  (θ^L = θ^R = 0: coplanarity then leaves φ^R free) — the paper's examples look up (x > 0).
- :class:`PlaneChart`, ``Ψ = (β, γ^L, γ^R)``: β turns the plane through the two eyes (the plane
  the coplanarity condition says both gaze lines lie in) about the y-axis, γ is each gaze's
  angle in that plane from its forward direction; each eye's quaternion is Listing's rotation
  from +z to its gaze. Regular wherever the gaze is not along the y-axis. It serves as the
  independent implementation (:mod:`headdesign.optimal_gaze.transcription`) and for targets
  level with the eyes.

The metric is the one S³ × S³ ⊂ R⁸ induces (Eq. 14-15): ``G = Jᵀ J`` with ``J = ∂(q^L, q^R)/∂Θ``,
the Lagrangian ``L = ½ Θ̇ᵀ G Θ̇``. The eye's spatial angular velocity is ``ω̃ = 2 q̇ • q*`` (Eq. 59,
inertial frame), so ``|ω|² = 4|q̇|²``: the metric is an eye of isotropic inertia 1/4, and
``M = ∂(ω^L, ω^R)/∂Θ̇`` (6 x 3) satisfies ``Mᵀ M = 4 G`` (Eq. 19). The external torque ``T``
(Eq. 22: left x, y, z, right x, y, z) is in the inertial frame of Fig. 2; ``τ = Mᵀ T`` (Eq. 18).
"""

from __future__ import annotations

import numpy as np

E = np.array([0.0, 1.0, 0.0])
"""The right eye's centre (the eye separation vector, Fig. 2)."""


# --------------------------------------------------------------------------------------------
def qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of quaternions along the first axis (shape (4, ...))."""
    a0, a1, a2, a3 = a
    b0, b1, b2, b3 = b
    return np.array([a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3, a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
                     a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1, a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0])


def qconj(q: np.ndarray) -> np.ndarray:
    return np.array([q[0], -q[1], -q[2], -q[3]])


def rot(q: np.ndarray) -> np.ndarray:
    """Eq. 2: the rotation matrix of a unit quaternion (shape (4,) -> (3, 3))."""
    q0, q1, q2, q3 = q
    return np.array([[q0**2 + q1**2 - q2**2 - q3**2, 2 * (q1 * q2 - q0 * q3), 2 * (q1 * q3 + q0 * q2)],
                     [2 * (q1 * q2 + q0 * q3), q0**2 + q2**2 - q1**2 - q3**2, 2 * (q2 * q3 - q0 * q1)],
                     [2 * (q1 * q3 - q0 * q2), 2 * (q2 * q3 + q0 * q1), q0**2 + q3**2 - q1**2 - q2**2]])


def gaze(q: np.ndarray) -> np.ndarray:
    """Eq. 3: the gaze direction (the third column of rot(q)), shape (4, ...) -> (3, ...)."""
    q0, q1, q2, q3 = q
    return np.array([2 * (q1 * q3 + q0 * q2), 2 * (q2 * q3 - q0 * q1), q0**2 + q3**2 - q1**2 - q2**2])


def listing(g: np.ndarray) -> np.ndarray:
    """The Listing quaternion (q3 = 0) that turns the primary gaze +z to the unit gaze ``g``
    (shape (3, ...)): the rotation about ``z × g`` by the angle between them."""
    gx, gy, gz = g
    s = np.sqrt(2 * (1 + gz))
    return np.array([(1 + gz) / s, -gy / s, gx / s, 0 * gz])


def angular_velocity_matrix(q: np.ndarray, dq: np.ndarray) -> np.ndarray:
    """``M`` (6 x n, ...) from the eyes' quaternions ``q`` (8, ...) and ``dq = ∂q/∂Θ`` (8, n,
    ...): column k is the pair's spatial angular velocity per unit Θ̇_k, ``2 vec(∂q/∂Θ_k • q*)``."""
    out = []
    for sl in (slice(0, 4), slice(4, 8)):
        qe = q[sl]
        cols = [2 * qmul(dq[sl, k], qconj(qe))[1:] for k in range(dq.shape[1])]
        out.append(np.stack(cols, axis=1))
    return np.concatenate(out, axis=0)


def fixation_point(gL: np.ndarray, gR: np.ndarray) -> np.ndarray:
    """Where the two gaze lines meet (the closest point of the two rays: they meet exactly on
    LBIN); shape (3,)."""
    A = np.column_stack((gL, -gR))
    s, *_ = np.linalg.lstsq(A, E, rcond=None)
    return 0.5 * (s[0] * gL + E + s[1] * gR)


def gaze_error_rad(q: np.ndarray, target) -> float:
    """The larger of the two eyes' angles between the gaze and the direction to ``target``."""
    P = np.asarray(target, float)
    out = 0.0
    for qe, centre in ((q[:4], np.zeros(3)), (q[4:], E)):
        d = (P - centre) / np.linalg.norm(P - centre)
        g = gaze(qe)
        out = max(out, float(np.arctan2(np.linalg.norm(np.cross(g, d)), g @ d)))
    return out


# --------------------------------------------------------------------------------------------
class Chart:
    """A chart of LBIN: quaternions and their first derivatives of the three coordinates,
    vectorized over trailing axes; everything else (metric, Christoffel symbols, torques)
    follows from those in :class:`Model`. Subclasses write ``q`` and ``dq`` with functions
    that are analytic for complex arguments, so that ``dq``'s own derivative is taken by the
    complex step (exact to rounding)."""

    names: tuple = ()

    def q(self, x: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def dq(self, x: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def from_point(self, P) -> np.ndarray:
        """The coordinates at which both eyes fixate ``P`` (the gaze map's inverse)."""
        raise NotImplementedError

    def point(self, x) -> np.ndarray:
        """The fixation point at coordinates ``x`` (the gaze map)."""
        q = self.q(np.asarray(x, float))
        return fixation_point(gaze(q[:4]), gaze(q[4:]))


class PaperChart(Chart):
    """``Θ = (θ^L, φ^L, θ^R)`` with φ^R from Eq. 13 (see the module docstring)."""

    names = ("theta_L", "phi_L", "theta_R")

    @staticmethod
    def phi_R(x: np.ndarray) -> np.ndarray:
        """Eq. 13, on the branch where both eyes look forward: ``(sin φ^R, cos φ^R) ∝
        (sin θ^L sin φ^L, sin θ^R cos φ^L)``; analytic (arctan, not arctan2) where the second
        is positive (the left gaze forward, θ^R in (0, π))."""
        tL, pL, tR = x
        return np.arctan(np.sin(tL) * np.sin(pL) / (np.sin(tR) * np.cos(pL)))

    @staticmethod
    def grad_phi_R(x: np.ndarray) -> np.ndarray:
        tL, pL, tR = x
        A, B = np.sin(tL) * np.sin(pL), np.sin(tR) * np.cos(pL)
        dA = np.array([np.cos(tL) * np.sin(pL), np.sin(tL) * np.cos(pL), 0 * tL])
        dB = np.array([0 * tL, -np.sin(tR) * np.sin(pL), np.cos(tR) * np.cos(pL)])
        return (B * dA - A * dB) / (A * A + B * B)

    @staticmethod
    def _eye(theta, phi):
        c, s = np.cos(phi / 2), np.sin(phi / 2)
        return np.array([c, np.cos(theta) * s, np.sin(theta) * s, 0 * c])

    @staticmethod
    def _eye_d(theta, phi):
        """(∂q/∂θ, ∂q/∂φ) of Eq. 5."""
        c, s = np.cos(phi / 2), np.sin(phi / 2)
        z = 0 * c
        return (np.array([z, -np.sin(theta) * s, np.cos(theta) * s, z]),
                0.5 * np.array([-s, np.cos(theta) * c, np.sin(theta) * c, z]))

    def q(self, x):
        tL, pL, tR = x
        return np.concatenate((self._eye(tL, pL), self._eye(tR, self.phi_R(x))))

    def dq(self, x):
        tL, pL, tR = x
        dLt, dLp = self._eye_d(tL, pL)
        dRt, dRp = self._eye_d(tR, self.phi_R(x))
        g = self.grad_phi_R(x)
        z = 0 * dLt
        left = np.stack((dLt, dLp, z), axis=1)
        right = np.stack((dRp * g[0], dRp * g[1], dRt + dRp * g[2]), axis=1)
        return np.concatenate((left, right), axis=0)

    @staticmethod
    def eye_angles(g) -> tuple[float, float]:
        """(θ, φ) of Eq. 8 for a unit gaze: ``g = (sin θ sin φ, −cos θ sin φ, cos φ)``."""
        gx, gy, gz = g
        return float(np.arctan2(gx, -gy)), float(np.arctan2(np.hypot(gx, gy), gz))

    def from_point(self, P):
        P = np.asarray(P, float)
        tL, pL = self.eye_angles(P / np.linalg.norm(P))
        tR, _ = self.eye_angles((P - E) / np.linalg.norm(P - E))
        if not (0 < tL < np.pi and 0 < tR < np.pi and 0 < pL < np.pi / 2):
            raise ValueError(f"the paper's chart covers targets above the eyes and ahead (x > 0, z > 0); got {P.tolist()}")
        return np.array([tL, pL, tR])


class PlaneChart(Chart):
    """``Ψ = (β, γ^L, γ^R)`` (see the module docstring): gaze ``g = (sin β cos γ, sin γ,
    cos β cos γ)``, each eye's quaternion Listing's rotation from +z to it."""

    names = ("beta", "gamma_L", "gamma_R")

    @staticmethod
    def _g(beta, gamma):
        return np.array([np.sin(beta) * np.cos(gamma), np.sin(gamma), np.cos(beta) * np.cos(gamma)])

    @staticmethod
    def _g_d(beta, gamma):
        return (np.array([np.cos(beta) * np.cos(gamma), 0 * beta, -np.sin(beta) * np.cos(gamma)]),
                np.array([-np.sin(beta) * np.sin(gamma), np.cos(gamma), -np.cos(beta) * np.sin(gamma)]))

    @staticmethod
    def _dq_dg(g):
        """∂listing/∂g (4 x 3, ...) along the sphere."""
        gx, gy, gz = g
        s = np.sqrt(2 * (1 + gz))
        z = 0 * gz
        u = np.array([1 + gz, -gy, gx, z])
        return np.stack((np.array([z, z, 1 / s, z]), np.array([z, -1 / s, z, z]), np.array([1 / s, z, z, z]) - u / s**3), axis=1)

    def q(self, x):
        b, gL, gR = x
        return np.concatenate((listing(self._g(b, gL)), listing(self._g(b, gR))))

    def dq(self, x):
        b, gL, gR = x
        out = []
        for gam, col in ((gL, 1), (gR, 2)):
            g = self._g(b, gam)
            D = self._dq_dg(g)
            db, dg = self._g_d(b, gam)
            jb = np.einsum("ij...,j...->i...", D, db)
            jg = np.einsum("ij...,j...->i...", D, dg)
            z = 0 * jb
            cols = [jb, jg if col == 1 else z, jg if col == 2 else z]
            out.append(np.stack(cols, axis=1))
        return np.concatenate(out, axis=0)

    def from_point(self, P):
        P = np.asarray(P, float)
        r = np.hypot(P[0], P[2])
        if r < 1e-9:
            raise ValueError(f"a target on the eyes' axis (the y-axis) has no gaze plane; got {P.tolist()}")
        return np.array([np.arctan2(P[0], P[2]), np.arctan2(P[1], r), np.arctan2(P[1] - 1.0, r)])


# --------------------------------------------------------------------------------------------
class Model:
    """The dynamics of the eye pair in a chart (Eq. 14-19): metric, Christoffel symbols,
    Euler-Lagrange equations, torques. Arrays carry the coordinates first and any number of
    trailing (vectorized) axes."""

    def __init__(self, chart: Chart):
        self.chart = chart

    def G(self, x):
        J = self.chart.dq(x)
        return np.einsum("ai...,aj...->ij...", J, J)

    def M(self, x):
        return angular_velocity_matrix(self.chart.q(x), self.chart.dq(x))

    def dJ(self, x, h: float = 1e-30):
        """``∂J/∂x_k`` (8, 3, 3, ...) by the complex step (exact to rounding)."""
        x = np.asarray(x, float)
        # the three directions at once, as a trailing axis right after the coordinates'
        xc = np.repeat(x[:, None].astype(complex), 3, axis=1)
        xc[np.arange(3), np.arange(3)] += 1j * h
        return self.chart.dq(xc).imag / h

    def christoffel(self, x):
        """``Γ^i_jk`` (3, 3, 3, ...) of the metric G."""
        J = self.chart.dq(x)
        dJ = self.dJ(x)
        G = np.einsum("ai...,aj...->ij...", J, J)
        # dG[i, j, k] = ∂G_ij/∂x_k
        dG = np.einsum("aik...,aj...->ijk...", dJ, J) + np.einsum("ai...,ajk...->ijk...", J, dJ)
        # first kind: Γ_l,jk = ½(∂_j G_lk + ∂_k G_lj − ∂_l G_jk)
        first = 0.5 * (np.einsum("lkj...->ljk...", dG) + dG - np.einsum("jkl...->ljk...", dG))
        Gi = np.moveaxis(np.linalg.inv(np.moveaxis(G, (0, 1), (-2, -1))), (-2, -1), (0, 1))
        return np.einsum("il...,ljk...->ijk...", Gi, first)

    def acceleration(self, x, dx, tau):
        """Θ̈ of the Euler-Lagrange equations (Eq. 17): ``G (Θ̈ + Γ(Θ̇, Θ̇)) = τ``."""
        G = self.G(x)
        Gm = np.moveaxis(G, (0, 1), (-2, -1))
        a = np.linalg.solve(Gm, np.moveaxis(np.asarray(tau, float), 0, -1)[..., None])[..., 0]
        return np.moveaxis(a, -1, 0) - np.einsum("ijk...,j...,k...->i...", self.christoffel(x), dx, dx)

    def torque(self, x, dx, ddx):
        """The minimal external torque T (6, ...) that moves the pair along (x, ẋ, ẍ): the
        covariant acceleration ``a = ẍ + Γ(ẋ, ẋ)``, ``τ = G a``, ``T = M (MᵀM)⁻¹ τ = ¼ M a``."""
        a = np.asarray(ddx, float) + np.einsum("ijk...,j...,k...->i...", self.christoffel(x), dx, dx)
        return 0.25 * np.einsum("ai...,i...->a...", self.M(x), a)
