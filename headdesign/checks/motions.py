"""The motion set of an envelope or sweep file: ``[motions.NAME]`` tables, any study profile,
each flagged as a gaze shift or not (the energy-per-gaze-shift requirement)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from .._toml import Reader
from ..dynamics import check_within_limits, read_profile
from ..errors import StudyError


@dataclass(frozen=True)
class Motion:
    """One motion of a motion set. ``gaze_shift``: counts for the energy per gaze shift."""

    name: str
    trajectory: object
    gaze_shift: bool = False


def read_motions(path: Path, r: Reader) -> dict:
    """The ``[motions]`` table: ``{name: (ProfileSpec, gaze shift)}``; a saccade is a gaze
    shift unless it says ``gaze_shift = false``."""
    mt = r.table("motions")
    if not mt:
        raise StudyError(path, "motions", "give at least one motion")
    motions = {}
    for name, tbl in mt.items():
        if not isinstance(tbl, dict):
            raise StudyError(path, f"motions.{name}", "must be a profile table")
        tbl = dict(tbl)
        shift = tbl.pop("gaze_shift", None)
        if shift is not None and not isinstance(shift, bool):
            raise StudyError(path, f"motions.{name}.gaze_shift", f"must be true or false, got {shift!r}")
        prof = read_profile(path, tbl, f"motions.{name}.")
        motions[name] = (prof, prof.kind == "saccade" if shift is None else shift)
    return motions


def build_motions(study, head) -> list[Motion]:
    """The motion set of an envelope or sweep study, built on ``head``'s joints and checked
    against their ranges."""
    out = []
    for name, (prof, shift) in study.motions.items():
        traj = prof.build(head.joint_names)
        try:
            check_within_limits(head, traj, study.path)
        except StudyError as e:
            raise StudyError(study.path, f"motions.{name}", e.reason) from None
        out.append(Motion(name, traj, shift))
    return out
