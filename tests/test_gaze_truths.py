"""Truths outside the gaze package, and the tests that use them: Eq. 9 as printed against its
signed form, Eq. 13 against its closed form, the gaze budget's ablation.

The helpers here place the cameras from the URDF by ``pin.framesForwardKinematics`` and
project by ``cv2.projectPoints``, with the camera errors composed by
``scipy.spatial.transform.Rotation`` — nothing of ``headdesign.gaze`` — so that the other gaze
tests can check the package's rig, renderer and calibration against them.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from conftest import DESIGNS, STUDIES

K_PAPER = np.array([[532.0, 0.0, 319.0], [0.0, 532.0, 242.0], [0.0, 0.0, 1.0]])
"""Sec. 6.1: f = 532 px, principal point (319, 242)."""
JOINTS = ("tilt", "left_pan", "right_pan")
BOARD_IN_WORLD = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
"""A board facing the head (its normal +x into it), its x to the head's right (-y), its y down
(-z): columns are the board's axes in the base frame (Sec. 4.1's placement)."""


def err_rotation(rotation_rad) -> np.ndarray:
    """``Rz(rz)·Ry(ry)·Rx(rx)`` of ``(rx, ry, rz)``, by scipy (intrinsic Z-Y-X)."""
    rx, ry, rz = rotation_rad
    return Rotation.from_euler("ZYX", [rz, ry, rx]).as_matrix()


def pin_camera_pose(head, side: str, joints, rotation_rad=(0.0, 0.0, 0.0), offset_m=(0.0, 0.0, 0.0)):
    """(R, p) of the camera as built, in the base frame: the URDF frame ``{side}_camera_optical``
    by Pinocchio at physical joints (tilt, left_pan, right_pan), turned by π about its z when its
    y points up at q = 0 (an upside-down camera whose images are delivered upright), then the
    error: ``R·R_err``, ``p + R·o``."""
    import pinocchio as pin

    m = head.model
    d = m.createData()
    fid = m.getFrameId(f"{side}_camera_optical")
    q = pin.neutral(m)
    pin.framesForwardKinematics(m, d, q)
    flip = np.diag([-1.0, -1.0, 1.0]) if d.oMf[fid].rotation[2, 1] > 0 else np.eye(3)
    for name, v in zip(JOINTS, joints):
        q[m.joints[m.getJointId(name)].idx_q] = v
    pin.framesForwardKinematics(m, d, q)
    R = d.oMf[fid].rotation @ flip
    return R @ err_rotation(rotation_rad), d.oMf[fid].translation + R @ np.asarray(offset_m, float)


def cv_project(head, side: str, joints, points, rotation_rad=(0.0, 0.0, 0.0), offset_m=(0.0, 0.0, 0.0), K=K_PAPER, dist=None):
    """Pixels (N, 2) of world points by ``cv2.projectPoints`` through :func:`pin_camera_pose`."""
    R, p = pin_camera_pose(head, side, joints, rotation_rad, offset_m)
    rvec, _ = cv2.Rodrigues(R.T)
    px, _ = cv2.projectPoints(np.atleast_2d(np.asarray(points, float)).reshape(-1, 1, 3), rvec, -R.T @ p, K,
                              np.zeros(5) if dist is None else np.asarray(dist, float))
    return px.reshape(-1, 2)


def axis_angle_to(head, side, joints, point, rotation_rad=(0.0, 0.0, 0.0), offset_m=(0.0, 0.0, 0.0)) -> float:
    """The angle (rad) between the camera's optical axis and its ray to ``point``."""
    R, p = pin_camera_pose(head, side, joints, rotation_rad, offset_m)
    r = np.asarray(point, float) - p
    return math.atan2(np.linalg.norm(np.cross(R[:, 2], r)), R[:, 2] @ r)


def board_corners_world(centre, rows=8, cols=11, square_m=0.015) -> np.ndarray:
    """The inner corners of a ``rows`` x ``cols`` board centred at ``centre``, facing the head,
    in OpenCV's order (row by row from the top-left as the head sees it)."""
    ys, xs = np.mgrid[1:rows, 1:cols]
    local = np.column_stack(((xs.ravel() - cols / 2) * square_m, (ys.ravel() - rows / 2) * square_m, np.zeros(xs.size)))
    return np.asarray(centre, float) + local @ BOARD_IN_WORLD.T


@pytest.fixture(scope="module")
def bbcpd_head():
    from headdesign.design import load_design
    from headdesign.dynamics import build_head_model

    return build_head_model(load_design(DESIGNS / "bbcpd.toml"))


# --- the helpers against the URDF's own numbers ---------------------------------------------
def test_the_truth_helpers_reproduce_the_design_geometry(bbcpd_head):
    """The BBCPD at q = 0: both cameras 0.318 m up, 64 mm either side of the centre line, looking
    along +x with the image's x to the head's right (-y) and y down (-z); a point 1 m straight
    ahead projects on the principal point; +20 mm of optical-centre x moves it 532·0.02/1 px left."""
    for side, y in (("left", 0.064), ("right", -0.064)):
        R, p = pin_camera_pose(bbcpd_head, side, np.zeros(3))
        np.testing.assert_allclose(p, [0.0, y, 0.318], atol=1e-9)
        np.testing.assert_allclose(R, BOARD_IN_WORLD, atol=1e-12)
        np.testing.assert_allclose(cv_project(bbcpd_head, side, np.zeros(3), [[1.0, y, 0.318]])[0], [319, 242], atol=1e-9)
        px = cv_project(bbcpd_head, side, np.zeros(3), [[1.0, y, 0.318]], offset_m=(0.02, 0, 0))[0]
        np.testing.assert_allclose(px, [319 - 532 * 0.02, 242], atol=1e-9)


# --- Eq. 9: the sign it loses ---------------------------------------------------------------
def _relative(head, side, q0, q1, offset):
    """T_c0^c1 (R, t) measured as the paper measures it: the board's pose in each view by
    ``cv2.solvePnP`` on its corners projected by ``cv2.projectPoints``."""
    centre = np.array([0.25, 0.064 if side == "left" else -0.064, 0.318])
    W = board_corners_world(centre)
    obj = (W - centre) @ BOARD_IN_WORLD
    poses = []
    for q in (q0, q1):
        px = cv_project(head, side, q, W, offset_m=offset)
        ok, rvec, tvec = cv2.solvePnP(obj, px, K_PAPER, None, flags=cv2.SOLVEPNP_ITERATIVE)
        assert ok
        poses.append((cv2.Rodrigues(rvec)[0], tvec.ravel()))
    (R0, t0), (R1, t1) = poses
    return R1 @ R0.T, t1 - R1 @ R0.T @ t0


def eq9(t1: float, t3: float, theta: float, signed: bool) -> tuple[float, float, float]:
    """Eq. 9-10 of the paper: (L0, l_x, l_z) from T_c0^c1's t1, t3 and the known turn θ; as
    printed (``sin α = √(M²/(M²+1))``) or with the sign of M kept (``sin α = M/√(M²+1)``)."""
    M = (-t3 * math.sin(theta) - t1 * math.cos(theta) + t1) / (-t1 * math.sin(theta) + t3 * math.cos(theta) - t3)
    ca = 1 / math.sqrt(M * M + 1)
    sa = M * ca if signed else math.sqrt(M * M / (M * M + 1))
    L0 = t1 / (sa - ca * math.sin(theta) - sa * math.cos(theta))
    return L0, L0 * ca, L0 * sa


@pytest.mark.parametrize("ox,oz", [(0.015, 0.010), (-0.015, 0.010), (0.015, -0.010), (-0.015, -0.010)])
def test_eq9_as_printed_loses_the_sign_the_signed_form_and_the_exact_solve_do_not(bbcpd_head, ox, oz):
    """An optical centre (ox, oz) off the pan axis (which passes through the design's optical
    centre), the camera panned by θ = 10°: T_c0^c1 measured from the board (solvePnP). With the
    sign of M kept, Eq. 9-10 return the offset in all four quadrants (l_x = oz, l_z = −ox: the
    paper's end frame is turned by 90° about y from the camera's); as printed, only where M > 0,
    and the distance L0 itself is wrong elsewhere. The package's exact solve (``pose_from_views``,
    views at known pan and tilt increments) finds it in every quadrant."""
    from headdesign.gaze import calibrate as C
    from headdesign.gaze.rig import Rig

    pan = math.radians(10.0)
    theta = -pan  # the paper's θ turns about the camera's y (down): our positive pan (to the left) is −θ
    off = (ox, 0.0, oz)
    R, t = _relative(bbcpd_head, "left", np.zeros(3), np.array([0.0, pan, 0.0]), off)
    np.testing.assert_allclose(Rotation.from_matrix(R).magnitude(), pan, atol=1e-7)
    L0, lx, lz = eq9(t[0], t[2], theta, signed=True)
    np.testing.assert_allclose([lx, lz], [oz, -ox], atol=2e-6)
    np.testing.assert_allclose(abs(L0), math.hypot(ox, oz), atol=2e-6)
    L0p, lxp, lzp = eq9(t[0], t[2], theta, signed=False)
    if (ox > 0) == (oz > 0):  # M = l_z / l_x < 0 here: the printed sin α takes its sign away
        assert abs(abs(L0p) - math.hypot(ox, oz)) > 3e-3 and abs(lzp - (-ox)) > 0.02
    else:
        np.testing.assert_allclose([lxp, lzp], [oz, -ox], atol=2e-6)
    # the exact form the package solves, on noise-free corners (cv2.projectPoints)
    model = Rig(bbcpd_head)
    board = C.Board()
    centre = np.array([0.25, 0.064, 0.318])
    views = [(C.view_command("left", a, b), cv_project(bbcpd_head, "left", C.view_command("left", a, b), board_corners_world(centre), offset_m=off))
             for a, b in C.TRANSLATION_VIEWS_DEG]
    rot, est, rms = C.pose_from_views(model, "left", board, views)
    np.testing.assert_allclose(est, off, atol=1e-6)
    assert np.degrees(np.abs(rot)).max() < 1e-4 and rms < 1e-3


# --- Eq. 13 against its closed form ---------------------------------------------------------
ON_AXES = (0.0, -0.002, 0.0)
"""The optical centres 2 mm up onto the tilt shaft (y is down): then each camera turns about
its optical centre, and a ring on its optical axis moves by f·tan of the turn."""


def _rings_on_axes(head):
    out = {}
    for s in ("left", "right"):
        R, p = pin_camera_pose(head, s, np.zeros(3), offset_m=ON_AXES)
        out[s] = p + R[:, 2] * (0.25 - p[0]) / R[0, 2]
    return out


@pytest.mark.parametrize("zeros,steps", [
    ({"tilt": 0.0, "left_pan": 0.30, "right_pan": -0.25}, (0.0, -0.2, 0.2)),   # pans alone: Eq. 13 is exact
    ({"tilt": 0.20, "left_pan": 0.0, "right_pan": 0.0}, (-0.1, 0.0, 0.0)),     # the tilt alone: exact
    ({"tilt": 0.20, "left_pan": 0.30, "right_pan": -0.25}, (-0.1, 0.2, -0.2)),  # both: the tilt is not
])
def test_eq13_zeros_against_the_closed_form(bbcpd_head, zeros, steps):
    """A camera turning about its optical centre, the ring on its optical axis at q = 0, the
    servos at steps n, m from their zeros (joints at step + zero; images by cv2.projectPoints).
    Tilt outer, pan inner: the ring is seen at Δx = f·tan P, Δy = f·tan T / cos P (P, T the
    joints' physical angles). So Eq. 13 returns each pan's zero exactly, the tilt's exactly
    only when the pans are at 0, else atan(mean(tan T / cos P)) − m."""
    from headdesign.gaze import calibrate as C
    from headdesign.gaze.rig import Rig

    rings = _rings_on_axes(bbcpd_head)
    steps = np.asarray(steps)
    phys = steps + np.array([zeros[j] for j in JOINTS])
    p_c = {s: cv_project(bbcpd_head, s, np.zeros(3), rings[s][None], offset_m=ON_AXES)[0] for s in rings}
    p_0 = {s: cv_project(bbcpd_head, s, phys, rings[s][None], offset_m=ON_AXES)[0] for s in rings}
    np.testing.assert_allclose(p_c["left"], [319, 242], atol=1e-9)
    got = C.eq13_zeros(Rig(bbcpd_head), steps, p_c, p_0)
    T, P = phys[0], phys[1:]
    assert got["left_pan"] == pytest.approx(zeros["left_pan"], abs=1e-9)
    assert got["right_pan"] == pytest.approx(zeros["right_pan"], abs=1e-9)
    tilt = math.atan(np.mean(math.tan(T) / np.cos(P))) - steps[0]
    assert got["tilt"] == pytest.approx(tilt, abs=1e-9)
    if np.any(P != 0) and T != 0:
        assert abs(got["tilt"] - zeros["tilt"]) > math.radians(0.3)  # the small-angle form's miss
    else:
        assert got["tilt"] == pytest.approx(zeros["tilt"], abs=1e-9)


# --- the gaze budget and its ablation -------------------------------------------------------
def test_each_source_alone_is_drawn_alone_uniformly_within_its_tolerance():
    """``draw_errors`` with one source: the others are exactly zero; the drawn one is uniform on
    ±b (closed form: |x| ≤ b, mean 0, variance b²/3, checked to 4 standard errors)."""
    from headdesign.gaze.budget import SOURCES, GazeTolerances, draw_errors

    tol = GazeTolerances(math.radians(2.0), 0.01, math.radians(20.0))
    bound = {"camera_rotation": tol.camera_rotation_rad, "camera_offset": tol.camera_offset_m, "servo_zero": tol.servo_zero_rad}
    rng = np.random.default_rng(0)
    n = 600
    for src in SOURCES:
        draws = [draw_errors(rng, tol, (src,)) for _ in range(n)]
        vals = {"camera_rotation": np.array([[e.left.rotation_rad, e.right.rotation_rad] for e in draws]).ravel(),
                "camera_offset": np.array([[e.left.offset_m, e.right.offset_m] for e in draws]).ravel(),
                "servo_zero": np.array([list(e.servo_zero_rad.values()) for e in draws]).ravel()}
        for k, v in vals.items():
            if k != src:
                assert np.all(v == 0), (src, k)
                continue
            b = bound[k]
            assert np.all(np.abs(v) <= b)
            se_var = b**2 * math.sqrt(4 / 45 / v.size)  # the variance's standard error for U(-b, b)
            assert abs(v.mean()) < 4 * b / math.sqrt(3 * v.size) and abs(v.var() - b**2 / 3) < 4 * se_var, (k, v.mean(), v.var())


def test_the_ablation_runs_each_source_alone_calibrated_and_not(monkeypatch):
    """The ablation's bookkeeping against what each sample was run with: every source alone,
    once calibrated and once not, each with its own seeds."""
    from headdesign.gaze import budget as B

    seen = []

    def fake(job, seed):
        seen.append((job.sources, job.calibrated, seed))
        return {"sources": job.sources, "calibrated": job.calibrated, "seed": seed}

    monkeypatch.setattr(B, "run_sample", fake)
    job = B.BudgetJob("unused.toml", None, B.GazeTolerances(), calibrated=False, trials=1, calibration_distance_m=0.25)
    out = B.ablation(job, samples=2, seed=3, workers=1)
    assert set(out) == set(B.SOURCES) and len(seen) == 2 * 2 * len(B.SOURCES)
    for src, by in out.items():
        assert set(by) == {False, True}
        for cal, rs in by.items():
            assert len(rs) == 2 and all(r["sources"] == (src,) and r["calibrated"] is cal for r in rs)
    seeds = [s for _, _, s in seen]
    assert len(set(seeds)) == len(seeds)


@pytest.fixture(scope="module")
def gains():
    from headdesign.servo.firmware import shipped_gains

    return shipped_gains(STUDIES / "gains" / "bbcpd_tuning.json")


@pytest.mark.parametrize("source", ["camera_rotation", "servo_zero"])
def test_a_budget_sample_scores_its_gazes_as_the_cameras_see_them(bbcpd_head, gains, monkeypatch, source):
    """One sample with one source alone (not calibrated): the rig it gazes with carries that
    source's error only, drawn as ``draw_errors`` draws it from the sample's seed; its gaze error
    is the angle between each true camera's optical axis and its ray to the target, at the joints
    the drive reached — recomputed here through Pinocchio and scipy (the budget's own projection
    unused); and an uncalibrated rig misses by about the injected error (degrees, not the
    hundredths an ideal rig leaves)."""
    from headdesign.gaze import budget as B
    from headdesign.gaze import cooperative as G

    calls = []
    real = G.gaze

    def spy(rig, model, drv, planes, **kw):
        r = real(rig, model, drv, planes, **kw)
        calls.append((rig.errors, drv, r))
        return r

    monkeypatch.setattr(G, "gaze", spy)
    tol = B.GazeTolerances()
    job = B.BudgetJob(str(DESIGNS / "bbcpd.toml"), gains, tol, calibrated=False, trials=1, calibration_distance_m=0.25, sources=(source,))
    out = B.run_sample(job, 5)
    drawn = B.draw_errors(np.random.default_rng(5), tol, (source,))
    assert len(calls) == 1
    err, drv, r = calls[0]
    assert err == drawn
    joints = drv.servo_angle + np.array([drawn.servo_zero_rad[j] for j in JOINTS])
    angle = max(axis_angle_to(bbcpd_head, s, joints, r.target_world, drawn.camera(s).rotation_rad, drawn.camera(s).offset_m)
                for s in ("left", "right"))
    assert out["gaze_error_rad"] == pytest.approx(angle, rel=1e-6, abs=1e-9)
    assert out["gaze_error_rad"] > math.radians(0.3)


def test_calibration_bakes_the_servos_static_error_into_the_zeros_more_for_the_low_cog_head(gains):
    """Why the low-CoG head's calibrated budget is the servos' static error's (the report): the
    zero solve takes the command for the joint angle, so what the tilt servo leaves of its
    command under its load at the search step is estimated as part of the zero (and kept by
    the re-zeroing). The search's step (tilt 10°, pans ±5°) from rest at the servos' zero through
    the servo simulation, the rings seen where the joints really are (cv2.projectPoints): the
    zeros solved are the injected ones plus the static errors the drive left. The low-CoG
    head's tilt carries its cameras 145 mm below its axis — a gravity torque over ten times the
    BBCPD's, by the servo load — and bakes in more."""
    from headdesign.design import load_design
    from headdesign.dynamics import build_head_model
    from headdesign.gaze import calibrate as C
    from headdesign.gaze.rig import Rig, RigErrors
    from headdesign.gaze.servo_drive import ServoDrive
    from headdesign.servo import compute_servo_load

    injected = np.radians([-12.0, 3.0, -4.0])
    steps = np.radians([10.0, 5.0, -5.0])
    baked, amplitude = {}, {}
    for name in ("bbcpd", "low_cog"):
        head = build_head_model(load_design(DESIGNS / f"{name}.toml"))
        model = Rig(head)
        drv = ServoDrive(Rig(head, errors=RigErrors(servo_zero_rad=dict(zip(JOINTS, injected)))), gains)
        reached = drv.at(np.zeros(3))(steps)  # the joints' physical angles
        static = reached - injected - steps
        centres = C.ring_centres(model, 0.25)
        obs = [(s, steps, cv_project(head, s, reached, centres[s][None])[0]) for s in ("left", "right")]
        est = C.solve_zeros(model, obs, 0.25)
        np.testing.assert_allclose([est[j] for j in JOINTS], injected + static, atol=1e-7)
        baked[name] = abs(static[0])
        amplitude[name] = abs(compute_servo_load(head, "tilt", head.neutral()).gravity_amplitude_Nm)
    print({k: math.degrees(v) for k, v in baked.items()}, amplitude)
    assert amplitude["low_cog"] > 10 * amplitude["bbcpd"]
    assert baked["low_cog"] > 5 * baked["bbcpd"] and baked["low_cog"] > math.radians(0.05)
