"""Clearance along a motion, and the range a joint can use before two parts touch.

Both are made of :meth:`CollisionModel.distances` calls (coal's signed distances through
``pin.computeDistances``), one configuration at a time; a contact angle is refined by
``scipy.optimize.brentq`` on the distance of the pair that touches.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.optimize import brentq

from .._frozen import freeze_fields
from ..errors import StudyError
from .model import CollisionModel

CONTACT = "contact"
LIMIT = "limit"


def _touching_negative(d: float) -> float:
    """A distance whose sign changes at first contact for every shape: coal gives meshes (BVH)
    a distance of 0, not a depth, once they touch, and a root finder on a zero plateau would
    stop anywhere on it."""
    return d if d != 0.0 else -1e-300


@dataclass(frozen=True)
class Clearance:
    """The smallest signed distance along a sequence of configurations.

    Attributes:
        min_distance_m: The smallest distance over every sample and checked pair, m (negative:
            penetration).
        index: The sample where it occurs.
        pair: The pair (object names) that has it.
        per_sample_m: The clearance of each sample, m, shape (n,).
        per_sample_pair: The pair that has it, per sample.
    """

    min_distance_m: float
    index: int
    pair: tuple[str, str]
    per_sample_m: np.ndarray
    per_sample_pair: tuple[tuple[str, str], ...]

    def __post_init__(self):
        freeze_fields(self)

    @property
    def in_contact(self) -> bool:
        return self.min_distance_m <= 0.0

    def to_dict(self) -> dict:
        return {
            "min_distance_m": self.min_distance_m, "index": self.index, "pair": list(self.pair),
            "per_sample_m": self.per_sample_m.tolist(), "per_sample_pair": [list(p) for p in self.per_sample_pair],
        }

    def plot(self, ax=None):
        """Clearance (mm) per sample, with the contact level; returns the figure."""
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots(figsize=(6, 3))
        ax.plot(self.per_sample_m * 1e3, lw=1.2)
        ax.axhline(0.0, color="k", lw=0.8)
        ax.plot([self.index], [self.min_distance_m * 1e3], "o", color="C3", label=f"{self.pair[0]} / {self.pair[1]}")
        ax.set_xlabel("sample")
        ax.set_ylabel("clearance (mm)")
        ax.legend(loc="best", fontsize="small")
        return ax.figure


def clearance_along(cm: CollisionModel, Q: np.ndarray) -> Clearance:
    """The clearance of every configuration of ``Q`` (shape (n, nq), rad) and the smallest."""
    Q = np.atleast_2d(np.asarray(Q, dtype=float))
    if Q.ndim != 2 or Q.shape[1] != cm.model.nq or Q.shape[0] == 0:
        raise StudyError(None, "Q", f"expected configurations of shape (n, {cm.model.nq}), got {Q.shape}")
    values = np.empty(len(Q))
    pairs = []
    for i, q in enumerate(Q):
        values[i], p = cm.clearance(q)
        pairs.append(p)
    i = int(np.argmin(values))
    return Clearance(float(values[i]), i, pairs[i], values, tuple(pairs))


@dataclass(frozen=True)
class RangeEnd:
    """Where one side of a joint's motion stops.

    Attributes:
        angle_rad: The joint angle, rad.
        kind: ``"contact"`` (two parts touch there) or ``"limit"`` (the joint limit, reached
            with no contact).
        pair: The touching pair, or None at the limit.
    """

    angle_rad: float
    kind: str
    pair: tuple[str, str] | None = None

    @property
    def angle_deg(self) -> float:
        return math.degrees(self.angle_rad)

    def to_dict(self) -> dict:
        return {"angle_rad": self.angle_rad, "angle_deg": self.angle_deg, "kind": self.kind, "pair": list(self.pair) if self.pair else None}


@dataclass(frozen=True)
class UsableRange:
    """The range a joint moves alone from a start configuration before contact.

    Attributes:
        joint: The joint.
        start_rad: Its angle at the start configuration, rad.
        lower_limit_rad / upper_limit_rad: The limits searched to, rad.
        lower / upper: Where each side stops.
    """

    joint: str
    start_rad: float
    lower_limit_rad: float
    upper_limit_rad: float
    lower: RangeEnd
    upper: RangeEnd

    @property
    def span_rad(self) -> float:
        return self.upper.angle_rad - self.lower.angle_rad

    def to_dict(self) -> dict:
        return {
            "joint": self.joint, "start_rad": self.start_rad, "lower_limit_rad": self.lower_limit_rad,
            "upper_limit_rad": self.upper_limit_rad, "lower": self.lower.to_dict(), "upper": self.upper.to_dict(),
        }


def usable_range(
    cm: CollisionModel,
    joint: str,
    lower_rad: float,
    upper_rad: float,
    q0: np.ndarray | None = None,
    step_rad: float = math.radians(0.5),
    tol_rad: float = 1e-6,
) -> UsableRange:
    """Move ``joint`` alone from ``q0`` toward each limit until two parts touch.

    Each side is stepped by ``step_rad`` (the limit itself is the last step). Only the pairs the
    joint moves relative to each other are looked at, and of those only the ones whose distance
    could have reached 0 since it was last computed (:meth:`CollisionModel.pair_levers`: a
    distance changes by at most ``L |dq|``). Between two computed angles a contact is excluded
    where the Lipschitz cones of both ends stay above 0, and otherwise searched by halving, so
    a part thinner than a step cannot pass unseen (a dip shallower than ``L tol_rad / 2`` can);
    the earliest contact is refined by ``brentq`` (to ``tol_rad``). A side with no contact stops
    at its limit. When ``q0`` itself has a pair in contact, both sides stop at ``q0`` on that pair.

    Args:
        cm: The collision model.
        joint: A free joint.
        lower_rad / upper_rad: The limits to search to, rad (``lower <= q0[joint] <= upper``).
        q0: Start configuration (default: neutral), rad.
        step_rad: Search step, rad (the pruning, not the search's completeness, depends on it).
        tol_rad: Angle tolerance of the refinement, rad.
    """
    i = cm.q_index(joint)
    q0 = cm.neutral() if q0 is None else np.array(q0, dtype=float)
    a0 = float(cm._q(q0)[i])
    if not (step_rad > 0 and tol_rad > 0):
        raise StudyError(None, "step_rad", f"step and tolerance must be > 0 rad, got {step_rad}, {tol_rad}")
    if not lower_rad <= a0 <= upper_rad:
        raise StudyError(None, joint, f"start {a0:.6g} rad is outside [{lower_rad:.6g}, {upper_rad:.6g}] rad")

    def at(a: float) -> np.ndarray:
        q = q0.copy()
        q[i] = a
        return q

    d0 = cm.distances(q0)
    if len(d0) and d0.min() <= 0.0:
        end = RangeEnd(a0, CONTACT, cm.pairs[int(np.argmin(d0))])
        return UsableRange(joint, a0, lower_rad, upper_rad, end, end)
    L = cm.pair_levers()[:, i]
    moved = np.flatnonzero(L > 0)  # the pairs this joint moves relative to each other

    def dist(a: float, k: int) -> float:
        return cm.pair_distance(at(a), k)

    def first_zero(k: int, lo: float, d_lo: float, hi: float, d_hi: float) -> float | None:
        """The earliest angle from ``lo`` (distance ``d_lo`` > 0) toward ``hi`` where pair ``k``
        touches, or None. No contact is possible where the Lipschitz cones of the two ends stay
        above 0 (``d_lo + d_hi > L |hi - lo|``); otherwise the interval is halved, the half
        nearer ``lo`` first, and a bracketed contact refined by ``brentq``."""
        if d_hi > 0 and (d_lo + d_hi > L[k] * abs(hi - lo) or abs(hi - lo) <= tol_rad):
            return None
        if d_hi <= 0 and abs(hi - lo) <= step_rad / 16:
            return float(brentq(lambda x: _touching_negative(dist(x, k)), lo, hi, xtol=tol_rad))
        mid = 0.5 * (lo + hi)
        d_mid = dist(mid, k)
        if d_mid <= 0:
            return first_zero(k, lo, d_lo, mid, d_mid)
        left = first_zero(k, lo, d_lo, mid, d_mid)
        return left if left is not None else first_zero(k, mid, d_mid, hi, d_hi)

    def side(limit: float) -> RangeEnd:
        if limit == a0 or not moved.size:
            return RangeEnd(float(limit), LIMIT, None)
        sign = 1.0 if limit > a0 else -1.0
        n = math.ceil(abs(limit - a0) / step_rad - 1e-9)
        angles = [a0 + sign * step_rad * k for k in range(1, n)] + [limit]
        last_a = np.full(len(L), a0)
        last_d = d0.copy()
        for a in angles:
            # A pair whose distance cannot have reached 0 since it was last computed is skipped.
            near = moved[last_d[moved] - L[moved] * np.abs(a - last_a[moved]) <= 0]
            if not near.size:
                continue
            pin.updateGeometryPlacements(cm.model, cm.data, cm.geom_model, cm.geom_data, at(a))
            hits = []
            for k in near:
                k = int(k)
                d = float(pin.computeDistance(cm.geom_model, cm.geom_data, k).min_distance)
                r = first_zero(k, float(last_a[k]), float(last_d[k]), a, d)
                if r is not None:
                    hits.append((abs(r - a0), r, k))
                else:
                    last_a[k], last_d[k] = a, d
            if hits:
                _, r, k = min(hits)
                return RangeEnd(r, CONTACT, cm.pairs[k])
        return RangeEnd(float(limit), LIMIT, None)

    return UsableRange(joint, a0, float(lower_rad), float(upper_rad), side(lower_rad), side(upper_rad))


def path_configurations(cm: CollisionModel, traj, step_rad: float = math.radians(0.1)) -> np.ndarray:
    """A motion's configurations (n, nq), rad, at uniform times so that no joint moves more than
    ``step_rad`` between two: the trajectory's peak speed (on a 1 ms grid and at its breakpoints,
    with 10 % to spare) sets the count. Joints the trajectory does not name stay neutral."""
    t_fine = traj.sample_times(1e-3)
    vmax = float(np.max(np.abs(traj.v(t_fine)))) if len(t_fine) else 0.0
    n = max(2, math.ceil(1.1 * vmax * traj.duration_s / step_rad) + 1)
    t = np.linspace(0.0, traj.duration_s, n)
    qs = traj.q(t)
    Q = np.tile(cm.neutral(), (n, 1))
    for k, j in enumerate(traj.joint_names):
        Q[:, cm.q_index(j)] = qs[:, k]
    return Q


@dataclass(frozen=True)
class VariantClearance:
    """The clearance of many variants of one model along configurations.

    Attributes:
        min_distance_m: (S,) each variant's smallest signed distance over the configurations, m.
        pair: (S,) index of the checked pair that has it (:attr:`CollisionModel.pairs`).
        sample: (S,) the configuration where it occurs (before the refinement between samples).
        evaluated: How many exact distance queries the variants took (the pruning's effect).
    """

    min_distance_m: np.ndarray
    pair: np.ndarray
    sample: np.ndarray
    evaluated: int

    def __post_init__(self):
        freeze_fields(self)


def clearance_of_variants(cm: CollisionModel, Q: np.ndarray, offsets_m: np.ndarray, refine: bool = True,
                          per_pair: int = 48) -> VariantClearance:
    """Each variant's clearance over the configurations ``Q``, every object of variant ``s``
    translated by ``offsets_m[s, g]`` (m, in the frame of its parent joint: a part's placement
    tolerance on its link); variant 0 is usually the nominal (zero offsets).

    The nominal's distances are computed by conservative advancement along the samples
    (:meth:`CollisionModel.pair_levers`: from one exact distance, the next sample at which the
    pair could come near the minimum), exact where it matters. Translating two objects by ``a``
    and ``b`` changes their distance by at most ``|a| + |b|`` (a distance is 1-Lipschitz in
    each body's position), so only the (pair, sample)s whose nominal distance less that bound
    can hold a variant's minimum are candidates; of a pair's candidates, samples at which its two
    bodies stand in the same relative pose count once, and a pair whose whole motion stays near
    the minimum (a gap the motion does not change) is looked at in ``per_pair`` samples spread
    along it. Each variant then evaluates its candidates in increasing nominal distance until
    the bound rules out the rest.

    With ``refine``, each variant's minimum is refined between the neighbouring samples of its
    worst (pair, sample) along the straight line in q (``minimize_scalar``, bounded).
    """
    from scipy.optimize import minimize_scalar

    Q = np.atleast_2d(np.asarray(Q, dtype=float))
    G = len(cm.geom_model.geometryObjects)
    offsets_m = np.asarray(offsets_m, dtype=float)
    if offsets_m.ndim != 3 or offsets_m.shape[1:] != (G, 3):
        raise StudyError(None, "offsets_m", f"expected (variants, {G}, 3), got {offsets_m.shape}")
    S, n, K = offsets_m.shape[0], len(Q), len(cm.pairs)
    if K == 0:
        return VariantClearance(np.full(S, np.inf), np.full(S, -1), np.zeros(S, int), 0)
    objs = cm.geom_model.geometryObjects
    first = np.array([cp.first for cp in cm.geom_model.collisionPairs])
    second = np.array([cp.second for cp in cm.geom_model.collisionPairs])
    gd = cm.geom_data

    # Object placements at every sample.
    R_obj = np.empty((n, G, 3, 3))
    t_obj = np.empty((n, G, 3))
    for i, q in enumerate(Q):
        pin.updateGeometryPlacements(cm.model, cm.data, cm.geom_model, gd, cm._q(q))
        for g in range(G):
            M = gd.oMg[g]
            R_obj[i, g] = M.rotation
            t_obj[i, g] = M.translation
    jR = np.stack([np.asarray(o.placement.rotation) for o in objs])  # object in its joint frame

    norms = np.linalg.norm(offsets_m, axis=2)  # (S, G)
    worst_shift = (norms[:, first] + norms[:, second]).max(axis=0)  # (K,) the most any variant moves a pair's distance

    def exact(s, k, i, q=None):
        """Pair ``k``'s signed distance at sample ``i`` (or at configuration ``q``), variant ``s``
        (None: nominal)."""
        a, b = int(first[k]), int(second[k])
        if q is None:
            Ma_R, Mb_R, ta, tb = R_obj[i, a], R_obj[i, b], t_obj[i, a], t_obj[i, b]
        else:
            pin.updateGeometryPlacements(cm.model, cm.data, cm.geom_model, gd, q)
            Ma, Mb = gd.oMg[a], gd.oMg[b]
            Ma_R, Mb_R, ta, tb = Ma.rotation.copy(), Mb.rotation.copy(), Ma.translation.copy(), Mb.translation.copy()
        if s is not None:
            ta = ta + Ma_R @ jR[a].T @ offsets_m[s, a]
            tb = tb + Mb_R @ jR[b].T @ offsets_m[s, b]
        gd.oMg[a] = pin.SE3(Ma_R, ta)
        gd.oMg[b] = pin.SE3(Mb_R, tb)
        return float(pin.computeDistance(cm.geom_model, gd, int(k)).min_distance)

    # Nominal distances D (n, K), exact where a variant could reach the minimum and a lower bound
    # elsewhere: along the path a pair's distance changes by at most its levers times the joint
    # steps (conservative advancement), so from an exact value the next sample whose bound could
    # fall below the threshold (the best so far plus what the variants can shift) is computed.
    L = cm.pair_levers()
    steps = np.vstack([np.zeros((1, Q.shape[1])), np.abs(np.diff(Q, axis=0))])
    D = np.empty((n, K))
    best_nominal = math.inf
    evaluated = 0
    for k in np.argsort([exact(None, k, 0) for k in range(K)], kind="stable"):
        lever = L[k]
        P = np.cumsum(steps @ np.where(lever > 0, lever, 0.0)) if np.all(np.isfinite(lever)) else np.cumsum(np.where(steps.sum(1) > 0, np.inf, 0.0))
        i = 0
        d = exact(None, k, 0)
        D[0, k] = d
        evaluated += 1
        while True:
            best_nominal = min(best_nominal, d)
            threshold = best_nominal + worst_shift[k] + worst_shift.max()
            j = max(i + 1, int(np.searchsorted(P, P[i] + d - threshold, side="left"))) if np.isfinite(P[-1]) else i + 1
            j = min(j, n)
            D[i + 1:j, k] = d - (P[i + 1:j] - P[i])
            if j >= n:
                break
            d = exact(None, k, j)
            D[j, k] = d
            evaluated += 1
            i = j
    # Per pair, the samples a variant's minimum can be at: those whose nominal distance (or its
    # lower bound) is within what the variants can shift of the nominal minimum, one per relative
    # pose of the pair's bodies, at most `per_pair` of them spread along the path (always with
    # the pair's nominal minimum), in increasing nominal distance.
    reach = best_nominal + worst_shift.max()
    order = []
    for k in range(K):
        a, b = first[k], second[k]
        near = np.flatnonzero(D[:, k] - worst_shift[k] <= reach)
        if not near.size:
            order.append(near)
            continue
        rel_R = np.einsum("nji,njk->nik", R_obj[near, a], R_obj[near, b])
        rel_t = np.einsum("nji,nj->ni", R_obj[near, a], t_obj[near, b] - t_obj[near, a])
        key = np.round(np.concatenate([rel_R.reshape(len(near), 9), rel_t], axis=1), 12)
        near = np.sort(near[np.unique(key, axis=0, return_index=True)[1]])
        if len(near) > per_pair:
            keep = np.unique(np.round(np.linspace(0, len(near) - 1, per_pair)).astype(int))
            near = np.union1d(near[keep], [near[np.argmin(D[near, k])]])
        order.append(near[np.argsort(D[near, k], kind="stable")])
    Dmin = np.array([D[o[0], k] if o.size else np.inf for k, o in enumerate(order)])

    out_d = np.empty(S)
    out_k = np.empty(S, dtype=int)
    out_i = np.empty(S, dtype=int)
    for s in range(S):
        bound = norms[s, first] + norms[s, second]  # (K,)
        best, bk, bi = math.inf, -1, -1
        for k in np.argsort(Dmin - bound, kind="stable"):
            if Dmin[k] - bound[k] >= best:
                break
            for i in order[k]:
                if D[i, k] - bound[k] >= best:
                    break
                d = exact(s, k, i)
                evaluated += 1
                if d < best:
                    best, bk, bi = d, int(k), int(i)
        if refine and n > 1 and bk >= 0:
            lo, hi = max(bi - 1, 0), min(bi + 1, n - 1)

            def along(x, s=s, k=bk, lo=lo, hi=hi):
                u = x * (hi - lo) + lo
                i0 = min(int(math.floor(u)), hi - 1)
                f = u - i0
                return exact(s, k, None, (1 - f) * Q[i0] + f * Q[i0 + 1])

            r = minimize_scalar(along, bounds=(0.0, 1.0), method="bounded", options={"xatol": 1e-6})
            best = min(best, float(r.fun))
        out_d[s], out_k[s], out_i[s] = best, bk, bi
    return VariantClearance(out_d, out_k, out_i, evaluated)
