"""URDF -> Pinocchio geometry model (coal shapes) with the pairs worth checking for self-collision.

Which pairs are checked, by the physics of an assembled mechanism:

- Two objects on the same rigid body (the same parent joint once the fixed joints are merged
  and the joints not studied are locked) never move relative to each other: never checked
  (``"same body"``).
- Two objects on adjacent bodies (one body's joint is the parent of the other's) are the
  mating faces of that joint when they touch in the assembled head: the pan servo's body on the
  transmission frame and the pose module on its shaft, the tilt servo's body and the frame's
  bar it drives. Those in contact at the neutral configuration (signed distance
  <= :data:`CONTACT_M`) are skipped (``"adjacent, in contact when assembled"``); the others are
  checked: a camera on its pan link can swing into the bar of the transmission frame it hangs in.
- Every other pair is checked. A non-adjacent pair already in contact at neutral is checked
  too: that is a finding (an interference in the design), not a mating face.
- Then an SRDF, when given, disables its ``<disable_collisions>`` pairs as
  ``pin.removeCollisionPairs`` reads it (``"srdf"``).

Distances are coal's signed minimum distances (``pin.computeDistances``), in m: negative is a
penetration depth. Objects are named by their URDF ``<collision name=...>`` where the file
gives unique names (Pinocchio itself names them ``<link>_<index>``).
"""

from __future__ import annotations

import itertools
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pinocchio as pin

from .._io import captured_stderr
from ..design import UrdfDesign, build_urdf
from ..design.role_map import REVOLUTE
from ..design.urdf import materialized_urdf, mesh_files
from ..dynamics.model import _finish, apply_roles, check_urdf_file
from ..errors import StudyError

CONTACT_M = 1e-6
"""Two objects closer than this (signed distance, m) are in contact."""

GJK_TOLERANCE_M = 1e-9
"""coal's GJK and EPA tolerance, m. Its default (1e-6 m) reports two shapes closer than about a
micrometre as touching (distance 0), which puts a refined contact angle microradians early."""


SAME_BODY = "same body"
MATING = "adjacent, in contact when assembled"
SRDF = "srdf"


@dataclass
class CollisionModel:
    """A Pinocchio model and its collision geometry, reduced to the studied joints.

    Attributes:
        model: Pinocchio model; joints not studied are locked (``buildReducedModel``).
        data: Its data.
        geom_model: The collision objects (coal shapes and meshes) and the checked pairs.
        geom_data: Its data (one distance request and result per checked pair).
        joint_names: The free joints, in configuration order.
        pairs: The checked pairs by object name, in ``geom_model.collisionPairs`` order.
        excluded: ``(a, b, why)`` for every pair not checked, ``why`` one of ``"same body"``,
            ``"adjacent, in contact when assembled"``, ``"srdf"``.
    """

    model: pin.Model
    data: pin.Data
    geom_model: pin.GeometryModel
    geom_data: pin.GeometryData
    joint_names: tuple[str, ...]
    pairs: tuple[tuple[str, str], ...]
    excluded: tuple[tuple[str, str, str], ...]
    _levers: np.ndarray | None = field(default=None, repr=False)

    def neutral(self) -> np.ndarray:
        return pin.neutral(self.model)

    def q_index(self, joint: str) -> int:
        """Index of a free joint in the configuration vector."""
        if joint not in self.joint_names:
            raise StudyError(None, "joints", f"{joint!r} is not a free joint of this model; it has {', '.join(self.joint_names)}")
        return self.model.joints[self.model.getJointId(joint)].idx_q

    def _q(self, q) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.shape != (self.model.nq,):
            raise StudyError(None, "q", f"expected a configuration of {self.model.nq} values ({', '.join(self.joint_names)}), got shape {q.shape}")
        return q

    def place(self, q, offsets_m: np.ndarray | None = None) -> None:
        """Every object's placement at ``q`` (rad) in ``geom_data.oMg``, object ``g`` moved by
        ``offsets_m[g]`` (m, in its parent joint's frame: a part's placement tolerance on its
        link, as :func:`~headdesign.collision.clearance.clearance_of_variants` moves it)."""
        pin.updateGeometryPlacements(self.model, self.data, self.geom_model, self.geom_data, self._q(q))
        if offsets_m is None:
            return
        for g, obj in enumerate(self.geom_model.geometryObjects):
            M = self.geom_data.oMg[g]
            shift = M.rotation @ np.asarray(obj.placement.rotation).T @ np.asarray(offsets_m[g], dtype=float)
            self.geom_data.oMg[g] = pin.SE3(M.rotation, M.translation + shift)

    def distances(self, q) -> np.ndarray:
        """Signed minimum distance of every checked pair at ``q`` (rad), in m, in :attr:`pairs`
        order; negative: penetration depth, as coal gives it."""
        pin.computeDistances(self.model, self.data, self.geom_model, self.geom_data, self._q(q))
        return np.fromiter((r.min_distance for r in self.geom_data.distanceResults), dtype=float, count=len(self.pairs))

    def pair_distance(self, q, k: int) -> float:
        """Signed minimum distance of the checked pair ``k`` alone at ``q``, in m."""
        pin.updateGeometryPlacements(self.model, self.data, self.geom_model, self.geom_data, self._q(q))
        return float(pin.computeDistance(self.geom_model, self.geom_data, k).min_distance)

    def pair_levers(self) -> np.ndarray:
        """(K, nq) for each checked pair and free joint, a bound on how fast the pair's distance
        changes with that joint, m/rad: turning a revolute joint by ``dq`` moves a point at most
        ``rho |dq|`` (``rho`` its distance from the joint's origin), and a distance is 1-Lipschitz
        in each body's position, so ``|d(q') - d(q)| <= sum_j L[k, j] |q'_j - q_j|``.

        ``rho`` is bounded without a configuration: the object's bounding sphere (coal's local
        AABB centre and radius) from its joint's origin, plus the lengths of the joint placements
        between. A joint that carries both objects moves them together and does not change their
        distance (0). A free joint that is not revolute has no such bound (inf)."""
        if self._levers is not None:
            return self._levers
        m, objs = self.model, self.geom_model.geometryObjects
        nq = m.nq
        revolute = {j: m.joints[j].shortname() in REVOLUTE for j in range(1, m.njoints)}

        def chain(j):
            out = []
            while j > 0:
                out.append(j)
                j = m.parents[j]
            return out
        rho = np.zeros((len(objs), m.njoints))
        for g, o in enumerate(objs):
            o.geometry.computeLocalAABB()
            c = o.placement.act(np.asarray(o.geometry.aabb_center))
            reach = float(np.linalg.norm(c)) + float(o.geometry.aabb_radius)
            for j in chain(o.parentJoint):  # from the object's joint up to the root
                rho[g, j] = reach
                reach += float(np.linalg.norm(m.jointPlacements[j].translation))
        L = np.zeros((len(self.pairs), nq))
        for k, cp in enumerate(self.geom_model.collisionPairs):
            ca, cb = set(chain(objs[cp.first].parentJoint)), set(chain(objs[cp.second].parentJoint))
            for j in ca ^ cb:
                idx = m.joints[j].idx_q
                if m.joints[j].nq != 1 or not revolute[j]:
                    L[k, idx] = np.inf
                else:
                    L[k, idx] += rho[cp.first, j] if j in ca else rho[cp.second, j]
        self._levers = L
        return L

    def clearance(self, q) -> tuple[float, tuple[str, str]]:
        """The smallest signed distance at ``q``, in m, and its pair (``inf`` and ``("", "")``
        when no pair is checked)."""
        return self.closest(q)[:2]

    def closest(self, q) -> tuple[float, tuple[str, str], tuple]:
        """:meth:`clearance` and the pair's nearest points (base frame, m; coal's witness
        points, the ends of the penetration on an interference; ``(None, None)`` without pairs)."""
        if not self.pairs:
            return float("inf"), ("", ""), (None, None)
        d = self.distances(q)
        k = int(np.argmin(d))
        r = self.geom_data.distanceResults[k]
        return float(d[k]), self.pairs[k], (np.array(r.getNearestPoint1()), np.array(r.getNearestPoint2()))


def collision_model_for_design(design, joints: list[str] | None = None) -> CollisionModel:
    """The collision model of a head design, from its generated URDF (in memory; a design with
    mesh parts through a copy of its URDF and meshes in a folder of this process's); of a
    :class:`~headdesign.design.UrdfDesign`, from its URDF file and its own collision meshes
    (``package://`` in its ``package_dirs``, its SRDF's pairs off), its joints named by their roles.

    Args:
        design: A :class:`headdesign.design.Design` or :class:`headdesign.design.UrdfDesign`.
        joints: Free joints (default: all; a URDF design's: its roles); the others are locked at 0 rad.
    """
    if isinstance(design, UrdfDesign):
        roles = list(design.roles if joints is None else joints)
        for r in roles:
            if r not in design.joint_map:
                raise StudyError(None, "joints", f"no joint {r!r} in design {design.name!r}; it maps {', '.join(design.roles)}")
        cm = collision_model_from_urdf(design.geometry_urdf(), package_dirs=design.package_dirs, srdf=design.srdf_file,
                                       joints=[design.joint_map[r] for r in roles])
        cm.joint_names = apply_roles(cm.model, replace(design, joint_map={r: design.joint_map[r] for r in roles}))
        cm.data = cm.model.createData()
        return cm
    xml = build_urdf(design)
    model = pin.buildModelFromXML(xml)
    meshes = mesh_files(design)
    if meshes:
        # Mesh parts: the URDF and its meshes as files (Pinocchio loads meshes from files only).
        path = materialized_urdf(design, xml, meshes)
        geom = pin.buildGeomFromUrdf(model, str(path), pin.GeometryType.COLLISION, package_dirs=[str(path.parent)])
    else:
        geom = pin.buildGeomFromUrdfString(model, xml, pin.GeometryType.COLLISION)
    _rename_from_urdf(geom, model, ET.fromstring(xml.encode("utf-8")))
    return _build(model, geom, design.name, joints)


def collision_model_from_urdf(
    path: str | Path,
    *,
    package_dirs=(),
    srdf: str | Path | None = None,
    joints: list[str] | None = None,
    q_lock: dict[str, float] | None = None,
) -> CollisionModel:
    """The collision model of any URDF file, meshes included.

    The file is held to the physical checks of :func:`headdesign.dynamics.model.check_urdf_file`
    first.

    Args:
        path: The URDF.
        package_dirs: Folders in which ``package://<name>/...`` mesh paths resolve (each holds
            the folder ``<name>``). Default: every folder above the URDF, as a ROS package is
            laid out (``<ws>/<name>/urdf/robot.urdf``).
        srdf: An SRDF whose ``<disable_collisions>`` pairs are not checked.
        joints: Free joints (default: all); the others are locked.
        q_lock: Values of locked joints, rad (default: neutral).
    """
    path = Path(path)
    check_urdf_file(path)
    dirs = [str(d) for d in package_dirs] if package_dirs else [str(d) for d in path.resolve().parents]
    srdf_path = None
    if srdf is not None:
        srdf_path = Path(srdf)
        if not srdf_path.is_file():
            raise StudyError(srdf_path, "", "SRDF file not found")
    with captured_stderr() as said:
        try:
            model = pin.buildModelFromUrdf(str(path))
            geom = pin.buildGeomFromUrdf(model, str(path), pin.GeometryType.COLLISION, package_dirs=dirs)
        except Exception as e:  # Pinocchio raises ValueError/RuntimeError for missing meshes, bad XML
            detail = " ".join((said() or str(e)).split())
            raise StudyError(path, "collision", f"Pinocchio cannot build its collision geometry: {detail} (package_dirs: {dirs})") from None
    _rename_from_urdf(geom, model, ET.parse(path).getroot())
    return _build(model, geom, model.name or path.stem, joints, file=path, q_lock=q_lock, srdf=srdf_path)


def _rename_from_urdf(geom: pin.GeometryModel, model: pin.Model, robot: ET.Element) -> None:
    """Name each object by its ``<collision name=...>`` when the URDF gives one and it is unique.

    Pinocchio names the i-th collision of link L ``L_i``; a link's objects are renamed only when
    their count matches its ``<collision>`` elements (so the i-th is the i-th)."""
    wanted: dict[int, str] = {}
    for link in robot.iter("link"):
        cols = link.findall("collision")
        lname = link.get("name", "")
        ids = [k for k, o in enumerate(geom.geometryObjects) if model.frames[o.parentFrame].name == lname]
        if len(ids) != len(cols):
            continue
        for i, c in enumerate(cols):
            k = next((k for k in ids if geom.geometryObjects[k].name == f"{lname}_{i}"), None)
            if k is not None and c.get("name"):
                wanted[k] = c.get("name")
    final = [wanted.get(k, o.name) for k, o in enumerate(geom.geometryObjects)]
    for k, name in wanted.items():
        if final.count(name) == 1:
            geom.geometryObjects[k].name = name


def _geometry_data(geom: pin.GeometryModel) -> pin.GeometryData:
    gdata = pin.GeometryData(geom)
    for req in gdata.distanceRequests:
        req.gjk_tolerance = req.epa_tolerance = GJK_TOLERANCE_M
    return gdata


def _build(model, geom, name, joints, file=None, q_lock=None, srdf: Path | None = None) -> CollisionModel:
    # Joint validation (names, one-DoF, lock values) as the dynamics' models do it.
    studied = _finish(model, name, joints, file=file, q_lock=q_lock).joint_names
    lock = [model.getJointId(model.names[i]) for i in range(1, model.njoints) if model.names[i] not in studied]
    q0 = pin.neutral(model)
    for jn, val in (q_lock or {}).items():
        q0[model.joints[model.getJointId(jn)].idx_q] = val
    if lock:
        model, geom = pin.buildReducedModel(model, geom, lock, q0)
    data = model.createData()
    objs = geom.geometryObjects
    names = [o.name for o in objs]

    excluded: list[tuple[str, str, str]] = []
    for a, b in itertools.combinations(range(len(objs)), 2):
        if objs[a].parentJoint == objs[b].parentJoint:
            excluded.append((names[a], names[b], SAME_BODY))

    geom.addAllCollisionPairs()  # every pair on different bodies (Pinocchio skips same-joint ones)
    gdata = _geometry_data(geom)
    pin.computeDistances(model, data, geom, gdata, pin.neutral(model))
    parents = model.parents
    mating = []
    for k, cp in enumerate(geom.collisionPairs):
        ja, jb = objs[cp.first].parentJoint, objs[cp.second].parentJoint
        adjacent = parents[ja] == jb or parents[jb] == ja
        if adjacent and gdata.distanceResults[k].min_distance <= CONTACT_M:
            mating.append((cp.first, cp.second))
    for a, b in mating:
        excluded.append((names[a], names[b], MATING))
        geom.removeCollisionPair(pin.CollisionPair(a, b))

    if srdf is not None:
        before = [(cp.first, cp.second) for cp in geom.collisionPairs]
        with captured_stderr():
            pin.removeCollisionPairs(model, geom, str(srdf))
        after = {(cp.first, cp.second) for cp in geom.collisionPairs}
        excluded += [(names[a], names[b], SRDF) for a, b in before if (a, b) not in after]

    pairs = tuple((names[cp.first], names[cp.second]) for cp in geom.collisionPairs)
    return CollisionModel(
        model=model, data=data, geom_model=geom, geom_data=_geometry_data(geom),
        joint_names=tuple(studied), pairs=pairs, excluded=tuple(excluded),
    )
