"""The report's pipeline pieces: the statistics it states beside Monte Carlo counts, artefacts
computed once per run across processes, the progress and the one-line outcomes."""

from __future__ import annotations

import math
import multiprocessing
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from headdesign import _shared
from headdesign._stats import coverage_of_max, draws_to_cover, mean_interval, proportion_interval


@pytest.mark.parametrize("n", [1, 4, 29, 59, 1000])
def test_the_worst_of_n_bounds_the_quantile_beta_gives(n):
    """The largest of n uniform draws is Beta(n, 1): it lies below the p-quantile with
    probability p**n, so the p with P(max >= q_p) = 0.95 is Beta(n, 1)'s 5 % point."""
    assert coverage_of_max(n) == pytest.approx(stats.beta(n, 1).ppf(0.05), rel=1e-12)


def test_the_worst_of_n_covers_what_it_says_in_a_simulation():
    rng = np.random.default_rng(0)
    n, p = 29, coverage_of_max(29)
    maxima = rng.standard_normal((20000, n)).max(axis=1)
    # the fraction of trials whose max lies at or above the p-quantile of the normal: 95 %
    assert np.mean(maxima >= stats.norm.ppf(p)) == pytest.approx(0.95, abs=0.006)


def test_draws_to_cover_is_the_inverse_of_coverage():
    assert draws_to_cover(0.9) == 29 and draws_to_cover(0.95) == 59
    for p in (0.5, 0.8, 0.9, 0.99):
        n = draws_to_cover(p)
        assert coverage_of_max(n) >= p > coverage_of_max(n - 1)


def test_the_mean_interval_is_students():
    x = np.random.default_rng(1).normal(3.0, 0.5, 30)
    mean, half = mean_interval(x)
    lo, hi = stats.t.interval(0.95, len(x) - 1, loc=x.mean(), scale=stats.sem(x))
    assert mean == pytest.approx(x.mean()) and half == pytest.approx((hi - lo) / 2, rel=1e-12)
    assert mean_interval([1.0])[1] == math.inf and math.isnan(mean_interval([])[0])
    assert mean_interval([1.0, np.inf, 3.0])[0] == 2.0  # non-finite values (a failed gaze) are left out


@pytest.mark.parametrize("k, n", [(0, 41), (40, 41), (1000, 1001), (7, 20)])
def test_the_fraction_interval_is_exact_at_its_ends(k, n):
    """Clopper-Pearson: at the upper end k or fewer passes have probability 2.5 %, at the lower
    end k or more do."""
    lo, hi = proportion_interval(k, n)
    if k < n:
        assert stats.binom.cdf(k, n, hi) == pytest.approx(0.025, rel=1e-6)
    else:
        assert hi == 1.0
    if k > 0:
        assert stats.binom.sf(k - 1, n, lo) == pytest.approx(0.025, rel=1e-6)
    else:
        assert lo == 0.0


def _count_and_return(path: str, value):
    with open(path, "a") as f:
        f.write("x")
    return value


def _ask(folder, counter, key):
    _shared.clear()
    _shared.use_run_folder(folder)
    return _shared.once("test", key, lambda: _count_and_return(counter, {"key": key, "array": np.arange(3)}))


def test_an_artefact_is_computed_once_per_run_across_processes(tmp_path):
    counter = tmp_path / "computed"
    ctx = multiprocessing.get_context("forkserver")
    with ctx.Pool(3) as pool:
        got = pool.starmap(_ask, [(str(tmp_path), str(counter), ("a", 1.0))] * 4 + [(str(tmp_path), str(counter), ("b", 2.0))])
    assert [g["key"] for g in got] == [("a", 1.0)] * 4 + [("b", 2.0)]
    assert all(np.array_equal(g["array"], np.arange(3)) for g in got)
    assert counter.read_text() == "xx"  # one computation per key, whichever process asked first
    assert not list(tmp_path.glob("*.tmp"))


def test_an_artefact_is_computed_once_per_process_without_a_folder():
    _shared.clear()
    _shared.use_run_folder(None)
    calls = []
    for _ in range(3):
        assert _shared.once("test", (1, "x"), lambda: calls.append(1) or 42) == 42
    assert calls == [1]
    assert _shared.once("other", (1, "x"), lambda: 7) == 7  # namespaces apart
    _shared.clear()


def test_a_failed_computation_is_not_remembered(tmp_path):
    _shared.clear()
    _shared.use_run_folder(tmp_path)
    try:
        with pytest.raises(ValueError):
            _shared.once("test", "k", lambda: (_ for _ in ()).throw(ValueError("no")))
        assert _shared.once("test", "k", lambda: 3) == 3
    finally:
        _shared.use_run_folder(None)
        _shared.clear()


def test_an_optimal_shift_is_solved_once_for_every_duration(bbcpd):
    """A gaze shift is posed on the unit interval; two motions of different durations share
    one BVP (the memo), and the trajectories are the same path in scaled time."""
    from headdesign.dynamics import build_head_model
    from headdesign.dynamics.gaze_shift import build_optimal_gaze
    from headdesign.optimal_gaze import shift as S

    head = build_head_model(bbcpd)
    _shared.clear()
    calls = []
    real = S._solve_shift
    S._solve_shift = lambda *a: calls.append(a) or real(*a)
    try:
        slow = build_optimal_gaze([0.8, 0.7, 0.78], [0.8, -0.7, -0.14], head, duration_s=0.8)
        fast = build_optimal_gaze([0.8, 0.7, 0.78], [0.8, -0.7, -0.14], head, duration_s=0.4)
    finally:
        S._solve_shift = real
        _shared.clear()
    assert len(calls) == 1
    u = np.linspace(0, 1, 9)
    np.testing.assert_allclose(slow.q(u * 0.8), fast.q(u * 0.4), atol=1e-12)


def test_the_pipeline_says_what_each_study_does_and_reports_it(root, tmp_path):
    """Each study says it started and was done; the results come back in the studies' order
    with their sections written in the workers (figures as PNG)."""
    from headdesign.report import load_studies, run_loaded_studies

    studies = tmp_path / "studies"
    import shutil

    shutil.copytree(root / "studies", studies, ignore=lambda d, names: [n for n in names if n.endswith(".toml") and Path(d).name == "studies"
                                                                       and n not in ("romeo_head.toml", "tiago_pro_head.toml")])
    lines = []
    runs = run_loaded_studies(load_studies(studies), workers=2, progress=lines.append)
    assert [Path(r.study.path).name for r in runs] == ["romeo_head.toml", "tiago_pro_head.toml"]
    for r in runs:
        name = Path(r.study.path).name
        assert f"{name}: started" in lines and any(line.startswith(f"{name}: done in ") for line in lines)
        assert r.seconds > 0 and r.piece is not None
        assert all(png.startswith(b"\x89PNG") for png in r.piece.figures.values()) and r.piece.figures


def test_ctrl_c_in_a_parallel_report_is_one_line_and_nothing_written(root, tmp_path):
    """Ctrl-C while a worker runs a study whose chunks made a (disabled) progress bar: exit 130,
    the one line, no report; and no semaphore left for Python's resource tracker to report
    (tqdm's multiprocessing lock, which the terminated worker would leak)."""
    import shutil
    import signal
    import subprocess
    import sys

    studies = tmp_path / "studies"
    shutil.copytree(root / "studies", studies, ignore=lambda d, names: [n for n in names if n.endswith(".toml") and Path(d).name == "studies"
                                                                       and n not in ("envelope.toml", "pid.toml")])
    exe = str(Path(sys.executable).with_name("headdesign"))
    p = subprocess.Popen([exe, "report", "--workers", "2", "--report", str(tmp_path / "rep")], cwd=tmp_path, text=True,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.default_int_handler))  # xdist workers ignore SIGINT
    seen = []
    for line in p.stdout:  # the envelope's Monte Carlo chunks are done: its worker made the bar (and the lock)
        seen.append(line)
        if "envelope.toml: envelope bbcpd: " in line:
            break
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=120)
    assert any("envelope bbcpd: " in line for line in seen), "".join(seen) + out
    assert p.returncode == 130, (seen, out, err)
    assert err.strip().splitlines() == ["headdesign: interrupted; no file is half-written (those reported as written are complete)"], err
    assert not (tmp_path / "rep").exists()
