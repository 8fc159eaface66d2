"""The virtual rig, calibration and cooperative gaze, each against a truth outside the code:
the pinhole formula against the homography renderer, the injected errors recovered by the
calibration, closed-form gimbal angles, the projective invariant of E_t."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from headdesign.gaze import calibrate as C
from headdesign.gaze import cooperative as G
from headdesign.gaze import scene as S
from headdesign.gaze.rig import CameraError, Rig, RigErrors, rot_zyx, zyx_angles

from conftest import DESIGNS, STUDIES, write_random_gaze_study
from test_gaze_truths import board_corners_world, cv_project, err_rotation, pin_camera_pose


@pytest.fixture(scope="module")
def head():
    from headdesign.design import load_design
    from headdesign.dynamics import build_head_model

    return build_head_model(load_design(DESIGNS / "bbcpd.toml"))


@pytest.fixture(scope="module")
def design():
    from headdesign.design import load_design

    return load_design(DESIGNS / "bbcpd.toml")


def _errors(rng, rot_deg=3.0, off_mm=20.0, zero_deg=25.0) -> RigErrors:
    cams = [CameraError(tuple(np.radians(rng.uniform(-rot_deg, rot_deg, 3))), tuple(rng.uniform(-off_mm, off_mm, 3) * 1e-3)) for _ in range(2)]
    return RigErrors(cams[0], cams[1], {j: math.radians(rng.uniform(-zero_deg, zero_deg)) for j in ("tilt", "left_pan", "right_pan")})


# --------------------------------------------------------------------------------------------
@given(st.tuples(*[st.floats(-1.5, 1.5)] * 3))
def test_zyx_angles_invert_rot_zyx(a):
    """Eq. 6's Z-Y-X order against scipy: ``rot_zyx((rx, ry, rz))`` is the intrinsic ZYX rotation
    (rz, ry, rx), ``zyx_angles`` its Euler angles back."""
    from scipy.spatial.transform import Rotation

    rx, ry, rz = a
    truth = Rotation.from_euler("ZYX", [rz, ry, rx])
    assert np.allclose(rot_zyx(a), truth.as_matrix(), atol=1e-12)
    assert np.allclose(zyx_angles(truth.as_matrix()), a, atol=1e-9)


def test_cameras_sit_at_the_urdf_optical_frames_and_the_right_one_is_upright(head):
    """The left camera's frame is the URDF's; the BBCPD's right camera hangs upside down and
    its delivered (upright) frame has x to the right and y down in the world at q = 0."""
    import pinocchio as pin

    rig = Rig(head)
    data = head.model.createData()
    pin.framesForwardKinematics(head.model, data, head.neutral())
    for side in ("left", "right"):
        M = data.oMf[head.model.getFrameId(f"{side}_camera_optical")]
        R, p = rig.frame_pose(side, np.zeros(3))
        assert np.allclose(p, M.translation)
        assert np.allclose(R[:, 2], [1, 0, 0])  # looking forward
        assert np.allclose(R[:, 0], [0, -1, 0]) and np.allclose(R[:, 1], [0, 0, -1])  # x right, y down (upright)
    assert not rig.upside_down("left") and rig.upside_down("right")
    # positive pan turns a camera to the left, positive tilt looks up
    R, _ = rig.frame_pose("left", [0.0, 0.2, 0.0])
    assert R[1, 2] > 0
    R, _ = rig.frame_pose("right", [0.2, 0.0, 0.2])
    assert R[2, 2] > 0 and R[1, 2] > 0


def test_the_renderer_puts_a_point_where_the_pinhole_formula_does(head):
    """A small dark dot on a slanted plane: its centroid in the rendered image is the pinhole
    projection of its centre (``cv2.projectPoints``, the camera placed by Pinocchio and its error
    composed by scipy), for both cameras, with camera errors and at a non-zero pose; and the
    rig's own projection is that one."""
    rng = np.random.default_rng(3)
    err = _errors(rng, 2.0, 10.0, 0.0)
    rig = Rig(head, errors=err)
    tex = np.full((200, 200, 3), 230, np.uint8)
    yy, xx = np.mgrid[0:200, 0:200]
    tex[np.hypot(xx - 99.5, yy - 99.5) < 6] = 20
    plane = S.facing_plane(tex, (0.8, 0.02, 0.33), 0.2, facing=(-0.9, 0.3, 0.1))
    centre = plane.point(99.5, 99.5)
    q = np.radians([4.0, -3.0, 5.0])
    for side in ("left", "right"):
        img = S.render([plane], rig.intrinsics, *rig.world_to_camera(side, q), supersample=4)
        w = np.clip(110.0 - img[..., 0].astype(float), 0, None)  # the dot (20) only: not the plane (230) nor the grey (128)
        ys, xs = np.mgrid[0:img.shape[0], 0:img.shape[1]]
        got = np.array([(w * xs).sum() / w.sum(), (w * ys).sum() / w.sum()])
        e = err.camera(side)
        truth = cv_project(head, side, q, centre[None], e.rotation_rad, e.offset_m)[0]  # Pinocchio + cv2.projectPoints
        assert np.allclose(got, truth, atol=0.15), side
        assert np.allclose(rig.project(side, q, centre[None])[0], truth, atol=1e-9), side


def test_depth_compositing_keeps_the_nearer_plane(head):
    rig = Rig(head)
    near = S.facing_plane(np.zeros((10, 10, 3), np.uint8), (0.5, 0.064, 0.318), 0.05)
    far = S.facing_plane(np.full((10, 10, 3), 255, np.uint8), (1.0, 0.064, 0.318), 3.0)
    for order in ([near, far], [far, near]):
        img = S.render(order, rig.intrinsics, *rig.world_to_camera("left", np.zeros(3)))
        assert img[242, 319, 0] == 0 and img[20, 20, 0] == 255


# --------------------------------------------------------------------------------------------
def test_e_t_as_the_paper_prints_it_is_not_invariant_and_the_ray_angle_is():
    """Two corners symmetric about the optical axis, the camera turned about its optical
    centre: Eq. 17 as printed changes, the angle between the rays does not."""
    f = 532.0
    r0 = np.array([[-100 / f, 0, 1], [100 / f, 0, 1]])
    R = err_rotation((0.0, math.radians(10), 0.0))
    r1 = r0 @ R  # the same rays seen by the turned camera
    phi = lambda r: np.arctan2(np.hypot(r[:, 0], r[:, 1]), r[:, 2])  # noqa: E731
    printed = abs((phi(r0)[0] - phi(r0)[1]) - (phi(r1)[0] - phi(r1)[1]))
    assert printed > math.radians(1)
    assert abs(C.ray_angle(r0[:1], r0[1:]) - C.ray_angle(r1[:1], r1[1:]))[0] < 1e-12


def test_e_t_is_the_parallax_of_an_optical_centre_off_the_axes(head):
    """E_t (Eq. 17, the ray-angle form) from rendered images and detected corners equals the
    exact change of the angle two board corners subtend at the optical centre between the two
    views, computed here from the corners' positions and the optical centres placed by
    Pinocchio (no image): zero for an optical centre on both axes (the design's is 2 mm below the
    tilt shaft: moved up onto it), and for one 30 mm off, growing with the turn."""
    import pinocchio as pin

    data = head.model.createData()
    pin.framesForwardKinematics(head.model, data, head.neutral())
    tilt_z = data.oMi[head.model.getJointId("tilt")].translation[2]
    oc_z = pin_camera_pose(head, "left", np.zeros(3))[1][2]
    assert 1e-3 < tilt_z - oc_z < 3e-3  # the design's own: the optical centres 2 mm below the tilt shaft (the Fig. 12 fit)
    board = C.Board(square_m=0.02, distance_m=0.5)
    groups = ((5, 3), (20, 16))
    i, j = np.array(C.E_T_PAIRS).T
    for off in ((0.0, -(tilt_z - oc_z), 0.0), (0.03, 0.0, 0.03)):  # y is down: up onto the shaft
        rig = Rig(head, errors=RigErrors(CameraError((0, 0, 0), off)))
        got = C.e_t(rig, C.exact_drive, "left", board, groups_deg=groups, render_kw={"supersample": 4})
        truth = []
        for tilt_deg, pan_deg in groups:
            cmd = np.radians([tilt_deg, pan_deg, 0.0])
            R_h, p_h = pin_camera_pose(head, "left", cmd / 2)
            W = board_corners_world(p_h + R_h[:, 2] * board.distance_m, square_m=board.square_m)
            ang = []
            for q in (np.zeros(3), cmd):
                c = pin_camera_pose(head, "left", q, offset_m=off)[1]
                ang.append(C.ray_angle(W[i] - c, W[j] - c))
            truth.append(np.max(np.abs(ang[0] - ang[1])))
        truth = np.array(truth)
        print("E_t", off, np.degrees(got).round(4), "exact", np.degrees(truth).round(4))
        assert np.allclose(got, truth, atol=math.radians(0.03)), (off, np.degrees(got), np.degrees(truth))  # corner detection: ~0.05 px of 532 px, four corners per pair
    assert truth[-1] > math.radians(0.1) and truth[-1] > 3 * truth[0]  # the 30 mm offset's parallax, growing with the turn


def test_ring_centre_is_the_projected_centre_where_an_ellipse_centre_is_not(head):
    """Seen at 16 deg the ring's image centre (ellipse pair) is the projection of its centre
    within 0.25 px (the projection by ``cv2.projectPoints``, the camera placed by Pinocchio); the
    centre of the fitted outer ellipse is off by more than 1 px."""
    import cv2

    rig = Rig(head)
    rings = C.ring_planes(rig, 0.25)
    centre = C.ring_centres(rig, 0.25)["left"]
    q = np.radians([8.5, 16.2, 9.6])
    img = S.render(rings, rig.intrinsics, *rig.world_to_camera("left", q))
    true = cv_project(head, "left", q, centre[None])[0]
    got = C.find_ring(img, "left")
    assert np.linalg.norm(got - true) < 0.25
    gray = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
    cs, _ = cv2.findContours((gray < 80).astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    ell = cv2.fitEllipse(max(cs, key=len))
    assert np.linalg.norm(np.array(ell[0]) - true) > 1.0
    # the other camera's ring, in the same view, is not taken for this one's
    assert C.find_ring(img, "right") is None or np.linalg.norm(C.find_ring(img, "right") - got) > 50


# --------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def gains():
    from headdesign.servo.firmware import shipped_gains

    return shipped_gains(STUDIES / "gains" / "bbcpd_tuning.json")


@pytest.mark.slow
@pytest.mark.parametrize("seed", [11, 13])  # 11: the rings in view at the servos' zero; 13: found by the search
def test_calibration_recovers_injected_errors_on_random_rigs(head, gains, seed):
    """Random camera errors (±3 deg, ±20 mm) and servo zeros (±25 deg), every view taken where
    the servo simulation with the shipped gains leaves the joints (the static error on): the
    rotations come back within 0.05 deg, the offsets within 0.5 mm, the zeros within 0.05 deg
    plus what the offsets' residual subtends at the rings plus the static error the servos
    left at the search's command (below)."""
    from headdesign.gaze.servo_drive import ServoDrive

    rng = np.random.default_rng(seed)
    err = _errors(rng)
    rig = Rig(head, errors=err)
    cal, rig_a = C.calibrate_camera_poses(rig, C.from_initial_position(ServoDrive(rig, gains)))
    for s in ("left", "right"):
        est, inj = cal.estimates[s], err.camera(s)
        d = err_rotation(est.rotation_rad).T @ err_rotation(inj.rotation_rad)  # the rotation between estimate and truth (scipy)
        assert math.degrees(np.arccos(np.clip((np.trace(d) - 1) / 2, -1, 1))) < 0.05, (s, np.degrees(est.rotation_rad), np.degrees(inj.rotation_rad))
        assert np.linalg.norm(np.asarray(est.offset_m) - inj.o) < 0.5e-3, (s, est.offset_m, inj.o)
    drive = ServoDrive(rig_a, gains)
    z = C.calibrate_servo_zeros(rig_a, C.from_zero(drive), 0.25)
    steps = np.array([z.steps_rad[j] for j in ("tilt", "left_pan", "right_pan")])
    zeros = np.array([err.servo_zero_rad[j] for j in ("tilt", "left_pan", "right_pan")])
    static = drive.at(np.zeros(3))(steps) - zeros - steps  # what the servos left of the search's command
    # The zero solve knows the design, not the cameras' residual offsets after the adjustment
    # (the calibration's own error): a ring at distance d cannot tell a pan's zero from an
    # optical centre beside its axis, so the zeros carry the offsets' residual, atan(δo/d);
    # and it takes the command for the joint angle, so they carry the static error too.
    inherited = max(math.atan(np.linalg.norm(rig_a.errors.camera(s).o[:2]) / 0.25) for s in ("left", "right"))
    for k, (j, v) in enumerate(z.estimated_rad.items()):
        assert abs(v - err.servo_zero_rad[j]) < math.radians(0.05) + inherited + abs(static[k]), (j, math.degrees(v), math.degrees(err.servo_zero_rad[j]))


def test_zero_search_finds_rings_outside_the_field_of_view(head):
    """Zeros of 35 deg put the rings outside the view at the servos' zero (Fig. 8): the search
    turns until they are seen, and the n + gamma of the exact solve recovers the zeros."""
    err = RigErrors(servo_zero_rad={"tilt": math.radians(-12.0), "left_pan": math.radians(35.0), "right_pan": math.radians(-33.0)})
    rig = Rig(head, errors=err)
    assert C.find_ring(S.render(C.ring_planes(rig, 0.25), rig.intrinsics, *rig.world_to_camera("left", rig.physical(np.zeros(3)))), "left") is None
    z = C.calibrate_servo_zeros(rig, rig.physical, 0.25)
    assert any(abs(v) > 0 for v in z.steps_rad.values())
    for j, v in z.estimated_rad.items():
        assert abs(math.degrees(v - err.servo_zero_rad[j])) < 0.05


# --------------------------------------------------------------------------------------------
def test_exact_gimbal_increments_put_a_far_point_on_the_principal_point(head):
    """An ideal rig, a point far off-centre in both images: the closed-form increments bring
    it to both principal points (to the parallax of the 10 m point, tiny); Eq. 16's pan
    does not, by the factor its small-angle form leaves out. Pixels by ``cv2.projectPoints``
    through Pinocchio's camera frames, not the rig's projection."""
    rig = Rig(head)
    P = np.array([10.0, 3.0, 0.318 + 2.5])
    p_l, p_r = (cv_project(head, s, np.zeros(3), P[None])[0] for s in ("left", "right"))
    c = np.array([319.0, 242.0])

    def miss(q):
        d = np.concatenate([cv_project(head, s, q, P[None])[0] - c for s in ("left", "right")])
        return float(np.hypot(d[0], d[1]) + np.hypot(d[2], d[3])), d  # Eq. 19

    q = G.exact_far(p_l, p_r, rig.intrinsics)
    e_exact, _ = miss(q)
    e_16, d16 = miss(G.eq16(p_l, p_r, rig.intrinsics))
    assert e_exact < 0.5
    assert e_16 > 10 * e_exact and abs(d16[0]) > 2 and abs(d16[2]) > 2  # the pans' error, in x
    assert G.gaze_error(rig, q, P)[0] == pytest.approx(e_exact, abs=1e-9)  # Eq. 19 as the package scores it
    # tilt: Eq. 16's is the exact one (the same formula for a point on both principal columns)
    assert np.isclose(G.eq16(p_l, p_r, rig.intrinsics)[0], q[0], rtol=0, atol=2e-3)


def test_on_an_ideal_rig_one_gaze_step_puts_the_point_within_a_tenth_of_a_pixel(head):
    """An ideal rig and drive, natural scenes at three depths: one exact move (triangulation and
    aim) puts the interest point on both principal points, as ``cv2.projectPoints`` through
    Pinocchio's frames sees it at the joints commanded."""
    rig = Rig(head)

    class Exact:
        command = np.zeros(3)
        servo_angle = np.zeros(3)
        zeros = np.zeros(3)

        def __call__(self, cmd):
            self.command = np.asarray(cmd, float)
            return self.command

    img = S.natural_image("coffee")
    c = np.array([319.0, 242.0])
    for depth, y in ((0.9, 0.05), (2.0, -0.2), (3.0, 0.3)):
        plane = S.facing_plane(img, (depth, y, 0.35), 0.8 * depth)
        drive = Exact()
        r = G.gaze(rig, rig, drive, [plane], closed_loop=False)
        X = r.target_world
        # the target is the scene point the left camera saw at p_l (cv2.projectPoints through Pinocchio) ...
        assert abs((X - plane.origin) @ plane.normal) < 1e-9
        assert np.allclose(cv_project(head, "left", np.zeros(3), X[None])[0], r.p_l, atol=1e-6)
        # ... and after the one move both cameras' principal points are on it, within a tenth of a pixel
        for s in ("left", "right"):
            miss = np.linalg.norm(cv_project(head, s, drive.command, X[None])[0] - c)
            assert miss < 0.1, (depth, s, miss)


@pytest.mark.slow
def test_gaze_study_cli_writes_the_json_and_meets_the_paper(tmp_path, root):
    """``headdesign gaze`` on a rig with errors nobody here chose (drawn in the test), from a
    folder outside the checkout: the JSON has the fields the issue names, the calibration
    recovered what was injected, the six-trial mean E_g is under 3 px."""
    import json
    import subprocess
    import sys

    study = tmp_path / "g.toml"
    rot, _, _ = write_random_gaze_study(study, 2024, 5, extra='''[matching]
viewpoints_deg = [0, 10]
images = ["coffee"]
[gaze]
trials = 6
scenes = 1
''')
    out = tmp_path / "out" / "g.json"
    run = subprocess.run([sys.executable, "-m", "headdesign", "gaze", str(study), "--json", str(out), "-q"], cwd=tmp_path,
                         capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    d = json.loads(out.read_text())
    assert {"schema_version", "design", "calibration", "matching", "gaze"} <= set(d)
    for s, k in (("left", 0), ("right", 1)):
        c = d["calibration"][s]
        assert c["injected_rotation_deg"] == pytest.approx(rot[k])
        assert np.allclose(c["rotation_deg"], c["injected_rotation_deg"], atol=0.05)
        assert np.allclose(c["offset_mm"], c["injected_offset_mm"], atol=0.5)
    # the zeros carry what the cameras' residual offsets subtend at the rings (0.25 m; see
    # test_calibration_recovers_injected_errors_on_random_rigs)
    inherited = max(math.degrees(math.atan(np.linalg.norm(d["calibration"][s]["residual_offset_mm"][:2]) * 1e-3 / 0.25)) for s in ("left", "right"))
    for j, v in d["calibration"]["servo_zero_deg"].items():
        assert abs(v["estimated"] - v["injected"]) < 0.05 + inherited, j
    assert {"pairs", "mean_E_m_px", "max_E_m_px"} <= set(d["matching"])
    g = d["gaze"]
    assert {"trials", "mean_E_g_px", "max_E_g_px", "iterations"} <= set(g) and g["trials"] == 6
    assert g["mean_E_g_px"] < 3.0 and g["exact"]["mean_E_g_px"] < 1.0
    assert (out.parent / "g_views.png").is_file() and (out.parent / "g_errors.png").is_file()  # the study file's stem
