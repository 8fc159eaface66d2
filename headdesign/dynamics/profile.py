"""Motion profiles as study files describe them: a ``[profile]`` table -> :class:`ProfileSpec`
-> :class:`~headdesign.dynamics.trajectory.Trajectory` on a model's joints.

Kinds: :data:`PROFILE_KINDS` (see the README's study-file table). Angles are in degrees in the
files (``*_deg``) and converted here; everything else SI. Paths (``csv``) are relative to the
study file.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import _ranges as R
from .._frozen import freeze_fields
from .._toml import Reader
from ..errors import StudyError
from .trajectory import Trajectory, build_ramp_cruise, build_s_curve, build_saccade, build_spline, build_trapezoid, load_csv

PROFILE_KINDS = ("ramp_cruise", "trapezoid", "s_curve", "saccade", "csv", "waypoints", "optimal_gaze")


@dataclass(frozen=True)
class ProfileSpec:
    """A motion profile as read from a study file (angles already in rad).

    Build it for a model's joints with :meth:`build`.
    """

    kind: str
    joint: str | None
    params: dict
    hold_rad: dict
    file: str | None = None
    prefix: str = "profile."
    """Where the table sits in its file (``profile.``, ``motions.<name>.``): errors name it."""

    def __post_init__(self):
        freeze_fields(self)

    def build(self, joints, head=None) -> Trajectory:
        """The trajectory on ``joints``; an ``optimal_gaze`` profile also needs the model
        ``head`` (its cameras' baseline and its joints' signs)."""
        p, j, hold = self.params, self.joint, self.hold_rad
        try:
            if self.kind == "optimal_gaze":
                from .gaze_shift import build_optimal_gaze

                if head is None:
                    raise StudyError(None, "profile.kind", "an optimal_gaze profile is built on a head model")
                return build_optimal_gaze(p["from_m"], p["to_m"], head, p.get("duration_s"), hold)
            if self.kind == "ramp_cruise":
                return build_ramp_cruise(j, p["speed_rad_s"], p["accel_time_s"], p["end_rad"], p["start_rad"], joints, hold, p["overrun_s"])
            if self.kind == "trapezoid":
                return build_trapezoid(j, p["start_rad"], p["end_rad"], p["speed_rad_s"], p["accel_rad_s2"], joints, hold)
            if self.kind == "s_curve":
                return build_s_curve(j, p["start_rad"], p["end_rad"], p["speed_rad_s"], p["accel_rad_s2"], p["jerk_rad_s3"], joints, hold)
            if self.kind == "saccade":
                return build_saccade(p["moves"], p["speed_rad_s"], p["accel_rad_s2"], p.get("jerk_rad_s3"), joints, hold,
                                     name=p.get("name", "saccade"))
            if self.kind == "csv":
                return load_csv(p["path"], joints, hold)
            # waypoints: t_s and q_deg per joint
            for jn in p["q_rad"]:
                if jn not in joints:
                    raise StudyError(self.file, f"profile.q_deg.{jn}", f"not a joint of the model ({', '.join(joints)})")
            q = np.zeros((len(p["t_s"]), len(joints)))
            for i, jn in enumerate(joints):
                q[:, i] = p["q_rad"].get(jn, hold.get(jn, 0.0))
            return build_spline(p["t_s"], q, joints, "waypoints", self.file)
        except StudyError as e:
            if e.file == "<memory>":
                field = self.prefix + e.field.removeprefix("profile.") if e.field.startswith("profile.") else e.field
                raise StudyError(self.file, field, e.reason) from None
            raise


def read_profile(file, table: dict, prefix: str = "profile.") -> ProfileSpec:
    """Parse a ``[profile]`` table."""
    r = Reader(file, table, prefix, StudyError)
    kind = r.str("kind")
    if kind not in PROFILE_KINDS:
        raise StudyError(file, f"{prefix}kind", f"unknown profile {kind!r}; expected one of {', '.join(PROFILE_KINDS)}")
    common = {"kind", "joint", "hold_deg"}
    hold_t = r.table("hold_deg", default={})
    hold = {k: math.radians(Reader(file, hold_t, f"{prefix}hold_deg.", StudyError).float(k, within=R.JOINT_ANGLE_DEG)) for k in hold_t}
    rad = math.radians
    # Every number in its physical range (headdesign._ranges), sign checks included.
    RNG = {"speed_deg_s": R.SPEED_DEG_S, "accel_deg_s2": R.ACCEL_DEG_S2, "jerk_deg_s3": R.JERK_DEG_S3,
           "accel_time_s": R.MOTION_DURATION_S, "overrun_s": R.MOTION_TIME_S, "start_deg": R.JOINT_ANGLE_DEG,
           "end_deg": R.JOINT_ANGLE_DEG, "duration_s": R.GAZE_SHIFT_S}

    def num(key, default=Reader._REQUIRED):
        return r.float(key, default, within=RNG[key])

    if kind == "ramp_cruise":
        r.allow(common | {"speed_deg_s", "accel_time_s", "start_deg", "end_deg", "overrun_s"})
        params = dict(speed_rad_s=rad(num("speed_deg_s")), accel_time_s=num("accel_time_s"),
                      start_rad=rad(num("start_deg", 0.0)), end_rad=rad(num("end_deg")), overrun_s=num("overrun_s", 0.0))
        duration = params["accel_time_s"] + abs(params["end_rad"] - params["start_rad"]) / params["speed_rad_s"] + params["overrun_s"]
    elif kind in ("trapezoid", "s_curve"):
        extra = {"jerk_deg_s3"} if kind == "s_curve" else set()
        r.allow(common | {"speed_deg_s", "accel_deg_s2", "start_deg", "end_deg"} | extra)
        params = dict(speed_rad_s=rad(num("speed_deg_s")), accel_rad_s2=rad(num("accel_deg_s2")),
                      start_rad=rad(num("start_deg", 0.0)), end_rad=rad(num("end_deg")))
        if kind == "s_curve":
            params["jerk_rad_s3"] = rad(num("jerk_deg_s3"))
        duration = _rest_to_rest_s(abs(params["end_rad"] - params["start_rad"]), params)
    elif kind == "saccade":
        r.allow(common | {"speed_deg_s", "accel_deg_s2", "jerk_deg_s3", "start_deg", "end_deg"})
        params = dict(speed_rad_s=rad(num("speed_deg_s")), accel_rad_s2=rad(num("accel_deg_s2")))
        if "jerk_deg_s3" in r.t:
            params["jerk_rad_s3"] = rad(num("jerk_deg_s3"))
        st, en = r.table("start_deg"), r.table("end_deg")
        if set(st) != set(en):
            raise StudyError(file, f"{prefix}end_deg", f"must name the same joints as start_deg ({', '.join(sorted(st))})")
        sr = Reader(file, st, f"{prefix}start_deg.", StudyError)
        er = Reader(file, en, f"{prefix}end_deg.", StudyError)
        params["moves"] = {j: (rad(sr.float(j, within=R.JOINT_ANGLE_DEG)), rad(er.float(j, within=R.JOINT_ANGLE_DEG))) for j in st}
        duration = _rest_to_rest_s(max((abs(b - a) for a, b in params["moves"].values()), default=0.0), params)
    elif kind == "optimal_gaze":
        r.allow(common | {"from_m", "to_m", "duration_s"})
        params = dict(from_m=list(r.vector("from_m", 3, within=R.FIXATION_M)), to_m=list(r.vector("to_m", 3, within=R.FIXATION_M)))
        if "duration_s" in r.t:
            params["duration_s"] = num("duration_s")
        duration = 0.0
        if np.linalg.norm(np.subtract(params["from_m"], params["to_m"])) < 1e-6:
            raise StudyError(file, f"{prefix}to_m", "the same point as from_m: no gaze shift")
    elif kind == "csv":
        r.allow(common | {"path"})
        params = dict(path=(Path(file).parent / r.str("path")) if file else Path(r.str("path")))
        duration = 0.0  # the CSV's t_s is checked where it is read (MOTION_TIME_S)
    else:
        r.allow(common | {"t_s", "q_deg"})
        t = r.vector("t_s", None, within=R.MOTION_TIME_S)
        qt = r.table("q_deg")
        q = {}
        for jn in qt:
            vals = Reader(file, qt, f"{prefix}q_deg.", StudyError).vector(jn, len(t), within=R.JOINT_ANGLE_DEG)
            q[jn] = [rad(v) for v in vals]
        params = dict(t_s=list(t), q_rad=q)
        duration = 0.0  # within MOTION_TIME_S by its times
    if duration > R.MOTION_TIME_S.hi:
        if kind in ("trapezoid", "s_curve", "saccade"):  # the field whose part of the move is the longest
            span = (abs(params["end_rad"] - params["start_rad"]) if kind != "saccade"
                    else max((abs(b - a) for a, b in params["moves"].values()), default=0.0))
            terms = _rest_to_rest_terms(span, params)
            key = max(terms, key=terms.get)
        else:  # ramp_cruise
            terms = {"accel_time_s": params["accel_time_s"], "overrun_s": params["overrun_s"],
                     "speed_deg_s": abs(params["end_rad"] - params["start_rad"]) / params["speed_rad_s"]}
            key = max(terms, key=terms.get)
        raise StudyError(file, f"{prefix}{key}", f"the motion would last {duration:.4g} s, more than the {R.MOTION_TIME_S.hi:g} s "
                                                  "a study's motion may (a longer duty cycle repeats)")
    if kind in ("trapezoid", "s_curve") and r.float("end_deg") == r.float("start_deg", 0.0):
        raise StudyError(file, f"{prefix}end_deg", "equals start_deg: the move would not move")
    joint = r.str("joint", default=None)
    if kind in ("ramp_cruise", "trapezoid", "s_curve") and joint is None:
        raise StudyError(file, f"{prefix}joint", "missing: name the joint the profile drives")
    return ProfileSpec(kind, joint, params, hold, str(file) if file else None, prefix)


def _rest_to_rest_s(span_rad: float, p: dict) -> float:
    """An upper bound of a rest-to-rest move's duration (cruise, ramps, jerk phases)."""
    return sum(_rest_to_rest_terms(span_rad, p).values())


def _rest_to_rest_terms(span_rad: float, p: dict) -> dict[str, float]:
    """The parts of a rest-to-rest move's duration bound, by the field that sets each: the
    cruise (``speed_deg_s``), the ramps (``accel_deg_s2``; a move too short to reach the speed
    ramps up and down in 2·sqrt(span/a)) and the jerk phases (``jerk_deg_s3``)."""
    v, a = p["speed_rad_s"], p["accel_rad_s2"]
    if v * v / a <= span_rad:
        terms = {"speed_deg_s": span_rad / v - v / a, "accel_deg_s2": 2 * v / a}
    else:
        terms = {"speed_deg_s": 0.0, "accel_deg_s2": 2 * math.sqrt(span_rad / a)}
    if "jerk_rad_s3" in p:
        terms["jerk_deg_s3"] = a / p["jerk_rad_s3"]
    return terms


def read_profile_study(path: Path, r: Reader) -> tuple[str, str, ProfileSpec]:
    """The fields a study file driven by one profile has (``torque``, ``fig12``): ``title``
    (default: the file's stem), ``figure`` (default: ``<stem>.png``) and its ``[profile]``."""
    title = r.str("title", default=path.stem)
    figure = r.str("figure", default=f"{path.stem}.png")
    return title, figure, read_profile(path, r.table("profile"))
