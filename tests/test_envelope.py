"""Design-envelope checks: the shipped designs' expected pass/fail, JUnit, physics of the
metrics against independent Pinocchio calls, Monte Carlo, bad input."""

from __future__ import annotations

import math
import re
import shutil
from pathlib import Path
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

from headdesign.cli import main

from conftest import STUDIES


@pytest.fixture
def studies_copy(tmp_path):
    d = tmp_path / "studies"
    shutil.copytree(STUDIES, d)
    return d


def _without(reqs: str, name: str) -> str:
    """An envelope file's requirements text without ``[requirements.NAME]``."""
    start = reqs.index(f"[requirements.{name}]")
    end = reqs.find("[requirements.", start + 1)
    return reqs[:start] + (reqs[end:] if end >= 0 else "")


def _cheap_gaze(folder) -> Path:
    """studies/ copied into ``folder`` with the gaze budget at 2 samples of 1 gaze and no
    ablation (the shipped file's takes a minute); returns the copy's envelope.toml."""
    d = folder / "studies"
    shutil.copytree(STUDIES, d)
    p = d / "envelope.toml"
    text = p.read_text()
    head, _, gaze = text.partition("[requirements.gaze_error]")
    gaze, n = re.subn(r"^samples = \d+", "samples = 2", gaze, count=1, flags=re.M)
    gaze, m = re.subn(r"^ablation_samples = \d+", "ablation_samples = 0", gaze, count=1, flags=re.M)
    assert n == m == 1, "the shipped envelope's gaze budget has no samples/ablation_samples to cut"
    p.write_text(head + "[requirements.gaze_error]" + gaze)
    return p


def _fast_envelope(folder, extra="", design="bbcpd", tuning=False, samples=60):
    """An envelope file in ``folder`` without the tuning requirements (those tune for seconds)."""
    text = (STUDIES / "envelope.toml").read_text()
    head, _, reqs = text.partition("[requirements.peak_torque]")
    reqs = "[requirements.peak_torque]" + reqs
    if not tuning:
        for name in ("settling_time", "steady_state_error", "gaze_error"):  # those need the gains
            reqs = _without(reqs, name)
        head = head.replace('tuning = "gains/bbcpd_tuning.json"', "")
    head = head.replace("samples = 1000", f"samples = {samples}")
    if design != "bbcpd":
        head = head.replace("[designs.bbcpd]", f"[designs.{design}]").replace("designs/bbcpd.toml", f"designs/{design}.toml")
    p = folder / "env.toml"
    p.write_text(head + reqs + extra)
    return p


def test_shipped_bbcpd_passes_with_junit(tmp_path, capsys):
    """The CI gate: the shipped BBCPD on HT-S-4315 servos passes, every requirement a test case."""
    junit, js = tmp_path / "e.xml", tmp_path / "e.json"
    rc = main(["envelope", str(_cheap_gaze(tmp_path)), "--samples", "40", "--junit", str(junit), "--json", str(js)])
    out = capsys.readouterr().out
    assert rc == 0, out
    root = ET.parse(junit).getroot()
    cases = root.findall(".//testcase")
    names = {c.get("name") for c in cases}
    for req in ("peak_torque[tilt]", "rms_torque[right_pan]", "torque_speed[tilt]", "peak_speed[left_pan]", "holding_power",
                "gaze_shift_energy", "total_mass", "settling_time[tilt]", "steady_state_error[tilt]", "gaze_error", "no_self_collision", "min_clearance"):
        assert req in names
    assert len(cases) == 24 and root.get("failures") == "0"
    gaze = next(c for c in cases if c.get("name") == "gaze_error")
    assert gaze.find("skipped") is None and gaze.find("failure") is None  # evaluated, and passed
    import json

    doc = json.loads(js.read_text())
    assert doc["passed"] and doc["designs"]["bbcpd"]["passed"]
    budget = doc["designs"]["bbcpd"]["gaze_budget"]
    assert budget["calibrated"] and len(budget["gaze_error_rad"]) == 3  # the nominal rig and 2 samples
    req = next(r for r in doc["designs"]["bbcpd"]["requirements"] if r["requirement"] == "gaze_error")
    assert req["worst"] == pytest.approx(max(budget["gaze_error_rad"])) and req["samples"] == 3


def test_shipped_low_cog_fails_naming_the_tilt(tmp_path, capsys):
    junit = tmp_path / "e.xml"
    rc = main(["envelope", str(_cheap_gaze(tmp_path).parent / "envelope_low_cog.toml"), "--samples", "20", "--junit", str(junit), "-q"])
    err = capsys.readouterr().err
    assert rc == 1
    for req in ("peak_torque[tilt]", "rms_torque[tilt]", "torque_speed[tilt]", "holding_power", "settling_time[tilt]"):
        assert f"requirement {req} not met" in err
    assert "peak_torque[left_pan]" not in err  # the pans carry the same loads in both assemblies
    failed = {c.get("name") for c in ET.parse(junit).getroot().iter("testcase") if c.find("failure") is not None}
    assert "peak_torque[tilt]" in failed and "total_mass" not in failed


def _nominal(study_path, design="bbcpd"):
    from headdesign.checks import load_envelope, run_envelope

    res = run_envelope(load_envelope(study_path), workers=1, samples=0)
    return {r.id: r for r in res.results if r.design == design}, res


def test_nominal_values_agree_with_independent_pinocchio_calls(studies_copy, tmp_path, low_cog):
    """Holding power from computeGeneralizedGravity at the worst posture, peak torque along the
    Fig. 12 run from the torque study plus the servo's own terms."""
    from headdesign.dynamics import build_head_model
    from headdesign.servo import load_servo_model
    from headdesign.checks import load_study
    from headdesign.dynamics import compute_torque_study

    p = _fast_envelope(studies_copy, design="low_cog")
    res, whole = _nominal(p, "low_cog")
    head = build_head_model(low_cog)
    servo = load_servo_model(STUDIES / "servos" / "ht_s_4315.toml").parameters
    post = whole.worst_postures["low_cog"]
    q = np.radians([post[head.model.names[i]] for i in range(1, head.model.njoints)])
    g = pin.computeGeneralizedGravity(head.model, head.data, q)
    kt = servo.gear_efficiency * servo.gear_ratio * servo.torque_constant_Nm_A
    assert res["holding_power"].nominal == pytest.approx(float(np.sum((g / kt) ** 2 * servo.resistance_ohm)), rel=1e-9)
    # The worst posture is the tilt horizontal: the load's whole weight on the lever D.
    assert abs(post["tilt"]) == pytest.approx(90.0, abs=1e-6)
    fig12 = load_study(STUDIES / "fig12.toml")
    tr = compute_torque_study(head, fig12.profile.build(head.joint_names))
    tau = tr.torque("tilt") + servo.armature_kgm2 * tr.a_rad_s2[:, tr.trajectory.column("tilt")] \
        + servo.viscous_friction_Nms_rad * tr.v_rad_s[:, tr.trajectory.column("tilt")] \
        + servo.coulomb_friction_Nm * np.sign(tr.v_rad_s[:, tr.trajectory.column("tilt")])
    # The Fig. 12 run alone: a file with just that motion.
    text = p.read_text()
    start, end = text.index("[motions.conjugate_saccade]"), text.index("# Manufacturing tolerances")
    p.write_text(text[:start] + text[end:])
    only, _ = _nominal(p, "low_cog")
    assert only["peak_torque[tilt]"].nominal == pytest.approx(float(np.max(np.abs(tau))), rel=1e-9)
    # The torque-speed use: the largest torque over the torque-speed line at that instant's speed
    # (motoring: k_v (1 - |w|/w0), braking: k_v (1 + |w|/w0), capped by the current limit),
    # from the torque study's samples.
    w = tr.v_rad_s[:, tr.trajectory.column("tilt")]
    motoring = tau * w >= 0
    line = np.where(motoring, 1 - np.abs(w) / servo.no_load_speed_rad_s, 1 + np.abs(w) / servo.no_load_speed_rad_s)
    avail = np.minimum(servo.stall_torque_Nm * line, servo.max_torque_Nm)
    use = float(np.max(np.abs(tau) / avail))
    assert use > 1.0  # the low-CoG tilt on the Fig. 12 run asks more than the line gives (it fails torque_speed)
    assert only["torque_speed[tilt]"].nominal == pytest.approx(use, rel=1e-9)


def test_rms_over_the_duty_cycle(studies_copy, tmp_path, bbcpd):
    """With no dwell the RMS of the Fig. 12 run alone is the torque study's (plus servo terms);
    the dwell adds the holding torque at the end posture for its duration."""
    p = _fast_envelope(studies_copy)
    text = p.read_text()
    start, end = text.index("[motions.conjugate_saccade]"), text.index("# Manufacturing tolerances")
    text = text[:start] + text[end:]
    p.write_text(text.replace("dwell_s = 1.0", "dwell_s = 0.0"))
    r0, _ = _nominal(p)
    p.write_text(text.replace("dwell_s = 1.0", "dwell_s = 2.0"))
    r2, _ = _nominal(p)
    from headdesign.dynamics import build_head_model

    head = build_head_model(bbcpd)
    q_end = np.zeros(3)
    q_end[head.q_index("tilt")] = 0.0
    # End posture of the run: where the tilt is at its last sample.
    from headdesign.checks import load_study

    traj = load_study(STUDIES / "fig12.toml").profile.build(head.joint_names)
    q_end = traj.q(traj.duration_s)[0]
    g_end = pin.computeGeneralizedGravity(head.model, head.data, q_end)[head.v_index("tilt")]
    T = traj.duration_s
    want = math.sqrt((r0["rms_torque[tilt]"].nominal ** 2 * T + 2.0 * g_end**2) / (T + 2.0))
    assert r2["rms_torque[tilt]"].nominal == pytest.approx(want, rel=1e-9)


def test_monte_carlo_is_seeded_and_reports_worst_and_fraction(studies_copy, tmp_path):
    from headdesign.checks import load_envelope, run_envelope

    p = _fast_envelope(studies_copy, samples=150)
    st = load_envelope(p)
    a, b = run_envelope(st, workers=1), run_envelope(st, workers=1)
    assert [r.worst for r in a.results] == [r.worst for r in b.results]
    torque = next(r for r in a.results if r.id == "peak_torque[tilt]")
    assert torque.samples == 151 and torque.worst > torque.nominal and 0 <= torque.pass_fraction <= 1
    p.write_text(p.read_text().replace("seed = 0", "seed = 1"))
    c = run_envelope(load_envelope(p), workers=1)
    assert next(r for r in c.results if r.id == "peak_torque[tilt]").worst != torque.worst
    # Zero tolerances: every sample is the nominal design.
    p.write_text(p.read_text().replace("default = 0.05", "default = 0.0").replace("default = 0.002", "default = 0.0")
                 .replace("default = 0.001", "default = 0.0"))
    z = run_envelope(load_envelope(p), workers=1)
    assert all(r.worst == pytest.approx(r.nominal, rel=1e-12) for r in z.results if r.status != "skipped")


def test_a_tight_requirement_fails_with_its_name(studies_copy, tmp_path, capsys):
    p = _fast_envelope(studies_copy)
    p.write_text(p.read_text().replace("max_kg = 6.0", "max_kg = 4.8"))  # the nominal 4.79 kg passes, +5 % parts do not
    rc = main(["envelope", str(p), "--workers", "1", "-q"])
    err = capsys.readouterr().err
    assert rc == 1 and "requirement total_mass not met" in err and "peak_torque" not in err


@pytest.mark.parametrize("edit,field", [
    (lambda t: t.replace("[requirements.total_mass]", "[requirements.total_mas]"), "requirements.total_mas"),
    (lambda t: t.replace("max_W = 1.0", "max_J = 1.0"), "requirements.holding_power.max_J"),
    (lambda t: t.replace("[requirements.peak_speed]\nmargin = 1.0", '[requirements.peak_speed]\nmargin = 1.0\nservo = "ht_s_4315_7v4"')
              .replace('ht_s_4315 = "servos/ht_s_4315.toml"', 'ht_s_4315 = "servos/ht_s_4315.toml"\nht_s_4315_7v4 = "servos/ht_s_4315_7v4.toml"'),
     "requirements.peak_speed.servo"),
    (lambda t: t.replace("[requirements.peak_speed]\nmargin = 1.0", '[requirements.peak_speed]\nmargin = 1.0\njoints = ["neck"]'),
     "requirements.peak_speed.joints"),
    (lambda t: t.replace("mass_rel = { default = 0.05 }", "mass_rel = { default = 0.05, gearbox = 0.1 }"), "tolerances.mass_rel.gearbox"),
    (lambda t: t.replace("mass_rel = { default = 0.05 }", "mass_rel = { default = 1.5 }"), "tolerances.mass_rel.default"),
    (lambda t: t.replace("[requirements.peak_torque]\nmargin = 0.8", "[requirements.peak_torque]\nmargin = 80"), "requirements.peak_torque.margin"),
    (lambda t: t.replace('tilt = "ht_s_4315", left_pan', 'tilt = "ht_s_9999", left_pan'), "designs.bbcpd.servos.tilt"),
    (lambda t: t.replace("end_deg = { tilt = 90.0 }", "end_deg = { tilt = 120.0 }"), "motions.tilt_saccade"),
])
def test_bad_input_exit_2_one_line_nothing_written(studies_copy, tmp_path, capsys, edit, field):
    p = _fast_envelope(studies_copy)
    p.write_text(edit(p.read_text()))
    out = tmp_path / "out"
    rc = main(["envelope", str(p), "--workers", "1", "--junit", str(out / "e.xml"), "--json", str(out / "e.json")])
    err = capsys.readouterr().err.strip()
    assert rc == 2, err
    assert len(err.splitlines()) == 1 and field in err and str(p) in err, err
    assert not out.exists()


def test_a_rating_missing_from_the_servo_file_names_that_file(tmp_path, studies_copy, capsys):
    servo = studies_copy / "servos" / "ht_s_4315.toml"
    servo.write_text("\n".join(line for line in servo.read_text().splitlines() if not line.startswith("continuous_torque_Nm")))
    p = _fast_envelope(studies_copy)
    rc = main(["envelope", str(p), "--workers", "1"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "ht_s_4315.toml: ratings.continuous_torque_Nm: missing" in err


def test_tuning_of_another_design_is_bad_input(tmp_path, studies_copy, capsys):
    p = studies_copy / "envelope.toml"
    p.write_text(p.read_text().replace('tuning = "gains/bbcpd_tuning.json"', 'tuning = "pid_low_cog.toml"'))
    rc = main(["envelope", str(p), "--samples", "0", "--workers", "1"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "designs.bbcpd.tuning" in err


def test_saccade_moves_joints_together_within_limits():
    from headdesign.dynamics import build_saccade

    tr = build_saccade({"left_pan": (-1.0, 1.0), "tilt": (0.5, -0.5)}, 3.0, 40.0, 800.0, joints=("tilt", "left_pan", "right_pan"),
                       hold_rad={"right_pan": 0.2})
    t = np.linspace(0, tr.duration_s, 2001)
    q, v = tr.q(t), tr.v(t)
    np.testing.assert_allclose(q[0], [0.5, -1.0, 0.2], atol=1e-12)
    np.testing.assert_allclose(q[-1], [-0.5, 1.0, 0.2], atol=1e-9)
    assert np.max(np.abs(v[:, 1])) == pytest.approx(3.0, rel=1e-6)      # the leader reaches the speed limit
    np.testing.assert_allclose(v[:, 0], -0.5 * v[:, 1], atol=1e-12)     # the tilt follows at half its span
    np.testing.assert_allclose(v[[0, -1]], 0.0, atol=1e-9)


def test_the_gaze_budget_figure_is_the_distribution_of_the_builds():
    """The figure's left panel is the builds' empirical CDF (every build, sorted, up to 1) against
    the limit; the right panel's log axis spans every gaze, the largest included."""
    import matplotlib

    matplotlib.use("Agg")
    from headdesign.checks.report_section import _gaze_budget_figure

    rng = np.random.default_rng(7)
    deg = rng.uniform(0.01, 0.3, 30)
    px = rng.lognormal(-1.0, 1.2, 30)
    px[3] = 40.0  # an outlier the axis must still hold
    fig = _gaze_budget_figure("d", {"gaze_error_rad": list(np.radians(deg)), "E_g_px": [[x] for x in px], "calibrated": True,
                                    "limit_rad": np.radians(0.2)})
    cdf, hist = fig.axes
    x, y = cdf.lines[0].get_data()
    np.testing.assert_allclose(x, np.sort(deg), rtol=1e-12)
    np.testing.assert_allclose(y, np.arange(1, 31) / 30, rtol=1e-12)
    assert cdf.lines[1].get_xdata()[0] == pytest.approx(0.2)
    assert hist.get_xscale() == "log" and hist.get_xlim()[0] < px.min() and hist.get_xlim()[1] > px.max()
    assert sum(p.get_height() for p in hist.patches) == 30
    for ax in fig.axes:
        assert ax.get_title() and "(" in ax.get_xlabel()  # what it shows, and its unit
