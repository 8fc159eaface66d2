"""Kill the export at any byte, on a bus with faults, and recover (``tests/_servo_kill.py``).

The test runs ``HEADDESIGN_KILL_RUNS`` (default 30) runs; ``benchmarks/servo_kill.py`` runs 200
and prints the tally. Targets: 0 servos mixed after the power cycle, 0 unlocked after
recovery, 0 claims the servo's EEPROM does not hold, 0 servos in doubt that no journal names.
"""

from __future__ import annotations

import json
import os

from _servo_kill import kill_runs

RUNS = int(os.environ.get("HEADDESIGN_KILL_RUNS", "30"))


def test_an_export_killed_at_any_byte_on_a_faulty_bus_is_recovered_whole(tmp_path, capsys):
    lines = []
    tally = kill_runs(RUNS, tmp_path, seed=2026, faults=True, log=lines.append)
    with capsys.disabled():
        print(f"\nkill test ({RUNS} runs): {json.dumps(tally)}")
        print("\n".join(lines[:20]))
    assert tally["mixed"] == 0 and tally["unlocked"] == 0 and tally["false_claims"] == 0, tally
    assert tally["journal_lost"] == 0 and tally["stuck"] == 0, tally
    assert tally["recovered"] > RUNS // 10  # the interruptions did land inside transactions
    assert tally["claims"] > RUNS  # and the exports that lived, and the recoveries, said what they did
    assert tally["faults_hit"] > RUNS  # the faults did hit
