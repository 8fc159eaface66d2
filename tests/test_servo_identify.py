"""Identification: synthetic logs from a hidden model are recovered on what they determine."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from headdesign.servo import LogError, fit_servo_model, generate_logs, load_log, lumped, save_log
from headdesign.servo import ServoLoad, load_servo_model

from conftest import STUDIES


@pytest.fixture(scope="module")
def nominal(root):
    return load_servo_model(root / "studies" / "servos" / "ht_s_4315.toml")


def _truth(p):
    return replace(p, torque_constant_Nm_A=p.torque_constant_Nm_A * 1.08, rotor_inertia_kgm2=p.rotor_inertia_kgm2 * 0.8,
                   current_limit_A=2.2, coulomb_friction_Nm=0.05, static_friction_Nm=0.0625, latency_s=0.0015,
                   resistance_ohm=p.resistance_ohm * 1.05, viscous_friction_Nms_rad=0.004)


@pytest.mark.slow
def test_recovers_the_identifiable_combinations_within_5pct(nominal):
    truth = _truth(nominal.parameters)
    load = ServoLoad("tilt", 0.0224, 0.049, 0.0)
    noise = 0.3 * nominal.parameters.resolution_rad
    logs = generate_logs(replace(nominal, parameters=truth), load, (40.0, 5.0, 0.5), [math.radians(a) for a in (0.2, 1, 3, 10, 30)], noise_rad=noise, seed=1)
    hold = generate_logs(replace(nominal, parameters=truth), load, (40.0, 5.0, 0.5), [math.radians(20)], noise_rad=noise, seed=2)
    res = fit_servo_model(logs, nominal, hold)
    want = lumped(truth, load.inertia_kgm2)
    for k in ("speed_per_duty_rad_s", "time_constant_s", "max_acceleration_rad_s2"):
        assert res.lumped[k] == pytest.approx(want[k], rel=0.05), k
    assert abs(res.dead_time_s - 0.002) <= 0.0005  # 2 samples after the 1.5 ms latency, within half a sample
    assert max(res.validation_nrmse.values()) < 0.01
    assert res.held and "resistance_ohm" in res.held  # position-only: R is not identifiable
    assert all(v >= 0 for v in res.param_rel_std.values())


def test_log_round_trip(nominal, tmp_path):
    logs = generate_logs(nominal, ServoLoad("left_pan", 6e-4), (8.0, 5.0, 0.05), [math.radians(5)], with_current=True)
    p = save_log(logs[0], tmp_path / "a.csv")
    back = load_log(p)
    np.testing.assert_allclose(back.position_rad, logs[0].position_rad, rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(back.current_A, logs[0].current_A, rtol=1e-5, atol=1e-6)
    assert back.gains == (8.0, 5.0, 0.05)


def _write(tmp_path, rows, meta=("kp = 1", "ki = 0", "kd = 0", "load_inertia_kgm2 = 0.001")):
    p = tmp_path / "bad.csv"
    p.write_text("\n".join([f"# {m}" for m in meta] + rows) + "\n")
    return p


def _rows(n, f=lambda k: (k * 0.001, 5.0 if k > 5 else 0.0, 5.0 * min(1, max(0, k - 5) / 20))):
    return ["t_s,command_deg,position_deg"] + [",".join(str(x) for x in f(k)) for k in range(n)]


@pytest.mark.parametrize("rows, meta, field", [
    (_rows(10), None, "t_s"),  # too few samples
    (_rows(40, lambda k: (0.001 * (k if k != 20 else 19), 5.0 if k > 5 else 0.0, 0.1 * k)), None, "t_s"),  # time not increasing
    (_rows(40, lambda k: (0.001 * k, 5.0 if k > 5 else 0.0, float("nan") if k == 30 else 0.1 * k)), None, "position_deg"),  # NaN
    (_rows(40, lambda k: (0.001 * k, 5.0 if k > 5 else 0.0, 0.0)), None, "position_deg"),  # never moves
    (_rows(40, lambda k: (0.001 * k, 5.0, 5.0)), None, "command_deg"),  # no step
    (_rows(40, lambda k: (0.001 * k, 5.0 + (1e-12 if k > 5 else 0.0), 5.0 + 0.1 * k)), None, "command_deg"),  # a round-off "step"
    (_rows(40), ("kp = 1", "ki = 0", "kd = 0"), "load_inertia_kgm2"),  # metadata missing
])
def test_bad_logs(tmp_path, rows, meta, field):
    p = _write(tmp_path, rows, meta) if meta else _write(tmp_path, rows)
    with pytest.raises(LogError) as info:
        load_log(p)
    assert info.value.field == field
    assert info.value.file.endswith("bad.csv")


def test_identify_cli(root, tmp_path, capsys):
    from headdesign.cli import main

    logs = tmp_path / "logs"
    assert main(["servo", "logs", "--model", str(root / "studies/servos/ht_s_4315.toml"), "--design", str(root / "studies/designs/bbcpd.toml"),
                 "--joint", "tilt", "--amplitudes-deg", "1,10,30", "-o", str(logs), "-q"]) == 0
    files = sorted(logs.glob("*.csv"))
    assert len(files) == 3
    out_json, out_model = tmp_path / "id.json", tmp_path / "id.toml"
    rc = main(["servo", "identify", *map(str, files[:2]), "--holdout", str(files[2]), "--nominal", str(root / "studies/servos/ht_s_4315.toml"),
               "--json", str(out_json), "-o", str(out_model), "-q"])
    assert rc == 0
    m = load_servo_model(out_model)
    assert "identified" in m.sources["torque_constant_Nm_A"]
    assert m.provenance["method"].startswith("scipy.optimize.least_squares")


def test_identify_cli_bad_log(tmp_path, capsys):
    from headdesign.cli import main

    p = _write(tmp_path, _rows(10))
    assert main(["servo", "identify", str(p), "--nominal", str(STUDIES / "servos" / "ht_s_4315.toml")]) == 2
    err = capsys.readouterr().err
    assert "bad.csv: t_s: too few samples" in err and len(err.strip().splitlines()) == 1
