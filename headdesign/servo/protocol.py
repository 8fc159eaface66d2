"""The Feetech SMS/STS ("SCS") bus-servo protocol: packets, an incremental parser, register maps.

The HT-S-4315's own protocol and register map are not public; headdesign models them on the
Feetech SMS/STS family (STS3215, SMS servos). This module is pure bytes: no serial port, no
timing. The driver that talks to a port builds packets here and feeds the bytes it receives to
a :class:`PacketParser`.

Wire format (Feetech SCS communication protocol; half duplex, 8N1):

- instruction packet ``FF FF ID LEN INSTR PARAM... CHK``, status (reply) packet
  ``FF FF ID LEN ERROR PARAM... CHK``;
- ``LEN`` = number of parameters + 2; ``CHK = ~(ID + LEN + INSTR|ERROR + sum(PARAM)) & 0xFF``;
- ID 0..253 addresses one servo; :data:`BROADCAST_ID` (0xFE) addresses all of them and gets
  no reply (except PING, which a single servo on the bus answers);
- multi-byte register values are little-endian (low byte first); negative values are
  sign-magnitude, the sign in one bit of the value (bit 15 for positions and speeds, bit 10
  for the load, bit 11 for the STS position offset);
- EEPROM registers persist only while the ``lock`` register (STS address 55, RAM) is 0: write
  0 to ``lock``, write the EEPROM registers, write 1 to ``lock``.

A register map (``studies/servos/registers_sms_sts.toml``) names each register with its address,
size, area (EEPROM/RAM), access, encoding, raw range and the SI value of one raw count;
:func:`load_register_map` reads and checks it. SI conversions (:meth:`Register.to_raw`,
:meth:`Register.from_raw`) happen only here, at the edge.
"""

from __future__ import annotations

import enum
import math
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

from .._frozen import freeze_fields
from .._ranges import RAW_COUNT_SCALE
from .._toml import Reader, open_versioned
from ..errors import HeadDesignError, InputError

__all__ = [
    "ACTION", "BROADCAST_ID", "FACTORY_RESET", "HEADER", "Instruction", "MAX_ID", "PING", "READ", "REG_WRITE",
    "SYNC_READ", "SYNC_WRITE", "WRITE", "Packet", "PacketParser", "ProtocolError", "Register", "RegisterMap",
    "RegisterMapError", "StatusError", "build_action", "build_packet", "build_ping", "build_read", "build_reg_write",
    "build_status", "build_sync_read", "build_sync_write", "build_write", "build_write_register", "checksum", "load_register_map",
]


class ProtocolError(HeadDesignError):
    """Bytes that are not a valid packet or register value (wrong length, bits out of place)."""


class RegisterMapError(InputError):
    """A register map file is malformed: names the file, the field and the reason."""


# --------------------------------------------------------------------------------------------
# Constants
# --------------------------------------------------------------------------------------------
HEADER = b"\xff\xff"
BROADCAST_ID = 0xFE
"""Broadcast ID: every servo executes the instruction, none replies (except to PING)."""
MAX_ID = 0xFD
"""Highest ID of a single servo (253)."""
_MAX_LEN = 0xFF  # LEN is one byte: at most 253 parameters
MAX_LENGTH = 250
"""The longest LEN a packet may announce: the SDK's TXPACKET_MAX_LEN / RXPACKET_MAX_LEN; a
header announcing more is a false one."""


class Instruction(enum.IntEnum):
    """Instruction codes of the Feetech SCS protocol (protocol manual, section 4)."""

    PING = 0x01
    READ = 0x02
    WRITE = 0x03
    REG_WRITE = 0x04
    ACTION = 0x05
    FACTORY_RESET = 0x06  # restores every parameter except the ID; unlock EEPROM first
    SYNC_READ = 0x82
    SYNC_WRITE = 0x83


PING = Instruction.PING
READ = Instruction.READ
WRITE = Instruction.WRITE
REG_WRITE = Instruction.REG_WRITE
ACTION = Instruction.ACTION
FACTORY_RESET = Instruction.FACTORY_RESET
SYNC_READ = Instruction.SYNC_READ
SYNC_WRITE = Instruction.SYNC_WRITE


class StatusError(enum.IntFlag):
    """Bits of a status packet's ERROR byte (Feetech SDK ``ERRBIT_*``); 0 means no error."""

    VOLTAGE = 0x01
    ANGLE_SENSOR = 0x02
    OVERHEAT = 0x04
    OVERCURRENT = 0x08
    OVERLOAD = 0x20


# --------------------------------------------------------------------------------------------
# Packets
# --------------------------------------------------------------------------------------------
def checksum(body: bytes) -> int:
    """Checksum of a packet body ``ID LEN INSTR|ERROR PARAM...`` (no header, no checksum):
    ``~sum(body) & 0xFF``."""
    return ~sum(body) & 0xFF


def _byte(name: str, value: int, lo: int = 0, hi: int = 0xFF) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise ValueError(f"{name} must be an integer in {lo}..{hi}, got {value!r}")
    return value


def _frame(servo_id: int, code: int, params: bytes) -> bytes:
    params = bytes(params)
    n = len(params) + 2
    if n > _MAX_LEN:
        raise ValueError(f"packet too long: {len(params)} parameter bytes, at most {_MAX_LEN - 2}")
    body = bytes((servo_id, n, code)) + params
    return HEADER + body + bytes((checksum(body),))


def build_packet(servo_id: int, instruction: int, params: bytes = b"") -> bytes:
    """An instruction packet ``FF FF ID LEN INSTR PARAM... CHK``.

    Args:
        servo_id: 0..253, or :data:`BROADCAST_ID`.
        instruction: Instruction code 0..255 (see :class:`Instruction`).
        params: Parameter bytes, at most 253.
    """
    _byte("servo_id", servo_id, 0, BROADCAST_ID)
    _byte("instruction", instruction)
    return _frame(servo_id, int(instruction), params)


def build_status(servo_id: int, error: int, params: bytes = b"") -> bytes:
    """A status (reply) packet ``FF FF ID LEN ERROR PARAM... CHK``, as a servo sends it
    (for simulated servos and tests). ``servo_id`` 0..253: the broadcast ID never replies."""
    _byte("servo_id", servo_id, 0, MAX_ID)
    _byte("error", error)
    return _frame(servo_id, error, params)


def build_ping(servo_id: int) -> bytes:
    """PING: the servo answers with an empty status packet."""
    return build_packet(servo_id, PING)


def _span(address: int, length: int) -> None:
    _byte("address", address)
    if isinstance(length, bool) or not isinstance(length, int) or length < 1:
        raise ValueError(f"length must be a positive integer, got {length!r}")
    if address + length > 0x100:
        raise ValueError(f"addresses {address}..{address + length - 1} run past the end of the memory table (255)")


def build_read(servo_id: int, what: "Register | tuple[int, int]") -> bytes:
    """READ ``length`` bytes from ``address``: ``what`` is a :class:`Register` or ``(address, length)``.

    The reply carries the bytes in its parameters. Raises ValueError for the broadcast ID
    (no servo would answer) and for a length whose reply would not fit one packet (> 253).
    """
    address, length = (what.address, what.size) if isinstance(what, Register) else what
    if servo_id == BROADCAST_ID:
        raise ValueError("READ to the broadcast ID gets no reply; address one servo")
    _byte("servo_id", servo_id, 0, MAX_ID)
    _span(address, length)
    if length > _MAX_LEN - 2:
        raise ValueError(f"length {length}: a reply carries at most {_MAX_LEN - 2} bytes")
    return build_packet(servo_id, READ, bytes((address, length)))


def build_write(servo_id: int, address: int, data: bytes) -> bytes:
    """WRITE ``data`` (raw bytes, little-endian register values) starting at ``address``."""
    data = bytes(data)
    _span(address, len(data))
    return build_packet(servo_id, WRITE, bytes((address,)) + data)


def build_reg_write(servo_id: int, address: int, data: bytes) -> bytes:
    """REG_WRITE: like :func:`build_write`, executed when the servo receives ACTION."""
    data = bytes(data)
    _span(address, len(data))
    return build_packet(servo_id, REG_WRITE, bytes((address,)) + data)


def build_action(servo_id: int = BROADCAST_ID) -> bytes:
    """ACTION: execute the pending REG_WRITEs (usually broadcast)."""
    return build_packet(servo_id, ACTION)


def build_sync_read(address: int, length: int, ids) -> bytes:
    """SYNC_READ (broadcast): ``length`` bytes at ``address`` of each servo in ``ids``; each
    answers with its own status packet, in the listed order (SCServo SDK ``GroupSyncRead``)."""
    _span(address, length)
    ids = list(ids)
    if not ids:
        raise ValueError("SYNC_READ needs at least one servo")
    if length > _MAX_LEN - 2:
        raise ValueError(f"length {length}: a reply carries at most {_MAX_LEN - 2} bytes")
    for sid in ids:
        _byte("servo_id", sid, 0, MAX_ID)
    return build_packet(BROADCAST_ID, SYNC_READ, bytes((address, length, *ids)))


def build_write_register(servo_id: int, register: "Register", raw: int) -> bytes:
    """WRITE one register's raw value; refuses read-only registers and values out of range."""
    if register.access != "rw":
        raise ValueError(f"register {register.name} is read-only")
    return build_write(servo_id, register.address, register.encode(raw))


def build_sync_write(address: int, length: int, data: Mapping[int, bytes]) -> bytes:
    """SYNC_WRITE (broadcast, no reply): the same ``length`` bytes at ``address`` of several servos.

    Args:
        address: Start address in each servo's memory table.
        length: Bytes per servo.
        data: ``{servo_id: bytes}``, each ``length`` bytes long; written in the mapping's order.
    """
    _span(address, length)
    if not data:
        raise ValueError("SYNC_WRITE needs at least one servo")
    params = bytearray((address, length))
    for sid, d in data.items():
        _byte("servo_id", sid, 0, MAX_ID)
        d = bytes(d)
        if len(d) != length:
            raise ValueError(f"servo {sid}: {len(d)} data bytes, SYNC_WRITE length is {length}")
        params.append(sid)
        params += d
    return build_packet(BROADCAST_ID, SYNC_WRITE, bytes(params))


@dataclass(frozen=True)
class Packet:
    """One packet with a valid checksum.

    Attributes:
        id: Servo ID (or :data:`BROADCAST_ID` for an instruction packet).
        instruction_or_error: The instruction code of an instruction packet, the ERROR byte
            (:class:`StatusError` bits) of a status packet. The bytes do not tell which one it
            is: the direction of the exchange does.
        params: Parameter bytes.
        raw: The whole packet, header and checksum included.
    """

    id: int
    instruction_or_error: int
    params: bytes
    raw: bytes

    @property
    def error(self) -> StatusError:
        """The ERROR byte read as status flags (meaningful for status packets)."""
        return StatusError(self.instruction_or_error)


class PacketParser:
    """Incremental parser of a byte stream into packets.

    Feed it bytes as they arrive, in pieces of any size; it returns each complete packet once.
    It resynchronises on garbage (skips bytes until ``FF FF`` followed by an ID other than
    0xFF), and drops packets with a wrong checksum: those are counted in
    :attr:`checksum_errors`, the skipped bytes in :attr:`discarded_bytes`. After a bad
    checksum it drops only the first header byte and searches again, so a real packet that a
    false header in noise had swallowed is still found.

    A false header can also announce a long packet and hold back the real packets behind it
    until more bytes arrive; a driver that times out waiting for a reply calls
    :meth:`resync` to give up on the pending header.
    """

    def __init__(self, status: bool = False) -> None:
        """``status``: the stream carries status packets (replies), held to the SDK's rules:
        ID at most 0xFD, LEN at most 250, the error byte's top bit clear; anything else is a
        false header, skipped like garbage."""
        self._buf = bytearray()
        self.status = status
        self.checksum_errors = 0
        self.discarded_bytes = 0

    @property
    def pending(self) -> int:
        """Bytes received but not yet part of a returned or discarded packet."""
        return len(self._buf)

    def reset(self) -> None:
        """Forget buffered bytes (counters are kept)."""
        self._buf.clear()

    def feed(self, data: bytes) -> list[Packet]:
        """Add received bytes; return the packets they complete, in order."""
        self._buf += data
        return self._parse()

    def resync(self) -> list[Packet]:
        """Drop the first buffered byte (a header that never completed) and parse the rest."""
        if self._buf:
            del self._buf[0]
            self.discarded_bytes += 1
        return self._parse()

    def _discard(self, n: int) -> None:
        del self._buf[:n]
        self.discarded_bytes += n

    def _parse(self) -> list[Packet]:
        out: list[Packet] = []
        buf = self._buf
        while True:
            start = buf.find(HEADER)
            if start < 0:
                # keep a trailing 0xFF: it may be the first header byte
                self._discard(len(buf) - 1 if buf[-1:] == b"\xff" else len(buf))
                return out
            if start:
                self._discard(start)
            if len(buf) < 4:
                return out
            sid, n = buf[2], buf[3]
            if sid == 0xFF:  # FF FF FF ...: the header starts one byte later
                self._discard(1)
                continue
            if n < 2 or n > MAX_LENGTH or (self.status and sid > MAX_ID):
                self._discard(1)
                continue
            if self.status and len(buf) > 4 and buf[4] > 0x7F:
                self._discard(1)
                continue
            total = n + 4
            if len(buf) < total:
                return out
            if checksum(buf[2:total - 1]) != buf[total - 1]:
                self.checksum_errors += 1
                self._discard(1)
                continue
            raw = bytes(buf[:total])
            del buf[:total]
            out.append(Packet(sid, raw[4], raw[5:-1], raw))


# --------------------------------------------------------------------------------------------
# Registers
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Register:
    """One register of a servo's memory table.

    Attributes:
        name: Register name, e.g. ``goal_position``.
        address: First byte's address, 0..255.
        size: 1 or 2 bytes, little-endian.
        area: ``"eeprom"`` (persists; written only while ``lock`` is 0) or ``"ram"``.
        access: ``"r"`` or ``"rw"``.
        signed: Sign-magnitude encoding: bit ``sign_bit`` is the sign, the bits below it the
            magnitude (``0x8005`` is -5 with ``sign_bit = 15``).
        min, max: Raw register range (signed values for signed registers).
        unit: What one raw count is, in words (e.g. ``"count (14-bit encoder, 0.022 deg)"``).
        scale: SI value of one raw count (rad, rad/s, rad/s², A, V; a fraction for
            percentages; 1 for ids, indices and flags).
        sign_bit: The sign bit of a signed register (default: the top bit); None if unsigned.
        note: Where the entry comes from.
    """

    name: str
    address: int
    size: int
    area: str
    access: str
    signed: bool
    min: int
    max: int
    unit: str
    scale: float
    sign_bit: int | None = None
    note: str = field(default="", compare=False)

    def __post_init__(self):
        if self.size not in (1, 2):
            raise ValueError(f"register {self.name}: size must be 1 or 2 bytes, got {self.size!r}")
        if self.signed and self.sign_bit is None:
            object.__setattr__(self, "sign_bit", 8 * self.size - 1)
        if not self.signed and self.sign_bit is not None:
            raise ValueError(f"register {self.name}: sign_bit given for an unsigned register")
        if self.signed and not 1 <= self.sign_bit < 8 * self.size:
            raise ValueError(f"register {self.name}: sign_bit must be 1..{8 * self.size - 1}, got {self.sign_bit}")
        lo, hi = self.representable
        if not lo <= self.min <= self.max <= hi:
            raise ValueError(f"register {self.name}: need {lo} <= min <= max <= {hi}, got min {self.min}, max {self.max}")

    @property
    def representable(self) -> tuple[int, int]:
        """The widest raw range the encoding can hold."""
        if self.signed:
            m = (1 << self.sign_bit) - 1
            return -m, m
        return 0, (1 << (8 * self.size)) - 1

    @property
    def writable(self) -> bool:
        return self.access == "rw"

    def _check(self, raw: int) -> int:
        if isinstance(raw, bool) or not isinstance(raw, int):
            raise ValueError(f"register {self.name}: raw value must be an integer, got {raw!r}")
        if not self.min <= raw <= self.max:
            raise ValueError(f"register {self.name}: raw value {raw} outside {self.min}..{self.max}")
        return raw

    def encode(self, raw: int) -> bytes:
        """The register's bytes (little-endian, sign-magnitude if signed) for a raw value in
        ``min..max``; ValueError otherwise."""
        raw = self._check(raw)
        word = (abs(raw) | (1 << self.sign_bit)) if self.signed and raw < 0 else abs(raw)
        return word.to_bytes(self.size, "little")

    def decode(self, data: bytes) -> int:
        """The raw value of the register's bytes. ProtocolError when the length is not
        ``size`` or bits above a sign bit are set. The range is not checked: a servo may
        report values its limits should have prevented."""
        data = bytes(data)
        if len(data) != self.size:
            raise ProtocolError(f"register {self.name}: {len(data)} bytes, expected {self.size}")
        word = int.from_bytes(data, "little")
        if not self.signed:
            return word
        if word >> (self.sign_bit + 1):
            raise ProtocolError(f"register {self.name}: 0x{word:0{2 * self.size}x} has bits set above sign bit {self.sign_bit}")
        magnitude = word & ((1 << self.sign_bit) - 1)
        return -magnitude if word >> self.sign_bit else magnitude

    def to_raw(self, value: float) -> int:
        """The raw count nearest an SI value: ``round(value / scale)``; ValueError naming the
        register and its range when it falls outside ``min..max``."""
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ValueError(f"register {self.name}: value must be a finite number, got {value!r}")
        raw = round(value / self.scale)
        if not self.min <= raw <= self.max:
            raise ValueError(f"register {self.name}: {value!r} is raw {raw}, outside {self.min}..{self.max} "
                             f"({self.min * self.scale:.6g}..{self.max * self.scale:.6g} SI, {self.unit})")
        return raw

    def from_raw(self, raw: int) -> float:
        """The SI value of a raw count: ``raw * scale``."""
        return raw * self.scale


@dataclass(frozen=True)
class RegisterMap:
    """A servo family's register map, from a TOML file (see :func:`load_register_map`)."""

    family: str
    source: str
    registers: dict[str, Register]
    required: tuple[str, ...]
    path: str | None = None
    baud_rates: dict[int, int] = field(default_factory=dict)
    """Baud rate (bit/s) -> value of the ``baud_rate`` register, from the file's ``[baud_rates]``."""

    def __post_init__(self):
        freeze_fields(self)

    def encode_baud(self, baud: float) -> int:
        """The ``baud_rate`` register value for a baud rate in bit/s; ValueError if the map has none."""
        b = int(baud) if float(baud).is_integer() else None
        if b not in self.baud_rates:
            known = ", ".join(str(k) for k in sorted(self.baud_rates)) or "none listed in the map"
            raise ValueError(f"baud rate {baud!r} not supported by the {self.family} map ({known})")
        return self.baud_rates[b]

    def __getitem__(self, name: str) -> Register:
        try:
            return self.registers[name]
        except KeyError:
            raise KeyError(f"no register {name!r} in the {self.family} map ({self.path})") from None

    def __contains__(self, name: object) -> bool:
        return name in self.registers

    def at(self, address: int) -> Register | None:
        """The register that holds byte ``address``, if any."""
        for r in self.registers.values():
            if r.address <= address < r.address + r.size:
                return r
        return None


_NAME = re.compile(r"^[a-z][a-z0-9_]*$")
_REGISTER_FIELDS = {"address", "size", "area", "access", "signed", "sign_bit", "min", "max", "unit", "scale", "note"}


def _bool(r: Reader, key: str) -> bool:
    if key not in r.t:
        raise r.err(key, "missing")
    v = r.t[key]
    if not isinstance(v, bool):
        raise r.err(key, f"must be true or false, got {v!r}")
    return v


def _register(path: Path, name: str, table) -> Register:
    prefix = f"registers.{name}."
    if not isinstance(table, dict):
        raise RegisterMapError(path, f"registers.{name}", "must be a table")
    r = Reader(path, table, prefix, RegisterMapError)
    r.allow(_REGISTER_FIELDS)
    address = r.int("address")
    if not 0 <= address <= 0xFF:
        raise r.err("address", f"must be 0..255 (one byte), got {address}")
    size = r.int("size")
    if size not in (1, 2):
        raise r.err("size", f"must be 1 or 2 (bytes), got {size}")
    if address + size > 0x100:
        raise r.err("address", f"register runs past address 255 ({address} + {size} bytes)")
    area = r.str("area")
    if area not in ("eeprom", "ram"):
        raise r.err("area", f"must be \"eeprom\" or \"ram\", got {area!r}")
    access = r.str("access")
    if access not in ("r", "rw"):
        raise r.err("access", f"must be \"r\" or \"rw\", got {access!r}")
    signed = _bool(r, "signed")
    sign_bit = r.int("sign_bit", None)
    if sign_bit is not None and not signed:
        raise r.err("sign_bit", "only for signed registers (signed = true)")
    if signed and sign_bit is not None and not 1 <= sign_bit < 8 * size:
        raise r.err("sign_bit", f"must be 1..{8 * size - 1} for a {size}-byte register, got {sign_bit}")
    lo_, hi_ = r.int("min"), r.int("max")
    if lo_ > hi_:
        raise r.err("min", f"must be <= max ({hi_}), got {lo_}")
    bit = (sign_bit if sign_bit is not None else 8 * size - 1) if signed else None
    lo, hi = ((-((1 << bit) - 1), (1 << bit) - 1) if signed else (0, (1 << (8 * size)) - 1))
    enc = f"sign-magnitude with sign bit {bit}" if signed else "unsigned"
    if not lo <= lo_ <= hi:
        raise r.err("min", f"{lo_} does not fit a {size}-byte {enc} register ({lo}..{hi})")
    if not lo <= hi_ <= hi:
        raise r.err("max", f"{hi_} does not fit a {size}-byte {enc} register ({lo}..{hi})")
    unit = r.str("unit")
    if not unit.strip():
        raise r.err("unit", "say what one raw count is")
    scale = r.float("scale", within=RAW_COUNT_SCALE)  # the SI value of one raw count
    return Register(name, address, size, area, access, signed, lo_, hi_, unit, scale, bit, r.str("note", ""))


def load_register_map(path: str | Path, required: Iterable[str] = ()) -> RegisterMap:
    """Load and check a register map TOML.

    Checks: known fields only, every register field present and typed, size 1 or 2, min <= max
    within what the byte width and encoding hold, no two registers sharing an address, every
    name in the file's ``required`` list (and in ``required`` given here, for a driver's own
    needs) present. Every error is a :class:`RegisterMapError` naming the file and the field.
    """
    path = Path(path)
    doc, r = open_versioned(path, RegisterMapError, {"family", "source", "required", "registers", "baud_rates"})
    family, source = r.str("family"), r.str("source")
    for key, v in (("family", family), ("source", source)):
        if not v.strip():
            raise RegisterMapError(path, key, "must not be empty")
    req = doc.get("required", [])
    if not isinstance(req, list) or not all(isinstance(x, str) for x in req):
        raise RegisterMapError(path, "required", f"must be a list of register names, got {req!r}")
    table = r.table("registers")
    regs: dict[str, Register] = {}
    for name, t in table.items():
        if not _NAME.match(name):
            raise RegisterMapError(path, f"registers.{name}", "register names are lower-case letters, digits and _")
        regs[name] = _register(path, name, t)
    by_address = sorted(regs.values(), key=lambda g: (g.address, g.name))
    for a, b in zip(by_address, by_address[1:]):
        if b.address < a.address + a.size:
            raise RegisterMapError(path, f"registers.{b.name}.address",
                                   f"{b.address} overlaps registers.{a.name} (addresses {a.address}..{a.address + a.size - 1})")
    for i, name in enumerate(req):
        if name not in regs:
            raise RegisterMapError(path, f"registers.{name}", f"missing; the map's required[{i}] lists it")
    for name in required:
        if name not in regs:
            raise RegisterMapError(path, f"registers.{name}", "missing; the driver needs it")
    bauds: dict[int, int] = {}
    for key, v in r.table("baud_rates", {}).items():
        f = f"baud_rates.{key}"
        if not key.isdigit() or int(key) <= 0:
            raise RegisterMapError(path, f, "keys are baud rates in bit/s (positive integers)")
        if isinstance(v, bool) or not isinstance(v, int):
            raise RegisterMapError(path, f, f"must be an integer register value, got {v!r}")
        if "baud_rate" in regs and not regs["baud_rate"].min <= v <= regs["baud_rate"].max:
            g = regs["baud_rate"]
            raise RegisterMapError(path, f, f"{v} outside registers.baud_rate's range {g.min}..{g.max}")
        if v in bauds.values():
            raise RegisterMapError(path, f, f"register value {v} already stands for another baud rate")
        bauds[int(key)] = v
    return RegisterMap(family, source, regs, tuple(dict.fromkeys([*req, *required])), str(path), bauds)
