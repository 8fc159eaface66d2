"""Joint trajectories as piecewise polynomials (``scipy.interpolate.PPoly``).

Every trajectory is one vector-valued PPoly q(t); velocity and acceleration are its exact
derivatives, so a study can evaluate the state at any instant (e.g. exactly when the tilt
angle passes 90 deg) rather than interpolating sampled torques.

Profiles:
- :func:`build_ramp_cruise` — the paper's SolidWorks Motion run (Sec. 6.1): speed ramps
  linearly from rest to ``speed`` in ``accel_time``, then cruises (no deceleration).
- :func:`build_trapezoid` — rest to rest, acceleration-limited, with a cruise if it fits.
- :func:`build_s_curve` — rest to rest, jerk-limited (7 segments).
- :func:`build_saccade` — several joints rest to rest along a straight line in joint space
  (conjugate pans plus tilt, vergence), all on the time scale of the longest move.
- :func:`build_spline` / :func:`load_csv` — any joint trajectory through samples.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.polynomial.legendre import leggauss
from scipy.interpolate import CubicSpline, PPoly

from .._csv import numeric_rows
from ..errors import StudyError


@dataclass(frozen=True)
class Trajectory:
    """q(t) of named joints, in rad, for t in [0, duration_s].

    Attributes:
        joint_names: The joints, in the column order of ``q``.
        q_pp: Vector-valued PPoly of the joint angles (rad) against time (s).
        name: A short label for reports.
    """

    joint_names: tuple[str, ...]
    q_pp: PPoly
    name: str = "trajectory"

    @property
    def duration_s(self) -> float:
        return float(self.q_pp.x[-1] - self.q_pp.x[0])

    @property
    def breakpoints_s(self) -> np.ndarray:
        return np.asarray(self.q_pp.x, dtype=float)

    def q(self, t) -> np.ndarray:
        return np.atleast_2d(self.q_pp(np.asarray(t, dtype=float)))

    def v(self, t) -> np.ndarray:
        return np.atleast_2d(self.q_pp.derivative(1)(np.asarray(t, dtype=float)))

    def a(self, t) -> np.ndarray:
        return np.atleast_2d(self.q_pp.derivative(2)(np.asarray(t, dtype=float)))

    def sample_times(self, dt_s: float = 1e-3, extra=()) -> np.ndarray:
        """A uniform grid of step ``dt_s`` merged with the breakpoints and ``extra`` times."""
        t0, t1 = self.q_pp.x[0], self.q_pp.x[-1]
        n = max(2, int(math.ceil((t1 - t0) / dt_s)) + 1)
        grid = np.concatenate([np.linspace(t0, t1, n), self.breakpoints_s, np.asarray(list(extra), dtype=float)])
        return np.unique(grid[(grid >= t0) & (grid <= t1)])

    def peak_times(self, dt_s: float = 1e-3) -> np.ndarray:
        """The grid of :meth:`sample_times` plus an instant just before each interior
        breakpoint: the left limits of the jumps in qdd, where peaks of the torque can sit."""
        bps = self.breakpoints_s[1:-1]
        return self.sample_times(dt_s, extra=np.concatenate([bps - 1e-9, bps]))

    def quadrature(self, dt_s: float = 1e-3, order: int = 8) -> tuple[np.ndarray, np.ndarray]:
        """Gauss-Legendre nodes and weights (t, w) for integrals over the run: ``order`` nodes
        on sub-intervals of at most ``20 dt_s`` of each polynomial piece, strictly inside it
        (the integrands are smooth there, and qdd is that piece's)."""
        nodes, weights = leggauss(order)
        tn, wn = [], []
        edges = self.breakpoints_s
        for t0, t1 in zip(edges[:-1], edges[1:]):
            n_sub = max(1, int(math.ceil((t1 - t0) / (20 * dt_s))))
            sub = np.linspace(t0, t1, n_sub + 1)
            for s0, s1 in zip(sub[:-1], sub[1:]):
                tn.append((s1 - s0) / 2 * nodes + (s1 + s0) / 2)
                wn.append(weights * (s1 - s0) / 2)
        return np.concatenate(tn), np.concatenate(wn)

    def column(self, joint: str) -> int:
        if joint not in self.joint_names:
            raise StudyError(None, "trajectory", f"no joint {joint!r} in the trajectory ({', '.join(self.joint_names)})")
        return self.joint_names.index(joint)

    def time_at_angle(self, joint: str, angle_rad: float) -> float | None:
        """First time the joint reaches ``angle_rad``, or None if it never does."""
        k = self.column(joint)
        c = self.q_pp.c[..., k] if self.q_pp.c.ndim == 3 else self.q_pp.c
        scalar = PPoly(c, self.q_pp.x, extrapolate=False)
        roots = scalar.solve(angle_rad, discontinuity=False, extrapolate=False)
        roots = list(roots[np.isfinite(roots)])
        # Breakpoints where the joint sits exactly at the angle (the start, or the end of a
        # rest-to-rest move, a double root that solve() may miss).
        for x in self.q_pp.x:
            if abs(float(scalar(x)) - angle_rad) <= 1e-9 * max(1.0, abs(angle_rad)):
                roots.append(float(x))
        return float(min(roots)) if roots else None


def _integrate(highest: PPoly, order: int, q0: float) -> PPoly:
    """Integrate a piecewise polynomial ``order`` times from rest at ``q0``."""
    pp = highest.antiderivative(order)
    c = pp.c.copy()
    c[-1] += q0
    return PPoly(c, pp.x)


def _combine(driven: str, pp: PPoly, joints, hold_rad: dict[str, float] | None, name: str) -> Trajectory:
    joints = tuple(joints) if joints else (driven,)
    hold_rad = hold_rad or {}
    if driven not in joints:
        raise StudyError(None, "profile.joint", f"{driven!r} is not one of the model's joints ({', '.join(joints)})")
    for j in hold_rad:
        if j not in joints:
            raise StudyError(None, f"profile.hold_deg.{j}", f"{j!r} is not one of the model's joints ({', '.join(joints)})")
    k, m = pp.c.shape
    c = np.zeros((k, m, len(joints)))
    for i, j in enumerate(joints):
        if j == driven:
            c[:, :, i] = pp.c
        else:
            c[-1, :, i] = hold_rad.get(j, 0.0)
    return Trajectory(joints, PPoly(c, pp.x), name)


def _positive(field: str, v: float):
    if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
        raise StudyError(None, field, f"must be a finite number > 0, got {v!r}")


def build_ramp_cruise(joint: str, speed_rad_s: float, accel_time_s: float, end_rad: float, start_rad: float = 0.0,
                      joints=None, hold_rad=None, overrun_s: float = 0.0) -> Trajectory:
    """Start at rest, ramp the speed linearly to ``speed_rad_s`` in ``accel_time_s``, then cruise
    past ``end_rad`` (the paper's Fig. 12 run: pi/3 rad/s, 0.5 s, 0 -> 90 deg).

    The trajectory lasts until ``overrun_s`` after the joint passes ``end_rad``.
    """
    _positive("profile.speed", speed_rad_s)
    _positive("profile.accel_time_s", accel_time_s)
    span = end_rad - start_rad
    if span == 0:
        raise StudyError(None, "profile.end", "end equals start: the run would not move")
    sign = math.copysign(1.0, span)
    alpha = sign * speed_rad_s / accel_time_s
    ramp_angle = 0.5 * speed_rad_s * accel_time_s
    if ramp_angle >= abs(span):
        t_end = math.sqrt(2 * abs(span) / abs(alpha)) + overrun_s
        breaks = [0.0, t_end]
        a = PPoly(np.array([[alpha]]), breaks)
    else:
        t_cross = accel_time_s + (abs(span) - ramp_angle) / speed_rad_s
        a = PPoly(np.array([[alpha, 0.0]]), [0.0, accel_time_s, t_cross + overrun_s])
    return _combine(joint, _integrate(a, 2, start_rad), joints, hold_rad, "ramp_cruise")


def _rest_to_rest(start_rad, end_rad, **limits) -> tuple[float, float]:
    """Check the limits (> 0) and the span; return (distance, direction sign)."""
    for name, v in limits.items():
        _positive(f"profile.{name}", v)
    span = end_rad - start_rad
    if span == 0:
        raise StudyError(None, "profile.end", "end equals start: the move would not move")
    return abs(span), math.copysign(1.0, span)


def build_trapezoid(joint: str, start_rad: float, end_rad: float, speed_rad_s: float, accel_rad_s2: float,
                    joints=None, hold_rad=None) -> Trajectory:
    """Rest-to-rest move with a trapezoidal speed (a triangle if the cruise speed is not reached)."""
    d, s = _rest_to_rest(start_rad, end_rad, speed=speed_rad_s, accel=accel_rad_s2)
    v = min(speed_rad_s, math.sqrt(d * accel_rad_s2))
    ta = v / accel_rad_s2
    tv = (d - v * ta) / v
    durations = [ta, tv, ta]
    values = [s * accel_rad_s2, 0.0, -s * accel_rad_s2]
    return _combine(joint, _integrate(_piecewise_constant(durations, values), 2, start_rad), joints, hold_rad, "trapezoid")


def build_s_curve(joint: str, start_rad: float, end_rad: float, speed_rad_s: float, accel_rad_s2: float,
                  jerk_rad_s3: float, joints=None, hold_rad=None) -> Trajectory:
    """Rest-to-rest, jerk-limited 7-segment move (double-S profile)."""
    d, s = _rest_to_rest(start_rad, end_rad, speed=speed_rad_s, accel=accel_rad_s2, jerk=jerk_rad_s3)
    A, J = accel_rad_s2, jerk_rad_s3

    def accel_phase(v):
        """(jerk time, constant-acceleration time, distance) to go from rest to speed v."""
        if v * J >= A * A:
            tj, tc = A / J, v / A - A / J
        else:
            tj, tc = math.sqrt(v / J), 0.0
        return tj, tc, v * (2 * tj + tc) / 2

    v = speed_rad_s
    if 2 * accel_phase(v)[2] > d:
        lo, hi = 0.0, v
        for _ in range(200):  # bisection on the peak speed: distance grows monotonically with it
            mid = (lo + hi) / 2
            lo, hi = (mid, hi) if 2 * accel_phase(mid)[2] <= d else (lo, mid)
        v = lo
    tj, tc, dacc = accel_phase(v)
    tv = max(0.0, (d - 2 * dacc) / v)
    durations = [tj, tc, tj, tv, tj, tc, tj]
    values = [s * J, 0.0, -s * J, 0.0, -s * J, 0.0, s * J]
    return _combine(joint, _integrate(_piecewise_constant(durations, values), 3, start_rad), joints, hold_rad, "s_curve")


def build_saccade(moves: dict[str, tuple[float, float]], speed_rad_s: float, accel_rad_s2: float,
                  jerk_rad_s3: float | None = None, joints=None, hold_rad=None, name: str = "saccade") -> Trajectory:
    """Several joints rest to rest at once: ``moves`` maps a joint to (start, end) in rad.

    The joint with the largest span follows a trapezoid (or, with ``jerk_rad_s3``, an S-curve)
    at the limits; every other joint follows the same normalised profile scaled to its own
    span, so all arrive together along a straight line in joint space (how a gaze controller
    moves conjugate pans and tilt). No joint exceeds the limits: each one's speed is its span
    over the largest span times the leader's."""
    if not moves:
        raise StudyError(None, "profile.start_deg", "a saccade moves at least one joint")
    joints = tuple(joints) if joints else tuple(moves)
    hold_rad = hold_rad or {}
    for j in list(moves) + list(hold_rad):
        if j not in joints:
            raise StudyError(None, "profile", f"{j!r} is not one of the model's joints ({', '.join(joints)})")
    spans = {j: e - s for j, (s, e) in moves.items()}
    lead = max(spans, key=lambda j: abs(spans[j]))
    big = abs(spans[lead])
    if big == 0:
        raise StudyError(None, "profile.end_deg", "every end equals its start: the saccade would not move")
    unit = (build_trapezoid(lead, 0.0, big, speed_rad_s, accel_rad_s2) if jerk_rad_s3 is None
            else build_s_curve(lead, 0.0, big, speed_rad_s, accel_rad_s2, jerk_rad_s3))
    c0 = unit.q_pp.c[..., 0]
    c = np.zeros(c0.shape + (len(joints),))
    for i, j in enumerate(joints):
        if j in moves:
            c[..., i] = c0 * (spans[j] / big)
            c[-1, :, i] += moves[j][0]
        else:
            c[-1, :, i] = hold_rad.get(j, 0.0)
    return Trajectory(joints, PPoly(c, unit.q_pp.x), name)


def _piecewise_constant(durations, values) -> PPoly:
    keep = [(dt, v) for dt, v in zip(durations, values) if dt > 1e-12]
    breaks = np.concatenate([[0.0], np.cumsum([dt for dt, _ in keep])])
    return PPoly(np.array([[v for _, v in keep]]), breaks)


def build_spline(t_s, q_rad, joint_names, name: str = "spline", file=None) -> Trajectory:
    """Cubic spline through samples ``q_rad`` (K x n, rad) at times ``t_s`` (K, s)."""
    t = np.asarray(t_s, dtype=float)
    q = np.asarray(q_rad, dtype=float).reshape(len(t), -1)
    if len(t) < 4:
        raise StudyError(file, "t_s", f"needs at least 4 samples, got {len(t)}")
    if not np.all(np.isfinite(t)) or not np.all(np.isfinite(q)):
        raise StudyError(file, "t_s", "contains NaN or infinite values")
    if np.any(np.diff(t) <= 0):
        k = int(np.argmax(np.diff(t) <= 0))
        raise StudyError(file, "t_s", f"time must increase strictly (sample {k + 1}: {t[k + 1]} after {t[k]})")
    spline = CubicSpline(t - t[0], q, axis=0)
    return Trajectory(tuple(joint_names), PPoly(spline.c, spline.x), name)


def load_csv(path: str | Path, joints=None, hold_rad=None) -> Trajectory:
    """Load a trajectory from CSV: a time column ``t_s`` and one column per joint named
    ``<joint>_rad`` or ``<joint>_deg`` (degrees are converted here). Joints of the model that
    the file does not name are held at ``hold_rad`` (default 0)."""
    path = Path(path)
    if not path.is_file():
        raise StudyError(path, "", "file not found")
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:  # a spreadsheet's byte-order mark is no column
            rows = [r for r in csv.reader(f) if r and not r[0].startswith("#")]
    except UnicodeDecodeError as e:
        raise StudyError(path, "", f"not UTF-8 text: {e}") from None
    except (OSError, csv.Error) as e:
        raise StudyError(path, "", f"cannot read: {getattr(e, 'strerror', None) or e}") from None
    if len(rows) < 2:
        raise StudyError(path, "", "needs a header line and samples")
    header = [h.strip() for h in rows[0]]
    if header[0] != "t_s":
        raise StudyError(path, "t_s", f"first column must be t_s (time in s), got {header[0]!r}")
    cols, scale = [], []
    for h in header[1:]:
        if h.endswith("_rad"):
            cols.append(h[:-4]), scale.append(1.0)
        elif h.endswith("_deg"):
            cols.append(h[:-4]), scale.append(math.pi / 180)
        else:
            raise StudyError(path, h, "joint columns must end in _rad or _deg")
        if cols.count(cols[-1]) > 1:
            first = header[1 + cols.index(cols[-1])]
            raise StudyError(path, h, f"joint {cols[-1]} given twice (columns {first} and {h}); give each joint one column")
    from .._ranges import JOINT_ANGLE_DEG, JOINT_ANGLE_RAD, MOTION_TIME_S

    ranges = {h: (JOINT_ANGLE_RAD if h.endswith("_rad") else JOINT_ANGLE_DEG) for h in header[1:]}
    data = numeric_rows(path, header, rows[1:], StudyError, ranges={**ranges, "t_s": MOTION_TIME_S})
    joints = tuple(joints) if joints else tuple(cols)
    for c in cols:
        if c not in joints:
            raise StudyError(path, f"{c}", f"not a joint of the model ({', '.join(joints)})")
    q = np.zeros((len(data), len(joints)))
    for i, j in enumerate(joints):
        q[:, i] = (hold_rad or {}).get(j, 0.0)
    for c, s, k in zip(cols, scale, range(1, len(header))):
        q[:, joints.index(c)] = data[:, k] * s
    return build_spline(data[:, 0], q, joints, name=path.stem, file=path)
