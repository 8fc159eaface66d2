"""The tuning's parts one by one, fast, each against a truth outside the tuner: step metrics on
responses with closed-form metrics, the batch against one-by-one simulations, each stage of the
paper's procedure against its definition re-simulated at the neighbouring grid gain, the
robustness cases against the perturbed models built here, and the shortfall by hand.

The study-level tuning tests (tests/test_servo_tune.py) run the shipped studies; these run in
seconds and pin down what each function promises."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from headdesign.servo import Gains, ServoLoad, StepSpec, compute_step_metrics, load_servo_model, simulate, step_command
from headdesign.servo.step_metrics import StepMetrics
from headdesign.servo.tune import (
    ROBUSTNESS_CASES,
    TuneOutcome,
    _batch_metrics,
    check_robustness,
    margins_ok,
    robustness_variants,
    tune_optimizer,
    tune_paper_procedure,
)

from conftest import STUDIES

SPEC = StepSpec(duration_s=0.8, hold_s=0.3)
"""The shipped studies' step: 800 firmware samples."""

LOAD = ServoLoad("pan", 1.0e-3, 0.02, 0.3)
"""A light load with some gravity, so that the posture matters."""


@pytest.fixture(scope="module")
def servo():
    return load_servo_model(STUDIES / "servos" / "ht_s_4315.toml")


def _metrics(servo, gains, spec=SPEC, posture=0.0, params=None):
    """Step metrics of one gain set, simulated on its own."""
    p = params or servo.parameters
    cmd = step_command(spec.amplitude_rad, spec.duration_s, p.sample_period_s, posture, spec.t_step_s)
    r = simulate(p, LOAD, gains, cmd)
    return compute_step_metrics(r.t_s, r.position_rad[:, 0], posture, spec)


# ---------------------------------------------------------------- step metrics, closed forms
def _first_order(spec, tau, t_end=1.0, offset=0.0, posture=0.0):
    t = np.arange(int(round(t_end * 1000)) + 1) * 1e-3
    A = spec.amplitude_rad + offset
    y = np.where(t < spec.t_step_s, 0.0, A * (1 - np.exp(-(t - spec.t_step_s) / tau)))
    return t, y + posture


def test_settle_by_leaves_the_hold_window():
    s = StepSpec(duration_s=1.2, hold_s=0.4, t_step_s=0.02)
    assert s.settle_by_s == pytest.approx(1.2 - 0.4 - 0.02, abs=1e-15)


def test_first_order_rise_settling_and_no_overshoot():
    spec = StepSpec(duration_s=1.0, hold_s=0.3)
    tau = 0.04
    t, y = _first_order(spec, tau)
    m = compute_step_metrics(t, y, 0.0, spec)
    assert m.rise_time_s == pytest.approx(tau * math.log(9.0), abs=1.5e-3)  # 10 % -> 90 %
    assert m.settling_time_s == pytest.approx(tau * math.log(spec.amplitude_rad / spec.band_rad), abs=1.5e-3)
    assert m.overshoot_rad == 0.0 and m.settled and m.reversals == 0
    tail = spec.amplitude_rad * math.exp(-(1.0 - spec.hold_s - spec.t_step_s) / tau)  # left at the hold's start
    assert m.steady_state_error_rad < tail and m.fluctuation_rad < tail


def test_metrics_do_not_depend_on_the_posture():
    spec = StepSpec(duration_s=1.0, hold_s=0.3)
    t, y = _first_order(spec, 0.04)
    a, b = compute_step_metrics(t, y, 0.0, spec), compute_step_metrics(t, y + 0.7, 0.7, spec)
    assert a.settling_time_s == pytest.approx(b.settling_time_s, abs=1e-9)
    assert b.overshoot_rad < 1e-12 and b.posture_rad == 0.7
    assert b.steady_state_error_rad == pytest.approx(a.steady_state_error_rad, abs=1e-12)


def test_underdamped_overshoot_is_the_second_order_formula():
    spec = StepSpec(duration_s=1.0, hold_s=0.3)
    zeta, wn = 0.3, 60.0
    t = np.arange(1001) * 1e-3
    wd = wn * math.sqrt(1 - zeta**2)
    tt = np.clip(t - spec.t_step_s, 0.0, None)
    y = spec.amplitude_rad * (1 - np.exp(-zeta * wn * tt) * (np.cos(wd * tt) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * tt)))
    m = compute_step_metrics(t, y, 0.0, spec)
    assert m.overshoot_rad == pytest.approx(spec.amplitude_rad * math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2)), rel=2e-3)
    assert not m.meets(spec)


def test_a_steady_offset_is_the_steady_state_error_and_never_settles():
    spec = StepSpec(duration_s=1.0, hold_s=0.3)
    off = 3 * spec.band_rad
    t, y = _first_order(spec, 0.02, offset=-off)
    m = compute_step_metrics(t, y, 0.0, spec)
    assert m.steady_state_error_rad == pytest.approx(off, rel=1e-6)
    assert not m.settled and not m.meets(spec)


def test_a_hold_sine_is_its_peak_to_peak_and_its_reversals():
    spec = StepSpec(duration_s=1.0, hold_s=0.3)
    a, f = 0.4 * spec.band_rad, 20.0
    t = np.arange(1001) * 1e-3
    # A cosine over whole periods of the hold window: no linear trend to take out.
    y = np.where(t < spec.t_step_s, 0.0, spec.amplitude_rad) + np.where(t > 0.5, a * np.cos(2 * math.pi * f * (t - 0.7)), 0.0)
    m = compute_step_metrics(t, y, 0.0, spec)
    assert m.fluctuation_rad == pytest.approx(2 * a, rel=0.02)
    # 0.3 s of a 20 Hz sine: 6 periods, two extrema each.
    assert abs(m.reversals - 2 * f * spec.hold_s) <= 1
    assert not m.meets(spec)  # within the band, but hunting


def test_settling_after_the_deadline_is_not_settled():
    spec = StepSpec(duration_s=1.0, hold_s=0.3)
    tau = 0.12  # enters the band inside the window, after the deadline
    ts = tau * math.log(spec.amplitude_rad / spec.band_rad)
    assert spec.settle_by_s < ts < spec.duration_s - spec.t_step_s
    t, y = _first_order(spec, tau)
    m = compute_step_metrics(t, y, 0.0, spec)
    assert m.settling_time_s == pytest.approx(ts, abs=2e-3) and not m.settled


def test_a_response_that_never_moves_has_no_rise_or_settling():
    spec = StepSpec(duration_s=1.0, hold_s=0.3)
    t = np.arange(1001) * 1e-3
    m = compute_step_metrics(t, np.zeros_like(t), 0.0, spec)
    assert m.settling_time_s == math.inf and m.rise_time_s == math.inf and not m.settled
    assert m.steady_state_error_rad == pytest.approx(spec.amplitude_rad)


def test_peak_duty_and_current_are_the_largest_magnitudes():
    spec = StepSpec(duration_s=1.0, hold_s=0.3)
    t, y = _first_order(spec, 0.04)
    duty = np.sin(7 * t) * 0.3
    duty[500] = -0.9
    cur = np.linspace(-2.0, 1.5, t.size)
    m = compute_step_metrics(t, y, 0.0, spec, duty, cur)
    assert m.peak_duty == 0.9 and m.peak_current_A == 2.0
    n = compute_step_metrics(t, y, 0.0, spec)
    assert math.isnan(n.peak_duty) and math.isnan(n.peak_current_A)


@pytest.mark.parametrize("field, at, meets", [
    ("overshoot_rad", 1.0, True), ("overshoot_rad", 1.001, False),
    ("fluctuation_rad", 1.0, True), ("fluctuation_rad", 1.001, False),
    ("steady_state_error_rad", 1.0, True), ("steady_state_error_rad", 1.001, False),
])
def test_the_band_is_inclusive(field, at, meets):
    spec = StepSpec()
    m = StepMetrics(0.0, 0.01, 0.1, 0.0, 0.0, 0.0, 0.1, 0.2, True, 0)
    assert m.meets(spec)
    assert replace(m, **{field: at * spec.band_rad}).meets(spec) is meets


def test_reversals_and_settled_decide_too():
    spec = StepSpec()
    m = StepMetrics(0.0, 0.01, 0.1, 0.0, 0.0, 0.0, 0.1, 0.2, True, StepMetrics.MAX_REVERSALS)
    assert m.meets(spec)
    assert not replace(m, reversals=StepMetrics.MAX_REVERSALS + 1).meets(spec)
    assert not replace(m, settled=False).meets(spec)


def test_to_dict_prints_degrees():
    spec = StepSpec()
    m = StepMetrics(math.radians(10), 0.01, 0.1, math.radians(0.5), math.radians(0.25), math.radians(0.125), 0.3, 0.2, True, 1, 0.05)
    d = m.to_dict(spec)
    assert d["amplitude_deg"] == pytest.approx(20.0) and d["start_deg"] == pytest.approx(10.0)
    assert d["overshoot_deg"] == pytest.approx(0.5) and d["steady_state_error_deg"] == pytest.approx(0.25)
    assert d["fluctuation_deg"] == pytest.approx(0.125) and d["minimum_move_time_s"] == 0.05
    assert d["rise_time_s"] == 0.01 and d["settling_time_s"] == 0.1 and d["reversals_in_hold"] == 1
    assert d["peak_duty"] == 0.3 and d["peak_current_A"] == 0.2 and d["meets_spec"] is False


# ---------------------------------------------------------------- the tuner's parts
def test_batch_metrics_are_the_worst_of_one_by_one_simulations(servo):
    spec = replace(SPEC, postures_rad=(0.0, 1.2))
    p = servo.parameters
    variants = [p, replace(p, coulomb_friction_Nm=1.5 * p.coulomb_friction_Nm, static_friction_Nm=1.5 * p.static_friction_Nm)]
    kp, ki, kd = np.array([3.0, 12.0, 40.0]), np.array([0.0, 5.0, 30.0]), np.array([0.0, 0.02, 0.2])
    w = _batch_metrics(servo, LOAD, kp, ki, kd, spec, variants)
    for b in range(3):
        ms = [_metrics(servo, (kp[b], ki[b], kd[b]), spec, post, v) for v in variants for post in spec.postures_rad]
        assert w["overshoot_rad"][b] == pytest.approx(max(m.overshoot_rad for m in ms), abs=1e-12)
        assert w["fluctuation_rad"][b] == pytest.approx(max(m.fluctuation_rad for m in ms), abs=1e-12)
        assert w["sse_rad"][b] == pytest.approx(max(m.steady_state_error_rad for m in ms), abs=1e-12)
        assert w["reversals"][b] == max(m.reversals for m in ms)
        assert w["settled"][b] == all(m.settled for m in ms)
        worst_ts = max(m.settling_time_s if m.settled else math.inf for m in ms)
        assert w["settling_time_s"][b] == pytest.approx(worst_ts, abs=1e-12)
    assert len({w["overshoot_rad"][b] for b in range(3)}) == 3  # three different candidates


def test_robustness_variants_perturb_one_parameter_each(servo):
    p = servo.parameters
    vs = robustness_variants(servo)
    assert vs[0] == p and len(vs) == 1 + len(ROBUSTNESS_CASES)
    for (name, f), v in zip(ROBUSTNESS_CASES, vs[1:]):
        assert getattr(v, name) == pytest.approx(f * getattr(p, name), rel=1e-12)
        changed = {k for k in vars(p) if getattr(v, k) != getattr(p, k)}
        expect = {name, "static_friction_Nm"} if name == "coulomb_friction_Nm" else {name}
        assert changed == expect, name
        if name == "coulomb_friction_Nm":
            assert v.static_friction_Nm == pytest.approx(f * p.static_friction_Nm, rel=1e-12)


def test_check_robustness_is_each_perturbed_model_on_its_own(servo):
    g = Gains(20.0, 10.0, 0.05)
    got = check_robustness(servo, LOAD, g, SPEC)
    assert list(got) == [f"{n} x{f:g}" for n, f in ROBUSTNESS_CASES]
    for ((name, f), v) in zip(ROBUSTNESS_CASES, robustness_variants(servo)[1:]):
        assert got[f"{name} x{f:g}"] == _metrics(servo, (g.kp, g.ki, g.kd), SPEC, 0.0, v).meets(SPEC)


def test_margins_ok_needs_both_margins_and_stability():
    spec = StepSpec(min_phase_margin_deg=45.0, min_gain_margin_db=6.0)
    ok = {"closed_loop_stable": True, "phase_deg": 45.0, "gain_db": 6.0}
    assert margins_ok(ok, spec)
    assert not margins_ok({**ok, "closed_loop_stable": False}, spec)
    assert not margins_ok({**ok, "phase_deg": 44.99}, spec)
    assert not margins_ok({**ok, "gain_db": 5.99}, spec)


def _step(posture, ts, over=0.0, flu=0.0, sse=0.0, rev=0, settled=True):
    return StepMetrics(posture, 0.01, ts, over, sse, flu, 0.1, 0.1, settled, rev)


def test_shortfall_is_by_how_much_each_part_misses():
    spec = StepSpec()
    b = spec.band_rad
    margins = {"closed_loop_stable": True, "phase_deg": 40.0, "gain_db": 7.0}
    steps = [_step(0.0, 0.2, over=b + math.radians(0.1), rev=5),
             _step(1.0, spec.settle_by_s + 0.05, flu=b + math.radians(0.01), sse=b / 2, settled=False)]
    o = TuneOutcome("x", Gains(1, 1, 1), steps, margins, spec)
    assert not o.meets_spec and o.worst_step is steps[1]  # the unsettled one
    s = o.shortfall()
    assert s["overshoot_deg"] == pytest.approx(0.1) and s["fluctuation_deg"] == pytest.approx(0.01)
    assert s["steady_state_error_deg"] == 0.0
    assert s["settling_s"] == pytest.approx(0.05) and s["never_settles_in_window"] is False
    assert s["reversals_in_hold"] == 5 - StepMetrics.MAX_REVERSALS
    assert s["phase_margin_deg"] == pytest.approx(5.0) and s["gain_margin_db"] == 0.0
    never = TuneOutcome("x", Gains(1, 1, 1), [_step(0.0, math.inf, settled=False)], margins, spec).shortfall()
    assert never["settling_s"] is None and never["never_settles_in_window"] is True


def test_an_outcome_meets_the_spec_only_with_every_step_and_the_margins():
    spec = StepSpec()
    good = {"closed_loop_stable": True, "phase_deg": 60.0, "gain_db": 10.0}
    steps = [_step(0.0, 0.1), _step(1.0, 0.2)]
    o = TuneOutcome("x", Gains(1, 1, 1), steps, good, spec)
    assert o.meets_spec and o.worst_step is steps[1]  # both meet: the slower one
    assert all(v in (0, 0.0, False) for v in o.shortfall().values())
    assert not TuneOutcome("x", Gains(1, 1, 1), steps, {**good, "gain_db": 1.0}, spec).meets_spec
    assert not TuneOutcome("x", Gains(1, 1, 1), steps + [_step(2.0, 0.1, rev=9)], good, spec).meets_spec


def test_paper_procedure_stops_each_gain_where_its_definition_says(servo):
    """Kp is the largest without overshoot (the next refined gain, within 3 %, overshoots); Ki
    the largest on the grid whose steady response stays in the band (the next grid Ki
    fluctuates beyond it); Kd the smallest on the grid that meets the time-domain spec (the grid
    Kd below it does not). Each neighbour simulated here on its own."""
    n = 30
    kp_r, ki_r, kd_r = (1e-2, 1e3), (1e-2, 1e4), (1e-5, 10.0)
    o = tune_paper_procedure(servo, LOAD, SPEC, kp_r, ki_r, kd_r, n_grid=n)
    assert o.meets_spec
    g, b = o.gains, SPEC.band_rad * (1 + 1e-9)
    ratio = {k: (r[1] / r[0]) ** (1 / (n - 1)) for k, r in (("ki", ki_r), ("kd", kd_r))}
    assert kp_r[0] < g.kp < kp_r[1]
    assert _metrics(servo, (g.kp, 0.0, 0.0)).overshoot_rad <= b
    assert _metrics(servo, (1.03 * g.kp, 0.0, 0.0)).overshoot_rad > b
    assert ki_r[0] <= g.ki < ki_r[1]
    assert _metrics(servo, (g.kp, g.ki, 0.0)).fluctuation_rad <= b
    assert _metrics(servo, (g.kp, g.ki * ratio["ki"], 0.0)).fluctuation_rad > b
    assert _metrics(servo, (g.kp, g.ki, g.kd)).meets(SPEC)
    below = g.kd / ratio["kd"] if g.kd > kd_r[0] * 1.0001 else 0.0
    assert not _metrics(servo, (g.kp, g.ki, below)).meets(SPEC)
    assert o.tuner == "paper" and [s.posture_rad for s in o.steps] == list(SPEC.postures_rad)
    for s in o.steps:  # verified through python-control, not the batch
        assert s.settling_time_s >= s.minimum_move_time_s > 0


def test_optimizer_gains_meet_the_spec_on_every_perturbed_model(servo):
    o = tune_optimizer(servo, LOAD, SPEC, maxiter=6, popsize=6, robust=True)
    assert o.tuner == "optimizer" and o.meets_spec
    assert o.trace["robust"] is True and 1 <= o.trace["generations"] <= 6
    assert all(check_robustness(servo, LOAD, o.gains, SPEC).values())
    assert _metrics(servo, (o.gains.kp, o.gains.ki, o.gains.kd)).meets(SPEC)


# ---------------------------------------------------------------- edges of the procedure and the bound
def test_paper_procedure_at_the_ends_of_its_ranges(servo):
    """Ranges where no Kp overshoots keep the top of the range; ranges where every Kp
    overshoots keep the bottom; a Ki range where nothing fluctuates keeps its top. The traces
    are the scans: the grid and the metric at each gain, re-simulated here at two of them."""
    low = tune_paper_procedure(servo, LOAD, SPEC, kp_range=(1e-3, 1e-2), ki_range=(1e-4, 1e-3), kd_range=(1e-5, 1e-3), n_grid=5)
    assert low.gains.kp == pytest.approx(1e-2, rel=1e-12) and low.gains.ki == pytest.approx(1e-3, rel=1e-12)
    high = tune_paper_procedure(servo, LOAD, SPEC, kp_range=(2e3, 5e3), n_grid=5)
    assert high.gains.kp == pytest.approx(2e3, rel=1e-12)
    scan = low.trace["kp_scan"]
    assert scan["values"] == pytest.approx(np.geomspace(1e-3, 1e-2, 5).tolist(), rel=1e-12)
    for i in (0, 4):
        assert scan["overshoot_deg"][i] == pytest.approx(math.degrees(_metrics(servo, (scan["values"][i], 0.0, 0.0)).overshoot_rad), abs=1e-12)
    ki_scan = low.trace["ki_scan"]
    assert ki_scan["values"][0] == 0.0 and ki_scan["values"][1:] == pytest.approx(np.geomspace(1e-4, 1e-3, 5).tolist(), rel=1e-12)
    assert ki_scan["fluctuation_deg"][2] == pytest.approx(
        math.degrees(_metrics(servo, (low.gains.kp, ki_scan["values"][2], 0.0)).fluctuation_rad), abs=1e-12)
    kd_scan = low.trace["kd_scan"]
    assert kd_scan["values"][0] == 0.0 and len(kd_scan["meets_time_spec"]) == 6


def test_batch_settling_is_the_worst_over_postures_and_variants(servo):
    """A candidate that settles everywhere (its worst settling time is finite and the largest of
    the one-by-one runs), and a P-only one that settles where gravity vanishes (θ = −φ) but not
    where it pulls (a steady error g/(Kp·k_v) beyond the band): worst is inf and unsettled, even
    though the last posture settles. A step later than the default: the command's timing matters."""
    load = ServoLoad("pan", 1.0e-3, 0.2, 0.3)
    spec = replace(SPEC, duration_s=1.0, postures_rad=(1.2, -0.3), t_step_s=0.03)
    tuned = tune_optimizer(servo, load, spec, maxiter=10, popsize=8, robust=False)
    assert tuned.meets_spec
    good = (tuned.gains.kp, tuned.gains.ki, tuned.gains.kd)
    weak = (good[0], 0.0, 0.0)
    w = _batch_metrics(servo, load, [good[0], weak[0]], [good[1], weak[1]], [good[2], weak[2]], spec)

    def one(gains, post):
        p = servo.parameters
        cmd = step_command(spec.amplitude_rad, spec.duration_s, p.sample_period_s, post, spec.t_step_s)
        r = simulate(p, load, gains, cmd)
        return compute_step_metrics(r.t_s, r.position_rad[:, 0], post, spec)

    ms = [one(good, post) for post in spec.postures_rad]
    assert all(m.settled for m in ms) and w["settled"][0]
    assert w["settling_time_s"][0] == pytest.approx(max(m.settling_time_s for m in ms), abs=1e-12)
    weak_ms = [one(weak, post) for post in spec.postures_rad]
    assert [m.settled for m in weak_ms] == [False, True]
    assert not w["settled"][1] and w["settling_time_s"][1] == math.inf


def test_minimum_move_time_cruises_at_the_no_load_speed(servo):
    """A long move of a light, flat load reaches the no-load speed: accelerate to it, cruise,
    brake — the trapezoid's closed form (distances v²/2a at each end, the rest at v)."""
    from headdesign.servo import compute_minimum_move_time

    p = servo.parameters
    load = ServoLoad("left_pan", 1e-4)
    J = load.inertia_kgm2 + p.armature_kgm2
    a1, a2 = (p.max_torque_Nm - p.coulomb_friction_Nm) / J, (p.max_torque_Nm + p.coulomb_friction_Nm) / J
    v, d = p.no_load_speed_rad_s, math.radians(90)
    assert v**2 / (2 * a1) + v**2 / (2 * a2) < d  # long enough to cruise
    want = v / a1 + v / a2 + (d - v**2 / (2 * a1) - v**2 / (2 * a2)) / v
    assert compute_minimum_move_time(servo, load, 0.0, d) == pytest.approx(want, rel=1e-12)
    assert compute_minimum_move_time(servo, load, 0.3, -d) == pytest.approx(want, rel=1e-12)  # either direction


def test_minimum_move_time_is_infinite_when_the_servo_cannot_start(servo):
    """Gravity against the move larger than the current-limited torque everywhere on the way."""
    from headdesign.servo import compute_minimum_move_time

    p = servo.parameters
    load = ServoLoad("tilt", 0.02, 5 * p.max_torque_Nm, math.pi / 2)  # 5 T_max·cos(θ): uphill from 0 for small moves
    assert compute_minimum_move_time(servo, load, 0.0, math.radians(5)) == math.inf
    assert compute_minimum_move_time(servo, replace(load, gravity_amplitude_Nm=0.5 * p.max_torque_Nm), 0.0, math.radians(5)) < math.inf
