"""Motion profiles: exact kinematics of the paper's run, limits of trapezoid and S-curve."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from headdesign.errors import StudyError
from headdesign.dynamics import build_ramp_cruise, build_s_curve, build_trapezoid, load_csv

JOINTS = ("tilt", "left_pan", "right_pan")


def test_paper_run_kinematics():
    tr = build_ramp_cruise("tilt", math.pi / 3, 0.5, math.radians(90), joints=JOINTS)
    alpha = (math.pi / 3) / 0.5
    np.testing.assert_allclose(tr.a(0.0)[0], [alpha, 0, 0], rtol=1e-12)
    np.testing.assert_allclose(tr.v(0.5)[0, 0], math.pi / 3, rtol=1e-12)
    np.testing.assert_allclose(tr.q(0.5)[0, 0], 0.5 * alpha * 0.25, rtol=1e-12)  # 15 deg
    t90 = tr.time_at_angle("tilt", math.radians(90))
    assert t90 == pytest.approx(0.5 + (math.radians(90) - math.radians(15)) / (math.pi / 3), rel=1e-12)
    np.testing.assert_allclose(tr.a(t90)[0, 0], 0.0, atol=1e-12)  # cruising, no deceleration
    assert tr.time_at_angle("tilt", 0.0) == 0.0
    assert tr.time_at_angle("tilt", math.radians(120)) is None


def test_held_joints_stay_put():
    tr = build_ramp_cruise("tilt", 1.0, 0.5, 1.0, joints=JOINTS, hold_rad={"left_pan": 0.2})
    t = tr.sample_times(0.01)
    np.testing.assert_allclose(tr.q(t)[:, 1], 0.2, atol=0)
    np.testing.assert_allclose(tr.v(t)[:, 1:], 0.0, atol=0)


@settings(max_examples=40, deadline=None, derandomize=True)
@given(st.floats(-2.0, 2.0), st.floats(0.05, 3.0), st.floats(0.2, 5.0), st.floats(1.0, 40.0), st.floats(5.0, 500.0), st.booleans())
def test_rest_to_rest_profiles_respect_their_limits(start, span, vmax, amax, jmax, up):
    end = start + (span if up else -span)
    for tr in (build_trapezoid("tilt", start, end, vmax, amax), build_s_curve("tilt", start, end, vmax, amax, jmax)):
        t = tr.sample_times(tr.duration_s / 2000)
        q, v, a = tr.q(t)[:, 0], tr.v(t)[:, 0], tr.a(t)[:, 0]
        assert q[0] == pytest.approx(start, abs=1e-12)
        assert q[-1] == pytest.approx(end, abs=1e-9)
        assert abs(v[0]) < 1e-12 and abs(v[-1]) < 1e-9
        assert np.max(np.abs(v)) <= vmax * (1 + 1e-9)
        assert np.max(np.abs(a)) <= amax * (1 + 1e-9)
        # monotonic motion towards the target
        assert np.all(np.diff(q) * np.sign(end - start) >= -1e-12)


def test_s_curve_is_jerk_limited():
    tr = build_s_curve("tilt", 0.0, 1.0, 2.0, 10.0, 50.0)
    t = tr.sample_times(1e-3)
    jerk = tr.q_pp.derivative(3)(t)
    assert np.max(np.abs(jerk)) <= 50.0 * (1 + 1e-9)
    np.testing.assert_allclose(tr.a(0.0)[0, 0], 0.0, atol=1e-12)  # continuous acceleration


def test_csv_in_degrees(tmp_path):
    p = tmp_path / "run.csv"
    t = np.linspace(0, 1, 21)
    rows = ["t_s,tilt_deg,left_pan_rad"] + [f"{ti},{30 * ti**2},{0.1 * ti}" for ti in t]
    p.write_text("\n".join(rows) + "\n")
    tr = load_csv(p, JOINTS)
    assert tr.joint_names == JOINTS
    np.testing.assert_allclose(tr.q(0.5)[0], [math.radians(7.5), 0.05, 0.0], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(tr.a(0.5)[0, 0], math.radians(60), rtol=1e-6)


@pytest.mark.parametrize(
    "rows, field",
    [
        (["t_s,tilt_deg", "0,0", "1,1"], "t_s"),  # too few samples
        (["t_s,tilt_deg", "0,0", "0.2,1", "0.1,2", "0.3,3", "0.4,4"], "t_s"),  # time not increasing
        (["t_s,tilt_deg", "0,0", "0.1,nan", "0.2,2", "0.3,3"], "tilt_deg"),  # NaN
        (["t_s,tilt", "0,0", "0.1,1", "0.2,2", "0.3,3"], "tilt"),  # no unit suffix
        (["time,tilt_deg", "0,0"], "t_s"),
        (["t_s,neck_deg", "0,0", "0.1,1", "0.2,2", "0.3,3"], "neck"),  # unknown joint
    ],
)
def test_bad_csv(tmp_path, rows, field):
    p = tmp_path / "bad.csv"
    p.write_text("\n".join(rows) + "\n")
    with pytest.raises(StudyError) as info:
        load_csv(p, JOINTS)
    assert info.value.field == field
    assert info.value.file.endswith("bad.csv")


@pytest.mark.parametrize("kw", [dict(speed_rad_s=0.0), dict(accel_time_s=-1.0), dict(end_rad=0.0)])
def test_bad_profile_parameters(kw):
    args = dict(speed_rad_s=1.0, accel_time_s=0.5, end_rad=1.0)
    args.update(kw)
    with pytest.raises(StudyError):
        build_ramp_cruise("tilt", args["speed_rad_s"], args["accel_time_s"], args["end_rad"])
