"""The host-side journal of a configuration in progress on one bus: what an interrupted export
leaves behind, so that the next export (or ``headdesign servo recover``) finds the servos it did
not finish and completes them.

The journal is one JSON file per port, written atomically (a temporary file renamed), so at any
instant it is whole: either absent (no export in progress, or none had started to write) or
naming every servo of the export with its state:

- ``pending``: not touched yet;
- ``writing``: its transaction had started — its RAM, and perhaps part of its EEPROM, may hold
  part of the new configuration, and it may be unlocked;
- ``configured`` / ``unchanged``: its transaction ended and verified what it says;
- ``failed-rollback``: its transaction failed and its rollback did too.

Recovery writes the journal's configuration again to every servo that is ``writing`` or
``failed-rollback``; a servo stays in doubt until a transaction on it ends ``configured``
(verified, locked) — one that fails before its own save leaves the EEPROM as the interrupted
save did — and the journal is removed only once no servo is left in doubt, never by a failed
recovery. A servo never touched (``pending``) needs nothing. The journal is a foreign file: it is
checked whole (:func:`check_journal`) before any of it is used.
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import TYPE_CHECKING

from .._io import read_json, write_json
from ..errors import InputError

if TYPE_CHECKING:
    from .protocol import RegisterMap

FORMAT = "headdesign-journal"
IN_DOUBT = ("writing", "failed-rollback")


class JournalError(InputError):
    """A journal file that is not one."""


def default_journal(port: str) -> Path:
    """Where the journal of ``port`` lives: ``$HEADDESIGN_STATE_DIR`` or
    ``~/.local/state/headdesign``, one file per port."""
    base = Path(os.environ.get("HEADDESIGN_STATE_DIR") or Path.home() / ".local" / "state" / "headdesign")
    return base / f"bus-{re.sub(r'[^A-Za-z0-9._-]+', '_', port).strip('_') or 'port'}.journal.json"


def _same_port(a: str, b: str) -> bool:
    """Two names of one port: the same string, or paths to the same device."""
    return a == b or (os.path.exists(a) and os.path.exists(b) and os.path.realpath(a) == os.path.realpath(b))


def check_journal(doc, path, port: str | None = None) -> tuple[dict, "RegisterMap"]:
    """The one validator of a journal (a foreign file: another version, a hand edit, a disk
    error may have made it): the whole document against ``headdesign/schemas/journal.schema.json``,
    then what a schema cannot say — it is the journal of ``port`` (when given: a journal of one
    bus is never written to another), the register map it names loads, its baud rate is one of
    the map's, no two servos share an ID or a joint (each one of the head's), every servo has
    exactly the registers an export writes (``firmware.EXPORT_REGISTERS``: a configuration cut
    short would be written, and called configured, in part), each raw value an integer within
    its register's range, ``registers.id`` the servo's ID, ``registers.baud_rate`` the journal's
    baud rate, the angle limits in order. Returns (document, register map); a
    :class:`JournalError` names the journal and the field."""
    from .bus import READ_ONLY_IN_CONFIG
    from .firmware import DEFAULT_IDS, EXPORT_REGISTERS, validate_schema
    from .protocol import load_register_map

    validate_schema(doc, path, "journal", JournalError)
    if port is not None and not _same_port(doc["port"], port):
        raise JournalError(path, "port", f"the journal of {doc['port']!r}, not of {port!r}: "
                                         "a bus's journal is completed on that bus only")
    where = Path(doc["register_map"])
    if not where.is_file():
        raise JournalError(path, "register_map", f"{where}: file not found")
    try:
        rmap = load_register_map(where)
    except InputError as e:
        raise JournalError(path, "register_map", " ".join(str(e).split())) from None
    if rmap.baud_rates and doc["baud_rate"] not in rmap.baud_rates:
        raise JournalError(path, "baud_rate", f"{doc['baud_rate']} bit/s is not a rate of the {rmap.family} map "
                                              f"({', '.join(str(b) for b in sorted(rmap.baud_rates))})")
    seen, joints = {}, {}
    for k, s in enumerate(doc["servos"]):
        if s["id"] in seen:
            raise JournalError(path, f"servos.{k}.id", f"{s['id']} is also servos.{seen[s['id']]}'s")
        seen[s["id"]] = k
        if s["joint"] not in DEFAULT_IDS:
            raise JournalError(path, f"servos.{k}.joint", f"{s['joint']!r} is not a servo of the head ({', '.join(DEFAULT_IDS)})")
        if s["joint"] in joints:
            raise JournalError(path, f"servos.{k}.joint", f"{s['joint']} is also servos.{joints[s['joint']]}'s")
        joints[s["joint"]] = k
        regs = s["registers"]
        for name, raw in regs.items():
            field = f"servos.{k}.registers.{name}"
            reg = rmap.registers.get(name)
            if reg is None or name not in EXPORT_REGISTERS:
                raise JournalError(path, field, f"not a register an export writes ({', '.join(EXPORT_REGISTERS)})"
                                   if reg is not None else f"not in the register map {where}")
            if isinstance(raw, bool) or not isinstance(raw, int):
                raise JournalError(path, field, f"a raw value must be an integer, got {raw!r}")
            if not reg.min <= raw <= reg.max:
                raise JournalError(path, field, f"raw value {raw!r} outside {reg.min}..{reg.max}")
            if not reg.writable and name not in READ_ONLY_IN_CONFIG:
                raise JournalError(path, field, "a read-only register")
        missing = [n for n in EXPORT_REGISTERS if n not in regs]
        if missing:
            raise JournalError(path, f"servos.{k}.registers.{missing[0]}",
                               f"missing: a journal holds every register an export writes ({', '.join(EXPORT_REGISTERS)})")
        if regs["id"] != s["id"]:
            raise JournalError(path, f"servos.{k}.registers.id", f"{regs['id']} is not the servo's ID {s['id']} (servos.{k}.id)")
        if rmap.baud_rates and regs["baud_rate"] != rmap.baud_rates.get(doc["baud_rate"]):
            raise JournalError(path, f"servos.{k}.registers.baud_rate",
                               f"{regs['baud_rate']} is not the register value of the journal's {doc['baud_rate']} bit/s "
                               f"({rmap.baud_rates.get(doc['baud_rate'])})")
        if regs["min_angle_limit"] > regs["max_angle_limit"]:
            raise JournalError(path, f"servos.{k}.registers.min_angle_limit",
                               f"{regs['min_angle_limit']} is above max_angle_limit {regs['max_angle_limit']}")
    return doc, rmap


class Journal:
    """The journal file of one bus."""

    def __init__(self, path: str | Path, port: str | None = None):
        self.path = Path(path)
        self.port = port
        """The port this journal is loaded for: a journal of another port is refused."""
        self.doc: dict | None = None
        self.rmap = None
        """The register map the loaded journal names."""

    def load(self) -> dict | None:
        """The journal left by an earlier export, or None. Checked whole before any of it is
        used (:func:`check_journal`); its register map is :attr:`rmap`."""
        if not self.path.exists():
            return None
        self.doc, self.rmap = check_journal(read_json(self.path, JournalError), self.path, self.port)
        return self.doc

    def begin(self, firmware: dict, port: str) -> None:
        """Record the configuration about to be written (before any byte goes to a servo)."""
        self.doc = {"schema_version": 1, "format": FORMAT, "port": port, "design": firmware.get("design"),
                    "register_map": str(Path(firmware["bus"]["register_map"]).resolve()), "baud_rate": firmware["bus"]["baud_rate"],
                    "servos": [{"id": s["id"], "joint": s["joint"], "registers": dict(s["registers"]), "state": "pending"}
                               for s in firmware["servos"]]}
        write_json(self.path, self.doc)

    def mark(self, servo_id: int, state: str) -> None:
        for s in self.doc["servos"]:
            if s["id"] == servo_id:
                s["state"] = state
        write_json(self.path, self.doc)

    def in_doubt(self) -> list[dict]:
        return [s for s in (self.doc or {}).get("servos", []) if s["state"] in IN_DOUBT]

    def finish(self) -> None:
        """No servo left in doubt: the journal goes."""
        self.path.unlink(missing_ok=True)
        self.doc = None
