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
    n, rest = dq.shape[1], dq.shape[2:]
    # both eyes and every column in one product: (4, eye, k, ...) • (4, eye, 1, ...)
    a = dq.reshape(2, 4, n, *rest).swapaxes(0, 1)
    b = qconj(q.reshape(2, 4, *rest).swapaxes(0, 1))[:, :, None]
    w = 2 * qmul(a, b)[1:]  # (3, eye, k, ...)
    return w.swapaxes(0, 1).reshape(6, n, *rest)


def _batched(a: np.ndarray) -> np.ndarray:
    """(i, j, ...) -> (..., i, j): the matrices last, as numpy.linalg takes them (a view)."""
    return a.transpose(*range(2, a.ndim), 0, 1)


def _unbatched(a: np.ndarray) -> np.ndarray:
    """(..., i, j) -> (i, j, ...), the inverse of :func:`_batched`."""
    return a.transpose(a.ndim - 2, a.ndim - 1, *range(a.ndim - 2))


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

    def dJ(self, x, h: float = 1e-30) -> np.ndarray:
        """``∂J/∂x_k`` (8, 3, 3, ...): ``dq``'s derivatives by the complex step (exact to rounding)."""
        x = np.asarray(x, float)
        # the three directions at once, as a trailing axis right after the coordinates'
        xc = np.repeat(x[:, None].astype(complex), 3, axis=1)
        xc[np.arange(3), np.arange(3)] += 1j * h
        return self.dq(xc).imag / h

    def q_dq(self, x) -> tuple[np.ndarray, np.ndarray]:
        """``(q(x), dq(x))`` (a chart may share their work)."""
        return self.q(x), self.dq(x)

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
    def _parts(x):
        """The trigonometry both q and dq are made of, each function evaluated once (φR as in
        :meth:`phi_R`)."""
        tL, pL, tR = x
        return PaperChart._derived(np.sin(tL), np.cos(tL), np.sin(pL), np.cos(pL), np.sin(tR), np.cos(tR),
                                   np.cos(pL / 2), np.sin(pL / 2))

    @staticmethod
    def _derived(sL, cL, sp, cp, sR, cR, cl, sl):
        A, B = sL * sp, sR * cp
        pR = np.arctan(A / B)
        return sL, cL, sp, cp, sR, cR, A, B, cl, sl, np.cos(pR / 2), np.sin(pR / 2)

    def dJ(self, x, h: float = 1e-30):
        """:meth:`Chart.dJ`, each direction's complex step taking the sines and cosines of the
        coordinates it does not perturb from the real point (the same numbers: their imaginary
        parts are zero)."""
        x = np.asarray(x, float)
        if x.ndim == 1:  # through numpy's array loops, as the generic step's (3, 3) array is (not its scalar arithmetic)
            return self.dJ(x[:, None], h)[..., 0]
        tL, pL, tR = x
        real = [np.sin(tL), np.cos(tL), np.sin(pL), np.cos(pL), np.sin(tR), np.cos(tR), np.cos(pL / 2), np.sin(pL / 2)]
        out = np.empty((8, 3, 3, *x.shape[1:]))
        for k in range(3):
            v = x[k] + 1j * h
            trig = list(real)
            trig[2 * k], trig[2 * k + 1] = np.sin(v), np.cos(v)
            if k == 1:
                trig[6], trig[7] = np.cos(v / 2), np.sin(v / 2)
            out[:, :, k] = self._dq_of(self._derived(*trig), complex, x.shape[1:]).imag / h
        return out

    @staticmethod
    def _q_of(parts, dtype, shape):
        sL, cL, _, _, sR, cR, _, _, cl, sl, cr, sr = parts
        # Eq. 5, each eye: (cos φ/2, cos θ sin φ/2, sin θ sin φ/2, 0)
        out = np.zeros((8, *shape), dtype)
        out[0], out[1], out[2] = cl, cL * sl, sL * sl
        out[4], out[5], out[6] = cr, cR * sr, sR * sr
        return out

    @staticmethod
    def _dq_of(parts, dtype, shape):
        sL, cL, sp, cp, sR, cR, A, B, cl, sl, cr, sr = parts
        den = A * A + B * B
        # ∇φR = (B ∇A − A ∇B)/(A² + B²), ∇A = (cos θL sin φL, sin θL cos φL, 0), ∇B = (0, −sin θR sin φL, cos θR cos φL)
        g0 = B * (cL * sp) / den
        g1 = (B * (sL * cp) - A * (-sR * sp)) / den
        g2 = -(A * (cR * cp)) / den
        out = np.zeros((8, 3, *shape), dtype)
        # the left eye: ∂q/∂θ = (0, −sin θ sin φ/2, cos θ sin φ/2, 0), ∂q/∂φ = ½(−sin φ/2, cos θ cos φ/2, sin θ cos φ/2, 0)
        out[1, 0], out[2, 0] = -sL * sl, cL * sl
        out[0, 1], out[1, 1], out[2, 1] = 0.5 * -sl, 0.5 * (cL * cl), 0.5 * (sL * cl)
        # the right eye, the same through θR and φR(Θ): ∂q/∂θR + ∂q/∂φR ∇φR
        dRp = (0.5 * -sr, 0.5 * (cR * cr), 0.5 * (sR * cr))
        for a, d in enumerate(dRp):
            out[4 + a, 0], out[4 + a, 1] = d * g0, d * g1
        out[4, 2] = dRp[0] * g2
        out[5, 2] = -sR * sr + dRp[1] * g2
        out[6, 2] = cR * sr + dRp[2] * g2
        return out

    @staticmethod
    def _kind(x):
        x = np.asarray(x)
        return np.result_type(x.dtype, float), x.shape[1:]

    def q(self, x):
        return self._q_of(self._parts(x), *self._kind(x))

    def dq(self, x):
        return self._dq_of(self._parts(x), *self._kind(x))

    def q_dq(self, x):
        parts, kind = self._parts(x), self._kind(x)
        return self._q_of(parts, *kind), self._dq_of(parts, *kind)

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
    def _eyes(x):
        """Each eye's gaze ``g = (sin β cos γ, sin γ, cos β cos γ)`` and ``s = √(2(1 + g_z))``,
        with the sines and cosines each evaluated once."""
        b, gL, gR = x
        sb, cb = np.sin(b), np.cos(b)
        out = []
        for gam in (gL, gR):
            sg, cg = np.sin(gam), np.cos(gam)
            gz = cb * cg
            out.append((sg, cg, sb * cg, sg, gz, np.sqrt(2 * (1 + gz))))
        return sb, cb, out

    def q(self, x):
        _, _, eyes = self._eyes(x)
        out = np.zeros((8, *np.shape(x)[1:]), np.result_type(np.asarray(x).dtype, float))
        for e, (_, _, gx, gy, gz, s) in enumerate(eyes):  # listing(g)
            out[4 * e], out[4 * e + 1], out[4 * e + 2] = (1 + gz) / s, -gy / s, gx / s
        return out

    def dq(self, x):
        sb, cb, eyes = self._eyes(x)
        zb = 0 * x[0]
        out = np.zeros((8, 3, *np.shape(x)[1:]), np.result_type(np.asarray(x).dtype, float))
        for e, (sg, cg, gx, gy, gz, s) in enumerate(eyes):
            # ∂listing/∂g (4 x 3) along the sphere, times ∂g/∂β and ∂g/∂γ
            z = 0 * gz
            u = np.array([1 + gz, -gy, gx, z])
            D = np.stack((np.array([z, z, 1 / s, z]), np.array([z, -1 / s, z, z]), np.array([1 / s, z, z, z]) - u / s**3), axis=1)
            out[4 * e:4 * e + 4, 0] = np.einsum("ij...,j...->i...", D, np.array([cb * cg, zb, -sb * cg]))
            out[4 * e:4 * e + 4, 1 + e] = np.einsum("ij...,j...->i...", D, np.array([-sb * sg, cg, -cb * sg]))
        return out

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
        return angular_velocity_matrix(*self.chart.q_dq(x))

    def dJ(self, x, h: float = 1e-30):
        """``∂J/∂x_k`` (8, 3, 3, ...) by the complex step (exact to rounding)."""
        return self.chart.dJ(x, h)

    def connection(self, x, J=None):
        """``(J, G, G⁻¹, Γ)`` at x, from one evaluation of ``dq`` (``J``, if given, is
        ``chart.dq(x)``) and one complex step: what the dynamics need of the metric at a point."""
        if J is None:
            J = self.chart.dq(x)
        dJ = self.dJ(x)
        G = np.einsum("ai...,aj...->ij...", J, J)
        # dG[i, j, k] = ∂G_ij/∂x_k
        dG = np.einsum("aik...,aj...->ijk...", dJ, J) + np.einsum("ai...,ajk...->ijk...", J, dJ)
        # first kind: Γ_l,jk = ½(∂_j G_lk + ∂_k G_lj − ∂_l G_jk)
        first = 0.5 * (np.einsum("lkj...->ljk...", dG) + dG - np.einsum("jkl...->ljk...", dG))
        Gi = _unbatched(np.linalg.inv(_batched(G)))
        # Γ^i_jk = G^il Γ_l,jk (the sum over l written out: einsum is slow on the trailing axes)
        Gam = Gi[:, 0, None, None] * first[0] + Gi[:, 1, None, None] * first[1] + Gi[:, 2, None, None] * first[2]
        return J, G, Gi, Gam

    def christoffel(self, x):
        """``Γ^i_jk`` (3, 3, 3, ...) of the metric G."""
        return self.connection(x)[3]

    def acceleration(self, x, dx, tau, J=None):
        """Θ̈ of the Euler-Lagrange equations (Eq. 17): ``G (Θ̈ + Γ(Θ̇, Θ̇)) = τ`` (``J``, if
        given, is ``chart.dq(x)``)."""
        _, G, _, Gam = self.connection(x, J)
        tau = np.asarray(tau, float)
        a = np.linalg.solve(_batched(G), tau.transpose(*range(1, tau.ndim), 0)[..., None])[..., 0]
        return a.transpose(a.ndim - 1, *range(a.ndim - 1)) - np.einsum("ijk...,j...,k...->i...", Gam, dx, dx)

    def torque(self, x, dx, ddx):
        """The minimal external torque T (6, ...) that moves the pair along (x, ẋ, ẍ): the
        covariant acceleration ``a = ẍ + Γ(ẋ, ẋ)``, ``τ = G a``, ``T = M (MᵀM)⁻¹ τ = ¼ M a``."""
        q, J = self.chart.q_dq(x)
        a = np.asarray(ddx, float) + np.einsum("ijk...,j...,k...->i...", self.connection(x, J)[3], dx, dx)
        return 0.25 * np.einsum("ai...,i...->a...", angular_velocity_matrix(q, J), a)
