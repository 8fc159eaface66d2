"""Clearance along motions and over Monte Carlo placements: the envelope's no_self_collision and
min_clearance, the sweep's min_clearance_mm column.

Truths: coal's distance of every pair at every sample of every variant (brute force, the objects
moved by hand), closed forms of the BBCPD's gaps (the 5 mm bearing gap of the assembly, the
pose module's corner sweeping past the frame's side bar), and a contact angle computed by hand."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from headdesign.checks.clearance import motion_set_clearance, object_offsets, part_of_object
from headdesign.checks.motions import Motion
from headdesign.collision import clearance_of_variants, collision_model_for_design, path_configurations
from headdesign.design import build_assembly, load_design
from headdesign.dynamics import build_inertial_basis
from headdesign.dynamics.trajectory import build_saccade

ROOT = Path(__file__).resolve().parents[1]
DESIGNS = ROOT / "studies" / "designs"
r = math.radians


@pytest.fixture(scope="module")
def bbcpd():
    return load_design(DESIGNS / "bbcpd.toml")


@pytest.fixture(scope="module")
def cm(bbcpd):
    return collision_model_for_design(bbcpd)


def _brute(cm, Q, offsets):
    """Every checked pair at every sample of every variant, each object moved by hand."""
    gd = cm.geom_data
    objs = cm.geom_model.geometryObjects
    out = np.full(len(offsets), np.inf)
    for q in Q:
        pin.updateGeometryPlacements(cm.model, cm.data, cm.geom_model, gd, q)
        base = [pin.SE3(gd.oMg[g]) for g in range(len(objs))]
        for s in range(len(offsets)):
            for g, o in enumerate(objs):
                R_joint = base[g].rotation @ np.asarray(o.placement.rotation).T
                gd.oMg[g] = pin.SE3(base[g].rotation, base[g].translation + R_joint @ offsets[s, g])
            pin.computeDistances(cm.geom_model, gd)
            out[s] = min(out[s], min(res.min_distance for res in gd.distanceResults))
    return out


def test_variants_equal_brute_force(cm):
    traj = build_saccade({"tilt": (r(-30), r(30)), "left_pan": (r(-55), r(55)), "right_pan": (r(-55), r(55))},
                         r(180), r(1000), r(20000), joints=("tilt", "left_pan", "right_pan"))
    Q = path_configurations(cm, traj, step_rad=r(1.0))
    G = len(cm.geom_model.geometryObjects)
    rng = np.random.default_rng(3)
    offsets = np.vstack([np.zeros((1, G, 3)), rng.uniform(-1e-3, 1e-3, (6, G, 3))])
    want = _brute(cm, Q, offsets)
    # Every candidate kept (no cap, no refinement): the same minimum as brute force, exactly.
    exact = clearance_of_variants(cm, Q, offsets, refine=False, per_pair=10**9)
    np.testing.assert_allclose(exact.min_distance_m, want, rtol=0, atol=1e-12)
    # The default: at most 48 samples per near-critical pair, then a refinement between samples;
    # never above brute force by more than the cap's spacing allows here, and the nominal exact.
    default = clearance_of_variants(cm, Q, offsets)
    assert default.min_distance_m[0] <= want[0] + 1e-12
    assert np.all(default.min_distance_m <= want + 2e-5)


def test_path_steps_are_at_most_the_step(cm):
    traj = build_saccade({"tilt": (r(-60), r(60))}, r(180), r(1000), r(20000), joints=("tilt", "left_pan", "right_pan"))
    Q = path_configurations(cm, traj, step_rad=r(0.1))
    assert np.max(np.abs(np.diff(Q, axis=0))) <= r(0.1) * (1 + 1e-9)
    np.testing.assert_allclose(Q[[0, -1], cm.q_index("tilt")], [r(-60), r(60)], atol=1e-12)


def test_bearing_gap_is_five_mm_and_a_placement_moves_it_by_its_offset(cm, bbcpd):
    """The assembly leaves a 5 mm bearing gap between the frame and the left bracket (assembly.py);
    moving the bracket 1 mm toward the frame along y closes it to 4 mm, exactly."""
    basis = build_inertial_basis(bbcpd)
    k = cm.pairs.index(("left_braced_frame_0", "transmission_frame_2"))
    q0 = cm.neutral()
    assert cm.distances(q0)[k] == pytest.approx(0.005, abs=1e-9)
    P = len(basis.names)
    ao = np.zeros((2, P, 3))
    ao[1, basis.part_index("left_braced_frame"), 1] = -0.001  # the left bracket, 1 mm toward the frame (-y)
    off = object_offsets(cm, basis, ao)
    g = [o.name for o in cm.geom_model.geometryObjects].index("left_braced_frame_0")
    np.testing.assert_allclose(off[1, g], [0.0, -0.001, 0.0], atol=1e-15)
    v = clearance_of_variants(cm, q0[None, :], off, refine=False)
    # The nominal: the closest pair at neutral (the bearing gap is it, or something nearer).
    assert v.min_distance_m[0] == pytest.approx(cm.clearance(q0)[0], abs=1e-12)
    assert v.min_distance_m[1] == pytest.approx(0.004, abs=1e-9)
    assert cm.pairs[v.pair[1]] == ("left_braced_frame_0", "transmission_frame_2")


def test_pose_module_corner_passes_the_side_bar_at_the_closed_form(cm, bbcpd):
    """At pan angle a the left pose module (a 60 x 60 mm square on the pan axis, 64 mm from the
    frame centre) reaches y = p + h (cos a + sin a), h its half side; the frame's inner side bar
    is at half its inner width. The clearance is the difference (nothing else is nearer)."""
    cat, lay = bbcpd.catalogue, bbcpd.layout
    h = cat.pose_module.size_m[0] / 2
    a = r(55)
    want = cat.transmission_frame.inner_width_m / 2 - (lay.pan_offset_m + h * (math.cos(a) + math.sin(a)))
    q = cm.neutral()
    q[cm.q_index("left_pan")] = a
    k = cm.pairs.index(("transmission_frame_2", "left_pose_module"))
    assert cm.distances(q)[k] == pytest.approx(want, abs=1e-9)


def test_contact_angle_by_hand_fails_no_self_collision_past_it():
    """The BBCPD with its rings 190 mm in front of the tilt axis: the bottom bar's front edge meets
    the rings' back face where r sin(theta + beta) = X (tests/test_collision.py derives 69.40 deg
    from the placements). A tilt to 65 deg clears them; to 75 deg penetrates."""
    design = load_design(DESIGNS / "bbcpd.toml").with_values({"layout.calibration_distance_m": 0.19})
    asm = build_assembly(design)
    frame = next(p for p in asm.parts if p.name == "transmission_frame")
    bottom = frame.solids[0]  # the bottom bar (components.TransmissionFrame.boxes: bottom first)
    ring = next(p for p in asm.parts if p.name == "left_calibration_object").solids[0]
    z_axis = design.layout.tilt_axis_above_base_m
    # The bar's front-bottom edge in the tilt frame (x forward, z up from the axis) and the ring's back face.
    ex, ez = bottom.center_m[0] + bottom.size_m[0] / 2, bottom.center_m[2] - bottom.size_m[2] / 2
    X = ring.center_m[0] - ring.size_m[0] / 2
    rad, beta = math.hypot(ex, ez), math.atan2(ex, -ez)
    theta = math.asin(X / rad) - beta  # a positive tilt swings the bottom of the frame forward
    assert 0 < theta < r(90) and ring.center_m[2] + ring.size_m[2] / 2 > z_axis + ez * math.cos(theta)
    cm = collision_model_for_design(design)
    for end, touches in ((theta - r(4), False), (theta + r(4), True)):
        traj = build_saccade({"tilt": (0.0, end)}, r(60), r(240), None, joints=("tilt", "left_pan", "right_pan"))
        c = motion_set_clearance(design, [Motion("tilt", traj)], cm=cm)
        assert (c.min_distance_m[0] <= 0) == touches, (math.degrees(end), c.min_distance_m[0], c.pair[0])
        if touches:
            assert set(c.pair[0]) == {"left_calibration_object", "transmission_frame_0"} or \
                set(c.pair[0]) == {"right_calibration_object", "transmission_frame_0"}
    # Back from the deepest posture: the smallest distance is at the start (t = 0), and where the
    # motion passes the contact angle its clearance crosses zero.
    back = build_saccade({"tilt": (theta + r(4), 0.0)}, r(60), r(240), None, joints=("tilt", "left_pan", "right_pan"))
    c = motion_set_clearance(design, [Motion("back", back)], cm=cm)
    assert c.time_s[0] == pytest.approx(0.0, abs=1e-12) and c.motion[0] == "back" and c.per_motion["back"][2] == c.time_s[0]


def test_part_of_object_names():
    parts = ("transmission_frame", "left_pose_module", "left_pan_servo")
    assert part_of_object("transmission_frame_2", parts) == 0
    assert part_of_object("left_pose_module", parts) == 1
    with pytest.raises(KeyError):
        part_of_object("wheel_0", parts)


def _clear_envelope(tmp_path) -> Path:
    """The BBCPD with its rings at 190 mm, a tilt saccade to 75 deg into them, 8 placements."""
    import shutil

    shutil.copytree(ROOT / "studies", tmp_path / "studies")
    d = tmp_path / "studies" / "designs" / "bbcpd.toml"
    d.write_text(d.read_text(encoding="utf-8").replace("calibration_distance_m = 0.25", "calibration_distance_m = 0.19"), encoding="utf-8")
    env = tmp_path / "studies" / "clear.toml"
    env.write_text('''schema_version = 1
kind = "envelope"
title = "clearance"
[servos]
s = "servos/ht_s_4315.toml"
[designs.bbcpd]
file = "designs/bbcpd.toml"
servos = { tilt = "s", left_pan = "s", right_pan = "s" }
[motions.up]
kind = "saccade"
speed_deg_s = 60.0
accel_deg_s2 = 240.0
start_deg = { tilt = 0.0 }
end_deg = { tilt = 75.0 }
[tolerances]
samples = 8
assembly_offset_m = { default = 0.001 }
[requirements.no_self_collision]
samples = 8
[requirements.min_clearance]
min_mm = 1.0
samples = 8
[requirements.total_mass]
max_kg = 6.0
''', encoding="utf-8")
    return env


def test_envelope_holds_the_clearance_and_reports_the_usable_range(tmp_path):
    """An envelope file on the BBCPD with its rings at 190 mm: the tilt saccade to 75 deg runs the
    frame into them (contact at 69.40 deg by hand, above), so no_self_collision fails; its usable
    tilt range ends there; min_clearance holds the same distance to 1 mm."""
    from headdesign.checks.envelope import run_envelope
    from headdesign.checks.envelope_file import load_envelope

    env = _clear_envelope(tmp_path)
    res = run_envelope(load_envelope(env), workers=1, progress=False)
    by = {r.requirement: r for r in res.results}
    assert by["no_self_collision"].status == "fail" and by["no_self_collision"].nominal < 0
    assert by["min_clearance"].status == "fail" and by["min_clearance"].samples == 9
    assert by["min_clearance"].worst <= by["min_clearance"].nominal  # the worst of the placements, the smallest
    assert by["total_mass"].status == "pass"
    up = res.clearances["bbcpd"]["usable_ranges"]["tilt"]["upper"]
    assert up["kind"] == "contact" and up["angle_deg"] == pytest.approx(69.398870, abs=1e-4)
    assert not res.passed and "no_self_collision" in res.table()
    cl = res.clearances["bbcpd"]
    # 18 collision boxes: 8 on the base, 6 on the tilt link (4 bars, 2 pan servos), 2 on each pan
    # link: C(8,2) + C(6,2) + 2 C(2,2) = 45 on one body; 3 mating faces (the tilt servo on its bar,
    # each pan servo under its pose module); the rest of the C(18,2) = 153 are checked.
    assert cl["pairs_excluded"] == {"same body": 45, "adjacent, in contact when assembled": 3}
    assert cl["pairs_checked"] == 153 - 48
    u = cl["usable_ranges"]["tilt"]
    lim = load_design(tmp_path / "studies" / "designs" / "bbcpd.toml").joints["tilt"]
    assert (u["start_rad"], u["lower_limit_rad"], u["upper_limit_rad"]) == (0.0, lim.lower_rad, lim.upper_rad)
    # Looking down, the frame's top bar (its second box) swings forward into the rings too.
    assert u["lower"]["kind"] == "contact" and lim.lower_rad < u["lower"]["angle_rad"] < 0 and "transmission_frame_1" in u["lower"]["pair"]
    # The frame keeps swinging into the rings past the contact: deepest at the motion's end.
    pm = cl["per_motion"]["up"]
    assert pm["min_m"] == by["no_self_collision"].nominal == cl["nominal_min_m"]
    assert pm["time_s"] == pytest.approx(res.motions["up"]["duration_s"], abs=0.01)
    assert cl["nominal_motion"] == "up" and cl["monte_carlo_samples"] == 8
    assert cl["worst_m"] == by["min_clearance"].worst
    assert res.to_dict()["designs"]["bbcpd"]["requirements"][0]["sense"] in ("at_least", "at_most")


def test_the_worst_placement_exported_as_glb_is_the_interference_found(tmp_path, capsys):
    """``envelope --glb``: the GLB holds every collision object as a node (named as the part) and
    the worst pair's nearest points; coal, given the two parts as the GLB stores them (shapes
    rebuilt from its meshes, at its node transforms), finds the same penetration; the sample is
    the one the requirement names as its worst."""
    import json

    import coal
    import trimesh

    from headdesign.cli import main

    env = _clear_envelope(tmp_path)
    out = tmp_path / "models"
    assert main(["envelope", str(env), "--glb", str(out), "--json", str(tmp_path / "e.json"), "--workers", "1"]) == 1
    printed = capsys.readouterr().out
    glb = out / "bbcpd_worst_clearance.glb"
    line = next(ln for ln in printed.splitlines() if ln.startswith(f"wrote {glb}"))
    req = next(r for r in json.loads((tmp_path / "e.json").read_text())["designs"]["bbcpd"]["requirements"] if r["requirement"] == "min_clearance")
    which = "nominal design" if req["worst_sample"] == 0 else f"Monte Carlo sample {req['worst_sample']}"
    assert which in line, (line, req["worst_sample"])

    scene = trimesh.load(glb)
    cm = collision_model_for_design(load_design(tmp_path / "studies" / "designs" / "bbcpd.toml"))
    names = {o.name for o in cm.geom_model.geometryObjects}
    assert set(scene.graph.nodes_geometry) == names | {"nearest_points"}
    pair = line.split("), ")[1].split(", motion")[0].split(" – ")
    shapes = []
    for name in pair:
        T, g = scene.graph[name]
        m = scene.geometry[g]
        assert len(m.vertices) == 8, name  # the BBCPD's parts are boxes: coal's signed distance inside them
        ext = m.vertices.max(axis=0) - m.vertices.min(axis=0)
        centre = T[:3, :3] @ m.vertices.mean(axis=0) + T[:3, 3]
        shapes.append((coal.Box(*ext), coal.Transform3s(T[:3, :3], centre)))
    req_d, res_d = coal.DistanceRequest(), coal.DistanceResult()
    req_d.enable_signed_distance = True
    d = coal.distance(shapes[0][0], shapes[0][1], shapes[1][0], shapes[1][1], req_d, res_d)
    T, g = scene.graph["nearest_points"]
    seg = np.asarray(scene.geometry[g].vertices)
    reported = float(line.split("smallest clearance ")[1].split(" mm")[0]) * 1e-3
    assert d < 0 and reported < 0  # the frame runs into the rings
    assert d == pytest.approx(reported, abs=1e-5)
    assert np.linalg.norm(seg[1] - seg[0]) == pytest.approx(abs(reported), abs=1e-5)
    assert reported == pytest.approx(req["worst"], abs=1e-3)  # the instant nearest the refined minimum


def test_glb_without_a_clearance_requirement_is_refused(tmp_path, capsys):
    from headdesign.cli import main

    env = _clear_envelope(tmp_path)
    text = env.read_text()
    env.write_text(text[:text.index("[requirements.no_self_collision]")] + "[requirements.total_mass]\nmax_kg = 6.0\n")
    out = tmp_path / "models"
    assert main(["envelope", str(env), "--glb", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--glb" in err[0] and "no clearance requirement" in err[0], err
    assert not out.exists()


def test_the_collision_scene_holds_the_cad_parts_meshes_whole():
    """collision_scene on the CAD BBCPD: each part that is a mesh (coal's BVH, from the URDF's
    STL) is a node whose closed mesh has the volume trimesh computes from the part's own STL file
    (mm, so x 1e-9 m^3), and its bounding box sits where Pinocchio places the object."""
    import trimesh

    from headdesign.collision import collision_scene

    d = load_design(DESIGNS / "bbcpd_cad.toml")
    cm = collision_model_for_design(d)
    scene = collision_scene(cm, cm.neutral())
    stl = {"transmission_frame": "transmission_frame.stl", "camera": "camera.stl", "servo": "servo.stl"}
    checked = 0
    for g, obj in enumerate(cm.geom_model.geometryObjects):
        if not hasattr(obj.geometry, "tri_indices"):
            continue
        part = next(k for k in stl if k in obj.name)
        want = trimesh.load(DESIGNS / "parts" / stl[part]).volume * 1e-9
        T, geom = scene.graph[obj.name]
        m = scene.geometry[geom]
        assert m.volume == pytest.approx(want, rel=1e-6), obj.name  # STL vertices are float32 (assimp scales them so)
        placed = m.copy()
        placed.apply_transform(T)
        M = cm.geom_data.oMg[g]
        local = np.asarray(obj.geometry.vertices())
        np.testing.assert_allclose(placed.bounds, np.array([(local @ M.rotation.T + M.translation).min(0), (local @ M.rotation.T + M.translation).max(0)]),
                                   atol=1e-12)
        checked += 1
    assert checked >= 3
