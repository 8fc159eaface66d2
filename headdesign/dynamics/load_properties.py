"""The load a joint carries: mass, CoM distance D, inertia J and J_c (Fig. 4, Eq. 1).

No dynamics are written by hand: the inertia the servo moves is the CRBA mass-matrix entry, the
load's mass and centre of mass come from the subtree's spatial inertia by ``pin.Inertia``
algebra. The one thing Pinocchio cannot give is the paper's split of the load into the parts
above and below the axis (m_u, m_d, r_u, r_d), because it merges fixed bodies; that split cuts
the design's solids (:func:`compute_axis_split`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..design import Solid, split_by_plane
from .model import RobotModel


@dataclass(frozen=True)
class LoadProperties:
    """The load a joint carries: every body beyond it, at a posture (Fig. 4, Eq. 1).

    Attributes:
        joint: The joint.
        mass_kg: m, the load's mass.
        D_m: Distance from the load's centre of mass to the joint axis, in m.
        com_height_m: Height of the centre of mass above the axis (negative: hanging below), m.
        J_kgm2: J, the load's inertia about the axis (CRBA diagonal), in kg·m^2.
        Jc_kgm2: J_c = J - m D^2, about the parallel axis through the centre of mass.
        m_up_kg, m_down_kg: Mass above / below the horizontal plane through the axis.
        r_up_m, r_down_m: Heights of the upper part's CoM above, and the lower part's below, the axis.
        split_exact: True when every solid could be cut exactly by that plane.
    """

    joint: str
    mass_kg: float
    D_m: float
    com_height_m: float
    J_kgm2: float
    Jc_kgm2: float
    m_up_kg: float | None = None
    m_down_kg: float | None = None
    r_up_m: float | None = None
    r_down_m: float | None = None
    split_exact: bool | None = None

    def to_dict(self) -> dict:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


def compute_load_com(head: RobotModel, joint: str, q: np.ndarray | None = None) -> np.ndarray:
    """The centre of mass of the load beyond ``joint`` (its subtree) at posture ``q`` (default:
    neutral), in the root frame, m (Pinocchio's subtree centres of mass)."""
    model, data = head.model, head.data
    q = head.neutral() if q is None else np.asarray(q, dtype=float)
    pin.centerOfMass(model, data, q, True)  # data.com[i]: joint i's subtree CoM, in joint i's frame
    jid = head.joint_id(joint)
    return np.array(data.oMi[jid].act(data.com[jid]))


def compute_load_properties(head: RobotModel, joint: str, q: np.ndarray | None = None, solids=None) -> LoadProperties:
    """Mass, CoM distance D, J and J_c of the load beyond ``joint`` at posture ``q``.

    Args:
        head: The model.
        joint: A revolute joint.
        q: Posture (default: neutral).
        solids: Solids of the load in the root frame at ``q`` for the upper/lower split
            (see :func:`design_load_solids`); without them the split is
            made body by body, each body whole on the side of its own CoM.
    """
    model, data = head.model, head.data
    q = head.neutral() if q is None else np.asarray(q, dtype=float)
    pin.forwardKinematics(model, data, q)
    M = pin.crba(model, data, q)
    # The subtree's composite spatial inertia (CRBA's Ycrb, in the joint's frame) in the root frame.
    jid = head.joint_id(joint)
    Y = data.oMi[jid].act(data.Ycrb[jid])
    m = float(Y.mass)
    com = np.array(Y.lever)
    point, axis = head.joint_axis_world(joint, q)
    rel = com - point
    perp = rel - axis * (rel @ axis)
    D = float(np.linalg.norm(perp))
    up = _up_perpendicular(head, axis)
    iv = head.v_index(joint)
    J = float(M[iv, iv])
    # J_c: the composite inertia about the parallel axis through its CoM. J (the mass-matrix
    # entry) and J_c come from the same composite inertia, so Eq. 1 (J = J_c + m D^2) holds by
    # construction here; the tests hold J, m and D to values computed by hand from the design.
    Jc = float(axis @ Y.inertia @ axis)
    props = dict(joint=joint, mass_kg=m, D_m=D, com_height_m=float(rel @ up), J_kgm2=J, Jc_kgm2=Jc)
    if solids is None:
        pin.forwardKinematics(model, data, q)
        solids = []
        for i in head.subtree_joint_ids(joint):
            Y = model.inertias[i]
            if Y.mass > 0:
                oM = data.oMi[i]
                solids.append(Solid(oM.act(Y.lever), np.zeros(3), float(Y.mass), np.eye(3), oM.rotation @ Y.inertia @ oM.rotation.T))
    props.update(compute_axis_split(solids, point, up))
    return LoadProperties(**props)


def _up_perpendicular(head: RobotModel, axis: np.ndarray) -> np.ndarray:
    g = head.gravity_vector_m_s2
    up = -g / np.linalg.norm(g)
    up = up - axis * (up @ axis)
    n = np.linalg.norm(up)
    if n < 1e-9:  # a vertical axis: gravity does not act about it; use any perpendicular
        up = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
        n = np.linalg.norm(up)
    return up / n


def compute_axis_split(solids, point, up) -> dict:
    """Split solids by the horizontal plane through the axis (Fig. 4).

    Returns:
        ``m_up_kg, m_down_kg, r_up_m, r_down_m, split_exact``; r are the heights of each
        part's CoM above (upper) and below (lower) the axis, both >= 0.
    """
    point = np.asarray(point, dtype=float)
    offset = float(up @ point)
    above, below = split_by_plane(solids, up, offset)
    exact = all(s.lump_inertia is None for s in solids)

    def mass_height(parts):
        mass = sum(s.mass_kg for s in parts)
        if mass == 0:
            return 0.0, 0.0
        return float(mass), float(sum(s.mass_kg * (up @ s.center_m - offset) for s in parts) / mass)

    m_u, h_u = mass_height(above)
    m_d, h_d = mass_height(below)
    return dict(m_up_kg=m_u, m_down_kg=m_d, r_up_m=h_u, r_down_m=0.0 - h_d, split_exact=exact)


def design_load_solids(head: RobotModel, assembly, joint: str = "tilt", q: np.ndarray | None = None) -> list[Solid]:
    """The design's solids beyond ``joint``, in the root frame at posture ``q``."""
    model, data = head.model, head.data
    q = head.neutral() if q is None else q
    pin.forwardKinematics(model, data, q)
    subtree = set(head.subtree_joint_ids(joint))
    out = []
    for link in sorted({p.link for p in assembly.parts}):
        if link == "base":
            continue
        fid = model.getFrameId(link)
        if model.frames[fid].parentJoint not in subtree:
            continue
        oMf = pin.updateFramePlacement(model, data, fid)
        out.extend(s.moved(oMf) for p in assembly.link_parts(link) for s in p.solids)
    return out
