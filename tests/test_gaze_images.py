"""Calibration from real images (``kind = "calibration_images"``): the hardware route.

The truth is an injected error recovered: a virtual rig with random errors renders the images a
real session would capture (PNG files and a manifest of joint angles, as a user would bring
them), and the calibration from the files alone — it never sees the rig — must find what was
injected. The adjustment's rotation is checked against the closed form (it undoes the estimate).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import STUDIES, write_random_gaze_study
from test_gaze_truths import cv_project, err_rotation, pin_camera_pose
from headdesign.errors import StudyError
from headdesign.gaze import calibrate as C
from headdesign.gaze.images import adjustment, calibrate_from_images, write_calibration_images
from headdesign.gaze.rig import CameraError, RigErrors, rot_zyx, zyx_angles

HEADDESIGN = str(Path(sys.executable).with_name("headdesign"))


def _study(tmp: Path, seed: int):
    """A gaze study of the BBCPD with random errors (Table 1's size), and those errors."""
    from headdesign.checks import load_study

    p = tmp / "rig.toml"
    write_random_gaze_study(p, seed, seed)
    study = load_study(p)
    return study, study.rig_errors


def _write(files: dict, folder: Path) -> Path:
    for name, data in files.items():
        (folder / name).parent.mkdir(parents=True, exist_ok=True)
        (folder / name).write_bytes(data)
    return folder / "manifest.toml"


@pytest.fixture(scope="module", params=[True, False], ids=["adjusted", "not_adjusted"])
def session(request, tmp_path_factory):
    """A folder of rendered calibration images with its manifest, the errors behind them."""
    tmp = tmp_path_factory.mktemp("images")
    study, err = _study(tmp, 31 if request.param else 32)
    folder = tmp / "session"  # a sibling of the study: the manifest's paths are its own
    return _write(write_calibration_images(study, folder, adjusted=request.param), folder), err


def _check_recovered(cal: dict, err: RigErrors) -> None:
    for s in ("left", "right"):
        est = CameraError(tuple(np.radians(cal[s]["rotation_deg"])), tuple(np.asarray(cal[s]["offset_mm"]) * 1e-3))
        inj = err.camera(s)
        d = rot_zyx(est.rotation_rad).T @ inj.R
        assert math.degrees(np.linalg.norm(zyx_angles(d))) < 0.05, (s, cal[s]["rotation_deg"], np.degrees(inj.rotation_rad))
        assert np.linalg.norm(est.o - inj.o) < 0.5e-3, (s, cal[s]["offset_mm"], inj.o * 1e3)
        assert cal[s]["reprojection_rms_px"] < 0.5
    # With the rings seen at the initial position ([[initial]], Eq. 13's p_c) the zero solve
    # takes each optical centre across its axis as unknowns: within 0.05 deg whatever the
    # offsets' estimate left. Without them the zeros take the estimated offsets as exact: 0.05 deg
    # plus what a 0.5 mm offset error subtends at the rings (0.25 m).
    with_initial = cal["zero_solve_centre_mm"] is not None
    assert with_initial == (cal["zero_images"]["initial"] == 2)
    bound = 0.05 if with_initial else 0.05 + math.degrees(math.atan(0.5e-3 / 0.25))
    for j, v in cal["servo_zero_deg"].items():
        assert abs(v["estimated"] - math.degrees(err.servo_zero_rad[j])) < bound, (j, with_initial)


def test_calibration_from_image_files_recovers_the_injected_errors(session):
    """The CLI, run from another folder on the manifest alone, finds the errors the images were
    rendered with (whether or not the modules were adjusted before the ring images)."""
    manifest, err = session
    out = manifest.parent.parent / "out" / "cal.json"
    r = subprocess.run([HEADDESIGN, "gaze", str(manifest), "--json", str(out)], cwd=manifest.parent.parent.parent,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    d = json.loads(out.read_text())
    assert d["kind"] == "calibration_images" and d["design"] == "bbcpd"
    _check_recovered(d["calibration"], err)
    assert d["calibration"]["zero_images"]["used"] >= 2
    assert (out.parent / "manifest_images.png").is_file()
    # the adjustment undoes the estimate (closed form: R(adjustment) · R(estimate) = I, to the
    # modules' 0.01 deg steps)
    for s in ("left", "right"):
        c = d["calibration"][s]
        R = rot_zyx(np.radians(c["adjustment"]["rotation_deg"])) @ rot_zyx(np.radians(c["rotation_deg"]))
        assert math.degrees(np.linalg.norm(zyx_angles(R))) < 0.01
        assert np.allclose(c["adjustment"]["offset_mm"], -np.asarray(c["offset_mm"]), atol=0.006)


def test_a_manifest_without_initial_ring_images_still_calibrates_and_says_so(session, tmp_path):
    """[[initial]] is optional: without it the zero solve takes the estimated offsets as exact
    (the looser bound), the JSON's zero_solve_centre_mm is null and the CLI says so."""
    import re

    manifest, err = session
    stripped = manifest.parent / "no_initial.toml"
    text = manifest.read_text()
    assert text.count("[[initial]]") == 2
    stripped.write_text(re.sub(r'\[\[initial\]\]\ncamera = "\w+"\nimage = "[^"]+"\n\n?', "", text))
    out = tmp_path / "cal.json"
    r = subprocess.run([HEADDESIGN, "gaze", str(stripped), "--json", str(out), "--no-figures"], cwd=tmp_path,
                       capture_output=True, text=True, timeout=300)
    stripped.unlink()
    assert r.returncode == 0, r.stderr
    assert "no [[initial]] ring images" in r.stdout
    cal = json.loads(out.read_text())["calibration"]
    assert cal["zero_solve_centre_mm"] is None and cal["zero_images"]["initial"] == 0
    _check_recovered(cal, err)


def test_a_second_initial_image_of_one_camera_is_refused(session, tmp_path):
    from headdesign._toml import read_toml
    from headdesign.gaze.images import load_image_manifest

    manifest, _ = session
    text = manifest.read_text().replace('image = "initial/right.png"', 'image = "initial/left.png"', 1).replace(
        '[[initial]]\ncamera = "right"', '[[initial]]\ncamera = "left"', 1)
    bad = manifest.parent / "two_left.toml"
    bad.write_text(text)
    try:
        with pytest.raises(StudyError, match=r"initial\[1\]\.camera"):
            load_image_manifest(bad, read_toml(bad))
    finally:
        bad.unlink()


def test_images_delivered_upside_down_are_turned_upright(session, tmp_path):
    """The BBCPD's right camera hangs upside down: its raw images (turned by 180 deg) with
    ``images_upright = false`` give the same estimates, bit for bit (the turn is lossless)."""
    import cv2

    from headdesign.checks import load_study

    manifest, _ = session
    folder = tmp_path / "raw"
    for p in manifest.parent.rglob("*"):
        if p.is_file():
            q = folder / p.relative_to(manifest.parent)
            q.parent.mkdir(parents=True, exist_ok=True)
            if p.suffix == ".png" and p.name.startswith("right"):
                cv2.imwrite(str(q), cv2.rotate(cv2.imread(str(p)), cv2.ROTATE_180))
            else:
                q.write_bytes(p.read_bytes())
    text = (folder / "manifest.toml").read_text()
    design = (manifest.parent / text.split('design = "')[1].split('"')[0]).resolve()
    text = text.replace("images_upright = true", "images_upright = false").replace(
        text.split('design = "')[1].split('"')[0], design.as_posix())
    (folder / "manifest.toml").write_text(text)
    a = calibrate_from_images(load_study(manifest)).calibration
    b = calibrate_from_images(load_study(folder / "manifest.toml")).calibration
    for s in ("left", "right"):
        assert a[s]["rotation_deg"] == b[s]["rotation_deg"] and a[s]["offset_mm"] == b[s]["offset_mm"]
    assert a["servo_zero_deg"] == b["servo_zero_deg"]
    # read as upright, the raw right images are refused, naming the first of them: the board's
    # black corner square is at the bottom right (its corners alone would give a plausible,
    # wrong rotation: the pattern is symmetric under 180 deg but for its colours)
    (folder / "manifest.toml").write_text(text.replace("images_upright = false", "images_upright = true"))
    with pytest.raises(StudyError, match="turned by 180 deg") as e:
        calibrate_from_images(load_study(folder / "manifest.toml"))
    assert e.value.field == "pose[11].image"


def test_pose_views_about_one_axis_only_are_refused(session, tmp_path):
    """Views turned about the pan axis only cannot fix the optical centre's component along
    it: the calibration says so (naming ``pose``) rather than returning a number."""
    from headdesign.checks import load_study

    manifest, _ = session
    text = manifest.read_text()
    blocks = text.split("\n[[")
    keep = [b for b in blocks if not (b.startswith("pose]]") and "tilt = 0.0," not in b)]
    p = manifest.parent / "pan_only.toml"
    p.write_text("\n[[".join(keep))
    with pytest.raises(StudyError, match="pose.*both the tilt and the pan axis"):
        calibrate_from_images(load_study(p))


def test_ring_images_without_rings_are_listed_and_refused_when_none_is_left(session, tmp_path):
    """A ring image in which the camera's ring is not found is listed as not used; when no
    image of a camera is left, the calibration refuses, naming ``zero``."""
    import cv2

    from headdesign.checks import load_study

    manifest, _ = session
    grey = np.full((480, 640, 3), 128, np.uint8)
    cv2.imwrite(str(manifest.parent / "grey.png"), grey)
    text = manifest.read_text()
    one = text.replace('image = "zero/left_01.png"', 'image = "grey.png"')
    p = manifest.parent / "one_grey.toml"
    p.write_text(one)
    res = calibrate_from_images(load_study(p)).calibration
    assert res["zero_images"]["ring_not_found"][:1] == ["grey.png"]
    import re

    none = re.sub(r'image = "zero/left_\d\d.png"', 'image = "grey.png"', text)
    p.write_text(none)
    with pytest.raises(StudyError) as e:
        calibrate_from_images(load_study(p))
    assert e.value.field == "zero"


def test_the_paper_negated_parameters_are_the_inverse_only_to_first_order():
    """Closed form, by scipy's rotations: Rz·Ry·Rx of the adjustment undoes the estimate; the
    negated angles do not, by about the product of two rotations (3 deg x 3 deg = 0.157 deg)."""
    from scipy.spatial.transform import Rotation

    e = CameraError(tuple(np.radians([3.0, 3.0, 0.0])))
    a = adjustment(e)
    R_e = err_rotation(e.rotation_rad)
    assert math.degrees(Rotation.from_matrix(err_rotation(a.rotation_rad) @ R_e).magnitude()) < 0.01
    neg = err_rotation(-np.asarray(e.rotation_rad)) @ R_e
    assert math.degrees(Rotation.from_matrix(neg).magnitude()) == pytest.approx(math.degrees(math.radians(3) ** 2), rel=0.02)


def test_solve_zeros_from_many_commands_matches_the_closed_form():
    """Known zeros: the rings (straight ahead of each camera frame at q = 0, 0.25 m out: placed
    here from Pinocchio's frames) seen at several commands where the joints stand at command +
    zero, by ``cv2.projectPoints`` (no images, not the rig's projection): the zeros come back to
    1e-9 rad, whatever the number of observations."""
    from headdesign.design import load_design
    from headdesign.dynamics import build_head_model
    from headdesign.gaze.rig import Rig

    head = build_head_model(load_design(STUDIES / "designs" / "bbcpd.toml"))
    zeros = {"tilt": 0.1, "left_pan": -0.2, "right_pan": 0.15}
    z = np.array(list(zeros.values()))
    model = Rig(head)
    centres = {}
    for s in ("left", "right"):
        R, p = pin_camera_pose(head, s, np.zeros(3))
        centres[s] = p + R[:, 2] * (0.25 - p[0]) / R[0, 2]
        assert np.allclose(C.ring_centres(model, 0.25)[s], centres[s], atol=1e-12)
    obs = []
    for cmd in (np.array([-0.1, 0.2, -0.15]), np.array([-0.05, 0.25, -0.1])):
        for s in ("left", "right"):
            obs.append((s, cmd, cv_project(head, s, cmd + z, centres[s][None])[0]))
    for o in (obs[:2], obs):
        est = C.solve_zeros(model, o, 0.25)
        assert all(abs(est[j] - zeros[j]) < 1e-9 for j in zeros)


def test_a_manifest_in_a_studies_folder_is_run_and_reported(session, tmp_path):
    """``headdesign run``'s path: the registry loads a manifest like any study, and the report
    gets its section and figure."""
    from headdesign.checks import load_study, run_study
    from headdesign.gaze.report_section import image_calibration_section

    manifest, err = session
    res = run_study(load_study(manifest))
    _check_recovered(res.calibration, err)
    piece = image_calibration_section(res)
    assert "Calibration from images" in piece.markdown and "manifest_images.png" in piece.figures
    assert f"{res.calibration['left']['rotation_deg'][0]:.3f}" in piece.markdown
