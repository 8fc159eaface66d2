"""Self-collision and clearance (headdesign.collision), each against an independent truth:
closed-form distances of a hand-written URDF, the assembly's own placements, a contact angle
derived by hand from the box geometry, and romeo's SRDF and meshes (trimesh's reading)."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from headdesign.collision import (
    CollisionModel,
    clearance_along,
    collision_model_for_design,
    collision_model_from_urdf,
    usable_range,
)
from headdesign.design import build_assembly
from headdesign.dynamics.model import example_robot_urdf
from headdesign.errors import StudyError

# -- 1. closed form: a hand-written two-link URDF ----------------------------------------------

BLOCK_C = np.array([0.0, 0.35, 0.0])   # fixed block on the base, centre, m
BLOCK_H = np.array([0.05, 0.03, 0.05])  # its half-sizes, m
BALL_L, BALL_R = 0.33, 0.02             # ball on the arm: centre at x = L in the arm frame, radius, m
BAR_C, BAR_H = 0.12, np.array([0.08, 0.01, 0.02])  # bar on the arm: centre on the arm's x, half-sizes, m
INERTIAL = '<inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>'
TWO_LINK = f"""<?xml version="1.0"?>
<robot name="two_link">
  <link name="base">{INERTIAL}
    <collision name="block"><origin xyz="{BLOCK_C[0]} {BLOCK_C[1]} {BLOCK_C[2]}"/><geometry><box size="{2 * BLOCK_H[0]} {2 * BLOCK_H[1]} {2 * BLOCK_H[2]}"/></geometry></collision>
  </link>
  <link name="arm">{INERTIAL}
    <collision name="ball"><origin xyz="{BALL_L} 0 0"/><geometry><sphere radius="{BALL_R}"/></geometry></collision>
    <collision name="bar"><origin xyz="{BAR_C} 0 0"/><geometry><box size="{2 * BAR_H[0]} {2 * BAR_H[1]} {2 * BAR_H[2]}"/></geometry></collision>
  </link>
  <joint name="hinge" type="revolute"><parent link="base"/><child link="arm"/><origin xyz="0 0 0"/>
    <axis xyz="0 0 1"/><limit lower="-3.1" upper="3.1" effort="1" velocity="1"/></joint>
</robot>
"""


def ball_block_distance(theta: float) -> float:
    """Signed sphere-box distance: the ball's centre turns on the circle of radius L about z.
    Outside the box: |max(|p - c| - h, 0)| - r; inside: -(depth to the nearest face) - r."""
    p = np.array([BALL_L * math.cos(theta), BALL_L * math.sin(theta), 0.0])
    e = np.abs(p - BLOCK_C) - BLOCK_H
    if np.all(e <= 0):
        return float(np.max(e)) - BALL_R
    return float(np.linalg.norm(np.maximum(e, 0.0))) - BALL_R


def _point_rect(p: np.ndarray, c: np.ndarray, h: np.ndarray) -> float:
    return float(np.linalg.norm(np.maximum(np.abs(p - c) - h, 0.0)))


def bar_block_distance(theta: float) -> float:
    """Box-box distance when both span the same z (the bar's z inside the block's): the 2-D
    distance of two separated rectangles, attained at a corner of one against the other, each
    corner measured in the other rectangle's own frame."""
    R = np.array([[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]])
    bar_c = np.array([BAR_C, 0.0])
    signs = np.array([[1, 1], [1, -1], [-1, 1], [-1, -1]], dtype=float)
    bar_corners = (bar_c + signs * BAR_H[:2]) @ R.T
    block_corners = BLOCK_C[:2] + signs * BLOCK_H[:2]
    d1 = min(_point_rect(p, BLOCK_C[:2], BLOCK_H[:2]) for p in bar_corners)
    d2 = min(_point_rect(R.T @ p, bar_c, BAR_H[:2]) for p in block_corners)
    return min(d1, d2)


@pytest.fixture(scope="module")
def two_link(tmp_path_factory) -> CollisionModel:
    path = tmp_path_factory.mktemp("two_link") / "two_link.urdf"
    path.write_text(TWO_LINK, encoding="utf-8")
    return collision_model_from_urdf(path)


def test_two_link_pairs_follow_the_rule(two_link):
    # Ball and bar share the arm: never. Block and arm are adjacent but apart at neutral: checked.
    assert set(two_link.pairs) == {("block", "ball"), ("block", "bar")}
    assert two_link.excluded == (("ball", "bar", "same body"),)


@pytest.mark.parametrize("deg", [0.0, 30.0, 60.0, 70.0, 75.0, 77.0, -45.0, 110.0, 135.0, 180.0])
def test_coal_distances_are_the_closed_form(two_link, deg):
    th = math.radians(deg)
    d = dict(zip(two_link.pairs, two_link.distances(np.array([th]))))
    assert d[("block", "ball")] > 0
    np.testing.assert_allclose(d[("block", "ball")], ball_block_distance(th), rtol=0, atol=1e-9)
    np.testing.assert_allclose(d[("block", "bar")], bar_block_distance(th), rtol=0, atol=1e-9)


@pytest.mark.parametrize("deg", [90.0, 85.0, 95.0, 78.0])
def test_a_penetration_is_a_negative_distance(two_link, deg):
    # At 90 deg the ball's centre (0, 0.33) is inside the block (y from 0.32): depth 0.01 + r;
    # at 78 deg it is outside, 1.4 mm into the block's right face.
    th = math.radians(deg)
    k = two_link.pairs.index(("block", "ball"))
    d = two_link.distances(np.array([th]))[k]
    assert ball_block_distance(th) < 0
    np.testing.assert_allclose(d, ball_block_distance(th), rtol=0, atol=1e-9)
    value, pair = two_link.clearance(np.array([th]))
    assert pair == ("block", "ball") and value == d


def test_two_link_usable_range_is_the_tangency_angle(two_link):
    # Turning up from 0 the ball's centre (on the circle of radius L) nears the block's
    # lower-right edge (0.05, 0.32) while below-right of it, its distance to the edge falling
    # until it reaches the edge's height 30.5 mm away (> r); then it meets the block's right face x = 0.05 when its centre is at x = 0.05 + r, i.e.
    # L cos(theta) = 0.05 + r, with its y there within the face.
    ex, ey = BLOCK_C[0] + BLOCK_H[0], BLOCK_C[1] - BLOCK_H[1]
    theta = math.acos((ex + BALL_R) / BALL_L)
    assert ey < BALL_L * math.sin(theta) < BLOCK_C[1] + BLOCK_H[1]
    at_edge_height = math.asin(ey / BALL_L)
    assert BALL_L * math.cos(at_edge_height) - ex > BALL_R
    r = usable_range(two_link, "hinge", -3.1, 3.1)
    assert r.upper.kind == "contact" and r.upper.pair == ("block", "ball")
    np.testing.assert_allclose(r.upper.angle_rad, theta, rtol=0, atol=1e-6)
    # Down from 0 the ball swings away: the block (about +90 deg) would come only past -3.1 rad.
    assert r.lower.kind == "limit" and r.lower.angle_rad == -3.1 and r.lower.pair is None


def test_clearance_along_finds_the_sample_and_pair(two_link):
    Q = np.radians(np.linspace(0.0, 120.0, 25))[:, None]
    c = clearance_along(two_link, Q)
    truth = [min(ball_block_distance(t), bar_block_distance(t)) for t in Q[:, 0]]
    np.testing.assert_allclose(c.per_sample_m, truth, rtol=0, atol=1e-9)
    assert c.index == int(np.argmin(truth)) and c.pair == ("block", "ball")
    assert c.min_distance_m == pytest.approx(min(truth), abs=1e-12) and c.in_contact
    assert c.to_dict()["pair"] == ["block", "ball"]
    with pytest.raises(StudyError, match="shape"):
        clearance_along(two_link, np.zeros((3, 2)))


def _block_and_long_bar(mesh_dir=None) -> str:
    """The block and a bar reaching past it (x from 0.04 to 0.36 m), as boxes or as STL meshes."""
    size_block = 2 * BLOCK_H
    size_bar = np.array([0.32, 0.02, 0.04])
    def geom(name, size):
        if mesh_dir is None:
            return f'<box size="{size[0]} {size[1]} {size[2]}"/>'
        import trimesh

        trimesh.creation.box(extents=size).export(mesh_dir / f"{name}.stl")
        return f'<mesh filename="{(mesh_dir / name).as_posix()}.stl"/>'
    return f"""<?xml version="1.0"?>
<robot name="long_bar">
  <link name="base">{INERTIAL}
    <collision name="block"><origin xyz="{BLOCK_C[0]} {BLOCK_C[1]} {BLOCK_C[2]}"/><geometry>{geom("block", size_block)}</geometry></collision>
  </link>
  <link name="arm">{INERTIAL}
    <collision name="bar"><origin xyz="0.2 0 0"/><geometry>{geom("bar", size_bar)}</geometry></collision>
  </link>
  <joint name="hinge" type="revolute"><parent link="base"/><child link="arm"/><origin xyz="0 0 0"/>
    <axis xyz="0 0 1"/><limit lower="-1" upper="2" effort="1" velocity="1"/></joint>
</robot>
"""


@pytest.mark.parametrize("as_mesh", [False, True])
def test_a_bar_meets_the_block_edge_at_the_hand_angle(tmp_path, as_mesh):
    # Turning up, the bar's top face (y = w = 0.01 in the arm frame) sweeps the block's
    # lower-right edge (0.05, 0.32), at radius rc and polar angle phi, when that edge's arm-frame
    # y = rc sin(phi - theta) = w: theta = phi - asin(w / rc) (79.35 deg). The other candidates
    # come later: points of the block's faces farther along (phi - asin(w / r) grows), the bar's
    # corner (0.36, 0.01) on the block's right face at acos(0.05 / r_b) - atan2(0.01, 0.36) =
    # 80.4 deg. Meshes (coal BVH: a distance of 0, not a depth, once they touch) stop there too.
    ex, ey, w = BLOCK_C[0] + BLOCK_H[0], BLOCK_C[1] - BLOCK_H[1], 0.01
    rc, phi = math.hypot(ex, ey), math.atan2(ey, ex)
    theta = phi - math.asin(w / rc)
    assert 0.04 < rc * math.cos(phi - theta) < 0.36  # the edge meets the face within the bar's length
    assert theta < math.acos(ex / math.hypot(0.36, w)) - math.atan2(w, 0.36)
    path = tmp_path / "long_bar.urdf"
    path.write_text(_block_and_long_bar(tmp_path if as_mesh else None), encoding="utf-8")
    cm = collision_model_from_urdf(path)
    assert [type(o.geometry).__name__ for o in cm.geom_model.geometryObjects] == (["BVHModelOBBRSS"] * 2 if as_mesh else ["Box"] * 2)
    r = usable_range(cm, "hinge", -1.0, 2.0)
    assert r.upper.kind == "contact" and r.upper.pair == ("block", "bar")
    np.testing.assert_allclose(r.upper.angle_rad, theta, rtol=0, atol=1e-6)  # STL: single precision
    assert r.lower.kind == "limit"


# -- 2. the shipped designs --------------------------------------------------------------------

@pytest.fixture(scope="module")
def cms(bbcpd, low_cog) -> dict:
    return {"bbcpd": (bbcpd, collision_model_for_design(bbcpd)), "low_cog": (low_cog, collision_model_for_design(low_cog))}


def bearing_gap_m(design) -> float:
    """The left bracket's plate (inner face, towards the frame) and the frame's left bar
    (outer face), from the assembly's placements: the one gap designed to be small."""
    asm = build_assembly(design)
    plate = next(p for p in asm.parts if p.name == "left_braced_frame").solids[0]
    bar = next(p for p in asm.parts if p.name == "transmission_frame").solids[2]  # +y bar
    return float((plate.center_m[1] - plate.size_m[1] / 2) - (bar.center_m[1] + bar.size_m[1] / 2))


@pytest.mark.parametrize("name", ["bbcpd", "low_cog"])
def test_shipped_designs_pairs_and_neutral_clearance(cms, name):
    design, cm = cms[name]
    objs = cm.geom_model.geometryObjects
    names = [o.name for o in objs]
    assert len(names) == 18 and len(set(names)) == 18  # every solid box of the assembly, by part name
    # named as the URDF's <collision> elements: the part, and the box's index when it has several
    expected = {p.name if len(p.solids) == 1 else f"{p.name}_{k}" for p in build_assembly(design).parts for k in range(len(p.solids))}
    assert set(names) == expected
    mating = {(a, b) for a, b, why in cm.excluded if why == "adjacent, in contact when assembled"}
    # The joints' mating faces: the tilt servo on the frame's right bar, each pose module on its servo.
    assert mating == {("tilt_servo", "transmission_frame_3"), ("left_pan_servo", "left_pose_module"), ("right_pan_servo", "right_pose_module")}
    same = sum(math.comb(sum(o.parentJoint == j for o in objs), 2) for j in range(cm.model.njoints))
    assert sum(why == "same body" for *_, why in cm.excluded) == same == 45
    assert len(cm.pairs) == math.comb(18, 2) - same - len(mating) == 105
    assert not set(cm.pairs) & {(a, b) for a, b, _ in cm.excluded}
    # A camera can swing into the frame's bar: checked, though adjacent.
    assert ("transmission_frame_0", "left_camera") in cm.pairs and ("left_pan_servo", "left_camera") in cm.pairs
    value, pair = cm.clearance(cm.neutral())
    print(f"\n{name}: {len(cm.pairs)} pairs checked, {len(cm.excluded)} excluded; neutral clearance {value * 1e3:.4f} mm at {pair}")
    assert value > 0
    np.testing.assert_allclose(value, bearing_gap_m(design), rtol=0, atol=1e-9)
    assert pair == ("left_braced_frame_0", "transmission_frame_2")
    q = cm.neutral()
    t = time.perf_counter()
    for _ in range(200):
        cm.distances(q)
    print(f"{name}: distances() {(time.perf_counter() - t) / 200 * 1e6:.0f} us per call")


def bar_meets_ring_rad(design) -> tuple[float, float]:
    """Tilt (rad, looking up) at which the frame's bottom bar reaches the calibration rings.

    In the tilt frame (origin on the tilt axis, x forward, z up) a positive tilt turns about -y:
    (x, z) -> (x cos t - z sin t, x sin t + z cos t). The bottom bar's front-bottom edge
    (x_c = front face, z_c = bottom face, z_c < 0) moves forward the most for 0 < t < 90 deg:
    x'(t) = x_c cos t - z_c sin t = r sin(t + b), r = hypot(x_c, z_c), b = atan2(x_c, -z_c).
    It meets the rings' back face, X in front of the axis, at t = asin(X / r) - b. The bar spans
    the frame's width (both rings' y); returns (t, height of the contact above the base)."""
    asm = build_assembly(design)
    bottom = next(p for p in asm.parts if p.name == "transmission_frame").solids[0]
    ring = next(p for p in asm.parts if p.name == "left_calibration_object").solids[0]
    axis = asm.joint("tilt").origin.translation  # the tilt frame's origin in the base
    x_c = bottom.center_m[0] + bottom.size_m[0] / 2
    z_c = bottom.center_m[2] - bottom.size_m[2] / 2
    X = ring.center_m[0] - ring.size_m[0] / 2 - axis[0]
    r, b = math.hypot(x_c, z_c), math.atan2(x_c, -z_c)
    t = math.asin(X / r) - b
    z_contact = axis[2] + x_c * math.sin(t) + z_c * math.cos(t)
    assert ring.center_m[2] - ring.size_m[2] / 2 < z_contact < ring.center_m[2] + ring.size_m[2] / 2
    assert abs(bottom.center_m[1]) + bottom.size_m[1] / 2 > abs(ring.center_m[1]) + ring.size_m[1] / 2
    return t, z_contact


@pytest.mark.parametrize("name", ["bbcpd", "low_cog"])
def test_shipped_designs_usable_ranges(cms, name):
    design, cm = cms[name]
    out = {}
    for j in cm.joint_names:
        lim = design.joints[j]
        r = usable_range(cm, j, lim.lower_rad, lim.upper_rad)
        out[j] = r
        print(f"{name} {j}: [{r.lower.angle_deg:.4f} ({r.lower.kind}{', ' + '/'.join(r.lower.pair) if r.lower.pair else ''}), "
              f"{r.upper.angle_deg:.4f} ({r.upper.kind}{', ' + '/'.join(r.upper.pair) if r.upper.pair else ''})] deg"
              f" of [{math.degrees(lim.lower_rad):g}, {math.degrees(lim.upper_rad):g}]")
        assert lim.lower_rad <= r.lower.angle_rad <= 0 <= r.upper.angle_rad <= lim.upper_rad
    for j in ("left_pan", "right_pan"):  # the layout check keeps the stacks clear over the pan range
        assert out[j].lower.kind == out[j].upper.kind == "limit"
    assert out["tilt"].lower.kind == "limit"
    if name == "bbcpd":
        assert out["tilt"].upper.kind == "limit"
    else:
        # The low_cog's long lower frame (252.6 mm below the shaft) reaches the rings 250 mm in
        # front when looking up: a finding the layout check (base plate only) does not make.
        t, _ = bar_meets_ring_rad(design)
        assert out["tilt"].upper.kind == "contact"
        assert out["tilt"].upper.pair in {("left_calibration_object", "transmission_frame_0"), ("right_calibration_object", "transmission_frame_0")}
        np.testing.assert_allclose(out["tilt"].upper.angle_rad, t, rtol=0, atol=1e-6)


# -- 3. a contact angle by hand ----------------------------------------------------------------

def test_usable_range_finds_the_hand_computed_contact(bbcpd):
    # Rings moved from 250 to 190 mm in front: the BBCPD's bottom bar (192 mm below the shaft,
    # 15 mm half-depth: r = 192.6 mm) now reaches their back face (185 mm) at about 69 deg.
    variant = bbcpd.with_values({"layout.calibration_distance_m": 0.19})
    t, z = bar_meets_ring_rad(variant)
    assert math.radians(60) < t < variant.joints["tilt"].upper_rad
    cm = collision_model_for_design(variant)
    lim = variant.joints["tilt"]
    r = usable_range(cm, "tilt", lim.lower_rad, lim.upper_rad)
    print(f"\nbbcpd, rings at 190 mm: tilt stops at {r.upper.angle_deg:.6f} deg ({r.upper.pair}); by hand {math.degrees(t):.6f} deg,"
          f" contact {z * 1e3:.1f} mm above the base; lower side {r.lower.angle_deg:.3f} deg ({r.lower.kind}, {r.lower.pair})")
    assert r.upper.kind == "contact" and r.upper.pair[1] == "transmission_frame_0"
    assert r.upper.pair[0] in ("left_calibration_object", "right_calibration_object")
    np.testing.assert_allclose(r.upper.angle_rad, t, rtol=0, atol=1e-6)  # brentq xtol; the brief asked 0.1 deg
    # At the contact angle the pair touches, just before it is apart.
    q = cm.neutral()
    q[cm.q_index("tilt")] = r.upper.angle_rad
    assert abs(cm.clearance(q)[0]) < 1e-6
    q[cm.q_index("tilt")] -= 1e-3
    assert cm.clearance(q)[0] > 0


def test_usable_range_rejects_a_start_outside_the_limits(cms):
    _, cm = cms["bbcpd"]
    with pytest.raises(StudyError, match="outside"):
        usable_range(cm, "tilt", 0.1, 0.5)
    with pytest.raises(StudyError, match="not a free joint"):
        usable_range(cm, "neck", -1, 1)


# -- 4. a foreign robot: romeo's SRDF and meshes -----------------------------------------------

ROMEO_HEAD = ["NeckYaw", "NeckPitch", "HeadPitch", "HeadRoll"]


@pytest.fixture(scope="module")
def romeo():
    urdf = example_robot_urdf("romeo_description/urdf/romeo.urdf")
    srdf = urdf.parents[1] / "srdf" / "romeo.srdf"
    # The meshes are package://example-robot-data/robots/romeo_description/...: the package
    # folder is the one that holds example-robot-data.
    pkg = [urdf.parents[4]]
    t = time.perf_counter()
    plain = collision_model_from_urdf(urdf, package_dirs=pkg, joints=ROMEO_HEAD)
    with_srdf = collision_model_from_urdf(urdf, package_dirs=pkg, joints=ROMEO_HEAD, srdf=srdf)
    print(f"\nromeo: two loads with meshes {time.perf_counter() - t:.2f} s")
    return urdf, srdf, plain, with_srdf


def test_romeo_srdf_removes_its_pairs(romeo):
    urdf, srdf, plain, cm = romeo
    assert cm.joint_names == tuple(ROMEO_HEAD)
    print(f"romeo: {len(plain.pairs)} pairs checked without the SRDF, {len(cm.pairs)} with it")
    assert len(cm.pairs) < len(plain.pairs)
    removed = {(a, b) for a, b, why in cm.excluded if why == "srdf"}
    assert removed == set(plain.pairs) - set(cm.pairs)
    # The SRDF's <disable_collisions link1="HeadRollLink" link2="NeckPitchLink" reason="Adjacent"/>:
    # not adjacent by joints (HeadPitch is between), so checked without the SRDF.
    assert ("NeckPitchLink_0", "HeadRollLink_0") in plain.pairs
    assert ("NeckPitchLink_0", "HeadRollLink_0", "srdf") in cm.excluded
    # Every other robot link is locked to the torso: one body with it.
    assert all(o.parentJoint == 0 for o in cm.geom_model.geometryObjects if not o.name.startswith(("NeckPitch", "HeadRoll")))


def test_romeo_head_clearance_on_its_meshes(romeo):
    """Coal's distance is realised by points on both meshes (trimesh reads the .dae files on
    its own) and is no more than any vertex's distance to the other surface."""
    import trimesh

    _, _, _, cm = romeo
    q = cm.neutral()
    t = time.perf_counter()
    d = cm.distances(q)
    print(f"romeo: distances() {(time.perf_counter() - t) * 1e3:.1f} ms per call ({len(cm.pairs)} mesh pairs)")
    value, pair = cm.clearance(q)
    print(f"romeo: head clearance at neutral {value * 1e3:.2f} mm at {pair}")
    assert value > 0.05
    k = int(np.argmin(d))
    res = cm.geom_data.distanceResults[k]
    meshes = []
    for name in pair:
        gid = cm.geom_model.getGeometryId(name)
        obj = cm.geom_model.geometryObjects[gid]
        m = trimesh.load(obj.meshPath, force="mesh")
        m.apply_scale(obj.meshScale)
        M = cm.geom_data.oMg[gid]
        m.apply_transform(M.homogeneous)
        meshes.append(m)
    p1, p2 = np.asarray(res.getNearestPoint1()), np.asarray(res.getNearestPoint2())
    np.testing.assert_allclose(np.linalg.norm(p1 - p2), value, rtol=0, atol=1e-9)
    for mesh, p in zip(meshes, (p1, p2)):
        _, dist, _ = trimesh.proximity.closest_point(mesh, p[None, :])
        assert dist[0] < 1e-6  # the witness point lies on that mesh's surface
    # Vertex-to-surface distances bound the mesh distance from above. Only vertices that can
    # come under value + 5 mm are measured: a surface point lies within its triangle's longest
    # edge of a vertex, so dist(v, surface) >= dist(v, nearest vertex) - longest edge.
    from scipy.spatial import cKDTree

    bound = math.inf
    for ma, mb in (meshes, meshes[::-1]):
        dvv = cKDTree(mb.vertices).query(ma.vertices)[0]
        near = ma.vertices[dvv - mb.edges_unique_length.max() <= value + 5e-3]
        if len(near):
            bound = min(bound, float(trimesh.proximity.closest_point(mb, near)[1].min()))
    print(f"romeo: vertex-to-surface bound {bound * 1e3:.6f} mm")
    # coal reads the meshes in single precision (assimp): agree to 1e-6 m
    assert bound - 5e-3 < value <= bound + 1e-6


def test_pair_levers_bound_how_fast_every_distance_changes(cms):
    """The levers are a bound (conservative advancement rests on it): between any two
    configurations no checked pair's distance changes by more than sum_j L[k, j] |dq_j|; a joint
    that carries both objects of a pair has lever 0 (it moves them together); and the bound is
    not vacuous (some pair comes within a factor 4 of it on a single-joint move)."""
    _, cm = cms["bbcpd"]
    L = cm.pair_levers()
    assert L.shape == (len(cm.pairs), cm.model.nq) and np.all(L >= 0) and np.all(np.isfinite(L))
    objs = {o.name: o for o in cm.geom_model.geometryObjects}
    tilt = cm.q_index("tilt")
    for k, (a, b) in enumerate(cm.pairs):
        if objs[a].parentJoint != 0 and objs[b].parentJoint != 0:  # both ride on the tilt: it moves them together
            assert L[k, tilt] == 0.0, (a, b)
    rng = np.random.default_rng(7)
    lo, hi = cm.model.lowerPositionLimit, cm.model.upperPositionLimit
    ratio = 0.0
    for _ in range(60):
        q, q2 = rng.uniform(lo, hi), rng.uniform(lo, hi)
        if rng.random() < 0.5:  # a single-joint move, where the bound is tightest
            q2 = q.copy()
            j = rng.integers(cm.model.nq)
            q2[j] = q[j] + rng.uniform(-0.05, 0.05)
        d, d2 = cm.distances(q), cm.distances(q2)
        bound = L @ np.abs(q2 - q)
        assert np.all(np.abs(d2 - d) <= bound + 1e-9)
        moved = bound > 1e-9
        if moved.any():
            ratio = max(ratio, float(np.max(np.abs(d2 - d)[moved] / bound[moved])))
    assert ratio > 0.25
