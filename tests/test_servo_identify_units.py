"""Identification's parts, fast, each against a truth outside the fit: the lumped combinations
in closed form from the primitive parameters, the command and dead time on the firmware grid
against the simulator shifted by whole samples, a noise-free hidden model recovered, a
parameter the logs never excite held at nominal, and the reported uncertainty growing with the
noise as a least-squares standard error must (linearly)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from headdesign.servo import LogError, ServoLoad, fit_servo_model, generate_logs, load_servo_model, lumped, simulate
from headdesign.servo.identify import command_on_grid, simulate_logs
from headdesign.servo.step_log import StepLog

from conftest import STUDIES

LOAD = ServoLoad("tilt", 0.0224, 0.049, 0.0)
GAINS = (40.0, 5.0, 0.5)


@pytest.fixture(scope="module")
def nominal():
    return load_servo_model(STUDIES / "servos" / "ht_s_4315.toml")


def _truth(p):
    return replace(p, torque_constant_Nm_A=p.torque_constant_Nm_A * 1.06, rotor_inertia_kgm2=p.rotor_inertia_kgm2 * 0.85,
                   coulomb_friction_Nm=p.coulomb_friction_Nm * 1.2, static_friction_Nm=p.static_friction_Nm * 1.2, latency_s=0.001)


def _logs(nominal, params, amps_deg, noise_counts=0.0, seed=1, duration_s=0.35, gains=GAINS):
    return generate_logs(replace(nominal, parameters=params), LOAD, gains, [math.radians(a) for a in amps_deg], duration_s=duration_s,
                         noise_rad=noise_counts * params.resolution_rad, seed=seed)


def test_lumped_combinations_in_closed_form(nominal):
    p = nominal.parameters
    V, R, Kt, N, eta = p.supply_voltage_V, p.resistance_ohm, p.torque_constant_Nm_A, p.gear_ratio, p.gear_efficiency
    J = 0.01 + N**2 * p.rotor_inertia_kgm2
    b = p.viscous_friction_Nms_rad + eta * N**2 * Kt**2 / R  # gearbox viscous + back-EMF damping at the output
    kv = eta * N * Kt * V / R                                 # stall torque per duty
    got = lumped(p, 0.01)
    assert got["speed_per_duty_rad_s"] == pytest.approx(kv / b, rel=1e-12)
    assert got["time_constant_s"] == pytest.approx(J / b, rel=1e-12)
    assert got["max_acceleration_rad_s2"] == pytest.approx(eta * N * Kt * p.current_limit_A / J, rel=1e-12)
    assert got["friction_deadband_duty"] == pytest.approx(p.coulomb_friction_Nm / kv, rel=1e-12)
    assert set(got) == {"speed_per_duty_rad_s", "time_constant_s", "max_acceleration_rad_s2", "friction_deadband_duty"}


def test_command_on_the_firmware_grid_is_held_between_samples():
    t = np.array([0.0, 0.004, 0.010, 0.011])
    lg = StepLog(t + 5.0, np.array([0.0, 1.0, 2.0, 3.0]), np.zeros(4), None, None, {})
    grid = np.arange(13) * 1e-3
    want = [0, 0, 0, 0, 1, 1, 1, 1, 1, 1, 2, 3, 3]  # zero-order hold from the log's own (shifted) start
    assert command_on_grid(lg, grid).tolist() == want


@pytest.mark.parametrize("k", [0, 3])
def test_dead_time_delays_the_simulated_log_by_whole_samples(nominal, k):
    """A dead time of k firmware samples reads the simulator's response k samples earlier."""
    p = replace(nominal.parameters, latency_s=0.0)
    Ts = p.sample_period_s
    lg = _logs(nominal, p, [5.0], duration_s=0.1)[0]
    batch = {f: np.atleast_1d(float(getattr(p, f))) for f in p.__dataclass_fields__}
    pos, cur, duty = simulate_logs(batch, [lg], np.array([k * Ts]))
    ref = simulate(p, LOAD, GAINS, command_on_grid(lg, np.arange(len(lg.t_s)) * Ts), theta0_rad=lg.command_rad[0])
    shifted = np.concatenate([np.full(k, ref.position_rad[0, 0]), ref.position_rad[: len(lg.t_s) - k, 0]])
    np.testing.assert_allclose(pos[0, 0], shifted, rtol=0, atol=1e-12)
    np.testing.assert_allclose(duty[0, 0, k:], ref.duty[: len(lg.t_s) - k, 0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(cur[0, 0, k:], ref.current_A[: len(lg.t_s) - k, 0], rtol=0, atol=1e-12)


def test_a_noise_free_hidden_model_is_recovered(nominal):
    truth = _truth(nominal.parameters)
    logs = _logs(nominal, truth, [1.0, 10.0, 30.0])
    hold = _logs(nominal, truth, [20.0])
    res = fit_servo_model(logs, nominal, hold)
    want = lumped(truth, LOAD.inertia_kgm2)
    for k in ("speed_per_duty_rad_s", "time_constant_s", "max_acceleration_rad_s2"):
        assert res.lumped[k] == pytest.approx(want[k], rel=0.02), k  # encoder quantisation remains
    Ts = nominal.parameters.sample_period_s
    assert abs(res.dead_time_s - math.ceil(truth.latency_s / Ts - 1e-9) * Ts) <= Ts / 2  # the latency in whole samples
    assert res.lumped["dead_time_s"] == res.dead_time_s
    assert res.rms_counts < 0.6 and max(res.validation_nrmse.values()) < 0.005
    assert set(res.free) == {"torque_constant_Nm_A", "rotor_inertia_kgm2", "current_limit_A", "coulomb_friction_Nm"}
    assert "resistance_ohm" in res.held and "latency_s" not in res.held
    p = res.model.parameters
    assert p.static_friction_Nm / p.coulomb_friction_Nm == pytest.approx(nominal.parameters.static_friction_Nm / nominal.parameters.coulomb_friction_Nm)
    for k in res.held:
        assert getattr(p, k) == getattr(nominal.parameters, k), k
    d = res.to_dict()
    assert d["free"]["torque_constant_Nm_A"]["value"] == p.torque_constant_Nm_A
    assert d["dead_time_s"] == res.dead_time_s and d["fit_rms_counts"] == res.rms_counts
    assert set(d["held_at_nominal"]) == set(res.held) and d["validation_nrmse"] == res.validation_nrmse
    assert tuple(res.model.provenance["free"]) == tuple(res.free) and "identified" in res.model.sources["torque_constant_Nm_A"]


def test_a_parameter_the_logs_never_excite_is_held_at_nominal(nominal):
    """Steps of 0.2 and 0.5 deg under a PI loop (no derivative kick) never reach the current
    limit (0.45 A of 2.5 A at most): its Jacobian column is zero, so it is not 'identified' from
    noise but held at the nominal value and said so."""
    truth = _truth(nominal.parameters)
    logs = _logs(nominal, truth, [0.2, 0.5], gains=(20.0, 5.0, 0.0))
    res = fit_servo_model(logs, nominal)
    assert "current_limit_A" in res.not_excited and "current_limit_A" not in res.free
    assert res.model.parameters.current_limit_A == nominal.parameters.current_limit_A
    assert res.to_dict()["not_excited_by_the_logs"] == list(res.not_excited)


def test_uncertainty_grows_linearly_with_the_noise(nominal):
    """A least-squares standard error is proportional to the residual's scale: the same logs
    with twice the jitter report about twice the relative standard deviation."""
    truth = _truth(nominal.parameters)
    stds = []
    for noise in (1.0, 2.0):
        res = fit_servo_model(_logs(nominal, truth, [1.0, 10.0, 30.0], noise_counts=noise, seed=3), nominal)
        stds.append(res.lumped_rel_std["time_constant_s"])
        assert res.rms_counts == pytest.approx(math.sqrt(noise**2 + 1 / 12), rel=0.35)  # jitter and quantisation
        # A few thousand samples of one-count jitter pin the combinations to well under a percent;
        # the free parameters' own relative spreads are below one (they are log-ratios).
        assert 0 < res.lumped_rel_std["time_constant_s"] < 0.02 and all(0 < v < 1 for v in res.param_rel_std.values())
    assert 1.4 < stds[1] / stds[0] < 2.9


def test_sparse_logs_are_refused(nominal):
    lg = _logs(nominal, nominal.parameters, [10.0], duration_s=0.3)[0]
    sparse = StepLog(lg.t_s[::30], lg.command_rad[::30], lg.position_rad[::30], None, None, lg.meta, "sparse.csv")
    with pytest.raises(LogError, match="too sparse"):
        fit_servo_model([sparse], nominal)
    with pytest.raises(LogError, match="at least one"):
        fit_servo_model([], nominal)


def test_current_logs_free_the_resistance_and_the_viscous_friction(nominal):
    """With the motor current logged, R and the gearbox's viscous friction become identifiable
    (position alone fixes only their combinations): they are free, and recovered."""
    truth = replace(_truth(nominal.parameters), resistance_ohm=nominal.parameters.resistance_ohm * 1.1,
                    viscous_friction_Nms_rad=nominal.parameters.viscous_friction_Nms_rad * 0.8)
    logs = generate_logs(replace(nominal, parameters=truth), LOAD, GAINS, [math.radians(a) for a in (1.0, 10.0, 30.0)],
                         duration_s=0.35, with_current=True)
    hold = generate_logs(replace(nominal, parameters=truth), LOAD, GAINS, [math.radians(20.0)], duration_s=0.35, with_current=True)
    res = fit_servo_model(logs, nominal, hold)
    assert {"resistance_ohm", "viscous_friction_Nms_rad"} <= set(res.free)
    assert res.model.parameters.resistance_ohm == pytest.approx(truth.resistance_ohm, rel=0.05)  # the identify study's tolerance
    assert res.model.provenance["validation_nrmse"] == max(res.validation_nrmse.values())
