"""Requirements of a design envelope: each holds one metric to a limit, ``value <= limit``.

The kinds (:data:`REQUIREMENTS`) an envelope or sweep file names in ``[requirements.NAME]``;
a limit is a fraction of a servo rating, the torque-speed reserve, or an absolute value whose
key carries its unit (``max_W`` or ``max_mW`` ...). SI inside; ``unit`` and ``scale`` are the
display unit and factor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .. import _ranges as R
from .._frozen import freeze_fields
from .._toml import Reader
from ..design import JOINTS
from ..errors import StudyError
from .metrics import Metrics


@dataclass(frozen=True)
class RequirementKind:
    """A requirement kind: which metric it holds to which kind of limit.

    Attributes:
        per_joint: Evaluated for each servo (``name[joint]``) or once per design.
        metric: The metric's name (:class:`~headdesign.checks.metrics.Metrics`; it ends in its SI unit).
        description: What is held to what, for tables and JUnit.
        si_unit: The SI unit of the metric's values and of the limit (``1`` for a fraction).
        rating: The servo rating the limit is a fraction (the file's ``margin``) of, if any.
        limit_units: ``{key: SI value of one unit}`` of an absolute limit (``max_W`` ...), if any.
        unit, scale: Display unit and the SI -> display factor.
        needs_tuning: Evaluated from the step responses of the tuned gains.
    """

    per_joint: bool
    metric: str
    description: str
    si_unit: str
    rating: str | None = None
    limit_units: dict = field(default_factory=dict)
    unit: str = ""
    scale: float = 1.0
    needs_tuning: bool = False
    at_least: bool = False
    """The metric is held above the limit (``value >= limit``: a clearance), not below it."""
    fixed_limit: float | None = None
    """The limit of a kind that takes none from the file (``no_self_collision``), SI."""

    def __post_init__(self):
        freeze_fields(self)


REQUIREMENTS = {
    "peak_torque": RequirementKind(True, "peak_torque_Nm", "peak servo torque <= margin x rated torque", "N·m",
                                   rating="rated_torque_Nm", unit="N·m"),
    "rms_torque": RequirementKind(True, "rms_torque_Nm", "RMS servo torque over the duty cycle <= margin x continuous torque", "N·m",
                                  rating="continuous_torque_Nm", unit="N·m"),
    "torque_speed": RequirementKind(True, "torque_speed_use",
                                    "every point under the torque-speed line: torque / available torque <= 1 - margin", "1",
                                    unit="%", scale=100.0),
    "peak_speed": RequirementKind(True, "peak_speed_rad_s", "peak joint speed <= margin x rated speed", "rad/s",
                                  rating="rated_speed_rad_s", unit="deg/s", scale=180 / math.pi),
    "holding_power": RequirementKind(False, "holding_power_W", "I^2 R of all servos at the worst posture <= budget", "W",
                                     limit_units={"max_W": 1.0, "max_mW": 1e-3}, unit="W"),
    "gaze_shift_energy": RequirementKind(False, "gaze_shift_energy_J", "electrical energy of the costliest gaze shift <= budget", "J",
                                         limit_units={"max_J": 1.0, "max_mJ": 1e-3}, unit="J"),
    "total_mass": RequirementKind(False, "total_mass_kg", "mass of the whole head <= budget", "kg",
                                  limit_units={"max_kg": 1.0, "max_g": 1e-3}, unit="kg"),
    "settling_time": RequirementKind(True, "settling_time_s", "settling time of the tuning spec's step <= limit", "s",
                                     limit_units={"max_s": 1.0, "max_ms": 1e-3}, unit="s", needs_tuning=True),
    "steady_state_error": RequirementKind(True, "steady_state_error_rad", "steady-state error of the tuning spec's step <= limit", "rad",
                                          limit_units={"max_deg": math.pi / 180, "max_rad": 1.0}, unit="deg", scale=180 / math.pi,
                                          needs_tuning=True),
    "no_self_collision": RequirementKind(False, "min_clearance_m",
                                         "no two parts that may collide touch: their smallest distance over every motion > 1 µm (coal's contact)",
                                         "m", unit="mm", scale=1e3, at_least=True, fixed_limit=1e-6),
    "min_clearance": RequirementKind(False, "min_clearance_m",
                                     "smallest distance between parts that may collide, over every motion >= limit", "m",
                                     limit_units={"min_mm": 1e-3, "min_m": 1.0}, unit="mm", scale=1e3, at_least=True),
    "gaze_error": RequirementKind(False, "gaze_error_rad", "gaze error: the worse camera's angle to the interest point after a gaze <= limit", "rad",
                                  limit_units={"max_deg": math.pi / 180, "max_rad": 1.0}, unit="deg", scale=180 / math.pi),
}
"""Every requirement name an envelope file may use."""

NOT_EVALUATED: dict = {}
"""Requirements a file may name that nothing evaluates yet (reported as skipped, with why)."""

NEEDS_COLLISION = ("no_self_collision", "min_clearance")
"""Requirements the collision stage evaluates: the clearance of the parts along the motions
(:mod:`headdesign.checks.clearance`), over the first ``samples`` Monte Carlo placements."""

NEEDS_GAZE = ("gaze_error",)
"""Requirements the gaze simulation evaluates (the envelope's, not a sweep's: each sample is a
calibration and gaze trials, seconds each)."""


@dataclass(frozen=True)
class Requirement:
    """One ``[requirements.NAME]`` table: a kind, what it applies to, and its limit.

    Exactly one way to the limit is given, by the kind (SI, in the kind's ``si_unit``):

    Attributes:
        rating_fraction: limit = this x the servo's rating (the file's ``margin``, in (0, 1]).
        reserve_fraction: limit = 1 - this, of the available torque (``torque_speed``'s
            ``margin``, in [0, 1)).
        absolute_limit: the limit itself (``max_W`` ... converted to SI).
        dwell_s: The duty cycle's hold at each motion's end posture (``rms_torque``), s.
        gaze: ``gaze_error``'s Monte Carlo run (see the field).
    """

    name: str
    kind: RequirementKind
    designs: tuple[str, ...] | None
    joints: tuple[str, ...] | None
    servo: str | None
    rating_fraction: float | None = None
    reserve_fraction: float | None = None
    absolute_limit: float | None = None
    dwell_s: float = 0.0
    gaze: dict = field(default_factory=dict)
    """``gaze_error``'s run: ``calibrated``, Monte Carlo ``samples``, ``trials`` per sample,
    ``ablation_samples`` per error source; a collision requirement's ``samples`` (the Monte Carlo
    placements its clearance is computed for)."""

    def __post_init__(self):
        freeze_fields(self)

    def limit(self, servo_model=None) -> float:
        """The limit, SI; of ``servo_model`` (a ServoModel) for a rating-based kind."""
        if self.kind.rating:
            return self.rating_fraction * servo_model.ratings[self.kind.rating][0]
        if self.reserve_fraction is not None:
            return 1.0 - self.reserve_fraction
        return self.absolute_limit


def read_requirements(path, t, assignments: dict, servos: dict, tuning: dict | None = None, sweep: bool = False) -> tuple[Requirement, ...]:
    """Parse the ``[requirements]`` tables of an envelope or sweep file. Raises :class:`StudyError`.

    Args:
        assignments: ``{name: {joint: servo name}}``: the servo of each joint, per design of an
            envelope file, or per servo choice of a sweep (where each choice drives every joint).
        servos: ``{servo name: ServoModel}`` (a rating-based requirement needs the rating).
        tuning: ``{design name: PID study path or None}`` of an envelope file, for the
            requirements that need tuned gains.
        sweep: A sweep's requirements (no ``designs`` key; none that needs gains or the gaze
            simulation).
    """
    if not t:
        raise StudyError(path, "requirements", "give at least one requirement")
    out = []
    for name, tbl in t.items():
        prefix = f"requirements.{name}"
        if name not in REQUIREMENTS:
            raise StudyError(path, prefix, f"unknown requirement {name!r}; expected one of {', '.join(REQUIREMENTS)}")
        if not isinstance(tbl, dict):
            raise StudyError(path, prefix, "must be a table")
        kind = REQUIREMENTS[name]
        if sweep and (kind.needs_tuning or name in NOT_EVALUATED or name in NEEDS_GAZE):
            raise StudyError(path, prefix, f"{name} is checked by the envelope (it needs {'tuned gains' if kind.needs_tuning else 'the gaze simulation'}), not in a sweep")
        r = Reader(path, tbl, prefix + ".", StudyError)
        allowed = {"joints", "servo"} if kind.per_joint else set()
        if not sweep:
            allowed |= {"designs"}
        allowed |= {"margin"} if kind.rating or name == "torque_speed" else set(kind.limit_units)
        if name == "rms_torque":
            allowed |= {"dwell_s"}
        if name in NEEDS_GAZE:
            allowed |= {"calibrated", "samples", "trials", "ablation_samples"}
        if name in NEEDS_COLLISION and not sweep:
            allowed |= {"samples"}
        for k in tbl:
            if k not in allowed and k.startswith(("max_", "min_")) and kind.limit_units:
                raise StudyError(path, f"{prefix}.{k}", f"inconsistent unit: {name} is in {kind.unit}; give one of {', '.join(kind.limit_units)}")
        r.allow(allowed)
        ds = _names(path, f"{prefix}.designs", tbl.get("designs"), assignments, "design")
        js = _names(path, f"{prefix}.joints", tbl.get("joints"), JOINTS, "joint")
        servo = r.str("servo", default=None)
        if servo is not None and servo not in servos:
            raise StudyError(path, f"{prefix}.servo", f"unknown servo {servo!r}; [servos] names {', '.join(servos)}")
        for dname in ds or tuple(assignments):
            servo_of = assignments[dname]
            for j in js or ():
                if j not in servo_of:
                    raise StudyError(path, f"{prefix}.joints", f"design {dname!r} has no servo on {j!r} (it drives {', '.join(servo_of) or 'none'})")
            if servo is not None and servo not in servo_of.values():
                raise StudyError(path, f"{prefix}.servo", f"servo {servo!r} is not in design {dname!r} (it uses {', '.join(sorted(set(servo_of.values())))})")
            if kind.needs_tuning and (tuning or {}).get(dname) is None:
                raise StudyError(path, f"designs.{dname}.tuning", f"missing: requirement {name} needs the PID study whose gains the servos run")
        margin, limit = 1.0 if kind.rating else 0.0, None
        if "margin" in allowed:  # a fraction of the rating, or the reserve kept (torque_speed)
            margin = r.float("margin", margin)
            if kind.rating and not 0 < margin <= 1:
                raise StudyError(path, f"{prefix}.margin", f"a fraction of the rating, in (0, 1]; got {margin}")
            if not kind.rating and not 0 <= margin < 1:
                raise StudyError(path, f"{prefix}.margin", f"a fraction of the available torque kept in reserve, in [0, 1); got {margin}")
        if kind.limit_units:
            given = [k for k in kind.limit_units if k in tbl]
            if len(given) != 1:
                raise StudyError(path, prefix, f"give exactly one limit of {', '.join(kind.limit_units)}")
            limit = r.float(given[0], within=LIMIT_RANGES[given[0]]) * kind.limit_units[given[0]]
        gaze = {}
        if name in NEEDS_GAZE:
            cal = tbl.get("calibrated", True)
            if not isinstance(cal, bool):
                raise StudyError(path, f"{prefix}.calibrated", f"true or false, got {cal!r}")
            gaze = {"calibrated": cal, "samples": r.int("samples", 8), "trials": r.int("trials", 3), "ablation_samples": r.int("ablation_samples", 2)}
            # (each count's range, 0 or 1..10000, checked below)
            for k, lo in (("samples", 1), ("trials", 1), ("ablation_samples", 0)):
                if not lo <= gaze[k] <= 10000:
                    raise StudyError(path, f"{prefix}.{k}", f"{lo}..10000, got {gaze[k]}")
            for dname in ds or tuple(assignments):
                if (tuning or {}).get(dname) is None:
                    raise StudyError(path, f"designs.{dname}.tuning", f"missing: requirement {name} needs the gains the servos run (their static error)")
        if name in NEEDS_COLLISION:
            n = r.int("samples", 100) if not sweep else 0
            if not 0 <= n <= 100000:
                raise StudyError(path, f"{prefix}.samples", f"0..100000 Monte Carlo placements, got {n}")
            gaze = {"samples": n}
        if kind.fixed_limit is not None:
            limit = kind.fixed_limit
        dwell = r.float("dwell_s", 0.0, within=R.MOTION_TIME_S) if name == "rms_torque" else 0.0
        if dwell < 0:
            raise StudyError(path, f"{prefix}.dwell_s", f"must be >= 0, got {dwell}")
        if kind.rating:
            for dname in ds or tuple(assignments):
                for j, sname in assignments[dname].items():
                    if (js is None or j in js) and kind.rating not in servos[sname].ratings:
                        raise StudyError(servos[sname].path, f"ratings.{kind.rating}", f"missing: requirement {name} of {path.name} needs it")
        out.append(Requirement(name, kind, ds, js, servo, rating_fraction=margin if kind.rating else None,
                               reserve_fraction=margin if name == "torque_speed" else None, absolute_limit=limit, dwell_s=dwell,
                               gaze=gaze))
    return tuple(out)


LIMIT_RANGES = {"max_W": R.POWER_W, "max_mW": R.POWER_W.scaled(1e3, "mW"), "max_J": R.ENERGY_J, "max_mJ": R.ENERGY_J.scaled(1e3, "mJ"),
                "max_kg": R.HEAD_MASS_KG, "max_g": R.HEAD_MASS_KG.scaled(1e3, "g"), "max_s": R.STEP_TIME_S,
                "max_ms": R.STEP_TIME_S.scaled(1e3, "ms"), "max_deg": R.ERROR_ANGLE_DEG, "max_rad": R.ERROR_ANGLE_DEG.scaled(R.DEG, "rad"),
                "min_m": R.CLEARANCE_M, "min_mm": R.CLEARANCE_M.scaled(1e3, "mm")}
"""The physical range of each absolute limit, in the unit of its key (the same quantity's range
in every unit: a power budget of 1 µW..10 kW, an energy of 1 µJ..100 kJ, a head of at most
1000 kg, a settling time of 1 ms..60 s, an angle error of 1e-6..180 deg, a clearance of 0..1 m)."""


def _names(path, field_name, value, known, what):
    if value is None:
        return None
    if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
        raise StudyError(path, field_name, f"must be a non-empty list of {what} names")
    for v in value:
        if v not in known:
            raise StudyError(path, field_name, f"unknown {what} {v!r}; expected one of {', '.join(known)}")
    return tuple(value)


def requirement_values(req: Requirement, design_metrics: Metrics, servo_metrics: Metrics, servo_of: dict, servos: dict,
                       steps: dict | None = None) -> list:
    """``[(joint or None, values (N,), limit)]`` of one requirement over N designs, SI.

    Args:
        design_metrics, servo_metrics: Finished metrics (:func:`headdesign.checks.metrics.finish_metrics`
            with the requirement's dwell) of the designs and of their servo set.
        servo_of: ``{joint: servo name}`` of the design.
        servos: ``{servo name: ServoModel}`` (for the ratings).
        steps: ``{joint: {metric: (N,)}}`` for the tuning requirements.
    """
    kind = req.kind
    metrics = servo_metrics if servo_metrics.has(kind.metric) else design_metrics
    if kind.per_joint:
        joints = [j for j in JOINTS if j in servo_of and (req.joints is None or j in req.joints)
                  and (req.servo is None or servo_of[j] == req.servo)]
    else:
        joints = [None]
    out = []
    for j in joints:
        values = steps[j][kind.metric] if kind.needs_tuning else metrics.value(kind.metric, j)
        limit = req.limit(servos[servo_of[j]] if kind.rating else None)
        out.append((j, np.asarray(values, float), float(limit)))
    return out


def passes(values: np.ndarray, limit: float, at_least: bool = False) -> np.ndarray:
    """Which values meet ``value <= limit`` (``value >= limit`` with ``at_least``), to a relative
    1e-12 of round-off."""
    if at_least:
        return np.asarray(values) >= limit * (1 - 1e-12)
    return np.asarray(values) <= limit * (1 + 1e-12)


def worst_index(values: np.ndarray, at_least: bool = False) -> int:
    """The worst of the values (a NaN is worst): the largest, or the smallest with ``at_least``."""
    values = np.asarray(values, dtype=float)
    if at_least:
        return int(np.argmin(np.where(np.isnan(values), -np.inf, values)))
    return int(np.argmax(np.where(np.isnan(values), np.inf, values)))
