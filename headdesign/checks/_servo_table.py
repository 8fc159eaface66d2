"""The ``[servos]`` table an envelope and a sweep file share (private to the checks)."""

from __future__ import annotations

from pathlib import Path

from .._toml import Reader
from ..errors import StudyError
from ..servo import load_servo_model


def read_servo_models(path: Path, r: Reader) -> dict:
    """``{name: ServoModel}`` of the ``[servos]`` table (model files relative to ``path``)."""
    sv = r.table("servos")
    if not sv:
        raise StudyError(path, "servos", "name at least one servo model file")
    servos = {}
    for name in sv:
        f = path.parent / Reader(path, sv, "servos.", StudyError).str(name)
        if not f.is_file():
            raise StudyError(path, f"servos.{name}", f"servo model file {f} not found")
        servos[name] = load_servo_model(f)
    return servos
