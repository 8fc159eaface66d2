"""Design-space sweeps: table and figure, agreement with evaluating each design directly,
skipped points, bad input; the local pool and a Dask LocalCluster give the local numbers."""

from __future__ import annotations

import csv
import shutil

import numpy as np
import pytest

from headdesign.cli import main

from conftest import STUDIES


@pytest.fixture
def studies_copy(tmp_path):
    d = tmp_path / "studies"
    shutil.copytree(STUDIES, d)
    return d


def _small_sweep(folder, heights="start = 0.182\nstop = 0.31\nnum = 3", masses="values = [0.4, 1.0, 1.17]"):
    text = (STUDIES / "sweep.toml").read_text()
    text = text.replace("start = 0.182\nstop = 0.332\nnum = 31", heights).replace("start = 0.2\nstop = 1.2\nnum = 41", masses)
    p = folder / "small_sweep.toml"
    p.write_text(text)
    return p


def test_sweep_cli_writes_table_and_figure(studies_copy, tmp_path, capsys):
    p = _small_sweep(studies_copy)
    out, fig = tmp_path / "s.csv", tmp_path / "s.png"
    rc = main(["sweep", str(p), "-o", str(out), "--figure", str(fig), "--workers", "1"])
    text = capsys.readouterr().out
    assert rc == 0 and fig.is_file()
    with out.open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 3 * 3 * 2  # points x servo choices
    skipped = [r for r in rows if r["status"] != "ok"]
    # 1.17 kg is heavier than a solid aluminium pose module; 0.31 m lets the load hit the base.
    assert {r["catalogue.pose_module.mass_kg"] for r in skipped if "solid material" in r["status"]} == {"1.17"}
    assert any("hits the base" in r["status"] for r in skipped)
    assert "not physical" in text
    ok = [r for r in rows if r["status"] == "ok"]
    assert ok and all(r["feasible"] in ("0", "1") for r in ok)
    # The BBCPD's own point (D = 2 mm) is feasible under the 12 V servo at the lighter mass.
    first = next(r for r in ok if r["servo"] == "ht_s_4315" and r["layout.tilt_axis_height_m"] == "0.182" and r["catalogue.pose_module.mass_kg"] == "0.4")
    assert first["feasible"] == "1" and float(first["com_distance_m.tilt"]) == pytest.approx(0.002, abs=1e-6)


def test_each_point_equals_evaluating_that_design_directly(studies_copy, bbcpd):
    """A sweep row == the same metrics from the design rebuilt with the point's values."""
    from headdesign.dynamics import build_inertial_basis
    from headdesign.checks import build_motions
    from headdesign.checks import ServoTerms, build_evaluator, finish_metrics
    from headdesign.checks import load_sweep, run_sweep

    st = load_sweep(_small_sweep(studies_copy))
    res = run_sweep(st, workers=1, progress=False)
    c = res.columns
    i = next(k for k in range(len(c["status"])) if c["status"][k] == "ok" and c["servo"][k] == "ht_s_4315_7v4"
             and c["layout.tilt_axis_height_m"][k] > 0.2)
    point = {a.path: float(c[a.path][i]) for a in st.axes}
    d = bbcpd.with_values(point)
    basis = build_inertial_basis(d)
    terms = {j: ServoTerms.from_model("x", st.servos["ht_s_4315_7v4"]) for j in ("tilt", "left_pan", "right_pan")}
    motions = build_motions(st, basis.head)
    m = finish_metrics(build_evaluator(basis, motions, {"x": terms})(), motions, 1.0)
    for name, joint in (("peak_torque_Nm", "tilt"), ("rms_torque_Nm", "tilt"), ("torque_speed_use", "tilt"), ("holding_power_W", None)):
        key = f"{name}.{joint}" if joint else name
        assert c[key][i] == pytest.approx(float(m["x"].value(name, joint)[0]), rel=1e-9), key
    assert c["com_distance_m.tilt"][i] == pytest.approx(float(m["design"].value("com_distance_m", "tilt")[0]), rel=1e-9)
    # D from the parameters == Pinocchio's subtree CoM distance (the torque study's D).
    from headdesign.dynamics import compute_load_properties

    assert c["com_distance_m.tilt"][i] == pytest.approx(compute_load_properties(basis.head, "tilt").D_m, rel=1e-9)


@pytest.mark.parametrize("heights,masses,field", [
    ("start = 0.182\nstop = 0.2\nnum = 0", "values = [0.4]", "axes[0].num"),
    ("values = [0.182]", "values = [1.17, 1.2]", "axes"),
    ("values = [0.34, 0.35]", "values = [0.4]", "axes"),
])
def test_empty_or_unphysical_range_is_bad_input(studies_copy, tmp_path, capsys, heights, masses, field):
    p = _small_sweep(studies_copy, heights, masses)
    out = tmp_path / "out"
    rc = main(["sweep", str(p), "-o", str(out / "s.csv"), "--figure", str(out / "s.png"), "--workers", "1"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and f"{p}: {field}" in err, err
    assert not out.exists()


@pytest.mark.parametrize("edit,field", [
    (lambda t: t.replace('path = "layout.tilt_axis_height_m"', 'path = "layout.tilt_height"'), "axes[0].path"),
    (lambda t: t.replace("[requirements.holding_power]", "[requirements.settling_time]\nmax_s = 0.3\n\n[requirements.holding_power]"),
     "requirements.settling_time"),
    (lambda t: t.replace("max_W = 1.0", "max_kg = 1.0"), "requirements.holding_power.max_kg"),
])
def test_bad_sweep_file(studies_copy, tmp_path, capsys, edit, field):
    p = _small_sweep(studies_copy)
    p.write_text(edit(p.read_text()))
    rc = main(["sweep", str(p), "-o", str(tmp_path / "s.csv"), "--workers", "1"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and field in err, err
    assert not (tmp_path / "s.csv").exists()


def _same(a, b):
    assert list(a.columns) == list(b.columns) and len(a.columns["status"]) > 0
    for k in a.columns:
        x, y = a.columns[k], b.columns[k]
        if x.dtype == object:
            assert list(x) == list(y), k
        else:
            np.testing.assert_allclose(x.astype(float), y.astype(float), rtol=1e-12, atol=0, equal_nan=True, err_msg=k)


def _env_results(res):
    return [(r.id, r.status, r.nominal, r.worst, r.pass_fraction) for r in res.results]


@pytest.fixture(scope="module")
def cluster():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1", dashboard_address=None,
                                  processes=True) as c:
        yield c.scheduler_address


def test_process_pool_and_dask_equal_the_local_run(studies_copy, cluster):
    """Same chunks, same seed: the in-process run, a local process pool and a Dask cluster on
    loopback give the same sweep table and the same Monte Carlo envelope."""
    from headdesign.checks import load_envelope, run_envelope
    from headdesign.checks import load_sweep, run_sweep

    assert cluster.startswith("tcp://127.0.0.1:")
    st = load_sweep(_small_sweep(studies_copy))
    local = run_sweep(st, workers=1, progress=False)
    _same(local, run_sweep(st, workers=2, progress=False))
    _same(local, run_sweep(st, scheduler=cluster, progress=False))

    from test_envelope import _fast_envelope

    env = load_envelope(_fast_envelope(studies_copy, samples=300))
    a = run_envelope(env, workers=1, progress=False)
    b = run_envelope(env, scheduler=cluster, progress=False)
    c = run_envelope(env, workers=2, progress=False)
    assert len(a.results) > 10
    for x, y, z in zip(_env_results(a), _env_results(b), _env_results(c), strict=True):
        assert x[:2] == y[:2] == z[:2]
        np.testing.assert_allclose(x[2:], y[2:], rtol=1e-12)
        np.testing.assert_allclose(x[2:], z[2:], rtol=1e-12)


def test_unreachable_scheduler_is_bad_input(studies_copy, capsys):
    p = _small_sweep(studies_copy)
    rc = main(["sweep", str(p), "--scheduler", "tcp://127.0.0.1:9", "-o", str(studies_copy / "x.csv")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "--scheduler" in err and "cannot reach" in err
    rc = main(["sweep", str(p), "--scheduler", "127.0.0.1:9", "-o", str(studies_copy / "x.csv")])
    assert rc == 2 and "tcp://" in capsys.readouterr().err


def test_mass_validity_is_held_to_the_varied_part(studies_copy):
    """A pose module 53 mm deep holds at most 1.026 kg of aluminium (0.053 x 0.060 x 0.1195 m
    at 2700 kg/m^3): 1.1 kg is not physical there, though it is for the 60 mm module."""
    from headdesign.checks import load_sweep, run_sweep

    p = _small_sweep(studies_copy, "values = [0.182]", "values = [0.4, 1.1]")
    text = p.read_text().replace('[[axes]]\npath = "layout.tilt_axis_height_m"',
                                 '[[axes]]\npath = "catalogue.pose_module.size_m[0]"\nvalues = [0.060, 0.053]\n\n[[axes]]\npath = "layout.tilt_axis_height_m"')
    p.write_text(text)
    res = run_sweep(load_sweep(p), workers=1, progress=False)
    c = res.columns
    solid_kg = {0.060: 0.060 * 0.060 * 0.1195 * 2700.0, 0.053: 0.053 * 0.060 * 0.1195 * 2700.0}
    seen = set()
    for k in range(len(c["status"])):
        depth, mass = float(c["catalogue.pose_module.size_m[0]"][k]), float(c["catalogue.pose_module.mass_kg"][k])
        physical = mass <= solid_kg[depth]
        assert (c["status"][k] == "ok") == physical, (depth, mass, c["status"][k])
        if not physical:
            assert "more than solid material" in c["status"][k] and f"({solid_kg[depth]:.6g} kg)" in c["status"][k]
        seen.add((depth, mass))
    assert seen == {(0.060, 0.4), (0.060, 1.1), (0.053, 0.4), (0.053, 1.1)}


def test_sweep_rows_equal_a_plain_rnea_loop_on_the_rebuilt_design(studies_copy, bbcpd):
    """For points of a sweep, the tilt servo's peak torque in the table equals a loop of
    ``pin.rnea`` over the motion's samples on that point's rebuilt design, plus the servo's own
    terms (rotor inertia through the gear, viscous and Coulomb friction): no regressor, no batching."""
    import pinocchio as pin

    from headdesign.checks import load_sweep, run_sweep
    from headdesign.dynamics import build_head_model

    st = load_sweep(_small_sweep(studies_copy))
    res = run_sweep(st, workers=1, progress=False)
    c = res.columns
    servo = st.servos["ht_s_4315"].parameters
    checked = 0
    for k in range(len(c["status"])):
        if c["status"][k] != "ok" or c["servo"][k] != "ht_s_4315":
            continue
        d = bbcpd.with_values({a.path: float(c[a.path][k]) for a in st.axes})
        head = build_head_model(d)
        tr = st.motions["fig12"][0].build(head.joint_names)
        t = tr.peak_times(1e-3)
        q, v, a = tr.q(t), tr.v(t), tr.a(t)
        i = tr.column("tilt")
        tau = np.array([pin.rnea(head.model, head.data, q[n], v[n], a[n])[head.v_index("tilt")] for n in range(len(t))])
        tau += servo.armature_kgm2 * a[:, i] + servo.viscous_friction_Nms_rad * v[:, i] + servo.coulomb_friction_Nm * np.sign(v[:, i])
        assert c["peak_torque_Nm.tilt"][k] == pytest.approx(float(np.max(np.abs(tau))), rel=1e-6), k
        checked += 1
    assert checked >= 4


def test_a_sweep_runs_an_optimal_gaze_motion(studies_copy, tmp_path):
    """Seed 002's gaze shift as a sweep motion: the sweep builds it on its basis design and holds
    every point to the requirements with it, as any other motion."""
    p = _small_sweep(studies_copy, masses="values = [0.4, 1.0]")
    text = p.read_text().replace("[[axes]]", '''[motions.optimal_gaze_shift]
kind = "optimal_gaze"
from_m = [0.8, 0.7, 0.78]
to_m = [0.8, -0.7, -0.14]
duration_s = 0.8

[[axes]]''', 1)
    p.write_text(text)
    out = tmp_path / "s.csv"
    assert main(["sweep", str(p), "-o", str(out), "--workers", "1", "-q"]) == 0
    with out.open() as f:
        rows = [r for r in csv.DictReader(f) if r["status"] == "ok"]
    assert rows
