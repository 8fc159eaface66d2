"""Is a committed report what the code generates? The same words, and the same numbers to the
printed digits (``rel_tol``), where round-off (|x| < 1e-8 on both sides: a fit residual of 1e-11,
a torque of 1e-16 N·m) counts as zero rather than as a digit to pin. ``headdesign report
--check`` and the tests use it, as ``urdf --check`` does for the URDFs."""

from __future__ import annotations

import math
import re

NUMBER = re.compile(r"[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?")

REL_TOL = 2e-3
"""Numbers agree to the report's printed digits (it prints four significant ones)."""


def compare_reports(new: str, committed: str, rel_tol: float = REL_TOL) -> list[str]:
    """What differs, one line each (empty: the same report): a changed word on a line names
    the line; a changed number names the line, the committed number and the new one."""
    out = []
    new_lines, old_lines = new.splitlines(), committed.splitlines()
    if len(new_lines) != len(old_lines):
        out.append(f"{len(old_lines)} lines, now {len(new_lines)}")
    for k, (a, b) in enumerate(zip(new_lines, old_lines), start=1):
        if NUMBER.split(a) != NUMBER.split(b):
            out.append(f"line {k}: the text differs: {_clip(b)!r} is now {_clip(a)!r}")
            continue
        for x, y in zip(NUMBER.findall(a), NUMBER.findall(b)):
            u, v = float(x), float(y)
            if abs(u) < 1e-8 and abs(v) < 1e-8:
                continue
            if not math.isclose(u, v, rel_tol=rel_tol):
                out.append(f"line {k}: {y} is now {x}")
    return out


def _clip(s: str, n: int = 100) -> str:
    return s if len(s) <= n else s[: n - 1] + "…"
