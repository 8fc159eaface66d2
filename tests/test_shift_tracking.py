"""Seed 002's optimal gaze shift on the head (headdesign/gaze/shift_tracking.py), streamed to the
emulated servos (``gaze --track-shift``).

Truths: LBIN's own fixation point (seed 002's geometry, :func:`lbin.fixation_point`) against the
head's cameras placed by Pinocchio at the joints the mapping gives; the false torsion against
scipy's ``Rotation`` (Listing's rotation built as one turn about the axis ⟂ to both gazes); the
patch's roll and the plain template's error against the warp the rotation makes; the emulator's
shafts against what the bus reported.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from _bench_rig import bench_errors, emulated_bench
from headdesign.cli import main

C, D = np.array([1.0, 0.5, 8.0]), np.array([2.4, -1.2, 6.3])


@pytest.fixture(scope="module")
def rig_and_table(bbcpd):
    from headdesign.dynamics import build_head_model
    from headdesign.gaze.rig import Rig
    from headdesign.optimal_gaze.lut import build_table

    lower = np.floor(D / 0.5) * 0.5
    return Rig(build_head_model(bbcpd)), build_table(C, lower, lower + 0.5, 0.5, workers=1)


def test_the_optimal_shift_puts_lbins_fixation_point_on_both_principal_points(rig_and_table):
    from headdesign.gaze import shift_tracking as T

    rig, table = rig_and_table
    frame = T.HeadFrame.of(rig)
    path = T.optimal_path(table, D, rig, 0.5)
    for t in np.linspace(0.0, 0.5, 6):
        F = frame.to_base(path.lbin_point(t))  # LBIN's fixation point, scaled onto the head
        assert T.fixation_px(rig, path(t), F) < 0.5, t  # at f = 532 px: 0.05 deg
        np.testing.assert_allclose(T.fixation_of(rig, path(t)), F, atol=2e-3)
    assert np.linalg.norm(path.lbin_point(0.0) - C) < 1e-6  # it starts at C ...
    # ... and ends where the table's shift ends: at D to the table's own gaze error
    from headdesign.optimal_gaze.lut import lut_gaze_error_rad

    end = path.lbin_point(0.5)
    worst = max(math.atan2(np.linalg.norm(np.cross(end - e, D - e)), (end - e) @ (D - e)) for e in (np.zeros(3), np.array([0, 1.0, 0])))
    assert worst <= lut_gaze_error_rad(table, D) + 1e-6


def test_the_straight_line_shares_the_ends_and_rests_at_them(rig_and_table):
    from headdesign.gaze import shift_tracking as T

    rig, table = rig_and_table
    opt = T.optimal_path(table, D, rig, 0.5)
    line = T.straight_path(opt(0.0), opt(0.5), 0.5)
    np.testing.assert_allclose(line(0.0), opt(0.0), atol=1e-15)
    np.testing.assert_allclose(line(0.5), opt(0.5), atol=1e-15)
    h = 1e-6
    for t in (0.0, 0.5):
        np.testing.assert_allclose((line(t + h) - line(t - h)) / (2 * h), 0.0, atol=1e-5)
    # they differ in between: in their timing (the optimal shift's torque is about linear in
    # time, T0 (1 - 2t): a cubic profile 3s² - 2s³, against minimum jerk's quintic) more than in
    # their path (over these 14-21 deg, LBIN's is within 0.2 deg of a joint-space line)
    assert np.abs(line(0.125) - opt(0.125)).max() > math.radians(0.5)
    s = 0.25
    cubic = opt(0.0) + (opt(0.5) - opt(0.0)) * (3 * s**2 - 2 * s**3)
    assert np.abs(opt(0.125) - cubic).max() < math.radians(0.2)


def test_the_false_torsion_and_what_ignoring_it_costs(rig_and_table):
    """The false torsion against scipy: Listing's orientation for the camera's gaze is the one
    turn about ẑ × g from the primary position; the camera's own orientation (Pinocchio, in
    seed 002's frame) differs from it by a roll about g, whose angle the package reports."""
    from scipy.spatial.transform import Rotation

    from headdesign.gaze import shift_tracking as T

    rig, table = rig_and_table
    opt = T.optimal_path(table, D, rig, 0.5)
    frame = T.HeadFrame.of(rig)
    cost = T.torsion_cost(rig, opt(0.0), opt(0.5))
    for s in ("left", "right"):
        R0 = frame.R.T @ rig.camera_pose(s, np.zeros(3))[0]  # the camera at the primary position, seed 002's frame
        R1 = frame.R.T @ rig.camera_pose(s, opt(0.5))[0]
        g = R1[:, 2]
        axis = np.cross([0.0, 0.0, 1.0], g)
        listing = Rotation.from_rotvec(axis / np.linalg.norm(axis) * math.acos(g[2])).as_matrix() @ R0
        roll = Rotation.from_matrix(listing.T @ R1).as_rotvec()  # about the camera's own z, the gaze
        assert abs(roll[0]) < 1e-9 and abs(roll[1]) < 1e-9
        assert cost[s]["false_torsion_deg"] == pytest.approx(math.degrees(roll[2]), abs=1e-6)
        assert cost[s]["warped_error_px"] < 0.5
    # where the patch turns by degrees, the plain template (no roll) pays for it
    rolled = max(("left", "right"), key=lambda s: abs(cost[s]["patch_roll_deg"]))
    assert abs(cost[rolled]["patch_roll_deg"]) > 2.0
    assert cost[rolled]["plain_error_px"] > 4 * cost[rolled]["warped_error_px"] + 0.5


def test_track_shift_streams_both_paths_and_reads_the_shafts(tmp_path, capsys):
    z = [0.0, 0.0, 0.0]
    errors = bench_errors({"left": z, "right": z}, {"left": z, "right": z}, {"tilt": 0.0, "left_pan": 0.0, "right_pan": 0.0})
    with emulated_bench(errors) as b:
        argv = ["gaze", "--track-shift", "--port", b.port, "--design", str(b.design_path), "--model", str(b.model_path),
                "--json", str(tmp_path / "t.json")]
        assert main(argv) == 0
        shafts = np.array([b.design.drive_direction(j) * b.servos[j]._theta for j in ("tilt", "left_pan", "right_pan")])
    out = capsys.readouterr().out
    assert "optimal (table)" in out and "straight line" in out and "false torsion" in out, out
    d = json.loads((tmp_path / "t.json").read_text())
    opt, line = d["paths"]
    from headdesign.dynamics import build_head_model
    from headdesign.gaze import shift_tracking as T
    from headdesign.gaze.rig import Rig
    from headdesign.optimal_gaze.lut import build_table

    rig = Rig(build_head_model(b.design))
    lower = np.floor(D / 0.5) * 0.5
    path = T.optimal_path(build_table(C, lower, lower + 0.5, 0.5, workers=1), D, rig, 0.5)
    start, end = path(0.0), path(0.5)
    # A lagging head is no worse than one that never left the start (378 px; 10 % for the servos'
    # overshoot): how far it lags follows the host's load (238 px seen on a loaded CI host).
    frozen = T.fixation_px(rig, start, T.fixation_of(rig, end))
    for p in (opt, line):
        # streamed, not one set point: about 35 commands at ~70 Hz on an idle machine, 4 seen on a
        # loaded CI host (the count follows the host's load: a late command is skipped, not queued)
        assert p["commands"] >= 2 and p["readings"] == p["commands"]
        assert 0.0 < p["max_error_px"] < 1.1 * frozen and p["final_error_px"] < 5, (p["max_error_px"], frozen)
        assert max(abs(v) for v in p["final_error_deg"].values()) < 0.3
    # the last path ends at the shift's end: the emulator's shafts are where the bus said
    got = end + np.radians([line["final_error_deg"][j] for j in ("tilt", "left_pan", "right_pan")])
    np.testing.assert_allclose(got, shafts, atol=1.5 * b.model.parameters.resolution_rad)


def test_the_simulated_servos_lag_in_proportion_to_the_speed_and_settle_after(rig_and_table, root):
    """The report's tracking (the servo simulation at the command rate): a servo loop with
    integral action follows a ramp with a lag that grows with the speed — twice as fast, about
    twice the error — and, at rest after, leaves only the static error (hundredths of a degree)."""
    from headdesign.gaze import shift_tracking as T

    rig, table = rig_and_table
    gains = root / "studies" / "gains" / "bbcpd_tuning.json"
    slow = T.simulated(T.optimal_path(table, D, rig, 1.0), rig, gains).summary()
    fast = T.simulated(T.optimal_path(table, D, rig, 0.5), rig, gains).summary()
    assert 1.5 < fast["max_error_deg"]["left_pan"] / slow["max_error_deg"]["left_pan"] < 2.6
    for s in (slow, fast):
        assert max(abs(v) for v in s["final_error_deg"].values()) < 0.1
