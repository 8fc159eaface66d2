"""The block reductions (headdesign.checks.reduce) against a plain loop of pin.rnea on each
design (tests/_rnea_truth.py), on blocks chosen to stress what the pruning relies on: designs
far apart in one block (wide bounds), designs on a line (exact bounds, many near-ties), pans
whose torque changes sign across the block, a servo too slow for the motion (unbounded use),
braking that feeds power back (the regenerating band); and, over many random blocks, against
the dense evaluation of every sample (the regressor's own product, checked against RNEA in
test_batch.py)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import STUDIES
from _rnea_truth import rnea_metrics

MOTIONS = '''
[motions.fig12]
kind = "ramp_cruise"
joint = "tilt"
speed_deg_s = 60.0
accel_time_s = 0.5
end_deg = 90.0

[motions.pans]
kind = "saccade"
speed_deg_s = 180.0
accel_deg_s2 = 1500.0
jerk_deg_s3 = 30000.0
start_deg = { left_pan = -40.0, right_pan = 30.0, tilt = -30.0 }
end_deg = { left_pan = 40.0, right_pan = -30.0, tilt = 45.0 }
gaze_shift = true
'''


@pytest.fixture(scope="module")
def rig(tmp_path_factory):
    """The BBCPD, a tilt run and a saccade of all three joints, both shipped servo choices."""
    from headdesign.checks import ServoTerms, build_evaluator, load_sweep
    from headdesign.checks.motions import build_motions
    from headdesign.design import load_design
    from headdesign.dynamics import build_inertial_basis

    text = (STUDIES / "sweep.toml").read_text()
    head, _, rest = text.partition("[motions.fig12]")
    rest = rest[rest.index("[[axes]]"):]
    p = tmp_path_factory.mktemp("reduce") / "sweep.toml"
    studies = STUDIES.as_posix()
    p.write_text((head + MOTIONS + "\n" + rest).replace('"designs/', f'"{studies}/designs/').replace('"servos/', f'"{studies}/servos/'))
    study = load_sweep(p)
    design = load_design(study.design)
    basis = build_inertial_basis(design)
    motions = build_motions(study, basis.head)
    terms = {s: ServoTerms.from_model(s, m) for s, m in study.servos.items()}
    sets = {s: {j: t for j in design.roles} for s, t in terms.items()}
    return basis, motions, terms, sets, build_evaluator(basis, motions, sets, study.dt_s), study.dt_s


def _truths(basis, motions, servos, params, dt):
    from headdesign.dynamics import set_dynamic_parameters

    head = basis.head
    nominal = basis.nominal_parameters()
    try:
        out = []
        for p in params:
            set_dynamic_parameters(head, p)
            out.append(rnea_metrics(head, motions, servos, dt, dwell_s=1.0))
        return out
    finally:
        set_dynamic_parameters(head, nominal)


def _compare(ev, motions, raw, truths, servos, rel=1e-9):
    """Every reduced metric equals the loop's, to ``rel`` of itself or of the row's largest torque
    (a joint the motion does not load has torques of round-off)."""
    from headdesign.checks import finish_metrics

    fin = finish_metrics(raw, motions, 1.0)
    checked = 0
    for n, truth in enumerate(truths):
        for s in servos:
            row = truth[s]
            scale = max(v for k, v in row.items() if k.startswith("peak_torque_Nm."))
            for key, want in row.items():
                if key == "energy_J":
                    got = raw.servo_sets[s].duty.motion_energy_J[:, n]
                    np.testing.assert_allclose(got, want, rtol=rel, atol=0, err_msg=f"design {n} {s} energy")
                    continue
                name, _, joint = key.partition(".")
                got = float(fin[s].value(name, joint or None)[n])
                if math.isinf(want) or math.isnan(want):
                    assert got == want or (math.isnan(got) and math.isnan(want)), (n, s, key, got, want)
                    continue
                floor = rel * scale * (1.0 if name != "torque_speed_use" else 1 / ev.servo_sets[s][joint].stall_torque_Nm)
                assert abs(got - want) <= rel * abs(want) + floor, (n, s, key, got, want)
                checked += 1
    return checked


def test_a_block_of_scattered_designs_equals_the_rnea_loop(rig):
    """Forty designs far apart (±40 % mass, ±8 mm CoM, ±5 mm placement of every part) in one
    block: wide bounds, pan torques of both signs."""
    basis, motions, terms, sets, ev, dt = rig
    rng = np.random.default_rng(3)
    P = len(basis.names)
    scale, co, asm = rng.uniform(0.6, 1.4, (40, P)), rng.uniform(-8e-3, 8e-3, (40, P, 3)), rng.uniform(-5e-3, 5e-3, (40, P, 3))
    raw = ev(scale, co, asm)
    params = basis.dynamic_parameters(scale, co, asm)
    pans = [t["peak_torque_Nm.left_pan"] for t in _truths(basis, motions, terms, params[:2], dt) for t in t.values()]
    assert min(pans) > 1e-3  # the pans carry real torque here, not round-off
    truths = _truths(basis, motions, terms, params, dt)
    assert _compare(ev, motions, raw, truths, terms) > 40 * 2 * 10


def test_a_block_on_a_line_equals_the_rnea_loop(rig):
    """Designs a hair apart along one mass (a sweep's block): bounds exact, nearly every sample
    a near-tie for the maximum; the pans carry only round-off (their cameras' CoMs on the axes)."""
    basis, motions, terms, sets, ev, dt = rig
    P = len(basis.names)
    scale = np.ones((30, P))
    scale[:, basis.parts_of("pose_module")] = np.linspace(1.0, 1.0 + 1e-7, 30)[:, None]
    raw = ev(scale)
    truths = _truths(basis, motions, terms, basis.dynamic_parameters(scale)[::6], dt)
    from headdesign.checks.metrics import concat_metrics

    picked = concat_metrics([ev(scale[i:i + 1]) for i in range(0, 30, 6)])
    # The block's values are the same as each design's alone, and as the loop's.
    for s in terms:
        np.testing.assert_allclose(raw.servo_sets[s].metrics.value("peak_torque_Nm", "tilt")[::6],
                                   picked.servo_sets[s].metrics.value("peak_torque_Nm", "tilt"), rtol=1e-12)
    assert _compare(ev, motions, picked, truths, terms) >= 5 * 2 * 10


def test_a_servo_too_slow_for_the_motion_has_unbounded_use(rig):
    """A servo whose no-load speed is below the saccade's: where it would drive faster than it
    can, its torque-speed use is infinite, as the loop finds; the rest of the metrics agree."""
    from headdesign.checks import build_evaluator

    basis, motions, terms, sets, ev, dt = rig
    slow = {"slow": dataclasses.replace(next(iter(terms.values())), name="slow", no_load_speed_rad_s=2.0)}
    ev_slow = build_evaluator(basis, motions, {"slow": {j: slow["slow"] for j in basis.head.joint_names}}, dt)
    rng = np.random.default_rng(4)
    P = len(basis.names)
    scale = rng.uniform(0.8, 1.2, (6, P))
    raw = ev_slow(scale)
    truths = _truths(basis, motions, slow, basis.dynamic_parameters(scale), dt)
    assert all(math.isinf(t["slow"]["torque_speed_use.tilt"]) for t in truths)
    assert _compare(ev_slow, motions, raw, truths, slow) >= 6 * 7  # and the three infinite uses


def test_braking_energy_is_not_returned(rig):
    """The saccade brakes: its electrical power goes negative at some samples (the loop sees
    it), and the energy counts only the positive part, as the loop does."""
    basis, motions, terms, sets, ev, dt = rig
    s = next(iter(terms))
    sr = ev.rows["tilt"].servos[s]
    v = ev.rows["tilt"].v
    tau = sr.torque @ np.append(ev.regressor.base_parameters(basis.nominal_parameters()[None])[:, 0], 1.0)
    power = sr.copper * tau**2 + sr.emf * v * tau
    assert (power < 0).sum() > 10  # the test exercises the regenerating band
    raw = ev()
    truth = _truths(basis, motions, {s: terms[s]}, basis.nominal_parameters()[None], dt)[0]
    got = raw.servo_sets[s].duty.motion_energy_J[:, 0]
    np.testing.assert_allclose(got, truth[s]["energy_J"], rtol=1e-9)


def _dense(ev, motions, params):
    """Every metric from the torques at every sample (the regressor's Y times the parameters,
    no base parameters, no bounds, no quadratic forms)."""
    ss = ev.samples
    Y = ev.regressor.Y.reshape(-1, len(ev.joints), ev.regressor.Y.shape[1])
    tau = np.einsum("kjp,np->kjn", Y, params[:, ev.regressor.columns])
    q, v, a = ss.arrays()
    grid = np.concatenate(ss.grid)
    out = {}
    for s, servos in ev.servo_sets.items():
        res = {}
        hold = 0.0
        for j, sv in servos.items():
            k = ev.joints.index(j)
            tj = tau[:, k] + (sv.armature_kgm2 * a[:, k] + sv.viscous_Nms_rad * v[:, k] + sv.coulomb_Nm * np.sign(v[:, k]))[:, None]
            tg, vg = tj[grid], v[grid, k][:, None]
            res[f"peak.{j}"] = np.abs(tg).max(axis=0)
            w = np.abs(vg)
            avail = np.minimum(np.where(tg * vg >= 0, sv.stall_torque_Nm * (1 - w / sv.no_load_speed_rad_s),
                                        sv.stall_torque_Nm * (1 + w / sv.no_load_speed_rad_s)), sv.max_torque_Nm)
            res[f"use.{j}"] = np.where(avail > 0, np.abs(tg) / np.where(avail > 0, avail, 1), np.inf).max(axis=0)
            res[f"sq.{j}"] = sum(wts @ tj[rows] ** 2 for rows, wts in ss.quadrature)
            res[f"energy.{j}"] = sum(np.trapezoid(np.maximum((tj[g] / sv.torque_per_amp_Nm_A) ** 2 * sv.resistance_ohm
                                                             + sv.emf_Vs_rad * v[g, k][:, None] * tj[g] / sv.torque_per_amp_Nm_A, 0),
                                                  ss.grid_t[m], axis=0) for m, g in enumerate(ss.grid))
            hold = hold + (tj[ss.postures] / sv.torque_per_amp_Nm_A) ** 2 * sv.resistance_ohm
        res["hold"] = hold.max(axis=0)
        out[s] = res
    return out


@settings(max_examples=25, deadline=None)
@given(n=st.integers(1, 300), spread=st.sampled_from([0.0, 1e-9, 1e-4, 0.05, 0.5]), com=st.sampled_from([0.0, 1e-3, 1e-2]),
       seed=st.integers(0, 2**16))
def test_any_block_equals_the_dense_evaluation(rig, n, spread, com, seed):
    """Random blocks, from identical designs to designs ±50 % apart, with and without CoM
    offsets: the reduced metrics equal those of every sample evaluated."""
    basis, motions, terms, sets, ev, dt = rig
    rng = np.random.default_rng(seed)
    P = len(basis.names)
    scale = 1 + rng.uniform(-spread, spread, (n, P))
    co = rng.uniform(-com, com, (n, P, 3))
    raw = ev(scale, co)
    dense = _dense(ev, motions, basis.dynamic_parameters(scale, co))
    for s in terms:
        m = raw.servo_sets[s]
        big = max(float(dense[s]["peak.tilt"].max()), 1e-300)
        for j in basis.head.joint_names:
            floor = 1e-9 * big
            np.testing.assert_allclose(m.metrics.value("peak_torque_Nm", j), dense[s][f"peak.{j}"], rtol=1e-9, atol=floor)
            np.testing.assert_allclose(m.metrics.value("torque_speed_use", j), dense[s][f"use.{j}"], rtol=1e-9,
                                       atol=floor / ev.servo_sets[s][j].stall_torque_Nm)
            np.testing.assert_allclose(m.duty.torque_sq_integral[j], dense[s][f"sq.{j}"], rtol=1e-9, atol=floor**2)
        np.testing.assert_allclose(m.metrics.value("holding_power_W"), dense[s]["hold"], rtol=1e-9)
        energy = sum(dense[s][f"energy.{j}"] for j in basis.head.joint_names)
        np.testing.assert_allclose(m.duty.motion_energy_J.sum(axis=0), energy, rtol=1e-9)
