"""URDF -> Pinocchio model with named joints and frames; foreign URDFs reduced to chosen joints.

The same :class:`RobotModel` wraps a head design's generated URDF and any foreign robot's
(Romeo, TIAGo from example-robot-data): a study sees only the joints it drives.
"""

from __future__ import annotations

import importlib.metadata
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from .._io import captured_stderr  # noqa: F401 (here since the URDF checks; the foundation's now)
from ..design import OPTICAL_FRAMES, UrdfDesign, build_urdf
# The physical checks of foreign URDFs live with the design stage, which reads URDF designs first.
from ..design.urdf_design import check_urdf_file  # noqa: F401 (re-exported: dynamics.check_urdf_file)
from ..errors import StudyError


@dataclass
class RobotModel:
    """A Pinocchio model of any robot (a head design or a foreign URDF), restricted to the
    joints a study drives.

    Attributes:
        model: Pinocchio model; joints not studied are locked (``buildReducedModel``).
        data: Its data.
        name: Robot name.
        joint_names: The studied joints, in configuration order.
        gravity_vector_m_s2: Gravity vector in the root frame, in m/s^2.
    """

    model: pin.Model
    data: pin.Data
    name: str
    joint_names: tuple[str, ...]

    @property
    def gravity_vector_m_s2(self) -> np.ndarray:
        return np.asarray(self.model.gravity.linear)

    def joint_id(self, name: str) -> int:
        if not self.model.existJointName(name):
            raise StudyError(None, "joints", f"no joint {name!r} in model {self.name!r}; it has {', '.join(self.joint_names)}")
        return self.model.getJointId(name)

    def v_index(self, name: str) -> int:
        return self.model.joints[self.joint_id(name)].idx_v

    def q_index(self, name: str) -> int:
        return self.model.joints[self.joint_id(name)].idx_q

    def neutral(self) -> np.ndarray:
        return pin.neutral(self.model)

    def joint_axis_world(self, name: str, q: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Point on, and unit direction of, a revolute joint's axis in the root frame at ``q``."""
        q = self.neutral() if q is None else q
        jid = self.joint_id(name)
        pin.forwardKinematics(self.model, self.data, q)
        pin.computeJointJacobians(self.model, self.data, q)
        J = np.asarray(pin.getJointJacobian(self.model, self.data, jid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)).reshape(6, -1)
        axis = J[3:, self.v_index(name)]
        return self.data.oMi[jid].translation.copy(), axis / np.linalg.norm(axis)

    def joint_axis_local(self, name: str) -> np.ndarray:
        """Unit axis of a revolute joint in its own joint frame."""
        jid = self.joint_id(name)
        pin.computeJointJacobians(self.model, self.data, self.neutral())
        J = np.asarray(pin.getJointJacobian(self.model, self.data, jid, pin.ReferenceFrame.LOCAL)).reshape(6, -1)
        return J[3:, self.v_index(name)].copy()

    @property
    def total_mass_kg(self) -> float:
        """Mass of every body, including those merged into the fixed root ("universe")."""
        return float(sum(self.model.inertias[i].mass for i in range(self.model.njoints)))

    def subtree_joint_ids(self, name: str) -> list[int]:
        """Indices of the joint ``name`` and of every joint beyond it (the bodies its load is
        made of), in model order: Pinocchio's ``model.subtrees``."""
        return sorted(self.model.subtrees[self.joint_id(name)])

    def trajectory_columns(self, traj) -> np.ndarray:
        """Column permutation from a trajectory's joints to the model's velocity order.

        Raises:
            StudyError: when the trajectory does not move exactly the model's free joints."""
        if set(traj.joint_names) != set(self.joint_names) or len(traj.joint_names) != self.model.nv:
            raise StudyError(None, "trajectory", f"trajectory joints {traj.joint_names} do not match the model's free joints {self.joint_names}")
        return np.array([traj.joint_names.index(self.model.names[i]) for i in range(1, self.model.njoints)])


def _finish(model: pin.Model, name: str, joints: list[str] | None, file=None, q_lock: dict[str, float] | None = None) -> RobotModel:
    all_joints = [model.names[i] for i in range(1, model.njoints)]
    if joints is None:
        joints = all_joints
    for j in joints:
        if not model.existJointName(j):
            raise StudyError(file, "joints", f"no joint {j!r} in {name!r}; it has {', '.join(all_joints)}")
        jm = model.joints[model.getJointId(j)]
        if jm.nq != 1 or jm.nv != 1:
            raise StudyError(file, "joints", f"joint {j!r} is not a one-degree-of-freedom joint ({jm.shortname()})")
    lock = [model.getJointId(j) for j in all_joints if j not in joints]
    q0 = pin.neutral(model)
    for jn, val in (q_lock or {}).items():
        if not model.existJointName(jn):
            raise StudyError(file, "lock", f"no joint {jn!r} in {name!r}")
        if jn in joints:
            raise StudyError(file, "lock", f"joint {jn!r} is studied, not locked")
        q0[model.joints[model.getJointId(jn)].idx_q] = val
    if lock:
        model = pin.buildReducedModel(model, lock, q0)
    order = sorted(joints, key=lambda j: model.joints[model.getJointId(j)].idx_q)
    return RobotModel(model=model, data=model.createData(), name=name, joint_names=tuple(order))


def build_model_from_xml(xml: str, joints: list[str] | None = None) -> RobotModel:
    """Pinocchio model of a URDF given as an XML string (no file I/O)."""
    model = pin.buildModelFromXML(xml)
    return _finish(model, model.name, joints)


def build_head_model(design) -> RobotModel:
    """The Pinocchio model of a head design, through its generated URDF; of a
    :class:`~headdesign.design.UrdfDesign`, through its URDF: every joint it does not map locked
    at neutral, the mapped ones named by their roles, the frames ``left_camera_optical`` and
    ``right_camera_optical`` at its cameras (:func:`apply_roles`)."""
    if isinstance(design, UrdfDesign):
        with captured_stderr():
            model = pin.buildModelFromXML(design.urdf_xml)
        head = _finish(model, design.name, list(design.joint_map.values()), file=design.urdf_file)
        roles = apply_roles(head.model, design)
        return RobotModel(model=head.model, data=head.model.createData(), name=design.name, joint_names=roles)
    return build_model_from_xml(build_urdf(design))


def apply_roles(model: pin.Model, design) -> tuple[str, ...]:
    """Name the joints of a :class:`~headdesign.design.UrdfDesign` by their roles in ``model``
    (the joints and their frames) and add the fixed frames ``left_camera_optical`` /
    ``right_camera_optical`` at its camera frames, so that every stage's code that indexes
    ``tilt``, ``left_pan``, ``right_pan`` and the optical frames runs unchanged. Returns the
    roles in configuration order (the model's free joints must be the mapped ones)."""
    ids = {role: model.getJointId(j) for role, j in design.joint_map.items()}  # all found before any is renamed
    frames = {role: next(i for i, f in enumerate(model.frames) if f.type == pin.FrameType.JOINT and f.name == design.joint_map[role])
              for role in ids}
    for role, jid in ids.items():
        model.names[jid] = role
        f = model.frames[frames[role]]
        f.name = role
        model.frames[frames[role]] = f
    for side, link in design.cameras.items():
        if link == OPTICAL_FRAMES[side]:
            continue
        fid = model.getFrameId(link, pin.FrameType.BODY)
        parent = model.frames[fid]
        model.addFrame(pin.Frame(OPTICAL_FRAMES[side], parent.parentJoint, fid, parent.placement, pin.FrameType.OP_FRAME))
    model.name = design.name
    return tuple(sorted(ids, key=lambda r: model.joints[ids[r]].idx_q))


def load_urdf(path: str | Path, joints: list[str] | None = None, q_lock: dict[str, float] | None = None) -> RobotModel:
    """Load any URDF file and keep only ``joints`` free; the others are locked at their neutral
    value (or at ``q_lock[name]``, in rad). Meshes are not loaded: dynamics need none.

    The file is held to the physical checks of our own designs first (:func:`check_urdf_file`).
    """
    path = Path(path)
    check_urdf_file(path)
    with captured_stderr() as said:
        try:
            model = pin.buildModelFromUrdf(str(path))
        except Exception as e:  # Pinocchio raises ValueError/RuntimeError for malformed URDFs
            detail = " ".join((said() or str(e)).split())
            raise StudyError(path, "", f"Pinocchio cannot read it: {detail}") from None
    return _finish(model, model.name or path.stem, joints, file=path, q_lock=q_lock)


def example_robot_urdf(relative: str) -> Path:
    """Path of a URDF shipped in the installed ``example-robot-data`` distribution.

    The 6.x wheels install the robots under their data prefix
    (``cmeel.prefix/share/example-robot-data/robots``) with no Python loader, so the file is
    located through the distribution's file list.

    Args:
        relative: Path below ``robots/``, e.g. ``romeo_description/urdf/romeo_small.urdf``.
    """
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        raise StudyError(None, "example_robot_data", "example-robot-data is not installed: pip install example-robot-data") from None
    wanted = "robots/" + relative.lstrip("/")
    for f in dist.files or []:
        if str(f).replace("\\", "/").endswith(wanted):
            return Path(dist.locate_file(f))
    raise StudyError(None, "example_robot_data", f"example-robot-data has no {wanted}")
