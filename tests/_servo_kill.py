"""Kill an export at a random byte, with bus faults, and recover: the machinery of
``tests/test_servo_kill.py`` and ``benchmarks/servo_kill.py``.

Each run configures three emulated servos with ``headdesign export --port`` (the CLI's own
path: journal, census, deferred signals, one transaction per servo) in a forked child, on a bus
with faults (late replies, lost requests, lost replies: seeded, drawn per run), and interrupts
it at a byte drawn uniformly from the bytes a whole export sends: SIGKILL mostly (the bytes
after it never reach the servos: a packet cut short), some SIGINT and SIGTERM, some a port that
goes away (silent from that byte on; the child is killed after). Then ``recover`` runs from the
journal on the faulty bus until it ends, a last time on a clean one. The truth is the servos'
own: their EEPROM images in the emulator after each step, and after a power cycle what
Feetech's SDK (``scservo_sdk``, a second client) reads back.

Tallied: ``mixed`` (a servo whose saved registers are neither all old nor all new after the
power cycle), ``unlocked`` (after the recovery that removed the journal), ``false_claims`` (a
``configured`` — by the export or a recovery — that the servo's EEPROM does not hold, or an
``unchanged`` it does not), ``journal_lost`` (at any point, a servo part old, part new or
unlocked that no journal names in doubt). Targets: 0 each.
"""

from __future__ import annotations

import json
import os
import random
import re
import signal
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
STUDIES = ROOT / "studies"
DESIGN = STUDIES / "designs" / "bbcpd.toml"
TUNING = STUDIES / "gains" / "bbcpd_tuning.json"


def setup():
    from headdesign.design import load_design
    from headdesign.servo import build_firmware_config, load_register_map, load_servo_model, load_tuning

    model = load_servo_model(STUDIES / "servos" / "ht_s_4315.toml")
    rmap = load_register_map(model.register_map)
    doc = build_firmware_config(load_tuning(TUNING), load_design(DESIGN), TUNING)
    return model, rmap, doc


def make_servos(model, rmap):
    from headdesign.servo import EmulatedServo, ServoLoad

    return [EmulatedServo(i, rmap, model, ServoLoad("tilt", 0.02, 0.0, 0.0)) for i in (1, 2, 3)]


def interrupting_emulator(servos, at: int | None = None, how: str = "kill", faults=None):
    """An emulator that counts the bytes it receives and, at byte ``at``, interrupts the
    exporting child: ``kill`` (SIGKILL; the rest of the bytes never arrive), ``int``, ``term``
    (the child goes on: its bytes arrive), ``port`` (silent from that byte on, the child
    killed 0.3 s later)."""
    from headdesign.servo import Emulator

    class Interrupting(Emulator):
        def __init__(self):
            super().__init__(servos, faults)
            self.bytes, self.at, self.how, self.child, self.silent = 0, at, how, None, False

        def receive(self, data):
            if self.silent:
                return b""
            if self.at is not None and self.child and self.bytes < self.at <= self.bytes + len(data):
                cut = self.at - self.bytes
                if self.how in ("kill", "port"):
                    data = data[:cut]
                if self.how == "port":
                    self.silent = True
                    threading.Timer(0.3, os.kill, (self.child, signal.SIGKILL)).start()
                else:
                    os.kill(self.child, {"kill": signal.SIGKILL, "int": signal.SIGINT, "term": signal.SIGTERM}[self.how])
            self.bytes += len(data)
            return super().receive(data)

    return Interrupting()


def export_in_child(em, port, journal, said=None) -> int:
    """``headdesign export --port`` in a forked child; its wait status. What it prints goes to
    ``said`` (a path), or nowhere."""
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

            # as a shell starts a command: Python's own SIGINT handler (a pytest-xdist worker
            # ignores SIGINT, and a fork keeps that)
            signal.signal(signal.SIGINT, signal.default_int_handler)
            rc = main(["export", str(TUNING), "--design", str(DESIGN), "--port", port, "--journal", str(journal)])
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(rc if isinstance(rc, int) else 1)
    em.child = pid
    _, status = os.waitpid(pid, 0)
    return status


def saved_by_sdk(port, rmap, names, ids=(1, 2, 3)) -> dict:
    """Every servo's registers as Feetech's SDK reads them, {id: {name: raw}}."""
    import scservo_sdk as sdk

    ph_port = sdk.PortHandler(port)
    assert ph_port.openPort() and ph_port.setBaudRate(1_000_000)
    ph = sdk.sms_sts(ph_port)
    out = {}
    for sid in ids:
        regs = {}
        for n in names:
            reg = rmap.registers[n]
            for _ in range(5):
                data, result, _ = ph.readTxRx(sid, reg.address, reg.size)
                if result == sdk.COMM_SUCCESS:
                    break
            assert result == sdk.COMM_SUCCESS, (sid, n, result)
            regs[n] = reg.decode(bytes(data))
        out[sid] = regs
    ph_port.closePort()
    return out


def eeprom_of(servo, rmap, names) -> dict:
    """What the servo holds for good (the emulator's truth): its EEPROM image for the EEPROM
    registers — what a power cycle brings back — and its RAM for the others."""
    out = {}
    for n in names:
        reg = rmap.registers[n]
        out[n] = reg.decode(bytes(servo.eeprom[reg.address:reg.address + reg.size])) if reg.area == "eeprom" else servo.peek(n)
    return out


def draw_faults(rng, seed):
    """Bus faults for one run: late replies (some past the driver's timeout and guard), lost
    requests, lost replies."""
    from headdesign.servo import Faults

    return Faults(late=rng.uniform(0.0, 0.03), late_s=rng.uniform(0.03, 0.3), lost=rng.uniform(0.0, 0.03),
                  drop=rng.uniform(0.0, 0.02), seed=seed)


def set_faults(em, faults):
    from headdesign.servo import Faults

    em.faults = faults or Faults()
    em.rng = random.Random(em.faults.seed)


def kill_runs(runs: int, tmp: Path, seed: int = 2026, faults: bool = True, log=None) -> dict:
    """``runs`` interrupted exports, each recovered (see the module docstring); the tally."""
    from headdesign.servo import Bus, Journal, PtyServer, recover

    model, rmap, doc = setup()
    new = {s["id"]: {n: v for n, v in s["registers"].items() if n not in ("id", "baud_rate")} for s in doc["servos"]}
    names = list(new[1])
    eeprom_names = [n for n in names if rmap.registers[n].area == "eeprom"]
    # The bytes of a whole export, without faults: the range the interruptions are drawn from.
    em = interrupting_emulator(make_servos(model, rmap))
    with PtyServer(em) as srv:
        assert os.WEXITSTATUS(export_in_child(em, srv.path, tmp / "dry.journal.json")) == 0
    total = em.bytes
    assert total > 500 and not (tmp / "dry.journal.json").exists()  # a whole export leaves no journal
    rng = random.Random(seed)
    tally = {"runs": 0, "bytes_per_export": total, "mixed": 0, "unlocked": 0, "false_claims": 0, "journal_lost": 0,
             "stuck": 0, "claims": 0, "recovered": 0, "recovery_attempts": 0, "recovery_failed_attempts": 0, "faults_hit": 0}

    def journal_check(servos, journal, old, when):
        j = Journal(journal)
        doubt = {s["id"] for s in j.in_doubt()} if j.load() is not None else set()
        for s in servos:
            e = eeprom_of(s, rmap, eeprom_names)
            whole = e == {n: new[s.servo_id][n] for n in eeprom_names} or e == {n: old[s.servo_id][n] for n in eeprom_names}
            if (not whole or s.peek("lock") != 1) and s.servo_id not in doubt:
                tally["journal_lost"] += 1
                if log:
                    log(f"  journal lost: servo {s.servo_id} {when} (EEPROM whole: {whole}, lock {s.peek('lock')})")

    for run in range(runs):
        how = rng.choices(["kill", "int", "term", "port"], weights=[70, 10, 10, 10])[0]
        at = rng.randint(1, total)
        servos = make_servos(model, rmap)
        old = {s.servo_id: {n: s.peek(n) for n in names} for s in servos}
        journal = tmp / f"run{run}.journal.json"
        f = draw_faults(rng, seed * 1000 + run) if faults else None
        em = interrupting_emulator(servos, at, how, f)
        said = tmp / f"run{run}.out"
        with PtyServer(em) as srv:
            export_in_child(em, srv.path, journal, said)
            em.silent, em.at = False, None  # the port comes back, nobody interrupts the recovery
            journal_check(servos, journal, old, f"after the export ({how} at byte {at})")
            for sid, st in re.findall(r"^servo (\d+) \(\w+\): ([\w-]+)", said.read_text(), re.M):
                e = eeprom_of(servos[int(sid) - 1], rmap, names)
                if (st == "configured" and e != new[int(sid)]) or (st == "unchanged" and e != old[int(sid)]):
                    tally["false_claims"] += 1
                    if log:
                        log(f"  false claim by the export: servo {sid} {st}, EEPROM {e}")
                tally["claims"] += 1
            for attempt in range(4):  # on the faulty bus, then once on a clean one
                if not journal.exists():
                    break
                set_faults(em, draw_faults(rng, seed * 7919 + 10 * run + attempt) if faults and attempt < 3 else None)
                with Bus(srv.path, rmap) as bus:
                    outcomes = recover(bus, Journal(journal))
                tally["recovery_attempts"] += 1
                tally["recovery_failed_attempts"] += any(o.status != "configured" for o in outcomes)
                for o in outcomes:
                    tally["recovered"] += o.status == "configured"
                    tally["claims"] += 1
                    s = servos[o.servo_id - 1]
                    if o.status == "configured" and (eeprom_of(s, rmap, names) != new[o.servo_id] or s.peek("lock") != 1):
                        tally["false_claims"] += 1
                        if log:
                            log(f"  false claim by recovery: {o}")
                journal_check(servos, journal, old, f"after recovery attempt {attempt}")
            tally["stuck"] += journal.exists()  # a clean bus ends every recovery
            tally["faults_hit"] += sum(1 for line in em.log if "lost" in line or "late" in line or "dropped" in line)
            set_faults(em, None)
            while em.next_late_s() is not None:  # replies the faults delayed must not reach the SDK's reads
                time.sleep(0.02)
            time.sleep(0.02)
            tally["unlocked"] += sum(s.peek("lock") != 1 for s in servos)
            for s in servos:
                s.power_cycle()
            saved = saved_by_sdk(srv.path, rmap, names)
        for sid, regs in saved.items():
            if regs != new[sid] and regs != old[sid]:
                tally["mixed"] += 1
                if log:
                    log(f"  mixed after power cycle: run {run} ({how} at byte {at}) servo {sid}: {regs}")
        tally["runs"] += 1
        if log and (run + 1) % 20 == 0:
            log(f"{run + 1} runs: {json.dumps(tally)}")
    return tally
