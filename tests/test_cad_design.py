"""Mesh parts in designs: the BBCPD from CAD (studies/designs/bbcpd_cad.toml), its URDF with
meshes in yourdfpy, Pinocchio (with geometry) and MuJoCo, and its torques against the box design.

Truths: trimesh reading the part files directly, MuJoCo's own reading of the URDF, closed forms
of the parts' shapes (make_parts.py's dimensions), and the gravity torque of a CoM offset."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import trimesh

from headdesign.design import build_assembly, load_design
from headdesign.design.urdf import check_urdf_dir, mesh_files, write_urdf
from headdesign.dynamics import build_head_model

ROOT = Path(__file__).resolve().parents[1]
DESIGNS = ROOT / "studies" / "designs"
PARTS = DESIGNS / "parts"
G = 9.81


@pytest.fixture(scope="module")
def cad():
    return load_design(DESIGNS / "bbcpd_cad.toml")


@pytest.fixture(scope="module")
def box():
    return load_design(DESIGNS / "bbcpd.toml")


def test_mesh_parts_carry_the_files_mass_properties(cad):
    # trimesh on the committed STL, in mm -> m, its bounding box centred at the part origin.
    for comp in ("camera", "servo", "transmission_frame"):
        m = trimesh.load(PARTS / f"{comp}.stl")
        m.apply_scale(1e-3)
        m.apply_translation(-m.bounds.mean(axis=0))
        c = getattr(cad.catalogue, comp)
        assert c.mesh is not None
        np.testing.assert_allclose(c.com_m, m.center_mass, atol=1e-12)
        (solid,) = c.solids()
        want = m.moment_inertia * c.mass_kg / m.volume
        np.testing.assert_allclose(solid.lump_inertia, want, rtol=1e-9, atol=1e-15)
        assert c.solid_volume_m3() == pytest.approx(m.volume, rel=1e-12)


def test_the_camera_com_is_where_its_housing_and_lens_put_it(cad):
    # make_parts.py: 30 x 40 x 40 mm housing, lens 16 mm across and 15 mm long along +x, the
    # whole 45 mm deep, centred on the box: housing centre at x = -7.5 mm, lens at +15 mm.
    V_h, x_h = 30 * 40 * 40, -7.5
    V_l, x_l = math.pi * 8**2 * 15, 15.0
    x_bar = (V_h * x_h + V_l * x_l) / (V_h + V_l) * 1e-3
    # The STL's lens is a polygon inside the circle: its area short by (1 - sin t / t) <= 1e-3 here.
    assert cad.catalogue.camera.com_m[0] == pytest.approx(x_bar, rel=2e-4)
    assert abs(cad.catalogue.camera.com_m[1]) < 1e-12 and abs(cad.catalogue.camera.com_m[2]) < 1e-9


def test_the_open_frame_mesh_is_the_box_models_frame(cad, box):
    # The frame part is the same solid the box model composes from four bars: same link inertia.
    y_cad = build_assembly(cad).link_parts("transmission_frame")[0].inertia
    y_box = build_assembly(box).link_parts("transmission_frame")[0].inertia
    np.testing.assert_allclose(y_cad.inertia, y_box.inertia, rtol=1e-9, atol=1e-12 * np.abs(y_box.inertia).max())
    np.testing.assert_allclose(y_cad.lever, y_box.lever, atol=1e-12)


def test_cad_tilt_gravity_torque_is_the_cameras_offset(cad, box):
    """At tilt 0 the box BBCPD's load is balanced (Sec. 3); in the CAD one both cameras' CoM sits
    x_bar behind their optical centres (their pan axes), and the servos' shafts shift their CoMs
    along z, which gravity does not turn at 0 deg: tau = 2 m_cam g x_bar about the tilt axis."""
    q = np.zeros(3)
    heads = {d.name: build_head_model(d) for d in (cad, box)}
    tau = {n: pin.computeGeneralizedGravity(h.model, h.data, q)[h.v_index("tilt")] for n, h in heads.items()}
    assert abs(tau["bbcpd"]) < 1e-12
    x_bar = cad.catalogue.camera.com_m[0]
    # The tilt axis is -y: a CoM behind the axis (x < 0) under gravity (-z) tips the head up (+);
    # the servo holds it with the opposite torque, tau = g(q) = 2 m g x_bar < 0.
    want = 2 * cad.catalogue.camera.mass_kg * G * x_bar
    assert tau["bbcpd_cad"] == pytest.approx(want, rel=1e-6)


def test_cad_urdf_loads_with_its_meshes_in_pinocchio_and_mujoco(cad, tmp_path):
    mujoco = pytest.importorskip("mujoco")
    path = write_urdf(cad, tmp_path)
    assert sorted(p.name for p in (tmp_path / "meshes" / "bbcpd_cad").iterdir()) == ["camera.stl", "servo.stl", "transmission_frame.stl"]
    model, collision, visual = pin.buildModelsFromUrdf(str(path), package_dirs=[str(tmp_path)])
    assert collision.ngeoms == visual.ngeoms > 0
    kinds = {type(o.geometry).__name__ for o in collision.geometryObjects}
    assert "BVHModelOBBRSS" in kinds and "Box" in kinds
    # MuJoCo reads the same file (meshes by their relative names) with the same moving masses
    # and the same tilt-link inertia as Pinocchio (the root link's mass is the world's in MuJoCo).
    mj = mujoco.MjModel.from_xml_path(str(path))
    assert mj.nmesh == 3
    assert float(mj.body_mass[1:].sum()) == pytest.approx(sum(model.inertias[i].mass for i in range(1, model.njoints)), rel=1e-9)
    bid = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_BODY, "transmission_frame")
    Y = model.inertias[model.getJointId("tilt")]
    assert mj.body_mass[bid] == pytest.approx(Y.mass, rel=1e-9)
    np.testing.assert_allclose(np.sort(mj.body_inertia[bid]), np.sort(np.linalg.eigvalsh(Y.inertia)), rtol=1e-7)
    # The folder moves: relative mesh names.
    moved = tmp_path.parent / (tmp_path.name + "_moved")
    path.parent.rename(moved)
    model2, collision2, _ = pin.buildModelsFromUrdf(str(moved / path.name), package_dirs=[str(moved)])
    assert collision2.ngeoms == collision.ngeoms


def test_urdf_check_covers_the_meshes(cad, tmp_path):
    write_urdf(cad, tmp_path)
    assert check_urdf_dir([cad], tmp_path) == []
    stl = tmp_path / "meshes" / "bbcpd_cad" / "camera.stl"
    stl.write_bytes(stl.read_bytes()[:-50] + bytes(50))
    (problem,) = check_urdf_dir([cad], tmp_path)
    assert "camera.stl" in problem and "differs" in problem
    stl.unlink()
    (problem,) = check_urdf_dir([cad], tmp_path)
    assert "camera.stl" in problem and "missing" in problem


def test_mesh_files_are_the_placed_parts_in_metres(cad):
    files = mesh_files(cad)
    m = trimesh.load(trimesh.util.wrap_as_stream(files["meshes/bbcpd_cad/servo.stl"]), file_type="stl")
    # The servo: 40 x 20 x 40.5 mm (make_parts.py), centred on its part frame.
    np.testing.assert_allclose(m.bounds, [[-0.020, -0.010, -0.02025], [0.020, 0.010, 0.02025]], atol=1e-7)


def test_step_parts_give_the_stl_parts_mass_properties():
    pytest.importorskip("OCP")
    from headdesign.design.mesh import load_mesh_shape

    for comp in ("camera", "servo", "transmission_frame"):
        step = load_mesh_shape(PARTS / f"{comp}.step", "mm")
        stl = load_mesh_shape(PARTS / f"{comp}.stl", "mm")
        # The STL is the STEP's tessellation at 0.01 mm: the lens and shaft cylinders' chords.
        assert stl.volume_m3 == pytest.approx(step.volume_m3, rel=1e-4)
        np.testing.assert_allclose(stl.com_m, step.com_m, atol=1e-6)
        np.testing.assert_allclose(stl.unit_inertia_m5, step.unit_inertia_m5, rtol=2e-4, atol=1e-4 * np.abs(step.unit_inertia_m5).max())
        np.testing.assert_allclose(stl.bounds_m, step.bounds_m, atol=1e-7)


def test_parts_match_the_catalogue_boxes(cad):
    # make_parts.py sizes each part from the catalogue: its bounding box is the catalogue's size_m.
    base = load_design(DESIGNS / "bbcpd.toml").catalogue
    for comp in ("camera", "servo", "transmission_frame"):
        shape = getattr(cad.catalogue, comp).mesh
        np.testing.assert_allclose(shape.bounds_m[1] - shape.bounds_m[0], getattr(base, comp).size_m, atol=1e-9)


def test_fig12_compares_the_cad_head_with_the_fitted_bbcpd():
    """studies/fig12.toml runs bbcpd_cad beside the fitted BBCPD. At 0 deg (the ramp) the CAD
    head's cameras, their CoM x_bar behind the axis, take 2 m g |x_bar| off the torque; at 90 deg
    (cruise, no acceleration) that offset is vertical and the servos' shaft-side CoM shifts cancel
    between the upright and the hanging servo: the same torque as the box head."""
    from headdesign.checks.fig12 import run_fig12
    from headdesign.checks.registry import load_study

    res = run_fig12(load_study(ROOT / "studies" / "fig12.toml"))
    c = res.compared["bbcpd_cad"]
    assert c["against"] == "bbcpd"
    cad = load_design(DESIGNS / "bbcpd_cad.toml")
    x_bar = cad.catalogue.camera.com_m[0]
    assert c["gravity_part_Nm"]["0"] == pytest.approx(2 * cad.catalogue.camera.mass_kg * G * x_bar, rel=1e-6)
    r90 = c["readouts_Nm"]["90"]
    assert r90["bbcpd_cad"] == pytest.approx(r90["bbcpd"], rel=1e-9)
    r0 = c["readouts_Nm"]["0"]
    assert r0["bbcpd_cad"] - r0["bbcpd"] == pytest.approx(c["gravity_part_Nm"]["0"] + c["inertia_part_Nm"]["0"], abs=1e-12)
    assert c["loads"]["bbcpd_cad"]["mass_kg"] == pytest.approx(c["loads"]["bbcpd"]["mass_kg"], rel=1e-12)
