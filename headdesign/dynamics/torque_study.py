"""Torque study files (``kind = "torque"``): one design or any URDF along a profile.

The model is a design file, a URDF or a URDF shipped in example-robot-data (paths relative to
the study file); a foreign URDF is reduced to the studied ``joints``, the others locked at
``lock_deg``. Angles in degrees in the file, SI inside.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from .._frozen import freeze_fields
from .._ranges import JOINT_ANGLE_DEG
from .._toml import Reader
from ..design import UrdfDesign, build_assembly, load_design
from ..errors import StudyError
from .load_properties import design_load_solids
from .model import build_head_model, example_robot_urdf, load_urdf
from .profile import ProfileSpec, read_profile_study
from .torque import check_within_limits, compute_torque_study


@dataclass(frozen=True)
class UrdfSource:
    """Where a torque study's model comes from: a design file, a URDF path, or a URDF shipped
    in example-robot-data (``example_robot_data`` path below its ``robots/`` folder)."""

    design: Path | None = None
    urdf: Path | None = None
    example_robot_data: str | None = None
    joints: tuple[str, ...] | None = None
    lock_rad: dict | None = None

    def __post_init__(self):
        freeze_fields(self)

    def load(self):
        """(RobotModel, Design or None)."""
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


def load_torque_study(path: Path, doc: dict) -> TorqueStudy:
    """A ``kind = "torque"`` study from its parsed file (``schema_version`` and ``kind`` checked)."""
    r = Reader(path, doc, "", StudyError)
    title, figure, profile = read_profile_study(path, r)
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
    lock = {k: math.radians(Reader(path, lock_t, "model.lock_deg.", StudyError).float(k, within=JOINT_ANGLE_DEG)) for k in lock_t}
    if "design" in mr.t and (joints or lock):
        what = ", ".join(joints or lock)
        raise StudyError(path, "model.joints" if joints else "model.lock_deg",
                         f"{what}: applies to a URDF; a design's model has its joints (tilt, left_pan, right_pan; a URDF design the "
                         f"roles it maps: hold them with profile.hold_deg)")
    for j in lock:
        if joints and j in joints:
            raise StudyError(path, f"model.lock_deg.{j}", "is one of model.joints: a studied joint cannot be locked")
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
                       tuple(rd.vector("angles_deg", None, default=(), within=JOINT_ANGLE_DEG)), figure)


def run_torque_study(study: TorqueStudy):
    """Run a ``kind = "torque"`` study; returns a :class:`~headdesign.dynamics.torque.TorqueResult`."""
    try:
        head, design = study.source.load()
    except StudyError as e:
        if e.field in ("joints", "lock", "example_robot_data"):  # the URDF has no such joint (or file): the study's field is wrong
            raise StudyError(study.path, "model." + {"joints": "joints", "lock": "lock_deg"}.get(e.field, e.field), e.reason) from None
        raise
    if study.readout_joint is not None and study.readout_joint not in head.joint_names:
        raise StudyError(study.path, "readout.joint", f"{study.readout_joint!r} is not a studied joint ({', '.join(head.joint_names)})")
    traj = study.profile.build(head.joint_names, head)
    check_within_limits(head, traj, study.path)
    solids_for = None  # a URDF design has no parts to cut: its load is split body by body
    if design is not None and not isinstance(design, UrdfDesign):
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
