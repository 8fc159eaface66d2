"""Clearance along a motion, and the range a joint can use before two parts touch.

Both are made of :meth:`CollisionModel.distances` calls (coal's signed distances through
``pin.computeDistances``), one configuration at a time; a contact angle is refined by
``scipy.optimize.brentq`` on the distance of the pair that touches.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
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

    Each side is stepped by ``step_rad`` (the limit itself is the last step); at the first step
    where a checked pair's distance is <= 0, the contact angle of each such pair is refined by
    ``brentq`` (to ``tol_rad``) between that step and the one before, and the one nearest ``q0``
    stops the side. A side with no contact stops at its limit. When ``q0`` itself has a pair in
    contact, both sides stop at ``q0`` on that pair.

    Args:
        cm: The collision model.
        joint: A free joint.
        lower_rad / upper_rad: The limits to search to, rad (``lower <= q0[joint] <= upper``).
        q0: Start configuration (default: neutral), rad.
        step_rad: Search step, rad. A part that sweeps through another within one step (thinner
            than a step's arc) passes unseen: keep it below the thinnest part's angular width.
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

    def side(limit: float) -> RangeEnd:
        if limit == a0:
            return RangeEnd(float(limit), LIMIT, None)
        sign = 1.0 if limit > a0 else -1.0
        n = math.ceil(abs(limit - a0) / step_rad - 1e-9)
        angles = [a0 + sign * step_rad * k for k in range(1, n)] + [limit]
        prev = a0
        for a in angles:
            d = cm.distances(at(a))
            hits = np.flatnonzero(d <= 0.0)
            if hits.size:
                roots = []
                for k in hits:
                    k = int(k)
                    r = brentq(lambda x: _touching_negative(cm.pair_distance(at(x), k)), prev, a, xtol=tol_rad)
                    roots.append((abs(r - a0), float(r), k))
                _, r, k = min(roots)
                return RangeEnd(r, CONTACT, cm.pairs[k])
            prev = a
        return RangeEnd(float(limit), LIMIT, None)

    return UsableRange(joint, a0, float(lower_rad), float(upper_rad), side(lower_rad), side(upper_rad))
