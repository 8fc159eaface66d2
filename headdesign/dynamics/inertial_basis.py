"""The inertial parameters of many designs at once, from closed forms of their part variations.

Torques of many designs come from the joint-torque regressor (:mod:`headdesign.dynamics.regressor`).
For a fixed kinematic structure the inverse dynamics are linear in the bodies' inertial
parameters: ``tau(q, v, a) = Y(q, v, a) · pi`` with ``Y`` Pinocchio's joint-torque regressor
(``pin.computeJointTorqueRegressor``, nv x 10 per body) and ``pi`` the stacked dynamic
parameters ``[m, m·c, I_o]`` of every body (Pinocchio's ``Inertia.toDynamicParameters`` order).
So N designs along K samples are one (K·nv x p) by (p x N) product instead of N·K calls of
``pin.rnea``. Geometry that moves a joint changes ``Y``: that is a new *kinematic variant*,
built once (:func:`build_inertial_basis` on the varied design) and shared by every design of it.

What varies per design without moving a joint (so stays inside one variant), per *part*
(a placed catalogue component, :class:`headdesign.design.Part`; of a
:class:`~headdesign.design.UrdfDesign`, a URDF link with mass, named by the link):

- its mass, by a scale factor: the shape is kept, so its whole spatial inertia scales;
- its centre of mass, moved within the part (in the component's own frame);
- its placement within its link (an assembly offset, in the link frame).

The last two are rigid translations of the part's mass. A part's dynamic parameters are then
exact closed forms of (scale, offset) (parallel-axis theorem), computed here vectorised over
designs; a test checks them against ``pin.Inertia`` and the torques against ``pin.rnea``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import pinocchio as pin

from .._frozen import freeze_fields
from ..design import UrdfDesign, build_assembly
from .model import RobotModel, build_head_model

PARAMETERS = ("m", "mc_x", "mc_y", "mc_z", "I_xx", "I_xy", "I_yy", "I_xz", "I_yz", "I_zz")
"""Dynamic parameters of one body, in Pinocchio's order (inertia about the body frame's origin)."""

_SYM = ((0, 0), (0, 1), (1, 1), (0, 2), (1, 2), (2, 2))


@dataclass(frozen=True)
class InertialBasis:
    """The parts of one kinematic variant, expressed in the frames of the bodies they ride on.

    Arrays have one row per part (P); ``body`` is the Pinocchio joint index (0: the fixed root).

    Attributes:
        n_bodies: Moving bodies (the regressor's blocks of 10).
        head: The variant's model (joint placements fixed); None in a copy sent to a worker
            (:meth:`without_model`), which needs only the arrays.
        names, components: Part names and their catalogue keys.
        body: (P,) joint index of the body each part is fixed to.
        mass_kg: (P,) nominal masses.
        com_m: (P, 3) nominal centres of mass, in the body frame.
        inertia_c: (P, 3, 3) rotational inertia about the part's CoM, in the body frame.
        component_rotation: (P, 3, 3) orientation of the component's own frame in the body frame.
        link_rotation: (P, 3, 3) orientation of the part's link frame in the body frame.
    """

    n_bodies: int
    names: tuple[str, ...]
    components: tuple[str, ...]
    body: np.ndarray
    mass_kg: np.ndarray
    com_m: np.ndarray
    inertia_c: np.ndarray
    component_rotation: np.ndarray
    link_rotation: np.ndarray
    head: RobotModel | None = None

    def __post_init__(self):
        freeze_fields(self)

    def without_model(self) -> "InertialBasis":
        """The same parts without the Pinocchio model: plain arrays, cheap to pickle."""
        return replace(self, head=None)

    def part_index(self, name: str) -> int:
        return self.names.index(name)

    def parts_of(self, component: str) -> np.ndarray:
        return np.array([i for i, c in enumerate(self.components) if c == component], dtype=int)

    def dynamic_parameters(self, mass_scale=None, com_offset_m=None, assembly_offset_m=None) -> np.ndarray:
        """Stacked dynamic parameters of the moving bodies for N designs, (N, 10·n_bodies).

        Args:
            mass_scale: (N, P) factor on each part's mass (shape kept), default 1.
            com_offset_m: (N, P, 3) shift of each part's CoM in its component frame, default 0.
            assembly_offset_m: (N, P, 3) shift of each part within its link, default 0.
        """
        P = len(self.names)
        n = _rows(mass_scale, com_offset_m, assembly_offset_m)
        s = np.ones((n, P)) if mass_scale is None else np.asarray(mass_scale, float).reshape(n, P)
        c = np.broadcast_to(self.com_m, (n, P, 3)).copy()
        if com_offset_m is not None:
            c += (self.component_rotation @ np.asarray(com_offset_m, float).reshape(n, P, 3, 1))[..., 0]
        if assembly_offset_m is not None:
            c += (self.link_rotation @ np.asarray(assembly_offset_m, float).reshape(n, P, 3, 1))[..., 0]
        m = s * self.mass_kg
        # Inertia about the body origin: I_c (scaled with the mass) + m (|c|^2 E - c c^T), its
        # six entries in Pinocchio's order.
        part = np.empty((n, P, 10))
        part[..., 0] = m
        part[..., 1:4] = m[..., None] * c
        c2 = np.einsum("npi,npi->np", c, c)
        for k, (i, j) in enumerate(_SYM):
            part[..., 4 + k] = s * self.inertia_c[:, i, j] + m * ((c2 if i == j else 0.0) - c[..., i] * c[..., j])
        # Sum the parts on each moving body: (B, P) one-hot x (N, P, 10).
        onehot = np.zeros((self.n_bodies, P))
        moving = self.body > 0
        onehot[self.body[moving] - 1, np.flatnonzero(moving)] = 1.0
        return (onehot @ part).reshape(n, -1)

    def total_mass_kg(self, mass_scale=None) -> np.ndarray:
        """(N,) total mass, every part including those on the fixed base."""
        if mass_scale is None:
            return np.array([self.mass_kg.sum()])
        return np.asarray(mass_scale, float) @ self.mass_kg

    def nominal_parameters(self) -> np.ndarray:
        """(10·n_bodies,) the model's own dynamic parameters."""
        m = self.head.model
        return np.concatenate([m.inertias[i].toDynamicParameters() for i in range(1, m.njoints)])


def _rows(*arrays) -> int:
    for a in arrays:
        if a is not None:
            return int(np.shape(a)[0])
    return 1


def build_inertial_basis(design, head: RobotModel | None = None, rtol: float = 1e-9) -> InertialBasis:
    """The parts of ``design`` in the frames of the Pinocchio bodies they ride on (of a
    :class:`~headdesign.design.UrdfDesign`: its links with mass, each a part of its own name,
    its CoM offsets in the link frame).

    Raises:
        AssertionError: if the parts do not add up to the model's body inertias (the URDF and
            the assembly disagree; a bug, not bad input).
    """
    head = head or build_head_model(design)
    model = head.model
    rows = []
    if isinstance(design, UrdfDesign):
        # What a URDF has: one part per link with mass (name and component: the link's), its
        # CoM offsets in the link frame.
        for name, link in design.links.items():
            fid = model.getFrameId(name, pin.FrameType.BODY)
            if fid >= model.nframes:
                raise AssertionError(f"link {name!r} is not a frame of the model")
            frame = model.frames[fid]
            jMl = frame.placement
            Y = jMl.act(pin.Inertia(link.mass_kg, np.array(link.com_m), np.array(link.inertia_kgm2)))
            rows.append((name, name, int(frame.parentJoint), float(Y.mass), np.array(Y.lever), np.array(Y.inertia),
                         np.array(jMl.rotation), np.array(jMl.rotation)))
    else:
        for part in build_assembly(design).parts:
            fid = model.getFrameId(part.link)
            if fid >= model.nframes:
                raise AssertionError(f"link {part.link!r} of part {part.name!r} is not a frame of the model")
            frame = model.frames[fid]
            jMl = frame.placement
            Y = jMl.act(part.inertia)
            rows.append((part.name, part.component, int(frame.parentJoint), float(Y.mass), np.array(Y.lever), np.array(Y.inertia),
                         jMl.rotation @ part.placement.rotation, np.array(jMl.rotation)))
    names, comps, body, mass, com, Ic, Rc, Rl = zip(*rows)
    basis = InertialBasis(model.njoints - 1, names, comps, np.array(body), np.array(mass), np.array(com), np.array(Ic), np.array(Rc), np.array(Rl), head)
    got, want = basis.dynamic_parameters()[0], basis.nominal_parameters()
    if not np.allclose(got, want, rtol=rtol, atol=rtol * max(1.0, float(np.abs(want).max()))):
        raise AssertionError(f"parts of {design.name!r} do not add up to the model's body inertias: {np.abs(got - want).max():.3g}")
    return basis


def set_dynamic_parameters(head: RobotModel, params: np.ndarray) -> None:
    """Write stacked dynamic parameters into the model's body inertias (for the RNEA check)."""
    for i in range(1, head.model.njoints):
        head.model.inertias[i] = pin.Inertia.FromDynamicParameters(np.asarray(params[10 * (i - 1): 10 * i], float))
