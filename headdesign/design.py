"""The design description: components, layout, assembly principle and joint limits.

This is the only module that knows the TOML field names. A design file names a component
catalogue (a second TOML file, shared by designs so that two assemblies of the same parts
differ only by their arrangement) and may override single catalogue fields.

Everything is SI inside (m, kg, s, rad, N·m). The one conversion at this edge: angles in the
files are in degrees (``range_deg``), because that is how engineers and the paper state them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from ._toml import Reader, read_toml
from .errors import DesignError, InputError

SCHEMA_VERSION = 1

PRINCIPLES = ("center_symmetric", "low_cog")
"""Assembly principles: the BBCPD's symmetric distribution about the frame centre (Fig. 3-4),
or the classical symmetric low centre of gravity (Fig. 11)."""

JOINTS = ("tilt", "left_pan", "right_pan")
"""Joint names, in the order of the Pinocchio configuration vector."""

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


# --------------------------------------------------------------------------------------------
# Components
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Component:
    """A rigid part with its mass properties.

    The mass properties are either those of a uniform solid of the part's shape
    (``density_kg_m3`` given: the density checks that the stated mass fits in the shape) or an
    explicit inertia tensor about the centre of mass (``inertia_kgm2`` given, e.g. from CAD).

    Attributes:
        name: Catalogue key (``camera``, ``servo`` ...).
        mass_kg: Mass, in kg.
        size_m: Bounding box (x, y, z) in the component's own frame, in m. x is forward (along
            the optical axis), y to the left, z up, with the part in its upright pose.
        source: Where the numbers come from (a datasheet, a measurement, or "assumed ...").
        density_kg_m3: Material density, in kg/m^3, or None when ``inertia_kgm2`` is given.
        inertia_kgm2: (Ixx, Iyy, Izz, Ixy, Ixz, Iyz) about the centre of mass, in kg·m^2.
        com_m: Centre of mass relative to the centre of the bounding box, in m.
    """

    name: str
    mass_kg: float
    size_m: tuple[float, float, float]
    source: str
    density_kg_m3: float | None = None
    inertia_kgm2: tuple[float, float, float, float, float, float] | None = None
    com_m: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self):
        _check_positive("mass_kg", self.mass_kg)
        for i, s in enumerate(self.size_m):
            _check_positive(f"size_m[{i}]", s)
        for i, c in enumerate(self.com_m):
            _check_finite(f"com_m[{i}]", c)
            if abs(c) > self.size_m[i] / 2 + 1e-12:
                raise DesignError(None, f"com_m[{i}]", f"centre of mass {c} m lies outside the part's box (half-size {self.size_m[i] / 2} m)")
        if not self.source.strip():
            raise DesignError(None, "source", "say where the mass properties come from (a datasheet, a measurement, or 'assumed ...')")
        if (self.density_kg_m3 is None) == (self.inertia_kgm2 is None):
            raise DesignError(None, "density_kg_m3", "give exactly one of density_kg_m3 (uniform solid) or inertia_kgm2 (explicit tensor about the CoM)")
        if self.density_kg_m3 is not None:
            _check_positive("density_kg_m3", self.density_kg_m3)
            solid = self.density_kg_m3 * self.solid_volume_m3()
            if self.mass_kg > solid * (1 + 1e-9):
                raise DesignError(
                    None,
                    "mass_kg",
                    f"{self.mass_kg:.6g} kg is more than a solid part of this shape at {self.density_kg_m3:g} kg/m^3 ({solid:.6g} kg)",
                )
        if self.inertia_kgm2 is not None:
            for i, v in enumerate(self.inertia_kgm2):
                _check_finite(f"inertia_kgm2[{i}]", v)
            from .inertia import check_inertia_tensor

            check_inertia_tensor(self.inertia_matrix(), field_name="inertia_kgm2")

    def solid_volume_m3(self) -> float:
        """Volume of solid material in the part's shape (a full box here), in m^3."""
        return float(np.prod(self.size_m))

    def inertia_matrix(self) -> np.ndarray | None:
        """Explicit 3x3 inertia about the CoM, in kg·m^2, or None for a uniform solid."""
        if self.inertia_kgm2 is None:
            return None
        ixx, iyy, izz, ixy, ixz, iyz = self.inertia_kgm2
        return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]], dtype=float)


@dataclass(frozen=True)
class Camera(Component):
    """RGB camera. ``optical_center_m``: optical centre relative to the box centre, in m."""

    optical_center_m: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self):
        super().__post_init__()
        for i, c in enumerate(self.optical_center_m):
            _check_finite(f"optical_center_m[{i}]", c)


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
        _check_positive("stall_torque_Nm", self.stall_torque_Nm)
        _check_positive("no_load_speed_rad_s", self.no_load_speed_rad_s)
        lo, hi = self.range_rad
        _check_finite("range_deg[0]", lo)
        _check_finite("range_deg[1]", hi)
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
            _check_finite(f"travel_m[{i}]", t)
            if t < 0:
                raise DesignError(None, f"travel_m[{i}]", f"must be >= 0, got {t}")


@dataclass(frozen=True)
class TransmissionFrame(Component):
    """Rectangular ring in the y-z plane; ``size_m`` is its outer box, bars ``bar_thickness_m``
    thick (in y and z) and ``size_m[0]`` deep (in x). Its bottom is the top face of the
    bottom bar, where the upright pan servos stand."""

    bar_thickness_m: float = math.nan

    def __post_init__(self):
        _check_positive("bar_thickness_m", self.bar_thickness_m)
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


@dataclass(frozen=True)
class BracedFrame(Component):
    """L-shaped bracket: a vertical plate on a foot, both ``thickness_m`` thick.
    ``size_m`` is its bounding box (x depth, y foot length, z height)."""

    thickness_m: float = math.nan

    def __post_init__(self):
        _check_positive("thickness_m", self.thickness_m)
        if self.thickness_m >= min(self.size_m[1], self.size_m[2]):
            raise DesignError(None, "thickness_m", f"{self.thickness_m} m is not thinner than the bracket ({self.size_m})")
        super().__post_init__()

    def solid_volume_m3(self) -> float:
        x, y, z = self.size_m
        t = self.thickness_m
        return x * (t * z + (y - t) * t)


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


_COMPONENT_CLASS = {
    "camera": Camera,
    "servo": Servo,
    "pose_module": PoseModule,
    "transmission_frame": TransmissionFrame,
    "braced_frame": BracedFrame,
    "calibration_object": Component,
    "base": Component,
}


# --------------------------------------------------------------------------------------------
# Layout and joints
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Layout:
    """Where the components sit (Sec. 3). Lengths in m.

    Attributes:
        pan_offset_m: Each pan axis from the centre of the transmission frame (paper: 64 mm).
        tilt_axis_height_m: Tilt shaft above the bottom of the transmission frame (paper: 180 mm).
        optical_center_height_m: Optical centres above the bottom of the frame; the pose modules
            take up the difference to the stack height within their travel. Defaults to
            ``tilt_axis_height_m``: the tilt shaft passes through both optical centres.
        tilt_axis_above_base_m: Tilt shaft above the top face of the base.
        calibration_distance_m: Calibration rings in front of the tilt axis, along x.
    """

    pan_offset_m: float = 0.064
    tilt_axis_height_m: float = 0.180
    optical_center_height_given_m: float | None = None
    tilt_axis_above_base_m: float = 0.32
    calibration_distance_m: float = 0.25

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if v is not None:
                _check_positive(f.name.replace("_given", ""), v)

    @property
    def optical_center_height_m(self) -> float:
        """The given optical-centre height, or the tilt shaft's when none is given (so that a
        fit or sweep moving the shaft moves the optical centres with it)."""
        return self.tilt_axis_height_m if self.optical_center_height_given_m is None else self.optical_center_height_given_m


@dataclass(frozen=True)
class JointLimits:
    """Range of one joint, in rad. Effort and velocity limits come from the servo."""

    lower_rad: float
    upper_rad: float

    def __post_init__(self):
        _check_finite("range_deg[0]", self.lower_rad)
        _check_finite("range_deg[1]", self.upper_rad)
        if not self.lower_rad < self.upper_rad:
            raise DesignError(None, "range_deg", f"lower {math.degrees(self.lower_rad):g} deg must be below upper {math.degrees(self.upper_rad):g} deg")


DEFAULT_JOINT_RANGE_DEG = {"tilt": (-100.0, 100.0), "left_pan": (-60.0, 60.0), "right_pan": (-60.0, 60.0)}


@dataclass(frozen=True)
class Design:
    """A complete head design.

    Attributes:
        name: Short name, also the URDF's robot name and file stem.
        principle: ``center_symmetric`` or ``low_cog``.
        catalogue: The components.
        layout: Where they sit.
        joints: Limits of ``tilt``, ``left_pan``, ``right_pan``.
        description: Free text.
        source_file: The file it was loaded from (for error messages), or None.
    """

    name: str
    principle: str
    catalogue: Catalogue
    layout: Layout
    joints: dict[str, JointLimits]
    description: str = ""
    source_file: str | None = field(default=None, compare=False)

    def __post_init__(self):
        if self.principle not in PRINCIPLES:
            raise DesignError(self.source_file, "assembly.principle", f"unknown assembly {self.principle!r}; expected one of {', '.join(PRINCIPLES)}")
        if not self.name or not all(c.isalnum() or c in "_-" for c in self.name):
            raise DesignError(self.source_file, "name", f"{self.name!r} must be non-empty letters, digits, '_' or '-' (it names the URDF file)")
        servo = self.catalogue.servo
        for j in JOINTS:
            if j not in self.joints:
                raise DesignError(self.source_file, f"joints.{j}", "missing")
            lim = self.joints[j]
            if lim.lower_rad < servo.range_rad[0] - 1e-12 or lim.upper_rad > servo.range_rad[1] + 1e-12:
                raise DesignError(
                    self.source_file,
                    f"joints.{j}.range_deg",
                    f"[{math.degrees(lim.lower_rad):g}, {math.degrees(lim.upper_rad):g}] deg exceeds the {servo.model} range "
                    f"[{math.degrees(servo.range_rad[0]):g}, {math.degrees(servo.range_rad[1]):g}] deg",
                )
        # The geometry checks need the placed parts; they live with the assembly.
        from .assembly import check_layout

        check_layout(self)

    # -- parameter access by dotted path (used by fits and sweeps) ---------------------------
    def get(self, path: str) -> float:
        """Value of a numeric field by dotted path, e.g. ``catalogue.camera.mass_kg`` or
        ``catalogue.transmission_frame.com_m[2]``."""
        obj: Any = self
        for part, index in _split_path(path):
            obj = getattr(obj, part) if not isinstance(obj, dict) else obj[part]
            if index is not None:
                obj = obj[index]
        return float(obj)

    def with_values(self, values: dict[str, float]) -> "Design":
        """A copy with the fields at the given dotted paths replaced (validated again)."""
        out = self
        for path, value in values.items():
            out = _set_path(out, list(_split_path(path)), value, path)
        return out


def _split_path(path: str):
    for part in path.split("."):
        if part.endswith("]") and "[" in part:
            name, idx = part[:-1].split("[")
            yield name, int(idx)
        else:
            yield part, None


def _set_path(obj, parts, value, full):
    (name, index), rest = parts[0], parts[1:]
    if isinstance(obj, dict):
        if name not in obj:
            raise DesignError(None, full, "no such field")
        child = obj[name]
    else:
        if not hasattr(obj, name):
            raise DesignError(None, full, "no such field")
        child = getattr(obj, name)
    if rest:
        new_child = _set_path(child, rest, value, full)
    elif index is not None:
        seq = list(child)
        seq[index] = float(value)
        new_child = tuple(seq)
    else:
        new_child = type(child)(value) if isinstance(child, (int, float)) and not isinstance(child, bool) else value
    if isinstance(obj, dict):
        return {**obj, name: new_child}
    try:
        return replace(obj, **{name: new_child})
    except InputError as e:
        raise DesignError(getattr(obj, "source_file", None), full, e.reason) from None


# --------------------------------------------------------------------------------------------
# Loading
# --------------------------------------------------------------------------------------------
def load_design(path: str | Path) -> Design:
    """Load and validate a design file.

    Raises:
        DesignError: naming the file, the field and the reason, for any malformed or
            physically impossible input.
    """
    path = Path(path)
    doc = read_toml(path)
    r = Reader(path, doc)
    r.allow({"schema_version", "name", "description", "catalogue", "assembly", "layout", "joints"})
    version = r.int("schema_version")
    if version != SCHEMA_VERSION:
        raise DesignError(path, "schema_version", f"unsupported version {version}; this headdesign reads {SCHEMA_VERSION}")
    name = r.str("name")
    description = r.str("description", default="")

    # The catalogue: a file name, a table {file = ..., <component> = {overrides}}, or inline tables.
    cat_ref = doc.get("catalogue")
    overrides: dict[str, dict] = {}
    if isinstance(cat_ref, dict) and "file" in cat_ref:
        overrides = {k: v for k, v in cat_ref.items() if k != "file"}
        cat_ref, ref_field = cat_ref["file"], "catalogue.file"
    else:
        ref_field = "catalogue"
    if isinstance(cat_ref, str):
        cat_path = (path.parent / cat_ref).resolve()
        if not cat_path.is_file():
            raise DesignError(path, ref_field, f"catalogue file {cat_ref!r} not found (looked for {cat_path})")
        cat_doc, cat_file, cat_prefix = read_toml(cat_path), cat_path, ""
        cat_reader = Reader(cat_path, cat_doc)
        cat_reader.allow({"schema_version", *COMPONENTS})
        if cat_reader.int("schema_version") != SCHEMA_VERSION:
            raise DesignError(cat_path, "schema_version", f"unsupported version; this headdesign reads {SCHEMA_VERSION}")
    elif isinstance(cat_ref, dict):
        cat_doc, cat_file, cat_prefix = cat_ref, path, "catalogue."
        Reader(path, cat_doc, "catalogue.").allow(set(COMPONENTS))
    else:
        raise DesignError(path, ref_field, "missing: name a catalogue file (catalogue = \"catalogue.toml\") or give [catalogue.<component>] tables")
    for comp in overrides:
        if comp not in COMPONENTS:
            raise DesignError(path, f"catalogue.{comp}", f"unknown component; expected one of {', '.join(COMPONENTS)}")
        if not isinstance(overrides[comp], dict):
            raise DesignError(path, f"catalogue.{comp}", "must be a table of overrides")

    comps = {}
    for comp in COMPONENTS:
        base_tbl = cat_doc.get(comp)
        if not isinstance(base_tbl, dict):
            raise DesignError(cat_file, f"{cat_prefix}{comp}", "missing component table")
        merged = {**base_tbl, **overrides.get(comp, {})}
        # Errors in overridden fields name the design file, others the catalogue.
        comps[comp] = _load_component(comp, merged, cat_file, cat_prefix, path, set(overrides.get(comp, {})))
    catalogue = Catalogue(**comps)

    a = r.table("assembly")
    ar = Reader(path, a, "assembly.")
    ar.allow({"principle"})
    principle = ar.str("principle")

    lt = r.table("layout", default={})
    lr = Reader(path, lt, "layout.")
    layout_fields = {f.name.replace("_given", "") for f in fields(Layout)}
    lr.allow(layout_fields)
    kwargs = {k: lr.float(k) for k in layout_fields if k in lt}
    if "optical_center_height_m" in kwargs:
        kwargs["optical_center_height_given_m"] = kwargs.pop("optical_center_height_m")
    layout = _construct(Layout, kwargs, path, "layout.")

    jt = r.table("joints", default={})
    jr = Reader(path, jt, "joints.")
    jr.allow(set(JOINTS))
    joints = {}
    for j in JOINTS:
        sub = jr.table(j, default={})
        sr = Reader(path, sub, f"joints.{j}.")
        sr.allow({"range_deg"})
        lo, hi = sr.vector("range_deg", 2, default=DEFAULT_JOINT_RANGE_DEG[j])
        joints[j] = _construct(JointLimits, {"lower_rad": math.radians(lo), "upper_rad": math.radians(hi)}, path, f"joints.{j}.")

    try:
        return Design(name=name, principle=principle, catalogue=catalogue, layout=layout, joints=joints,
                      description=description, source_file=str(path))
    except InputError as e:
        if e.file == "<memory>":
            raise DesignError(path, e.field, e.reason) from None
        raise


def _load_component(comp: str, tbl: dict, file: Path, prefix: str, design_file: Path, overridden: set[str]) -> Component:
    cls = _COMPONENT_CLASS[comp]

    def file_of(key):
        return design_file if key in overridden else file

    def prefix_of(key):
        return f"catalogue.{comp}." if key in overridden else f"{prefix}{comp}."

    allowed = {"mass_kg", "size_m", "source", "density_kg_m3", "inertia_kgm2", "com_m"}
    extra = {
        Camera: {"optical_center_m"},
        Servo: {"model", "stall_torque_Nm", "no_load_speed_rad_s", "range_deg", "encoder_counts"},
        PoseModule: {"travel_m"},
        TransmissionFrame: {"bar_thickness_m"},
        BracedFrame: {"thickness_m"},
    }.get(cls, set())
    for key in tbl:
        if key not in allowed | extra:
            raise DesignError(file_of(key), f"{prefix_of(key)}{key}", f"unknown field; expected one of {', '.join(sorted(allowed | extra))}")

    def reader(key):
        return Reader(file_of(key), tbl, prefix_of(key))

    kw: dict[str, Any] = {"name": comp}
    kw["mass_kg"] = reader("mass_kg").float("mass_kg")
    kw["size_m"] = reader("size_m").vector("size_m", 3)
    kw["source"] = reader("source").str("source")
    if "density_kg_m3" in tbl:
        kw["density_kg_m3"] = reader("density_kg_m3").float("density_kg_m3")
    if "inertia_kgm2" in tbl:
        kw["inertia_kgm2"] = reader("inertia_kgm2").vector("inertia_kgm2", 6)
    if "com_m" in tbl:
        kw["com_m"] = reader("com_m").vector("com_m", 3)
    if cls is Camera and "optical_center_m" in tbl:
        kw["optical_center_m"] = reader("optical_center_m").vector("optical_center_m", 3)
    if cls is Servo:
        kw["model"] = reader("model").str("model")
        kw["stall_torque_Nm"] = reader("stall_torque_Nm").float("stall_torque_Nm")
        kw["no_load_speed_rad_s"] = reader("no_load_speed_rad_s").float("no_load_speed_rad_s")
        lo, hi = reader("range_deg").vector("range_deg", 2)
        kw["range_rad"] = (math.radians(lo), math.radians(hi))
        kw["encoder_counts"] = reader("encoder_counts").int("encoder_counts")
    if cls is PoseModule:
        kw["travel_m"] = reader("travel_m").vector("travel_m", 3)
    if cls is TransmissionFrame:
        kw["bar_thickness_m"] = reader("bar_thickness_m").float("bar_thickness_m")
    if cls is BracedFrame:
        kw["thickness_m"] = reader("thickness_m").float("thickness_m")
    try:
        return cls(**kw)
    except InputError as e:
        key = e.field.split("[")[0]
        cls_ = type(e) if isinstance(e, DesignError) else DesignError
        raise cls_(file_of(key), f"{prefix_of(key)}{e.field}", e.reason) from None


def _construct(cls, kwargs, file, prefix):
    try:
        return cls(**kwargs)
    except InputError as e:
        raise DesignError(file, f"{prefix}{e.field}", e.reason) from None


def _check_finite(name: str, v: float):
    if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
        raise DesignError(None, name, f"must be a finite number, got {v!r}")


def _check_positive(name: str, v: float):
    _check_finite(name, v)
    if v <= 0:
        raise DesignError(None, name, f"must be > 0, got {v}")
