"""Speed of the regressor-batched torques, and the cost of a big sweep and Monte Carlo check,
measured in one run on this machine.

1. Torque samples per second on the same work (N designs of the BBCPD with varied parts, along
   the Fig. 12 run on its 1 ms grid): a Python loop of ``pin.rnea`` (set the design's body
   inertias, then one call per sample) against the batched path (regressor built once, the
   designs' parameters, one product per chunk). Prints both and their ratio (target >= 100x).
2. Wall time and peak memory (max RSS of the process and its workers) of a 100,000-design
   sweep over the Fig. 12 run, and of a 10,000-sample Monte Carlo envelope check of the shipped
   BBCPD (with and without the 10,000 samples, to show what the tuning costs), each in a fresh
   process. Usage: python benchmarks/sweep.py [--quick]
"""

from __future__ import annotations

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


def torque_rates(n_loop: int = 40, n_batch: int = 20000):
    from headdesign.design import load_design
    from headdesign.dynamics import build_inertial_basis, build_ramp_cruise, build_regressor, set_dynamic_parameters

    d = load_design(ROOT / "studies/designs/bbcpd.toml")
    basis = build_inertial_basis(d)
    head = basis.head
    traj = build_ramp_cruise("tilt", math.pi / 3, 0.5, math.radians(90), joints=head.joint_names)
    t = traj.sample_times(1e-3)
    q, v, a = traj.q(t), traj.v(t), traj.a(t)
    K = len(t)
    rng = np.random.default_rng(0)
    P = len(basis.names)
    scale = rng.uniform(0.9, 1.1, (n_batch, P))
    offset = rng.uniform(-2e-3, 2e-3, (n_batch, P, 3))

    # The loop: per design, write its inertias, then RNEA at every sample.
    params_loop = basis.dynamic_parameters(scale[:n_loop], offset[:n_loop])
    tau_loop = np.empty((n_loop, K, head.model.nv))
    t0 = time.perf_counter()
    for n in range(n_loop):
        set_dynamic_parameters(head, params_loop[n])
        for k in range(K):
            tau_loop[n, k] = pin.rnea(head.model, head.data, q[k], v[k], a[k])
    t_loop = time.perf_counter() - t0

    # The batched path, everything included: regressor and its factorisation, the designs'
    # parameters, the products (chunks of 250 designs into one reused buffer, as a sweep
    # reduces each chunk before the next).
    chunk = 250
    t0 = time.perf_counter()
    reg = build_regressor(head, q, v, a)
    buf = np.empty((reg.U.shape[0], chunk))
    first = None
    for i in range(0, n_batch, chunk):
        tau = reg.torques(basis.dynamic_parameters(scale[i:i + chunk], offset[i:i + chunk]), out=buf)
        if first is None:
            first = tau[:, :, :n_loop].transpose(2, 0, 1).copy()
    t_batch = time.perf_counter() - t0
    err = float(np.abs(first - tau_loop).max())
    loop_rate = n_loop * K / t_loop
    batch_rate = n_batch * K / t_batch
    return K, loop_rate, batch_rate, err, reg


def in_fresh_process(code: str) -> tuple[float, float, str]:
    """(wall s, peak RSS MiB of the process and its children, its last output line)."""
    wrapper = textwrap.dedent(f"""
        import resource, time, sys
        t0 = time.perf_counter()
        {textwrap.indent(textwrap.dedent(code), '        ').strip()}
        wall = time.perf_counter() - t0
        rss = max(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)
        print(f"RESULT {{wall}} {{rss / 1024}} {{note}}")
    """)
    out = subprocess.run([sys.executable, "-c", wrapper], capture_output=True, text=True, cwd=ROOT, check=True).stdout
    line = [x for x in out.splitlines() if x.startswith("RESULT")][-1].split(" ", 3)
    return float(line[1]), float(line[2]), line[3]


def main():
    quick = "--quick" in sys.argv
    K, loop_rate, batch_rate, err, reg = torque_rates(n_batch=4000 if quick else 20000)
    print(f"Fig. 12 run, 1 ms grid: {K} samples x 3 joints per design; regressor rank {reg.rank} of {reg.columns.size} "
          f"non-zero of 30 inertial parameters")
    print(f"loop of pin.rnea           : {loop_rate:14,.0f} torque samples/s")
    print(f"regressor-batched          : {batch_rate:14,.0f} torque samples/s  (max |difference| {err:.1e} N·m)")
    print(f"ratio batched / loop       : {batch_rate / loop_rate:14.0f}x  (target >= 100x)")

    n_h, n_m = (20, 100) if quick else (100, 1000)
    # The temporary sweep file lives outside the checkout; its paths point back into studies/.
    studies = (ROOT / "studies").as_posix()
    with tempfile.TemporaryDirectory(prefix="headdesign-bench-") as tmp:
        text = (ROOT / "studies/sweep.toml").read_text()
        text = text.replace("start = 0.182\nstop = 0.332\nnum = 31", f"start = 0.182\nstop = 0.30\nnum = {n_h}")
        text = text.replace("start = 0.2\nstop = 1.2\nnum = 41", f"start = 0.2\nstop = 1.16\nnum = {n_m}")
        text = text.replace('design = "designs/bbcpd.toml"', f'design = "{studies}/designs/bbcpd.toml"').replace('"servos/', f'"{studies}/servos/')
        sweep = Path(tmp) / "big_sweep.toml"
        sweep.write_text(text)
        wall, rss, note = in_fresh_process(f"""
            from headdesign.checks import load_sweep, run_sweep
            res = run_sweep(load_sweep({str(sweep)!r}), progress=False)
            note = f"{{res.n_points}} designs x {{len(res.servos)}} servo choices, {{res.variants}} kinematic variants"
        """)
    print(f"sweep, {n_h * n_m:,} designs        : {wall:8.1f} s wall, {rss:7.0f} MiB peak RSS  ({note})")
    n_mc = 1000 if quick else 10000
    for n in (0, n_mc):
        wall, rss, note = in_fresh_process(f"""
            from headdesign.checks import load_envelope, run_envelope
            res = run_envelope(load_envelope({(ROOT / "studies/envelope.toml").as_posix()!r}), samples={n}, progress=False)
            note = "passed" if res.passed else "FAILED"
        """)
        label = f"envelope, {n:,} MC samples" if n else "envelope, nominal only  "
        print(f"{label:<27}: {wall:8.1f} s wall, {rss:7.0f} MiB peak RSS  (BBCPD {note}; includes tuning its 3 servos)")


if __name__ == "__main__":
    main()
