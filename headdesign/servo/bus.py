"""The RS485 bus driver: register-map-driven transactions over pyserial, with retries.

Transport: ``serial.serial_for_url`` — a real port (``/dev/ttyUSB0``), a pty from the emulator,
or ``loop://``. Every request that expects a reply waits ``timeout_s`` and is retried
``retries`` times on a timeout or a bad packet; then :class:`BusError` names the servo and the
register.

Writing a configuration is a transaction (:func:`write_configuration`): snapshot the current
values, write them to RAM with the EEPROM locked, read every register back and compare, and only
then save the EEPROM-area registers (markers in RAM first, so that the read-back after the save
can tell the saved values from the RAM phase's: :func:`_save_eeprom`). A failure
before the save restores the RAM snapshot (the EEPROM was never unlocked: the servo is
``unchanged``; if that restore fails, RAM may hold part of the new values: ``in-doubt``, kept in
the journal); a failure during the save completes it (saving the RAM snapshot would write
values the servo may never have saved), and the outcome says which servo and register failed.
Nothing is written when any value is out of range.
"""

from __future__ import annotations

import time
from contextlib import contextmanager
from dataclasses import dataclass, replace

try:
    from termios import error as _TermiosError
except ImportError:  # not POSIX
    _TermiosError = OSError

import numpy as np

from ..errors import HeadDesignError
from . import protocol as P
from .step_log import StepLog


def _span(regs) -> tuple[int, int]:
    """(first address, bytes) of registers that tile one range, in address order."""
    return regs[0].address, regs[-1].address + regs[-1].size - regs[0].address


def _port_errors() -> tuple[type[BaseException], ...]:
    import serial

    return (OSError, _TermiosError, serial.SerialException)


READ_CONTEXTS = 4
"""Consecutive reads ask for this many different lengths (see :meth:`Bus.read`): a reply later
than the timeout is dropped unless it comes more than this many requests late."""


class BusError(HeadDesignError):
    """A bus transaction failed: the servo, the register and why."""

    def __init__(self, servo_id, register: str, reason: str):
        self.servo_id, self.register, self.reason = servo_id, register, reason
        super().__init__(f"servo {servo_id}: {register}: {reason}")


class UndecodableReply(BusError):
    """A reply whose bytes the register map cannot decode: a bad reply, like any other."""


class Bus:
    """A half-duplex bus of servos that share one register map."""

    def __init__(self, url: str, rmap: "P.RegisterMap", baudrate: int = 1_000_000, timeout_s: float = 0.05, retries: int = 3,
                 virtual_dt_s: float | None = None):
        import serial

        self.url = url

        try:
            self.port = serial.serial_for_url(url, baudrate=baudrate, timeout=timeout_s)
        except (serial.SerialException, ValueError) as e:
            raise BusError("-", "port", f"cannot open {url!r}: {e}") from None
        self.rmap = rmap
        self.timeout_s = timeout_s
        self.retries = retries
        self.parser = P.PacketParser(status=True)
        self.stats = {"requests": 0, "retries": 0, "timeouts": 0, "stray_replies": 0}
        self.virtual_dt_s = virtual_dt_s
        """With an emulator on a virtual clock: the same bus time per request (see Emulator)."""
        self.vclock = 0.0
        self.guard_s = 3 * timeout_s
        """After a timeout, how long the line must stay quiet before a retry, s."""

    def close(self):
        self.port.close()

    def now(self) -> float:
        """Bus time, s: the wall clock, or the virtual clock shared with an emulator."""
        return self.vclock if self.virtual_dt_s else time.monotonic()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # transport ------------------------------------------------------------------------
    @contextmanager
    def _port_guard(self, sid):
        """The adapter unplugged, the pty closed: a BusError of one line, not a traceback."""
        try:
            yield
        except _port_errors() as e:
            raise BusError(sid, "port", f"the port {self.url!r} stopped working: {' '.join(str(e).split()) or type(e).__name__}") from None

    def _send(self, packet: bytes, tick: bool = False) -> "P.PacketParser":
        """Drain stale bytes, send ``packet``; returns a fresh parser for its replies.
        ``tick`` advances the virtual clock (one transaction's bus time)."""
        self.port.reset_input_buffer()
        self.parser = P.PacketParser(status=True)
        if tick and self.virtual_dt_s:
            self.vclock += self.virtual_dt_s
        self.port.write(packet)
        self.port.flush()
        return self.parser

    def _quiet(self) -> None:
        """After a timeout: read and drop whatever comes until the line has been quiet for
        ``guard_s`` (at most four guards in all), so that a late reply to the request that timed
        out is dropped here, not taken for the next request's. A reply later than that cannot
        be told from the next request's by its bytes (a write's acknowledgement is ``FF FF ID
        02 ERR CHK`` for every write): no claim rests on an acknowledgement alone (see
        :func:`write_configuration`)."""
        parser = P.PacketParser(status=True)
        start = time.monotonic()
        quiet_since = start
        while (now := time.monotonic()) - quiet_since < self.guard_s and now - start < 4 * self.guard_s:
            data = self.port.read(max(1, self.port.in_waiting or 1))
            if data:
                quiet_since = time.monotonic()
                self.stats["stray_replies"] += len(parser.feed(data))
            elif not isinstance(self.port.timeout, (int, float)) or self.port.timeout == 0:
                time.sleep(0.001)

    def _replies(self, parser: "P.PacketParser", seconds: float):
        """The packets that arrive within ``seconds``, as they arrive (a half-duplex adapter,
        or loop://, echoes the request itself: the caller tells it from a reply)."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            yield from parser.feed(self.port.read(max(1, self.port.in_waiting or 1)))

    def _request(self, sid: int, packet: bytes, what: str, reply: bool = True, length: int = 0) -> "P.Packet | None":
        """Send a request; return its reply: from ``sid``, with ``length`` parameter bytes.
        A status packet from another servo or of another length (the late reply of an earlier
        request, a second device) is dropped, not taken for this request's."""
        with self._port_guard(sid):
            return self._exchange(sid, packet, what, reply, length)

    def _exchange(self, sid: int, packet: bytes, what: str, reply: bool, length: int) -> "P.Packet | None":
        self.stats["requests"] += 1
        for attempt in range(self.retries + 1):
            if attempt:
                self.stats["retries"] += 1
            parser = self._send(packet, tick=True)
            if not reply:
                return None
            for pkt in self._replies(parser, self.timeout_s):
                if pkt.id == sid and bytes(pkt.raw) != packet and len(pkt.params) == length:
                    return pkt
                self.stats["stray_replies"] += 1
            self.stats["timeouts"] += 1
            self._quiet()
        raise BusError(sid, what, f"no valid reply after {self.retries + 1} tries ({self.timeout_s * 1e3:.0f} ms each)")

    # operations -----------------------------------------------------------------------
    def ping(self, sid: int) -> bool:
        try:
            self._request(sid, P.build_ping(sid), "ping")
            return True
        except BusError:
            return False

    def census(self, sid: int) -> int:
        """How many devices answer to ``sid``: pings, each followed by every valid status from
        ``sid`` for the whole timeout (a second device set to the same ID answers every ping).
        One window can also hold the late answer to an earlier ping (one that timed out, or
        that a busy host or adapter delayed): so the count is the one two pings in a row agree
        on (after a silent window the line must go quiet first); 0 when ``retries + 1`` pings in a row get no
        answer. If no two agree, the count seen most often (the larger on a tie)."""
        packet = P.build_ping(sid)
        counts: list[int] = []
        silent = 0
        with self._port_guard(sid):
            for _ in range(2 * (self.retries + 1)):
                self.stats["requests"] += 1
                parser = self._send(packet)
                n = sum(1 for p in self._replies(parser, self.timeout_s) if p.id == sid and bytes(p.raw) != packet and not p.params)
                if n and counts and counts[-1] == n:
                    return n
                counts.append(n)
                silent = 0 if n else silent + 1
                if silent > self.retries:
                    return 0
                if not n:
                    self._quiet()
        seen = [c for c in counts if c]
        return max(seen, key=lambda c: (seen.count(c), c)) if seen else 0

    def read(self, sid: int, name: str) -> int:
        """One register (see :meth:`read_block`)."""
        return self.read_block(sid, [name])[name]

    def read_block(self, sid: int, names) -> dict[str, int]:
        """Registers at neighbouring addresses in one READ. The read asks for 0-3 bytes more
        than the registers have, a different count on consecutive reads: the protocol numbers
        no request, so the reply's length is what tells this read's reply from a late one to an
        earlier read of the same size."""
        regs = self._run(sid, names)
        what = "+".join(r.name for r in regs)
        start, size = _span(regs)
        extra = self.stats["requests"] % READ_CONTEXTS
        n = size + extra if start + size + extra <= 256 else size
        pkt = self._checked(sid, what, self._request(sid, P.build_read(sid, (start, n)), what, length=n))
        return self._decode(sid, regs, start, bytes(pkt.params))

    def read_confirmed(self, sid: int, names) -> dict[str, int]:
        """Registers read until two replies agree, each run of neighbours in one READ: a reply
        whose bytes changed in a way the 8-bit checksum cannot see (two bit errors that cancel
        in the sum) is not taken for the servo's value."""
        out = {}
        for run in neighbour_runs(self.rmap, names):
            last = None
            for _ in range(2 * (self.retries + 1)):
                try:
                    got = self.read_block(sid, run)
                except UndecodableReply:
                    got = None  # a bad reply, like one that disagrees
                if got is not None and got == last:
                    break
                last = got
            else:
                raise BusError(sid, "+".join(run), f"{2 * (self.retries + 1)} reads, no two in a row agree")
            out.update(got)
        return out

    def write(self, sid: int, name: str, raw: int) -> None:
        self.write_block(sid, {name: raw})

    def write_block(self, sid: int, values: dict[str, int], instruction: int = P.WRITE) -> None:
        """Registers at neighbouring addresses in one WRITE packet (a servo applies a packet
        whole). ``values`` must tile one address range without gaps. ``instruction`` REG_WRITE
        holds the packet in the servo until :meth:`action`."""
        regs = self._run(sid, values)
        data = b"".join(self._encode(sid, r, values[r.name]) for r in regs)
        what = "+".join(r.name for r in regs)
        build = P.build_reg_write if instruction == P.REG_WRITE else P.build_write
        self._checked(sid, what, self._request(sid, build(sid, regs[0].address, data), what))

    def reg_write(self, sid: int, values: dict[str, int]) -> None:
        """REG_WRITE: the servo holds one such packet and applies it at ACTION."""
        self.write_block(sid, values, P.REG_WRITE)

    def action(self, sid: int = P.BROADCAST_ID) -> None:
        """ACTION: the held REG_WRITE takes effect (at every servo at once for broadcast)."""
        if sid == P.BROADCAST_ID:
            self._request(sid, P.build_action(sid), "action", reply=False)
        else:
            self._checked(sid, "action", self._request(sid, P.build_action(sid), "action"))

    def sync_write(self, name: str, values: dict[int, int]) -> None:
        reg = self._reg(P.BROADCAST_ID, name)
        data = {sid: self._encode(sid, reg, raw) for sid, raw in values.items()}  # all checked before sending
        self._request(P.BROADCAST_ID, P.build_sync_write(reg.address, reg.size, data), name, reply=False)

    def sync_read(self, names, ids) -> dict[int, dict[str, int]]:
        """Registers at neighbouring addresses of several servos, one SYNC_READ: each servo
        answers in turn. A servo whose reply is missing or bad is read on its own
        (:meth:`read_block`), so the result has every servo or a BusError names the one that
        does not answer."""
        regs = self._run(P.BROADCAST_ID, names)
        start, size = _span(regs)
        ids = list(ids)
        packet = P.build_sync_read(start, size, ids)
        got: dict[int, dict[str, int]] = {}
        with self._port_guard("-"):
            self.stats["requests"] += 1
            parser = self._send(packet)
            for pkt in self._replies(parser, self.timeout_s * len(ids)):
                if pkt.id in ids and pkt.id not in got and len(pkt.params) == size and not pkt.instruction_or_error:
                    try:
                        got[pkt.id] = self._decode(pkt.id, regs, start, bytes(pkt.params))
                    except UndecodableReply:
                        pass
                else:
                    self.stats["stray_replies"] += 1
                if len(got) == len(ids):
                    break
        if len(got) < len(ids):
            with self._port_guard("-"):
                self._quiet()  # the missing replies may still come: let the line go quiet
        return {sid: got[sid] if sid in got else self.read_block(sid, [r.name for r in regs]) for sid in ids}

    def _run(self, sid, names) -> list:
        """The registers ``names``, in address order; they must tile one range without gaps."""
        regs = sorted((self._reg(sid, n) for n in names), key=lambda r: r.address)
        if not regs:
            raise BusError(sid, "-", "no register named")
        for a, b in zip(regs, regs[1:]):
            if a.address + a.size != b.address:
                raise BusError(sid, b.name, f"not next to {a.name}: one packet needs neighbouring registers")
        return regs

    @staticmethod
    def _decode(sid, regs, start: int, data: bytes) -> dict[str, int]:
        end = regs[-1].address + regs[-1].size
        if len(data) < end - start:
            raise BusError(sid, "+".join(r.name for r in regs), f"reply has {len(data)} bytes, expected {end - start}")
        try:
            return {r.name: r.decode(data[r.address - start:r.address - start + r.size]) for r in regs}
        except P.ProtocolError as e:  # a reply the map cannot decode is a bad reply, like any other
            raise UndecodableReply(sid, "+".join(r.name for r in regs), f"undecodable reply: {e}") from None

    @staticmethod
    def _encode(sid, reg, raw: int) -> bytes:
        """The register's bytes; its own range check, as a BusError naming servo and register."""
        try:
            return reg.encode(raw)
        except ValueError as e:
            raise BusError(sid, reg.name, str(e)) from None

    @staticmethod
    def _checked(sid, name, pkt):
        if pkt.instruction_or_error:
            raise BusError(sid, name, f"servo error 0x{pkt.instruction_or_error:02x}")
        return pkt

    def _reg(self, sid, name):
        if name not in self.rmap.registers:
            raise BusError(sid, name, f"not in the {self.rmap.family} register map")
        return self.rmap.registers[name]


# --------------------------------------------------------------------------------------------
READ_ONLY_IN_CONFIG = ("id", "baud_rate")
"""Registers the configuration checks but does not write: changing them mid-transaction would
cut the servo off the bus. Set them first, one servo on the bus at a time."""


@dataclass(frozen=True)
class Outcome:
    """What a configuration write did to one servo."""

    servo_id: int
    joint: str
    status: str
    """``configured`` (verified, locked), ``unchanged`` (rolled back, verified: its RAM and
    EEPROM as they were), ``failed-rollback``, ``not-written`` (interrupted before it),
    ``in-doubt`` (a servo whose EEPROM an earlier, interrupted save may have left part old,
    part new, and this transaction did not end ``configured``; or one whose RAM restore failed
    before the save, so that its RAM may hold part of the new configuration: it stays in the
    journal)."""
    error: str | None = None
    written: tuple[str, ...] = ()


RAM_DOUBT_NOTE = ("its RAM may hold part of the new configuration (the EEPROM was never unlocked: a power cycle brings "
                  "back what it had); kept in the journal: run headdesign servo recover")
IN_DOUBT_NOTE = "still in doubt: its EEPROM may be part old, part new from the interrupted save; run headdesign servo recover"


def write_configuration(bus: Bus, servo_cfg: dict) -> Outcome:
    """Configure one servo transactionally (see the module docstring)."""
    sid, joint = servo_cfg["id"], servo_cfg["joint"]
    regs = servo_cfg["registers"]
    rmap = bus.rmap
    for name, raw in regs.items():
        reg = rmap.registers.get(name)
        if reg is None:
            return Outcome(sid, joint, "unchanged", f"servo {sid}: {name}: not in the register map")
        try:
            Bus._encode(sid, reg, raw)  # every value checked before anything is written
        except BusError as e:
            return Outcome(sid, joint, "unchanged", str(e))
    names = [n for n in regs if n not in READ_ONLY_IN_CONFIG]
    try:
        for n in READ_ONLY_IN_CONFIG:
            if n in regs and bus.read_confirmed(sid, [n])[n] != regs[n]:
                return Outcome(sid, joint, "unchanged", f"servo {sid}: {n}: differs on the servo; set it first")
        snapshot = bus.read_confirmed(sid, names)  # what a rollback writes back: never a corrupted reply
    except BusError as e:
        return Outcome(sid, joint, "unchanged", str(e))
    saving = False
    try:
        _lock(bus, sid)  # RAM first: the EEPROM stays as it is
        for run in neighbour_runs(rmap, names):
            bus.write_block(sid, {n: regs[n] for n in run})
        _verify(bus, sid, regs, names)
        saving = True
        _save_eeprom(bus, sid, {n: regs[n] for n in names if rmap.registers[n].area == "eeprom"}, snapshot)
        _verify(bus, sid, regs, [n for n in names if rmap.registers[n].area != "eeprom"])  # the save verified the others
        return Outcome(sid, joint, "configured", None, tuple(names))
    except BusError as e:
        if saving:
            # The EEPROM save had begun: its old image is not known (a servo's saved values cannot
            # be read back, only its RAM, which may hold values never saved), so the way back to
            # a whole EEPROM is forward: save the new configuration again, verified.
            try:
                _restore(bus, sid, regs, names, eeprom=True)
            except BusError as e2:
                return Outcome(sid, joint, "failed-rollback", f"{e}; completing the save: {e2}")
            return Outcome(sid, joint, "configured", f"completed after: {e}", tuple(names))
        try:
            _restore(bus, sid, snapshot, names, eeprom=False)
        except BusError as e2:
            # The EEPROM was never unlocked, but RAM holds part of the new configuration and the
            # servo runs with it until a power cycle: not verified unchanged — in doubt, kept in
            # the journal (``writing``) for ``servo recover``.
            return Outcome(sid, joint, "in-doubt", f"{e}; RAM restore failed ({e2}): {RAM_DOUBT_NOTE}")
        return Outcome(sid, joint, "unchanged", str(e))


def neighbour_runs(rmap, names) -> list[list[str]]:
    """``names`` grouped into runs of registers at neighbouring addresses, in address order."""
    regs = sorted((rmap.registers[n] for n in names), key=lambda r: r.address)
    runs: list[list] = []
    for r in regs:
        if runs and runs[-1][-1].address + runs[-1][-1].size == r.address:
            runs[-1].append(r)
        else:
            runs.append([r])
    return [[r.name for r in run] for run in runs]


def save_markers(rmap, values: dict, before: dict | None = None) -> dict:
    """What RAM holds just before the save, per EEPROM register: a value that is not the one
    to save — what the servo had (``before``) where that differs, else one count beside it,
    inside the register's range (a gain 0.01 firmware unit off, a limit one encoder count)."""
    out = {}
    for n, v in values.items():
        reg = rmap.registers[n]
        b = (before or {}).get(n, v)
        out[n] = b if b != v and reg.min <= b <= reg.max else (v - 1 if v > reg.min else v + 1)
    return out


def _save_eeprom(bus: Bus, sid: int, values: dict, before: dict | None = None) -> None:
    """Save ``values`` to the EEPROM so that the read-back proves it.

    READ returns RAM, and after the RAM phase RAM already holds the new values: a write lost on
    the line whose acknowledgement was a late one of an earlier write (every acknowledgement
    is the same six bytes) would read back as saved. So the save first writes *markers* to RAM
    with the EEPROM locked (values that are not the new ones, :func:`save_markers`) and reads
    them back; then it unlocks, writes each run of neighbouring registers in one packet (the
    window in which an interruption leaves the EEPROM part old, part new), reads the lock
    (still 0: the servo did not reset, so it was unlocked for every write — nothing else sets
    it to 0), locks and reads every value back: a register that reads the new value after
    reading its marker was written while unlocked, so saved (or the servo reloaded it from an
    EEPROM that holds it). Every read here is confirmed (two replies of different lengths that
    agree), so one late reply cannot stand for the servo's answer."""
    markers = save_markers(bus.rmap, values, before)
    for run in neighbour_runs(bus.rmap, values):
        bus.write_block(sid, {n: markers[n] for n in run})
    _verify(bus, sid, markers, values)
    bus.write(sid, "lock", 0)
    for run in neighbour_runs(bus.rmap, values):
        bus.write_block(sid, {n: values[n] for n in run})
    if bus.read_confirmed(sid, ["lock"])["lock"] != 0:
        raise BusError(sid, "lock", "locked after the EEPROM writes: the unlock was lost or the servo reset during the save")
    _lock(bus, sid)
    _verify(bus, sid, values, values)


def _lock(bus: Bus, sid: int) -> None:
    """Lock the EEPROM and read the lock back (two replies that agree): a write that reached
    the servo changed (bit errors the checksum cannot see), or was lost with a late
    acknowledgement taken for its own, must not leave RAM writes going to the EEPROM."""
    bus.write(sid, "lock", 1)
    if bus.read_confirmed(sid, ["lock"])["lock"] != 1:
        raise BusError(sid, "lock", "still unlocked after writing 1")


def _verify(bus: Bus, sid: int, regs: dict, names) -> None:
    """Every register of ``names`` reads ``regs[name]`` (two replies that agree)."""
    for n, got in bus.read_confirmed(sid, names).items():
        if got != regs[n]:
            raise BusError(sid, n, f"read back {got}, wrote {regs[n]}")


def _restore(bus: Bus, sid: int, snapshot: dict, names, eeprom: bool, attempts: int = 10) -> None:
    """Put the snapshot back (RAM; EEPROM too if the save had started), verifying it."""
    last = None
    for _ in range(attempts):
        try:
            _lock(bus, sid)
            for run in neighbour_runs(bus.rmap, names):
                bus.write_block(sid, {n: snapshot[n] for n in run})
            _verify(bus, sid, snapshot, names)
            if eeprom:
                _save_eeprom(bus, sid, {n: snapshot[n] for n in names if bus.rmap.registers[n].area == "eeprom"})
                _verify(bus, sid, snapshot, [n for n in names if bus.rmap.registers[n].area != "eeprom"])
            return
        except BusError as e:
            last = e
    raise last


def write_firmware(bus: Bus, doc: dict, journal=None, stop=None, in_doubt=()) -> list[Outcome]:
    """Configure every servo of a firmware file; each one is its own transaction.

    With a :class:`~headdesign.servo.journal.Journal`, each servo's state is recorded before
    and after its transaction, so that an export killed at any byte can be found and completed
    (:func:`recover`); the journal goes once every servo ended whole. ``stop`` (a callable) is
    asked before each servo: when it says so (Ctrl-C, SIGTERM), the servo in flight has
    finished and the rest are left untouched (status ``not-written``). ``in_doubt``: IDs of
    servos whose EEPROM may already be part old, part new (found unlocked): such a servo
    leaves the journal only ``configured``."""
    if journal is not None:
        journal.begin(doc, bus.url)
        for sid in in_doubt:
            journal.mark(sid, "writing")
    out = []
    for s in doc["servos"]:
        if stop is not None and stop():
            out.append(Outcome(s["id"], s["joint"], "not-written", "interrupted before this servo"))
            continue
        if journal is not None:
            journal.mark(s["id"], "writing")
        o = write_configuration(bus, s)
        if o.status != "configured" and s["id"] in in_doubt:
            o = replace(o, status="in-doubt", error=f"{o.error}; {IN_DOUBT_NOTE}")
        if journal is not None:
            journal.mark(s["id"], "writing" if o.status == "in-doubt" else o.status)
        out.append(o)
    if journal is not None and not journal.in_doubt():
        journal.finish()
    return out


def recover(bus: Bus, journal, stop=None) -> list[Outcome]:
    """Complete what an interrupted export left: every servo the journal has in doubt is
    written its configuration again (a whole transaction, verified). A servo stays in doubt
    until a transaction on it ends ``configured``: one that fails before its own save restores
    RAM, but its EEPROM is still as the interrupted save left it (status ``in-doubt``). The
    journal goes when none is left in doubt. ``stop`` is asked before each servo, as in
    :func:`write_firmware`. Returns the outcomes (empty: nothing was in doubt)."""
    if journal.load() is None:
        return []
    out = []
    for s in journal.in_doubt():
        if stop is not None and stop():
            out.append(Outcome(s["id"], s["joint"], "not-written", f"interrupted before this servo; {IN_DOUBT_NOTE}"))
            continue
        o = write_configuration(bus, {"id": s["id"], "joint": s["joint"], "registers": s["registers"]})
        if o.status == "configured":
            journal.mark(s["id"], "configured")
        else:
            o = replace(o, status="in-doubt", error=f"{o.error}; {IN_DOUBT_NOTE}")
        out.append(o)
    if not journal.in_doubt():
        journal.finish()
    return out


def record_step(bus: Bus, sid: int, step_rad: float, duration_s: float = 0.6, load=None, settle_s: float = 0.3,
                poll_interval_s: float = 0.0, progress: bool = False):
    """Run a step test through the driver and log it in the format identification reads.

    Enables torque, waits ``settle_s`` at the present position, commands ``step_rad`` more and
    polls the present position every ``poll_interval_s`` (0: as fast as the bus allows) for
    ``duration_s``. The gains of the
    run are read from the servo's registers (SI); ``load`` (a ServoLoad) goes into the
    metadata, as identification needs it. ``progress`` shows a bar of the elapsed bus time on
    a terminal (a faulty line can take a minute per step).
    """
    from tqdm import tqdm

    with tqdm(total=round(settle_s + duration_s, 3), unit="s", desc=f"servo {sid} step", leave=False,
              disable=None if progress else True, bar_format="{desc}: {bar} {n:.2f}/{total:.2f} s") as bar:
        return _record_step(bus, sid, step_rad, duration_s, load, settle_s, poll_interval_s, bar)


def _record_step(bus, sid, step_rad, duration_s, load, settle_s, poll_interval_s, bar):
    rmap = bus.rmap
    pos_reg = rmap.registers["present_position"]
    gains = tuple(rmap.registers[n].from_raw(bus.read(sid, n)) for n in ("p_gain", "i_gain", "d_gain"))
    start = bus.read(sid, "present_position")
    bus.write(sid, "goal_position", start)
    bus.write(sid, "torque_enable", 1)
    t_settle = bus.now()
    while bus.now() - t_settle < settle_s:  # poll while it settles (this also runs a virtual clock)
        bus.read(sid, "present_position")
        bar.update(min(bus.now() - t_settle, settle_s) - bar.n)
        if not bus.virtual_dt_s:
            time.sleep(0.001)
    goal = start + int(round(step_rad / pos_reg.scale))
    p0 = bus.read(sid, "present_position")
    # t = 0 is the instant the goal is sent: the first sample is the position just before.
    t, cmd, pos = [0.0], [start], [p0]
    t_cmd = bus.now()
    bus.write(sid, "goal_position", goal)
    next_t = bus.now()
    while bus.now() - t_cmd < duration_s:
        next_t += poll_interval_s
        pause = next_t - bus.now()
        if pause > 0 and not bus.virtual_dt_s:
            time.sleep(pause)
        ta = bus.now()
        p = bus.read(sid, "present_position")
        # The servo sampled somewhere between request and reply: stamp the middle (on a
        # virtual clock the request itself is the instant).
        t.append(((ta + bus.now()) / 2 if not bus.virtual_dt_s else bus.now()) - t_cmd), cmd.append(goal), pos.append(p)
        bar.update(min(settle_s + t[-1], bar.total) - bar.n)
    t = np.array(t)
    keep = np.concatenate([[True], np.diff(t) > 0])
    scale = pos_reg.scale
    meta = {"kp": gains[0], "ki": gains[1], "kd": gains[2], "servo_id": sid, "t_step_s": 0.0,
            "load_inertia_kgm2": load.inertia_kgm2 if load else None,
            "gravity_amplitude_Nm": load.gravity_amplitude_Nm if load else 0.0,
            "gravity_phase_rad": load.gravity_phase_rad if load else 0.0, "joint": load.joint if load else ""}
    return StepLog(t[keep], (np.array(cmd)[keep] - start) * scale, (np.array(pos)[keep] - start) * scale, None, None, meta)
