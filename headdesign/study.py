"""Study files (TOML): what to compute, on which design or URDF, along which motion.

Kinds:
- ``fig12``: the paper's Fig. 12 comparison with the fit of unknown mass properties
  (:mod:`headdesign.fig12`).
- ``torque``: a torque study of one design or any URDF along a profile.

Angles are in degrees in the files (``*_deg``) and converted here; everything else SI.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from ._toml import Reader, read_toml
from .errors import StudyError
from .trajectory import Trajectory, build_ramp_cruise, build_s_curve, build_saccade, build_spline, build_trapezoid, load_csv

STUDY_KINDS = ("fig12", "torque", "pid", "identify", "envelope", "sweep")
PROFILE_KINDS = ("ramp_cruise", "trapezoid", "s_curve", "saccade", "csv", "waypoints")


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

    def build(self, joints) -> Trajectory:
        p, j, hold = self.params, self.joint, self.hold_rad
        try:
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
            import numpy as np

            for jn in p["q_rad"]:
                if jn not in joints:
                    raise StudyError(self.file, f"profile.q_deg.{jn}", f"not a joint of the model ({', '.join(joints)})")
            q = np.zeros((len(p["t_s"]), len(joints)))
            for i, jn in enumerate(joints):
                q[:, i] = p["q_rad"].get(jn, hold.get(jn, 0.0))
            return build_spline(p["t_s"], q, joints, "waypoints", self.file)
        except StudyError as e:
            if e.file == "<memory>":
                raise StudyError(self.file, e.field, e.reason) from None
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
    joint = r.str("joint", default=None)
    if kind in ("ramp_cruise", "trapezoid", "s_curve") and joint is None:
        raise StudyError(file, f"{prefix}joint", "missing: name the joint the profile drives")
    return ProfileSpec(kind, joint, params, hold, str(file) if file else None)


@dataclass(frozen=True)
class UrdfSource:
    """Where a torque study's model comes from: a design file, a URDF path, or a URDF shipped
    in example-robot-data (``example_robot_data`` path below its ``robots/`` folder)."""

    design: Path | None = None
    urdf: Path | None = None
    example_robot_data: str | None = None
    joints: tuple[str, ...] | None = None
    lock_rad: dict | None = None

    def load(self):
        """(HeadModel, Design or None)."""
        from .design import load_design
        from .model import build_head_model, example_robot_urdf, load_urdf

        if self.design is not None:
            d = load_design(self.design)
            return build_head_model(d), d
        # (joints and lock_rad apply to URDF sources; the loader refuses them with a design)
        path = self.urdf if self.urdf is not None else example_robot_urdf(self.example_robot_data)
        return load_urdf(path, list(self.joints) if self.joints else None, self.lock_rad), None


@dataclass(frozen=True)
class TorqueStudy:
    """A ``kind = "torque"`` study."""

    path: Path
    title: str
    source: UrdfSource
    profile: ProfileSpec
    readout_joint: str | None
    readout_deg: tuple[float, ...]
    figure: str


@dataclass(frozen=True)
class Fig12Study:
    """A ``kind = "fig12"`` study: designs, the paper's run and numbers, the fit."""

    path: Path
    title: str
    designs: tuple[Path, ...]
    joint: str
    readout_deg: tuple[float, ...]
    profile: ProfileSpec
    paper_unit_scale: float
    paper_unit: str
    paper: dict[str, dict[str, float]]
    fit_parameters: tuple[dict, ...]
    tolerance: float
    figure: str


def load_study(path: str | Path):
    """Load a study file; returns a :class:`Fig12Study` or :class:`TorqueStudy`."""
    path = Path(path)
    doc = read_toml(path, StudyError)
    r = Reader(path, doc, "", StudyError)
    version = r.int("schema_version")
    if version != 1:
        raise StudyError(path, "schema_version", f"unsupported version {version}; this headdesign reads 1")
    kind = r.str("kind")
    if kind not in STUDY_KINDS:
        raise StudyError(path, "kind", f"unknown study kind {kind!r}; expected one of {', '.join(STUDY_KINDS)}")
    if kind == "pid":
        from .servo.pid_study import load_pid_study

        return load_pid_study(path, doc)
    if kind == "identify":
        from .servo.identify import load_identify_study

        return load_identify_study(path, doc)
    if kind == "envelope":
        from .envelope import load_envelope

        return load_envelope(path)
    if kind == "sweep":
        from .sweep import load_sweep

        return load_sweep(path)
    title = r.str("title", default=path.stem)
    figure = r.str("figure", default=f"{path.stem}.png")
    profile = read_profile(path, r.table("profile"))
    if kind == "torque":
        r.allow({"schema_version", "kind", "title", "figure", "profile", "model", "readout"})
        mr = Reader(path, r.table("model"), "model.", StudyError)
        mr.allow({"design", "urdf", "example_robot_data", "joints", "lock_deg"})
        given = [k for k in ("design", "urdf", "example_robot_data") if k in mr.t]
        if len(given) != 1:
            raise StudyError(path, "model", "give exactly one of design, urdf or example_robot_data")
        joints = None
        if "joints" in mr.t:
            js = mr.t["joints"]
            if not isinstance(js, list) or not js or not all(isinstance(x, str) for x in js):
                raise StudyError(path, "model.joints", "must be a non-empty list of joint names")
            joints = tuple(js)
        lock_t = mr.table("lock_deg", default={})
        lock = {k: math.radians(Reader(path, lock_t, "model.lock_deg.", StudyError).float(k)) for k in lock_t}
        if "design" in mr.t and (joints or lock):
            raise StudyError(path, "model.joints" if joints else "model.lock_deg", "applies to a URDF; a design's model always has tilt, left_pan, right_pan")
        src = UrdfSource(
            design=(path.parent / mr.str("design")) if "design" in mr.t else None,
            urdf=(path.parent / mr.str("urdf")) if "urdf" in mr.t else None,
            example_robot_data=mr.str("example_robot_data") if "example_robot_data" in mr.t else None,
            joints=joints,
            lock_rad=lock,
        )
        rd = Reader(path, r.table("readout", default={}), "readout.", StudyError)
        rd.allow({"joint", "angles_deg"})
        return TorqueStudy(path, title, src, profile, rd.str("joint", default=None),
                           tuple(rd.vector("angles_deg", None, default=())), figure)

    r.allow({"schema_version", "kind", "title", "figure", "profile", "designs", "joint", "readout_deg", "paper", "fit"})
    designs = doc.get("designs")
    if not isinstance(designs, list) or len(designs) < 2 or not all(isinstance(d, str) for d in designs):
        raise StudyError(path, "designs", "must list at least two design files")
    readout = tuple(r.vector("readout_deg", None))
    pr = Reader(path, r.table("paper"), "paper.", StudyError)
    readout_keys = {f"{a:g}" for a in readout}
    unit = pr.str("unit")
    scales = {"N·m": 1.0, "N*m": 1.0, "N·mm": 1e-3, "N*mm": 1e-3}
    if unit not in scales:
        raise StudyError(path, "paper.unit", f"unknown unit {unit!r}; expected N·m or N·mm")
    paper = {}
    for k, v in pr.t.items():
        if k == "unit":
            continue
        if not isinstance(v, dict):
            raise StudyError(path, f"paper.{k}", "must be a table of angle_deg = torque")
        vr = Reader(path, v, f"paper.{k}.", StudyError)
        paper[k] = {}
        for a in v:
            try:
                key = f"{float(a):g}"
            except ValueError:
                raise StudyError(path, f"paper.{k}.{a}", "keys are angles in degrees, e.g. \"90\"") from None
            if key not in readout_keys:
                raise StudyError(path, f"paper.{k}.{a}", f"angle not in readout_deg {list(readout)}")
            paper[k][key] = vr.float(a) * scales[unit]
    fr = Reader(path, r.table("fit"), "fit.", StudyError)
    fr.allow({"tolerance", "parameters"})
    params = []
    raw = fr.t.get("parameters")
    if not isinstance(raw, list) or not raw:
        raise StudyError(path, "fit.parameters", "must be a non-empty list of {path, start, lower, upper[, design]}")
    for i, p in enumerate(raw):
        if not isinstance(p, dict):
            raise StudyError(path, f"fit.parameters[{i}]", "must be a table")
        pr_ = Reader(path, p, f"fit.parameters[{i}].", StudyError)
        pr_.allow({"path", "start", "lower", "upper", "design", "label"})
        lo, hi, st = pr_.float("lower"), pr_.float("upper"), pr_.float("start")
        if not lo < hi:
            raise StudyError(path, f"fit.parameters[{i}].lower", f"lower {lo} must be below upper {hi}")
        if not lo <= st <= hi:
            raise StudyError(path, f"fit.parameters[{i}].start", f"{st} is outside [{lo}, {hi}]")
        params.append(dict(path=pr_.str("path"), start=st, lower=lo, upper=hi,
                           design=pr_.str("design", default=None),
                           label=pr_.str("label", default=p["path"])))
    return Fig12Study(path, title, tuple(path.parent / d for d in designs), r.str("joint"), readout, profile,
                      scales[unit], unit, paper, tuple(params), fr.float("tolerance", 0.02), figure)


def run_torque_study(study: TorqueStudy):
    """Run a ``kind = "torque"`` study; returns a :class:`~headdesign.torque.TorqueResult`."""
    from .assembly import build_assembly
    from .torque import check_within_limits, compute_torque_study, design_load_solids

    head, design = study.source.load()
    if study.readout_joint is not None and study.readout_joint not in head.joint_names:
        raise StudyError(study.path, "readout.joint", f"{study.readout_joint!r} is not a studied joint ({', '.join(head.joint_names)})")
    traj = study.profile.build(head.joint_names)
    check_within_limits(head, traj, study.path)
    solids_for = None
    if design is not None:
        asm = build_assembly(design)
        solids_for = lambda j, q: design_load_solids(head, asm, j, q)  # noqa: E731
    load_joints = (study.readout_joint,) if study.readout_joint else ()
    try:
        res = compute_torque_study(head, traj, study.readout_joint, study.readout_deg, load_joints=load_joints, solids_for=solids_for)
    except StudyError as e:
        if e.file == "<memory>":
            raise StudyError(study.path, e.field, e.reason) from None
        raise
    res.title = study.title
    src = study.source
    res.source = (f"design {src.design.name}" if src.design else f"URDF {src.urdf}" if src.urdf
                  else f"example-robot-data robots/{src.example_robot_data}")
    return res


def run_study(study, progress=None):
    """Run any loaded study; returns its Result."""
    from .servo.identify import IdentifyStudy, run_identify_study
    from .servo.pid_study import PidStudy, run_pid_study

    if isinstance(study, IdentifyStudy):
        return run_identify_study(study)
    if isinstance(study, Fig12Study):
        from .fig12 import run_fig12

        return run_fig12(study)
    if isinstance(study, PidStudy):
        return run_pid_study(study, progress)
    from .envelope import EnvelopeStudy, run_envelope
    from .sweep import SweepStudy, run_sweep

    if isinstance(study, EnvelopeStudy):
        return run_envelope(study)
    if isinstance(study, SweepStudy):
        return run_sweep(study)
    return run_torque_study(study)
