"""The web viewer (headdesign view), without a browser: what its sliders pose, what its motions
read out, and how the command starts, refuses and stops.

Truths: yourdfpy's forward kinematics of the same URDF (what the browser draws) against the
frusta the viewer places from Pinocchio; a rotation about the tilt axis by scipy's Rotation; the
single-joint equation of motion tau = M_tt(q) alpha + g_t(q) with M from CRBA and g from the
subtree's centre of mass (not RNEA); the geometry of fixation (both optical axes through the
paper's fixation points); the operating system's sockets for the port and the exit."""

from __future__ import annotations

import math
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request

import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial.transform import Rotation

from headdesign.cli import main
from headdesign.dynamics import build_head_model
from headdesign.viewer import HeadViewer, default_motions
from headdesign.viewer.motions import EXAMPLE_2_C, EXAMPLE_2_D, FIG12_ACCEL_TIME_S, FIG12_SPEED_RAD_S

from conftest import DESIGNS, STUDIES
from test_urdf_design import RENAMED, design_text, write_package


@pytest.fixture(scope="module")
def viewer(bbcpd):
    head = build_head_model(bbcpd)
    v = HeadViewer(bbcpd, default_motions(head)[0], port=0)
    yield v
    v.close()


def _frustum_pose(viewer, side):
    h = viewer._frusta[side][1]
    # copies: viser updates a handle's arrays in place
    return np.array(h.position, float), Rotation.from_quat(np.array(h.wxyz, float), scalar_first=True).as_matrix()


def _optical_link_pose(viewer, frame):
    """The optical frame's pose by yourdfpy, from the configuration the browser was sent."""
    u = viewer._viser_urdf._urdf
    T = u.get_transform(frame, u.base_link)
    return T[:3, 3], T[:3, :3]


@pytest.mark.parametrize("q_deg", [{"tilt": 30.0}, {"tilt": -75.0, "left_pan": 20.0, "right_pan": -45.0}])
def test_the_frusta_follow_the_urdf_the_browser_draws(viewer, q_deg):
    for j, s in viewer._sliders.items():
        s.value = q_deg.get(j, 0.0)
    for side in ("left", "right"):
        p, R = _frustum_pose(viewer, side)
        p_u, R_u = _optical_link_pose(viewer, f"{side}_camera_optical")
        np.testing.assert_allclose(p, p_u, atol=1e-9)
        np.testing.assert_allclose(R, R_u, atol=1e-9)


def test_the_tilt_slider_turns_the_cameras_about_the_tilt_axis(viewer):
    for s in viewer._sliders.values():
        s.value = 0.0
    before = {side: _frustum_pose(viewer, side) for side in ("left", "right")}
    point, axis = viewer.head.joint_axis_world("tilt")
    viewer._sliders["tilt"].value = 40.0
    turn = Rotation.from_rotvec(math.radians(40.0) * axis).as_matrix()
    for side, (p0, R0) in before.items():
        p, R = _frustum_pose(viewer, side)
        np.testing.assert_allclose(p, point + turn @ (p0 - point), atol=1e-9)
        np.testing.assert_allclose(R, turn @ R0, atol=1e-9)
    # the CoM sphere: the tilt load's centre of mass turns with it
    viewer._sliders["tilt"].value = 0.0
    c0 = np.array(viewer._com.position, float)
    viewer._sliders["tilt"].value = 40.0
    np.testing.assert_allclose(np.array(viewer._com.position, float), point + turn @ (c0 - point), atol=1e-9)


def _gravity_lever_torque(head, q, joint):
    """g_joint(q) from the subtree's mass and centre of mass: (c - p) x (m g) . axis."""
    model, data = head.model, head.model.createData()
    pin.centerOfMass(model, data, q, True)
    jid = head.joint_id(joint)
    c = data.oMi[jid].act(data.com[jid])
    m = data.mass[jid]
    p, u = head.joint_axis_world(joint, q)
    return float(np.cross(c - p, m * model.gravity.linear) @ u) * -1.0  # the torque the joint must give


@pytest.mark.parametrize("t_s", [0.2, 0.45, 1.2])
def test_the_fig12_readout_is_the_equation_of_motion(viewer, t_s):
    viewer._motion_dd.value = next(n for n in viewer.motions if n.startswith("Fig. 12"))
    viewer._time.value = t_s
    head = viewer.head
    tilt = math.radians(viewer._sliders["tilt"].value)
    # the pose: the ramp's closed form, 1/2 alpha t^2 then cruise
    alpha = FIG12_SPEED_RAD_S / FIG12_ACCEL_TIME_S
    theta = 0.5 * alpha * t_s**2 if t_s < FIG12_ACCEL_TIME_S else \
        0.5 * alpha * FIG12_ACCEL_TIME_S**2 + FIG12_SPEED_RAD_S * (t_s - FIG12_ACCEL_TIME_S)
    assert tilt == pytest.approx(theta, abs=math.radians(0.0501))  # the slider shows 0.1 deg steps
    q = head.neutral()
    q[head.q_index("tilt")] = theta
    M = pin.crba(head.model, head.model.createData(), q)
    i = head.v_index("tilt")
    a = alpha if t_s < FIG12_ACCEL_TIME_S else 0.0
    want = M[i, i] * a + _gravity_lever_torque(head, q, "tilt")
    assert viewer._torque_fields["tilt"].value == pytest.approx(want, rel=1e-6, abs=1e-6)
    assert viewer.torque_Nm["tilt"] == pytest.approx(want, rel=1e-9, abs=1e-12)


def test_the_holding_torque_at_a_slider_pose(viewer):
    viewer._sliders["left_pan"].value = 0.0
    viewer._sliders["tilt"].value = 65.0
    q = viewer.head.neutral()
    q[viewer.head.q_index("tilt")] = math.radians(65.0)
    assert viewer.torque_Nm["tilt"] == pytest.approx(_gravity_lever_torque(viewer.head, q, "tilt"), rel=1e-9, abs=1e-12)
    assert "holding" in viewer._source_md.content


def test_the_clearance_readout_is_the_pose_modules_corner_at_the_side_bar(viewer, bbcpd):
    """At 55 deg of left pan the left pose module (a square of half side h on the pan axis, the
    pan offset p from the centre) reaches y = p + h (cos a + sin a); the frame's inner side bar
    stands at half its inner width: the smallest clearance shown is the difference, and its
    segment joins the two parts (its length the clearance)."""
    cat, lay = bbcpd.catalogue, bbcpd.layout
    h, a = cat.pose_module.size_m[0] / 2, math.radians(55.0)
    want = cat.transmission_frame.inner_width_m / 2 - (lay.pan_offset_m + h * (math.cos(a) + math.sin(a)))
    for s in viewer._sliders.values():
        s.value = 0.0
    viewer._sliders["left_pan"].value = 55.0
    assert viewer.clearance_m == pytest.approx(want, abs=1e-9)
    assert viewer.clearance_pair == ("transmission_frame_2", "left_pose_module")
    seg = np.array(viewer._clearance.points, float)[0]
    assert np.linalg.norm(seg[1] - seg[0]) == pytest.approx(want, abs=1e-9)
    assert f"{want * 1e3:.2f} mm" in viewer._clearance_md.content and "INTERFERENCE" not in viewer._clearance_md.content
    viewer._sliders["left_pan"].value = 0.0


def test_the_low_cog_frame_interferes_at_full_tilt(low_cog):
    """The low-CoG device at its tilt's upper limit: its drawing found the interference; the
    viewer names it the same (coal's signed distance, negative)."""
    from headdesign.drawing import draw_design

    v = HeadViewer(low_cog, port=0)
    try:
        v._sliders["tilt"].value = v._sliders["tilt"].max
        want = draw_design(low_cog).postures["tilt at max"]
        assert v.clearance_m < 0 and v.clearance_m == pytest.approx(want.clearance_m, abs=1e-9)  # the slider holds 0.001 deg
        assert v.clearance_pair == want.clearance_pair and "INTERFERENCE" in v._clearance_md.content
    finally:
        v.close()


def test_playback_runs_the_motion_to_its_end(viewer):
    name = next(n for n in viewer.motions if n.startswith("Fig. 12"))
    viewer.play(name)
    assert viewer.playing
    deadline = time.monotonic() + 60
    while viewer.playing and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not viewer.playing
    assert viewer._time.value == pytest.approx(round(viewer.motions[name].duration_s, 3))
    assert viewer._sliders["tilt"].value >= 90.0  # it cruises past 90 deg
    assert viewer._play_button.label == "Play"


def test_the_example_2_shift_fixates_c_then_d(viewer):
    """Both optical axes pass through C at the start and D at the end (the paper's points, in
    this head's eye separations)."""
    from headdesign.dynamics.gaze_shift import head_frame

    m = next(m for n, m in viewer.motions.items() if "Example 2" in n)
    L, b, Rp = head_frame(viewer.head)
    for t, P in ((0.0, EXAMPLE_2_C), (m.duration_s, EXAMPLE_2_D)):
        X = L + b * Rp.T @ np.asarray(P)
        q_rad, _ = m.state(t)
        q = viewer.head.neutral()
        for j, v in q_rad.items():
            q[viewer.head.q_index(j)] = v
        data = viewer.head.model.createData()
        pin.framesForwardKinematics(viewer.head.model, data, q)
        for side in ("left", "right"):
            M = data.oMf[viewer.head.model.getFrameId(f"{side}_camera_optical")]
            r = X - M.translation
            miss = np.linalg.norm(r - (r @ M.rotation[:, 2]) * M.rotation[:, 2])
            assert miss < 1e-6 * np.linalg.norm(r), (t, side, miss)


def test_a_urdf_head_under_other_names(tmp_path):
    """A URDF head whose joints and frames carry a CAD exporter's names: the sliders are the
    roles, the browser's configuration goes to the URDF's own joints."""
    from headdesign.design import load_design

    write_package(DESIGNS / "bbcpd.toml", tmp_path / "ws")
    (tmp_path / "head.toml").write_text(design_text("ws/bbcpd_description/urdf/head.urdf"))
    d = load_design(tmp_path / "head.toml")
    v = HeadViewer(d, port=0)
    try:
        assert set(v._sliders) == {"tilt", "left_pan", "right_pan"}
        v._sliders["tilt"].value = 25.0
        v._sliders["right_pan"].value = -30.0
        for side in ("left", "right"):
            p, R = _frustum_pose(v, side)
            p_u, R_u = _optical_link_pose(v, RENAMED[f"{side}_camera_optical"])
            np.testing.assert_allclose(p, p_u, atol=1e-9)
            np.testing.assert_allclose(R, R_u, atol=1e-9)
    finally:
        v.close()


# -- the command ---------------------------------------------------------------------------------
def test_a_port_in_use_is_refused(capsys):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        assert main(["view", str(DESIGNS / "bbcpd.toml"), "--port", str(port)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--port" in err[0] and f"127.0.0.1:{port} is in use" in err[0], err


def test_a_design_that_does_not_validate_is_refused(design_dir, capsys):
    bad = design_dir / "bbcpd.toml"
    bad.write_text(bad.read_text().replace("schema_version = 1", "schema_version = 1\nmistake = 3", 1))
    assert main(["view", str(bad), "--port", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(bad) in err[0] and "mistake" in err[0], err


def test_a_study_of_another_head_is_refused(capsys):
    study = STUDIES / "tiago_pro_head.toml"
    assert main(["view", str(DESIGNS / "bbcpd.toml"), "--port", "0", "--study", str(study)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "tiago_pro_head.toml" in err[0], err


def test_the_command_prints_its_url_and_stops_on_ctrl_c(tmp_path):
    """From a folder outside the checkout: the URL printed serves the page; SIGINT ends it with
    one line, exit 130, and the port is free again."""
    p = subprocess.Popen([sys.executable, "-m", "headdesign", "view", str(DESIGNS / "bbcpd.toml"), "--port", "0"],
                         cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        line = p.stdout.readline()
        assert line.startswith("headdesign view: bbcpd at http://127.0.0.1:"), (line, p.stderr.read() if p.poll() is not None else "")
        url = line.split(" at ")[1].split()[0]
        with urllib.request.urlopen(url, timeout=30) as r:
            assert r.status == 200 and b"<html" in r.read(2000).lower()
        os.killpg(p.pid, signal.SIGINT)
        out, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    assert p.returncode == 130
    assert out == "" and len(err.strip().splitlines()) == 1 and "interrupted" in err, (out, err)
    port = int(url.rsplit(":", 1)[1])
    with socket.socket() as s:
        s.bind(("127.0.0.1", port))  # free


def test_a_foreign_neck_without_cameras(tmp_path):
    """TIAGo Pro's neck from example-robot-data as a URDF head (a pan-tilt unit, no cameras):
    no frusta, the gaze shift not offered (and said why), the Fig. 12 run cut at the tilt's
    upper limit, and the holding torque the subtree's centre of mass gives."""
    from headdesign.design import load_design
    from headdesign.dynamics import example_robot_urdf

    jm = {"tilt": "head_2_joint", "left_pan": "head_1_joint"}
    text = design_text(example_robot_urdf("tiago_pro_description/robots/tiago_pro.urdf").as_posix(), name="tiago_neck", joints=jm,
                       cameras=False).replace("drive_direction = { tilt = -1 }\n", "")
    (tmp_path / "tiago.toml").write_text(text)
    d = load_design(tmp_path / "tiago.toml")
    head = build_head_model(d)
    motions, skipped = default_motions(head)
    upper = math.degrees(head.model.upperPositionLimit[head.q_index("tilt")])
    assert [m.name for m in motions] == [f"Fig. 12 run: tilt 0 → {upper:.0f}°, ramped to 60°/s in 0.5 s"]
    assert len(skipped) == 1 and "Example 2" in skipped[0] and "left_camera_optical" in skipped[0]
    assert motions[0].state(motions[0].duration_s)[0]["tilt"] == pytest.approx(math.radians(upper), abs=1e-9)
    v = HeadViewer(d, motions, port=0, notes=skipped)
    try:
        assert v._frusta == {} and set(v._sliders) == {"tilt", "left_pan"}
        v._sliders["tilt"].value = 10.0
        q = head.neutral()
        q[head.q_index("tilt")] = math.radians(10.0)
        assert v.torque_Nm["tilt"] == pytest.approx(_gravity_lever_torque(head, q, "tilt"), rel=1e-9, abs=1e-12)
    finally:
        v.close()


def test_stop_ends_a_playback_before_its_end(viewer):
    name = next(n for n in viewer.motions if n.startswith("Fig. 12"))  # 1.75 s
    viewer.play(name)
    time.sleep(0.2)
    viewer.stop_playback()
    t = viewer._time.value
    assert not viewer.playing and 0.0 < t < viewer.motions[name].duration_s
    time.sleep(0.3)
    assert viewer._time.value == t  # nothing moves after the stop
    assert viewer._play_button.label == "Play"


def test_a_torque_studys_profile_plays_on_the_design(tmp_path, bbcpd):
    """``--study``: the study's trapezoid (tilt 0 -> 40 deg at 90 deg/s, 360 deg/s^2) is a motion of
    the viewer, named by the study's title and file; it ends at 40 deg, and its torque at the
    cruise is the holding torque (no acceleration there). A profile past the tilt's range is
    refused naming the study file."""
    from headdesign.checks import load_study
    from headdesign.viewer import study_motion

    def write(end_deg):
        p = tmp_path / f"up_{end_deg:g}.toml"
        p.write_text(f'''schema_version = 1
kind = "torque"
title = "tilt up"
figure = "up.png"
[model]
design = "{(DESIGNS / 'bbcpd.toml').as_posix()}"
[profile]
kind = "trapezoid"
joint = "tilt"
start_deg = 0.0
end_deg = {end_deg}
speed_deg_s = 90.0
accel_deg_s2 = 360.0
''')
        return p

    head = build_head_model(bbcpd)
    m = study_motion(load_study(write(40.0)), head)
    assert m.name == "tilt up (up_40.toml)"
    assert m.state(m.duration_s)[0]["tilt"] == pytest.approx(math.radians(40.0), abs=1e-12)
    t_cruise = 0.25 + 0.5 * (math.radians(40.0) - math.radians(90.0) * 0.25) / math.radians(90.0)  # mid-cruise
    q_rad, tau = m.state(t_cruise)
    q = head.neutral()
    q[head.q_index("tilt")] = q_rad["tilt"]
    assert tau["tilt"] == pytest.approx(_gravity_lever_torque(head, q, "tilt"), rel=1e-9, abs=1e-12)
    from headdesign.errors import StudyError

    with pytest.raises(StudyError, match=r"up_150.toml.*profile"):
        study_motion(load_study(write(150.0)), head)


def test_the_frusta_take_the_cameras_intrinsics(tmp_path, bbcpd, monkeypatch):
    """``--camera``: a [camera] of 1280 x 720 px, f = 800 px gives frusta of vertical field of
    view 2 atan(360 / 800) and aspect 16:9 (viser's frustum: vertical fov, width over height)."""
    import headdesign.viewer.app as A

    made = []
    real = A.HeadViewer.__init__

    def spy(self, *a, **k):
        real(self, *a, **k)
        made.append(self)

    monkeypatch.setattr(A.HeadViewer, "__init__", spy)
    cam = tmp_path / "cam.toml"
    cam.write_text("[camera]\nwidth_px = 1280\nheight_px = 720\nfocal_px = 800.0\nprincipal_px = [639.5, 359.5]\n")
    monkeypatch.setattr("time.sleep", lambda s: (_ for _ in ()).throw(KeyboardInterrupt))  # serve, then Ctrl-C
    assert main(["view", str(DESIGNS / "bbcpd.toml"), "--port", "0", "--camera", str(cam), "-q"]) == 130
    f = made[0]._frusta["left"][1]
    assert f.fov == pytest.approx(2 * math.atan(360 / 800), rel=1e-12) and f.aspect == pytest.approx(16 / 9, rel=1e-12)
