"""Design and catalogue files (TOML) -> :class:`~headdesign.design.description.Design`.

This module is the only one that knows the field names of design and catalogue files (each
other input kind has its own reader: servo model files, register maps, study files). A design
file names a component catalogue (a second TOML file, shared by designs so that two
assemblies of the same parts differ only by their arrangement) and may override single
catalogue fields.

Everything is SI inside (m, kg, s, rad, N·m). The one conversion at this edge: angles in the
files are in degrees (``range_deg``), because that is how engineers and the paper state them.
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import fields
from pathlib import Path
from typing import Any

from .. import _ranges as R
from .._toml import Reader, read_toml
from ..errors import DesignError, InputError
from .components import COMPONENT_CLASSES, COMPONENTS, BracedFrame, Camera, Catalogue, Component, PoseModule, Servo, TransmissionFrame
from .description import DEFAULT_JOINT_RANGE_DEG, JOINTS, Design, JointLimits, Layout
from .urdf_design import SIDES, URDF_LINK_MASS_KG, URDF_OFFSET_M, UrdfDesign, build_urdf_design

SCHEMA_VERSION = 1

FIELD_RANGES = {
    "mass_kg": R.MASS_KG, "size_m": R.PART_SIZE_M, "density_kg_m3": R.DENSITY_KG_M3, "inertia_kgm2": R.INERTIA_KGM2,
    "com_m": R.PART_OFFSET_M, "optical_center_m": R.PART_OFFSET_M, "stall_torque_Nm": R.TORQUE_NM,
    "no_load_speed_rad_s": R.SPEED_RAD_S, "range_deg": R.JOINT_ANGLE_DEG, "encoder_counts": R.ENCODER_COUNTS,
    "travel_m": R.TRAVEL_M, "bar_thickness_m": R.PART_SIZE_M, "thickness_m": R.PART_SIZE_M,
    "pan_offset_m": R.LAYOUT_M, "tilt_axis_height_m": R.LAYOUT_M, "optical_center_height_m": R.LAYOUT_M,
    "tilt_axis_above_base_m": R.LAYOUT_M, "calibration_distance_m": R.CALIBRATION_DISTANCE_M,
}
"""The physical range of every numeric field of design and catalogue files, by field name (the
README's tables give them beside the fields)."""


def design_field_range(path: str) -> R.Range | None:
    """The range of the design's numeric field at a dotted path of :meth:`Design.get`
    (``catalogue.camera.mass_kg``, ``catalogue.servo.range_rad[0]``, ``joints.tilt.lower_rad``)
    or of :meth:`UrdfDesign.get` (``links.<link>.mass_kg``, ``joints.<role>.origin_m[i]``), in the unit the path holds (SI: rad where the file says deg); None when it has none."""
    name = path.rsplit(".", 1)[-1].split("[")[0].replace("_given", "")
    if path.startswith("links."):  # a URDF design's (UrdfDesign.get)
        return URDF_LINK_MASS_KG if name == "mass_kg" else URDF_OFFSET_M
    if path.startswith("joints.") and name == "origin_m":
        return URDF_OFFSET_M
    if name in ("range_rad", "lower_rad", "upper_rad"):
        return R.JOINT_ANGLE_RAD
    return FIELD_RANGES.get(name)


def load_design(path: str | Path) -> Design | UrdfDesign:
    """Load and validate a design file: a catalogue and an assembly (a :class:`Design`), or a
    URDF with a role map (a ``[model]`` table: a :class:`~headdesign.design.urdf_design.UrdfDesign`).

    Raises:
        DesignError: naming the file, the field and the reason, for any malformed or
            physically impossible input.
    """
    path = Path(path)
    doc = read_toml(path)
    if "name" not in doc and "assembly" not in doc and set(doc) & set(COMPONENTS):
        raise DesignError(path, "", "is a component catalogue, not a design file (a design names it in its catalogue field)")
    if "model" in doc:
        return _load_urdf_design(path, doc)
    r, name, description = _header(path, doc, {"catalogue", "assembly", "layout", "joints"}, "it names the URDF file")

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
    kwargs = {k: lr.float(k, within=FIELD_RANGES[k]) for k in layout_fields if k in lt}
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
        lo, hi = sr.vector("range_deg", 2, default=DEFAULT_JOINT_RANGE_DEG[j], within=R.JOINT_ANGLE_DEG)
        joints[j] = _construct(JointLimits, {"lower_rad": math.radians(lo), "upper_rad": math.radians(hi)}, path, f"joints.{j}.")

    try:
        return Design(name=name, principle=principle, catalogue=catalogue, layout=layout, joints=joints,
                      description=description, source_file=str(path))
    except InputError as e:
        if e.file == "<memory>":
            raise DesignError(path, e.field, e.reason) from None
        raise


def _header(path: Path, doc: dict, tables: set, what_name_is: str):
    """The fields every design file has (``schema_version``, ``name``, ``description``), the
    file's other top-level keys limited to ``tables``: ``(reader, name, description)``."""
    r = Reader(path, doc)
    r.allow({"schema_version", "name", "description", *tables})
    version = r.int("schema_version")
    if version != SCHEMA_VERSION:
        raise DesignError(path, "schema_version", f"unsupported version {version}; this headdesign reads {SCHEMA_VERSION}")
    name = r.str("name")
    if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", name):
        raise DesignError(path, "name", f"must be letters, digits, '_', '-' or '.' ({what_name_is}), got {name!r}")
    return r, name, r.str("description", default="")


def _load_urdf_design(path: Path, doc: dict) -> UrdfDesign:
    """A design file with a ``[model]`` table: a URDF and the map from its names to the roles.

    ``[model]``: ``urdf`` (the file), ``package_dirs`` (folders ``package://<pkg>/...`` resolves
    in; default: every folder above the URDF, as in a ROS workspace), ``srdf``, ``joints = {
    tilt = "...", left_pan = "...", right_pan = "..." }`` (a pan-tilt unit: ``tilt`` and
    ``left_pan``), ``cameras = { left = "<link>", right = "<link>" }`` (optical frames; optional),
    ``servos = { <role> = "<servo model file>" }``, ``drive_direction = { <role> = -1 }``
    (default +1), ``calibration_distance_m`` (default as :class:`Layout`'s). Paths relative to
    the design file."""
    for other in ("catalogue", "assembly", "layout", "joints"):
        if other in doc:
            raise DesignError(path, other, "a URDF design ([model]) takes its parts and joints from the URDF; "
                                           "give [model] or a catalogue and an assembly, not both")
    r, name, description = _header(path, doc, {"model"}, "it names the design's outputs")
    mr = Reader(path, r.table("model"), "model.")
    mr.allow({"urdf", "package_dirs", "srdf", "joints", "cameras", "servos", "drive_direction", "calibration_distance_m"})

    def names(key, what, required=False) -> dict[str, str]:
        t = mr.table(key) if required else mr.table(key, default={})
        tr = Reader(path, t, f"model.{key}.")
        return {k: tr.str(k) for k in t} if what == "str" else {k: tr.int(k) for k in t}

    dirs = mr.t.get("package_dirs")
    if dirs is not None and (not isinstance(dirs, list) or not all(isinstance(d, str) for d in dirs)):
        raise DesignError(path, "model.package_dirs", f"must be a list of folders, got {dirs!r}")
    cameras = names("cameras", "str")
    Reader(path, cameras, "model.cameras.").allow(set(SIDES))
    return build_urdf_design(
        path, name=name, description=description, urdf=mr.str("urdf"), package_dirs=dirs,
        srdf=mr.str("srdf", default=None), joints=names("joints", "str", required=True), cameras=cameras,
        servos=names("servos", "str"), drive_direction=names("drive_direction", "int"),
        calibration_distance_m=mr.float("calibration_distance_m", Layout.calibration_distance_m, within=FIELD_RANGES["calibration_distance_m"]),
    )


def _load_component(comp: str, tbl: dict, file: Path, prefix: str, design_file: Path, overridden: set[str]) -> Component:
    cls = COMPONENT_CLASSES[comp]

    def file_of(key):
        return design_file if key in overridden else file

    def prefix_of(key):
        return f"catalogue.{comp}." if key in overridden else f"{prefix}{comp}."

    allowed = {"mass_kg", "size_m", "source", "density_kg_m3", "inertia_kgm2", "com_m", *MESH_FIELDS}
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

    def num(key):
        return reader(key).float(key, within=FIELD_RANGES[key])

    def vec(key, n):
        return reader(key).vector(key, n, within=FIELD_RANGES[key])

    kw: dict[str, Any] = {"name": comp}
    mesh_keys = MESH_FIELDS & set(tbl)
    if mesh_keys and "mesh" not in tbl:
        key = sorted(mesh_keys)[0]
        raise DesignError(file_of(key), f"{prefix_of(key)}{key}", "only for a part whose shape is a file: give mesh = \"...\" too")
    if "mesh" in tbl:
        mesh = _load_mesh(tbl, file_of, prefix_of, comp)
        kw["mesh"] = mesh
        kw["com_m"] = tuple(float(c) for c in mesh.com_m)
        for key, why in (("com_m", "the mesh gives the centre of mass"), ("inertia_kgm2", "the mesh gives the inertia")):
            if key in tbl:
                raise DesignError(file_of(key), f"{prefix_of(key)}{key}", f"{why}; a mesh part takes mass_kg or density_kg_m3")
        if "mass_kg" in tbl:
            kw["mass_kg"] = num("mass_kg")
        elif "density_kg_m3" in tbl:
            kw["mass_kg"] = num("density_kg_m3") * mesh.volume_m3
        else:
            raise DesignError(file_of("mass_kg"), f"{prefix_of('mass_kg')}mass_kg", "missing: a mesh part needs mass_kg or density_kg_m3")
        if "size_m" in tbl:
            kw["size_m"] = vec("size_m", 3)
        else:
            # The smallest box about the part origin that holds the placed mesh.
            kw["size_m"] = tuple(float(2 * max(-lo, hi)) for lo, hi in zip(mesh.bounds_m[0], mesh.bounds_m[1]))
    else:
        kw["mass_kg"] = num("mass_kg")
        kw["size_m"] = vec("size_m", 3)
    kw["source"] = reader("source").str("source")
    if "density_kg_m3" in tbl:
        kw["density_kg_m3"] = num("density_kg_m3")
    if "inertia_kgm2" in tbl:
        kw["inertia_kgm2"] = vec("inertia_kgm2", 6)
    if "com_m" in tbl and "mesh" not in tbl:
        kw["com_m"] = vec("com_m", 3)
    if cls is Camera and "optical_center_m" in tbl:
        kw["optical_center_m"] = vec("optical_center_m", 3)
    if cls is Servo:
        kw["model"] = reader("model").str("model")
        kw["stall_torque_Nm"] = num("stall_torque_Nm")
        kw["no_load_speed_rad_s"] = num("no_load_speed_rad_s")
        lo, hi = vec("range_deg", 2)
        kw["range_rad"] = (math.radians(lo), math.radians(hi))
        kw["encoder_counts"] = reader("encoder_counts").int("encoder_counts", within=R.ENCODER_COUNTS)
    if cls is PoseModule:
        kw["travel_m"] = vec("travel_m", 3)
    if cls is TransmissionFrame:
        kw["bar_thickness_m"] = num("bar_thickness_m")
    if cls is BracedFrame:
        kw["thickness_m"] = num("thickness_m")
    try:
        return cls(**kw)
    except InputError as e:
        key = e.field.split("[")[0]
        cls_ = type(e) if isinstance(e, DesignError) else DesignError
        raise cls_(file_of(key), f"{prefix_of(key)}{e.field}", e.reason) from None


MESH_FIELDS = {"mesh", "mesh_unit", "mesh_origin_m", "mesh_rpy_deg", "inertia_from"}
"""The fields of a part whose shape is a mesh or STEP file (:mod:`headdesign.design.mesh`)."""


def _load_mesh(tbl: dict, file_of, prefix_of, comp: str):
    """The :class:`~headdesign.design.mesh.MeshShape` of a component table with ``mesh``: the
    file relative to the TOML file that names it, its unit never guessed."""
    from .mesh import load_mesh_shape

    def r(key):
        return Reader(file_of(key), tbl, prefix_of(key))

    ref = r("mesh").str("mesh")
    where = Path(file_of("mesh"))
    unit = r("mesh_unit").str("mesh_unit") if "mesh_unit" in tbl else None
    origin = r("mesh_origin_m").vector("mesh_origin_m", 3, within=R.PART_OFFSET_M) if "mesh_origin_m" in tbl else None
    rpy = r("mesh_rpy_deg").vector("mesh_rpy_deg", 3, within=R.JOINT_ANGLE_DEG) if "mesh_rpy_deg" in tbl else (0.0, 0.0, 0.0)
    inertia_from = r("inertia_from").str("inertia_from") if "inertia_from" in tbl else "mesh"
    return load_mesh_shape(
        (where.parent / ref).resolve(), unit, origin_m=origin, rpy_deg=rpy, inertia_from=inertia_from,
        file=where, field=f"{prefix_of('mesh')}mesh",
    )


def _construct(cls, kwargs, file, prefix):
    try:
        return cls(**kwargs)
    except InputError as e:
        raise DesignError(file, f"{prefix}{e.field}", e.reason) from None


def find_design_files(directory: str | Path) -> list[Path]:
    """Design files in a folder: TOML files with an ``[assembly]`` table (not catalogues)."""
    return _files_with(directory, "assembly", unreadable=True)  # an unreadable one: load_design reports it properly


def find_urdf_design_files(directory: str | Path) -> list[Path]:
    """URDF design files in a folder: TOML files with a ``[model]`` table (their URDFs are given,
    not generated)."""
    return _files_with(directory, "model", unreadable=False)  # find_design_files reports an unreadable one


def _files_with(directory, table: str, unreadable: bool) -> list[Path]:
    """The TOML files of a folder with a top-level ``table``, in name order; ``unreadable``: and
    those that are not UTF-8 TOML."""
    out = []
    for p in sorted(Path(directory).glob("*.toml")):
        try:
            with open(p, "rb") as f:
                if table in tomllib.loads(f.read().decode("utf-8-sig")):
                    out.append(p)
        except (OSError, ValueError):  # unreadable, not UTF-8, not TOML
            if unreadable:
                out.append(p)
    return out


def load_designs(paths) -> list[Design]:
    """Load several design files; each must have its own ``name`` (it names the URDF)."""
    designs, seen = [], {}
    for p in paths:
        d = load_design(p)
        if d.name in seen:
            raise DesignError(p, "name", f"{d.name!r} is also the name of {seen[d.name]}; each design needs its own (its URDF is <name>.urdf)")
        seen[d.name] = p
        designs.append(d)
    return designs
