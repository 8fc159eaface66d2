"""Where the time of a Fig. 12 fit goes, measured in one run on the same work.

Prints the cost of one design -> URDF -> Pinocchio model rebuild (what every fit evaluation
does), of one torque readout on an existing model, of a full 1 ms torque study, and their
ratios. Usage: python benchmarks/fig12_pipeline.py
"""

from __future__ import annotations

import math
import time
from pathlib import Path

from headdesign.design import load_design
from headdesign.dynamics import build_head_model, build_ramp_cruise, compute_readouts, compute_torque_study

ROOT = Path(__file__).resolve().parents[1]


def timed(fn, n):
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t0) / n


def main():
    d = load_design(ROOT / "studies/designs/bbcpd.toml")
    head = build_head_model(d)
    tr = build_ramp_cruise("tilt", math.pi / 3, 0.5, math.radians(90), joints=head.joint_names)
    t_build = timed(lambda: build_head_model(d.with_values({"catalogue.camera.mass_kg": 0.1})), 20)
    t_read = timed(lambda: compute_readouts(head, tr, "tilt", [0, 90]), 200)
    t_study = timed(lambda: compute_torque_study(head, tr, "tilt", (0, 90)), 5)
    print(f"design -> URDF -> Pinocchio rebuild : {t_build * 1e3:8.2f} ms")
    print(f"two torque readouts (exact states)  : {t_read * 1e3:8.3f} ms")
    print(f"full torque study (1 ms grid + GL)  : {t_study * 1e3:8.2f} ms")
    print(f"ratio rebuild / readouts            : {t_build / t_read:8.1f}x  (the fit is dominated by model rebuilds)")
    print(f"ratio study / readouts              : {t_study / t_read:8.1f}x")


if __name__ == "__main__":
    main()
