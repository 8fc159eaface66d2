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
``failed-rollback`` (a transaction ends with the servo locked and its configuration verified, or
rolled back), and removes the journal once no servo is left in doubt. A servo never touched
(``pending``) needs nothing.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

from .._io import read_json, write_json
from ..errors import InputError

FORMAT = "headdesign-journal"
IN_DOUBT = ("writing", "failed-rollback")


class JournalError(InputError):
    """A journal file that is not one."""


def default_journal(port: str) -> Path:
    """Where the journal of ``port`` lives: ``$HEADDESIGN_STATE_DIR`` or
    ``~/.local/state/headdesign``, one file per port."""
    base = Path(os.environ.get("HEADDESIGN_STATE_DIR") or Path.home() / ".local" / "state" / "headdesign")
    return base / f"bus-{re.sub(r'[^A-Za-z0-9._-]+', '_', port).strip('_') or 'port'}.journal.json"


class Journal:
    """The journal file of one bus."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.doc: dict | None = None

    def load(self) -> dict | None:
        """The journal left by an earlier export, or None."""
        if not self.path.exists():
            return None
        doc = read_json(self.path, JournalError)
        ok = (isinstance(doc, dict) and doc.get("format") == FORMAT and isinstance(doc.get("servos"), list)
              and all(isinstance(s, dict) and isinstance(s.get("id"), int) and isinstance(s.get("registers"), dict)
                      and s.get("state") in ("pending", "writing", "configured", "unchanged", "failed-rollback") for s in doc["servos"]))
        if not ok:
            raise JournalError(self.path, "", "not a headdesign journal (move it away to start afresh)")
        self.doc = doc
        return doc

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
