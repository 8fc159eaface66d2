"""Regression tests of the review of the gaze and optimal-gaze code (issue section 3).

Each test reproduces a finding (it failed before the fix) against a truth the package does not
compute: scikit-image's own images, Pinocchio's forward kinematics with ``cv2.projectPoints``,
the injected errors, Python's own TOML parser, jsonschema.
"""

from __future__ import annotations

import json
import math
import tomllib
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from conftest import DESIGNS, STUDIES
from headdesign.gaze.budget import _Exact as ExactDrive  # joints that reach their command plus the zeros

GAINS = STUDIES / "gains" / "bbcpd_tuning.json"


@pytest.fixture(scope="module")
def bbcpd_head():
    from headdesign.design import load_design
    from headdesign.dynamics import build_head_model

    return build_head_model(load_design(DESIGNS / "bbcpd.toml"))


def _small_study(path: Path, extra: str = "") -> Path:
    """A gaze study of the BBCPD with small errors, one trial, few scenes, one image."""
    path.write_text(f'''schema_version = 1
kind = "gaze"
design = "{(DESIGNS / "bbcpd.toml").as_posix()}"
gains = "{GAINS.as_posix()}"
[errors]
left_camera_rotation_deg = [1.2, -0.8, 0.9]
left_camera_offset_mm = [4.0, -3.0, 5.0]
right_camera_rotation_deg = [-0.7, 1.1, -1.3]
right_camera_offset_mm = [-5.0, 2.0, 3.0]
servo_zero_deg = {{ tilt = 6.0, left_pan = 9.0, right_pan = -8.0 }}
seed = 3
[camera]
noise_std = 1.0
[matching]
images = ["motorcycle_left"]
viewpoints_deg = [0, 10]
[gaze]
trials = 1
scenes = 2
''' + extra)
    return path


# --------------------------------------------------------------------------------------------
# 1. one list of image names
def test_every_image_name_the_study_accepts_loads_for_matching_and_scenes():
    """``motorcycle_left`` passed the study's validation and crashed in the matching table after
    calibration: three lists of names. Now every accepted name loads in both, and is the image
    scikit-image ships."""
    import skimage.data

    from headdesign.gaze import interest as I
    from headdesign.gaze import scene as S

    left, right, _ = skimage.data.stereo_motorcycle()
    truth = {"motorcycle_left": left, "motorcycle_right": right}
    for name in S.NATURAL_IMAGES:
        img = S.natural_image(name)
        want = truth.get(name)
        if want is None:
            want = getattr(skimage.data, name)()[..., :3]
        np.testing.assert_array_equal(img, want)
        (pair,) = I.homography_pairs(images=[name], viewpoints_deg=[0.0])  # the matching table's loader
        np.testing.assert_array_equal(pair.left, pair.right)  # at 0 deg the homography is the identity
    assert set(I.DEFAULT_IMAGES) <= set(S.NATURAL_IMAGES) and set(S.SCENE_IMAGES) <= set(S.NATURAL_IMAGES)
    with pytest.raises(ValueError, match="not one of"):
        S.natural_image("camera_man")


def test_the_study_accepts_exactly_the_loadable_names(tmp_path):
    from headdesign.checks import load_study
    from headdesign.errors import StudyError
    from headdesign.gaze.scene import NATURAL_IMAGES

    st = load_study(_small_study(tmp_path / "g.toml"))
    assert st.images == ("motorcycle_left",)
    p = _small_study(tmp_path / "h.toml").read_text().replace('images = ["motorcycle_left"]', 'images = ["hubble_deep_field", "motorcycle_right"]')
    (tmp_path / "h.toml").write_text(p)
    assert load_study(tmp_path / "h.toml").images == ("hubble_deep_field", "motorcycle_right")
    (tmp_path / "i.toml").write_text(p.replace('"motorcycle_right"', '"lena"'))
    with pytest.raises(StudyError) as e:
        load_study(tmp_path / "i.toml")
    assert e.value.field == "matching.images" and all(n in str(e.value) for n in NATURAL_IMAGES)


# --------------------------------------------------------------------------------------------
# 2. the joints' signs from the model
def _flipped_head(head_xml: str, joints=("tilt", "left_pan")):
    """The BBCPD's URDF with the drive direction of ``joints`` reversed (their axes negated)."""
    import xml.etree.ElementTree as ET

    from headdesign.dynamics.model import build_model_from_xml

    root = ET.fromstring(head_xml)
    for j in root.iter("joint"):
        if j.get("name") in joints:
            ax = j.find("axis")
            ax.set("xyz", " ".join(f"{-float(v):.17g}" for v in ax.get("xyz").split()))
            lim = j.find("limit")
            lo, hi = float(lim.get("lower")), float(lim.get("upper"))
            lim.set("lower", f"{-hi:.17g}")
            lim.set("upper", f"{-lo:.17g}")
    return build_model_from_xml(ET.tostring(root, encoding="unicode"))


def _pixels_by_pinocchio(head, joints, point) -> dict:
    """Where each camera sees ``point``: the optical frames placed by Pinocchio at ``joints``
    (tilt, left_pan, right_pan), turned upright when mounted upside down, ``cv2.projectPoints``."""
    import cv2
    import pinocchio as pin

    from headdesign.gaze.camera import Intrinsics

    K = Intrinsics().K
    data = head.model.createData()
    q0 = head.neutral().copy()
    pin.framesForwardKinematics(head.model, data, q0)
    up = {s: data.oMf[head.model.getFrameId(f"{s}_camera_optical")].rotation[2, 1] > 0 for s in ("left", "right")}
    q = head.neutral().copy()
    for j, v in zip(("tilt", "left_pan", "right_pan"), joints):
        q[head.q_index(j)] = v
    pin.framesForwardKinematics(head.model, data, q)
    out = {}
    for s in ("left", "right"):
        M = data.oMf[head.model.getFrameId(f"{s}_camera_optical")]
        R = M.rotation @ (np.diag([-1.0, -1.0, 1.0]) if up[s] else np.eye(3))
        rvec, _ = cv2.Rodrigues(R.T)
        px, _ = cv2.projectPoints(np.asarray(point, float)[None], rvec, -R.T @ M.translation, K, None)
        out[s] = px.reshape(2)
    return out


def test_the_closed_loop_and_eq16_read_the_drive_directions_from_the_model(bbcpd_head):
    """A design whose tilt and left pan turn the other way (their axes reversed): with the
    signs hard-coded the loop corrected the wrong way. The same physical errors give the same
    gaze on both designs, and the gaze, scored by Pinocchio and cv2.projectPoints, ends on both
    principal points."""
    from headdesign.design import load_design
    from headdesign.design.urdf import build_urdf
    from headdesign.gaze import cooperative as G
    from headdesign.gaze.rig import CameraError, Rig, RigErrors
    from headdesign.gaze.study import eye_point, random_scene

    flipped = _flipped_head(build_urdf(load_design(DESIGNS / "bbcpd.toml")))
    assert list(Rig(flipped).joint_signs) == [-1.0, -1.0, 1.0] and list(Rig(bbcpd_head).joint_signs) == [1.0, 1.0, 1.0]
    # the cameras rolled on their modules (the controller believes the design): the one move
    # misses by a few px and the loop corrects; with the signs hard-coded the flipped head's
    # loop went 2.1 -> 3.8 -> 7.5 -> 14.9 px and Eq. 16 missed by 60 px
    errors = RigErrors(CameraError(tuple(np.radians([0.0, 0.0, 2.5]))), CameraError(tuple(np.radians([0.0, 0.0, -2.0]))))
    results = {}
    for name, head in (("design", bbcpd_head), ("flipped", flipped)):
        truth = Rig(head, errors=errors)
        model = Rig(head)
        planes = random_scene(np.random.default_rng(13), eye_point(model), (1.0, 1.5), 3)
        one = G.gaze(truth, model, ExactDrive(truth), planes, method="eq16", closed_loop=False)
        loop = G.gaze(truth, model, ExactDrive(truth), planes, method="exact", closed_loop=True, max_iterations=4, tol_px=0.3)
        q = loop.commands_rad[-1] + ExactDrive(truth).zeros
        px = _pixels_by_pinocchio(head, q, loop.target_world)
        c = model.intrinsics.principal_point
        e_g = sum(float(np.linalg.norm(px[s] - c)) for s in px)
        assert e_g == pytest.approx(loop.E_g_px[-1], abs=1e-6)
        assert loop.E_g_px[0] > 2.0 and loop.iterations > 1, name  # the first move missed: the loop had to correct
        assert e_g < 1.0, (name, loop.E_g_px)
        results[name] = (one.E_g_px[-1], loop.E_g_px)
    assert results["flipped"][0] == pytest.approx(results["design"][0], abs=1e-6)  # Eq. 16 with the model's signs
    np.testing.assert_allclose(results["flipped"][1], results["design"][1], atol=1e-6)


def test_eq13_and_the_zero_solve_on_a_reversed_drive(bbcpd_head):
    """Sec. 4.2 on the reversed design: the zeros and Eq. 13 (its signs from the model) come
    back as injected (Eq. 13 to its small-angle accuracy)."""
    from headdesign.design import load_design
    from headdesign.design.urdf import build_urdf
    from headdesign.gaze import calibrate as C
    from headdesign.gaze.rig import Rig, RigErrors

    flipped = _flipped_head(build_urdf(load_design(DESIGNS / "bbcpd.toml")), joints=("tilt", "left_pan", "right_pan"))
    inj = {"tilt": math.radians(4.0), "left_pan": math.radians(-6.0), "right_pan": math.radians(5.0)}
    rig = Rig(flipped, errors=RigErrors(servo_zero_rad=inj))
    z = C.calibrate_servo_zeros(rig, rig.physical, 0.25)
    for j, v in inj.items():
        assert abs(math.degrees(z.estimated_rad[j] - v)) < 0.02, j
        assert abs(math.degrees(z.eq13_rad[j] - v)) < 0.5, (j, math.degrees(z.eq13_rad[j]), math.degrees(v))


# --------------------------------------------------------------------------------------------
# 3. the scenes at the design's cameras; skipped scenes; the trials; the lut field; the manifest
def test_scenes_stand_ahead_of_the_design_cameras_not_the_bbcpds(low_cog):
    """The low-CoG head's cameras are 71 mm lower than the BBCPD's 0.318 m: its scenes (the gaze
    budget's too) are centred at its own cameras' height, which Pinocchio gives."""
    import pinocchio as pin

    from headdesign.dynamics import build_head_model
    from headdesign.gaze.rig import Rig
    from headdesign.gaze.study import eye_point, random_scene

    head = build_head_model(low_cog)
    data = head.model.createData()
    pin.framesForwardKinematics(head.model, data, head.neutral())
    eye = np.mean([data.oMf[head.model.getFrameId(f"{s}_camera_optical")].translation for s in ("left", "right")], axis=0)
    assert abs(eye[2] - 0.318) > 0.05
    np.testing.assert_allclose(eye_point(Rig(head)), eye, atol=1e-12)
    rng = np.random.default_rng(0)
    for k in range(20):
        (pl,) = random_scene(rng, eye_point(Rig(head)), (0.8, 3.0), k)
        centre = pl.origin + pl.right * pl.width_m / 2 + pl.down * pl.height_m / 2
        d = centre[0] - eye[0]
        assert 0.8 <= d <= 3.0
        assert abs(centre[2] - eye[2]) <= 0.08 * d + 1e-12 and abs(centre[1] - eye[1]) <= 0.1 * d + 1e-12


def test_a_study_whose_every_scene_is_skipped_is_bad_input():
    """Was an IndexError on an empty array. No scene measured is no gaze error measured: not a
    requirement that fails (exit 1) but a study that asks for nothing measurable (exit 2),
    named ``gaze.scenes``, one line."""
    from headdesign.errors import StudyError
    from headdesign.gaze.study import summarise_scenes

    study = SimpleNamespace(path=Path("g.toml"), scenes=7)
    with pytest.raises(StudyError) as e:
        summarise_scenes(study, [])
    assert e.value.field == "gaze.scenes" and "7" in str(e.value) and "\n" not in str(e.value)
    d = summarise_scenes(study, [(1.0, 0.5, 2), (3.0, 0.25, 1)])
    assert d["scenes"] == 2 and d["skipped"] == 5 and d["closed_loop"]["max_E_g_px"] == 0.5


@pytest.mark.slow
def test_the_gaze_study_end_to_end(tmp_path, monkeypatch, capsys):
    """One run of a one-trial study with the stereo pair's left image as the matching image
    (which crashed after calibration): its JSON matches its schema (jsonschema, independently
    of the writer's check), its trials are the file's and the report's gaze section says so, the
    file route is not run in production; then the same study with every scene's gaze failing
    exits 2 through the command line, one line naming gaze.scenes, nothing written."""
    import jsonschema

    from headdesign.checks import load_study
    from headdesign.cli import main
    from headdesign.gaze import cooperative as G
    from headdesign.gaze import images as GI
    from headdesign.gaze.study import run_gaze_study
    from headdesign.gaze.report_section import gaze_section
    from headdesign.servo.firmware import load_schema

    study = _small_study(tmp_path / "g.toml")

    def no_files(*a, **k):
        raise AssertionError("the gaze study wrote and re-read image files")

    monkeypatch.setattr(GI, "write_calibration_images", no_files)
    res = run_gaze_study(load_study(study))
    d = json.loads(json.dumps(res.to_dict()))
    jsonschema.validate(d, load_schema("gaze"))
    assert d["gaze"]["trials"] == 1 and all(len(d["gaze"][k]["E_g_px"]) == 1 for k in ("eq16", "exact", "closed_loop"))
    assert d["matching"]["rows"][0]["image"] == "motorcycle_left"
    assert "from_images" not in d["calibration"]
    for j, v in d["calibration"]["servo_zero_deg"].items():  # the injected zeros, whatever the offsets left
        assert abs(v["estimated"] - v["injected"]) < 0.05, j
    piece = gaze_section(res)
    assert "E_g (Eq. 19), 1 trials" in piece.markdown and "here 1, `gaze.trials`" in piece.markdown

    calls = {"n": 0}
    real = G.gaze

    def fail_in_scenes(*a, **k):
        calls["n"] += 1
        if calls["n"] > 4:  # one trial: Eq. 16, exact, closed loop, uncalibrated; then the scenes
            raise ValueError("no interest point whose template fits and matches")
        return real(*a, **k)

    monkeypatch.setattr(G, "gaze", fail_in_scenes)
    capsys.readouterr()
    rc = main(["gaze", str(study), "--json", str(tmp_path / "h.json"), "--no-figures", "--quiet"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "gaze.scenes" in err and len(err.splitlines()) == 1, err
    assert not (tmp_path / "h.json").exists()


def test_a_named_shifts_failure_names_the_shift_not_the_table(tmp_path, monkeypatch):
    """Only the BVP call of a named shift was attributed to it: its transcription and its
    replay failing were reported as ``lut``."""
    from headdesign.checks import load_study
    from headdesign.errors import StudyError
    from headdesign.optimal_gaze import lut as LUT
    from headdesign.optimal_gaze import transcription as TR
    from headdesign.optimal_gaze.study import run_optimal_gaze_study

    p = tmp_path / "og.toml"
    p.write_text('schema_version = 1\nkind = "optimal_gaze"\n[shifts.far]\nC = [1.0, 2.0, 1.0]\nD = [5.7, -0.5, 2.3]\n'
                 '[lut]\nC = [1.0, 2.0, 1.0]\nlower = [5.0, -1.0, 2.0]\nupper = [7.0, 1.0, 4.0]\nedge = 2.0\n')
    study = load_study(p)

    def fail(*a, **kw):
        raise ValueError("injected: did not converge")

    for module, name in ((TR, "transcribe"), (LUT, "linear_replay_error_rad")):
        with monkeypatch.context() as m:
            m.setattr(module, name, fail)
            with pytest.raises(StudyError) as e:
                run_optimal_gaze_study(study, workers=1)
        assert e.value.field == "shifts.far" and "injected" in e.value.reason, name


def _quoted_study(tmp_path: Path):
    from headdesign.gaze.camera import Intrinsics

    design = tmp_path / 'de"si\\gn.toml'
    design.write_bytes((DESIGNS / "bbcpd.toml").read_bytes())
    errors = {f"{s}_camera_{k}": [0.0, 0.0, 0.0] for s in ("left", "right") for k in ("rotation_deg", "offset_mm")}
    errors["servo_zero_deg"] = {"tilt": 0.0, "left_pan": 0.0, "right_pan": 0.0}
    return SimpleNamespace(path=tmp_path / 'my "rig" \\ v2.toml', design=design, errors=errors, intrinsics=Intrinsics())


def test_the_manifest_parses_whatever_the_title_and_paths_hold(tmp_path):
    """The manifest was pasted together by f-strings: a study or design path with a quote or a
    backslash wrote a file no TOML parser reads. Now tomlkit writes it; Python's own parser and
    the manifest loader read back the title and the design path."""
    import cv2

    from headdesign.checks import load_study
    from headdesign.gaze.calibrate import Board
    from headdesign.gaze.images import _manifest_text

    st = _quoted_study(tmp_path)
    folder = tmp_path / "session"
    (folder / "img").mkdir(parents=True)
    cv2.imwrite(str(folder / "img" / "a.png"), np.zeros((480, 640, 3), np.uint8))
    pose = [("left", "img/a.png", (0.0, 0.0, 0.0)), ("right", "img/a.png", (0.0, 0.0, 0.0)),
            ("left", "img/a.png", (math.radians(4.0), math.radians(5.0), 0.0))]
    zero = [(s, "img/a.png", (math.radians(10.0), 0.0, math.radians(-10.0))) for s in ("left", "right")]
    text = _manifest_text(folder / "manifest.toml", st.design, st.intrinsics, Board(), True, pose, zero,
                          title=f"rendered from {st.path.name}", comments=[f"from {st.path.name}", 'a "quoted" \\ line'])
    (folder / "manifest.toml").write_text(text, encoding="utf-8")
    doc = tomllib.loads(text)
    assert doc["title"] == 'rendered from my "rig" \\ v2.toml'
    assert (folder / doc["design"]).resolve() == st.design.resolve()
    assert doc["pose"][2]["joints_deg"] == {"tilt": pytest.approx(4.0), "left_pan": pytest.approx(5.0), "right_pan": 0.0}
    man = load_study(folder / "manifest.toml")
    assert man.title == doc["title"] and man.design.resolve() == st.design.resolve() and len(man.pose) == 3


# --------------------------------------------------------------------------------------------
# 4. the servo zeros whatever the offsets left
def _outside_rig():
    """Errors chosen here, not by the package's generator: rotations 2-3 deg, offsets 6-12 mm,
    zeros 7-22 deg."""
    from headdesign.gaze.rig import CameraError, RigErrors

    return RigErrors(CameraError(tuple(np.radians([2.4, -2.8, 2.1])), (0.0087, -0.0061, 0.0112)),
                     CameraError(tuple(np.radians([-2.2, 2.6, -2.9])), (-0.0118, 0.0094, -0.0066)),
                     {"tilt": math.radians(-7.3), "left_pan": math.radians(21.6), "right_pan": math.radians(-15.2)})


@pytest.mark.slow
def test_servo_zeros_within_005_deg_whatever_the_offsets_left(bbcpd_head):
    """The rig above, calibrated through the servo simulation (its static error in every view):
    the zeros were 0.056 deg (tilt) and 0.075 deg (right pan) off, the solve taking the design's
    optical centres where the adjustment had left 0.2-0.4 mm (0.023 deg per 0.1 mm at 0.25 m).
    With the rings at the initial position in the solve they are within 0.05 deg — and stay
    there when a further millimetre of offset is left on each camera."""
    from headdesign.gaze import calibrate as C
    from headdesign.gaze.rig import Rig
    from headdesign.gaze.servo_drive import ServoDrive

    err = _outside_rig()
    truth = Rig(bbcpd_head, errors=err)
    kw = {"noise_std": 1.0, "rng": np.random.default_rng(5)}
    cal, rig_a = C.calibrate_camera_poses(truth, C.from_initial_position(ServoDrive(truth, GAINS)), render_kw=kw)
    left = max(np.linalg.norm(rig_a.errors.camera(s).o[:2]) for s in ("left", "right"))
    assert left > 1e-4  # the adjustment left more than 0.1 mm across an axis: the case of the finding
    worse = {s: replace(rig_a.errors.camera(s), offset_m=tuple(rig_a.errors.camera(s).o + d))
             for s, d in (("left", [1e-3, -0.8e-3, 0.0]), ("right", [-0.9e-3, 1e-3, 0.0]))}
    for rig in (rig_a, rig_a.with_errors(replace(rig_a.errors, **worse))):
        drive = ServoDrive(rig, GAINS)
        z = C.calibrate_servo_zeros(rig, C.from_zero(drive), 0.25, render_kw=kw,
                                    initial_q=C.from_initial_position(ServoDrive(rig, GAINS))(np.zeros(3)))
        for j, v in z.estimated_rad.items():
            assert abs(math.degrees(v - err.servo_zero_rad[j])) < 0.05, (j, math.degrees(v - err.servo_zero_rad[j]))
        # the solve found what was left across the axes (to what the camera's residual rotation looks like there)
        for i, s in enumerate(("left", "right")):
            np.testing.assert_allclose(z.centre_offset_m[s], rig.errors.camera(s).o[:2], atol=0.3e-3)


# --------------------------------------------------------------------------------------------
# 5. what ships; the JSON schemas
def test_reference_copies_and_gimbal_checks_do_not_ship():
    import headdesign

    from headdesign.gaze import interest as I
    from headdesign.optimal_gaze import gimbal as GB

    for mod, names in ((I, ("ft_saliency_numpy", "match_in_band_numpy", "_grey_numpy")),
                       (GB, ("pinocchio_difference", "gimbal_urdf", "tb_quaternion_expanded"))):
        assert not any(hasattr(mod, n) for n in names), mod.__name__
    for f in Path(headdesign.__file__).parent.rglob("*.py"):
        assert "_numpy(" not in f.read_text(encoding="utf-8"), f


def test_output_schemas_are_valid_and_refuse_a_broken_document(tmp_path):
    import jsonschema

    from headdesign.cli.gaze_commands import validate_output
    from headdesign.errors import OutputError
    from headdesign.servo.firmware import load_schema

    for name in ("gaze", "calibration_images", "optimal_gaze"):
        s = load_schema(name)
        jsonschema.Draft202012Validator.check_schema(s)
    doc = {"schema_version": 1, "kind": "calibration_images", "title": "t", "design": "bbcpd", "units": "deg",
           "calibration": {}}
    with pytest.raises(OutputError) as e:
        validate_output(doc, tmp_path / "x.json", "calibration_images")
    assert "calibration" in e.value.field
    validate_output(doc, None, "calibration_images")  # nothing written, nothing checked


@pytest.mark.slow
def test_optimal_gaze_json_matches_its_schema(tmp_path):
    import jsonschema

    from headdesign.cli import main
    from headdesign.servo.firmware import load_schema

    p = tmp_path / "og.toml"
    p.write_text('schema_version = 1\nkind = "optimal_gaze"\n[shifts.example_2]\nC = [1.0, 2.0, 1.0]\nD = [5.7, -0.5, 2.3]\n'
                 '[lut]\nC = [1.0, 2.0, 1.0]\nlower = [5.0, -1.0, 2.0]\nupper = [7.0, 1.0, 4.0]\nedge = 2.0\nerror_map = 1\n')
    out = tmp_path / "og.json"
    assert main(["optimal-gaze", str(p), "--json", str(out), "--no-figures", "--quiet", "--workers", "1"]) == 0
    d = json.loads(out.read_text())
    jsonschema.validate(d, load_schema("optimal_gaze"))
    assert "pinocchio_max_difference" not in d["gimbals"]


def test_a_stereo_match_pulled_aside_is_no_correction(bbcpd_head, monkeypatch):
    """The bench's failure, injected: after the first move the right image's match of the point
    (Algorithm 1's band search, and its match back) is pulled 2.5 px aside both ways alike, as
    the other camera's view of a slanted patch can pull it, so the match back agrees. The right
    camera's own track of its first template does not move: the re-detection is not trusted,
    no correction chases it, and the gaze stays where the first move put it (well under a pixel
    on a calibrated rig). The same loop without the injection converges there too."""
    from headdesign.gaze import cooperative as G
    from headdesign.gaze.rig import Rig
    from headdesign.gaze.study import eye_point, random_scene

    truth, model = Rig(bbcpd_head), Rig(bbcpd_head)
    planes = random_scene(np.random.default_rng(21), eye_point(model), (1.0, 1.5), 3)
    clean = G.gaze(truth, model, ExactDrive(truth), planes, method="exact", closed_loop=True, max_iterations=3, tol_px=0.05)
    assert clean.E_g_px[-1] < 0.5 and clean.measured_E_g_px  # re-detections trusted

    real, first = G.I.match_in_band, G.interest_point
    state = {"on": False, "calls": 0}

    def interest_point(*a, **k):
        out = first(*a, **k)
        state["on"] = True  # the first detection is honest; every re-detection after it is pulled
        return out

    def pulled(a, b, p, w_t, **k):
        x, y, score = real(a, b, p, w_t, **k)
        if not state["on"] or "band" in k:  # the trackers' searches (band=None) are not the stereo match
            return x, y, score
        state["calls"] += 1
        return (x + 2.5, y, score) if state["calls"] % 2 else (x - 2.5, y, score)  # left->right, then back

    monkeypatch.setattr(G, "interest_point", interest_point)
    monkeypatch.setattr(G.I, "match_in_band", pulled)
    res = G.gaze(truth, model, ExactDrive(truth), planes, method="exact", closed_loop=True, max_iterations=3, tol_px=0.05)
    assert state["calls"] >= 2  # the pulled match was made, and matched back
    assert res.iterations == 1 and not res.measured_E_g_px  # not trusted: no correction
    assert res.E_g_px[-1] == pytest.approx(clean.E_g_px[0], abs=1e-9) and res.E_g_px[-1] < 0.5
