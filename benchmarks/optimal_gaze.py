"""One lookup of the pyramid table against one BVP solve, side by side in one run (seed 002,
Sec. 6 and 9: the table exists so that no boundary-value problem is solved in real time).

Builds the table of Eq. 39's cube (edge 2, from C = (1, 2, 1)), then times, for the same random
final points D inside it: the lookup (pyramid, barycentric weights, interpolated T(0): what a
controller does per gaze shift) and the BVP solve of the same shift (``solve_shift``, scipy's
``solve_bvp``, the package's default tolerance). Prints both, their ratio (target: >= 1000x)
and the lookup's torque error against the BVP. Usage: python benchmarks/optimal_gaze.py [--shifts 5]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from headdesign.optimal_gaze.lut import build_table
from headdesign.optimal_gaze.shift import solve_shift


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shifts", type=int, default=5, help="random final points to time the BVP on (default 5)")
    args = ap.parse_args()
    C, lower, upper = (1.0, 2.0, 1.0), np.array([5.0, -1.0, 2.0]), np.array([7.0, 1.0, 4.0])
    table = build_table(C, lower, upper, 2.0, workers=1)
    rng = np.random.default_rng(0)
    Ds = lower + rng.uniform(0, 1, (args.shifts, 3)) * (upper - lower)
    reps = 5000
    t0 = time.perf_counter()
    for k in range(reps):
        table.lookup(Ds[k % len(Ds)])
    lookup_s = (time.perf_counter() - t0) / reps
    bvp, err = [], []
    for D in Ds:
        t0 = time.perf_counter()
        s = solve_shift(C, D)
        bvp.append(time.perf_counter() - t0)
        err.append(np.linalg.norm(table.lookup(D)[2] - s.T0) / np.linalg.norm(s.T0))
    bvp_s = float(np.mean(bvp))
    print(f"lookup: {lookup_s * 1e6:.1f} µs per shift ({1 / lookup_s:,.0f} per s)")
    print(f"BVP:    {bvp_s:.2f} s per shift (mean of {len(Ds)}; solve_bvp, tol 1e-7)")
    print(f"ratio:  {bvp_s / lookup_s:,.0f}x (target >= 1000x)")
    print(f"lookup torque error against the BVP (tile 2): max {max(err):.3f}, mean {np.mean(err):.3f} (relative)")


if __name__ == "__main__":
    main()
