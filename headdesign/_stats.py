"""The confidence a Monte Carlo or scene count gives its numbers, stated beside them.

Three statements, each at ``confidence`` (95 % unless told):

- a mean: Student's t interval (:func:`mean_interval`), for a mean over random scenes or builds;
- a fraction passing: the exact (Clopper-Pearson) interval of scipy's ``binomtest``
  (:func:`proportion_interval`), for ``k`` of ``n`` samples meeting a limit;
- a worst case: the largest of ``n`` independent draws is above the ``p``-quantile of their
  distribution with probability ``1 - p**n``, whatever the distribution; so with confidence
  ``c`` at least ``p = (1 - c)**(1/n)`` of all draws lie at or below it (:func:`coverage_of_max`:
  29 draws cover 90 %, 59 draws 95 %).
"""

from __future__ import annotations

import math

import numpy as np

CONFIDENCE = 0.95


def mean_interval(x, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """(mean, half-width) of the ``confidence`` t interval of the mean of ``x`` (finite values;
    half-width inf for fewer than two)."""
    from scipy import stats

    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return math.nan, math.inf
    if x.size < 2:
        return float(x.mean()), math.inf
    se = float(x.std(ddof=1)) / math.sqrt(x.size)
    return float(x.mean()), float(stats.t.ppf(0.5 + confidence / 2, x.size - 1)) * se


def proportion_interval(k: int, n: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """The exact (Clopper-Pearson) ``confidence`` interval of a fraction ``k`` of ``n``."""
    from scipy import stats

    ci = stats.binomtest(int(k), int(n)).proportion_ci(confidence_level=confidence, method="exact")
    return float(ci.low), float(ci.high)


def coverage_of_max(n: int, confidence: float = CONFIDENCE) -> float:
    """The fraction of a distribution that lies at or below the largest of ``n`` independent
    draws from it, with ``confidence`` (distribution-free): ``(1 - confidence)**(1/n)``."""
    return (1.0 - confidence) ** (1.0 / n) if n > 0 else 0.0


def draws_to_cover(p: float, confidence: float = CONFIDENCE) -> int:
    """The fewest independent draws whose largest lies at or above the ``p``-quantile with
    ``confidence``: the smallest n with ``1 - p**n >= confidence``."""
    return math.ceil(math.log(1.0 - confidence) / math.log(p))
