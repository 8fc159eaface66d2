"""Driver, transactions and the emulator, through a real pty with pyserial (no mock of the driver)."""

from __future__ import annotations

import json
import math
import random
from pathlib import Path

import numpy as np
import pytest

from headdesign.servo.bus import Bus, BusError, record_step, write_configuration, write_firmware
from headdesign.servo import protocol as P
from headdesign.servo.emulator import EmulatedServo, Emulator, Faults, PtyServer
from headdesign.servo import ServoLoad, load_servo_model
from headdesign.servo.protocol import load_register_map


@pytest.fixture(scope="module")
def servo_model(root):
    return load_servo_model(root / "studies" / "servos" / "ht_s_4315.toml")


@pytest.fixture(scope="module")
def rmap(servo_model):
    return load_register_map(servo_model.register_map)


def make_servo(sid, rmap, model, load=None, gains=(40.0, 5.0, 0.5)):
    return EmulatedServo(sid, rmap, model, load or ServoLoad("tilt", 0.0224, 0.049, 0.0), gains=gains)


def test_ping_read_write_over_a_pty(rmap, servo_model):
    s = make_servo(1, rmap, servo_model)
    with PtyServer(Emulator([s])) as srv, Bus(srv.path, rmap, timeout_s=0.05, retries=1) as bus:
        assert bus.ping(1) and not bus.ping(9)
        assert bus.read(1, "present_position") == 8192
        bus.write(1, "goal_speed", 100)
        assert bus.read(1, "goal_speed") == 100
        with pytest.raises(BusError, match="outside"):
            bus.write(1, "id", 254)
        with pytest.raises(BusError) as info:
            bus.read(9, "present_position")
        assert info.value.servo_id == 9 and info.value.register == "present_position"


def test_eeprom_survives_a_power_cycle_ram_does_not(rmap, servo_model):
    s = make_servo(1, rmap, servo_model)
    with PtyServer(Emulator([s])) as srv, Bus(srv.path, rmap) as bus:
        bus.write(1, "p_gain", 1234)        # locked: RAM only
        bus.write(1, "lock", 0)
        bus.write(1, "i_gain", 77)          # unlocked: saved
        bus.write(1, "lock", 1)
        bus.write(1, "goal_speed", 300)     # RAM register
        s.power_cycle()
        assert bus.read(1, "i_gain") == 77
        assert bus.read(1, "p_gain") != 1234
        assert bus.read(1, "goal_speed") == 0


def test_sync_write_reaches_every_servo(rmap, servo_model):
    servos = [make_servo(i, rmap, servo_model) for i in (1, 2, 3)]
    with PtyServer(Emulator(servos)) as srv, Bus(srv.path, rmap) as bus:
        bus.sync_write("goal_speed", {1: 10, 2: 20, 3: 30})
        assert [bus.read(i, "goal_speed") for i in (1, 2, 3)] == [10, 20, 30]


def test_the_emulated_servo_moves_with_its_gains(rmap, servo_model):
    s = make_servo(2, rmap, servo_model)
    with PtyServer(Emulator([s])) as srv, Bus(srv.path, rmap) as bus:
        log = record_step(bus, 2, math.radians(10), 0.4, s.load, settle_s=0.05)
    assert math.degrees(log.position_rad[-1]) == pytest.approx(10.0, abs=0.05)
    assert np.all(np.diff(log.t_s) > 0) and log.meta["kp"] == pytest.approx(40.0, rel=0.01)


def test_loop_url_echo_is_not_a_reply(rmap):
    """pyserial's loop:// (like a half-duplex adapter) echoes the request: no servo answers."""
    with Bus("loop://", rmap, timeout_s=0.01, retries=1) as bus:
        assert not bus.ping(1)
        with pytest.raises(BusError, match="no valid reply"):
            bus.read(1, "present_position")


def test_bad_port_is_a_bus_error(rmap):
    with pytest.raises(BusError, match="cannot open"):
        Bus("/dev/does-not-exist", rmap)


CONFIG = {"id": 2, "joint": "tilt", "registers": {"p_gain": 7000, "i_gain": 10, "d_gain": 120, "min_angle_limit": 5000,
                                                  "max_angle_limit": 11000, "position_offset": 0}}


def _state(s, rmap, names):
    return {n: (s.peek(n), rmap.registers[n].decode(bytes(s.eeprom[rmap.registers[n].address:rmap.registers[n].address + rmap.registers[n].size])))
            for n in names}


def test_configuration_transaction_configures_and_saves(rmap, servo_model):
    s = make_servo(2, rmap, servo_model)
    with PtyServer(Emulator([s])) as srv, Bus(srv.path, rmap) as bus:
        o = write_configuration(bus, CONFIG)
    assert o.status == "configured"
    st = _state(s, rmap, CONFIG["registers"])
    assert all(ram == eep == CONFIG["registers"][n] for n, (ram, eep) in st.items())


def test_out_of_range_writes_nothing(rmap, servo_model):
    s = make_servo(2, rmap, servo_model)
    before = bytes(s.memory), bytes(s.eeprom)
    cfg = {"id": 2, "joint": "tilt", "registers": {**CONFIG["registers"], "p_gain": 70000}}
    with PtyServer(Emulator([s])) as srv, Bus(srv.path, rmap) as bus:
        o = write_configuration(bus, cfg)
    assert o.status == "unchanged" and "p_gain" in o.error
    assert (bytes(s.memory), bytes(s.eeprom)) == before


def test_missing_register_in_the_map_writes_nothing(rmap, servo_model):
    s = make_servo(2, rmap, servo_model)
    with PtyServer(Emulator([s])) as srv, Bus(srv.path, rmap) as bus:
        o = write_configuration(bus, {"id": 2, "joint": "tilt", "registers": {"p_gain": 7000, "gearbox": 1}})
    assert o.status == "unchanged" and "gearbox" in o.error and s.peek("p_gain") != 7000


@pytest.mark.slow
def test_fault_injection_never_leaves_a_servo_half_configured(rmap, servo_model):
    """200 seeded runs with random faults: every servo ends configured and verified, or
    unchanged — zero corrupted configurations."""
    names = list(CONFIG["registers"])
    tally = {"configured": 0, "unchanged": 0, "corrupted": 0}
    rng = random.Random(42)
    for run in range(200):
        faults = Faults(drop=rng.uniform(0, 0.2), corrupt=rng.uniform(0, 0.1), bad_checksum=rng.uniform(0, 0.1),
                        late=rng.uniform(0, 0.05), late_s=0.02, reset_mid_write=rng.uniform(0, 0.05), collision=rng.uniform(0, 0.1),
                        missing_ids=(2,) if rng.random() < 0.05 else (), seed=run)
        s = make_servo(2, rmap, servo_model)
        original = _state(s, rmap, names)
        with PtyServer(Emulator([s], faults)) as srv, Bus(srv.path, rmap, timeout_s=0.01, retries=3) as bus:
            o = write_configuration(bus, CONFIG)
        s.power_cycle()  # what survives is what counts
        print(f"run {run:3d}: {o.status}" + (f" ({o.error})" if o.error else ""))
        after = {n: v[1] for n, v in _state(s, rmap, names).items()}
        if o.status == "configured" and all(after[n] == CONFIG["registers"][n] for n in names):
            tally["configured"] += 1
        elif o.status == "unchanged" and all(after[n] == original[n][1] for n in names):
            tally["unchanged"] += 1
        else:
            tally["corrupted"] += 1
    print("fault-injection tally:", json.dumps(tally))
    assert tally["corrupted"] == 0
    assert tally["configured"] > 100 and tally["unchanged"] > 0


@pytest.mark.slow
def test_identify_tune_export_write_closes_the_loop(root, tmp_path, servo_model, rmap, bbcpd):
    """`headdesign servo emulate --pty` (its own process) with hidden parameters: record steps
    through the driver, identify, tune, export, write — and the emulated servo then meets the
    20 deg ±0.022 deg spec."""
    import subprocess
    import sys
    from dataclasses import replace

    from headdesign.dynamics import build_head_model
    from headdesign.servo.firmware import build_firmware_config
    from headdesign.servo import fit_servo_model, lumped
    from headdesign.servo import Gains, compute_servo_load, save_servo_model
    from headdesign.servo import StepSpec, tune_optimizer, verify

    scale = {"torque_constant_Nm_A": 1.08, "rotor_inertia_kgm2": 0.8, "current_limit_A": 0.88,
             "coulomb_friction_Nm": 1.25, "static_friction_Nm": 1.25}
    p = servo_model.parameters
    hidden = replace(servo_model, parameters=replace(p, **{k: getattr(p, k) * v for k, v in scale.items()}))
    proc = subprocess.Popen([sys.executable, "-m", "headdesign", "servo", "emulate", "--pty", "--model", servo_model.path,
                             "--design", str(root / "studies/designs/bbcpd.toml"), "--duration-s", "300", "--virtual-dt-s", "0.00025",
                             "--truth-scale", ",".join(f"{k}={v}" for k, v in scale.items())], stdout=subprocess.PIPE, text=True)
    try:
        path = proc.stdout.readline().strip()
        assert path.startswith("/dev/")
        head = build_head_model(bbcpd)
        loads = {j: compute_servo_load(head, j) for j in ("left_pan", "tilt", "right_pan")}
        ids = {"left_pan": 1, "tilt": 2, "right_pan": 3}
        # The emulator runs on a virtual bus clock shared with the driver (0.25 ms a transaction):
        # the logs do not depend on how loaded the machine running the test is.
        with Bus(path, rmap, virtual_dt_s=0.00025) as bus:
            logs = [record_step(bus, 2, math.radians(a), 0.6, loads["tilt"], settle_s=0.1) for a in (0.5, 2, 5, 10, 20, 30)]
            res = fit_servo_model(logs, servo_model)
            truth = lumped(hidden.parameters, loads["tilt"].inertia_kgm2)
            for k in ("speed_per_duty_rad_s", "time_constant_s", "max_acceleration_rad_s2"):
                assert res.lumped[k] == pytest.approx(truth[k], rel=0.05), (k, res.lumped, truth)
            model_file = save_servo_model(replace(res.model, register_map=servo_model.register_map), tmp_path / "identified.toml")
            spec = StepSpec(duration_s=1.0)
            tuned = tune_optimizer(res.model, loads["tilt"], spec, maxiter=15)
            assert tuned.meets_spec
            g = tuned.gains
            tuning = {"design": bbcpd.name, "servos": {j: {"Kp": g.kp, "Ki": g.ki, "Kd": g.kd, "firmware": res.model.firmware.to_firmware(g.kp, g.ki, g.kd),
                                                            "servo_model": str(model_file), "load": {"inertia_kgm2": loads[j].inertia_kgm2}}
                                                        for j in ids}}
            doc = build_firmware_config(tuning, bbcpd, "loop", ids=ids)
            outcomes = write_firmware(bus, doc)
            assert [o.status for o in outcomes] == ["configured"] * 3
            written = Gains(*(rmap.registers[n].from_raw(bus.read(2, n)) for n in ("p_gain", "i_gain", "d_gain")))
    finally:
        proc.terminate()
        proc.wait(timeout=5)
    assert written.kp == pytest.approx(g.kp, rel=0.01)
    # The emulated servo's hidden model with the gains it now holds:
    final = verify(hidden, loads["tilt"], written, spec, "written")
    assert final.meets_spec, (final.shortfall(), res.lumped, tuned.gains)


def test_record_cli_and_unknown_id(root, tmp_path, rmap, servo_model, capsys):
    from headdesign.cli import main
    from headdesign.servo import load_log

    s = make_servo(2, rmap, servo_model)
    with PtyServer(Emulator([s])) as srv:
        out = tmp_path / "log.csv"
        assert main(["servo", "record", "--port", srv.path, "--id", "2", "--step", "5", "--duration-s", "0.3", "-o", str(out),
                     "--design", str(root / "studies/designs/bbcpd.toml"), "--model", str(servo_model.path), "-q"]) == 0
        log = load_log(out)
        assert math.degrees(log.position_rad[-1]) == pytest.approx(5.0, abs=0.05)
        bad = tmp_path / "bad.csv"
        assert main(["servo", "record", "--port", srv.path, "--id", "7", "-o", str(bad),
                     "--design", str(root / "studies/designs/bbcpd.toml"), "--model", str(servo_model.path)]) == 2
        assert "no servo answers at ID 7" in capsys.readouterr().err and not bad.exists()


def test_export_to_a_bus_with_a_missing_id_writes_nothing(root, tmp_path, rmap, servo_model, capsys):
    from headdesign.cli import main

    tuning = {"schema_version": 1, "design": "bbcpd", "servos": {j: {"Kp": 40.0, "Ki": 5.0, "Kd": 0.5, "firmware": servo_model.firmware.to_firmware(40.0, 5.0, 0.5),
                                                 "servo_model": servo_model.path, "load": {"inertia_kgm2": 0.02}}
                                             for j in ("left_pan", "tilt", "right_pan")}}
    tf = tmp_path / "t.json"
    tf.write_text(json.dumps(tuning))
    servos = [make_servo(i, rmap, servo_model) for i in (1, 2)]  # no servo 3
    before = [bytes(s.eeprom) for s in servos]
    with PtyServer(Emulator(servos)) as srv:
        rc = main(["export", str(tf), "--design", str(root / "studies/designs/bbcpd.toml"), "--port", srv.path])
    assert rc == 2 and "no servo answers at ID(s) 3" in capsys.readouterr().err
    assert [bytes(s.eeprom) for s in servos] == before


def test_map_without_a_required_register(root, tmp_path, servo_model):
    from headdesign.servo.protocol import RegisterMapError, load_register_map

    text = Path(servo_model.register_map).read_text()
    start = text.index("[registers.p_gain]")
    end = text.index("[registers.", start + 5)
    bad = tmp_path / "map.toml"
    bad.write_text(text[:start] + text[end:])
    with pytest.raises(RegisterMapError) as info:
        load_register_map(bad)
    assert "p_gain" in str(info.value) and info.value.file.endswith("map.toml")


def test_an_undecodable_reply_during_the_transaction_is_rolled_back(rmap, servo_model, monkeypatch):
    """A read-back whose bytes do not decode (a bit set above the sign bit: a ProtocolError in
    the register map) is a bad reply like any other: read again, and when every read-back of
    the register is bad (eight in a row) the transaction fails: the servo is restored and the
    outcome names it and the register; nothing escapes as a traceback."""
    from headdesign.servo import protocol as P

    s = make_servo(2, rmap, servo_model)
    names = list(CONFIG["registers"])
    original = _state(s, rmap, names)
    reads = {"n": 0}
    real = P.Register.decode

    def decode(self, data):
        if self.name == "position_offset":
            reads["n"] += 1
            if 3 <= reads["n"] <= 10:  # the snapshot reads it twice alike; every read-back of the RAM phase gets a bad word
                data = (0x1000 | int.from_bytes(bytes(data), "little")).to_bytes(self.size, "little")
        return real(self, data)

    monkeypatch.setattr(P.Register, "decode", decode)
    with PtyServer(Emulator([s])) as srv, Bus(srv.path, rmap) as bus:
        o = write_configuration(bus, CONFIG)
    monkeypatch.setattr(P.Register, "decode", real)
    assert reads["n"] > 10
    assert o.status == "unchanged", o
    assert "servo 2" in o.error and "position_offset" in o.error
    s.power_cycle()
    assert _state(s, rmap, names) == original


def test_the_emulator_runs_every_sample_of_a_long_gap(rmap, servo_model):
    """One count from its goal with a weak P term, the servo sticks in static friction while
    its integrator winds up: after 8 s the integrator holds e·8 s exactly (8,000 samples in one
    call; none dropped) and it has not moved. Stepping there in 100 calls gives the same."""
    def stuck_servo():
        s = make_servo(2, rmap, servo_model, gains=(1.0, 2.0, 0.0))
        now = {"t": 0.0}
        s.clock = lambda: now["t"]
        s.advance()
        s._poke(rmap.registers["torque_enable"], 1)
        s._poke(rmap.registers["goal_position"], s.center + 1)
        return s, now

    p = servo_model.parameters
    e = p.resolution_rad  # one count
    assert p.torque_per_duty_Nm * (1.0 * e + 2.0 * e * 8.0) < p.static_friction_Nm  # still stuck at 8 s
    one, t1 = stuck_servo()
    t1["t"] = 8.0
    one.advance()
    assert one._theta == 0.0 and one.peek("present_position") == one.center
    assert one._integ == pytest.approx(e * 8.0, rel=1e-9)
    many, t2 = stuck_servo()
    for k in range(1, 101):
        t2["t"] = 0.08 * k
        many.advance()
    assert (many._theta, many._integ) == pytest.approx((one._theta, one._integ), rel=1e-9, abs=1e-15)


def test_a_late_reply_does_not_hold_up_the_others(rmap, servo_model):
    """Two requests back to back, every reply late by 0.4 s: the second reply comes about as
    late as the first (the delays run side by side), not 0.4 s after it."""
    import os
    import select
    import time

    from headdesign.servo import protocol as P

    servos = [make_servo(i, rmap, servo_model) for i in (1, 2)]
    with PtyServer(Emulator(servos, Faults(late=1.0, late_s=0.4))) as srv:
        fd = os.open(srv.path, os.O_RDWR | os.O_NOCTTY)
        try:
            os.write(fd, P.build_ping(1) + P.build_ping(2))
            parser, got = P.PacketParser(), {}
            deadline = time.monotonic() + 3.0
            while len(got) < 2 and time.monotonic() < deadline:
                if select.select([fd], [], [], 0.05)[0]:
                    for pkt in parser.feed(os.read(fd, 256)):
                        got.setdefault(pkt.id, time.monotonic())
        finally:
            os.close(fd)
    assert set(got) == {1, 2}
    assert abs(got[2] - got[1]) < 0.2, got


def test_a_server_whose_pty_fails_says_why(rmap, servo_model, capsys):
    import os
    import time

    srv = PtyServer(Emulator([make_servo(1, rmap, servo_model)])).start()
    os.close(srv.master)  # the pty goes away under the server thread
    for _ in range(100):
        if not srv.alive:
            break
        time.sleep(0.02)
    assert not srv.alive and isinstance(srv.error, OSError)
    assert "emulator: stopped" in capsys.readouterr().err
    srv.stop()


def test_the_servo_state_is_locked_against_other_threads(rmap, servo_model):
    """While one thread holds the servo, a bus request waits for it; released, it is served."""
    import threading

    s = make_servo(1, rmap, servo_model)
    with PtyServer(Emulator([s])) as srv, Bus(srv.path, rmap, timeout_s=0.3, retries=0) as bus:
        done = threading.Event()
        with s.lock:
            t = threading.Thread(target=lambda: (bus.read(1, "present_position"), done.set()))
            t.start()
            assert not done.wait(0.2), "the server read the servo while another thread held it"
        t.join(2.0)
        assert done.is_set()


@pytest.mark.parametrize("late_s", [0.03, 0.203, 0.25])
def test_late_replies_across_the_timeout_and_guard_are_never_taken_for_another_request(rmap, servo_model, late_s):
    """Replies delayed from inside the driver's 50 ms timeout to past the timeout plus its
    150 ms guard (where a late reply used to be read as the next request's: "min_angle_limit:
    read back 7000, wrote 5000", and an "unchanged" claim false, about one run in 36 on this machine):
    every claim is true — "configured" means the power-cycled servo holds the configuration,
    "unchanged" that it holds what it had."""
    names = list(CONFIG["registers"])
    strays = 0
    for seed in range(4):
        s = make_servo(2, rmap, servo_model)
        original = _state(s, rmap, names)
        with PtyServer(Emulator([s], Faults(late=0.15, late_s=late_s, seed=seed))) as srv, Bus(srv.path, rmap) as bus:
            o = write_configuration(bus, CONFIG)
            strays += bus.stats["stray_replies"]
        s.power_cycle()
        after = {n: v[1] for n, v in _state(s, rmap, names).items()}
        if o.status == "configured":
            assert after == CONFIG["registers"], (late_s, seed, o, after)
        else:
            assert o.status == "unchanged" and after == {n: v[1] for n, v in original.items()}, (late_s, seed, o, after)
        assert s.peek("lock") == 1
    if late_s > 0.2:  # replies that come after the guard met later requests, and were dropped
        assert strays > 0


class _ScriptedPort:
    """A port in place of pyserial's: ``write`` queues the replies a subclass makes up."""

    def __init__(self, memory: bytes):
        self.memory, self.queue, self.in_waiting = memory, b"", 0

    def reset_input_buffer(self):
        self.queue = b""

    def flush(self):
        pass

    def read(self, n):
        out, self.queue = self.queue[:n], self.queue[n:]
        return out

    def close(self):
        pass


class _StalePort(_ScriptedPort):
    """A port where the reply to each read arrives late: during the next request, just before
    that request's own reply (the previous read was of the p_gain: 13039)."""

    def __init__(self, memory: bytes, first_stale: bytes):
        super().__init__(memory)
        self.late = first_stale

    def write(self, packet: bytes):
        [req] = P.PacketParser().feed(packet)
        addr, n = req.params[0], req.params[1]
        reply = P.build_status(req.id, 0, self.memory[addr:addr + n])
        self.queue += self.late + reply
        self.late = P.build_status(req.id, 0, (13039).to_bytes(2, "little") + self.memory[addr + 2:addr + n])


def test_a_stale_reply_of_the_same_register_size_is_not_taken(rmap):
    from headdesign.servo.bus import READ_CONTEXTS

    """The protocol numbers no request: a late 2-byte reply looks like the answer to any 2-byte
    read. Reads ask for a length that differs from the previous reads', so the stale packet is
    dropped and counted, and the real value is read — on every one of several reads in a row."""
    memory = bytearray(256)
    reg = rmap.registers["i_gain"]
    memory[reg.address:reg.address + reg.size] = (37).to_bytes(2, "little")
    bus = Bus("loop://", rmap)
    # The late reply of the read before the first: it asked for the context before 0.
    bus.port = _StalePort(bytes(memory), P.build_status(3, 0, (13039).to_bytes(2, "little") + bytes(READ_CONTEXTS - 1)))
    for _ in range(6):
        assert bus.read(3, "i_gain") == 37
    assert bus.stats["stray_replies"] >= 6


def test_an_export_cut_during_the_eeprom_save_is_repaired_by_running_it_again(rmap, servo_model):
    """The process dies after the first EEPROM write of the save (no rollback runs): the servo is
    left unlocked, its EEPROM half old, half new. The same configuration written again leaves it
    locked with the whole configuration saved — what survives a power cycle."""
    names = list(CONFIG["registers"])
    s = make_servo(2, rmap, servo_model)
    original = {n: v[1] for n, v in _state(s, rmap, names).items()}

    class Killed(BaseException):
        pass

    with PtyServer(Emulator([s])) as srv, Bus(srv.path, rmap) as bus:
        real_write, unlocked = bus.write_block, []

        def dying_write(sid, values, *a):
            real_write(sid, values, *a)
            if values == {"lock": 0}:
                unlocked.append(True)
            elif unlocked and any(rmap.registers[n].area == "eeprom" for n in values):
                raise Killed  # SIGKILL: nothing after this line runs

        bus.write_block = dying_write
        with pytest.raises(Killed):
            write_configuration(bus, CONFIG)
    assert s.peek("lock") == 0
    eeprom = {n: v[1] for n, v in _state(s, rmap, names).items()}
    assert eeprom != original and eeprom != CONFIG["registers"]  # mixed
    with PtyServer(Emulator([s])) as srv, Bus(srv.path, rmap) as bus:
        assert write_configuration(bus, CONFIG).status == "configured"
    s.power_cycle()
    assert {n: v[1] for n, v in _state(s, rmap, names).items()} == CONFIG["registers"] and s.peek("lock") == 1


def test_a_failed_save_never_writes_values_that_were_never_saved(rmap, servo_model):
    """A RAM-only change (p_gain 5000, not saved) and then an export whose EEPROM save fails
    once: the EEPROM must not end holding 5000 (what a rollback from the RAM snapshot saved),
    but the configuration, completed and verified."""
    from headdesign.servo import BusError

    names = list(CONFIG["registers"])
    s = make_servo(2, rmap, servo_model)
    with PtyServer(Emulator([s])) as srv, Bus(srv.path, rmap) as bus:
        bus.write(2, "p_gain", 5000)  # RAM only: the lock is set
        real_write, state = bus.write_block, {"unlocked": False, "failed": False}

        def flaky(sid, values, *a):
            if values == {"lock": 0}:
                state["unlocked"] = True
            elif state["unlocked"] and not state["failed"] and any(rmap.registers[n].area == "eeprom" for n in values):
                state["failed"] = True
                raise BusError(sid, "+".join(values), "no valid reply (injected)")
            real_write(sid, values, *a)

        bus.write_block = flaky
        o = write_configuration(bus, CONFIG)
    assert state["failed"] and o.status == "configured" and "completed after" in o.error
    s.power_cycle()
    saved = {n: v[1] for n, v in _state(s, rmap, names).items()}
    assert saved == CONFIG["registers"] and saved["p_gain"] != 5000


def test_neighbouring_registers_are_saved_in_one_packet(rmap, servo_model):
    """The save writes each run of neighbouring EEPROM registers as one packet: the angle
    limits together, the three gains together; a block of registers that are not neighbours
    is refused before anything is sent."""
    from headdesign.servo import BusError
    from headdesign.servo.bus import neighbour_runs

    runs = neighbour_runs(rmap, ["p_gain", "i_gain", "d_gain", "min_angle_limit", "max_angle_limit", "position_offset"])
    assert runs == [["min_angle_limit", "max_angle_limit"], ["position_offset"], ["p_gain", "d_gain", "i_gain"]]
    s = make_servo(2, rmap, servo_model)
    with PtyServer(Emulator([s])) as srv, Bus(srv.path, rmap) as bus:
        before = bus.stats["requests"]
        bus.write_block(2, {"p_gain": 100, "d_gain": 200, "i_gain": 300})
        assert bus.stats["requests"] == before + 1
        assert [s.peek(n) for n in ("p_gain", "d_gain", "i_gain")] == [100, 200, 300]
        with pytest.raises(BusError, match="neighbouring"):
            bus.write_block(2, {"p_gain": 1, "i_gain": 2})
        assert bus.stats["requests"] == before + 1


def test_sync_read_and_reg_write_with_action_through_the_driver(rmap, servo_model):
    """SYNC_READ reads a run of registers of every servo in one request (a servo whose reply
    is lost is read on its own); REG_WRITE is held by each servo until one broadcast ACTION."""
    gains = ("p_gain", "d_gain", "i_gain")
    servos = [make_servo(i, rmap, servo_model, gains=(10.0 * i, 1.0 + i, 0.1)) for i in (1, 2, 3)]
    truth = {s.servo_id: {n: s.peek(n) for n in gains} for s in servos}
    assert len({tuple(v.values()) for v in truth.values()}) == 3
    with PtyServer(Emulator(servos)) as srv, Bus(srv.path, rmap) as bus:
        before = bus.stats["requests"]
        assert bus.sync_read(gains, [1, 2, 3]) == truth
        assert bus.stats["requests"] == before + 1
        for i in (1, 2, 3):
            bus.reg_write(i, {"goal_position": 8000 + 100 * i})
        assert [bus.read(i, "goal_position") for i in (1, 2, 3)] == [8192] * 3
        bus.action()
        assert [bus.read(i, "goal_position") for i in (1, 2, 3)] == [8100, 8200, 8300]
    for seed in range(3):  # lost and corrupted replies: the missing servos are read one by one
        with PtyServer(Emulator(servos, Faults(drop=0.3, corrupt=0.2, seed=seed))) as srv, Bus(srv.path, rmap, timeout_s=0.02) as bus:
            assert bus.sync_read(gains, [1, 2, 3]) == truth


def test_a_second_device_at_the_same_id_is_refused_before_anything_is_written(root, rmap, servo_model, bbcpd):
    """Two devices set to ID 2 both take every write and both answer; the export counts the
    answers to a ping and refuses the bus, naming the ID, with nothing written."""
    from headdesign.cli.servo_commands import write_to_port
    from headdesign.errors import InputError
    from headdesign.servo import build_firmware_config, load_tuning

    tuning = root / "studies" / "gains" / "bbcpd_tuning.json"
    doc = build_firmware_config(load_tuning(tuning), bbcpd, tuning)
    servos = [make_servo(i, rmap, servo_model) for i in (1, 2, 3)] + [make_servo(2, rmap, servo_model)]
    before = [bytes(s.eeprom) + bytes(s.memory) for s in servos]
    with PtyServer(Emulator(servos)) as srv:
        with Bus(srv.path, rmap) as bus:
            assert [bus.census(i) for i in (1, 2, 3, 4)] == [1, 2, 1, 0]
        with pytest.raises(InputError, match=r"more than one device answers at ID\(s\) 2 .*nothing written"):
            write_to_port(doc, srv.path, quiet=True)
    assert [bytes(s.eeprom) + bytes(s.memory) for s in servos] == before


class _TwinPort(_ScriptedPort):
    """A port whose replies carry two bit errors that cancel in the 8-bit sum (+4 in one
    parameter byte, -4 in the next; +8/-8 the next time: independent errors): the checksum
    holds. ``bad`` says which replies."""

    def __init__(self, memory: bytes, bad):
        super().__init__(memory)
        self.bad, self.d = list(bad), 4

    def write(self, packet: bytes):
        [req] = P.PacketParser().feed(packet)
        addr, n = req.params[0], req.params[1]
        params = bytearray(self.memory[addr:addr + n])
        if self.bad.pop(0):
            params[0], params[1] = (params[0] + self.d) & 0xFF, (params[1] - self.d) & 0xFF
            self.d *= 2
        self.queue += P.build_status(req.id, 0, bytes(params))


def test_bit_errors_the_checksum_cannot_see_are_caught_by_reading_twice(rmap):
    """i_gain = 37 on the servo; a reply with +4/-4 in its two bytes (41, 252: 64553) passes
    the checksum and a single read takes it. Reads that must agree twice in a row do not."""
    memory = bytearray(256)
    reg = rmap.registers["i_gain"]
    memory[reg.address:reg.address + reg.size] = (37).to_bytes(2, "little")
    assert P.checksum(P.build_status(2, 0, bytes((41, 252)))[2:-1]) == P.checksum(P.build_status(2, 0, bytes((37, 0)))[2:-1])
    bus = Bus("loop://", rmap)
    bus.port = _TwinPort(bytes(memory), [True])
    assert bus.read(2, "i_gain") == 64553  # what the checksum lets through
    for bad in ([True, False, False], [False, True, False, False], [True, True, False, False, False]):
        bus.port = _TwinPort(bytes(memory), bad)
        assert bus.read_confirmed(2, ["i_gain"]) == {"i_gain": 37}


class _TwinSnapshot(Emulator):
    """Reads 1-8 get a checksum-preserving error in their first two parameter bytes, one read
    in three; the first write of the gains answers with an error (the RAM phase fails)."""

    def __init__(self, servos, rmap):
        super().__init__(servos)
        self.reads, self.gain_at, self.failed = 0, rmap.registers["p_gain"].address, False

    def handle(self, pkt):
        reply = super().handle(pkt)
        if pkt.instruction_or_error == P.READ:
            self.reads += 1
            if self.reads <= 8 and self.reads % 3 == 1:
                [st] = P.PacketParser(status=True).feed(reply)
                d = 1 << (self.reads % 5)
                params = bytes(((st.params[0] + d) & 0xFF, (st.params[1] - d) & 0xFF)) + st.params[2:]
                return P.build_status(st.id, 0, params)
        if pkt.instruction_or_error == P.WRITE and pkt.params[0] == self.gain_at and not self.failed:
            self.failed = True
            return P.build_status(pkt.id, 0x20)
        return reply


def test_a_rollback_never_writes_back_a_value_the_checksum_let_through_wrong(rmap, servo_model):
    """The snapshot a rollback writes back is read with two replies that must agree: with
    checksum-preserving errors in the snapshot's replies and a failed RAM phase, the servo's
    RAM ends as it was (a single read per register wrote the corrupted values back, and said
    "unchanged")."""
    names = list(CONFIG["registers"])
    s = make_servo(2, rmap, servo_model)
    original = {n: s.peek(n) for n in names}
    with PtyServer(_TwinSnapshot([s], rmap)) as srv, Bus(srv.path, rmap) as bus:
        o = write_configuration(bus, CONFIG)
    assert o.status == "unchanged" and "0x20" in o.error
    assert {n: s.peek(n) for n in names} == original and s.peek("lock") == 1


@pytest.mark.slow
def test_checksum_preserving_bit_errors_never_make_a_false_claim(rmap, servo_model):
    """40 seeded transactions with two-bit errors that keep the checksum (the ``twin_bits``
    fault) on up to a fifth of the replies, with lost replies beside: every "configured" holds
    the configuration after a power cycle, every "unchanged" what the servo had, RAM too (the
    rollback writes back values read twice alike), and every servo ends locked."""
    names = list(CONFIG["registers"])
    rng = random.Random(7)
    tally = {"configured": 0, "unchanged": 0, "false": 0}
    for run in range(40):
        s = make_servo(2, rmap, servo_model)
        original = _state(s, rmap, names)
        faults = Faults(twin_bits=rng.uniform(0.1, 0.3), drop=rng.uniform(0.05, 0.3), seed=run)
        with PtyServer(Emulator([s], faults)) as srv, Bus(srv.path, rmap, timeout_s=0.01) as bus:
            o = write_configuration(bus, CONFIG)
        ram = {n: s.peek(n) for n in names}
        locked = s.peek("lock") == 1
        s.power_cycle()
        after = {n: v[1] for n, v in _state(s, rmap, names).items()}
        if o.status == "configured" and after == CONFIG["registers"] == ram and locked:
            tally["configured"] += 1
        elif o.status == "unchanged" and after == {n: v[1] for n, v in original.items()} and locked \
                and ram == {n: v[0] for n, v in original.items()}:
            tally["unchanged"] += 1
        else:
            tally["false"] += 1
            print(f"run {run}: {o}, RAM {ram}, saved {after}, locked {locked}")
    print("twin-bit tally:", json.dumps(tally))
    assert tally["false"] == 0 and tally["configured"] > 20


def test_a_servo_left_unlocked_with_no_journal_is_named_and_written_whole(root, rmap, servo_model, bbcpd, capsys):
    """A servo another tool left unlocked, its EEPROM part written (no journal of ours names
    it): the export says so on stderr, naming the servo, and leaves every servo configured and
    locked — what a power cycle keeps."""
    from headdesign.cli.servo_commands import write_to_port
    from headdesign.servo import build_firmware_config, load_tuning

    tuning = root / "studies" / "gains" / "bbcpd_tuning.json"
    doc = build_firmware_config(load_tuning(tuning), bbcpd, tuning)
    servos = [make_servo(i, rmap, servo_model) for i in (1, 2, 3)]
    with PtyServer(Emulator(servos)) as srv:
        with Bus(srv.path, rmap) as bus:
            bus.write(3, "lock", 0)
            bus.write(3, "p_gain", 1)  # saved: the EEPROM now mixed
        assert write_to_port(doc, srv.path, quiet=True) == 0
    err = capsys.readouterr().err
    assert "servo 3: found unlocked" in err and "servo 1" not in err and "servo 2" not in err
    for s, want in zip(servos, doc["servos"]):
        s.power_cycle()
        assert {n: s.peek(n) for n in want["registers"]} == want["registers"] and s.peek("lock") == 1
