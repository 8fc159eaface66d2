"""A CAD part's shape and mass properties from a mesh or STEP file.

A component may give its shape as a file instead of a box: a triangle mesh read by trimesh
(:data:`MESH_FORMATS`) or a STEP solid read by OCCT through OCP (:data:`STEP_FORMATS`, the
optional extra ``headdesign[cad]``). :func:`load_mesh_shape` reads it, scales it to metres from
the unit the catalogue states (``mesh_unit``: never guessed; a STEP file's own declaration must
agree), places it in the part frame and returns a :class:`MeshShape`: volume, centre of volume
and the inertia about it for a uniform density of 1 kg/m^3, so that any stated mass gives the
tensor (:meth:`MeshShape.inertia_kgm2`).

Mass properties come from the libraries' exact integrals over the closed surface, never
hand-written ones: trimesh's ``mass_properties`` for meshes, OCCT's ``BRepGProp`` on the STEP
solid itself (its exact surfaces, not a tessellation).

Fields named in errors, for ``field="camera.mesh"``: the file and its contents are
``camera.mesh``; the unit ``camera.mesh_unit``; the placement ``camera.mesh_origin_m`` and
``camera.mesh_rpy_deg``; the inertia source the sibling key ``camera.inertia_from``.
"""

from __future__ import annotations

import functools
import hashlib
import math
from dataclasses import dataclass, field as dataclass_field
from pathlib import Path
from types import SimpleNamespace

import numpy as np
from scipy.spatial.transform import Rotation

from .._frozen import freeze_fields
from ..errors import DesignError
from ._validate import check_positive
from .inertia import check_inertia_tensor

MESH_FORMATS = (".stl", ".obj", ".ply", ".glb", ".gltf", ".dae", ".off")
"""File extensions read through trimesh (``.dae`` needs pycollada, ``.gltf`` its buffers beside it)."""

STEP_FORMATS = (".step", ".stp")
"""File extensions read through OCP (cadquery-ocp, the optional extra ``headdesign[cad]``)."""

MESH_UNITS = {"mm": 1e-3, "m": 1.0}
"""The length units a file may be stated in, and their size in m."""

INERTIA_FROM = ("mesh", "convex_hull")
"""Where the mass properties come from: the closed mesh (or STEP solid) itself, or the convex hull
of its points (the explicit way out for a surface that encloses no defined volume)."""

STEP_LINEAR_DEFLECTION_REL = 1e-3
"""Chord error of a STEP part's tessellation, relative to the diagonal of its bounding box (0.05 mm
on a 50 mm part: below the tolerance of a printed or machined part). The tessellation serves only
the visual and collision shape (:meth:`MeshShape.trimesh`); the mass properties are those of the
exact solid. On a curved face of radius r, chords at most d off the surface make the tessellated
volume short by at most about (4/3) d/r relative."""

STEP_ANGULAR_DEFLECTION_RAD = 0.5
"""Largest angle between neighbouring facets of a STEP tessellation (OCCT's default): it bounds
the facets of small fillets and holes, where the linear deflection alone would allow few."""

_STEP_UNIT_NAMES = {"millimetre": "mm", "metre": "m"}
"""OCCT's names of the length units a STEP file declares (``STEPControl_Reader.FileUnits``)."""


class _Refusal(Exception):
    """A reason to refuse the file, raised inside the cached loader (which knows neither the
    catalogue file nor the field) and turned into a :class:`DesignError` by the caller."""

    def __init__(self, suffix: str, reason: str):
        super().__init__(reason)
        self.suffix = suffix
        self.reason = reason


@dataclass(frozen=True, eq=False)
class MeshShape:
    """A part's shape read from a mesh or STEP file, placed in the part frame, in SI units.

    The placed shape is ``R (s v) + origin_m`` for the file's points ``v``, ``s`` the size of
    ``unit`` in m and ``R`` = ``rotation``.

    Attributes:
        path: Resolved absolute path of the source file.
        unit: Length unit of the file, ``"mm"`` or ``"m"`` (as the catalogue states it).
        origin_m: Translation of the file's frame in the part frame, in m (when none was given,
            the one that puts the centre of the placed bounding box at the part origin).
        rotation: 3x3 rotation of the file's frame in the part frame (applied before
            ``origin_m``).
        inertia_from: ``"mesh"`` (the closed mesh or STEP solid) or ``"convex_hull"``.
        volume_m3: Volume, in m^3.
        com_m: Centre of volume in the part frame, in m (the centre of mass of a uniform part).
        unit_inertia_m5: 3x3 inertia about ``com_m``, part-frame axes, for a density of
            1 kg/m^3, in kg·m^2 per (kg/m^3), i.e. m^5.
        bounds_m: (2, 3) axis-aligned bounds (min, max) of the placed shape in the part frame,
            in m (of the exact solid for a STEP part).
    """

    path: Path
    unit: str
    origin_m: np.ndarray
    rotation: np.ndarray
    inertia_from: str
    volume_m3: float
    com_m: np.ndarray
    unit_inertia_m5: np.ndarray
    bounds_m: np.ndarray
    _vertices_m: np.ndarray = dataclass_field(repr=False)
    _faces: np.ndarray = dataclass_field(repr=False)

    def __post_init__(self):
        freeze_fields(self)

    def inertia_kgm2(self, mass_kg: float) -> np.ndarray:
        """Inertia about the centre of mass of the uniform part of mass ``mass_kg`` (kg), part-frame
        axes, in kg·m^2: ``unit_inertia_m5 * mass_kg / volume_m3``."""
        check_positive("mass_kg", mass_kg)
        return self.unit_inertia_m5 * (mass_kg / self.volume_m3)

    def trimesh(self) -> "trimesh.Trimesh":  # noqa: F821 (trimesh is imported lazily)
        """The placed shape as a new :class:`trimesh.Trimesh` in the part frame, in m: the file's
        triangles (a STEP part's tessellation, :data:`STEP_LINEAR_DEFLECTION_REL`), also when the
        inertia comes from the convex hull."""
        import trimesh

        return trimesh.Trimesh(self._vertices_m.copy(), self._faces.copy(), process=False)

    def _key(self):
        return (self.path, self.unit, self.inertia_from)

    def __eq__(self, other):
        if not isinstance(other, MeshShape):
            return NotImplemented
        arrays = ("origin_m", "rotation", "com_m", "unit_inertia_m5", "bounds_m", "_vertices_m", "_faces")
        return (self._key() == other._key() and self.volume_m3 == other.volume_m3
                and all(np.array_equal(getattr(self, a), getattr(other, a)) for a in arrays))

    def __hash__(self):
        return hash((*self._key(), self.volume_m3))


def load_mesh_shape(
    path,
    unit,
    *,
    origin_m=None,
    rpy_deg=(0.0, 0.0, 0.0),
    inertia_from: str = "mesh",
    file=None,
    field: str = "mesh",
) -> MeshShape:
    """Read a part's shape from a mesh or STEP file and compute its mass properties.

    Args:
        path: The mesh (:data:`MESH_FORMATS`) or STEP (:data:`STEP_FORMATS`) file; a relative
            path is taken relative to the folder of ``file`` when that is given.
        unit: Length unit of the file, a key of :data:`MESH_UNITS`. A STEP file's declared
            length unit must be this one.
        origin_m: Position of the file's frame in the part frame, in m, or None to put the
            centre of the placed shape's axis-aligned bounding box at the part origin (the
            catalogue's convention for a part frame).
        rpy_deg: Orientation of the file's frame in the part frame: roll, pitch, yaw in degrees
            about the fixed axes x, then y, then z (URDF's ``rpy``; scipy's
            ``Rotation.from_euler("xyz", rpy_deg, degrees=True)``), applied before ``origin_m``.
        inertia_from: ``"mesh"``: the closed mesh itself, which must be watertight and
            consistently wound (a consistently inside-out mesh is inverted, its solid being
            unambiguous), or the STEP file's solids; ``"convex_hull"``: the convex hull of the
            mesh's (or STEP tessellation's) points.
        file: The catalogue file the entry comes from, for error messages.
        field: Dotted field of the entry, e.g. ``camera.mesh``, for error messages.

    Returns:
        The placed shape and its mass properties at density 1 kg/m^3. Several bodies in one
        file are summed (where they overlap, the overlap counts twice).

    Raises:
        DesignError: one line naming ``file``, the field and the reason.
        InertiaError: the shape's inertia is not physical (e.g. an inside-out body beside a
            right one).
    """
    if unit is None:
        raise DesignError(file, f"{field}_unit", f"required, one of {', '.join(MESH_UNITS)}")
    if not isinstance(unit, str) or unit not in MESH_UNITS:
        raise DesignError(file, f"{field}_unit", f"must be one of {', '.join(MESH_UNITS)}, got {unit!r}")
    parent = field.rpartition(".")[0]
    if not isinstance(inertia_from, str) or inertia_from not in INERTIA_FROM:
        raise DesignError(file, f"{parent}.inertia_from" if parent else "inertia_from",
                          f"must be one of {', '.join(INERTIA_FROM)}, got {inertia_from!r}")
    origin = None if origin_m is None else _vector3(origin_m, file, f"{field}_origin_m")
    rpy = _vector3(rpy_deg, file, f"{field}_rpy_deg")

    p = Path(path).expanduser()
    if not p.is_absolute() and file is not None:
        p = Path(file).parent / p
    p = p.resolve()
    ext = p.suffix.lower()
    if ext not in MESH_FORMATS + STEP_FORMATS:
        raise DesignError(file, field, f"unknown format {p.suffix or '(no extension)'!r} of {p.name}: supported are "
                                       f"{', '.join(MESH_FORMATS)} (trimesh) and {', '.join(STEP_FORMATS)} (STEP)")
    if not p.is_file():
        raise DesignError(file, field, f"{p} is a folder, not a file" if p.is_dir() else f"file not found: {p}")
    with open(p, "rb") as f:
        digest = hashlib.file_digest(f, "blake2b").hexdigest()
    try:
        shape = _load_cached(p, digest, unit, origin, rpy, inertia_from)
    except _Refusal as e:
        raise DesignError(file, f"{field}{e.suffix}", e.reason) from None
    # The inertia of the part at 1 kg: in kg·m^2, as the check's message says.
    check_inertia_tensor(shape.inertia_kgm2(1.0), field_name=field, file=file)
    return shape


def _vector3(value, file, name: str) -> tuple[float, float, float]:
    try:
        items = list(value)
        v = np.array(items, dtype=float)
    except (TypeError, ValueError):
        items, v = [], None
    if v is None or v.shape != (3,) or any(isinstance(x, (bool, np.bool_)) for x in items) or not np.all(np.isfinite(v)):
        raise DesignError(file, name, f"must be 3 finite numbers, got {value!r}")
    return tuple(float(x) for x in v)


@functools.lru_cache(maxsize=16)
def _load_cached(path: Path, digest: str, unit: str, origin, rpy, inertia_from: str) -> MeshShape:
    """The loader, cached on the file's path and contents (its BLAKE2 digest: a file rewritten
    within one mtime tick, at the same size, is still read again; a ``.gltf``'s separate
    buffers are not part of it), the unit and the placement: a design built again (a sweep)
    does not parse the same file again. MeshShape is immutable, so sharing it is safe."""
    R = Rotation.from_euler("xyz", rpy, degrees=True).as_matrix()
    if path.suffix.lower() in STEP_FORMATS:
        return _load_step(path, unit, origin, R, inertia_from)
    return _load_trimesh(path, unit, origin, R, inertia_from)


def _one_line(e: Exception) -> str:
    text = " ".join(str(e).split()) or type(e).__name__
    return text if len(text) <= 200 else text[:197] + "..."


_NO_VOLUME_HINT = ('so it has no defined volume; repair it, or set inertia_from = "convex_hull" to take the mass '
                   "properties of its convex hull")


def _load_trimesh(path: Path, unit: str, origin, R: np.ndarray, inertia_from: str) -> MeshShape:
    import trimesh

    try:
        scene = trimesh.load_scene(str(path))
        # The scene graph's transforms applied (a GLB/DAE assembly), meshes only.
        meshes = [g for g in scene.dump() if isinstance(g, trimesh.Trimesh) and len(g.faces)]
    except Exception as e:  # trimesh's parsers raise anything from ValueError to struct.error
        raise _Refusal("", f"trimesh cannot read {path.name}: {_one_line(e)}") from None
    if not meshes:
        raise _Refusal("", f"{path.name} holds no triangles (an empty mesh, or a scene with no mesh geometry)")
    mesh = meshes[0] if len(meshes) == 1 else trimesh.util.concatenate(meshes)
    # Geometry only: a textured GLB, OBJ or DAE splits its vertices along UV and normal seams,
    # which would leave a closed surface with open edges.
    mesh.merge_vertices(merge_tex=True, merge_norm=True)
    if not np.all(np.isfinite(mesh.vertices)):
        raise _Refusal("", f"{path.name} has non-finite vertex coordinates")
    if inertia_from == "mesh":
        if not mesh.is_watertight:
            raise _Refusal("", f"{path.name} is not watertight (open edges, or edges shared by more than two faces), "
                               + _NO_VOLUME_HINT)
        if not mesh.is_winding_consistent:
            raise _Refusal("", f"{path.name} is not consistently wound (neighbouring faces face opposite ways), "
                               + _NO_VOLUME_HINT)

    v = (mesh.vertices * MESH_UNITS[unit]) @ R.T
    lo, hi = v.min(axis=0), v.max(axis=0)
    centre = (lo + hi) / 2
    # Integrate about the box centre, not the file's origin: a part drawn far from its origin
    # would otherwise lose digits to the parallel-axis shift.
    local = trimesh.Trimesh(v - centre, mesh.faces, process=False)
    faces = np.asarray(mesh.faces)
    if inertia_from == "mesh":
        solid = local
        if solid.volume < 0:
            # Watertight, consistently wound and negative: every face points inwards, the solid
            # is unambiguous. Flip the faces (trimesh's ``invert``) rather than refuse.
            faces = faces[:, ::-1]
            solid = trimesh.Trimesh(local.vertices, faces, process=False)
    else:
        try:
            with np.errstate(invalid="ignore", divide="ignore"):  # a flat hull: refused below
                solid = local.convex_hull
        except Exception as e:  # qhull's errors: a flat or degenerate point set
            raise _Refusal("", f"the convex hull of {path.name} cannot be built (flat or degenerate points): "
                               f"{_one_line(e)}") from None
    with np.errstate(invalid="ignore", divide="ignore"):  # a flat hull: refused just below
        props = solid.mass_properties  # density 1: mass = volume
    volume = float(props.volume)
    if not (math.isfinite(volume) and volume > 0):
        raise _Refusal("", f"{path.name} encloses no volume ({volume:g} m^3)")
    offset = -centre if origin is None else np.asarray(origin)
    shift = centre + offset
    return MeshShape(
        path=path, unit=unit, origin_m=np.array(offset, dtype=float), rotation=R, inertia_from=inertia_from,
        volume_m3=volume, com_m=np.asarray(props.center_mass, dtype=float) + shift,
        unit_inertia_m5=_symmetric(props.inertia), bounds_m=np.array([lo, hi]) + offset,
        _vertices_m=local.vertices + shift, _faces=faces,
    )


def _symmetric(I) -> np.ndarray:
    I = np.array(I, dtype=float)
    return (I + I.T) / 2


def _import_ocp() -> SimpleNamespace:
    """OCP's names this module uses, or a refusal naming the extra that installs them."""
    try:
        from OCP.BRep import BRep_Tool
        from OCP.BRepBndLib import BRepBndLib
        from OCP.BRepGProp import BRepGProp
        from OCP.BRepMesh import BRepMesh_IncrementalMesh
        from OCP.Bnd import Bnd_Box
        from OCP.GProp import GProp_GProps
        from OCP.gp import gp_Quaternion, gp_Trsf
        from OCP.IFSelect import IFSelect_RetDone
        from OCP.STEPControl import STEPControl_Reader
        from OCP.TopAbs import TopAbs_FACE, TopAbs_REVERSED, TopAbs_SOLID
        from OCP.TopExp import TopExp_Explorer
        from OCP.TopLoc import TopLoc_Location
        from OCP.TopoDS import TopoDS
        try:  # where OCP 7.8 binds OCCT's sequence of strings (older OCP: TColStd)
            from OCP.OCP.collections import Sequence_TCollection_AsciiString
        except ImportError:
            from OCP.TColStd import TColStd_SequenceOfAsciiString as Sequence_TCollection_AsciiString
    except ImportError:
        raise _Refusal("", 'reading STEP needs OCP: pip install "headdesign[cad]" (cadquery-ocp)') from None
    return SimpleNamespace(
        BRep_Tool=BRep_Tool, BRepBndLib=BRepBndLib, BRepGProp=BRepGProp, BRepMesh_IncrementalMesh=BRepMesh_IncrementalMesh,
        Bnd_Box=Bnd_Box, GProp_GProps=GProp_GProps, gp_Quaternion=gp_Quaternion, gp_Trsf=gp_Trsf,
        IFSelect_RetDone=IFSelect_RetDone, STEPControl_Reader=STEPControl_Reader, TopAbs_FACE=TopAbs_FACE,
        TopAbs_REVERSED=TopAbs_REVERSED, TopAbs_SOLID=TopAbs_SOLID, TopExp_Explorer=TopExp_Explorer,
        TopLoc_Location=TopLoc_Location, TopoDS=TopoDS, Sequence_TCollection_AsciiString=Sequence_TCollection_AsciiString,
    )


def _step_units(ocp, reader) -> list[str]:
    lengths, angles, solid_angles = (ocp.Sequence_TCollection_AsciiString() for _ in range(3))
    reader.FileUnits(lengths, angles, solid_angles)
    return sorted({lengths.Value(i).ToCString() for i in range(1, lengths.Length() + 1)})


def _step_volume_properties(ocp, shape) -> tuple[float, np.ndarray, np.ndarray] | None:
    """Volume, centre of volume and inertia about it (OCCT's units, density 1) of the solids of
    ``shape``, summed by ``GProp_GProps.Add``; None when it holds no solid. Free faces and shells
    are left out: only a solid bounds a volume."""
    total = ocp.GProp_GProps()
    explorer = ocp.TopExp_Explorer(shape, ocp.TopAbs_SOLID)
    k = 0
    while explorer.More():
        k += 1
        props = ocp.GProp_GProps()
        ocp.BRepGProp.VolumeProperties_s(explorer.Current(), props)
        if not props.Mass() > 0:
            raise _Refusal("", f"solid {k} of the STEP file has volume {props.Mass():g} (inside-out or empty): re-export it")
        total.Add(props)
        explorer.Next()
    if k == 0:
        return None
    c = total.CentreOfMass()
    M = total.MatrixOfInertia()  # about the centre of mass, tensor convention (products negated)
    I = np.array([[M.Value(i, j) for j in (1, 2, 3)] for i in (1, 2, 3)])
    return total.Mass(), np.array([c.X(), c.Y(), c.Z()]), I


def _step_bounds(ocp, shape) -> np.ndarray:
    """(2, 3) exact bounds of ``shape`` (its surfaces, not a tessellation nor the tolerances)."""
    box = ocp.Bnd_Box()
    ocp.BRepBndLib.AddOptimal_s(shape, box, False, False)
    return np.array([box.CornerMin().Coord(), box.CornerMax().Coord()])


def _step_triangles(ocp, shape) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (OCCT's units) and outward-wound faces of ``shape``'s tessellation."""
    vertices, faces, n = [], [], 0
    to_face = getattr(ocp.TopoDS, "Face_s", None) or ocp.TopoDS.Face  # OCP < 7.8 / 7.8
    explorer = ocp.TopExp_Explorer(shape, ocp.TopAbs_FACE)
    while explorer.More():
        face = to_face(explorer.Current())
        explorer.Next()
        location = ocp.TopLoc_Location()
        tri = ocp.BRep_Tool.Triangulation_s(face, location)
        if tri is None:
            continue
        trsf = location.Transformation()
        for i in range(1, tri.NbNodes() + 1):
            vertices.append(tri.Node(i).Transformed(trsf).Coord())
        t = np.array([tri.Triangle(i).Get() for i in range(1, tri.NbTriangles() + 1)], dtype=np.int64).reshape(-1, 3) - 1 + n
        # A reversed face's triangles are wound against its outward normal.
        faces.append(t[:, ::-1] if face.Orientation() == ocp.TopAbs_REVERSED else t)
        n += tri.NbNodes()
    if not faces:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
    return np.array(vertices, dtype=float), np.concatenate(faces)


def _load_step(path: Path, unit: str, origin, R: np.ndarray, inertia_from: str) -> MeshShape:
    import trimesh

    ocp = _import_ocp()
    reader = ocp.STEPControl_Reader()
    if reader.ReadFile(str(path)) != ocp.IFSelect_RetDone:
        raise _Refusal("", f"OCCT cannot read {path.name} as STEP")
    declared = _step_units(ocp, reader)
    if not declared or "" in declared:  # OCCT names an undeclared unit ""
        raise _Refusal("_unit", f"{path.name} declares no length unit (for some or all of its shapes): export it in mm or m")
    if len(declared) > 1:
        raise _Refusal("_unit", f"{path.name} declares several length units ({', '.join(declared)}): export it in one, mm or m")
    file_unit = _STEP_UNIT_NAMES.get(declared[0].lower())
    if file_unit is None:
        raise _Refusal("_unit", f"{path.name} declares its lengths in {declared[0]}, not one of {', '.join(MESH_UNITS)}: "
                                "export it in one of these")
    if file_unit != unit:
        raise _Refusal("_unit", f'{path.name} declares its lengths in {declared[0]}, not {unit}: if the file is right, '
                                f'set mesh_unit = "{file_unit}"')
    reader.TransferRoots()
    if reader.NbShapes() == 0:
        raise _Refusal("", f"{path.name} holds no shape OCCT can transfer")
    shape = reader.OneShape()
    # OCCT converts every STEP file to its own length unit on reading (xstep.cascade.unit, mm by
    # default), whatever the file declares: scale from that unit, not from the file's.
    scale = reader.SystemLengthUnit() * 1e-3

    trsf = ocp.gp_Trsf()
    q = Rotation.from_matrix(R).as_quat()  # (x, y, z, w)
    trsf.SetRotation(ocp.gp_Quaternion(*q))
    lo, hi = _step_bounds(ocp, shape.Moved(ocp.TopLoc_Location(trsf))) * scale
    centre = (lo + hi) / 2
    offset = -centre if origin is None else np.asarray(origin)
    shift = centre + offset

    size = float(np.linalg.norm(np.subtract(*_step_bounds(ocp, shape)[::-1])))
    ocp.BRepMesh_IncrementalMesh(shape, STEP_LINEAR_DEFLECTION_REL * size, False, STEP_ANGULAR_DEFLECTION_RAD, False)
    v, f = _step_triangles(ocp, shape)
    if not len(f):
        raise _Refusal("", f"{path.name} holds no surface to tessellate")
    local = trimesh.Trimesh((v * scale) @ R.T - centre, f)  # process: merge the faces' shared edge nodes

    if inertia_from == "mesh":
        props = _step_volume_properties(ocp, shape)
        if props is None:
            raise _Refusal("", f"{path.name} holds no solid (only surfaces), " + _NO_VOLUME_HINT)
        volume_u, com_u, I_u = props
        volume = volume_u * scale**3
        com = R @ (com_u * scale) - centre
        I = R @ (I_u * scale**5) @ R.T
    else:
        try:
            with np.errstate(invalid="ignore", divide="ignore"):
                hull = local.convex_hull
        except Exception as e:  # qhull's errors
            raise _Refusal("", f"the convex hull of {path.name} cannot be built (flat or degenerate points): "
                               f"{_one_line(e)}") from None
        with np.errstate(invalid="ignore", divide="ignore"):  # a flat hull: refused below
            hp = hull.mass_properties
        volume, com, I = float(hp.volume), np.asarray(hp.center_mass, dtype=float), hp.inertia
    if not (math.isfinite(volume) and volume > 0):
        raise _Refusal("", f"{path.name} encloses no volume ({volume:g} m^3)")
    return MeshShape(
        path=path, unit=unit, origin_m=np.array(offset, dtype=float), rotation=R, inertia_from=inertia_from,
        volume_m3=float(volume), com_m=com + shift, unit_inertia_m5=_symmetric(I),
        bounds_m=np.array([lo, hi]) + offset, _vertices_m=local.vertices + shift, _faces=np.asarray(local.faces),
    )
