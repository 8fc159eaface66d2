"""How long the optimal-gaze study takes, and what it gives.

Runs studies/optimal_gaze.toml in this process (``run_optimal_gaze_study(study, workers=1)``:
every BVP and replay here, so this process's CPU time is the whole cost; the steadier figure on a
shared machine) and, before it, one table corner's BVP (``solve_shift`` at the table's
tolerance, its memo bypassed) and one replay of Eq. 38's linear history (``linear_replay``).
Prints the seconds (wall and CPU). With ``--save FILE`` the study's ``to_dict()`` is written as
JSON; with ``--compare FILE`` it is compared with a saved one: every number that differs by more
than ``--rel`` (default 2e-3) relative is printed, ignoring |x| < 1e-8 and the timings the study
itself measures (lookup_s, bvp_s, speedup).

Usage: python benchmarks/optimal_gaze_speed.py [--parts-only] [--save F] [--compare F] [--rel 2e-3]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
TIMINGS = {"lookup_s", "bvp_s", "speedup"}


def _clock(fn):
    t0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - t0, time.process_time() - c0


def parts() -> None:
    from headdesign.optimal_gaze.lbin import PaperChart
    from headdesign.optimal_gaze.lut import CORNER_TOL, linear_replay
    from headdesign.optimal_gaze.shift import _solve_shift

    C, D = np.array([1.0, 2.0, 1.0]), np.array([6.0, 0.0, 3.0])
    _solve_shift(C, np.array([5.0, 1.0, 2.0]), PaperChart(), CORNER_TOL, 41, 20000, 1e-5)  # first use: imports
    s, dt, dc = _clock(lambda: _solve_shift(C, D, PaperChart(), CORNER_TOL, 41, 20000, 1e-5))
    print(f"one corner's BVP (tol {CORNER_TOL:g}): {dt:.2f} s wall, {dc:.2f} s CPU; {s.nodes} nodes, {s.sol.niter} iterations")
    (sol, _), dt, dc = _clock(lambda: linear_replay(C, s.T0))
    print(f"one replay (DOP853, rtol 1e-10): {dt:.3f} s wall, {dc:.3f} s CPU; {sol.nfev} evaluations")


def study() -> dict:
    from headdesign.checks import load_study
    from headdesign.optimal_gaze.study import run_optimal_gaze_study

    st = load_study(ROOT / "studies" / "optimal_gaze.toml")
    res, dt, dc = _clock(lambda: run_optimal_gaze_study(st, workers=1))
    print(f"the study (workers=1): {dt:.1f} s wall, {dc:.1f} s CPU")
    return json.loads(json.dumps(res.to_dict(), default=_plain))


def _plain(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    raise TypeError(type(o))


def compare(old, new, rel: float, path: str = "") -> int:
    """Print the numbers of ``new`` that differ from ``old`` by more than ``rel``; their count."""
    if isinstance(old, dict):
        return sum(compare(old[k], new.get(k), rel, f"{path}.{k}") for k in old if k not in TIMINGS)
    if isinstance(old, list):
        if len(old) != len(new):
            print(f"{path}: length {len(old)} -> {len(new)}")
            return 1
        return sum(compare(a, b, rel, f"{path}[{i}]") for i, (a, b) in enumerate(zip(old, new)))
    if isinstance(old, (int, float)) and not isinstance(old, bool):
        if max(abs(old), abs(new)) < 1e-8 or abs(old - new) <= rel * max(abs(old), abs(new)):
            return 0
        print(f"{path}: {old!r} -> {new!r} (rel {abs(old - new) / max(abs(old), abs(new)):.2e})")
        return 1
    if old != new:
        print(f"{path}: {old!r} -> {new!r}")
        return 1
    return 0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--parts-only", action="store_true", help="time one BVP and one replay, not the study")
    ap.add_argument("--save", type=Path, help="write the study's to_dict() here (JSON)")
    ap.add_argument("--compare", type=Path, help="compare the study's to_dict() with this saved one")
    ap.add_argument("--rel", type=float, default=2e-3, help="relative difference to report (default 2e-3)")
    args = ap.parse_args()
    parts()
    if args.parts_only:
        return
    d = study()
    if args.save:
        args.save.write_text(json.dumps(d, indent=1))
    if args.compare:
        n = compare(json.loads(args.compare.read_text()), d, args.rel)
        print(f"{n} numbers differ by more than {args.rel:g} relative from {args.compare}")


if __name__ == "__main__":
    main()
