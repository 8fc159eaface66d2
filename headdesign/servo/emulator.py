"""A bus-servo emulator that speaks the register-map protocol on a pseudo-terminal.

Each emulated servo holds a register file with EEPROM semantics: EEPROM-area registers written
while the ``lock`` register is 0 persist across :meth:`EmulatedServo.power_cycle`; RAM does
not. When torque is enabled it moves: the servo model of :mod:`headdesign.servo.simulate` (the same
firmware loop the tuning uses) runs with the gains in its registers, advanced by wall-clock time
in firmware samples. Faults are injected on request (:class:`Faults`), seeded.

Positions are the STS's: the ``position_offset`` register (the zero calibration's) is subtracted
from the encoder's count in ``present_position`` and added to ``goal_position`` before the loop
sees it, and the angle limits hold the goal in that corrected count.

``headdesign servo emulate --pty`` prints the pty path; tests talk to it through pyserial.
"""

from __future__ import annotations

import os
import random
import sys
import threading
import time
from dataclasses import dataclass

import numpy as np

from . import protocol as P
from .firmware import count_to_joint, encoder_center, joint_to_count
from ._loop import loop_step, make_loop
from .parameters import ServoModel
from .servo_load import ServoLoad
from .simulate import Gains


_DEVICE_DECODE = P.Register.decode
"""The servo's own reading of its memory, fixed at import: a test that makes the host's decoding
fail (a corrupted reply) does not reach into the device's firmware."""

MOVING_WINDOW_S = 0.05
"""The ``moving`` register says 1 while the shaft turns faster than one encoder count in this
long (a servo knows its speed from its encoder's counts): a shaft that creeps by less, held by
friction while the integrator winds, is at rest for the flag, as on a real servo."""


@dataclass
class Faults:
    """Probabilities per request (0..1) and switches for injected faults."""

    drop: float = 0.0            # the reply is lost
    corrupt: float = 0.0         # one reply byte is flipped
    bad_checksum: float = 0.0    # the reply's checksum is wrong
    late: float = 0.0            # the reply comes after ``late_s``
    late_s: float = 0.2
    reset_mid_write: float = 0.0  # a write is half applied, then the servo resets (RAM lost)
    collision: float = 0.0       # garbage from another talker precedes the reply
    twin_bits: float = 0.0       # two reply bits changed so that the checksum still holds
    lost: float = 0.0            # the request never reaches the servo (not executed, no reply)
    missing_ids: tuple[int, ...] = ()
    never_stops: tuple[int, ...] = ()
    """IDs whose ``moving`` register says moving for ever (a servo hunting about its goal, a
    broken flag): a host that waits for it to stop must give up and say so."""
    schedule: tuple[tuple[int, str], ...] = ()
    """Faults at given requests: ``(n, kind)`` hits the emulator's ``n``-th request (from 1)
    with ``kind`` — ``"lost"``, ``"drop"`` or ``"late"`` (by ``late_s``) — on top of the
    probabilities: a fault a test places exactly."""
    seed: int = 0

    SCHEDULED = ("lost", "drop", "late")


class EmulatedServo:
    """One servo: register file, EEPROM store, and the moving model."""

    MODEL_NUMBER = 777
    """What the emulated servo answers at ``model_number``: the STS3215's (SMS_STS.h); the
    HT-S-4315's is not public."""

    FACTORY_GAINS = (40.0, 5.0, 0.5)
    """Gains in the registers of a new servo, SI (duty/rad, duty/(rad·s), duty·s/rad)."""

    def __init__(self, servo_id: int, rmap: "P.RegisterMap", model: ServoModel, load: ServoLoad, defaults: dict[str, int] | None = None,
                 gains: tuple[float, float, float] | None = None):
        self.rmap = rmap
        self.model = model
        self.load = load
        self.memory = bytearray(256)
        self.eeprom = bytearray(256)  # what survives a power cycle
        regs = rmap.registers
        self.center = encoder_center(model.parameters)
        init = {"id": servo_id, "lock": 1, "torque_enable": 0, "present_position": self.center, "goal_position": self.center}
        for name, g in zip(("p_gain", "i_gain", "d_gain"), gains or self.FACTORY_GAINS):
            init[name] = regs[name].to_raw(g)
        for name, v in {**init, **(defaults or {})}.items():
            if name in regs:
                self._poke(regs[name], v)
        # Factory values a new servo has: the full angle range and the full torque, its model number.
        factory = {"min_angle_limit": "min", "max_angle_limit": "max", "max_torque": "max", "model_number": self.MODEL_NUMBER}
        for name, v in factory.items():
            if name in regs and name not in (defaults or {}):
                self._poke(regs[name], getattr(regs[name], v) if isinstance(v, str) else v)
        # The servo's hidden truth: it starts at rest at its encoder centre.
        self.eeprom[:] = self.memory
        self.pending: tuple[int, bytes] | None = None
        """A REG_WRITE waiting for ACTION: (address, data)."""
        self.resets = 0
        self.clock = time.monotonic
        """Where the servo's time comes from: wall clock, or an emulator's virtual bus clock."""
        self._theta = 0.0
        self._omega = 0.0
        self._integ = 0.0
        self._e_prev = 0.0
        self._t_last = None
        self.stuck_moving = False
        """The ``never_stops`` fault: ``moving`` reads 1 whatever the shaft does."""
        self.lock = threading.RLock()
        """Held by every method that reads or changes the servo: the pty server's thread and
        a test (or a power cycle) may call at the same time."""
        self._reset_ram()

    # register file -------------------------------------------------------------------
    def _poke(self, reg, raw: int):
        self.memory[reg.address:reg.address + reg.size] = reg.encode(int(raw))

    def peek(self, name: str) -> int:
        reg = self.rmap.registers[name]
        with self.lock:
            return _DEVICE_DECODE(reg, bytes(self.memory[reg.address:reg.address + reg.size]))

    @property
    def servo_id(self) -> int:
        return self.peek("id")

    def read(self, address: int, length: int) -> bytes:
        with self.lock:
            self.advance()
            return bytes(self.memory[address:address + length])

    def write(self, address: int, data: bytes, partial: bool = False) -> None:
        """Write bytes; read-only registers keep their values, goal positions are clamped to
        the angle limits, EEPROM-area bytes persist when unlocked. ``partial`` applies only
        the first half and then resets the servo (an injected fault)."""
        with self.lock:
            self.advance()
            n = len(data)
            if partial:
                n = max(1, n // 2)
            keep = {reg.name: bytes(self.memory[reg.address:reg.address + reg.size]) for reg in self.rmap.registers.values()
                    if reg.access == "r" and reg.address < address + n and address < reg.address + reg.size}
            self.memory[address:address + n] = data[:n]
            for name, old in keep.items():
                reg = self.rmap.registers[name]
                self.memory[reg.address:reg.address + reg.size] = old
            self._clamp_goal()
            if "present_position" in self.rmap.registers:
                self._sync_position()  # a new position_offset moves the count at once
            unlocked = self.peek("lock") == 0
            for reg in self.rmap.registers.values():
                if reg.area == "eeprom" and address <= reg.address < address + n and unlocked:
                    self.eeprom[reg.address:reg.address + reg.size] = self.memory[reg.address:reg.address + reg.size]
            if partial:
                self.power_cycle()

    def action(self) -> None:
        """ACTION: apply the pending REG_WRITE, if any (as one write)."""
        with self.lock:
            if self.pending is not None:
                address, data = self.pending
                self.pending = None
                self.write(address, data)

    def power_cycle(self) -> None:
        """RAM is lost; EEPROM-area registers come back from the EEPROM store, the torque limit
        from the maximum torque, the goal is where the servo stands, the lock is set."""
        with self.lock:
            ram_defaults = bytearray(256)
            for reg in self.rmap.registers.values():
                if reg.area == "eeprom":
                    ram_defaults[reg.address:reg.address + reg.size] = self.eeprom[reg.address:reg.address + reg.size]
            self.memory[:] = ram_defaults
            self._reset_ram()
            self.resets += 1
            self._t_last = None
            self.pending = None

    def _reset_ram(self) -> None:
        regs = self.rmap.registers
        self._poke(regs["lock"], 1)
        if "torque_limit" in regs and "max_torque" in regs:
            self._poke(regs["torque_limit"], self.peek("max_torque"))
        for name, value in self._sensors().items():
            if name in regs:
                self._poke(regs[name], value)
        if "present_position" in regs:
            self._sync_position()
            if "goal_position" in regs:
                self._poke(regs["goal_position"], self.peek("present_position"))

    def _sensors(self) -> dict[str, int]:
        """Read-only registers a servo fills itself: the supply voltage, a room temperature."""
        regs = self.rmap.registers
        out = {}
        if "present_voltage" in regs:
            out["present_voltage"] = regs["present_voltage"].to_raw(self.model.parameters.supply_voltage_V)
        if "present_temperature" in regs:
            out["present_temperature"] = regs["present_temperature"].to_raw(25.0)
        return out

    def _clamp_goal(self) -> None:
        """A goal beyond the angle limits is held at the limit (the firmware does the same)."""
        regs = self.rmap.registers
        if not all(n in regs for n in ("goal_position", "min_angle_limit", "max_angle_limit")):
            return
        lo, hi = self.peek("min_angle_limit"), self.peek("max_angle_limit")
        if lo < hi:
            g = self.peek("goal_position")
            if not lo <= g <= hi:
                self._poke(regs["goal_position"], min(max(g, lo), hi))

    # motion ---------------------------------------------------------------------------
    def _gains_si(self) -> Gains:
        """The gains in the registers, in SI (the map's gain registers count SI units)."""
        regs = self.rmap.registers
        return Gains(*(regs[n].from_raw(self.peek(n)) for n in ("p_gain", "i_gain", "d_gain")))

    def _offset(self) -> int:
        """The ``position_offset`` register's count (0 for a map without one)."""
        return self.peek("position_offset") if "position_offset" in self.rmap.registers else 0

    def _sync_position(self):
        reg = self.rmap.registers["present_position"]
        raw = int(np.clip(joint_to_count(self._theta, self.model.parameters) - self._offset(), reg.min, reg.max))
        self._poke(reg, raw)

    def place(self, theta_rad: float) -> None:
        """Turn the shaft to ``theta_rad`` by hand (torque off, or overpowered) and let go: at
        rest there, the goal where it stands (a servo holds where it is put)."""
        with self.lock:
            self.advance()
            self._theta, self._omega, self._integ, self._e_prev = float(theta_rad), 0.0, 0.0, 0.0
            self._sync_position()
            if "goal_position" in self.rmap.registers:
                self._poke(self.rmap.registers["goal_position"], self.peek("present_position"))

    def advance(self, now: float | None = None) -> None:
        """Run the firmware loop up to ``now`` (its clock's time, in whole samples), every
        sample of it: once a sample leaves the whole loop state as it was (at rest on the goal,
        or stuck with the integrator held), the samples after it would too and are skipped."""
        with self.lock:
            now = self.clock() if now is None else now
            if self._t_last is None:
                self._t_last = now
                return
            Ts = self.model.parameters.sample_period_s
            n = int((now - self._t_last) / Ts + 1e-6)  # whole samples; round-off in the clocks loses none
            if n <= 0:
                return
            self._t_last += n * Ts
            if self.peek("torque_enable") == 0:
                return
            g = self._gains_si()
            c = make_loop(self.model.parameters, self.load, (g.kp, g.ki, g.kd), 1)
            goal = count_to_joint(self.peek("goal_position") + self._offset(), self.model.parameters)
            state = tuple(np.array([v]) for v in (self._theta, self._omega, self._integ, self._e_prev))
            r = np.array([goal])
            for _ in range(n):
                nxt = loop_step(c, *state, r)[:4]
                if all(np.array_equal(a, b) for a, b in zip(nxt, state)):
                    break  # a fixed point of the loop: every later sample is the same
                state = nxt
            self._theta, self._omega, self._integ, self._e_prev = (float(x[0]) for x in state)
            self._sync_position()
            if "moving" in self.rmap.registers:
                # as a servo measures it: by its encoder — faster than a count per MOVING_WINDOW_S
                still = abs(self._omega) * MOVING_WINDOW_S < self.model.parameters.resolution_rad
                self._poke(self.rmap.registers["moving"], int(not still or self.stuck_moving))


class Emulator:
    """A bus of emulated servos; :meth:`handle` answers one request packet."""

    def __init__(self, servos: list[EmulatedServo], faults: Faults | None = None, virtual_dt_s: float | None = None):
        """``virtual_dt_s``: run the servos on a virtual clock that advances by this much per
        request received (a model of the bus time per transaction), so that a host using the
        same clock (``Bus(virtual_dt_s=...)``) records logs independent of CPU load."""
        self.servos = list(servos)
        """The devices on the bus, in the order they answer; two may share an ID (a wiring
        mistake the host must notice: both answer)."""
        self.faults = faults or Faults()
        self.rng = random.Random(self.faults.seed)
        self.log: list[str] = []
        self.requests = 0
        """Requests received so far (what ``Faults.schedule`` counts)."""
        self._schedule = dict(self.faults.schedule)
        for n, kind in self._schedule.items():
            if kind not in Faults.SCHEDULED:
                raise ValueError(f"Faults.schedule: request {n}: {kind!r} is not one of {', '.join(Faults.SCHEDULED)}")
        self._parser = P.PacketParser()
        self._forced: str | None = None  # the scheduled fault of the request being handled
        self._late: list[tuple[float, bytes]] = []
        self.virtual_dt_s = virtual_dt_s
        self.vclock = 0.0
        if virtual_dt_s:
            for s in servos:
                s.clock = lambda: self.vclock
        for s in servos:
            if s.servo_id in self.faults.never_stops:
                s.stuck_moving = True

    def _devices(self, sid) -> list[EmulatedServo]:
        """The devices that answer to ``sid`` (all of them for the broadcast ID)."""
        if sid == P.BROADCAST_ID:
            return list(self.servos)
        if sid in self.faults.missing_ids:
            return []
        return [s for s in self.servos if s.servo_id == sid]

    def place(self, request: int, kind: str) -> None:
        """A fault at the ``request``-th request (from 1), as ``Faults.schedule`` places them:
        for a test that decides where while the bus runs."""
        if kind not in Faults.SCHEDULED:
            raise ValueError(f"{kind!r} is not one of {', '.join(Faults.SCHEDULED)}")
        self._schedule[request] = kind

    def receive(self, data: bytes) -> bytes:
        """Bytes from the host, in pieces of any size: the replies to the requests they
        complete (what a pty or a port carries back)."""
        out = b""
        for pkt in self._parser.feed(data):
            out += self.handle(pkt) or b""
        return out

    def handle(self, pkt: "P.Packet") -> bytes | None:
        """The reply bytes to a request (None: no reply), with faults applied. A reply the
        ``late`` fault delays is not returned: :meth:`late_replies` gives it when it is due.
        Every device that answers to the ID replies, one after the other. A request the
        ``lost`` fault hits never reached the servos: nothing is executed."""
        f, rng = self.faults, self.rng
        if self.virtual_dt_s:
            self.vclock += self.virtual_dt_s
        self.requests += 1
        self._forced = self._schedule.get(self.requests)
        ins, sid = pkt.instruction_or_error, pkt.id
        if self._forced == "lost" or (f.lost and rng.random() < f.lost):
            self.log.append(f"request {self.requests} to {sid} lost")
            return None
        if ins == P.SYNC_WRITE:
            addr, length = pkt.params[0], pkt.params[1]
            body = pkt.params[2:]
            for k in range(0, len(body), length + 1):
                for s in self._devices(body[k]):
                    s.write(addr, bytes(body[k + 1:k + 1 + length]), partial=rng.random() < f.reset_mid_write)
            return None
        if ins == P.SYNC_READ:  # each listed servo answers in turn, as if read one by one
            addr, length = pkt.params[0], pkt.params[1]
            out = b"".join(self._faulty(i, P.build_status(i, 0, s.read(addr, length))) or b""
                           for i in pkt.params[2:] for s in self._devices(i))
            return out or None
        if ins not in (P.PING, P.READ, P.WRITE, P.REG_WRITE, P.ACTION):
            return None  # the SCS protocol has no instruction-error bit: an instruction it does not know gets no reply
        out = b""
        for s in self._devices(sid):
            reply_params = b""
            if ins == P.READ:
                reply_params = s.read(pkt.params[0], pkt.params[1])
            elif ins == P.WRITE:
                partial = rng.random() < f.reset_mid_write
                s.write(pkt.params[0], bytes(pkt.params[1:]), partial=partial)
                if partial:
                    self.log.append(f"servo {sid} reset during a write")
                    continue
            elif ins == P.REG_WRITE:
                s.pending = (pkt.params[0], bytes(pkt.params[1:]))
            elif ins == P.ACTION:
                s.action()
            if sid != P.BROADCAST_ID:
                out += self._faulty(sid, P.build_status(sid, 0, reply_params)) or b""
        return out or None

    def _faulty(self, sid: int, reply: bytes) -> bytes | None:
        """A reply with the injected faults applied (None: lost or delayed)."""
        f, rng = self.faults, self.rng
        forced = self._forced
        if rng.random() < f.drop or forced == "drop":
            self.log.append(f"dropped reply to {sid}")
            return None
        out = bytearray(reply)
        if rng.random() < f.bad_checksum:
            out[-1] ^= 0x5A
        if rng.random() < f.corrupt:
            k = rng.randrange(2, len(out))
            out[k] ^= 1 << rng.randrange(8)
        if rng.random() < f.twin_bits and len(out) > 6:
            # +d in one byte and -d in another: the 8-bit sum, so the checksum, is the same
            # (the checksum detects no such pair; only the host's own checks can)
            i, j = rng.sample(range(2, len(out) - 1), 2)
            d = 1 << rng.randrange(8)
            out[i], out[j] = (out[i] + d) & 0xFF, (out[j] - d) & 0xFF
        if rng.random() < f.collision:
            out = bytearray(rng.randbytes(rng.randrange(1, 6))) + out
        if rng.random() < f.late or forced == "late":
            self._late.append((time.monotonic() + f.late_s, bytes(out)))
            self.log.append(f"late reply to {sid}")
            return None
        return bytes(out)

    def late_replies(self, now: float | None = None) -> list[bytes]:
        """The delayed replies that are due at ``now`` (monotonic clock), oldest first."""
        now = time.monotonic() if now is None else now
        due = [r for t, r in self._late if t <= now]
        self._late = [(t, r) for t, r in self._late if t > now]
        return due

    def next_late_s(self, now: float | None = None) -> float | None:
        """Seconds until the next delayed reply is due, or None."""
        now = time.monotonic() if now is None else now
        return max(0.0, min(t for t, _ in self._late) - now) if self._late else None


class PtyServer:
    """Serve an :class:`Emulator` on a pseudo-terminal in a background thread."""

    def __init__(self, emulator: Emulator):
        import tty

        self.emulator = emulator
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        self.path = os.ttyname(self.slave)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self.error: BaseException | None = None
        """Why the server thread ended, if it ended on its own (the pty closed, a bug)."""

    def start(self) -> "PtyServer":
        self._thread.start()
        return self

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()

    def _run(self):
        import select

        try:
            while not self._stop.is_set():
                wait = self.emulator.next_late_s()
                r, _, _ = select.select([self.master], [], [], 0.02 if wait is None else min(0.02, wait))
                for s in self.emulator.servos:
                    s.advance()
                for reply in self.emulator.late_replies():
                    os.write(self.master, reply)
                if not r:
                    continue
                reply = self.emulator.receive(os.read(self.master, 1024))
                if reply:
                    os.write(self.master, reply)
        except BaseException as e:  # noqa: BLE001 - kept for whoever stops the server, and said
            if not self._stop.is_set():
                self.error = e
                print(f"headdesign servo emulator: stopped: {type(e).__name__}: {e}", file=sys.stderr, flush=True)

    def stop(self):
        self._stop.set()
        self._thread.join(timeout=1.0)
        for fd in (self.master, self.slave):
            try:
                os.close(fd)
            except OSError:
                pass

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()
