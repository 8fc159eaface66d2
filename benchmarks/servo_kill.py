"""Kill the export at a random byte on a faulty bus and recover, 200 times (or ``--runs N``):
prints the tally of ``tests/_servo_kill.py`` — servos mixed after the power cycle, unlocked
after recovery, claims the servos' EEPROM does not hold, servos in doubt no journal names
(targets: 0 each). ``tests/test_servo_kill.py`` runs a smaller number of the same runs.

Usage::

    python benchmarks/servo_kill.py [--runs 200] [--seed 2026]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from _servo_kill import kill_runs  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=200)
    ap.add_argument("--seed", type=int, default=2026)
    args = ap.parse_args()
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory() as tmp:
        tally = kill_runs(args.runs, Path(tmp), seed=args.seed, faults=True, log=lambda s: print(s, flush=True))
    print(f"servo kill benchmark ({args.runs} runs, seed {args.seed}, {time.monotonic() - t0:.0f} s): {json.dumps(tally)}")
    bad = tally["mixed"] + tally["unlocked"] + tally["false_claims"] + tally["journal_lost"] + tally["stuck"]
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
