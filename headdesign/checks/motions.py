"""The motion set of an envelope or sweep file: ``[motions.NAME]`` tables, any study profile,
each flagged as a gaze shift or not (the energy-per-gaze-shift requirement)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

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
    """The ``[motions]`` table: ``{name: (ProfileSpec, gaze shift)}``; a saccade or an
    optimal gaze shift is a gaze shift unless it says ``gaze_shift = false``."""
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
        motions[name] = (prof, prof.kind in ("saccade", "optimal_gaze") if shift is None else shift)
    return motions


def build_motions(study, head) -> list[Motion]:
    """The motion set of an envelope or sweep study, built on ``head``'s joints and checked
    against their ranges."""
    out = []
    for name, (prof, shift) in study.motions.items():
        try:
            traj = prof.build(head.joint_names, head)
        except StudyError as e:
            if e.file != "<memory>":  # the profile's own field, named already
                raise
            # a motion the model cannot make (an optimal gaze shift on a head without cameras)
            raise StudyError(study.path, f"motions.{name}", e.reason) from None
        try:
            check_within_limits(head, traj, study.path)
        except StudyError as e:
            raise StudyError(study.path, f"motions.{name}", e.reason) from None
        out.append(Motion(name, traj, shift))
    return out


def motion_table(head, motions: list[Motion], dt_s: float = 1e-3, extra: dict | None = None) -> dict:
    """Per motion of the nominal design ``head``: the peak |torque| per joint (N·m, RNEA) and the
    mechanical energy the servos put in, ``∫ Σ_j |τ_j q̇_j| dt`` (J, the trapezoidal rule on the
    peak-time grid); ``extra`` adds trajectories that are not in the motion set ({name: traj})."""
    from ..dynamics.torque import compute_torques

    out = {}
    items = [(m.name, m.trajectory) for m in motions] + list((extra or {}).items())
    for name, traj in items:
        perm = head.trajectory_columns(traj)
        inv = np.argsort(perm)
        t = traj.peak_times(dt_s)
        q, v, a = traj.q(t), traj.v(t), traj.a(t)
        tau = compute_torques(head, q[:, perm], v[:, perm], a[:, perm])[:, inv]
        power = np.sum(np.abs(tau * v), axis=1)
        out[name] = {"duration_s": traj.duration_s, "peak_torque_Nm": {j: float(np.max(np.abs(tau[:, k]))) for k, j in enumerate(traj.joint_names)},
                     "energy_J": float(np.sum(np.diff(t) * 0.5 * (power[1:] + power[:-1])))}
    return out
