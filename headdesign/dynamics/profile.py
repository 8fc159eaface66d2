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
    hold = {k: math.radians(Reader(file, hold_t, f"{prefix}hold_deg.", StudyError).float(k)) for k in hold_t}
    rad = math.radians
    if kind == "ramp_cruise":
        r.allow(common | {"speed_deg_s", "accel_time_s", "start_deg", "end_deg", "overrun_s"})
        params = dict(speed_rad_s=rad(r.float("speed_deg_s")), accel_time_s=r.float("accel_time_s"),
                      start_rad=rad(r.float("start_deg", 0.0)), end_rad=rad(r.float("end_deg")), overrun_s=r.float("overrun_s", 0.0))
    elif kind in ("trapezoid", "s_curve"):
        extra = {"jerk_deg_s3"} if kind == "s_curve" else set()
        r.allow(common | {"speed_deg_s", "accel_deg_s2", "start_deg", "end_deg"} | extra)
        params = dict(speed_rad_s=rad(r.float("speed_deg_s")), accel_rad_s2=rad(r.float("accel_deg_s2")),
                      start_rad=rad(r.float("start_deg", 0.0)), end_rad=rad(r.float("end_deg")))
        if kind == "s_curve":
            params["jerk_rad_s3"] = rad(r.float("jerk_deg_s3"))
    elif kind == "saccade":
        r.allow(common | {"speed_deg_s", "accel_deg_s2", "jerk_deg_s3", "start_deg", "end_deg"})
        params = dict(speed_rad_s=rad(r.float("speed_deg_s")), accel_rad_s2=rad(r.float("accel_deg_s2")))
        if "jerk_deg_s3" in r.t:
            params["jerk_rad_s3"] = rad(r.float("jerk_deg_s3"))
        st, en = r.table("start_deg"), r.table("end_deg")
        if set(st) != set(en):
            raise StudyError(file, f"{prefix}end_deg", f"must name the same joints as start_deg ({', '.join(sorted(st))})")
        sr = Reader(file, st, f"{prefix}start_deg.", StudyError)
        er = Reader(file, en, f"{prefix}end_deg.", StudyError)
        params["moves"] = {j: (rad(sr.float(j)), rad(er.float(j))) for j in st}
    elif kind == "optimal_gaze":
        r.allow(common | {"from_m", "to_m", "duration_s"})
        params = dict(from_m=list(r.vector("from_m", 3)), to_m=list(r.vector("to_m", 3)))
        if "duration_s" in r.t:
            params["duration_s"] = r.float("duration_s")
        if np.linalg.norm(np.subtract(params["from_m"], params["to_m"])) < 1e-6:
            raise StudyError(file, f"{prefix}to_m", "the same point as from_m: no gaze shift")
    elif kind == "csv":
        r.allow(common | {"path"})
        params = dict(path=(Path(file).parent / r.str("path")) if file else Path(r.str("path")))
    else:
        r.allow(common | {"t_s", "q_deg"})
        t = r.vector("t_s", None)
        qt = r.table("q_deg")
        q = {}
        for jn in qt:
            vals = Reader(file, qt, f"{prefix}q_deg.", StudyError).vector(jn, len(t))
            q[jn] = [rad(v) for v in vals]
        params = dict(t_s=list(t), q_rad=q)
    for key in ("speed_deg_s", "accel_time_s", "accel_deg_s2", "jerk_deg_s3", "duration_s"):
        if key in r.t and not r.float(key) > 0:
            raise StudyError(file, f"{prefix}{key}", f"must be > 0, got {r.float(key):g}")
    if "overrun_s" in r.t and r.float("overrun_s") < 0:
        raise StudyError(file, f"{prefix}overrun_s", f"must be >= 0, got {r.float('overrun_s'):g}")
    if kind in ("trapezoid", "s_curve") and r.float("end_deg") == r.float("start_deg", 0.0):
        raise StudyError(file, f"{prefix}end_deg", "equals start_deg: the move would not move")
    joint = r.str("joint", default=None)
    if kind in ("ramp_cruise", "trapezoid", "s_curve") and joint is None:
        raise StudyError(file, f"{prefix}joint", "missing: name the joint the profile drives")
    return ProfileSpec(kind, joint, params, hold, str(file) if file else None, prefix)


def read_profile_study(path: Path, r: Reader) -> tuple[str, str, ProfileSpec]:
    """The fields a study file driven by one profile has (``torque``, ``fig12``): ``title``
    (default: the file's stem), ``figure`` (default: ``<stem>.png``) and its ``[profile]``."""
    title = r.str("title", default=path.stem)
    figure = r.str("figure", default=f"{path.stem}.png")
    return title, figure, read_profile(path, r.table("profile"))
