"""Speed, memory and exactness of the batched sweep, and what a Monte Carlo envelope check
costs, measured in one run on this machine. It prints ratios and times; it asserts nothing
about wall time (the targets are printed next to the numbers).

Usage: python benchmarks/sweep.py [--designs N] [--quick]
(N = 1,000,000 by default; --quick: N = 20,000 and short timings, well under a minute.)

1. The gauge: the batched path against a plain loop of ``pin.rnea``, on the same work. The
   shipped sweep's design (BBCPD), its motion set and its two servo choices; designs that vary
   the pose module's mass (0.2 .. 1.16 kg). The loop sets each design's body inertias, calls
   ``pin.rnea`` at every row of the evaluator's sample set (every row the metrics use: the
   motion's time grid, its quadrature nodes and end posture, the holding-posture grid) and
   reduces the torques with numpy, densely. The batched side is ``Evaluator.__call__`` then
   ``finish_metrics``. Both sides run one thread (BLAS and OpenMP are pinned to one thread at
   the top of this file, before numpy is imported), so the ratio is per core. The two sides
   are *interleaved* (loop, batched, loop, batched, ... each side's best rate kept) so that a
   change of the machine's speed during the run (another process, the CPU clock) hits both
   sides alike instead of one; then the same gauge runs again beside one CPU-bound burner
   process per core (the gauge shares its core with one), and the two ratios should agree (a ratio that moves under load is not a ratio).
2. The big sweep in a fresh process: the shipped sweep rewritten to 100 tilt heights (the
   kinematic axis: 100 variants, each its own regressor) x N/100 pose-module masses, two servo
   choices, its table written as Parquet. Wall time, designs per second, and the peak memory of
   the process and its pool (the workers are grandchildren, through the forkserver): the
   largest simultaneous sum of VmRSS over the process tree, and the sum of each process's
   VmHWM. Then a row-for-row check of random rows against the plain per-design truth
   (``tests/_rnea_truth.py``: the design rebuilt, its own model, a loop of ``pin.rnea``).
3. The physical floor: this machine's single-thread GEMM speed and memory bandwidth, and what
   the big sweep would take at best as a dense product of every sample (on both cores) and as
   the bytes of its table: the sweep's wall time over each.
4. The envelope check of the shipped BBCPD in a fresh process, with no Monte Carlo samples and
   with 10,000, so the difference is what the samples cost; and the same without its
   ``[requirements.gaze_error]`` table, whose camera Monte Carlo (its own 29 builds) dominates.
   In --quick mode only the runs without it (each run with it takes the better part of a minute).
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # one thread on both sides of the gauge: ratios per core

import argparse
import json
import math
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

ROOT = Path(__file__).resolve().parents[1]
STUDIES = ROOT / "studies"
TILT = "layout.tilt_axis_height_m"
MASS = "catalogue.pose_module.mass_kg"
MASS_RANGE_KG = (0.2, 1.16)
TILT_RANGE_M = (0.182, 0.30)
TILT_STEPS = 100
DWELL_S = 1.0  # the shipped sweep's rms_torque dwell
CORES = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def settings(quick: bool, designs: int | None) -> dict:
    if quick:
        return dict(designs=designs or 20_000, side_s=0.3, repeats=2, check_rows=50, mc_samples=1_000, with_gaze=False)
    return dict(designs=designs or 1_000_000, side_s=1.0, repeats=5, check_rows=1_000, mc_samples=10_000, with_gaze=True)


# ---------------------------------------------------------------------------------------------
# 1. The gauge
# ---------------------------------------------------------------------------------------------


class Gauge:
    """The same designs, evaluated by a plain ``pin.rnea`` loop and by the batched path."""

    def __init__(self, n_designs: int = 20_000):
        from headdesign.checks import ServoTerms, build_evaluator, load_sweep
        from headdesign.checks.motions import build_motions
        from headdesign.design import load_design
        from headdesign.dynamics import build_inertial_basis

        study = load_sweep(STUDIES / "sweep.toml")
        design = load_design(STUDIES / "designs/bbcpd.toml")
        basis = build_inertial_basis(design)
        self.head = basis.head
        self.motions = build_motions(study, basis.head)
        servo_sets = {s: {j: ServoTerms.from_model(s, m) for j in design.roles} for s, m in study.servos.items()}
        self.ev = build_evaluator(basis, self.motions, servo_sets, study.dt_s, posture_steps=41)
        # The designs: the pose modules' mass varied, as the sweep does it.
        self.mass_kg = np.linspace(*MASS_RANGE_KG, n_designs)
        self.mass_scale = np.ones((n_designs, len(basis.names)))
        self.mass_scale[:, basis.parts_of("pose_module")] = (self.mass_kg / design.get(MASS))[:, None]
        self.params = basis.dynamic_parameters(self.mass_scale)
        self._prepare_loop(servo_sets)

    # The loop side ------------------------------------------------------------------------

    def _prepare_loop(self, servo_sets: dict) -> None:
        """What the loop's reductions need that no design changes: which rows are which, and
        each servo's own torque and available torque at them."""
        ss = self.ev.samples
        self.q, self.v, self.a = ss.arrays()
        self.grid = np.concatenate(ss.grid)
        self.grid_motion = np.concatenate([np.full(len(g), i) for i, g in enumerate(ss.grid)])
        self.grid_t = ss.grid_t
        self.quad = np.concatenate([r for r, _ in ss.quadrature])
        self.quad_w = np.concatenate([w for _, w in ss.quadrature])
        self.dwell = np.array(ss.dwell)
        self.postures = np.asarray(ss.postures)
        self.duty_s = sum(ss.durations_s) + DWELL_S * len(ss.motions)
        joints = self.ev.joints  # model (velocity) order: the columns of pin.rnea's torques
        vg, ag = self.v[self.grid], self.a[self.grid]
        vq, aq = self.v[self.quad], self.a[self.quad]
        self.servos = {}
        for s, terms in servo_sets.items():
            t = [terms[j] for j in joints]
            col = lambda f: np.array([f(x) for x in t])  # noqa: E731  (nv,) per joint
            arm, visc, coul = col(lambda x: x.armature_kgm2), col(lambda x: x.viscous_Nms_rad), col(lambda x: x.coulomb_Nm)
            stall, w0, tmax = col(lambda x: x.stall_torque_Nm), col(lambda x: x.no_load_speed_rad_s), col(lambda x: x.max_torque_Nm)
            w = np.abs(vg)
            self.servos[s] = dict(
                own_grid=arm * ag + visc * vg + coul * np.sign(vg), own_quad=arm * aq + visc * vq + coul * np.sign(vq),
                motoring=np.minimum(stall * (1 - w / w0), tmax), braking=np.minimum(stall * (1 + w / w0), tmax),
                kt=col(lambda x: x.torque_per_amp_Nm_A), ke=col(lambda x: x.emf_Vs_rad), R=col(lambda x: x.resistance_ohm))

    def loop_design(self, n: int) -> dict:
        """Design ``n`` the plain way: its inertias into the model, ``pin.rnea`` at every row of
        the sample set, dense numpy reductions. ``{servo: {metric: (nv,) or float}}``."""
        from headdesign.dynamics import set_dynamic_parameters

        model, data = self.head.model, self.head.data
        set_dynamic_parameters(self.head, self.params[n])
        q, v, a = self.q, self.v, self.a
        tau = np.array([pin.rnea(model, data, q[k], v[k], a[k]) for k in range(len(q))])
        vg = v[self.grid]
        out = {}
        for s, c in self.servos.items():
            ts = tau[self.grid] + c["own_grid"]
            avail = np.where(ts * vg >= 0, c["motoring"], c["braking"])
            use = np.where(avail > 0, np.abs(ts) / np.where(avail > 0, avail, 1.0), np.inf)
            tq = tau[self.quad] + c["own_quad"]
            sq = self.quad_w @ tq**2 + DWELL_S * np.sum(tau[self.dwell] ** 2, axis=0)
            cur = ts / c["kt"]
            power = np.sum(np.maximum(cur**2 * c["R"] + c["ke"] * vg * cur, 0.0), axis=1)
            energy = np.array([np.trapezoid(power[self.grid_motion == m], t) for m, t in enumerate(self.grid_t)])
            hold = np.sum((tau[self.postures] / c["kt"]) ** 2 * c["R"], axis=1)
            out[s] = dict(peak_torque_Nm=np.abs(ts).max(axis=0), torque_speed_use=use.max(axis=0),
                          rms_torque_Nm=np.sqrt(sq / self.duty_s), holding_power_W=float(hold.max()), energy_J=energy)
        return out

    def loop_rate(self, min_s: float) -> float:
        """Designs per second of the loop, over designs spread across the mass range."""
        n, t0 = 0, time.perf_counter()
        stride = max(1, len(self.params) // 97)
        while True:
            self.loop_design((n * stride) % len(self.params))
            n += 1
            elapsed = time.perf_counter() - t0
            if elapsed >= min_s:
                return n / elapsed

    # The batched side ---------------------------------------------------------------------

    def batched(self, start: int, stop: int) -> dict:
        from headdesign.checks import finish_metrics

        return finish_metrics(self.ev(self.mass_scale[start:stop]), self.motions, DWELL_S)

    def batched_rate(self, min_s: float, chunk: int = 2_500) -> float:
        """Designs per second of the batched path, chunk after chunk of the designs."""
        n, t0 = 0, time.perf_counter()
        N = len(self.params)
        while True:
            start = n % N
            stop = min(start + chunk, N)
            self.batched(start, stop)
            n += stop - start
            elapsed = time.perf_counter() - t0
            if elapsed >= min_s:
                return n / elapsed

    def agreement(self, designs=(0, 7_000, 19_999)) -> float:
        """Worst relative difference between the two sides' metrics (floor: 1e-9 of the design's
        largest peak torque), so the gauge is known to compare the same work."""
        worst = 0.0
        for n in designs:
            n = min(n, len(self.params) - 1)
            loop = self.loop_design(n)
            fin = self.batched(n, n + 1)
            for s, m in loop.items():
                scale = float(np.max(m["peak_torque_Nm"]))
                for name in ("peak_torque_Nm", "torque_speed_use", "rms_torque_Nm"):
                    got = np.array([fin[s].value(name, j)[0] for j in self.ev.joints])
                    worst = max(worst, float(np.max(np.abs(got - m[name]) / np.maximum(np.abs(m[name]), scale))))
                hold = float(fin[s].value("holding_power_W")[0])
                worst = max(worst, abs(hold - m["holding_power_W"]) / max(abs(m["holding_power_W"]), 1e-300))
        return worst

    def interleaved(self, side_s: float, repeats: int) -> tuple[float, float]:
        """(best loop rate, best batched rate), designs/s, the sides run in turn."""
        loop, batch = [], []
        for _ in range(repeats):
            loop.append(self.loop_rate(side_s))
            batch.append(self.batched_rate(side_s))
        return max(loop), max(batch)


def run_gauge(cfg: dict) -> Gauge:
    g = Gauge()
    U = g.ev.regressor.U
    rows = len(g.q)
    print(f"1. Gauge, per core (one thread each side): BBCPD, the sweep's motion set and holding grid, "
          f"{rows:,} samples x {g.head.model.nv} joints per design ({U.shape[0]:,} x {U.shape[1]} regressor), "
          f"{len(g.servos)} servo choices; pose-module mass {MASS_RANGE_KG[0]}..{MASS_RANGE_KG[1]} kg")
    print(f"   same metrics on both sides: worst relative difference {g.agreement():.1e}")
    g.batched_rate(0.1)  # warm-up: first calls, caches
    g.loop_rate(0.1)
    ratios = []
    for label in ("idle", "under load"):
        # As many CPU-bound burners as cores: the gauge then shares its core with one.
        burners = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(CORES)] if label == "under load" else []
        try:
            loop, batch = g.interleaved(cfg["side_s"], cfg["repeats"])
        finally:
            for b in burners:
                b.kill()
                b.wait()
        ratios.append(batch / loop)
        if not burners:
            g.idle_batched_rate = batch
        where = f"beside {CORES} CPU-bound burner processes, one per core" if burners else "machine as it is"
        print(f"   {label} ({where}; interleaved, best of {cfg['repeats']} each, >= {cfg['side_s']} s a side):")
        print(f"     loop of pin.rnea + numpy      : {loop:12,.0f} designs/s")
        print(f"     batched (ev + finish_metrics) : {batch:12,.0f} designs/s")
        print(f"     ratio batched / loop          : {batch / loop:12,.0f}x  (target >= 300x)")
    change = abs(ratios[1] - ratios[0]) / ratios[0]
    print(f"   ratio under load vs idle: {100 * change:.1f} % apart  (target < 30 %)")
    return g


# ---------------------------------------------------------------------------------------------
# Fresh processes and their memory
# ---------------------------------------------------------------------------------------------


def process_tree(root: int) -> list[int]:
    """``root`` and every process descended from it (from the ppid field of /proc/*/stat)."""
    children: dict[int, list[int]] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()  # the name in (...) may hold spaces
        except (OSError, IndexError):
            continue
        children.setdefault(int(fields[1]), []).append(int(stat.parent.name))
    tree, todo = [], [root]
    while todo:
        pid = todo.pop()
        tree.append(pid)
        todo += children.get(pid, [])
    return tree


def memory_kib(pid: int) -> tuple[int, int]:
    """(VmRSS, VmHWM) of a process in KiB; (0, 0) if it is gone."""
    rss = hwm = 0
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                rss = int(line.split()[1])
            elif line.startswith("VmHWM:"):
                hwm = int(line.split()[1])
    except OSError:
        pass
    return rss, hwm


def in_fresh_process(code: str, tmp: Path, name: str, args=()) -> tuple[dict, float, float]:
    """Run ``code`` (it must leave a dict in ``result``) as a script of its own in a fresh
    interpreter (under ``if __name__ == "__main__":``: the pool's forkserver imports the main
    module), sampling its process tree every 0.1 s. Returns (result, largest simultaneous sum
    of VmRSS, sum of each process's VmHWM), MiB."""
    script = tmp / f"{name}.py"
    script.write_text("import json, sys, time\n\n"
                      "if __name__ == \"__main__\":\n"
                      "    t0 = time.perf_counter()\n"
                      f"{textwrap.indent(textwrap.dedent(code).strip(), '    ')}\n"
                      "    result[\"wall_s\"] = time.perf_counter() - t0\n"
                      "    print(\"RESULT\", json.dumps(result))\n")
    out, err = tmp / f"{name}.out", tmp / f"{name}.err"
    with open(out, "w") as fo, open(err, "w") as fe:
        proc = subprocess.Popen([sys.executable, str(script), *map(str, args)], stdout=fo, stderr=fe, cwd=ROOT)
        peak_rss, hwm = 0, {}  # hwm: {pid: its VmHWM}, every process of the tree ever seen
        while proc.poll() is None:
            total = 0
            for pid in process_tree(proc.pid):
                rss, high = memory_kib(pid)
                total += rss
                hwm[pid] = max(hwm.get(pid, 0), high)
            peak_rss = max(peak_rss, total)
            time.sleep(0.1)
    if proc.returncode != 0:
        raise RuntimeError(f"{name} failed ({proc.returncode}):\n{err.read_text()[-3000:]}")
    line = [x for x in out.read_text().splitlines() if x.startswith("RESULT ")][-1]
    result = json.loads(line[len("RESULT "):])
    result["processes"] = len(hwm)
    result["largest_hwm_mib"] = max(hwm.values(), default=0) / 1024
    return result, peak_rss / 1024, sum(hwm.values()) / 1024


def absolute_paths(text: str) -> str:
    """A study file's paths into studies/ made absolute (the copy lives outside the checkout)."""
    s = STUDIES.as_posix()
    for key in ("design = ", "file = ", "tuning = "):
        for folder in ("designs/", "gains/"):
            text = text.replace(f'{key}"{folder}', f'{key}"{s}/{folder}')
    return text.replace('"servos/', f'"{s}/servos/')


def replaced(text: str, old: str, new: str) -> str:
    if old not in text:
        raise RuntimeError(f"the shipped study file changed: {old!r} not found")
    return text.replace(old, new)


# ---------------------------------------------------------------------------------------------
# 2. The big sweep
# ---------------------------------------------------------------------------------------------

SWEEP_CHILD = """
from headdesign.checks import load_sweep, run_sweep

res = run_sweep(load_sweep(sys.argv[1]), progress=False, out=sys.argv[2])
result = dict(points=res.n_points, rows=res.rows, variants=res.variants, servos=list(res.servos),
              regressor_shape=list(res.regressor_shape), skipped=res.n_skipped,
              feasible={s: f for s, (n, f) in res.counts.items()})
"""


def run_big_sweep(cfg: dict, tmp: Path) -> dict:
    n_mass = max(1, cfg["designs"] // TILT_STEPS)
    text = (STUDIES / "sweep.toml").read_text()
    text = replaced(text, "start = 0.182\nstop = 0.332\nnum = 31",
                    f"start = {TILT_RANGE_M[0]}\nstop = {TILT_RANGE_M[1]:.2f}\nnum = {TILT_STEPS}")
    text = replaced(text, "start = 0.2\nstop = 1.2\nnum = 41", f"start = {MASS_RANGE_KG[0]}\nstop = {MASS_RANGE_KG[1]}\nnum = {n_mass}")
    study_path = tmp / "big_sweep.toml"
    study_path.write_text(absolute_paths(text))
    table = tmp / "big.parquet"
    res, rss, hwm = in_fresh_process(SWEEP_CHILD, tmp, "sweep", (study_path, table))
    wall = res["wall_s"]
    print(f"2. Big sweep, fresh process, {CORES} cores: {TILT_STEPS} tilt heights {TILT_RANGE_M[0]}..{TILT_RANGE_M[1]} m "
          f"x {n_mass:,} pose-module masses = {res['points']:,} designs, {len(res['servos'])} servo choices "
          f"({res['variants']} kinematic variants built, regressor {res['regressor_shape'][0]:,} x {res['regressor_shape'][2]})")
    print(f"   wall {wall:.1f} s, {res['points'] / wall:,.0f} designs/s")
    print(f"   peak memory of the process tree ({res['processes']} processes): {rss:,.0f} MiB largest simultaneous sum of VmRSS, "
          f"{hwm:,.0f} MiB sum of each process's VmHWM, "
          f"the largest process {res['largest_hwm_mib']:,.0f} MiB  (target < 1 GB)")
    print(f"   table: {res['rows']:,} rows ({res['skipped']:,} designs skipped), Parquet {table.stat().st_size / 2**20:,.1f} MiB")
    res.update(study=study_path, table=table, wall=wall)
    return res


def check_rows(cfg: dict, sweep: dict) -> None:
    """Random "ok" rows of the table against the plain truth of their design, rebuilt."""
    import pandas as pd

    sys.path.insert(0, str(ROOT / "tests"))
    from _rnea_truth import rnea_metrics

    from headdesign.checks import load_sweep
    from headdesign.checks.motions import build_motions
    from headdesign.design import load_design
    from headdesign.dynamics import build_head_model

    study = load_sweep(sweep["study"])
    base = load_design(study.design)
    joints = tuple(base.roles)
    torque_cols = [f"{k}.{j}" for k in ("peak_torque_Nm", "rms_torque_Nm") for j in joints]
    use_cols = [f"torque_speed_use.{j}" for j in joints]
    df = pd.read_parquet(sweep["table"], columns=["point", "servo", "status", TILT, MASS, *torque_cols, *use_cols, "holding_power_W"])
    ok = np.flatnonzero((df["status"] == "ok").to_numpy())
    rng = np.random.default_rng(0)
    picked = np.sort(rng.choice(ok, size=min(cfg["check_rows"], ok.size), replace=False))
    motions_at: dict = {}  # per tilt height: its motions (built on that variant's model)
    truth_of: dict = {}  # per design point: the truth of every servo choice
    worst, worst_at = 0.0, ""
    by_kind = {"torque": 0.0, "use": 0.0, "holding": 0.0}
    t0 = time.perf_counter()
    for i in picked:
        row = df.iloc[i]
        h, m, servo = float(row[TILT]), float(row[MASS]), str(row["servo"])
        if h not in motions_at:
            motions_at[h] = build_motions(study, build_head_model(base.with_values({TILT: h})))
        if int(row["point"]) not in truth_of:
            head = build_head_model(base.with_values({TILT: h, MASS: m}))
            truth_of[int(row["point"])] = rnea_metrics(head, motions_at[h], study.servos, study.dt_s, dwell_s=DWELL_S)
        truth = truth_of[int(row["point"])][servo]
        # Each value within 1e-9 of the truth, or of its row's scale: a joint the motion does
        # not load has round-off torques (the row's largest peak torque is the torque floor's
        # scale, its largest torque-speed use the use's).
        torque_scale = max(float(row[c]) for c in torque_cols if c.startswith("peak"))
        use_scale = max(float(row[c]) for c in use_cols)
        for cols, scale, kind in ((torque_cols, torque_scale, "torque"), (use_cols, use_scale, "use"),
                                  (["holding_power_W"], 0.0, "holding")):
            for c in cols:
                d = abs(float(row[c]) - truth[c]) / max(abs(truth[c]), scale, 1e-300)
                by_kind[kind] = max(by_kind[kind], d)
                if d > worst:
                    worst, worst_at = d, f"{c} at {TILT} = {h:.4g}, {MASS} = {m:.4g}, {servo}"
    elapsed = time.perf_counter() - t0
    print(f"   row-for-row against the plain pin.rnea truth of each design (rebuilt): {picked.size:,} random ok rows "
          f"({len(truth_of)} designs, {len(motions_at)} tilt heights) in {elapsed:.1f} s")
    print(f"   worst relative difference {worst:.1e}  (target <= 1e-9; |row - truth| / max(|truth|, the row's scale): "
          f"within 1e-9 relative or an absolute floor of 1e-9 x the scale)")
    print(f"     worst at {worst_at or 'none'}")
    print(f"     by kind: torques {by_kind['torque']:.1e}, torque-speed use {by_kind['use']:.1e}, "
          f"holding power {by_kind['holding']:.1e}")


# ---------------------------------------------------------------------------------------------
# 3. The physical floor
# ---------------------------------------------------------------------------------------------


def machine_speed() -> tuple[float, float]:
    """(single-thread GFLOP/s of a 2000 x 2000 float64 matmul, memory bandwidth GB/s of a
    256 MiB copy counting bytes read and written), best of 3 each."""
    rng = np.random.default_rng(0)
    A, B = rng.standard_normal((2000, 2000)), rng.standard_normal((2000, 2000))
    C = np.empty((2000, 2000))
    best = math.inf
    for _ in range(3):
        t0 = time.perf_counter()
        np.matmul(A, B, out=C)
        best = min(best, time.perf_counter() - t0)
    gflops = 2 * 2000**3 / best / 1e9
    src = np.ones(256 * 2**20 // 8)
    dst = np.zeros_like(src)
    best = math.inf
    for _ in range(3):
        t0 = time.perf_counter()
        np.copyto(dst, src)
        best = min(best, time.perf_counter() - t0)
    return gflops, 2 * src.nbytes / best / 1e9


def physical_floor(sweep: dict, gauge: Gauge) -> None:
    from headdesign.checks.sweep_table import bytes_per_row

    gflops, gbs = machine_speed()
    U = gauge.ev.regressor.U
    gemm_s = sweep["points"] * 2 * U.shape[0] * U.shape[1] / (gflops * 1e9) / CORES
    row_bytes = bytes_per_row((TILT, MASS), tuple(gauge.ev.joints), "parquet")
    table_s = sweep["rows"] * row_bytes / (gbs * 1e9)
    wall = sweep["wall"]
    print(f"3. Physical floor: {gflops:.1f} GFLOP/s single-thread (2000 x 2000 float64 matmul), "
          f"{gbs:.1f} GB/s memory bandwidth (256 MiB copy, read + written), best of 3 each")
    print(f"   dense GEMM floor : {gemm_s:8.3g} s  ({sweep['points']:,} designs x 2 x {U.shape[0]:,} x {U.shape[1]} flops "
          f"on {CORES} cores); sweep wall / floor = {wall / gemm_s:,.1f}")
    print(f"   table floor      : {table_s:8.3g} s  ({sweep['rows']:,} rows x {row_bytes} B); sweep wall / floor = {wall / table_s:,.0f}")
    floor_rate = gflops * 1e9 / (2 * U.shape[0] * U.shape[1])
    rate = getattr(gauge, "idle_batched_rate", None)
    if rate:
        print(f"   per core, the reduction alone: {rate:,.0f} designs/s (the gauge's batched side, idle) against "
              f"{floor_rate:,.0f} designs/s for the dense product of every sample alone, metrics not counted "
              f"(floor rate / reduction rate = {floor_rate / rate:.2f}; below 1 would mean the pruning does less than that product)")
    print("   the sweep's wall also holds what no floor counts: each of its variants built (model, motions, clearance along "
          "them, regressor), the table encoded and written")


# ---------------------------------------------------------------------------------------------
# 4. The envelope
# ---------------------------------------------------------------------------------------------

ENVELOPE_CHILD = """
from headdesign.checks import load_envelope, run_envelope

res = run_envelope(load_envelope(sys.argv[1]), samples=int(sys.argv[2]), progress=False)
result = dict(passed=bool(res.passed))
"""


def without_table(text: str, header: str) -> str:
    """``text`` (TOML) without the table ``header`` and its lines, up to the next table."""
    out, skipping = [], False
    for line in text.splitlines(keepends=True):
        if line.startswith("["):
            skipping = line.split("#", 1)[0].strip() == header
        if not skipping:
            out.append(line)
    if len(out) == len(text.splitlines()):
        raise RuntimeError(f"the shipped envelope file has no {header} table")
    return "".join(out)


def run_envelopes(cfg: dict, tmp: Path) -> None:
    shipped = STUDIES / "envelope.toml"
    no_gaze = tmp / "envelope_no_gaze.toml"
    no_gaze.write_text(absolute_paths(without_table(shipped.read_text(), "[requirements.gaze_error]")))
    S = cfg["mc_samples"]
    print(f"4. Envelope check of the shipped BBCPD, fresh process, {CORES} cores (wall includes imports; the shipped gains are checked, not tuned):")
    cases = ([("shipped envelope.toml", shipped)] if cfg["with_gaze"] else []) + [("without [requirements.gaze_error]", no_gaze)]
    for label, path in cases:
        walls = {}
        for n in (0, S):
            res, rss, _ = in_fresh_process(ENVELOPE_CHILD, tmp, f"envelope_{n}", (path, n))
            walls[n] = res["wall_s"]
            print(f"   {label:<34} {n:>6,} MC samples: {res['wall_s']:6.1f} s wall, {rss:5,.0f} MiB peak RSS "
                  f"({'passed' if res['passed'] else 'FAILED'})")
        print(f"   {label:<34} what the {S:,} samples cost: {walls[S] - walls[0]:6.1f} s  (target: under 5 s for 10,000)")
    if not cfg["with_gaze"]:
        print("   (--quick: the shipped file, with its 29-build camera Monte Carlo, is not run: about a minute a run)")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--designs", type=int, default=None, help="designs of the big sweep (default 1,000,000; --quick 20,000)")
    ap.add_argument("--quick", action="store_true", help="a small sweep and short timings")
    cfg = settings(**vars(ap.parse_args()))
    t0 = time.perf_counter()
    gauge = run_gauge(cfg)
    with tempfile.TemporaryDirectory(prefix="headdesign-bench-") as tmp:
        tmp = Path(tmp)
        sweep = run_big_sweep(cfg, tmp)
        check_rows(cfg, sweep)
        physical_floor(sweep, gauge)
        run_envelopes(cfg, tmp)
    print(f"(benchmark: {time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
