"""How long PID tuning and the Fig. 12 fit take, and what they give.

Times ``tuned_gains`` on studies/pid.toml and studies/pid_low_cog.toml (the per-process
tuning cache cleared before each) and ``run_fig12`` on studies/fig12.toml; prints the seconds
(wall and this process's CPU time, the steadier figure on a shared machine),
the tuned gains and the fitted parameters. With ``--save FILE`` the results are written as
JSON; with ``--compare FILE`` they are compared with a saved run (largest relative difference).

Usage: python benchmarks/tuning_speed.py [--only pid|pid_low_cog|fig12 ...] [--save F] [--compare F]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run_pid(name: str) -> dict:
    from headdesign.servo import pid_study

    pid_study._TUNING_CACHE.clear()
    study = pid_study.load_pid(ROOT / "studies" / f"{name}.toml")
    t0, c0 = time.perf_counter(), time.process_time()
    out = pid_study.tuned_gains(study)
    dt, dc = time.perf_counter() - t0, time.process_time() - c0
    return {"seconds": dt, "cpu_seconds": dc, "gains": {j: [g.kp, g.ki, g.kd] for j, (g, _, _) in out.items()}}


def run_fig12() -> dict:
    from headdesign.checks import load_study, run_fig12 as fit

    study = load_study(ROOT / "studies" / "fig12.toml")
    t0, c0 = time.perf_counter(), time.process_time()
    res = fit(study)
    dt, dc = time.perf_counter() - t0, time.process_time() - c0
    return {"seconds": dt, "cpu_seconds": dc, "parameters": {p["label"]: p["value"] for p in res.fit["parameters"]},
            "max_abs_relative_error": res.fit["max_abs_relative_error"], "evaluations": res.fit["evaluations"]}


def _numbers(d, prefix=""):
    """Flatten the result numbers (not the timings) to {path: float}."""
    out = {}
    for k, v in d.items():
        if k in ("seconds", "cpu_seconds"):
            continue
        p = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_numbers(v, p + "."))
        elif isinstance(v, list):
            out.update({f"{p}[{i}]": float(x) for i, x in enumerate(v)})
        else:
            out[p] = float(v)
    return out


def compare(now: dict, before: dict) -> float:
    a, b = _numbers(now), _numbers(before)
    worst = 0.0
    for k in sorted(set(a) & set(b)):
        x, y = a[k], b[k]
        rel = 0.0 if x == y else abs(x - y) / max(abs(x), abs(y), 1e-300)
        worst = max(worst, rel)
        if rel:
            print(f"  {k}: {x!r} vs {y!r} (rel {rel:.3g})")
    missing = sorted(set(b) ^ set(a))
    if missing:
        print(f"  not in both: {missing}")
    print(f"largest relative difference: {worst:.3g} over {len(set(a) & set(b))} numbers")
    return worst


def main():
    # Imported before the clocks start (python-control ~1 s, yourdfpy/trimesh ~0.5 s): one-off
    # costs of a process, no part of the work timed here.
    import control  # noqa: F401
    import yourdfpy  # noqa: F401

    ap = argparse.ArgumentParser()
    ap.add_argument("--only", nargs="*", choices=("pid", "pid_low_cog", "fig12"), default=("pid", "pid_low_cog", "fig12"))
    ap.add_argument("--save")
    ap.add_argument("--compare")
    a = ap.parse_args()
    res = {}
    for name in a.only:
        res[name] = run_fig12() if name == "fig12" else run_pid(name)
        r = res[name]
        print(f"{name}: {r['seconds']:.2f} s wall, {r['cpu_seconds']:.2f} s CPU")
        for k, v in (r.get("gains") or r.get("parameters")).items():
            print(f"  {k}: {v!r}")
        if "max_abs_relative_error" in r:
            print(f"  max_abs_relative_error: {r['max_abs_relative_error']!r}")
    if a.save:
        Path(a.save).write_text(json.dumps(res, indent=1))
    if a.compare:
        before = json.loads(Path(a.compare).read_text())
        compare({k: v for k, v in res.items()}, {k: before[k] for k in res if k in before})
        for k in res:
            for t in ("seconds", "cpu_seconds"):
                if k in before and t in before[k]:
                    print(f"{k} {t}: {before[k][t]:.2f} -> {res[k][t]:.2f} ({before[k][t] / res[k][t]:.2f}x)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
