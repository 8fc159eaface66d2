"""The servo zeros on a rig whose errors are chosen outside the package's generator (rotations
2-3 deg, offsets 6-12 mm, zeros 7-22 deg; the servos' static error on): the zero solve through
the design alone against the solve with the rings at the initial position (Eq. 13's p_c) and the
optical centres across their axes as unknowns. ``python benchmarks/gaze_zeros.py``; the bound
is tested in ``tests/test_gaze_review.py``."""

import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from test_gaze_review import DESIGNS, GAINS, _outside_rig  # noqa: E402

from headdesign.design import load_design  # noqa: E402
from headdesign.dynamics import build_head_model  # noqa: E402
from headdesign.gaze import calibrate as C  # noqa: E402
from headdesign.gaze.rig import JOINTS, SIDES, Rig, RigErrors  # noqa: E402
from headdesign.gaze.servo_drive import ServoDrive  # noqa: E402

err = _outside_rig()
truth = Rig(build_head_model(load_design(DESIGNS / "bbcpd.toml")), errors=err)
kw = {"noise_std": 1.0, "rng": np.random.default_rng(5)}
cal, rig = C.calibrate_camera_poses(truth, C.from_initial_position(ServoDrive(truth, GAINS)), render_kw=kw)
z = C.calibrate_servo_zeros(rig, C.from_zero(ServoDrive(rig, GAINS)), 0.25, render_kw=kw,
                            initial_q=C.from_initial_position(ServoDrive(rig, GAINS))(np.zeros(3)))
steps = np.array([z.steps_rad[j] for j in JOINTS])
design_only = C.solve_zeros(rig.with_errors(RigErrors()), [(s, steps, z.p_0[s]) for s in SIDES], 0.25)
print("offset left after the adjustment (mm):", {s: np.round(rig.errors.camera(s).o * 1e3, 3).tolist() for s in SIDES})
for j in JOINTS:
    print(f"{j:9s} zero error: through the design alone {math.degrees(design_only[j] - err.servo_zero_rad[j]):+.4f} deg, "
          f"with p_c {math.degrees(z.estimated_rad[j] - err.servo_zero_rad[j]):+.4f} deg")
