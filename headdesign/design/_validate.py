"""Checks of single numbers shared by the design's dataclasses (private to the design stage)."""

from __future__ import annotations

import math

from ..errors import DesignError


def check_finite(name: str, v: float) -> None:
    """Raise :class:`DesignError` unless ``v`` is a finite number (bools are not numbers)."""
    if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
        raise DesignError(None, name, f"must be a finite number, got {v!r}")


def check_positive(name: str, v: float) -> None:
    """Raise :class:`DesignError` unless ``v`` is a finite number > 0."""
    check_finite(name, v)
    if v <= 0:
        raise DesignError(None, name, f"must be > 0, got {v}")
