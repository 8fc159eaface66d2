"""What pyproject.toml declares is what the code needs."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

from packaging.requirements import Requirement
from packaging.version import Version

ROOT = Path(__file__).resolve().parents[1]

NUMPY_2_NAMES = {"trapezoid": "2.0"}
"""NumPy functions by the release that added them (numpy 2.0 release notes: ``np.trapezoid``
replaces ``np.trapz``)."""


def _floor(name: str) -> Version:
    deps = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]["dependencies"]
    req = next(Requirement(d) for d in deps if Requirement(d).name == name)
    lows = [Version(s.version) for s in req.specifier if s.operator in (">=", "==", "~=")]
    assert lows, f"{name} has no lower bound in pyproject.toml"
    return max(lows)


def test_numpy_floor_provides_the_functions_the_code_calls():
    used = set()
    for p in (ROOT / "headdesign").rglob("*.py"):
        used |= set(re.findall(r"\bnp\.(\w+)\(", p.read_text(encoding="utf-8")))
    floor = _floor("numpy")
    for name, since in NUMPY_2_NAMES.items():
        if name in used:
            assert floor >= Version(since), f"the code calls np.{name} (NumPy >= {since}) but pyproject.toml allows numpy {floor}"
