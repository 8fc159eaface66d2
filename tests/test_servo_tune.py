"""Tuning: the spec is explicit and checked; BBCPD meets it, the low-CoG tilt needs other gains."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from headdesign.servo.model import Gains, ServoLoad, load_servo_model, simulate, step_command
from headdesign.servo.tune import StepSpec, compute_margins, compute_step_metrics, verify
from headdesign.study import load_study, run_study


@pytest.fixture(scope="session")
def pid_bbcpd(root):
    return run_study(load_study(root / "studies" / "pid.toml"))


@pytest.fixture(scope="session")
def pid_low_cog(root):
    return run_study(load_study(root / "studies" / "pid_low_cog.toml"))


def test_step_metrics_on_a_known_response():
    spec = StepSpec(duration_s=1.0, hold_s=0.3)
    t = np.arange(1001) * 1e-3
    A = spec.amplitude_rad
    y = np.where(t < spec.t_step_s, 0.0, A * (1 - np.exp(-(t - spec.t_step_s) / 0.05)))
    m = compute_step_metrics(t, y, 0.0, spec)
    # First-order: settles into the band at tau * ln(A/band).
    assert m.settling_time_s == pytest.approx(0.05 * math.log(A / spec.band_rad), abs=2e-3)
    assert m.overshoot_rad == 0.0 and m.settled


def test_bbcpd_meets_the_spec_in_the_nonlinear_model(pid_bbcpd):
    d = pid_bbcpd.to_dict()
    assert pid_bbcpd.meets_spec
    for j, v in d["servos"].items():
        assert v["meets_spec"], j
        assert v["step"]["overshoot_deg"] <= 0.022 + 1e-9
        assert v["step"]["fluctuation_deg"] <= 0.022 + 1e-9
        assert v["margins"]["phase_deg"] >= 45 and v["margins"]["gain_db"] >= 6
        assert set(v) >= {"Kp", "Ki", "Kd", "units", "firmware", "step", "margins", "tuner"}
        assert v["step"]["amplitude_deg"] == pytest.approx(20.0)
    json.dumps(d)  # serialisable


def test_selected_gains_re_simulated_independently(pid_bbcpd):
    """Re-run the selected tilt gains through the batch simulator: same verdict."""
    s = pid_bbcpd.servos["tilt"]
    spec = s.selected.spec
    for posture in spec.postures_rad:
        cmd = step_command(spec.amplitude_rad, spec.duration_s, s.model.parameters.sample_period_s, posture, spec.t_step_s)
        r = simulate(s.model.parameters, s.load, (s.selected.gains.kp, s.selected.gains.ki, s.selected.gains.kd), cmd)
        m = compute_step_metrics(r.t_s, r.position_rad[:, 0], posture, spec)
        assert m.meets(spec)


def test_low_cog_tilt_needs_different_gains(pid_bbcpd, pid_low_cog):
    bb, lc = pid_bbcpd.servos["tilt"], pid_low_cog.servos["tilt"]
    cross = verify(lc.model, lc.load, bb.selected.gains, lc.selected.spec, "bbcpd gains")
    assert not cross.meets_spec
    assert lc.load.gravity_amplitude_Nm > 50 * bb.load.gravity_amplitude_Nm


def test_low_cog_tilt_cannot_meet_the_spec_and_says_by_how_much(pid_low_cog):
    v = pid_low_cog.to_dict()["servos"]["tilt"]
    assert not v["meets_spec"]
    assert any(x > 0 for x in v["shortfall"].values())
    # The physics behind it: holding gravity at 90 deg leaves little torque to accelerate.
    s = pid_low_cog.servos["tilt"]
    assert s.load.gravity_amplitude_Nm > 0.8 * s.model.parameters.max_torque_Nm


def test_paper_gains_reported_under_the_scale_table(pid_bbcpd):
    v = pid_bbcpd.to_dict()["servos"]["tilt"]["paper_gains_in_model"]
    fw = pid_bbcpd.servos["tilt"].model.firmware
    assert v["firmware"]["Kp"] == pytest.approx(0.60, rel=1e-9)
    assert v["Kp"] == pytest.approx(0.60 * fw.kp_unit, rel=1e-9)


def test_margins_detect_instability(root):
    m = load_servo_model(root / "studies" / "servos" / "ht_s_4315.toml")
    mg = compute_margins(m, ServoLoad("tilt", 0.02), Gains(5000.0, 0.0, 0.0))
    assert not (mg["closed_loop_stable"] and mg["phase_deg"] >= 45)


def test_tune_cli_exit_codes(root, tmp_path, capsys):
    from headdesign.cli import main

    out = tmp_path / "lc.json"
    rc = main(["tune", str(root / "studies/pid_low_cog.toml"), "--json", str(out), "--figure-dir", str(tmp_path), "-q"])
    assert rc == 1
    err = capsys.readouterr().err
    assert "servos.tilt: no gains found that meet the spec" in err
    assert json.loads(out.read_text())["servos"]["tilt"]["meets_spec"] is False


def test_tune_cli_bad_spec(root, tmp_path, capsys):
    from headdesign.cli import main

    p = tmp_path / "pid.toml"
    text = (root / "studies/pid.toml").read_text().replace('"designs/', f'"{root}/studies/designs/').replace('"servos/', f'"{root}/studies/servos/')
    p.write_text(text.replace("hold_s = 0.3", "hold_s = 0.9"))
    assert main(["tune", str(p)]) == 2
    assert "spec.hold_s" in capsys.readouterr().err
