"""Tuning: the spec is explicit and checked; BBCPD meets it, the low-CoG tilt needs other gains."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from headdesign.servo import Gains, ServoLoad, load_servo_model, simulate, step_command
from headdesign.servo import StepSpec, compute_margins, compute_step_metrics, verify
from headdesign.checks import load_study, run_study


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


def test_selected_gains_meet_the_spec_in_an_independent_integration(pid_bbcpd):
    """The BBCPD's selected gains, run through the independent solve_ivp integration of the
    continuous plant (tests/test_servo_independent.py, no code of the servo model), meet the
    spec at every posture, settling within 5 ms of the model."""
    from test_servo_independent import independent_response

    for j, s in pid_bbcpd.servos.items():
        g, spec, p = s.selected.gains, s.selected.spec, s.model.parameters
        for posture in spec.postures_rad:
            cmd = step_command(spec.amplitude_rad, spec.duration_s, p.sample_period_s, posture, spec.t_step_s)
            model = simulate(p, s.load, (g.kp, g.ki, g.kd), cmd)
            integ0 = s.load.gravity_Nm(posture) / p.torque_per_duty_Nm / g.ki
            ode = independent_response(p, s.load, (g.kp, g.ki, g.kd), cmd, model.position_rad[0, 0], integ0)
            m = compute_step_metrics(model.t_s, ode, posture, spec)
            assert m.meets(spec), f"{j} from {math.degrees(posture):g} deg: the tuned gains miss the spec in an independent integration"
            assert m.settling_time_s == pytest.approx(compute_step_metrics(model.t_s, model.position_rad[:, 0], posture, spec).settling_time_s,
                                                      abs=0.005)


def test_low_cog_tilt_needs_different_gains(pid_bbcpd, pid_low_cog):
    bb, lc = pid_bbcpd.servos["tilt"], pid_low_cog.servos["tilt"]
    cross = verify(lc.model, lc.load, bb.selected.gains, lc.selected.spec, "bbcpd gains")
    assert not cross.meets_spec
    assert lc.load.gravity_amplitude_Nm > 50 * bb.load.gravity_amplitude_Nm


def test_low_cog_tilt_meets_the_spec_but_slower(pid_bbcpd, pid_low_cog):
    bb, lc = pid_bbcpd.servos["tilt"].selected, pid_low_cog.servos["tilt"].selected
    assert lc.meets_spec
    assert lc.worst_step.settling_time_s > 2.5 * bb.worst_step.settling_time_s
    # The physics behind it: holding gravity near 90 deg leaves little torque to accelerate,
    # and no controller beats the bang-bang bound.
    s = pid_low_cog.servos["tilt"]
    assert s.load.gravity_amplitude_Nm > 0.8 * s.model.parameters.max_torque_Nm
    for st in lc.steps:
        assert st.settling_time_s >= st.minimum_move_time_s


def test_paper_gains_verdict_matches_an_independent_simulation(pid_bbcpd):
    """The paper's tilt gains under the scale table: the reported verdict equals a batch
    re-simulation's, and the linear loop's stability agrees with the closed-loop poles."""
    s = pid_bbcpd.servos["tilt"]
    o = s.printed_gains
    spec = o.spec
    for st in o.steps:
        cmd = step_command(spec.amplitude_rad, spec.duration_s, s.model.parameters.sample_period_s, st.posture_rad, spec.t_step_s)
        r = simulate(s.model.parameters, s.load, (o.gains.kp, o.gains.ki, o.gains.kd), cmd)
        m = compute_step_metrics(r.t_s, r.position_rad[:, 0], st.posture_rad, spec)
        assert m.meets(spec) == st.meets(spec)
        assert m.overshoot_rad == pytest.approx(st.overshoot_rad, rel=1e-9, abs=1e-12)
    assert o.margins["closed_loop_stable"] == (o.margins["phase_deg"] > 0 and o.margins["gain_db"] > 0)


def test_margins_shrink_with_gain_and_agree_with_the_poles(root):
    m = load_servo_model(root / "studies" / "servos" / "ht_s_4315.toml")
    load = ServoLoad("tilt", 0.02)
    pms, stable = [], []
    for kp in (5.0, 50.0, 500.0, 2000.0):
        mg = compute_margins(m, load, Gains(kp, 1.0, 0.05))
        pms.append(mg["phase_deg"])
        stable.append(mg["closed_loop_stable"])
        assert mg["closed_loop_stable"] == (mg["gain_db"] > 0)
    assert all(a >= b for a, b in zip(pms, pms[1:]))
    assert stable[0] and not stable[-1]


def test_hunting_within_the_band_is_not_accepted():
    """A limit cycle of one count inside the band fails the spec (no oscillation)."""
    spec = StepSpec(duration_s=1.0, hold_s=0.3)
    t = np.arange(1001) * 1e-3
    A = spec.amplitude_rad
    q = 2 * math.pi / 16384
    y = np.where(t < 0.05, A * t / 0.05, A + 0.4 * q * np.sign(np.sin(2 * math.pi * 50 * t)))
    m = compute_step_metrics(t, y, 0.0, spec)
    assert m.fluctuation_rad < spec.band_rad and m.reversals > 10
    assert not m.meets(spec)


def test_creep_is_not_fluctuation():
    spec = StepSpec(duration_s=1.0, hold_s=0.3)
    t = np.arange(1001) * 1e-3
    y = spec.amplitude_rad * 0.9 + 0.01 * t  # slow monotone creep, far from the target
    m = compute_step_metrics(t, y, 0.0, spec)
    assert m.fluctuation_rad < 1e-9 and m.reversals == 0 and not m.settled


def test_a_spec_no_gains_can_meet_exits_1_with_the_best(root, tmp_path, capsys):
    """A settling window shorter than the low-CoG tilt's bang-bang bound from 70 deg."""
    from headdesign.cli import main

    p = tmp_path / "pid.toml"
    text = (root / "studies/pid_low_cog.toml").read_text().replace('"designs/', f'"{root}/studies/designs/').replace('"servos/', f'"{root}/studies/servos/')
    text = text.replace("duration_s = 1.2", "duration_s = 0.6")
    assert "duration_s = 0.6" in text
    p.write_text(text)
    out = tmp_path / "lc.json"
    rc = main(["tune", str(p), "--json", str(out), "--figure-dir", str(tmp_path), "-q"])
    assert rc == 1
    err = capsys.readouterr().err
    assert "servos.tilt: no gains found that meet the spec" in err
    assert json.loads(out.read_text())["servos"]["tilt"]["meets_spec"] is False


def test_tune_cli_bad_spec(root, tmp_path, capsys):
    from headdesign.cli import main

    p = tmp_path / "pid.toml"
    text = (root / "studies/pid.toml").read_text().replace('"designs/', f'"{root}/studies/designs/').replace('"servos/', f'"{root}/studies/servos/')
    p.write_text(text.replace("hold_s = 0.3", "hold_s = 1.5"))
    assert main(["tune", str(p)]) == 2
    assert "spec.hold_s" in capsys.readouterr().err


def test_tuning_hides_only_the_warnings_it_expects(root, monkeypatch):
    """python-control's expected fallback warning on these loops stays quiet, but any other
    warning from step_info or stability_margins reaches the user."""
    import warnings

    import control as ct

    m = load_servo_model(root / "studies" / "servos" / "ht_s_4315.toml")
    load = ServoLoad("tilt", 0.02)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        compute_margins(m, load, Gains(50.0, 1.0, 0.05))  # the frd fallback is expected here: no warning
    real_margins, real_info = ct.stability_margins, ct.step_info

    def loud_margins(*a, **k):
        warnings.warn("something new from python-control", UserWarning)
        return real_margins(*a, **k)

    def loud_info(*a, **k):
        warnings.warn("a step_info warning", RuntimeWarning)
        return real_info(*a, **k)

    monkeypatch.setattr(ct, "stability_margins", loud_margins)
    monkeypatch.setattr(ct, "step_info", loud_info)
    with pytest.warns(UserWarning, match="something new from python-control"):
        compute_margins(m, load, Gains(50.0, 1.0, 0.05))
    spec = StepSpec(duration_s=1.0, hold_s=0.3)
    t = np.arange(1001) * 1e-3
    with pytest.warns(RuntimeWarning, match="a step_info warning"):
        compute_step_metrics(t, np.where(t < spec.t_step_s, 0.0, spec.amplitude_rad), 0.0, spec)


def test_shipped_gains_are_what_the_pid_study_tunes(root, pid_bbcpd):
    """studies/gains/bbcpd_tuning.json (what the envelope check evaluates) holds the gains
    studies/pid.toml selects; refresh it with `headdesign tune studies/pid.toml --json
    studies/gains/bbcpd_tuning.json --no-figures` when the tuning changes."""
    import json

    from headdesign.servo import shipped_gains
    from headdesign.servo.pid_study import environment
    from headdesign.servo.tune import verify

    path = root / "studies" / "gains" / "bbcpd_tuning.json"
    shipped = shipped_gains(path)
    made_on = json.loads(path.read_text()).get("environment")
    assert set(shipped) == set(pid_bbcpd.servos)
    for j, s in pid_bbcpd.servos.items():
        g, spec, model = shipped[j]
        assert spec == s.selected.spec and model == (root / "studies" / "servos" / "ht_s_4315.toml").resolve()
        if made_on == environment():  # the same libraries: the same optimum, to round-off
            want = s.selected.gains
            assert (g.kp, g.ki, g.kd) == pytest.approx((want.kp, want.ki, want.kd), rel=1e-9), j
        else:  # other library versions may find another optimum: the shipped gains must still meet the spec here
            print(f"{j}: tuning made on {made_on}, this is {environment()}: checking the shipped gains against the spec")
            assert verify(s.model, s.load, g, spec, "shipped").meets_spec == s.selected.meets_spec, j


def test_tuning_json_validates_against_its_schema_and_names_models_relative_to_itself(pid_bbcpd, tmp_path):
    import jsonschema

    from headdesign.servo.firmware import load_schema

    doc = json.loads(json.dumps(pid_bbcpd.to_dict()))
    jsonschema.validate(doc, load_schema("tuning"))
    bad = json.loads(json.dumps(doc))
    bad["servos"]["tilt"]["Kp"] = -1.0
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, load_schema("tuning"))
