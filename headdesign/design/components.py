"""The catalogue's components: rigid parts with their mass properties and shapes (Sec. 3).

Each component frame has its origin at the centre of the component's bounding box, x forward,
y left, z up in its upright pose. SI units (m, kg, kg·m²); ``range_deg`` is converted to rad
where the file is read (:mod:`headdesign.design.design_file`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..errors import DesignError
from ._validate import check_finite, check_positive
from .inertia import Solid, check_inertia_tensor

if TYPE_CHECKING:
    from .mesh import MeshShape

COMPONENTS = (
    "camera",
    "servo",
    "pose_module",
    "transmission_frame",
    "braced_frame",
    "calibration_object",
    "base",
)
"""The catalogue of Sec. 3: every design file's catalogue holds exactly these."""


@dataclass(frozen=True)
class Component:
    """A rigid part with its mass properties.

    The mass properties are either those of a uniform solid of the part's shape
    (``density_kg_m3`` given: the density checks that the stated mass fits in the shape) or an
    explicit inertia tensor about the centre of mass (``inertia_kgm2`` given, e.g. from CAD).
    A part whose shape is a mesh or STEP file (``mesh``) is a uniform solid of that shape: its
    centre of mass and the shape of its inertia are the mesh's (trimesh; STEP through OCP), its
    mass the stated ``mass_kg`` (which the density, when given, bounds); its ``size_m`` is the
    box the assembly stacks it by, which must hold the placed mesh.

    Attributes:
        name: Catalogue key (``camera``, ``servo`` ...).
        mass_kg: Mass, in kg.
        size_m: Bounding box (x, y, z) in the component's own frame, in m. x is forward (along
            the optical axis), y to the left, z up, with the part in its upright pose.
        source: Where the numbers come from (a datasheet, a measurement, or "assumed ...").
        density_kg_m3: Material density, in kg/m^3, or None when ``inertia_kgm2`` is given.
        inertia_kgm2: (Ixx, Iyy, Izz, Ixy, Ixz, Iyz) about the centre of mass, in kg·m^2.
        com_m: Centre of mass relative to the centre of the bounding box, in m (a mesh part's
            is the mesh's).
        mesh: The part's shape from a file (:class:`~headdesign.design.mesh.MeshShape`, placed in
            the part frame, in m), or None for a box-built part.
    """

    name: str
    mass_kg: float
    size_m: tuple[float, float, float]
    source: str
    density_kg_m3: float | None = None
    inertia_kgm2: tuple[float, float, float, float, float, float] | None = None
    com_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    mesh: MeshShape | None = None

    def __post_init__(self):
        check_positive("mass_kg", self.mass_kg)
        if self.mesh is not None:
            self._check_mesh()
            return
        for i, s in enumerate(self.size_m):
            check_positive(f"size_m[{i}]", s)
        for i, c in enumerate(self.com_m):
            check_finite(f"com_m[{i}]", c)
            if abs(c) > self.size_m[i] / 2 + 1e-12:
                raise DesignError(None, f"com_m[{i}]", f"centre of mass {c} m lies outside the part's box (half-size {self.size_m[i] / 2} m)")
        self._check_source()
        if (self.density_kg_m3 is None) == (self.inertia_kgm2 is None):
            raise DesignError(None, "density_kg_m3", "give exactly one of density_kg_m3 (uniform solid) or inertia_kgm2 (explicit tensor about the CoM)")
        if self.density_kg_m3 is not None:
            check_positive("density_kg_m3", self.density_kg_m3)
            solid = self.density_kg_m3 * self.solid_volume_m3()
            if self.mass_kg > solid * (1 + 1e-9):
                raise DesignError(
                    None,
                    "mass_kg",
                    f"{self.mass_kg:.6g} kg is more than a solid part of this shape at {self.density_kg_m3:g} kg/m^3 ({solid:.6g} kg)",
                )
        if self.inertia_kgm2 is not None:
            for i, v in enumerate(self.inertia_kgm2):
                check_finite(f"inertia_kgm2[{i}]", v)
            check_inertia_tensor(self.inertia_matrix(), field_name="inertia_kgm2")

    def _check_source(self) -> None:
        if not self.source.strip():
            raise DesignError(None, "source", "say where the mass properties come from (a datasheet, a measurement, or 'assumed ...')")

    def _check_mesh(self) -> None:
        """The checks of a mesh part: its box holds the mesh, the stated mass fits in a solid of
        the mesh's volume at the density, the CoM is the mesh's, no second inertia."""
        mesh = self.mesh
        self._check_source()
        if self.inertia_kgm2 is not None:
            raise DesignError(None, "inertia_kgm2", "the mesh gives the inertia; give mass_kg or density_kg_m3, not a tensor")
        half = np.asarray(self.size_m, dtype=float) / 2
        for i in range(3):
            check_positive(f"size_m[{i}]", self.size_m[i])
            lo, hi = float(mesh.bounds_m[0][i]), float(mesh.bounds_m[1][i])
            if lo < -half[i] - 1e-9 or hi > half[i] + 1e-9:
                raise DesignError(
                    None, "mesh",
                    f"the placed mesh spans {lo * 1e3:.3f}..{hi * 1e3:.3f} mm along {'xyz'[i]}, outside the part's box size_m "
                    f"(+-{half[i] * 1e3:.3f} mm): check mesh_unit and the placement, or give the part's size_m",
                )
        if not np.allclose(self.com_m, mesh.com_m, rtol=0, atol=1e-12):
            raise DesignError(None, "com_m", "the mesh gives the centre of mass; a mesh part takes no com_m")
        if self.density_kg_m3 is not None:
            check_positive("density_kg_m3", self.density_kg_m3)
            solid = self.density_kg_m3 * mesh.volume_m3
            if self.mass_kg > solid * (1 + 1e-9):
                raise DesignError(
                    None, "mass_kg",
                    f"{self.mass_kg:.6g} kg is more than the solid mesh at {self.density_kg_m3:g} kg/m^3 ({solid:.6g} kg)",
                )
        check_inertia_tensor(mesh.inertia_kgm2(self.mass_kg), field_name="mesh")

    def solid_volume_m3(self) -> float:
        """Volume of solid material in the part's shape (a full box here; a mesh's volume), in m^3."""
        if self.mesh is not None:
            return float(self.mesh.volume_m3)
        return float(np.prod(self.size_m))

    def inertia_matrix(self) -> np.ndarray | None:
        """Explicit 3x3 inertia about the CoM, in kg·m^2, or None for a uniform solid."""
        if self.inertia_kgm2 is None:
            return None
        ixx, iyy, izz, ixy, ixz, iyz = self.inertia_kgm2
        return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]], dtype=float)

    def boxes(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """The part's shape as boxes ``(centre, edges)`` in its own frame, in m: here its
        bounding box; shaped parts (the frames) override this."""
        return [(np.zeros(3), np.asarray(self.size_m, dtype=float))]

    def solids(self) -> list[Solid]:
        """The part's mass as solids in its own frame (origin at its box centre).

        A uniform solid shares its mass among :meth:`boxes` by volume; an explicit tensor is
        one uncuttable lump at the centre of mass."""
        I3 = np.eye(3)
        size = np.asarray(self.size_m, dtype=float)
        com = np.asarray(self.com_m, dtype=float)
        m = self.mass_kg
        if self.mesh is not None:
            # A uniform solid of the mesh's shape, one lump at its centre of volume.
            return [Solid(com, size, m, I3, self.mesh.inertia_kgm2(m))]
        if self.inertia_kgm2 is not None:
            return [Solid(com, size, m, I3, self.inertia_matrix())]
        boxes = self.boxes()
        volumes = np.array([np.prod(s) for _, s in boxes])
        masses = m * volumes / volumes.sum()
        solids = [Solid(c.astype(float), s.astype(float), float(mi), I3) for (c, s), mi in zip(boxes, masses)]
        if np.any(com != 0):
            # A stated CoM offset (fasteners, bearing housings ...) shifts the uniform solids
            # rigidly: the tensor about the CoM stays that of the shape.
            shift = com - sum(s.mass_kg * s.center_m for s in solids) / m
            solids = [Solid(s.center_m + shift, s.size_m, s.mass_kg, s.rotation) for s in solids]
        return solids


@dataclass(frozen=True)
class Camera(Component):
    """RGB camera. ``optical_center_m``: optical centre relative to the box centre, in m."""

    optical_center_m: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self):
        super().__post_init__()
        for i, c in enumerate(self.optical_center_m):
            check_finite(f"optical_center_m[{i}]", c)


@dataclass(frozen=True)
class Servo(Component):
    """Bus servo (the HT-S-4315). The output shaft is at the centre of the box's top face.

    Attributes:
        model: Servo model name.
        stall_torque_Nm: Stall torque at the supply voltage, in N·m (URDF effort limit).
        no_load_speed_rad_s: No-load output speed, in rad/s (URDF velocity limit).
        range_rad: Mechanical/encoder range of the output, (lower, upper) in rad.
        encoder_counts: Encoder counts per output revolution.
    """

    model: str = "HT-S-4315"
    stall_torque_Nm: float = math.nan
    no_load_speed_rad_s: float = math.nan
    range_rad: tuple[float, float] = (-math.pi, math.pi)
    encoder_counts: int = 16384

    def __post_init__(self):
        super().__post_init__()
        check_positive("stall_torque_Nm", self.stall_torque_Nm)
        check_positive("no_load_speed_rad_s", self.no_load_speed_rad_s)
        lo, hi = self.range_rad
        check_finite("range_deg[0]", lo)
        check_finite("range_deg[1]", hi)
        if not lo < hi:
            raise DesignError(None, "range_deg", f"lower {math.degrees(lo):g} deg must be below upper {math.degrees(hi):g} deg")
        if self.encoder_counts < 2:
            raise DesignError(None, "encoder_counts", f"must be >= 2, got {self.encoder_counts}")

    @property
    def resolution_rad(self) -> float:
        """One encoder count, in rad (14 bits: 360/16384 deg = 0.022 deg, the paper's band)."""
        return 2 * math.pi / self.encoder_counts


@dataclass(frozen=True)
class PoseModule(Component):
    """Pose adjustment module (screw + worm stages). ``travel_m``: +- travel per axis, in m."""

    travel_m: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self):
        super().__post_init__()
        for i, t in enumerate(self.travel_m):
            check_finite(f"travel_m[{i}]", t)
            if t < 0:
                raise DesignError(None, f"travel_m[{i}]", f"must be >= 0, got {t}")


@dataclass(frozen=True)
class TransmissionFrame(Component):
    """Rectangular ring in the y-z plane; ``size_m`` is its outer box, bars ``bar_thickness_m``
    thick (in y and z) and ``size_m[0]`` deep (in x). Its bottom is the top face of the
    bottom bar, where the upright pan servos stand."""

    bar_thickness_m: float = math.nan

    def __post_init__(self):
        check_positive("bar_thickness_m", self.bar_thickness_m)
        t = self.bar_thickness_m
        if 2 * t >= min(self.size_m[1], self.size_m[2]):
            raise DesignError(None, "bar_thickness_m", f"{t} m bars leave no opening in a {self.size_m[1]} x {self.size_m[2]} m frame")
        super().__post_init__()

    @property
    def inner_height_m(self) -> float:
        return self.size_m[2] - 2 * self.bar_thickness_m

    @property
    def inner_width_m(self) -> float:
        return self.size_m[1] - 2 * self.bar_thickness_m

    def solid_volume_m3(self) -> float:
        x, y, z = self.size_m
        return x * (y * z - self.inner_width_m * self.inner_height_m)

    def boxes(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """Bottom and top bars (full width), then the left and right bars between them."""
        x, y, z = np.asarray(self.size_m, dtype=float)
        t = self.bar_thickness_m
        return [
            (np.array([0, 0, -(z - t) / 2]), np.array([x, y, t])),
            (np.array([0, 0, (z - t) / 2]), np.array([x, y, t])),
            (np.array([0, (y - t) / 2, 0]), np.array([x, t, z - 2 * t])),
            (np.array([0, -(y - t) / 2, 0]), np.array([x, t, z - 2 * t])),
        ]


@dataclass(frozen=True)
class BracedFrame(Component):
    """L-shaped bracket: a vertical plate on a foot, both ``thickness_m`` thick.
    ``size_m`` is its bounding box (x depth, y foot length, z height)."""

    thickness_m: float = math.nan

    def __post_init__(self):
        check_positive("thickness_m", self.thickness_m)
        if self.thickness_m >= min(self.size_m[1], self.size_m[2]):
            raise DesignError(None, "thickness_m", f"{self.thickness_m} m is not thinner than the bracket ({self.size_m})")
        super().__post_init__()

    def solid_volume_m3(self) -> float:
        x, y, z = self.size_m
        t = self.thickness_m
        return x * (t * z + (y - t) * t)

    def boxes(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """The vertical plate at the -y end of the box, the foot along +y on the ground."""
        x, y, z = np.asarray(self.size_m, dtype=float)
        t = self.thickness_m
        return [
            (np.array([0, -(y - t) / 2, 0]), np.array([x, t, z])),
            (np.array([0, t / 2, -(z - t) / 2]), np.array([x, y - t, t])),
        ]


@dataclass(frozen=True)
class Catalogue:
    """The components of Sec. 3, one of each kind (mirrored parts share an entry)."""

    camera: Camera
    servo: Servo
    pose_module: PoseModule
    transmission_frame: TransmissionFrame
    braced_frame: BracedFrame
    calibration_object: Component
    base: Component


COMPONENT_CLASSES = {
    "camera": Camera,
    "servo": Servo,
    "pose_module": PoseModule,
    "transmission_frame": TransmissionFrame,
    "braced_frame": BracedFrame,
    "calibration_object": Component,
    "base": Component,
}
"""The dataclass of each catalogue key."""
