"""The driver's findings of outside testing (section 1, "The driver"), each driven through the
emulator's faults, each judged by the servos' own truth: their EEPROM after a power cycle, read
by Feetech's SDK (a second client), and the journal on disk."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from headdesign.servo import Bus, Emulator, Faults, Journal, PtyServer, recover
from headdesign.servo import protocol as P

from _servo_kill import DESIGN, TUNING, eeprom_of, export_in_child, make_servos, saved_by_sdk, setup

LOCK = 55  # the STS lock register's address


@pytest.fixture(scope="module")
def rig():
    model, rmap, doc = setup()
    new = {s["id"]: {n: v for n, v in s["registers"].items() if n not in ("id", "baud_rate")} for s in doc["servos"]}
    return model, rmap, doc, new


def _is_write(pkt, sid, address=None, data=None):
    return (pkt.instruction_or_error == P.WRITE and pkt.id == sid and (address is None or pkt.params[0] == address)
            and (data is None or bytes(pkt.params[1:]) == data))


class _Scripted(Emulator):
    """An emulator a test arms with a function of each request: it may place a fault on it
    (:meth:`Emulator.place`), signal someone, or go silent."""

    def __init__(self, servos, faults=None):
        super().__init__(servos, faults)
        self.script, self.silent = None, False

    def handle(self, pkt):
        if self.silent:
            return None
        if self.script is not None:
            self.script(self, pkt)
        if self.silent:
            return None
        return super().handle(pkt)


def _doubt(path) -> list[int]:
    """The IDs a journal on disk has in doubt."""
    j = Journal(path)
    return sorted(s["id"] for s in j.in_doubt()) if j.load() is not None else []


def _main(*argv) -> int:
    from headdesign.cli import main

    return main([str(a) for a in argv])


# 1. Recovery forgets a half-saved servo ------------------------------------------------------
def test_a_servo_half_saved_stays_in_doubt_until_a_recovery_configures_it(rig, tmp_path, capsys):
    """The export is killed during servo 1's EEPROM save (after its first EEPROM packet): its
    EEPROM is part old, part new. The first ``servo recover`` loses four replies in a row at
    its first write (before its own save): the servo is restored in RAM, but it stays in doubt,
    the journal stays; the second recovery configures it, and after a power cycle the SDK reads
    the whole configuration (it was "unchanged", the journal gone, the EEPROM mixed)."""
    model, rmap, doc, new = rig
    servos = make_servos(model, rmap)
    old = eeprom_of(servos[0], rmap, new[1])
    em = _Scripted(servos)
    state = {"unlocked": False, "eeprom_writes": 0}

    def kill_in_the_save(em, pkt):
        if _is_write(pkt, 1, LOCK, b"\x00"):
            state["unlocked"] = True
        elif state["unlocked"] and _is_write(pkt, 1) and pkt.params[0] != LOCK and rmap.at(pkt.params[0]).area == "eeprom":
            state["eeprom_writes"] += 1
            if state["eeprom_writes"] == 2:  # the second EEPROM packet never arrives: SIGKILL
                os.kill(em.child, signal.SIGKILL)
                em.silent = True

    em.script, em.child = kill_in_the_save, None
    journal = tmp_path / "bus.journal.json"
    with PtyServer(em) as srv:
        export_in_child(em, srv.path, journal)
        mixed = eeprom_of(servos[0], rmap, new[1])
        assert mixed != old and mixed != new[1] and servos[0].peek("lock") == 0  # the state the finding starts from
        assert _doubt(journal) == [1]

        em.silent, armed = False, {"done": False}

        def lose_four_replies(em, pkt):
            if not armed["done"] and _is_write(pkt, 1):  # recovery's first write: before its save
                armed["done"] = True
                for k in range(4):
                    em.place(em.requests + 1 + k, "drop")

        em.script = lose_four_replies
        rc = _main("servo", "recover", "--port", srv.path, "--journal", journal)
        out, err = capsys.readouterr()
        assert armed["done"] and rc == 1, err
        assert journal.exists() and _doubt(journal) == [1], err
        assert "servo 1 (left_pan): in-doubt" in out and "servo(s) 1 still in doubt" in err
        assert _main("servo", "recover", "--port", srv.path, "--journal", journal) == 0
        assert not journal.exists()
        for s in servos:
            s.power_cycle()
        assert saved_by_sdk(srv.path, rmap, new[1], ids=(1,))[1] == new[1]


# 2. A late write acknowledgement is taken for the next write -------------------------------------
def test_a_late_unlock_ack_never_stands_for_a_lost_eeprom_write(rig, tmp_path):
    """The unlock's reply comes 225 ms late (after the 50 ms timeout and the 150 ms guard: the
    retry has been answered, the first EEPROM write sent) and that first EEPROM write is lost
    on the line. Every acknowledgement is the same six bytes, so the late one stood for the
    lost write's, and the read-back read RAM, which held the new values since the RAM phase:
    "configured", EEPROM mixed after a power cycle. Now the save reads back against markers:
    the lost write is found and the save completed, verified."""
    model, rmap, doc, new = rig
    servos = make_servos(model, rmap)
    em = _Scripted(servos, Faults(late_s=0.225))
    state = {"late": False, "lost": False}

    def late_unlock_then_lost_write(em, pkt):
        if not state["late"] and _is_write(pkt, 1, LOCK, b"\x00"):
            state["late"] = True
            em.place(em.requests + 1, "late")
        elif state["late"] and not state["lost"] and _is_write(pkt, 1) and pkt.params[0] != LOCK:
            state["lost"] = True
            em.place(em.requests + 1, "lost")

    em.script = late_unlock_then_lost_write
    s1 = next(s for s in doc["servos"] if s["id"] == 1)
    from headdesign.servo import write_configuration

    with PtyServer(em) as srv:
        with Bus(srv.path, rmap) as bus:
            o = write_configuration(bus, s1)
        assert state == {"late": True, "lost": True}
        assert any("lost" in line for line in em.log) and any("late" in line for line in em.log)
        for s in servos:
            s.power_cycle()
        saved = saved_by_sdk(srv.path, rmap, new[1], ids=(1,))[1]
    assert o.status in ("configured", "unchanged", "failed-rollback")
    if o.status == "configured":
        assert saved == new[1], (o, saved)
    assert o.status == "configured" and servos[0].peek("lock") == 1


def test_the_emulator_has_a_lost_request_fault_the_cli_names(rig):
    """A lost request never reaches the servo: nothing is written, no reply; ``servo emulate
    --faults lost=...`` takes it."""
    from headdesign.cli.servo_commands import FAULT_PROBABILITIES, _faults

    model, rmap, doc, new = rig
    servos = make_servos(model, rmap)
    em = Emulator(servos, Faults(schedule=((1, "lost"),)))
    before = servos[0].peek("p_gain")
    assert em.handle(next(iter(P.PacketParser().feed(P.build_write(1, rmap.registers["p_gain"].address, (7).to_bytes(2, "little")))))) is None
    assert servos[0].peek("p_gain") == before
    assert "lost" in FAULT_PROBABILITIES and _faults({"lost": 0.2}, 0).lost == 0.2


# 3. A late census reply is taken for a second device ------------------------------------------
def test_a_late_census_reply_is_not_a_second_device(rig, tmp_path, capsys):
    """The first ping of ID 2 is answered 225 ms late: the retry's window held that answer and
    its own — "more than one device answers at ID 2", exit 2, a false wiring fault. The export
    now goes through, and every servo holds the configuration after a power cycle; a real
    second device at ID 2 is still refused."""
    model, rmap, doc, new = rig
    servos = make_servos(model, rmap)
    em = _Scripted(servos, Faults(late_s=0.225))
    state = {"late": False}

    def late_first_ping(em, pkt):
        if not state["late"] and pkt.instruction_or_error == P.PING and pkt.id == 2:
            state["late"] = True
            em.place(em.requests + 1, "late")

    em.script = late_first_ping
    with PtyServer(em) as srv:
        rc = _main("export", TUNING, "--design", DESIGN, "--port", srv.path, "--journal", tmp_path / "j.json", "-q")
        err = capsys.readouterr().err
        assert state["late"] and rc == 0, err
        for s in servos:
            s.power_cycle()
        assert saved_by_sdk(srv.path, rmap, new[1]) == new
    twins = make_servos(model, rmap) + make_servos(model, rmap)[1:2]
    with PtyServer(Emulator(twins)) as srv, Bus(srv.path, rmap) as bus:
        assert [bus.census(i) for i in (1, 2, 3)] == [1, 2, 1]


# 4. Ctrl-C is always one line ---------------------------------------------------------------
def _console_script() -> Path:
    script = Path(sys.executable).parent / "headdesign"
    assert script.is_file(), "the console script is installed with the package"
    return script


_AT_IMPORT = """
import os, runpy, signal, sys
fired = []
def hook(event, args):
    if event == "import" and args[0] == {module!r} and not fired:
        fired.append(1)
        os.kill(os.getpid(), signal.{sig})
sys.addaudithook(hook)
sys.argv = {argv!r}
runpy.run_path({script!r}, run_name="__main__")
"""


@pytest.mark.parametrize("sig, module", [("SIGINT", "headdesign.cli.servo_commands"), ("SIGTERM", "headdesign.cli.servo_commands"),
                                         ("SIGTERM", "headdesign.servo.firmware")])
def test_a_signal_during_the_import_or_before_the_bus_is_one_line_and_130(tmp_path, sig, module):
    """The console script, signalled while it imports the CLI (a SIGINT gave a traceback) or
    while the export loads its inputs, before the bus (a SIGTERM ended it silently, -15): one
    line, exit 130, nothing written."""
    out = tmp_path / "fw.json"
    argv = ["headdesign", "export", str(TUNING), "--design", str(DESIGN), "-o", str(out)]
    code = _AT_IMPORT.format(module=module, sig=sig, argv=argv, script=str(_console_script()))
    # started as a shell starts a command, with the default handlers (a pytest-xdist worker
    # ignores SIGINT, and an ignored signal stays ignored across exec)
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                       preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    assert p.returncode == 130, (p.returncode, p.stderr)
    assert p.stderr.count("\n") == 1 and p.stderr.startswith("headdesign: interrupted"), p.stderr
    assert not out.exists()


def _in_doubt_journal(tmp_path, doc, ids=(1, 2, 3), port="pty"):
    j = Journal(tmp_path / "bus.journal.json")
    j.begin(doc, port)
    for sid in ids:
        j.mark(sid, "writing")
    return j.path


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_servo_recover_heeds_a_signal_between_servos(rig, tmp_path, capsys, sig):
    """A signal during the first of three servos ``recover`` completes: that servo finishes its
    transaction (configured, saved), the other two are left in doubt in the journal, one line
    names them, exit 130 (it swallowed the signal and said 0)."""
    model, rmap, doc, new = rig
    servos = make_servos(model, rmap)
    em = _Scripted(servos)
    sent = []

    def signal_at_first_write(em, pkt):
        if not sent and _is_write(pkt, 1):
            sent.append(1)
            os.kill(os.getpid(), sig)

    em.script = signal_at_first_write
    with PtyServer(em) as srv:
        journal = _in_doubt_journal(tmp_path, doc, port=srv.path)
        rc = _main("servo", "recover", "--port", srv.path, "--journal", journal, "-q")
        err = capsys.readouterr().err
        assert sent and rc == 130, err
        assert [line for line in err.splitlines() if "interrupted" in line] == [
            "headdesign: interrupted: the servo in flight finished its transaction; servo(s) 2, 3: still in doubt; "
            "run headdesign servo recover again"], err
        assert _doubt(journal) == [2, 3]
        for s in servos:
            s.power_cycle()
        assert saved_by_sdk(srv.path, rmap, new[1], ids=(1,))[1] == new[1]


def test_a_signal_during_the_last_servo_does_not_say_others_were_left(rig, tmp_path, capsys):
    model, rmap, doc, new = rig
    servos = make_servos(model, rmap)
    em = _Scripted(servos)
    sent = []

    def signal_at_servo_3(em, pkt):
        if not sent and _is_write(pkt, 3):
            sent.append(1)
            os.kill(os.getpid(), signal.SIGINT)

    em.script = signal_at_servo_3
    with PtyServer(em) as srv:
        rc = _main("export", TUNING, "--design", DESIGN, "--port", srv.path, "--journal", tmp_path / "j.json", "-q")
        err = capsys.readouterr().err
        assert sent and rc == 130, err
        assert "not written" not in err and "others" not in err, err
        assert [line for line in err.splitlines() if "interrupted" in line] == [
            "headdesign: interrupted during the last servo: it finished its transaction; no servo was left to write"], err
        for s in servos:
            s.power_cycle()
        assert saved_by_sdk(srv.path, rmap, new[1]) == new


# 5. Recovery trusts its journal ---------------------------------------------------------------
def _drop(d, *path):
    for k in path[:-1]:
        d = d[k]
    del d[path[-1]]


@pytest.mark.parametrize("command", ["recover", "export"])
@pytest.mark.parametrize("spoil, field", [
    (lambda d: _drop(d, "register_map"), "register_map"),
    (lambda d: _drop(d, "servos", 0, "joint"), "servos.0.joint"),
    (lambda d: d["servos"][0]["registers"].update(gearbox=3), "servos.0.registers.gearbox"),
    (lambda d: d["servos"][1]["registers"].update(p_gain=70000), "servos.1.registers.p_gain"),
    (lambda d: d["servos"][1]["registers"].update(p_gain=7.5), "servos.1.registers.p_gain"),
    (lambda d: d.update(baud_rate=12345), "baud_rate"),
    (lambda d: d.update(register_map="/nowhere/map.toml"), "register_map"),
    (lambda d: d["servos"][2].update(id=1), "servos.2.id"),
    (lambda d: d["servos"][0].update(state="half"), "servos.0.state"),
])
def test_a_bad_journal_is_one_line_naming_it_and_the_field_and_is_kept(rig, tmp_path, capsys, spoil, field, command):
    """Missing fields, a register not in the map, a raw value out of range or not an integer, a
    baud rate the map does not have, a map that is not there: exit 2, one line naming the
    journal and the field, the journal as it was, no servo touched."""
    _bad_journal(rig, tmp_path, capsys, spoil, field, command)


def _bad_journal(rig, tmp_path, capsys, spoil, field, command) -> str:
    model, rmap, doc, new = rig
    servos = make_servos(model, rmap)
    image = [bytes(s.memory) + bytes(s.eeprom) for s in servos]
    with PtyServer(Emulator(servos)) as srv:
        journal = _in_doubt_journal(tmp_path, doc, ids=(1,), port=srv.path)
        d = json.loads(journal.read_text())
        spoil(d)
        journal.write_text(json.dumps(d))
        before = journal.read_bytes()
        argv = (["servo", "recover", "--port", srv.path] if command == "recover"
                else ["export", TUNING, "--design", DESIGN, "--port", srv.path])
        rc = _main(*argv, "--journal", journal)
    err = capsys.readouterr().err
    assert rc == 2, err
    assert err.count("\n") == 1 and err.startswith(f"headdesign: {journal}: {field}: "), err
    assert "--port" not in err
    assert journal.read_bytes() == before
    assert [bytes(s.memory) + bytes(s.eeprom) for s in servos] == image
    return err


@pytest.mark.parametrize("command", ["recover", "export"])
@pytest.mark.parametrize("spoil, field, says", [
    (lambda d: d["servos"][0]["registers"].update(min_angle_limit=10923, max_angle_limit=5461),
     "servos.0.registers.min_angle_limit", "above max_angle_limit"),
    (lambda d: d["servos"][0].update(registers={"p_gain": 1}), "servos.0.registers.id", "every register an export writes"),
    (lambda d: d["servos"][0]["registers"].pop("torque_limit"), "servos.0.registers.torque_limit", "missing"),
    (lambda d: d.update(port="/dev/ttyUSB7"), "port", "/dev/ttyUSB7"),
    (lambda d: d["servos"][1].update(joint=d["servos"][0]["joint"]), "servos.1.joint", "also servos.0"),
    (lambda d: d["servos"][0].update(joint="neck"), "servos.0.joint", "not a servo of the head"),
    (lambda d: d["servos"][0]["registers"].update(id=7), "servos.0.registers.id", "not the servo's ID 1"),
    (lambda d: d["servos"][0]["registers"].update(baud_rate=3), "servos.0.registers.baud_rate", "1000000"),
    (lambda d: d["servos"][1]["registers"].update(p_gain=12856.0), "servos.1.registers.p_gain", "must be an integer, got 12856.0"),
])
def test_a_tampered_journal_is_refused_before_any_servo_is_written(rig, tmp_path, capsys, spoil, field, says, command):
    """Outside testing: from a journal left by a SIGKILLed export, swapped angle limits, the
    registers cut down to ``{"p_gain": 1}`` (written alone and called configured), the journal
    of another port, two servos of one joint, ``registers.id`` not the servo's, a raw value
    that is a float were all taken. Each is exit 2, one line naming the journal and the field,
    the journal kept, no servo written."""
    err = _bad_journal(rig, tmp_path, capsys, spoil, field, command)
    assert says in err, err


def test_a_failed_ram_restore_is_in_doubt_and_kept_for_recover(rig, tmp_path, capsys):
    """Outside testing: the line dies in servo 1's RAM phase, after its first register packet
    (its RAM holds part of the new configuration) and for every request of its RAM restore:
    "unchanged", exit 1, the journal deleted — but the servo ran with part-new values until a
    power cycle. Now it is ``in-doubt``, kept in the journal (``writing``), and ``servo
    recover`` completes it: after a power cycle the SDK reads the whole configuration."""
    from headdesign.servo.bus import neighbour_runs

    model, rmap, doc, new = rig
    servos = make_servos(model, rmap)
    old = eeprom_of(servos[0], rmap, new[1])
    first = neighbour_runs(rmap, new[1])[0]
    first_addr = rmap.registers[first[0]].address
    em = _Scripted(servos)
    state = {"armed": False}

    def line_dies_after_first_block(em, pkt):
        if not state["armed"] and _is_write(pkt, 1, first_addr):
            state["armed"] = True  # this packet is applied; the next 4 (its neighbour) + 10 x 4 (the restore's locks) are lost
            for k in range(4 + 10 * 4):
                em.place(em.requests + 2 + k, "lost")

    em.script = line_dies_after_first_block
    journal = tmp_path / "bus.journal.json"
    with PtyServer(em) as srv:
        rc = _main("export", TUNING, "--design", DESIGN, "--port", srv.path, "--journal", journal)
        out, err = capsys.readouterr()
        assert state["armed"] and rc == 1, err
        part_new = {n: servos[0].peek(n) for n in first}
        assert any(part_new[n] != old[n] for n in first) and all(part_new[n] == new[1][n] for n in first)  # RAM part new
        assert eeprom_of(servos[0], rmap, new[1]) == old  # the EEPROM never unlocked
        line = next(x for x in out.splitlines() if x.startswith("servo 1 (left_pan):"))
        assert line.startswith("servo 1 (left_pan): in-doubt") and "RAM restore failed" in line and "servo recover" in line, out
        assert journal.exists() and _doubt(journal) == [1], out
        assert _main("servo", "recover", "--port", srv.path, "--journal", journal) == 0
        assert not journal.exists()
        for s in servos:
            s.power_cycle()
        assert saved_by_sdk(srv.path, rmap, new[1]) == new
