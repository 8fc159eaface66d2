"""Step logs (CSV): one firmware sample per row, the run's gains and load in comment lines.

``t_s, command_deg, position_deg`` (or ``*_rad``), optional ``current_A`` and ``duty``; degrees
are converted here, SI inside. See the README's "Step logs" for the format.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import _ranges as R
from .._csv import numeric_rows
from .._io import atomic_path
from ..errors import InputError
from .servo_load import ServoLoad


class LogError(InputError):
    """A step log is malformed or unusable."""


LOG_HEADER = "# headdesign servo step log v1"
STEP_MIN_RAD = 1e-9
"""A command that spans less than this never steps (one encoder count is 3.8e-4 rad)."""
META_KEYS = ("kp", "ki", "kd", "load_inertia_kgm2", "gravity_amplitude_Nm", "gravity_phase_rad", "joint", "servo_model", "t_step_s", "servo_id")


@dataclass
class StepLog:
    """One logged step. Angles in rad, time in s, current in A, duty in [-1, 1]."""

    t_s: np.ndarray
    command_rad: np.ndarray
    position_rad: np.ndarray
    current_A: np.ndarray | None
    duty: np.ndarray | None
    meta: dict
    path: str | None = None

    @property
    def gains(self) -> tuple[float, float, float]:
        return float(self.meta["kp"]), float(self.meta["ki"]), float(self.meta["kd"])

    @property
    def load(self) -> ServoLoad:
        return ServoLoad(str(self.meta.get("joint", "")), float(self.meta["load_inertia_kgm2"]),
                         float(self.meta.get("gravity_amplitude_Nm", 0.0)), float(self.meta.get("gravity_phase_rad", 0.0)), "log metadata")


def save_log(log: StepLog, path: str | Path) -> Path:
    """Write a log as CSV (degrees for angles, as bench tools show them) with metadata."""
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_text(log_text(log), encoding="utf-8", newline="")
    return path


def log_text(log: StepLog) -> str:
    """The CSV text of a log, metadata lines first."""
    with io.StringIO(newline="") as f:
        f.write(LOG_HEADER + "\n")
        for k in META_KEYS:
            if log.meta.get(k) is not None:
                f.write(f"# {k} = {log.meta[k]}\n")
        cols = ["t_s", "command_deg", "position_deg"] + (["current_A"] if log.current_A is not None else []) + (["duty"] if log.duty is not None else [])
        w = csv.writer(f)
        w.writerow(cols)
        for k in range(len(log.t_s)):
            row = [f"{log.t_s[k]:.6f}", f"{math.degrees(log.command_rad[k]):.9g}", f"{math.degrees(log.position_rad[k]):.9g}"]
            if log.current_A is not None:
                row.append(f"{log.current_A[k]:.6g}")
            if log.duty is not None:
                row.append(f"{log.duty[k]:.6g}")
            w.writerow(row)
        return f.getvalue()


NUMERIC_META = ("kp", "ki", "kd", "load_inertia_kgm2", "gravity_amplitude_Nm", "gravity_phase_rad", "t_step_s")
"""Metadata lines whose value is a number (anything after it on the line is a remark)."""
META_RANGES = {"kp": R.GAIN, "ki": R.GAIN, "kd": R.GAIN, "load_inertia_kgm2": R.LOAD_INERTIA_KGM2,
               "gravity_amplitude_Nm": R.SIGNED_TORQUE_NM, "gravity_phase_rad": R.PHASE_RAD, "t_step_s": R.LOG_TIME_S}
"""The physical range of each numeric metadata line."""
COLUMN_RANGES = {"t_s": R.LOG_TIME_S, "command_deg": R.JOINT_ANGLE_DEG, "position_deg": R.JOINT_ANGLE_DEG,
                 "command_rad": R.JOINT_ANGLE_RAD, "position_rad": R.JOINT_ANGLE_RAD, "current_A": R.SIGNED_CURRENT_A,
                 "duty": R.DUTY}
"""The physical range of each column (a current log's ``current_A`` included)."""


def load_log(path: str | Path) -> StepLog:
    """Read and check a step log: at least 20 samples, time strictly increasing, finite, a
    step that moves, and the metadata the fit needs (gains, load)."""
    path = Path(path)
    if not path.is_file():
        raise LogError(path, "", "file not found")
    meta, rows = {}, []
    try:
        lines = path.read_text(encoding="utf-8-sig").splitlines()  # a spreadsheet's byte-order mark is no column
    except UnicodeDecodeError as e:
        raise LogError(path, "", f"not UTF-8 text: {e}") from None
    for line in lines:
        if line.startswith("#"):
            if "=" in line:  # "# kp = 40.0   (a remark)": the value is the first word, the rest a remark
                k, _, v = line[1:].partition("=")
                k = k.strip()
                if k not in META_KEYS:
                    raise LogError(path, k, f"unknown metadata key; expected one of {', '.join(META_KEYS)}")
                if k in meta:
                    raise LogError(path, k, "metadata key given twice (which one the run used is unknown)")
                words = v.split()
                meta[k] = words[0] if words and k in NUMERIC_META else v.strip()
            continue
        if line.strip():
            rows.append(line.strip())
    if not rows:
        raise LogError(path, "", "no header line and no samples")
    header = [h.strip() for h in next(csv.reader([rows[0]]))]
    need = ["t_s", "command_deg", "position_deg"]
    alt = ["t_s", "command_rad", "position_rad"]
    if header[:3] == need:
        scale = math.pi / 180
    elif header[:3] == alt:
        scale = 1.0
    else:
        raise LogError(path, "header", f"first columns must be {', '.join(need)} (or *_rad), got {', '.join(header[:3])}")
    for h in header[3:]:
        if h not in ("current_A", "duty"):
            raise LogError(path, h, "unknown column; optional columns are current_A and duty")
    data = numeric_rows(path, header, [next(csv.reader([r])) for r in rows[1:]], LogError, ranges=COLUMN_RANGES)
    if data.shape[0] < 20:
        raise LogError(path, "t_s", f"too few samples ({data.shape[0]}); a step log needs at least 20")
    t = data[:, 0]
    if np.any(np.diff(t) <= 0):
        k = int(np.argmax(np.diff(t) <= 0))
        raise LogError(path, "t_s", f"time must increase (row {k + 2}: {t[k + 1]} after {t[k]})")
    cmd, pos = data[:, 1] * scale, data[:, 2] * scale
    if np.ptp(cmd) < STEP_MIN_RAD:
        raise LogError(path, "command_deg", f"the command never steps (it spans {math.degrees(np.ptp(cmd)):.3g} deg)")
    if np.ptp(pos) < 0.1 * np.ptp(cmd):
        raise LogError(path, "position_deg", f"the servo never moves ({math.degrees(np.ptp(pos)):.3g} deg for a {math.degrees(np.ptp(cmd)):.3g} deg step)")
    for k in ("kp", "ki", "kd", "load_inertia_kgm2"):
        if k not in meta:
            raise LogError(path, k, "missing metadata line '# %s = ...' (the fit needs the gains and load of the run)" % k)
    out_meta = dict(meta)
    for k in NUMERIC_META:
        if k in meta:
            try:
                out_meta[k] = float(meta[k])
            except ValueError:
                raise LogError(path, k, f"must be a number, got {meta[k]!r}") from None
            if not math.isfinite(out_meta[k]):
                raise LogError(path, k, f"must be finite, got {meta[k]}")
            if out_meta[k] not in META_RANGES[k]:
                raise LogError(path, k, META_RANGES[k].reason(out_meta[k]))
    cur = data[:, header.index("current_A")] if "current_A" in header else None
    duty = data[:, header.index("duty")] if "duty" in header else None
    return StepLog(t, cmd, pos, cur, duty, out_meta, str(path))
