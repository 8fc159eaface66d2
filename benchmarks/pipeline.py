"""How long the main job and the test suite take on this machine, measured in one run each.

Usage::

    python benchmarks/pipeline.py            # both
    python benchmarks/pipeline.py --run      # `headdesign run` only
    python benchmarks/pipeline.py --tests    # the README's test command only

``--run`` copies ``studies/`` to a fresh folder outside the checkout and runs the installed
``headdesign run`` there (the console script beside this Python), as a user does; it prints the
time of every stage and study from the command's closing table (URDFs, each study in its worker,
the studies' wall time, the report's sections and figures) and the total wall time against the
target of 90 s.

``--tests`` clones the checkout's HEAD into a fresh folder and runs ``.ci/run`` there (a fresh
venv, ``pip install -e ".[test]"``, then the README's test command): it prints the install's
time, pytest's own (install excluded) against the target of 8 minutes, and the 20 slowest
tests pytest lists (``--durations=20``, in the suite's options).

Both print the load average before they start: a measurement on a busy machine says so.
Commit first: ``--tests`` measures HEAD, not the working tree.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RUN_TARGET_S = 90.0
TEST_TARGET_S = 8 * 60.0


def _load() -> str:
    one, five, _ = os.getloadavg()
    return f"load average {one:.2f} (1 min), {five:.2f} (5 min) on {os.cpu_count()} CPUs"


def measure_run() -> float:
    """``headdesign run`` in a copy of studies/ outside the checkout; returns the wall seconds."""
    exe = Path(sys.executable).with_name("headdesign")
    print(f"headdesign run — {_load()}")
    with tempfile.TemporaryDirectory(prefix="headdesign-bench-") as tmp:
        shutil.copytree(ROOT / "studies", Path(tmp) / "studies")
        t = time.perf_counter()
        r = subprocess.run([str(exe), "run"], cwd=tmp, capture_output=True, text=True, env={**os.environ, "MPLBACKEND": "Agg"})
        wall = time.perf_counter() - t
    if r.returncode != 0:
        raise SystemExit(f"headdesign run exited {r.returncode}:\n{r.stderr[-2000:]}")
    lines = r.stdout.splitlines()
    head = next(k for k, line in enumerate(lines) if line.split()[:3] == ["study", "s", "result"])
    print("\n".join(lines[head:]))
    print(f"\nwall time of the command (imports included): {wall:.1f} s — {wall / RUN_TARGET_S:.2f} of the {RUN_TARGET_S:.0f} s target")
    return wall


def measure_tests() -> float:
    """``.ci/run`` in a fresh clone of HEAD; returns pytest's own seconds."""
    print(f"the README's test command (.ci/run in a fresh clone of HEAD) — {_load()}")
    with tempfile.TemporaryDirectory(prefix="headdesign-bench-") as tmp:
        clone = Path(tmp) / "p"
        subprocess.run(["git", "clone", "-q", str(ROOT), str(clone)], check=True)
        t = time.perf_counter()
        r = subprocess.run(["bash", ".ci/run"], cwd=clone, capture_output=True, text=True)
        total = time.perf_counter() - t
    out = r.stdout
    m = re.search(r"=+ (.*?) in ([\d.]+)s(?: \([\d:]+\))? =+\s*$", out.strip().splitlines()[-1]) if out.strip() else None
    if r.returncode != 0 or not m:
        raise SystemExit(f".ci/run exited {r.returncode}:\n{out[-3000:]}\n{r.stderr[-2000:]}")
    pytest_s = float(m.group(2))
    slowest = out[out.find("slowest 20 durations"):].split("\n=")[0] if "slowest 20 durations" in out else "(no durations)"
    print(slowest.strip())
    print(f"\n{m.group(1)}")
    print(f"install {total - pytest_s:.0f} s; pytest {pytest_s:.0f} s = {pytest_s / 60:.1f} min — {pytest_s / TEST_TARGET_S:.2f} of the "
          f"{TEST_TARGET_S / 60:.0f} min target")
    return pytest_s


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run", action="store_true", help="time `headdesign run` only")
    ap.add_argument("--tests", action="store_true", help="time the README's test command only")
    args = ap.parse_args()
    both = not (args.run or args.tests)
    if args.run or both:
        measure_run()
    if args.tests or both:
        if both:
            print()
        measure_tests()
    return 0


if __name__ == "__main__":
    sys.exit(main())
