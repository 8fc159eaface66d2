"""URDF -> Pinocchio model with named joints and frames; foreign URDFs reduced to chosen joints.

The same :class:`RobotModel` wraps a head design's generated URDF and any foreign robot's
(Romeo, TIAGo from example-robot-data): a study sees only the joints it drives.
"""

from __future__ import annotations

import importlib.metadata
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from .._io import captured_stderr  # noqa: F401 (here since the URDF checks; the foundation's now)
from .._ranges import Range
from ..design import build_urdf, check_inertia_tensor
from ..errors import InertiaError, StudyError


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
    """The Pinocchio model of a head design, through its generated URDF."""
    return build_model_from_xml(build_urdf(design))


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


URDF_LINK_MASS_KG = Range(0.0, 1000.0, "kg", lo_open=True)
"""A foreign URDF's link: a humanoid's torso is 20-30 kg, an industrial arm's base a few hundred."""
URDF_INERTIA_KGM2 = Range(-1e4, 1e4, "kg·m^2")
"""An element of a foreign link's inertia: 1000 kg at 3 m."""


def check_urdf_file(path: str | Path) -> None:
    """Raise :class:`StudyError` unless a URDF file parses (yourdfpy) and is physical: every
    link's inertial has a finite mass > 0 (or is a massless frame: mass and inertia all 0) and a finite, positive-definite inertia tensor whose
    principal moments satisfy the triangle inequality (the checks of our own designs), and every
    moving joint a finite unit axis. Fields are ``links.<name>.inertial.*`` and
    ``joints.<name>.axis``."""
    import yourdfpy

    path = Path(path)
    if not path.is_file():
        raise StudyError(path, "", "file not found" if not path.exists() else "not a file")
    with captured_stderr() as said:
        try:
            urdf = yourdfpy.URDF.load(str(path), build_scene_graph=False, load_meshes=False, load_collision_meshes=False)
        except Exception as e:  # lxml's XMLSyntaxError, yourdfpy's own errors, ...
            raise StudyError(path, "", f"not a URDF: {' '.join(str(e).split()) or type(e).__name__}") from None
    robot = urdf.robot
    if robot is None or not robot.links:
        raise StudyError(path, "", f"not a URDF: no <robot> with links ({' '.join(said().split())[:200]})")
    for link in robot.links:
        inertial = link.inertial
        if inertial is None:
            continue
        where = f"links.{link.name}.inertial"
        m = inertial.mass
        I = np.asarray(inertial.inertia, dtype=float)
        if m == 0 and not np.any(I):
            continue  # a massless frame (URDF convention: a link that only carries a frame)
        if m is None or not math.isfinite(m) or m <= 0:
            raise StudyError(path, f"{where}.mass", f"must be a finite mass > 0 kg (or 0 with a zero inertia, a frame), got {m}")
        if m > URDF_LINK_MASS_KG.hi:
            raise StudyError(path, f"{where}.mass", URDF_LINK_MASS_KG.reason(m))
        for (a, b), name in zip(((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)), ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")):
            if not math.isfinite(I[a, b]):
                raise StudyError(path, f"{where}.inertia.{name}", f"must be finite, got {I[a, b]}")
            if I[a, b] not in URDF_INERTIA_KGM2:
                raise StudyError(path, f"{where}.inertia.{name}", URDF_INERTIA_KGM2.reason(I[a, b]))
        try:
            check_inertia_tensor(I, f"{where}.inertia", path, rtol=1e-6)
        except InertiaError as e:
            raise StudyError(path, e.field, e.reason) from None
    for joint in robot.joints:
        if joint.type not in ("revolute", "continuous", "prismatic"):
            continue
        ax = np.asarray(joint.axis if joint.axis is not None else (1.0, 0.0, 0.0), dtype=float)
        n = float(np.linalg.norm(ax)) if np.all(np.isfinite(ax)) else math.nan
        if not abs(n - 1.0) <= 1e-6:
            raise StudyError(path, f"joints.{joint.name}.axis", f"must be a finite unit vector, got {ax.tolist()} (norm {n:.6g})")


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
