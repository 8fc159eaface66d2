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


# --- The streamed, columnar sweep (issue 24) ---------------------------------------------------

def _grid_sweep(folder, heights="values = [0.182, 0.24, 0.29]", masses="start = 0.25\nstop = 1.1\nnum = 40", extra_axes=""):
    p = _small_sweep(folder, heights, masses)
    p.write_text(p.read_text() + extra_axes)
    return p


def test_table_rows_equal_a_plain_rnea_loop_on_a_random_sample(studies_copy, bbcpd):
    """Rows drawn at random from a sweep over a kinematic axis, a mass and a CoM coordinate
    equal, metric for metric, a loop of pin.rnea on that point's design rebuilt from the
    design file's values (no inertial basis, no regressor, no block bounds) to 1e-9."""
    from headdesign.checks import load_sweep, run_sweep
    from headdesign.checks.motions import build_motions
    from headdesign.dynamics import build_head_model, compute_load_properties

    from _rnea_truth import rnea_metrics

    p = _grid_sweep(studies_copy, extra_axes='\n[[axes]]\npath = "catalogue.pose_module.com_m[2]"\nvalues = [-0.02, 0.0, 0.015]\n')
    st = load_sweep(p)
    res = run_sweep(st, workers=1, progress=False)
    df = res.table()
    assert len(df) == 3 * 40 * 3 * 2 and list(df["point"]) == [n for n in range(360) for _ in range(2)]
    ok = df[df["status"] == "ok"]
    rows = ok.sample(12, random_state=5)
    cols = [c for c in df.columns if c.split(".")[0] in ("peak_torque_Nm", "rms_torque_Nm", "torque_speed_use", "holding_power_W")]
    for _, row in rows.iterrows():
        d = bbcpd.with_values({a.path: float(row[a.path]) for a in st.axes})
        head = build_head_model(d)
        truth = rnea_metrics(head, build_motions(st, head), {row["servo"]: st.servos[row["servo"]]}, st.dt_s, dwell_s=1.0)[row["servo"]]
        scale = max(truth[f"peak_torque_Nm.{j}"] for j in head.joint_names)
        for c in cols:
            floor = 1e-9 * scale / (st.servos[row["servo"]].parameters.stall_torque_Nm if c.startswith("torque_speed") else 1)
            assert abs(row[c] - truth[c]) <= 1e-9 * abs(truth[c]) + floor, (c, row[c], truth[c])
        load = compute_load_properties(head, "tilt")
        assert row["load_mass_kg.tilt"] == pytest.approx(load.mass_kg, rel=1e-9)  # the URDF prints 12 digits
        assert row["com_distance_m.tilt"] == pytest.approx(load.D_m, rel=1e-9, abs=1e-12)


def test_parquet_and_csv_tables_hold_the_same_rows(studies_copy, tmp_path):
    """The same sweep as Parquet and as CSV: the same columns, the floats bit for bit (the CSV
    writes each in its shortest exact form), feasible 0/1 in the CSV."""
    from headdesign.checks.sweep_table import read_table

    p = _grid_sweep(studies_copy, masses="values = [0.4, 1.0, 1.17]")
    a, b = tmp_path / "s.parquet", tmp_path / "s.csv"
    assert main(["sweep", str(p), "-o", str(a), "--workers", "1", "-q"]) == 0
    assert main(["sweep", str(p), "-o", str(b), "--workers", "1", "-q"]) == 0
    assert a.read_bytes()[:4] == b"PAR1" and b.read_text().splitlines()[0].startswith('"point","servo","status"')
    assert set(b.read_text().splitlines()[1].split(",")[-2:-1]) <= {"0", "1"}
    x, y = read_table(a), read_table(b)
    assert list(x.columns) == list(y.columns) and len(x) == len(y) == 18
    for c in x.columns:
        if x[c].dtype.kind == "f":
            np.testing.assert_array_equal(x[c].to_numpy(), y[c].to_numpy(), err_msg=c)
        else:
            assert [str(v) for v in x[c]] == [str(v) for v in y[c]], c


def test_the_table_streams_chunk_by_chunk(studies_copy, tmp_path, monkeypatch):
    """Tasks of a few points: each is a row group of the Parquet file, in grid order, and the
    counts the summary gives equal the table's."""
    import pyarrow.parquet as pq

    import headdesign.checks.sweep as sweep_mod
    from headdesign.checks import load_sweep, run_sweep

    monkeypatch.setattr(sweep_mod, "TASK_POINTS", 7)
    st = load_sweep(_grid_sweep(studies_copy, masses="start = 0.3\nstop = 1.17\nnum = 20"))
    out = tmp_path / "t.parquet"
    res = run_sweep(st, workers=1, progress=False, out=out)
    f = pq.ParquetFile(out)
    assert f.metadata.num_row_groups == 3 * 3  # 20 points in tasks of 7, 7, 6, per variant
    df = res.table()
    assert list(df["point"]) == [n for n in range(60) for _ in range(2)]
    for s in st.servos:
        mine = df[(df["servo"] == s) & (df["status"] == "ok")]
        assert res.counts[s] == (len(mine), int(mine["feasible"].sum()))
    assert res.n_skipped == int((df["status"] != "ok").sum()) // 2


def test_a_dead_local_worker_loses_no_row(studies_copy, tmp_path, monkeypatch):
    """A pool worker killed mid-sweep: a new pool runs what was not received, and the table
    equals the in-process one row for row (none lost, none twice)."""
    import os
    import signal
    import threading
    import time
    from multiprocessing import forkserver

    import headdesign.checks.sweep as sweep_mod
    from headdesign.checks import load_sweep, run_sweep

    monkeypatch.setattr(sweep_mod, "TASK_POINTS", 4)
    st = load_sweep(_grid_sweep(studies_copy, heights="start = 0.182\nstop = 0.29\nnum = 6", masses="start = 0.3\nstop = 1.1\nnum = 16"))
    local = run_sweep(st, workers=1, progress=False).table()
    out = tmp_path / "p.parquet"
    box = {}
    t = threading.Thread(target=lambda: box.setdefault("res", run_sweep(st, workers=2, progress=False, out=out)))
    t.start()
    killed = None
    deadline = time.monotonic() + 120
    while killed is None and t.is_alive() and time.monotonic() < deadline:
        server = forkserver._forkserver._forkserver_pid
        workers = [int(d) for d in os.listdir("/proc") if d.isdigit() and server and _ppid(int(d)) == server]
        if workers and out.exists() and out.stat().st_size > 4:
            os.kill(workers[0], signal.SIGKILL)
            killed = workers[0]
        time.sleep(0.01)
    t.join(300)
    assert killed is not None, "the sweep finished before a worker could be killed"
    _same_frame(local, box["res"].table())


def _ppid(pid: int):
    try:
        with open(f"/proc/{pid}/stat") as f:
            return int(f.read().rsplit(")", 1)[1].split()[1])
    except (OSError, ValueError, IndexError):
        return None


def _same_frame(a, b):
    assert list(a.columns) == list(b.columns) and len(a) == len(b) > 0
    for c in a.columns:
        if a[c].dtype.kind == "f":
            np.testing.assert_allclose(a[c].to_numpy(), b[c].to_numpy(), rtol=1e-12, atol=0, equal_nan=True, err_msg=c)
        else:
            assert [str(v) for v in a[c]] == [str(v) for v in b[c]], c


def test_a_dask_worker_killed_mid_sweep_loses_no_row(studies_copy, tmp_path, monkeypatch):
    """On a Dask LocalCluster, a worker dies running the sweep's first task: the scheduler
    reruns it, and the streamed table equals the local one, no row lost or duplicated."""
    distributed = pytest.importorskip("distributed")
    import headdesign.checks.sweep as sweep_mod
    from headdesign.checks import load_sweep, run_sweep

    class KillOnce(distributed.WorkerPlugin):
        """The first task any worker starts kills that worker (once, cluster-wide: a marker file)."""

        def __init__(self, marker):
            self.marker = str(marker)

        def transition(self, key, start, finish, **kwargs):
            import os

            if finish == "executing":
                try:
                    os.close(os.open(self.marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY))
                except FileExistsError:
                    return
                os._exit(1)

    monkeypatch.setattr(sweep_mod, "TASK_POINTS", 10)
    st = load_sweep(_grid_sweep(studies_copy, masses="start = 0.3\nstop = 1.1\nnum = 30"))
    local = run_sweep(st, workers=1, progress=False).table()
    marker = tmp_path / "killed"
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1", dashboard_address=None, processes=True) as c:
        with distributed.Client(c.scheduler_address) as client:
            client.register_plugin(KillOnce(marker))
        res = run_sweep(st, scheduler=c.scheduler_address, progress=False, out=tmp_path / "d.parquet")
    assert marker.exists()  # a worker did die
    _same_frame(local, res.table())


@pytest.mark.parametrize("axes,needs", [
    # 10^12 points, all inertial: the grid itself does not fit in memory.
    ('[[axes]]\npath = "catalogue.pose_module.mass_kg"\nstart = 0.2\nstop = 1.1\nnum = 1000000000000\n', "memory"),
    # 10^6 variants x 10^6 masses: the grid fits, its table of 2·10^12 rows does not fit the disk.
    ('[[axes]]\npath = "layout.tilt_axis_height_m"\nstart = 0.182\nstop = 0.3\nnum = 1000000\n\n'
     '[[axes]]\npath = "catalogue.pose_module.mass_kg"\nstart = 0.2\nstop = 1.1\nnum = 1000000\n', "on disk"),
])
def test_a_grid_too_big_is_refused_before_any_work(studies_copy, tmp_path, capsys, axes, needs):
    p = _small_sweep(studies_copy)
    text = p.read_text()
    p.write_text(text[:text.index("[[axes]]")] + axes + text[text.index("[requirements"):])
    out = tmp_path / "o" / "s.parquet"
    rc = main(["sweep", str(p), "-o", str(out), "--workers", "1"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and f"{p}: axes" in err and needs in err, err
    assert not (tmp_path / "o").exists()


def test_a_table_that_would_not_fit_the_disk_is_refused(studies_copy, tmp_path, capsys, monkeypatch):
    """The disk estimate (uncompressed bytes per row x rows) against the free space where the
    table goes: refused before any work, nothing written."""
    import shutil
    from collections import namedtuple

    Usage = namedtuple("Usage", "total used free")
    monkeypatch.setattr(shutil, "disk_usage", lambda path: Usage(10**6, 10**6 - 2000, 2000))
    p = _small_sweep(studies_copy)
    out = tmp_path / "o" / "s.parquet"
    rc = main(["sweep", str(p), "-o", str(out), "--workers", "1"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "18 rows needs about" in err and "2 kB free" in err, err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("target", ["file/s.parquet", "folder", "s.xlsx"])
def test_an_output_that_cannot_be_written_is_refused(studies_copy, tmp_path, capsys, target):
    (tmp_path / "file").write_text("not a folder")
    (tmp_path / "folder").mkdir()
    p = _small_sweep(studies_copy)
    before = sorted(tmp_path.rglob("*"))
    rc = main(["sweep", str(p), "-o", str(tmp_path / target), "--workers", "1"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1, err
    assert sorted(tmp_path.rglob("*")) == before


def test_each_variant_runs_its_own_optimal_gaze_shift(studies_copy, bbcpd):
    """An optimal gaze shift aims each kinematic variant's own cameras: a variant with a narrower
    baseline turns its pans by other angles, and its row equals the loop on the motion built on
    that variant's own model, not on the base design's."""
    from headdesign.checks import load_sweep, run_sweep
    from headdesign.checks.motions import build_motions
    from headdesign.dynamics import build_head_model

    from _rnea_truth import rnea_metrics

    p = _small_sweep(studies_copy, heights="values = [0.182]", masses="values = [0.6]")
    text = p.read_text().replace("[[axes]]", '''[motions.optimal_gaze_shift]
kind = "optimal_gaze"
from_m = [0.8, 0.7, 0.78]
to_m = [0.8, -0.7, -0.14]
duration_s = 0.8

[[axes]]
path = "layout.pan_offset_m"
values = [0.064, 0.055]

[[axes]]''', 1)
    p.write_text(text)
    st = load_sweep(p)
    df = run_sweep(st, workers=1, progress=False).table()
    s = "ht_s_4315"
    base_motions = build_motions(st, build_head_model(bbcpd))
    for offset in (0.064, 0.055):
        row = df[(df["layout.pan_offset_m"] == offset) & (df["servo"] == s)].iloc[0]
        head = build_head_model(bbcpd.with_values({"layout.pan_offset_m": offset, "layout.tilt_axis_height_m": 0.182,
                                                   "catalogue.pose_module.mass_kg": 0.6}))
        own = rnea_metrics(head, build_motions(st, head), {s: st.servos[s]}, st.dt_s, dwell_s=1.0)[s]
        assert row["gaze_shift_energy_J"] == pytest.approx(own["gaze_shift_energy_J"], rel=1e-9)
        assert row["peak_torque_Nm.left_pan"] == pytest.approx(own["peak_torque_Nm.left_pan"], rel=1e-9)
        if offset == 0.055:  # the base design's motion on this variant gives other numbers
            other = rnea_metrics(head, base_motions, {s: st.servos[s]}, st.dt_s, dwell_s=1.0)[s]
            assert abs(other["gaze_shift_energy_J"] - own["gaze_shift_energy_J"]) > 1e-4 * own["gaze_shift_energy_J"]
