"""The memory estimates that refuse a run too big for the machine, against what runs take.

Runs the shipped sweep at two grid sizes (in-process, so one process holds everything) and the
shipped envelope at two sample counts, each in its own process, reads each process's peak
resident memory, and prints next to the estimates the code uses: for the sweep, the memory
beyond the import baseline at each size (it must not grow with the grid: the table streams to
disk) against the estimate of the grid's coordinates and the window of tasks
(``sweep_file.grid_memory_bytes``); for the envelope, the measured memory per Monte Carlo
sample (the slope between the two runs) and the estimate. An estimate within a factor of ~2
either way refuses what it should without refusing what fits.

Usage::

    python benchmarks/memory.py
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

PROBE = """
import resource, sys
from headdesign.cli import main
rc = main(sys.argv[1:])
print("PEAK_KB", resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, "RC", rc)
"""


def peak_kb(argv: list[str], cwd: Path) -> int:
    r = subprocess.run([sys.executable, "-c", PROBE, *argv], cwd=cwd, capture_output=True, text=True)
    line = [x for x in r.stdout.splitlines() if x.startswith("PEAK_KB")]
    if not line:
        raise SystemExit(f"headdesign {' '.join(argv)} failed:\n{r.stderr[-2000:]}")
    return int(line[0].split()[1])


def main() -> int:
    from headdesign.checks import load_study
    from headdesign.checks.envelope import memory_estimate_bytes
    from headdesign.checks.metrics import ServoTerms, build_evaluator
    from headdesign.checks.motions import build_motions
    from headdesign.checks.sweep_file import grid_memory_bytes
    from headdesign.design import load_design
    from headdesign.dynamics import build_inertial_basis

    with tempfile.TemporaryDirectory(prefix="headdesign-memory-") as tmp:
        work = Path(tmp)
        shutil.copytree(ROOT / "studies", work / "studies")
        sweep = (work / "studies" / "sweep.toml").read_text(encoding="utf-8")
        base = peak_kb(["sweep", str(work / "studies" / "sweep.toml"), "-o", "refused.xlsx"], work)  # loads the study, then bad input
        for num in (11, 4001):
            p = work / "studies" / f"sweep_{num}.toml"
            p.write_text(sweep.replace("num = 41", f"num = {num}"), encoding="utf-8")
            kb = peak_kb(["sweep", str(p), "-o", str(work / f"s{num}.parquet"), "--workers", "1", "-q"], work)
            est = grid_memory_bytes([(31, False), (num, True)], 1)
            print(f"sweep: {31 * num:,} points: peak RSS {kb / 1024:.0f} MiB, {(kb - base) / 1024:.0f} MiB above the "
                  f"{base / 1024:.0f} MiB of starting the command; estimate {est / 2**20:.0f} MiB; "
                  f"estimate/measured {est / max(1, (kb - base) * 1024):.2f}")

        env = work / "studies" / "envelope.toml"
        runs = {n: peak_kb(["envelope", str(env), "--samples", str(n), "--workers", "1", "-q"], work) for n in (200, 6200)}
        (s1, e1), (s2, e2) = sorted(runs.items())
        per_sample = (e2 - e1) * 1024 / (s2 - s1)
        study = load_study(env)
        entry = next(iter(study.designs.values()))
        basis = build_inertial_basis(load_design(entry.file))
        motions = build_motions(study, basis.head)
        terms = {j: ServoTerms.from_model(s, study.servos[s]) for j, s in entry.servos.items()}
        ev = build_evaluator(basis, motions, {"servos": terms}, study.dt_s)
        est = memory_estimate_bytes(ev, basis, study.tolerances, 1000) / 1001
        print(f"envelope: {s1} samples {e1 / 1024:.0f} MiB, {s2} samples {e2 / 1024:.0f} MiB peak RSS")
        print(f"  measured {per_sample:,.0f} B per sample; estimate {est:,.0f} B; estimate/measured {est / per_sample:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
