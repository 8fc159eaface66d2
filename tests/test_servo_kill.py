"""Kill the export at any request and recover: 200 runs.

Each run configures three emulated servos with ``headdesign export --port`` (the CLI's own
path: journal, deferred signals, one transaction per servo) in a forked child, and interrupts it
when the emulator receives a request drawn uniformly from the export's — SIGKILL mostly, some
SIGINT and SIGTERM, some a port that goes away (the emulator stops answering and the child is
killed after). Then ``recover`` runs from the journal, every servo must be locked, the servos
are power-cycled, and Feetech's own SDK reads back what they saved.

Tallied and printed: servos left with a mixed EEPROM (some registers old, some new) or unlocked
after recovery — target 0 — and false claims (recovery says ``configured`` for a servo that does
not hold the configuration) — target 0.
"""

from __future__ import annotations

import json
import os
import random
import re
import signal
import sys

import pytest
import scservo_sdk as sdk

from headdesign.design import load_design
from headdesign.servo import (
    Bus,
    EmulatedServo,
    Emulator,
    Journal,
    PtyServer,
    ServoLoad,
    build_firmware_config,
    load_register_map,
    load_servo_model,
    load_tuning,
    recover,
)

from conftest import DESIGNS, STUDIES

RUNS = int(os.environ.get("HEADDESIGN_KILL_RUNS", "200"))


@pytest.fixture(scope="module")
def setup():
    model = load_servo_model(STUDIES / "servos" / "ht_s_4315.toml")
    rmap = load_register_map(model.register_map)
    tuning = STUDIES / "gains" / "bbcpd_tuning.json"
    doc = build_firmware_config(load_tuning(tuning), load_design(DESIGNS / "bbcpd.toml"), tuning)
    return model, rmap, tuning, doc


class _Interrupting(Emulator):
    """Counts requests; at request ``at`` it interrupts the exporting child (or goes silent)."""

    def __init__(self, servos, at: int | None = None, how: str = "kill"):
        super().__init__(servos)
        self.count, self.at, self.how, self.child, self.silent = 0, at, how, None, False

    def handle(self, pkt):
        self.count += 1
        if self.at is not None and self.count == self.at and self.child:
            if self.how == "port":  # the adapter is unplugged: nothing answers, then the process is killed
                import threading

                self.silent = True
                threading.Timer(0.3, os.kill, (self.child, signal.SIGKILL)).start()
            else:
                os.kill(self.child, {"kill": signal.SIGKILL, "int": signal.SIGINT, "term": signal.SIGTERM}[self.how])
        if self.silent:
            return None
        return super().handle(pkt)


def _servos(model, rmap):
    return [EmulatedServo(i, rmap, model, ServoLoad("tilt", 0.02, 0.0, 0.0)) for i in (1, 2, 3)]


def _export_in_child(em, port, tuning, journal, said=None) -> int:
    """``headdesign export --port`` in a forked child; returns its exit status. What it prints
    goes to ``said`` (a path), or nowhere."""
    pid = os.fork()
    if pid == 0:  # the child: the CLI
        rc = 1
        try:
            out = os.open(said, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644) if said else os.open(os.devnull, os.O_WRONLY)
            os.dup2(out, 1), os.dup2(out, 2)
            # pytest's capture replaced sys.stdout in this process: write to the descriptors themselves
            sys.stdout = open(1, "w", encoding="utf-8", closefd=False)  # noqa: SIM115
            sys.stderr = open(2, "w", encoding="utf-8", closefd=False)  # noqa: SIM115
            from headdesign.cli import main

            rc = main(["export", str(tuning), "--design", str(DESIGNS / "bbcpd.toml"), "--port", port, "--journal", str(journal)])
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(rc if isinstance(rc, int) else 1)
    em.child = pid
    _, status = os.waitpid(pid, 0)
    return status


def _saved(port, rmap, names) -> dict:
    """Every servo's registers as the SDK reads them, {id: {name: raw}}."""
    ph_port = sdk.PortHandler(port)
    assert ph_port.openPort() and ph_port.setBaudRate(1_000_000)
    ph = sdk.sms_sts(ph_port)
    out = {}
    for sid in (1, 2, 3):
        regs = {}
        for n in names:
            reg = rmap.registers[n]
            data, result, _ = ph.readTxRx(sid, reg.address, reg.size)
            assert result == sdk.COMM_SUCCESS, (sid, n, result)
            regs[n] = reg.decode(bytes(data))
        out[sid] = regs
    ph_port.closePort()
    return out


def test_an_export_killed_at_any_request_is_recovered_whole(setup, tmp_path, capsys):
    model, rmap, tuning, doc = setup
    new = {s["id"]: {n: v for n, v in s["registers"].items() if n not in ("id", "baud_rate")} for s in doc["servos"]}
    names = list(new[1])
    # The number of requests of a whole export: the range the interruptions are drawn from.
    servos = _servos(model, rmap)
    em = _Interrupting(servos)
    with PtyServer(em) as srv:
        assert os.WEXITSTATUS(_export_in_child(em, srv.path, tuning, tmp_path / "dry.journal.json")) == 0
    total = em.count
    assert total > 30 and not (tmp_path / "dry.journal.json").exists()  # a whole export leaves no journal
    rng = random.Random(2026)
    tally = {"runs": 0, "mixed": 0, "unlocked": 0, "false_claims": 0, "export_claims": 0, "recovered": 0, "untouched": 0,
             "configured_by_export": 0}
    for run in range(RUNS):
        how = rng.choices(["kill", "int", "term", "port"], weights=[70, 10, 10, 10])[0]
        at = rng.randint(1, total)
        servos = _servos(model, rmap)
        old = {s.servo_id: {n: s.peek(n) for n in names} for s in servos}
        journal = tmp_path / f"run{run}.journal.json"
        em = _Interrupting(servos, at, how)
        said = tmp_path / f"run{run}.out"
        with PtyServer(em) as srv:
            status = _export_in_child(em, srv.path, tuning, journal, said)
            em.silent, em.at = False, None  # the port comes back, nobody interrupts the recovery
            with Bus(srv.path, rmap) as bus:
                outcomes = recover(bus, Journal(journal))
            tally["unlocked"] += sum(s.peek("lock") != 1 for s in servos)
            for s in servos:
                s.power_cycle()
            saved = _saved(srv.path, rmap, names)
        claims = {o.servo_id: o.status for o in outcomes}
        # What the export itself said (it says it when it is not killed outright): every
        # "configured" must hold the configuration, every "unchanged" what the servo had.
        for sid, st in re.findall(r"^servo (\d+) \(\w+\): ([\w-]+)", said.read_text(), re.M):
            if (st == "configured" and saved[int(sid)] != new[int(sid)]) or (st == "unchanged" and saved[int(sid)] != old[int(sid)]):
                tally["false_claims"] += 1
            tally["export_claims"] += 1
        for sid, regs in saved.items():
            whole = regs == new[sid] or regs == old[sid]
            tally["mixed"] += not whole
            if claims.get(sid) == "configured" and regs != new[sid]:
                tally["false_claims"] += 1
            tally["recovered"] += sid in claims
            tally["configured_by_export"] += sid not in claims and regs == new[sid]
            tally["untouched"] += sid not in claims and regs == old[sid]
        assert not journal.exists() or Journal(journal).load() and not Journal(journal).in_doubt(), (run, how, at)
        tally["runs"] += 1
        del status
    with capsys.disabled():
        print(f"\nkill test ({RUNS} runs, {total} requests per export): {json.dumps(tally)}")
    assert tally["mixed"] == 0 and tally["unlocked"] == 0 and tally["false_claims"] == 0
    assert tally["recovered"] > RUNS // 10  # the interruptions did land inside transactions
    assert tally["export_claims"] > RUNS // 10  # and the exports that lived said what they did
