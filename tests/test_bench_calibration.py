"""``headdesign calibrate`` end to end on the emulated bus, with virtual cameras that see what
the emulated servos really did (``tests/_bench_rig.py``).

Truth: the errors the test builds the bench with (camera rotations and offsets on the pose
modules, servo zeros the encoders do not see, the cameras' intrinsics and distortion) — not the
shipped study's — and the emulator's own state: the shafts, the cameras as built, the servos'
EEPROM after a power cycle. The calibration sees none of it: only the bus and the two streams.
"""

from __future__ import annotations

import json
import math
import os
import random
import signal
import subprocess
import sys
import threading

import numpy as np
import pytest

from _bench_rig import IDS, bench_errors, emulated_bench
from headdesign.cli import main

# Rotations 1-1.6 deg about every axis, offsets 2-4 mm, zeros 2.7-4.1 deg of both signs: the
# test's own, unlike the shipped study's (Table 1's 3 deg, 20 mm and 26 deg).
ERRORS = bench_errors({"left": [1.2, -0.8, 1.5], "right": [-0.9, 1.1, -1.3]},
                      {"left": [4.0, -3.0, 2.5], "right": [-3.5, 2.0, 3.0]},
                      {"tilt": 3.2, "left_pan": -4.1, "right_pan": 2.7})


def _argv(b, out, *extra):
    return ["calibrate", "--port", b.port, "--left", b.urls["left"], "--right", b.urls["right"], "--design", str(b.design_path),
            "--model", str(b.model_path), "-o", str(out), "--bench", b.control, "--camera", str(b.study.path), *extra]


def _angle_deg(a, b) -> float:
    return math.degrees(math.acos(min(1.0, float(a @ b) / float(np.linalg.norm(a) * np.linalg.norm(b)))))


def _numbers_differ(a, b) -> float:
    """The largest difference between the numbers of two JSON trees of the same shape."""
    if isinstance(a, dict):
        assert set(a) == set(b)
        return max([_numbers_differ(a[k], b[k]) for k in a] or [0.0])
    if isinstance(a, list):
        assert len(a) == len(b)
        return max([_numbers_differ(x, y) for x, y in zip(a, b)] or [0.0])
    if isinstance(a, (int, float)) and not isinstance(a, bool):
        return abs(a - b)
    assert a == b
    return 0.0


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory):
    """One session with ``--write-zeros``; the bench kept for the checks on its truth."""
    tmp = tmp_path_factory.mktemp("bench")
    os.environ["HEADDESIGN_STATE_DIR"] = str(tmp / "state")
    with emulated_bench(ERRORS) as b:
        before = {j: s.peek("position_offset") for j, s in b.servos.items()}
        code = main(_argv(b, tmp / "session", "--json", str(tmp / "cal.json"), "--write-zeros"))
        d = json.loads((tmp / "cal.json").read_text())
        from headdesign.gaze.bus_head import BusHead
        from headdesign.gaze.rig import CameraError
        from headdesign.servo import Bus

        # calibrate --bench had the bench's person turn the pose modules by the adjustment: the
        # cameras as built are now the injected errors less the estimates, in the modules' steps
        est = {s: CameraError(tuple(np.radians(d["calibration"][s]["rotation_deg"])),
                              tuple(np.array(d["calibration"][s]["offset_mm"]) * 1e-3)) for s in ("left", "right")}
        from headdesign.gaze.rig import Rig, RigErrors

        want = Rig(b.bench.truth.head, errors=RigErrors.from_units(ERRORS)).adjusted(est).errors
        for s in ("left", "right"):
            np.testing.assert_allclose(b.bench.truth.errors.camera(s).R, want.camera(s).R, atol=1e-9)
            np.testing.assert_allclose(b.bench.truth.errors.camera(s).o, want.camera(s).o, atol=1e-9)
        with Bus(b.port, b.rmap) as bus:
            head = BusHead(bus, IDS, {j: b.model.parameters for j in IDS}, {j: b.design.drive_direction(j) for j in IDS})
            reading = head.move(np.zeros(3))
        axes, forward = b.bench.optical_axes(), b.bench.forward()
        saved = {}
        for j, s in b.servos.items():  # what the EEPROM holds: the register after a power cycle
            s.power_cycle()
            saved[j] = s.peek("position_offset")
        yield {"code": code, "json": d, "tmp": tmp, "reading": reading, "axes": axes, "forward": forward, "before": before,
               "saved": saved, "model": b.model, "design": b.design, "bench": b}
    os.environ.pop("HEADDESIGN_STATE_DIR", None)


def test_calibrate_recovers_the_camera_poses_and_the_zeros_the_bench_hides(calibrated):
    assert calibrated["code"] == 0
    cal = calibrated["json"]["calibration"]
    for s in ("left", "right"):
        rot = np.array(cal[s]["rotation_deg"]) - ERRORS[f"{s}_camera_rotation_deg"]
        off = np.array(cal[s]["offset_mm"]) - ERRORS[f"{s}_camera_offset_mm"]
        assert np.abs(rot).max() < 0.05, (s, rot)
        assert np.abs(off).max() < 0.5, (s, off)
    for j, v in cal["servo_zero_deg"].items():
        assert abs(v["estimated"] - ERRORS["servo_zero_deg"][j]) < 0.05, (j, v)
    # The reading at the initial position is the zero too (to the encoder's count, 0.022 deg).
    for j, v in calibrated["json"]["bench"]["zero_from_reading_deg"].items():
        assert abs(v - ERRORS["servo_zero_deg"][j]) < 0.022, (j, v)


def test_after_write_zeros_commanding_zero_points_both_cameras_forward(calibrated):
    """Checked from the emulator's true state: the shafts' angles, the hidden zeros, the cameras
    as built and as the modules were turned."""
    np.testing.assert_allclose(calibrated["reading"], 0.0, atol=1.5 * calibrated["model"].parameters.resolution_rad)
    for s in ("left", "right"):
        assert _angle_deg(calibrated["axes"][s], calibrated["forward"][s]) < 0.05, s
    # The EEPROM holds the new offsets: the old ones less each zero in counts, by drive direction.
    res = calibrated["model"].parameters.resolution_rad
    cal = calibrated["json"]["calibration"]["servo_zero_deg"]
    for j in IDS:
        want = calibrated["before"][j] - calibrated["design"].drive_direction(j) * round(math.radians(cal[j]["estimated"]) / res)
        assert calibrated["saved"][j] == want != calibrated["before"][j], j
    assert not list((calibrated["tmp"] / "state").glob("*.journal.json"))  # every servo ended configured


def test_the_session_run_offline_gives_the_same_calibration(calibrated, tmp_path):
    tmp = calibrated["tmp"]
    assert main(["gaze", str(tmp / "session" / "manifest.toml"), "--json", str(tmp_path / "offline.json"), "--no-figures", "-q"]) == 0
    offline = json.loads((tmp_path / "offline.json").read_text())
    assert _numbers_differ(calibrated["json"]["calibration"], offline["calibration"]) <= 1e-9
    # 22 board views, 2 ring images at the initial position, 6 at the zero search's command
    assert len(list((tmp / "session").rglob("*.png"))) == 30


def test_live_gaze_on_the_calibrated_bench_brings_random_scenes_to_both_principal_points(calibrated, capsys):
    """After the calibration (zeros written, modules turned), 20 random scenes of the bench, each
    gazed at from q = 0 through the bus and the streams. Truth: the E_g of the point the interest
    point truly is (the true left camera's ray at the shafts' true angles, on the scene's plane),
    at the true joints after the last move — not the re-detected one the loop measures."""
    from headdesign.dynamics import build_head_model
    from headdesign.gaze.bus_head import BusHead
    from headdesign.gaze.cooperative import gaze_error, scene_point
    from headdesign.gaze.live import live_gaze
    from headdesign.gaze.rig import Rig
    from headdesign.gaze.sources import open_source
    from headdesign.servo import Bus

    b = calibrated["bench"]
    bench = b.bench
    rig = Rig(build_head_model(b.design), b.study.intrinsics)

    def locate(p_l, _state):
        R, p = bench.truth.camera_pose("left", bench.true_q())
        return scene_point(bench.scenes[bench.showing]["left"], p, R @ bench.truth.intrinsics.rays(p_l[None])[0])

    def score(_state, target):
        return gaze_error(bench.truth, bench.true_q(), target)

    finals, measured = [], []
    with Bus(b.port, b.rmap) as bus:
        head = BusHead(bus, IDS, {j: b.model.parameters for j in IDS}, {j: b.design.drive_direction(j) for j in IDS})
        with pytest.raises(Exception, match="is its torque on"):  # the fixture power-cycled the servos: torque off
            head.move(np.radians([5.0, 0.0, 0.0]))
        head.torque(True)
        cams = {s: open_source(b.urls[s], b.study.intrinsics, f"--{s}") for s in ("left", "right")}
        try:
            for k in range(20):
                head.move(np.zeros(3))
                bench.show(f"scene/{k}")
                g = live_gaze(head, cams, rig, locate=locate, score=score)
                finals.append(g.result.E_g_px[-1])
                measured += g.result.measured_E_g_px[-1:]  # none when the re-detection is not trusted (a far corner's patch)
        finally:
            for c in cams.values():
                c.close()
    finals = np.array(finals)
    with capsys.disabled():
        print(f"\nlive gaze, 20 scenes: true E_g mean {finals.mean():.3f} px, max {finals.max():.3f} px; "
              f"re-detected mean {np.mean(measured):.3f} px")
    assert finals.mean() < 1.0 and finals.max() < 2.0, finals
    # the command: two scenes through the CLI, E_g per step and the loop rate printed
    argv = ["gaze", "--live", "--port", b.port, "--left", b.urls["left"], "--right", b.urls["right"], "--design",
            str(b.design_path), "--model", str(b.model_path), "--camera", str(b.study.path), "--bench", b.control, "--scenes", "2"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "scene 1 move 1: E_g" in out and "steps/s" in out and "live gaze: 2 scene(s)" in out, out


def test_intrinsics_are_recovered_from_fifteen_board_views_per_camera(tmp_path):
    from headdesign.gaze.camera import Intrinsics
    from headdesign.gaze.images import load_image_manifest
    from headdesign._toml import read_toml

    truth = Intrinsics(640, 480, 561.0, 561.0, 326.5, 236.0, (-0.11, 0.06, 0.0008, -0.0006))
    errors = bench_errors({"left": [0.4, 0.3, -0.5], "right": [-0.3, 0.5, 0.4]}, {"left": [1.0, -1.0, 1.5], "right": [-1.0, 1.0, 1.0]},
                          {"tilt": -2.0, "left_pan": 1.5, "right_pan": -2.5})
    with emulated_bench(errors, intrinsics=truth) as b:
        assert main(_argv(b, tmp_path / "s", "--intrinsics", "--json", str(tmp_path / "cal.json"), "-q")) == 0
    man = load_image_manifest(tmp_path / "s" / "manifest.toml", read_toml(tmp_path / "s" / "manifest.toml"))
    got = man.intrinsics
    assert abs(got.fx_px / truth.fx_px - 1) < 0.005
    assert np.hypot(got.cx_px - truth.cx_px, got.cy_px - truth.cy_px) < 1.0
    # what the distortion does at the image's corner, against the truth's (cv2.projectPoints)
    import cv2

    corner = np.array([[[0.5, 0.38, 1.0]]])
    at = {k: cv2.projectPoints(corner, np.zeros(3), np.zeros(3), K.K, K.dist)[0].ravel() for k, K in (("got", got), ("truth", truth))}
    assert np.linalg.norm(at["got"] - at["truth"]) < 1.0
    d = json.loads((tmp_path / "cal.json").read_text())
    assert d["bench"]["intrinsics"]["views"] == 30 and d["bench"]["intrinsics"]["rms_px"] < 0.5
    assert len(list((tmp_path / "s" / "intrinsics").glob("*.png"))) == 30


# --------------------------------------------------------------------------------------------
# Faults: one line, nothing half-written, no register written unverified
def _one_line(err: str) -> str:
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert len(lines) == 1, err
    return lines[0]


def test_a_camera_stream_that_stops_mid_session_is_one_line_and_nothing_is_written(tmp_path, capsys):
    with emulated_bench(ERRORS) as b:
        threading.Timer(4.0, b.stream.stop).start()  # the cameras' server goes away mid-session
        code = main(_argv(b, tmp_path / "s", "--json", str(tmp_path / "cal.json"), "--write-zeros", "-q"))
        offsets = {j: s.peek("position_offset") for j, s in b.servos.items()}
    line = _one_line(capsys.readouterr().err)
    assert code == 2 and ("--left" in line or "--right" in line), line
    assert "no frame within" in line
    assert not (tmp_path / "s").exists() and not (tmp_path / "cal.json").exists()
    assert not list(tmp_path.glob(".s.partial-*"))
    assert offsets == {j: 0 for j in IDS}


def test_a_servo_that_never_reports_stopped_is_one_line_and_nothing_is_written(tmp_path, capsys):
    from headdesign.servo import Faults

    with emulated_bench(ERRORS, faults=Faults(never_stops=(IDS["tilt"],))) as b:
        code = main(_argv(b, tmp_path / "s", "--json", str(tmp_path / "cal.json"), "--write-zeros", "-q"))
        offsets = {j: s.peek("position_offset") for j, s in b.servos.items()}
    line = _one_line(capsys.readouterr().err)
    assert code == 1 and "servo 2" in line and "tilt" in line and "still moving" in line, line
    assert not (tmp_path / "s").exists() and not (tmp_path / "cal.json").exists()
    assert offsets == {j: 0 for j in IDS}


def _killing(emulator, child, when):
    """Wrap ``emulator.handle``: SIGKILL ``child`` (a Popen, set later) at the request ``when``
    returns true for, before the servos see it."""
    real = emulator.handle
    fired = {"at": None}

    def handle(pkt):
        if fired["at"] is None and child["p"] is not None and when(pkt):
            fired["at"] = emulator.requests
            os.kill(child["p"].pid, signal.SIGKILL)
            return None
        return real(pkt)

    emulator.handle = handle
    return fired


@pytest.mark.parametrize("phase", ["capture", "zeros"])
def test_a_killed_calibrate_leaves_nothing_half_written(tmp_path, phase):
    """SIGKILL in the middle of the session (nothing is written: the images are held until the
    end), or in the middle of writing the zeros, at a random write after the first EEPROM
    unlock (the journal names the servos in doubt; ``servo recover`` completes them, verified):
    never a servo whose saved offset is neither its old one nor the journal's new one."""
    from headdesign.servo import protocol as P

    rng = random.Random(f"{phase}-2026")
    env = {**os.environ, "HEADDESIGN_STATE_DIR": str(tmp_path / "state"), "MPLBACKEND": "Agg"}
    with emulated_bench(ERRORS) as b:
        lock, moves = b.rmap.registers["lock"], {"n": 0}
        child = {"p": None}
        if phase == "capture":
            stop_at = rng.randrange(20, 900)  # a session polls about a thousand times

            def when(pkt):
                moves["n"] += pkt.instruction_or_error == P.SYNC_READ
                return moves["n"] >= stop_at
        else:
            unlocked = {"n": None}
            stop_after = rng.randrange(0, 30)

            def when(pkt):
                if pkt.instruction_or_error == P.WRITE and pkt.params[0] == lock.address and pkt.params[1] == 0 and unlocked["n"] is None:
                    unlocked["n"] = 0
                elif unlocked["n"] is not None and pkt.instruction_or_error == P.WRITE:
                    unlocked["n"] += 1
                return unlocked["n"] is not None and unlocked["n"] >= stop_after
        fired = _killing(b.emulator, child, when)
        child["p"] = subprocess.Popen([sys.executable, "-m", "headdesign", *_argv(b, tmp_path / "s", "--json", str(tmp_path / "c.json"),
                                                                                 "--write-zeros", "-q")],
                                      env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        out, err = child["p"].communicate(timeout=300)
        assert fired["at"] is not None, (out, err, child["p"].returncode, moves, b.emulator.requests)
        assert child["p"].returncode == -signal.SIGKILL
        journals = list((tmp_path / "state").glob("*.journal.json"))
        if phase == "capture":
            assert not (tmp_path / "s").exists() and not (tmp_path / "c.json").exists() and not journals
            for s in b.servos.values():
                s.power_cycle()
            assert {j: s.peek("position_offset") for j, s in b.servos.items()} == {j: 0 for j in IDS}
            return
        # The session and its JSON were whole before the first zero was written.
        assert (tmp_path / "s" / "manifest.toml").is_file() and json.loads((tmp_path / "c.json").read_text())
        assert len(journals) == 1
        doc = json.loads(journals[0].read_text())
        new = {s["joint"]: s["registers"]["position_offset"] for s in doc["servos"]}
        for s in b.servos.values():
            s.power_cycle()
        for j, s in b.servos.items():
            assert s.peek("position_offset") in (0, new[j]), j
        r = subprocess.run([sys.executable, "-m", "headdesign", "servo", "recover", "--port", b.port], env=env,
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stderr
        assert not list((tmp_path / "state").glob("*.journal.json"))
        for s in b.servos.values():
            s.power_cycle()
        assert {j: s.peek("position_offset") for j, s in b.servos.items()} == new
        assert {j: s.peek("lock") for j, s in b.servos.items()} == {j: 1 for j in IDS}


@pytest.mark.parametrize("argv, field, reason", [
    (["calibrate", "--port", "/dev/null", "--left", "nowhere", "--right", "0"], "--left", "not found"),
    (["calibrate", "--port", "/dev/null", "--left", "0", "--right", "0", "--board-square-mm", "500"], "--board-square-mm", "1..100 mm"),
    (["gaze", "--live", "--left", "0"], "--port", "missing"),
    (["gaze", "studies/gaze.toml", "--port", "/dev/null"], "--port", "only with --live"),
    (["gaze", "--track-shift", "--port", "/dev/null", "--to", "1,2"], "--to", "a point x,y,z"),
])
def test_bad_input_to_the_bench_commands_is_one_line_naming_the_flag(root, tmp_path, capsys, argv, field, reason):
    from conftest import STUDIES

    extra = [] if argv[0] == "gaze" and "--live" not in argv and "--track-shift" not in argv else [
        "--design", str(STUDIES / "designs" / "bbcpd.toml"), "--model", str(STUDIES / "servos" / "ht_s_4315.toml")]
    if argv[0] == "calibrate":
        extra += ["-o", str(tmp_path / "s"), "--bench", "http://127.0.0.1:9"]  # not asked before the cameras open
    if argv[1:2] == ["studies/gaze.toml"]:
        argv = ["gaze", str(root / "studies" / "gaze.toml"), *argv[2:]]
    assert main(argv + extra) == 2
    line = _one_line(capsys.readouterr().err)
    assert field in line and reason in line, line
    assert not (tmp_path / "s").exists()


def test_calibrate_refuses_a_session_folder_that_holds_files(root, tmp_path, capsys):
    from conftest import STUDIES

    (tmp_path / "s").mkdir()
    (tmp_path / "s" / "old.png").write_bytes(b"x")
    code = main(["calibrate", "--port", "/dev/null", "--left", "0", "--right", "0", "--design", str(STUDIES / "designs" / "bbcpd.toml"),
                 "--model", str(STUDIES / "servos" / "ht_s_4315.toml"), "-o", str(tmp_path / "s")])
    assert code == 2 and "not an empty folder" in _one_line(capsys.readouterr().err)
    assert [p.name for p in (tmp_path / "s").iterdir()] == ["old.png"]
