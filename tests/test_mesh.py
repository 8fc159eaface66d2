"""A part's shape from a mesh or STEP file: mass properties against closed forms, placement,
units (the catalogue's and a STEP file's own), and every refusal.

Tolerances, and why:
- 1e-9 relative where the file holds the exact numbers of the closed form: boxes with dyadic
  edges (exact in the float32 of binary STL, PLY and GLB, and in mm as in m), N-gon prisms in
  formats that keep float64 (ASCII STL, OBJ at 17 digits), OCCT's exact solids. What remains is
  float64 rounding summed over the faces (~1e-15 each).
- 1e-6 relative for an N-gon prism in binary STL: its vertices are rounded to float32 (24-bit
  significand, relative error <= 2^-24 = 6e-8 per coordinate), and the inertia is a product of
  five lengths: <= 5 * 6e-8 = 3e-7.
- The tessellation of a STEP cylinder (``MeshShape.trimesh()``) is an inscribed polygon prism:
  its volume is short of pi r^2 h by at most 1 - sin(t)/t, t the angle of a chord of sagitta d
  (the linear deflection), about (4/3) d/r.
"""

from __future__ import annotations

import builtins
import math
import os
import pickle
import re

import numpy as np
import pytest
import trimesh

from headdesign.design.mesh import (
    MESH_FORMATS,
    MESH_UNITS,
    STEP_FORMATS,
    STEP_LINEAR_DEFLECTION_REL,
    MeshShape,
    _Refusal,
    _import_ocp,
    _step_volume_properties,
    load_mesh_shape,
)
from headdesign.errors import DesignError, InertiaError

# Dyadic edges, in m: exact in float32, in float64 and times 1000 (62.5, 31.25, 46.875 mm).
A, B, C = 0.0625, 0.03125, 0.046875
CAT = "catalogue.toml"


def box_truth(a=A, b=B, c=C):
    """Volume (m^3) and inertia about the centre at density 1 (m^5) of an a x b x c box."""
    v = a * b * c
    return v, v / 12 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])


def ngon_prism_truth(r, h, n):
    """Volume and inertia about the centre of a prism (axis z, height h) on a regular n-gon of
    circumradius r, at density 1.

    The n-gon is n triangles (0, p_k, p_k+1) with |p| = r and angle t = 2 pi / n at the centre;
    for a triangle with a vertex at the origin, the integral of |x|^2 over it is
    (area / 6)(a.a + b.b + a.b), so the polar moment is J = n (r^2 sin t / 2)(r^2 / 6)(2 + cos t).
    A regular polygon (n >= 3) has isotropic in-plane second moments: J/2 about x and y.
    """
    t = 2 * math.pi / n
    area = n / 2 * r * r * math.sin(t)
    J = n * (r * r * math.sin(t) / 2) * (r * r / 6) * (2 + math.cos(t))
    lateral = h * J / 2 + area * h**3 / 12
    return area * h, np.diag([lateral, lateral, h * J])


def tube_truth(r_in, r_out, h, n):
    v_out, I_out = ngon_prism_truth(r_out, h, n)
    v_in, I_in = ngon_prism_truth(r_in, h, n)
    return v_out - v_in, I_out - I_in


def write(mesh, path, unit, **export):
    """Write ``mesh`` (in m) to ``path`` in ``unit``: the mm file has its vertices x 1000."""
    m = mesh.copy()
    m.apply_scale(1 / MESH_UNITS[unit])
    m.export(path, **export)
    return path


def assert_tensor(I, truth, rtol):
    np.testing.assert_allclose(I, truth, rtol=rtol, atol=rtol * np.max(np.abs(truth)))


def rot_x(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rot_z(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def refusal(excinfo, field):
    """The error's file and field, and its reason (one line)."""
    e = excinfo.value
    assert e.file == CAT
    assert e.field == field
    assert "\n" not in str(e)
    return e.reason


# ---------------------------------------------------------------------------- meshes


@pytest.mark.parametrize("unit", ["mm", "m"])
@pytest.mark.parametrize("ext", [".stl", ".obj", ".ply", ".off", ".glb", ".gltf", ".dae"])
def test_box_matches_closed_form(tmp_path, unit, ext):
    path = write(trimesh.creation.box((A, B, C)), tmp_path / f"box{ext}", unit)
    s = load_mesh_shape(path, unit, origin_m=(0, 0, 0))
    v, I = box_truth()
    assert s.volume_m3 == pytest.approx(v, rel=1e-9, abs=0)
    np.testing.assert_allclose(s.com_m, 0, rtol=0, atol=1e-9 * A)
    assert_tensor(s.unit_inertia_m5, I, 1e-9)
    np.testing.assert_allclose(s.bounds_m, [[-A / 2, -B / 2, -C / 2], [A / 2, B / 2, C / 2]], rtol=1e-9, atol=0)
    assert isinstance(s, MeshShape) and s.path == path.resolve() and s.unit == unit and s.inertia_from == "mesh"


@pytest.mark.parametrize("unit", ["mm", "m"])
def test_ngon_prism_matches_closed_form(tmp_path, unit):
    r, h, n = 0.02, 0.05, 24
    mesh = trimesh.creation.cylinder(radius=r, height=h, sections=n)
    # The premise of the closed form: vertices on a circle of radius r, n of them per ring.
    rho = np.hypot(*mesh.vertices[:, :2].T)
    np.testing.assert_allclose(rho[rho > 0], r, rtol=1e-15, atol=0)
    assert len(np.unique(np.round(np.arctan2(mesh.vertices[:, 1], mesh.vertices[:, 0])[rho > 0], 12))) == n
    v, I = ngon_prism_truth(r, h, n)
    ascii_stl = write(mesh, tmp_path / "cyl.stl", unit, file_type="stl_ascii")  # Python's repr: float64 exactly
    for path in (ascii_stl, write(mesh, tmp_path / "cyl.obj", unit, digits=17)):
        s = load_mesh_shape(path, unit)
        assert s.volume_m3 == pytest.approx(v, rel=1e-9, abs=0)
        np.testing.assert_allclose(s.com_m, 0, rtol=0, atol=1e-9 * r)
        assert_tensor(s.unit_inertia_m5, I, 1e-9)
    # Binary STL keeps float32: see the module docstring.
    s = load_mesh_shape(write(mesh, tmp_path / "cyl_f32.stl", unit), unit)
    assert s.volume_m3 == pytest.approx(v, rel=1e-6, abs=0)
    assert_tensor(s.unit_inertia_m5, I, 1e-6)
    # The n-gon prism is the cylinder to O(1/n^2): 1 - sin(t)/t ~ t^2/6 = 1.1e-2 at n = 24.
    assert s.volume_m3 == pytest.approx(math.pi * r * r * h, rel=(2 * math.pi / n) ** 2 / 6 * 1.01, abs=0)


@pytest.mark.parametrize("unit", ["mm", "m"])
def test_tube_matches_closed_form(tmp_path, unit):
    r_in, r_out, h, n = 0.01, 0.02, 0.05, 32
    mesh = trimesh.creation.annulus(r_min=r_in, r_max=r_out, height=h, sections=n)
    assert sorted(set(np.round(np.hypot(*mesh.vertices[:, :2].T), 15))) == [r_in, r_out]
    s = load_mesh_shape(write(mesh, tmp_path / "tube.stl", unit, file_type="stl_ascii"), unit)
    v, I = tube_truth(r_in, r_out, h, n)
    assert s.volume_m3 == pytest.approx(v, rel=1e-9, abs=0)
    np.testing.assert_allclose(s.com_m, 0, rtol=0, atol=1e-9 * r_out)
    assert_tensor(s.unit_inertia_m5, I, 1e-9)


def test_glb_scene_applies_its_transforms(tmp_path):
    """Two boxes placed by the scene graph: the sum by the parallel-axis theorem."""
    R2 = rot_z(math.pi / 2)
    p1, p2 = np.array([0.25, 0, 0]), np.array([-0.125, 0.5, 0.0625])
    scene = trimesh.Scene()
    for R, p in ((np.eye(3), p1), (R2, p2)):
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R, p * 1000  # the file in mm
        scene.add_geometry(trimesh.creation.box((A * 1000, B * 1000, C * 1000)), transform=T)
    path = tmp_path / "pair.glb"
    scene.export(path)
    s = load_mesh_shape(path, "mm", origin_m=(0, 0, 0))
    v, I0 = box_truth()
    com = (p1 + p2) / 2
    I = np.zeros((3, 3))
    for R, p in ((np.eye(3), p1), (R2, p2)):
        d = p - com
        I += R @ I0 @ R.T + v * (d @ d * np.eye(3) - np.outer(d, d))
    assert s.volume_m3 == pytest.approx(2 * v, rel=1e-9, abs=0)
    np.testing.assert_allclose(s.com_m, com, rtol=1e-9, atol=1e-12)
    assert_tensor(s.unit_inertia_m5, I, 1e-9)


@pytest.mark.parametrize("unit", ["mm", "m"])
def test_placement_moves_com_and_rotates_inertia(tmp_path, unit):
    """The file's box sits off its frame's origin; the part frame has it rotated by rpy (fixed
    axes x, y, z: R = Rz Ry Rx, written out by hand) and translated by origin_m."""
    corner = np.array([0.0078125, -0.015625, 0.03125])
    mesh = trimesh.creation.box((A, B, C))
    mesh.apply_translation(corner + [A / 2, B / 2, C / 2])
    path = write(mesh, tmp_path / "box.stl", unit)
    rpy = (20.0, -35.0, 50.0)
    origin = np.array([0.1, 0.2, -0.3])
    R = rot_z(math.radians(rpy[2])) @ rot_y(math.radians(rpy[1])) @ rot_x(math.radians(rpy[0]))
    s = load_mesh_shape(path, unit, origin_m=origin, rpy_deg=rpy)
    v, I0 = box_truth()
    centre_file = corner + [A / 2, B / 2, C / 2]
    np.testing.assert_allclose(s.rotation, R, rtol=0, atol=1e-15)
    np.testing.assert_allclose(s.com_m, R @ centre_file + origin, rtol=0, atol=1e-12)
    # About the CoM the tensor only turns: the file's offset and origin_m leave it alone
    # (parallel-axis terms cancel exactly between the file's frame and the CoM).
    assert_tensor(s.unit_inertia_m5, R @ I0 @ R.T, 1e-9)
    corners = np.array([[x, y, z] for x in (0, A) for y in (0, B) for z in (0, C)]) + corner
    placed = corners @ R.T + origin
    np.testing.assert_allclose(s.bounds_m, [placed.min(0), placed.max(0)], rtol=0, atol=1e-12)
    np.testing.assert_allclose(s.origin_m, origin, rtol=0, atol=0)
    # origin_m=None centres the placed bounding box at the part origin.
    c = load_mesh_shape(path, unit, rpy_deg=rpy)
    np.testing.assert_allclose(c.bounds_m.sum(axis=0), 0, rtol=0, atol=1e-15)
    np.testing.assert_allclose(c.com_m, 0, rtol=0, atol=1e-15)
    np.testing.assert_allclose(c.origin_m, -(placed.min(0) + placed.max(0)) / 2 + origin, rtol=0, atol=1e-12)
    assert_tensor(c.unit_inertia_m5, R @ I0 @ R.T, 1e-9)
    # The placed mesh is where the numbers say.
    m = c.trimesh()
    np.testing.assert_allclose(m.bounds, c.bounds_m, rtol=0, atol=1e-15)
    assert m.volume == pytest.approx(v, rel=1e-9, abs=0)


def test_inertia_for_a_mass(tmp_path):
    s = load_mesh_shape(write(trimesh.creation.box((A, B, C)), tmp_path / "box.stl", "m"), "m")
    m = 0.25
    assert_tensor(s.inertia_kgm2(m), m / 12 * np.diag([B * B + C * C, A * A + C * C, A * A + B * B]), 1e-9)
    with pytest.raises(DesignError, match="mass_kg"):
        s.inertia_kgm2(0.0)


def test_shape_is_frozen_cached_and_pickles(tmp_path):
    path = write(trimesh.creation.box((A, B, C)), tmp_path / "box.stl", "m")
    s = load_mesh_shape(path, "m")
    with pytest.raises(ValueError, match="read-only"):
        s.com_m[0] = 1.0
    m = s.trimesh()
    m.vertices += 1.0  # a copy: the shape does not move
    assert s.trimesh().bounds[0, 0] == -A / 2
    assert load_mesh_shape(path, "m") is s
    assert pickle.loads(pickle.dumps(s)) == s
    # A changed file is read again, even at the same size and modification time.
    st = path.stat()
    write(trimesh.creation.box((2 * A, B, C)), path, "m")
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns))
    assert path.stat().st_size == st.st_size and path.stat().st_mtime_ns == st.st_mtime_ns
    assert load_mesh_shape(path, "m").volume_m3 == pytest.approx(2 * A * B * C, rel=1e-9, abs=0)


def test_relative_path_is_taken_from_the_catalogue_folder(tmp_path):
    write(trimesh.creation.box((A, B, C)), tmp_path / "box.stl", "m")
    s = load_mesh_shape("box.stl", "m", file=tmp_path / "catalogue.toml")
    assert s.path == (tmp_path / "box.stl").resolve()


def test_inside_out_mesh_is_inverted(tmp_path):
    mesh = trimesh.creation.box((A, B, C))
    mesh.invert()
    assert mesh.volume < 0 and mesh.is_winding_consistent
    s = load_mesh_shape(write(mesh, tmp_path / "inverted.stl", "m"), "m")
    v, I = box_truth()
    assert s.volume_m3 == pytest.approx(v, rel=1e-9, abs=0)
    assert_tensor(s.unit_inertia_m5, I, 1e-9)
    assert s.trimesh().volume == pytest.approx(v, rel=1e-9, abs=0)


def test_open_mesh_needs_convex_hull(tmp_path):
    mesh = trimesh.creation.box((A, B, C))
    open_box = trimesh.Trimesh(mesh.vertices, mesh.faces[1:])
    path = write(open_box, tmp_path / "open.stl", "mm")
    with pytest.raises(DesignError) as e:
        load_mesh_shape(path, "mm", file=CAT, field="camera.mesh")
    reason = refusal(e, "camera.mesh")
    assert "not watertight" in reason and "no defined volume" in reason and 'inertia_from = "convex_hull"' in reason
    s = load_mesh_shape(path, "mm", inertia_from="convex_hull", file=CAT, field="camera.mesh")
    v, I = box_truth()
    assert s.inertia_from == "convex_hull"
    assert s.volume_m3 == pytest.approx(v, rel=1e-9, abs=0)
    assert_tensor(s.unit_inertia_m5, I, 1e-9)
    assert len(s.trimesh().faces) == 11  # the shape stays the file's, only the inertia is the hull's


@pytest.mark.parametrize("ext", [".glb", ".obj", ".dae"])
def test_texture_seams_do_not_open_the_surface(tmp_path, ext):
    """A textured mesh has its vertices split along UV seams (36 for a box): the geometry is
    still closed."""
    mesh = trimesh.creation.box((A, B, C))
    mesh.unmerge_vertices()
    mesh.visual = trimesh.visual.TextureVisuals(uv=np.random.default_rng(0).random((len(mesh.vertices), 2)))
    path = tmp_path / f"textured{ext}"
    mesh.export(path)
    assert not trimesh.load_scene(path).dump()[0].is_watertight
    s = load_mesh_shape(path, "m")
    v, I = box_truth()
    assert s.volume_m3 == pytest.approx(v, rel=1e-9, abs=0)
    assert_tensor(s.unit_inertia_m5, I, 1e-9)


def test_flat_convex_hull_is_refused(tmp_path):
    square = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], [[0, 1, 2], [0, 2, 3]])
    with pytest.raises(DesignError) as e:
        load_mesh_shape(write(square, tmp_path / "square.obj", "mm"), "mm", inertia_from="convex_hull",
                        file=CAT, field="camera.mesh")
    assert "encloses no volume" in refusal(e, "camera.mesh")


def test_inconsistent_winding_is_refused(tmp_path):
    mesh = trimesh.creation.box((A, B, C))
    faces = mesh.faces.copy()
    faces[0] = faces[0][::-1]
    bad = trimesh.Trimesh(mesh.vertices, faces, process=False)
    assert bad.is_watertight and not bad.is_winding_consistent
    with pytest.raises(DesignError) as e:
        load_mesh_shape(write(bad, tmp_path / "flip.ply", "m"), "m", file=CAT, field="camera.mesh")
    reason = refusal(e, "camera.mesh")
    assert "not consistently wound" in reason and 'inertia_from = "convex_hull"' in reason


def test_non_physical_inertia_is_refused(tmp_path):
    """A right box and an inside-out one far from it: watertight, consistently wound (each body
    is), positive volume in total, but the negative body's parallel-axis term makes a moment
    negative."""
    big = trimesh.creation.box((1.0, 1.0, 1.0))
    small = trimesh.creation.box((0.5, 0.5, 0.5))
    small.invert()
    small.apply_translation([10.0, 0, 0])
    both = trimesh.util.concatenate([big, small])
    assert both.is_watertight and both.is_winding_consistent and both.volume > 0
    with pytest.raises(InertiaError) as e:
        load_mesh_shape(write(both, tmp_path / "both.stl", "m"), "m", file=CAT, field="camera.mesh")
    assert "positive definite" in refusal(e, "camera.mesh")


@pytest.mark.parametrize(
    "kwargs, field, pattern",
    [
        (dict(unit=None), "camera.mesh_unit", r"^required, one of mm, m$"),
        (dict(unit="cm"), "camera.mesh_unit", r"must be one of mm, m, got 'cm'"),
        (dict(inertia_from="hull"), "camera.inertia_from", r"must be one of mesh, convex_hull, got 'hull'"),
        (dict(origin_m=(0, math.nan, 0)), "camera.mesh_origin_m", r"3 finite numbers"),
        (dict(origin_m=(0, 0)), "camera.mesh_origin_m", r"3 finite numbers"),
        (dict(rpy_deg=(0, 0, math.inf)), "camera.mesh_rpy_deg", r"3 finite numbers"),
        (dict(rpy_deg="abc"), "camera.mesh_rpy_deg", r"3 finite numbers"),
        (dict(rpy_deg=(True, 0, 0)), "camera.mesh_rpy_deg", r"3 finite numbers"),
    ],
)
def test_bad_arguments_are_refused(tmp_path, kwargs, field, pattern):
    path = write(trimesh.creation.box((A, B, C)), tmp_path / "box.stl", "m")
    args = dict(unit="m") | kwargs
    with pytest.raises(DesignError) as e:
        load_mesh_shape(path, args.pop("unit"), file=CAT, field="camera.mesh", **args)
    assert re.search(pattern, refusal(e, field))


def test_missing_file_and_unknown_format_are_refused(tmp_path):
    with pytest.raises(DesignError) as e:
        load_mesh_shape(tmp_path / "nothing.stl", "mm", file=CAT, field="camera.mesh")
    assert "file not found" in refusal(e, "camera.mesh") and "nothing.stl" in e.value.reason
    (tmp_path / "part.fbx").write_bytes(b"")
    with pytest.raises(DesignError) as e:
        load_mesh_shape(tmp_path / "part.fbx", "mm", file=CAT, field="camera.mesh")
    reason = refusal(e, "camera.mesh")
    assert "'.fbx'" in reason and all(ext in reason for ext in MESH_FORMATS + STEP_FORMATS)


@pytest.mark.parametrize(
    "name, content, pattern",
    [
        ("junk.glb", b"\x00\x01 not a mesh {", r"trimesh cannot read junk\.glb: \w"),
        ("junk.ply", b"\x00\x01 not a mesh {", r"trimesh cannot read junk\.ply"),
        ("junk.stl", b"\x00\x01 not a mesh {", r"holds no triangles"),
        ("points.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\n", r"holds no triangles"),
        ("empty.obj", b"# nothing\n", r"holds no triangles"),
    ],
)
def test_unreadable_or_empty_file_is_refused(tmp_path, name, content, pattern):
    (tmp_path / name).write_bytes(content)
    with pytest.raises(DesignError) as e:
        load_mesh_shape(tmp_path / name, "mm", file=CAT, field="camera.mesh")
    assert re.search(pattern, refusal(e, "camera.mesh"))


def test_scene_without_mesh_geometry_is_refused(tmp_path):
    scene = trimesh.Scene()
    scene.add_geometry(trimesh.PointCloud(np.random.default_rng(0).random((10, 3))))
    scene.export(tmp_path / "points.glb")
    with pytest.raises(DesignError) as e:
        load_mesh_shape(tmp_path / "points.glb", "mm", file=CAT, field="camera.mesh")
    assert "scene with no mesh geometry" in refusal(e, "camera.mesh")


# ---------------------------------------------------------------------------- STEP

@pytest.fixture(scope="module")
def step():
    """OCP's names, and a writer of shapes to STEP in a length unit (restoring the default)."""
    pytest.importorskip("OCP")
    from OCP.BRepPrimAPI import BRepPrimAPI_MakeBox, BRepPrimAPI_MakeCylinder
    from OCP.gp import gp_Pnt
    from OCP.Interface import Interface_Static
    from OCP.STEPControl import STEPControl_AsIs, STEPControl_Writer

    def write_step(shape, path, unit="MM"):
        writer = STEPControl_Writer()
        before = Interface_Static.CVal_s("write.step.unit")
        Interface_Static.SetCVal_s("write.step.unit", unit)
        try:
            writer.Transfer(shape, STEPControl_AsIs)
            writer.Write(str(path))
        finally:
            Interface_Static.SetCVal_s("write.step.unit", before or "MM")
        return path

    return dict(write=write_step, box=BRepPrimAPI_MakeBox, cylinder=BRepPrimAPI_MakeCylinder, pnt=gp_Pnt)


# The STEP box, in mm: off the origin so that an inertia about the origin would show.
SA, SB, SC = 30.0, 20.0, 50.0
CORNER_MM = np.array([5.0, -7.0, 11.0])


@pytest.mark.parametrize("unit, writer_unit", [("mm", "MM"), ("m", "M")])
def test_step_box_matches_closed_form(tmp_path, step, unit, writer_unit):
    box = step["box"](step["pnt"](*CORNER_MM), SA, SB, SC).Shape()
    path = step["write"](box, tmp_path / f"box_{unit}.step", writer_unit)
    if unit == "m":  # the writer's unit really is metres: coordinates of the corner in m
        assert "SI_UNIT($,.METRE.)" in path.read_text() and "(5.E-03,-7.E-03,1.1E-02)" in path.read_text()
    s = load_mesh_shape(path, unit, origin_m=(0, 0, 0))
    v, I = box_truth(SA * 1e-3, SB * 1e-3, SC * 1e-3)
    com = (CORNER_MM + [SA / 2, SB / 2, SC / 2]) * 1e-3
    assert s.volume_m3 == pytest.approx(v, rel=1e-9, abs=0)
    np.testing.assert_allclose(s.com_m, com, rtol=1e-9, atol=0)
    # OCCT's MatrixOfInertia is about the centre of mass, not the origin of the shape's frame
    # (which would add v (|c|^2 E - c c^T), larger by far here), in the tensor convention.
    assert_tensor(s.unit_inertia_m5, I, 1e-9)
    about_origin = I + v * (com @ com * np.eye(3) - np.outer(com, com))
    assert not np.allclose(s.unit_inertia_m5, about_origin, rtol=1e-3)
    np.testing.assert_allclose(s.bounds_m, [CORNER_MM * 1e-3, (CORNER_MM + [SA, SB, SC]) * 1e-3], rtol=1e-9, atol=0)
    m = s.trimesh()
    assert m.is_watertight and m.volume == pytest.approx(v, rel=1e-9, abs=0)  # flat faces: exact


def test_step_rotated_products_of_inertia(tmp_path, step):
    """Off-diagonal terms: OCCT's products of inertia carry the tensor's minus sign, so a
    placement turns the tensor as R I R^T."""
    path = step["write"](step["box"](SA, SB, SC).Shape(), tmp_path / "box.step")
    rpy = (10.0, 25.0, -40.0)
    R = rot_z(math.radians(rpy[2])) @ rot_y(math.radians(rpy[1])) @ rot_x(math.radians(rpy[0]))
    s = load_mesh_shape(path, "mm", rpy_deg=rpy)
    v, I = box_truth(SA * 1e-3, SB * 1e-3, SC * 1e-3)
    assert_tensor(s.unit_inertia_m5, R @ I @ R.T, 1e-9)
    np.testing.assert_allclose(s.com_m, 0, rtol=0, atol=1e-15)
    half = np.abs(R) @ np.array([SA, SB, SC]) * 1e-3 / 2  # half-extents of the turned box
    np.testing.assert_allclose(s.bounds_m, [-half, half], rtol=1e-9, atol=0)


def test_step_two_solids_sum_by_parallel_axis(tmp_path, step):
    from OCP.BRep import BRep_Builder
    from OCP.TopoDS import TopoDS_Compound

    compound = TopoDS_Compound()
    builder = BRep_Builder()
    builder.MakeCompound(compound)
    corners = (np.array([0.0, 0, 0]), np.array([100.0, 40, -20]))
    for c in corners:
        builder.Add(compound, step["box"](step["pnt"](*c), SA, SB, SC).Shape())
    s = load_mesh_shape(step["write"](compound, tmp_path / "two.step"), "mm", origin_m=(0, 0, 0))
    v, I0 = box_truth(SA * 1e-3, SB * 1e-3, SC * 1e-3)
    centres = [(c + [SA / 2, SB / 2, SC / 2]) * 1e-3 for c in corners]
    com = sum(centres) / 2
    I = sum(I0 + v * ((p - com) @ (p - com) * np.eye(3) - np.outer(p - com, p - com)) for p in centres)
    assert s.volume_m3 == pytest.approx(2 * v, rel=1e-9, abs=0)
    np.testing.assert_allclose(s.com_m, com, rtol=1e-9, atol=0)
    assert_tensor(s.unit_inertia_m5, I, 1e-9)


def test_step_cylinder_is_exact_and_its_tessellation_close(tmp_path, step):
    r, h = 12.0, 40.0  # mm
    path = step["write"](step["cylinder"](r, h).Shape(), tmp_path / "cyl.stp")
    s = load_mesh_shape(path, "mm")
    r_m, h_m = r * 1e-3, h * 1e-3
    v = math.pi * r_m**2 * h_m
    lateral = v * (3 * r_m**2 + h_m**2) / 12
    assert s.volume_m3 == pytest.approx(v, rel=1e-9, abs=0)  # the exact solid: no tessellation in it
    np.testing.assert_allclose(s.com_m, 0, rtol=0, atol=1e-15)
    assert_tensor(s.unit_inertia_m5, np.diag([lateral, lateral, v * r_m**2 / 2]), 1e-9)
    np.testing.assert_allclose(s.bounds_m, [[-r_m, -r_m, -h_m / 2], [r_m, r_m, h_m / 2]], rtol=1e-9, atol=0)
    # The tessellation: chords with sagitta <= d, inscribed, so short by at most 1 - sin(t)/t.
    m = s.trimesh()
    d = STEP_LINEAR_DEFLECTION_REL * math.sqrt(2 * (2 * r) ** 2 + h**2)
    t = 2 * math.acos(1 - d / r)
    deficit = 1 - m.volume / v
    assert m.is_watertight and m.is_winding_consistent
    assert 0 < deficit <= 1 - math.sin(t) / t  # here 2.9e-3 <= 5.8e-3 (d = 0.052 mm, d/r = 4.4e-3)
    assert np.all(m.bounds[0] >= s.bounds_m[0] - 1e-12) and np.all(m.bounds[1] <= s.bounds_m[1] + 1e-12)


def test_step_unit_must_be_the_files(tmp_path, step):
    box = step["box"](SA, SB, SC).Shape()
    metres = step["write"](box, tmp_path / "box_m.step", "M")
    with pytest.raises(DesignError) as e:
        load_mesh_shape(metres, "mm", file=CAT, field="camera.mesh")
    assert 'declares its lengths in metre, not mm: if the file is right, set mesh_unit = "m"' in refusal(e, "camera.mesh_unit")
    centimetres = step["write"](box, tmp_path / "box_cm.step", "CM")
    with pytest.raises(DesignError) as e:
        load_mesh_shape(centimetres, "mm", file=CAT, field="camera.mesh")
    assert "declares its lengths in centimetre, not one of mm, m" in refusal(e, "camera.mesh_unit")


def test_step_without_length_unit_is_refused(tmp_path, step):
    path = step["write"](step["box"](SA, SB, SC).Shape(), tmp_path / "box.step")
    text = path.read_text()
    units = re.search(r"GLOBAL_UNIT_ASSIGNED_CONTEXT\s*\(\((#\d+),(#\d+),(#\d+)\)\)", text)
    assert "LENGTH_UNIT()" in text.split(f"{units.group(1)} =")[1].split(";")[0]  # the first is the length unit
    path.write_text(text.replace(units.group(0), f"GLOBAL_UNIT_ASSIGNED_CONTEXT(({units.group(2)},{units.group(3)}))"))
    with pytest.raises(DesignError) as e:
        load_mesh_shape(path, "mm", file=CAT, field="camera.mesh")
    assert "declares no length unit" in refusal(e, "camera.mesh_unit")


def test_step_scaling_follows_occts_own_unit(tmp_path, step):
    """OCCT converts the file to xstep.cascade.unit on reading (mm unless changed): with it set
    to metres the numbers in m do not change."""
    from OCP.Interface import Interface_Static

    path = step["write"](step["box"](SA, SB, SC).Shape(), tmp_path / "box.step")
    Interface_Static.SetCVal_s("xstep.cascade.unit", "M")
    try:
        s = load_mesh_shape(path, "mm")
    finally:
        Interface_Static.SetCVal_s("xstep.cascade.unit", "MM")
    v, I = box_truth(SA * 1e-3, SB * 1e-3, SC * 1e-3)
    assert s.volume_m3 == pytest.approx(v, rel=1e-9, abs=0)
    assert_tensor(s.unit_inertia_m5, I, 1e-9)


def test_step_surfaces_without_solid_need_convex_hull(tmp_path, step):
    from OCP.BRep import BRep_Builder
    from OCP.TopAbs import TopAbs_FACE
    from OCP.TopExp import TopExp_Explorer
    from OCP.TopoDS import TopoDS_Compound

    faces = TopoDS_Compound()
    builder = BRep_Builder()
    builder.MakeCompound(faces)
    explorer = TopExp_Explorer(step["box"](SA, SB, SC).Shape(), TopAbs_FACE)
    while explorer.More():
        builder.Add(faces, explorer.Current())
        explorer.Next()
    path = step["write"](faces, tmp_path / "faces.step")
    with pytest.raises(DesignError) as e:
        load_mesh_shape(path, "mm", file=CAT, field="camera.mesh")
    reason = refusal(e, "camera.mesh")
    assert "no solid" in reason and 'inertia_from = "convex_hull"' in reason
    s = load_mesh_shape(path, "mm", inertia_from="convex_hull")
    v, I = box_truth(SA * 1e-3, SB * 1e-3, SC * 1e-3)
    assert s.volume_m3 == pytest.approx(v, rel=1e-9, abs=0)
    assert_tensor(s.unit_inertia_m5, I, 1e-9)


def test_step_inside_out_solid_is_refused(step):
    """OCCT's reader repairs a file's face orientations, so an inside-out solid is made in
    memory and given to the part of the loader that sums the solids."""
    names = _import_ocp()
    with pytest.raises(_Refusal, match=r"solid 1 .* volume -30000 \(inside-out"):
        _step_volume_properties(names, step["box"](SA, SB, SC).Shape().Reversed())


def test_unreadable_step_is_refused(tmp_path, step):
    (tmp_path / "junk.step").write_text("ISO-10303-21;\nnot really\n")
    with pytest.raises(DesignError) as e:
        load_mesh_shape(tmp_path / "junk.step", "mm", file=CAT, field="camera.mesh")
    assert "OCCT cannot read junk.step as STEP" in refusal(e, "camera.mesh")


def test_missing_ocp_names_the_extra(tmp_path, step, monkeypatch):
    path = step["write"](step["box"](SA, SB, SC).Shape(), tmp_path / "no_ocp.step")
    real_import = builtins.__import__

    def no_ocp(name, *args, **kwargs):
        if name == "OCP" or name.startswith("OCP."):
            raise ImportError(f"No module named {name!r}")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_ocp)
    with pytest.raises(DesignError) as e:
        load_mesh_shape(path, "mm", file=CAT, field="camera.mesh")
    assert refusal(e, "camera.mesh") == 'reading STEP needs OCP: pip install "headdesign[cad]" (cadquery-ocp)'

