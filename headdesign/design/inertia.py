"""Mass properties: solids, their composition (Pinocchio's ``pin.Inertia`` algebra), checks.

A component's mass is described by *solids* (:meth:`headdesign.design.components.Component.solids`):
uniform boxes in the component's own frame (origin at the centre of its bounding box), each
carrying its share of the mass. A solid box can be cut by a plane exactly, which is how the
load is split into the upper and lower parts of the paper's Fig. 4. A component with an
explicit inertia tensor is a single, uncuttable lump at its centre of mass.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .._frozen import freeze_fields
from ..errors import InertiaError


@dataclass(frozen=True)
class Solid:
    """A uniform box, or an explicit lump when ``lump_inertia`` is given.

    Attributes:
        center_m: Box centre (or the lump's CoM), in the owner's frame, in m.
        size_m: Box edges (x, y, z), in m (for a lump, the visual envelope).
        mass_kg: Mass, in kg.
        rotation: 3x3 rotation of the box in the owner's frame.
        lump_inertia: 3x3 inertia about the CoM in the owner's frame, for an explicit lump.
    """

    center_m: np.ndarray
    size_m: np.ndarray
    mass_kg: float
    rotation: np.ndarray
    lump_inertia: np.ndarray | None = None

    def __post_init__(self):
        freeze_fields(self)

    def inertia(self) -> pin.Inertia:
        """Spatial inertia in the owner's frame."""
        if self.lump_inertia is not None:
            return pin.Inertia(self.mass_kg, self.center_m, self.lump_inertia)
        local = pin.Inertia.FromBox(self.mass_kg, *self.size_m)
        return pin.SE3(self.rotation, self.center_m).act(local)

    def moved(self, placement: pin.SE3) -> "Solid":
        """The same solid expressed in the parent frame of ``placement``."""
        R = placement.rotation
        lump = None if self.lump_inertia is None else R @ self.lump_inertia @ R.T
        return Solid(placement.act(self.center_m), self.size_m, self.mass_kg, R @ self.rotation, lump)

    def corners(self) -> np.ndarray:
        """The 8 corners of the box, (8, 3), in the owner's frame."""
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
        return self.center_m + (signs * (self.size_m / 2)) @ self.rotation.T


def compose(solids) -> pin.Inertia:
    """Sum of the solids' spatial inertias (``Y_a + Y_b``), in their common frame."""
    total = pin.Inertia.Zero()
    for s in solids:
        total = total + s.inertia()
    return total


def check_inertia_tensor(I: np.ndarray, field_name: str = "inertia", file=None, rtol: float = 1e-9) -> None:
    """Raise :class:`InertiaError` unless ``I`` is a physical inertia tensor about a CoM.

    Physical: finite, symmetric, positive definite, and the pseudo-inertia of a body with this
    rotational inertia positive semi-definite (``pin.PseudoInertia``: Wensing, Kim and Slotine
    2018), which is the triangle inequality of the principal moments (each at most the sum of
    the other two, to ``rtol``). The message says which of these fails.
    """
    I = np.asarray(I, dtype=float)
    if I.shape != (3, 3) or not np.all(np.isfinite(I)):
        raise InertiaError(file, field_name, "must be a finite 3x3 tensor")
    scale = max(np.max(np.abs(I)), 1e-300)
    if not np.allclose(I, I.T, rtol=0, atol=rtol * scale):
        raise InertiaError(file, field_name, "tensor is not symmetric")
    ev = np.linalg.eigvalsh(I)
    if ev[0] <= 0:
        raise InertiaError(file, field_name, f"not positive definite (principal moments {ev.tolist()} kg·m^2)")
    pseudo = pin.PseudoInertia.FromInertia(pin.Inertia(1.0, np.zeros(3), (I + I.T) / 2)).toMatrix()
    if np.linalg.eigvalsh(pseudo)[0] < -rtol * scale:
        k = int(np.argmax(ev - (ev.sum() - ev)))
        raise InertiaError(
            file, field_name,
            f"principal moments {ev.tolist()} kg·m^2 break the triangle inequality ({ev[k]:.4g} > {ev.sum() - ev[k]:.4g}): "
            "no mass distribution has them",
        )


def check_spatial_inertia(Y: pin.Inertia, name: str, file=None) -> None:
    """Validate a composed link inertia: mass > 0 and a physical tensor about its CoM."""
    if not (Y.mass > 0 and np.isfinite(Y.mass)):
        raise InertiaError(file, name, f"mass must be > 0, got {Y.mass}")
    check_inertia_tensor(Y.inertia, field_name=name, file=file)


def split_by_plane(solids, normal, offset: float = 0.0):
    """Cut uniform solids by the plane ``normal·x = offset`` (in their frame).

    Returns:
        (above, below): lists of solids on the positive and negative side. A uniform box is
        cut exactly when the plane is parallel to one of its faces; otherwise, and for
        explicit lumps, the whole solid goes to the side of its centre.
    """
    n = np.asarray(normal, dtype=float)
    n = n / np.linalg.norm(n)
    above, below = [], []
    for s in solids:
        local_n = s.rotation.T @ n
        axis = int(np.argmax(np.abs(local_n)))
        d = float(n @ s.center_m - offset)
        if s.lump_inertia is None and abs(abs(local_n[axis]) - 1) < 1e-12 and abs(d) < s.size_m[axis] / 2:
            half = s.size_m[axis] / 2
            sign = np.sign(local_n[axis])
            # Extent of the box along n: [d - half, d + half]; cut at 0.
            for lo, hi, out in ((0.0, d + half, above), (d - half, 0.0, below)):
                length = hi - lo
                if length <= 0:
                    continue
                size = s.size_m.copy()
                size[axis] = length
                mid_along_n = (lo + hi) / 2 - d  # offset of the piece's centre from the box centre
                local_shift = np.zeros(3)
                local_shift[axis] = sign * mid_along_n
                out.append(Solid(s.center_m + s.rotation @ local_shift, size, s.mass_kg * length / s.size_m[axis], s.rotation))
        else:
            (above if d >= 0 else below).append(s)
    return above, below
