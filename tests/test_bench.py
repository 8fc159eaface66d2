"""The bench in emulation (headdesign/gaze/bench.py): the gaze study's cameras as built, on
emulated servos, served as MJPEG streams and read back through cv2.VideoCapture by URL.

Truth: an error the test injects (a servo zero the encoder does not see, a shaft moved under the
servo's own lock) shows in the frames: they match the bench rendered at the physical angles and
not at the angles the encoders report."""

from __future__ import annotations

import math
from dataclasses import replace
from urllib.request import urlopen

import numpy as np
import pytest

from conftest import STUDIES
from headdesign.checks import load_study
from headdesign.design import load_design
from headdesign.dynamics import build_head_model
from headdesign.gaze import scene as S
from headdesign.gaze.bench import VirtualBench
from headdesign.gaze.sources import open_source
from headdesign.gaze.stream import FrameStream
from headdesign.servo import EmulatedServo, compute_servo_load, load_register_map, load_servo_model


@pytest.fixture(scope="module")
def bench():
    study = load_study(STUDIES / "gaze.toml")
    zero = {"tilt": 4.0, "left_pan": -3.0, "right_pan": 2.0}  # deg, the test's own: hidden from the encoders
    errors = {**{k: [0.0, 0.0, 0.0] for k in study.errors if k != "servo_zero_deg"}, "servo_zero_deg": zero}
    study = replace(study, errors=errors, noise_std=0.0, blur_px=0.0)
    design = load_design(study.design)
    head = build_head_model(design)
    model = load_servo_model(STUDIES / "servos" / "ht_s_4315.toml")
    rmap = load_register_map(model.register_map)
    servos = {j: EmulatedServo(i, rmap, model, compute_servo_load(head, j)) for i, j in enumerate(("left_pan", "tilt", "right_pan"), 1)}
    b = VirtualBench(study, servos, head, {j: design.drive_direction(j) for j in servos}, design.calibration_distance_m)
    return b, zero, design


def _mean_abs(a, b):
    return float(np.mean(np.abs(a.astype(int) - b.astype(int))))


def test_frames_show_the_physical_angles_not_the_reported_ones(bench):
    b, zero, design = bench
    shaft = {"tilt": math.radians(-6.0), "left_pan": math.radians(8.0), "right_pan": math.radians(-5.0)}
    for j, th in shaft.items():
        with b.servos[j].lock:  # the emulator's truth: where the shaft stands
            b.servos[j]._theta = th
            b.servos[j]._omega = 0.0
    reported = np.array([design.drive_direction(j) * shaft[j] for j in ("tilt", "left_pan", "right_pan")])
    np.testing.assert_allclose(b.reported_q(), reported, atol=1e-12)
    physical = reported + np.radians([zero["tilt"], zero["left_pan"], zero["right_pan"]])
    np.testing.assert_allclose(b.true_q(), physical, atol=1e-12)
    with FrameStream(b.cameras(), controls=b.controls(), fps=30.0) as stream:
        for side in ("left", "right"):
            with open_source(stream.urls[side], b.study.intrinsics, f"--{side}") as src:
                got = src.grab()
            at = {name: S.render(b.scenes["board"][side], b.truth.intrinsics, *b.truth.world_to_camera(side, q))
                  for name, q in (("physical", physical), ("reported", reported))}
            assert _mean_abs(got, at["physical"]) < 2.0  # JPEG at quality 95
            assert _mean_abs(got, at["reported"]) > 8.0 * _mean_abs(got, at["physical"])
        # The rings, put up over HTTP as a person at the bench would.
        base = stream.urls["left"].rsplit("/", 1)[0]
        assert urlopen(f"{base}/show/rings", timeout=5).read() == b"ok\n"
        with open_source(stream.urls["left"], b.study.intrinsics, "--left") as src:
            got = src.grab()
        rings = S.render(b.scenes["rings"]["left"], b.truth.intrinsics, *b.truth.world_to_camera("left", physical))
        assert _mean_abs(got, rings) < 2.0
        urlopen(f"{base}/show/board", timeout=5).read()
