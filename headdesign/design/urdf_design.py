"""A head given as a URDF: any robot's URDF (a CAD exporter's ROS package, a humanoid's neck) with a
map from its names to this package's roles, so that every stage runs on it as on our own designs.

A :class:`UrdfDesign` names the URDF file, the folders ``package://`` resolves in, an optional SRDF,
which URDF joint plays each role (``tilt``; ``left_pan`` and ``right_pan``, or ``left_pan`` alone
for a pan-tilt unit), which URDF link is each camera's optical frame (OpenCV: z forward, x right,
y down; optional: no gaze without them), a servo model file and a drive direction per role, and
the calibration rings' distance. Its joint limits are the URDF's. Every other joint of the URDF
is locked at its neutral angle by the stages that build a model of it
(:func:`headdesign.dynamics.build_head_model`); they name the mapped joints by their roles and
add the fixed frames ``left_camera_optical`` / ``right_camera_optical`` at the mapped cameras.

What a URDF has is what a fit, a sweep or the tolerances can vary (:meth:`UrdfDesign.get`,
:meth:`UrdfDesign.with_values`, dotted paths): a link's mass (``links.<link>.mass_kg``, the
shape kept: its inertia tensor scales with it), its centre of mass in the link frame
(``links.<link>.com_m[i]``, its inertia about the CoM kept) and a mapped joint's origin in its
parent link (``joints.<role>.origin_m[i]``). A variation edits the URDF's numbers in memory; the
file is never written.

Also here, because the design stage reads foreign URDFs first: :func:`check_urdf_file`, the
physical checks of our own designs held against any URDF (the dynamics stage re-exports it).
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from .._frozen import freeze_fields
from .._io import captured_stderr, process_copy
from .._ranges import JOINT_ANGLE_RAD, Range
from ..errors import DesignError, InertiaError, InputError, StudyError
from .description import JOINTS, JointLimits, _split_path
from .inertia import check_inertia_tensor

ROLES = JOINTS
"""The roles a URDF joint can play: this package's joint names."""
SIDES = ("left", "right")
OPTICAL_FRAMES = {"left": "left_camera_optical", "right": "right_camera_optical"}
"""The frames the gaze stage looks for, added at the mapped camera frames."""

URDF_LINK_MASS_KG = Range(0.0, 1000.0, "kg", lo_open=True)
"""A foreign URDF's link: a humanoid's torso is 20-30 kg, an industrial arm's base a few hundred."""
URDF_INERTIA_KGM2 = Range(-1e4, 1e4, "kg·m^2")
"""An element of a foreign link's inertia: 1000 kg at 3 m."""
URDF_OFFSET_M = Range(-5.0, 5.0, "m")
"""A link's CoM in its frame, a joint's origin in its parent link: a few metres is beyond any
robot whose head this package sizes (a humanoid is under 2 m)."""


# ------------------------------------------------------------------------------ foreign URDFs
def check_urdf_file(path: str | Path, error: type[InputError] = StudyError) -> None:
    """Raise ``error`` (default :class:`StudyError`) unless a URDF file parses (yourdfpy) and is
    physical: every link's inertial has a finite mass > 0 (or is a massless frame: mass and
    inertia all 0) and a finite, positive-definite inertia tensor whose principal moments satisfy
    the triangle inequality (the checks of our own designs), and every moving joint a finite unit
    axis. Fields are ``links.<name>.inertial.*`` and ``joints.<name>.axis``."""
    _load_checked(Path(path), error)


def _load_checked(path: Path, error: type[InputError] = StudyError):
    """The yourdfpy ``URDF`` of a file that passes :func:`check_urdf_file`."""
    import yourdfpy

    if not path.is_file():
        raise error(path, "", "file not found" if not path.exists() else "not a file")
    with captured_stderr() as said:
        try:
            urdf = yourdfpy.URDF.load(str(path), build_scene_graph=False, load_meshes=False, load_collision_meshes=False)
        except Exception as e:  # lxml's XMLSyntaxError, yourdfpy's own errors, ...
            raise error(path, "", f"not a URDF: {' '.join(str(e).split()) or type(e).__name__}") from None
    robot = urdf.robot
    if robot is None or not robot.links:
        raise error(path, "", f"not a URDF: no <robot> with links ({' '.join(said().split())[:200]})")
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
            raise error(path, f"{where}.mass", f"must be a finite mass > 0 kg (or 0 with a zero inertia, a frame), got {m}")
        if m > URDF_LINK_MASS_KG.hi:
            raise error(path, f"{where}.mass", URDF_LINK_MASS_KG.reason(m))
        for (a, b), name in zip(((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)), ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")):
            if not math.isfinite(I[a, b]):
                raise error(path, f"{where}.inertia.{name}", f"must be finite, got {I[a, b]}")
            if I[a, b] not in URDF_INERTIA_KGM2:
                raise error(path, f"{where}.inertia.{name}", URDF_INERTIA_KGM2.reason(I[a, b]))
        try:
            check_inertia_tensor(I, f"{where}.inertia", path, rtol=1e-6)
        except InertiaError as e:
            raise error(path, e.field, e.reason) from None
    for joint in robot.joints:
        if joint.type not in ("revolute", "continuous", "prismatic"):
            continue
        ax = np.asarray(joint.axis if joint.axis is not None else (1.0, 0.0, 0.0), dtype=float)
        n = float(np.linalg.norm(ax)) if np.all(np.isfinite(ax)) else math.nan
        if not abs(n - 1.0) <= 1e-6:
            raise error(path, f"joints.{joint.name}.axis", f"must be a finite unit vector, got {ax.tolist()} (norm {n:.6g})")
    return urdf


def resolve_mesh(filename: str, urdf_file: Path, package_dirs) -> Path | None:
    """The file a URDF's mesh ``filename`` names, as Pinocchio finds it: ``package://<pkg>/rest``
    as ``<dir>/<pkg>/rest`` in the first of ``package_dirs`` that has it, ``file://`` and absolute
    paths as they are, a relative path beside the URDF (or in a package folder). None: not found."""
    if filename.startswith("package://"):
        rest = filename[len("package://"):]
        candidates = [Path(d) / rest for d in package_dirs]
    elif filename.startswith("file://"):
        candidates = [Path(filename[len("file://"):])]
    elif Path(filename).is_absolute():
        candidates = [Path(filename)]
    else:
        candidates = [urdf_file.parent / filename, *(Path(d) / filename for d in package_dirs)]
    return next((c for c in candidates if c.is_file()), None)


# ------------------------------------------------------------------------------ the design
@dataclass(frozen=True)
class LinkInertial:
    """A URDF link's mass properties, in its own frame (SI).

    Attributes:
        mass_kg: Its mass.
        com_m: Its centre of mass (the inertial origin).
        inertia_kgm2: (3, 3) rotational inertia about the CoM, in the link frame's axes (the
            inertial origin's rotation applied).
    """

    mass_kg: float
    com_m: tuple[float, float, float]
    inertia_kgm2: np.ndarray

    def __post_init__(self):
        freeze_fields(self)


@dataclass(frozen=True)
class UrdfDesign:
    """A head given as a URDF with a role map (see the module docstring).

    Attributes:
        name: Short name (the tuning's and the firmware file's ``design``).
        urdf_file: The URDF, resolved.
        package_dirs: Folders ``package://<pkg>/...`` resolves in (each holds ``<pkg>``).
        srdf_file: An SRDF whose ``<disable_collisions>`` pairs the collision stage skips, or None.
        joint_map: ``{role: URDF joint}``; ``tilt`` always, ``left_pan`` and ``right_pan`` or
            ``left_pan`` alone (a pan-tilt unit).
        cameras: ``{side: URDF link}`` of each camera's optical frame (z forward, x right, y
            down), both sides or none.
        servos: ``{role: servo model file}`` the file names (a study may name its own).
        drive_directions: ``{role: +1 or -1}`` of every mapped role: -1 where a positive joint
            angle turns the servo backwards about its own shaft.
        calibration_distance_m: The calibration rings in front of the head, m.
        joints: ``{role: JointLimits}``, the URDF's limits.
        links: ``{link: LinkInertial}`` of every link with mass, from the URDF (as varied).
        urdf_xml: The URDF text the models are built from: the file's, with the varied values.
        values: The dotted paths varied from the file (:meth:`with_values`), ``{}`` as loaded.
        description: Free text.
        source_file: The design file.
    """

    name: str
    urdf_file: Path
    package_dirs: tuple[Path, ...]
    srdf_file: Path | None
    joint_map: dict[str, str]
    cameras: dict[str, str]
    servos: dict[str, Path]
    drive_directions: dict[str, int]
    calibration_distance_m: float
    joints: dict[str, JointLimits]
    links: dict[str, LinkInertial]
    urdf_xml: str = field(repr=False)
    values: dict[str, float] = field(default_factory=dict)
    description: str = ""
    source_file: str | None = field(default=None, compare=False)

    principle = "urdf"
    """What the design is, where a catalogue design says its assembly principle."""

    def __post_init__(self):
        freeze_fields(self)

    @property
    def roles(self) -> tuple[str, ...]:
        """The mapped roles, in :data:`ROLES` order."""
        return tuple(r for r in ROLES if r in self.joint_map)

    def drive_direction(self, role: str) -> int:
        """+1 or -1: the servo's turn per positive joint angle (firmware counts)."""
        return int(self.drive_directions[role])

    def role_of(self, joint: str) -> str | None:
        """The role a URDF joint plays, or None."""
        return next((r for r, j in self.joint_map.items() if j == joint), None)

    # -- variations by dotted path ------------------------------------------------------------
    def get(self, path: str) -> float:
        """``links.<link>.mass_kg``, ``links.<link>.com_m[i]`` or ``joints.<role>.origin_m[i]``
        (m, kg; the URDF's values as varied).

        Raises:
            DesignError: naming the path, when the URDF has no such value."""
        kind, name, key, index = self._parse(path)
        root = ET.fromstring(self.urdf_xml.encode("utf-8"))
        if kind == "links":
            inertial = _link(root, name).find("inertial")
            if key == "mass_kg":
                return float(inertial.find("mass").get("value"))
            return float(_xyz(inertial.find("origin"))[index])
        return float(_xyz(_joint(root, self.joint_map[name]).find("origin"))[index])

    def with_values(self, values: dict[str, float]) -> "UrdfDesign":
        """A copy with the URDF's values at the dotted paths replaced (see :meth:`get`),
        validated: a mass in its range and > 0 (its inertia tensor scaled with it, the shape
        kept), a CoM or joint origin within a few metres."""
        root = ET.fromstring(self.urdf_xml.encode("utf-8"))
        for path, value in values.items():
            kind, name, key, index = self._parse(path)
            value = float(value)
            if kind == "links":
                inertial = _link(root, name).find("inertial")
                if key == "mass_kg":
                    if value not in URDF_LINK_MASS_KG:
                        raise DesignError(self.source_file, path, URDF_LINK_MASS_KG.reason(value))
                    mass = inertial.find("mass")
                    scale = value / float(mass.get("value"))
                    mass.set("value", repr(value))
                    tensor = inertial.find("inertia")
                    for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"):
                        tensor.set(k, repr(float(tensor.get(k, "0")) * scale))
                    continue
                origin = inertial.find("origin")
                if origin is None:
                    origin = ET.SubElement(inertial, "origin")
            else:
                origin = _joint(root, self.joint_map[name]).find("origin")
                if origin is None:
                    origin = ET.SubElement(_joint(root, self.joint_map[name]), "origin")
            if value not in URDF_OFFSET_M:
                raise DesignError(self.source_file, path, URDF_OFFSET_M.reason(value))
            xyz = list(_xyz(origin))
            xyz[index] = value
            origin.set("xyz", " ".join(repr(float(v)) for v in xyz))
        xml = ET.tostring(root, encoding="unicode")
        links = read_link_inertials(root)
        return replace(self, urdf_xml=xml, links=links, values={**self.values, **{k: float(v) for k, v in values.items()}})

    def _parse(self, path: str) -> tuple[str, str, str, int | None]:
        parts = _split_path(path)
        where = "links.<link>.mass_kg, links.<link>.com_m[i] or joints.<role>.origin_m[i]"
        if len(parts) != 3 or parts[0][1] is not None or parts[1][1] is not None:
            raise DesignError(self.source_file, path, f"a URDF design's numbers are {where}")
        (kind, _), (name, _), (key, index) = parts
        if kind == "links":
            if name not in self.links:
                raise DesignError(self.source_file, path, f"no link {name!r} with mass in {self.urdf_file.name}")
            if key == "mass_kg" and index is None:
                return kind, name, key, None
            if key == "com_m" and index is not None and index < 3:
                return kind, name, key, index
        elif kind == "joints":
            if name not in self.joint_map:
                raise DesignError(self.source_file, path, f"no role {name!r}; this design maps {', '.join(self.roles)}")
            if key == "origin_m" and index is not None and index < 3:
                return kind, name, key, index
        raise DesignError(self.source_file, path, f"a URDF design's numbers are {where}")

    # -- files for readers that need them ------------------------------------------------------
    def geometry_urdf(self) -> Path:
        """A URDF file with this design's values for readers that load meshes from files
        (Pinocchio's geometry models): the file itself as loaded, else a copy of the varied text
        in a folder of this process's own (its relative mesh paths made absolute; ``package://``
        paths resolve in :attr:`package_dirs` as before)."""
        if not self.values:
            return self.urdf_file
        root = ET.fromstring(self.urdf_xml.encode("utf-8"))
        for mesh in root.iter("mesh"):
            name = mesh.get("filename", "")
            if name and "://" not in name and not Path(name).is_absolute():
                mesh.set("filename", str((self.urdf_file.parent / name).resolve()))
        text = ET.tostring(root, encoding="unicode")
        return process_copy({self.urdf_file.name: text.encode("utf-8")}) / self.urdf_file.name


def _link(root: ET.Element, name: str) -> ET.Element:
    return next(e for e in root.findall("link") if e.get("name") == name)


def _joint(root: ET.Element, name: str) -> ET.Element:
    return next(e for e in root.findall("joint") if e.get("name") == name)


def _xyz(origin: ET.Element | None) -> tuple[float, float, float]:
    if origin is None or origin.get("xyz") is None:
        return (0.0, 0.0, 0.0)
    v = [float(x) for x in origin.get("xyz").split()]
    return (v[0], v[1], v[2])


def _rpy_matrix(rpy) -> np.ndarray:
    """URDF roll-pitch-yaw about fixed x, y, z: ``Rz(y)·Ry(p)·Rx(r)``."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def read_link_inertials(root: ET.Element) -> dict[str, LinkInertial]:
    """Every link with mass: its mass, CoM and inertia about the CoM in the link frame."""
    out = {}
    for link in root.findall("link"):
        inertial = link.find("inertial")
        if inertial is None or inertial.find("mass") is None:
            continue
        m = float(inertial.find("mass").get("value"))
        if m == 0:
            continue
        origin = inertial.find("origin")
        rpy = [float(x) for x in origin.get("rpy").split()] if origin is not None and origin.get("rpy") else (0.0, 0.0, 0.0)
        t = inertial.find("inertia")
        g = {k: float(t.get(k, "0")) if t is not None else 0.0 for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
        I = np.array([[g["ixx"], g["ixy"], g["ixz"]], [g["ixy"], g["iyy"], g["iyz"]], [g["ixz"], g["iyz"], g["izz"]]])
        R = _rpy_matrix(rpy)
        out[link.get("name")] = LinkInertial(m, _xyz(origin), R @ I @ R.T)
    return out


# ------------------------------------------------------------------------------ reading
def build_urdf_design(path: Path, *, name: str, description: str, urdf: str, package_dirs: list[str] | None, srdf: str | None,
                      joints: dict[str, str], cameras: dict[str, str], servos: dict[str, str], drive_direction: dict[str, int],
                      calibration_distance_m: float) -> UrdfDesign:
    """A :class:`UrdfDesign` from a design file's ``[model]`` table, its values read (types and
    ranges) by :mod:`headdesign.design.design_file`, the reader of the file's field names; paths
    relative to the design file ``path``. Every reference to the URDF is checked here against
    it, one line each (:class:`DesignError` naming ``model.<field>``)."""
    f = path
    urdf_file = (path.parent / urdf).resolve()
    if not urdf_file.is_file():
        raise DesignError(f, "model.urdf", f"URDF file {urdf!r} not found (looked for {urdf_file})")
    parsed = _load_checked(urdf_file, DesignError)
    xml = urdf_file.read_bytes().decode("utf-8-sig")
    robot = parsed.robot
    given_dirs, given_srdf = package_dirs, srdf
    if given_dirs is not None:
        dirs = []
        for i, d in enumerate(given_dirs):
            p = (path.parent / d).resolve()
            if not p.is_dir():
                raise DesignError(f, f"model.package_dirs[{i}]", f"folder {d!r} not found (looked for {p})")
            dirs.append(p)
        package_dirs = tuple(dirs)
    else:
        package_dirs = tuple(urdf_file.parents)  # a ROS workspace: <ws>/<pkg>/urdf/robot.urdf
    srdf = None
    if given_srdf is not None:
        srdf = (path.parent / given_srdf).resolve()
        if not srdf.is_file():
            raise DesignError(f, "model.srdf", f"SRDF file {given_srdf!r} not found (looked for {srdf})")
    for link in robot.links:
        for k, c in enumerate(link.collisions):
            mesh = c.geometry.mesh if c.geometry is not None else None
            if mesh is not None and resolve_mesh(mesh.filename, urdf_file, package_dirs) is None:
                raise DesignError(urdf_file, f"links.{link.name}.collision[{k}].mesh",
                                  f"{mesh.filename} not found (package_dirs: {', '.join(str(d) for d in package_dirs)})")

    joints_by_name = {j.name: j for j in robot.joints}
    parent_joint = {j.child: j for j in robot.joints}  # link -> the joint that carries it
    link_names = {lk.name for lk in robot.links}

    def ancestors(link: str) -> list[str]:
        """The joints between the root and ``link``, nearest first."""
        out, seen = [], set()
        while link in parent_joint and link not in seen:
            seen.add(link)
            j = parent_joint[link]
            out.append(j.name)
            link = j.parent
        return out

    jmap = dict(joints)
    for role in jmap:
        if role not in ROLES:
            raise DesignError(f, f"model.joints.{role}", f"unknown role; the roles are {', '.join(ROLES)} (a pan-tilt unit maps tilt and left_pan)")
    if "tilt" not in jmap:
        raise DesignError(f, "model.joints.tilt", "missing: every head maps its tilt joint")
    if "right_pan" in jmap and "left_pan" not in jmap:
        raise DesignError(f, "model.joints.right_pan", "a head with one pan maps it as left_pan")
    revolute = [j.name for j in robot.joints if j.type == "revolute"]
    for role, jn in jmap.items():
        fld = f"model.joints.{role}"
        if jn not in joints_by_name:
            raise DesignError(f, fld, f"no joint {jn!r} in {urdf_file.name}; its revolute joints: {', '.join(revolute) or 'none'}")
        j = joints_by_name[jn]
        if j.type != "revolute":
            why = " (a continuous joint has no range: a servo needs one)" if j.type == "continuous" else ""
            raise DesignError(f, fld, f"joint {jn!r} is {j.type}, not revolute{why}")
        others = [r for r, n in jmap.items() if n == jn and r != role]
        if others:
            raise DesignError(f, fld, f"joint {jn!r} is also {others[0]}'s")
        if jn != role and role in joints_by_name and role not in jmap.values():
            raise DesignError(f, fld, f"{urdf_file.name} has another joint named {role!r}, which the map leaves out: rename it or map it")
    tilt = jmap["tilt"]
    pans = [r for r in ("left_pan", "right_pan") if r in jmap]
    if len(pans) == 2:
        for role in pans:
            if tilt not in ancestors(joints_by_name[jmap[role]].child):
                raise DesignError(f, f"model.joints.{role}", f"joint {jmap[role]!r} is not below the tilt {tilt!r}: the tilt carries both pans "
                                                              f"(chain to the root: {' <- '.join(ancestors(joints_by_name[jmap[role]].child)) or 'none'})")
        left, right = jmap["left_pan"], jmap["right_pan"]
        if left in ancestors(joints_by_name[right].child) or right in ancestors(joints_by_name[left].child):
            raise DesignError(f, "model.joints.right_pan", f"joints {left!r} and {right!r} are in one chain: each pan turns its own camera")
    elif pans:
        pan = jmap["left_pan"]
        if tilt not in ancestors(joints_by_name[pan].child) and pan not in ancestors(joints_by_name[tilt].child):
            raise DesignError(f, "model.joints.left_pan", f"joint {pan!r} is neither below nor above the tilt {tilt!r}: "
                                                          f"a pan-tilt unit's two joints are in one chain")

    cameras = dict(cameras or {})
    if cameras:
        if len(pans) < 2:
            raise DesignError(f, "model.cameras", "cameras need left_pan and right_pan mapped (the gaze turns each camera on its pan); "
                                                  "a pan-tilt unit has none")
        missing = [s for s in SIDES if s not in cameras]
        if missing:
            raise DesignError(f, f"model.cameras.{missing[0]}", "missing: the gaze needs both cameras (or give none)")
        for side, frame in cameras.items():
            fld = f"model.cameras.{side}"
            if frame not in link_names:
                near = sorted(n for n in link_names if any(k in n.lower() for k in ("cam", "optical", "eye")))
                raise DesignError(f, fld, f"no link {frame!r} in {urdf_file.name}" + (f"; its camera-like links: {', '.join(near)}" if near else ""))
            pan = jmap[f"{side}_pan"]
            if pan not in ancestors(frame):
                raise DesignError(f, fld, f"frame {frame!r} is not below the {side} pan {pan!r}: its camera must turn with it")
        for side, frame in cameras.items():
            other = OPTICAL_FRAMES[side]
            if frame != other and (other in link_names or other in joints_by_name):
                raise DesignError(f, f"model.cameras.{side}", f"{urdf_file.name} has another frame named {other!r}: rename it or map it")

    given_servos, servos = servos, {}
    for role, ref in (given_servos or {}).items():
        if role not in jmap:
            raise DesignError(f, f"model.servos.{role}", f"no such role in model.joints ({', '.join(r for r in ROLES if r in jmap)})")
        p = Path(os.path.normpath(path.parent / ref))  # relative as the design file's path is, without its ..
        if not p.is_file():
            raise DesignError(f, f"model.servos.{role}", f"servo model file {ref!r} not found (looked for {p.resolve()})")
        servos[role] = p
    directions = {r: 1 for r in jmap}
    for role, v in (drive_direction or {}).items():
        if role not in jmap:
            raise DesignError(f, f"model.drive_direction.{role}", f"no such role in model.joints ({', '.join(r for r in ROLES if r in jmap)})")
        if v not in (1, -1) or isinstance(v, bool):
            raise DesignError(f, f"model.drive_direction.{role}", f"+1 or -1, got {v!r}")
        directions[role] = int(v)

    limits = {}
    for role, jn in jmap.items():
        lim = joints_by_name[jn].limit
        if lim is None or lim.lower is None or lim.upper is None:
            raise DesignError(urdf_file, f"joints.{jn}.limit", "a revolute joint needs <limit lower upper>: the servo's range")
        for k, v in (("lower", lim.lower), ("upper", lim.upper)):
            if float(v) not in JOINT_ANGLE_RAD:
                raise DesignError(urdf_file, f"joints.{jn}.limit.{k}", JOINT_ANGLE_RAD.reason(float(v)))
        try:
            limits[role] = JointLimits(float(lim.lower), float(lim.upper))
        except InputError as e:
            raise DesignError(urdf_file, f"joints.{jn}.limit", e.reason) from None

    design = UrdfDesign(name=name, urdf_file=urdf_file, package_dirs=package_dirs, srdf_file=srdf, joint_map=jmap, cameras=cameras,
                        servos=servos, drive_directions=directions, calibration_distance_m=calibration_distance_m,
                        joints=limits, links=read_link_inertials(ET.fromstring(xml.encode("utf-8"))), urdf_xml=xml,
                        description=description, source_file=str(path))
    import pinocchio as pin

    with captured_stderr() as said:
        try:
            model = pin.buildModelFromXML(xml)
        except Exception as e:  # Pinocchio raises ValueError/RuntimeError for what yourdfpy let through
            raise DesignError(urdf_file, "", f"Pinocchio cannot read it: {' '.join((said() or str(e)).split())}") from None
    if cameras:
        _check_optical_frames(design, model)
    return design


def _check_optical_frames(design: UrdfDesign, model) -> None:
    """Each camera frame looks ahead as an optical frame does at the initial position: its z
    (the optical axis) not up or down, its x (image right) not up or down (an image is read
    upright or upside down)."""
    import pinocchio as pin

    data = model.createData()
    pin.framesForwardKinematics(model, data, pin.neutral(model))
    up = -np.asarray(model.gravity.linear) / np.linalg.norm(model.gravity.linear)
    limit = math.cos(math.radians(45.0))
    for side, frame in design.cameras.items():
        R = data.oMf[model.getFrameId(frame, pin.FrameType.BODY)].rotation
        z, x = R[:, 2], R[:, 0]
        if abs(z @ up) > limit:
            raise DesignError(design.source_file, f"model.cameras.{side}",
                              f"frame {frame!r} looks {'up' if z @ up > 0 else 'down'} at the initial position (its z axis, the optical axis): "
                              f"name the camera's optical frame (z forward, x right, y down: OpenCV), not its body link (REP-103: x forward)")
        if abs(x @ up) > limit:
            raise DesignError(design.source_file, f"model.cameras.{side}",
                              f"frame {frame!r}'s x axis (image right) points {'up' if x @ up > 0 else 'down'}: an optical frame has x right, y down "
                              f"(or, mounted upside down, x left, y up)")
