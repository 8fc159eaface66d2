"""Design -> URDF, through yourdfpy's objects, and the ``--check`` of the committed ``urdf/``.

The URDF is generated, never hand-edited: its header says so and names the design file.
Link inertias are composed from the components' parameters (see :mod:`headdesign.design.inertia`);
every solid box is also a visual and a collision box of its link. A part whose shape is a mesh or
STEP file is one visual and one collision mesh instead: the placed mesh in the part frame, in
metres, written as binary STL beside the URDF (``meshes/<design>/<component>.stl``, a filename
relative to the URDF, so the folder can be moved; a STEP part's tessellation, since no URDF reader
takes STEP).
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pinocchio as pin

from .. import __version__
from .._io import Outputs, process_copy
from ..errors import DesignError
from .assembly import COLORS, LINKS, build_assembly
from .components import COMPONENTS
from .inertia import check_spatial_inertia


def _r(x) -> float:
    """Round to 12 significant digits: stable, readable files; far below any tolerance."""
    return float(f"{float(x):.12g}") + 0.0


def _matrix(M: pin.SE3) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = M.rotation
    T[:3, 3] = M.translation
    return np.vectorize(_r)(T)


MESH_DIR = "meshes"
"""Folder beside the URDFs that holds the designs' mesh files, one subfolder per design."""


def mesh_name(design, component: str) -> str:
    """The URDF's filename of a mesh part, relative to the URDF file."""
    return f"{MESH_DIR}/{design.name}/{component}.stl"


def mesh_files(design) -> dict[str, bytes]:
    """The mesh files of a design's URDF, by filename relative to it: binary STL, in m, in the
    part frame. Empty for a design built of boxes."""
    from trimesh.exchange.stl import export_stl

    out = {}
    for comp in COMPONENTS:
        shape = getattr(design.catalogue, comp).mesh
        if shape is not None:
            out[mesh_name(design, comp)] = export_stl(shape.trimesh())
    return out


def build_robot(design):
    """The ``yourdfpy.Robot`` of a design (links, joints, materials)."""
    import yourdfpy  # imported on use: it brings in trimesh, half a second

    asm = build_assembly(design)
    materials = [yourdfpy.Material(name=k, color=yourdfpy.Color(rgba=np.array(v))) for k, v in COLORS.items()]
    links = []
    for name in LINKS:
        Y = asm.link_inertia(name)
        check_spatial_inertia(Y, f"link {name}", design.source_file)
        T = np.eye(4)
        T[:3, 3] = Y.lever
        inertial = yourdfpy.Inertial(origin=np.vectorize(_r)(T), mass=_r(Y.mass), inertia=np.vectorize(_r)(Y.inertia))
        visuals, collisions = [], []
        for part in asm.link_parts(name):
            if getattr(design.catalogue, part.component).mesh is not None:
                geom = yourdfpy.Geometry(mesh=yourdfpy.Mesh(filename=mesh_name(design, part.component)))
                material = yourdfpy.Material(name=part.component)
                visuals.append(yourdfpy.Visual(name=f"{part.name}_visual", origin=_matrix(part.placement), geometry=geom, material=material))
                collisions.append(yourdfpy.Collision(name=part.name, origin=_matrix(part.placement), geometry=geom))
                continue
            for k, s in enumerate(part.solids):
                M = pin.SE3(s.rotation, s.center_m)
                geom = yourdfpy.Geometry(box=yourdfpy.Box(size=np.vectorize(_r)(s.size_m)))
                label = part.name if len(part.solids) == 1 else f"{part.name}_{k}"
                visuals.append(yourdfpy.Visual(name=f"{label}_visual", origin=_matrix(M), geometry=geom, material=yourdfpy.Material(name=part.component)))
                collisions.append(yourdfpy.Collision(name=label, origin=_matrix(M), geometry=geom))
        links.append(yourdfpy.Link(name=name, inertial=inertial, visuals=visuals, collisions=collisions))
    joints = []
    for j in asm.joints:
        joints.append(
            yourdfpy.Joint(
                name=j.name,
                type="revolute",
                parent=j.parent,
                child=j.child,
                origin=_matrix(j.origin),
                axis=np.vectorize(_r)(j.axis),
                limit=yourdfpy.Limit(effort=_r(j.effort_Nm), velocity=_r(j.velocity_rad_s), lower=_r(j.lower_rad), upper=_r(j.upper_rad)),
            )
        )
    for frame, (parent, M) in asm.optical_frames.items():
        links.append(yourdfpy.Link(name=frame))
        joints.append(yourdfpy.Joint(name=f"{frame}_joint", type="fixed", parent=parent, child=frame, origin=_matrix(M)))
    return yourdfpy.Robot(name=design.name, links=links, joints=joints, materials=materials)


def build_urdf(design) -> str:
    """The URDF of a design as an XML string, with a generated-file header.

    Raises:
        DesignError: for a :class:`~headdesign.design.UrdfDesign`: its URDF is given, not generated.
    """
    import yourdfpy

    from .urdf_design import UrdfDesign

    if isinstance(design, UrdfDesign):
        raise DesignError(design.source_file, "model.urdf", f"a URDF design: its URDF ({design.urdf_file.name}) is given, not generated "
                                                            f"(headdesign urdf writes the URDFs of catalogue designs)")
    from lxml import etree

    robot = build_robot(design)
    urdf = yourdfpy.URDF(robot=robot, build_scene_graph=False, load_meshes=False, filename_handler=yourdfpy.filename_handler_null)
    body = etree.tostring(urdf.write_xml(), pretty_print=True, xml_declaration=True, encoding="UTF-8").decode("utf-8")
    src = Path(design.source_file).name if design.source_file else "<memory>"
    header = (
        f"<!-- GENERATED by headdesign {__version__} from {src} ({design.principle}). Do not edit:\n"
        f"     regenerate with `headdesign urdf <design.toml> -o urdf/`. SI units (m, kg, rad, N·m). -->\n"
    )
    decl_end = body.index("?>") + 2
    return body[:decl_end] + "\n" + header + body[decl_end:].lstrip() + "\n"


def urdf_path(design, out_dir: str | Path) -> Path:
    return Path(out_dir) / f"{design.name}.urdf"


def write_urdf(design, out_dir: str | Path) -> Path:
    """Generate, verify (yourdfpy + Pinocchio round trip, meshes included) and write a design's
    URDF and its mesh files, all staged and moved into place together."""

    outputs = Outputs()
    stage_urdf(design, out_dir, outputs)
    outputs.commit()
    return urdf_path(design, out_dir)


def stage_urdf(design, out_dir: str | Path, outputs) -> None:
    """Generate and check a design's URDF and its meshes, staged in ``outputs`` (an
    :class:`~headdesign._io.Outputs`: written when it is committed)."""
    xml = build_urdf(design)
    meshes = mesh_files(design)
    check_urdf_round_trip(design, xml, meshes)
    outputs.add_text(urdf_path(design, out_dir), xml)
    for name, data in meshes.items():
        outputs.add_bytes(Path(out_dir) / name, data)


def materialized_urdf(design, xml: str | None = None, meshes: dict[str, bytes] | None = None) -> Path:
    """A design's URDF with its meshes as files in a folder of this process's own
    (:func:`headdesign._io.process_copy`): for readers that load geometry from files (Pinocchio's
    geometry models, MuJoCo). ``xml`` and ``meshes``: the design's :func:`build_urdf` and
    :func:`mesh_files`, when the caller has them already."""
    xml = build_urdf(design) if xml is None else xml
    meshes = mesh_files(design) if meshes is None else meshes
    return process_copy({**meshes, f"{design.name}.urdf": xml.encode("utf-8")}) / f"{design.name}.urdf"


def check_urdf_round_trip(design, xml: str, meshes: dict[str, bytes] | None = None) -> None:
    """Raise :class:`DesignError` unless the URDF parses and validates with yourdfpy and loads in
    Pinocchio with the design's total mass, joint axes and limits; with ``meshes`` (filename
    relative to the URDF -> bytes), also unless yourdfpy loads every mesh and Pinocchio builds
    the visual and collision models with one geometry per visual and collision element."""
    import yourdfpy

    if meshes:
        _check_urdf_geometry(design, xml, meshes)

    try:
        parsed = yourdfpy.URDF.load(io.BytesIO(xml.encode("utf-8")), build_scene_graph=False, load_meshes=False,
                                     filename_handler=yourdfpy.filename_handler_null)
    except Exception as e:  # yourdfpy raises several exception types
        raise DesignError(design.source_file, "urdf", f"generated URDF does not parse with yourdfpy: {e}") from None
    if not parsed.validate():
        raise DesignError(design.source_file, "urdf", f"generated URDF fails yourdfpy validation: {parsed.errors}")
    asm = build_assembly(design)
    model = pin.buildModelFromXML(xml)
    data = model.createData()
    # Every body's mass, including those Pinocchio merges into the fixed root ("universe").
    mass = float(sum(model.inertias[i].mass for i in range(model.njoints)))
    if not np.isclose(mass, asm.total_mass_kg, rtol=1e-9, atol=0):
        raise DesignError(design.source_file, "urdf", f"Pinocchio total mass {mass} kg != design {asm.total_mass_kg} kg")
    pin.computeJointJacobians(model, data, pin.neutral(model))
    for j in asm.joints:
        jid = model.getJointId(j.name)
        idx = model.joints[jid].idx_q
        ok_limits = np.isclose(model.lowerPositionLimit[idx], j.lower_rad, atol=1e-9) and np.isclose(
            model.upperPositionLimit[idx], j.upper_rad, atol=1e-9
        )
        # The joint's axis in its own frame: the angular part of its column of the local Jacobian.
        axis = np.asarray(pin.getJointJacobian(model, data, jid, pin.ReferenceFrame.LOCAL))[3:, model.joints[jid].idx_v]
        ok_axis = np.allclose(axis, j.axis, atol=1e-9)
        ok_effort = np.isclose(model.effortLimit[idx], j.effort_Nm, rtol=1e-9)
        ok_speed = np.isclose(model.velocityLimit[idx], j.velocity_rad_s, rtol=1e-9)
        if not (ok_limits and ok_axis and ok_effort and ok_speed):
            raise DesignError(design.source_file, f"joints.{j.name}", "limits or axis differ between the design and Pinocchio's model of the URDF")
        pj = parsed.joint_map[j.name]
        if not np.allclose(pj.axis, j.axis, atol=1e-9) or not np.isclose(pj.limit.lower, j.lower_rad, atol=1e-9):
            raise DesignError(design.source_file, f"joints.{j.name}", "limits or axis differ between the design and yourdfpy's reading of the URDF")


def _check_urdf_geometry(design, xml: str, meshes: dict[str, bytes]) -> None:
    import tempfile

    import yourdfpy

    with tempfile.TemporaryDirectory(prefix="headdesign-urdf-check-") as tmp:
        path = Path(tmp) / f"{design.name}.urdf"
        for name, data in meshes.items():
            (Path(tmp) / name).parent.mkdir(parents=True, exist_ok=True)
            (Path(tmp) / name).write_bytes(data)
        path.write_text(xml, encoding="utf-8")
        try:
            parsed = yourdfpy.URDF.load(str(path), build_scene_graph=True, load_meshes=True, load_collision_meshes=True)
        except Exception as e:  # yourdfpy raises several exception types
            raise DesignError(design.source_file, "urdf", f"generated URDF's meshes do not load in yourdfpy: {e}") from None
        n_visual = sum(len(link.visuals) for link in parsed.robot.links)
        n_collision = sum(len(link.collisions) for link in parsed.robot.links)
        if len(parsed.scene.geometry) < len(meshes):
            raise DesignError(design.source_file, "urdf", "yourdfpy did not load every mesh of the generated URDF")
        try:
            _, collision, visual = pin.buildModelsFromUrdf(str(path), package_dirs=[tmp])
        except Exception as e:  # Pinocchio raises ValueError/RuntimeError
            raise DesignError(design.source_file, "urdf", f"Pinocchio cannot build the geometry of the generated URDF: {e}") from None
        if visual.ngeoms != n_visual or collision.ngeoms != n_collision:
            raise DesignError(
                design.source_file, "urdf",
                f"Pinocchio built {visual.ngeoms} visual / {collision.ngeoms} collision geometries for {n_visual} / {n_collision} in the URDF",
            )


def check_urdf_dir(designs, out_dir: str | Path) -> list[str]:
    """Differences between the committed URDFs in ``out_dir`` and what the generator writes.

    Returns:
        One message per stale or missing file; empty when ``out_dir`` is up to date.
    """
    problems = []
    for d in designs:
        p = urdf_path(d, out_dir)
        if not p.is_file():
            problems.append(f"{p}: missing (run `headdesign urdf {d.source_file} -o {out_dir}`)")
        elif p.read_text(encoding="utf-8") != build_urdf(d):
            problems.append(f"{p}: differs from what {d.source_file} generates (run `headdesign urdf {d.source_file} -o {out_dir}`)")
        for name, data in mesh_files(d).items():
            m = Path(out_dir) / name
            if not m.is_file():
                problems.append(f"{m}: missing (run `headdesign urdf {d.source_file} -o {out_dir}`)")
            elif m.read_bytes() != data:
                problems.append(f"{m}: differs from the mesh {d.source_file} generates (run `headdesign urdf {d.source_file} -o {out_dir}`)")
    return problems
