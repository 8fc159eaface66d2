"""URDF designs (``[model]``): any URDF head with a map from its names to the roles.

1. Round trip: the BBCPD's generated URDF written as a ROS package (``bbcpd_description``, its
   joints and optical frames renamed as a CAD exporter names them, the CAD version's meshes as
   ``package://bbcpd_description/meshes/...``) and read back through a design file that maps them:
   the model, Fig. 12's torques, the tuned gains, the envelope's worst values, the gaze
   calibration, the firmware file and the clearance on the meshes equal the TOML route's.
2. Heads nobody here wrote (example-robot-data's Romeo and TIAGo Pro necks, pan-tilt units) on the
   HT-S-4315: the load against a hand computation from yourdfpy's kinematics, ``tune`` and
   ``envelope`` through the command line, clearance on their own collision meshes.
3. What the validator refuses (the one-line cases of the command line: tests/test_bad_input.py).
"""

from __future__ import annotations

import json
import math
import re
import tomllib
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from headdesign.cli import main
from headdesign.design import UrdfDesign, build_urdf, load_design
from headdesign.design.urdf import mesh_files
from headdesign.errors import DesignError, StudyError

from conftest import DESIGNS, STUDIES

RENAMED = {"tilt": "neck_pitch", "left_pan": "eye_l_yaw", "right_pan": "eye_r_yaw",
           "left_camera_optical": "cam_l_optical", "right_camera_optical": "cam_r_optical"}
"""Our names -> the package's (a CAD exporter's)."""
SERVO = (STUDIES / "servos" / "ht_s_4315.toml").as_posix()


def write_package(design_toml: Path, ws: Path) -> Path:
    """The design's generated URDF as ``ws/bbcpd_description/urdf/head.urdf``, its joints and
    optical frames renamed, its meshes in ``bbcpd_description/meshes/`` named by ``package://``."""
    d = load_design(design_toml)
    xml = build_urdf(d)
    for ours, theirs in RENAMED.items():
        xml = xml.replace(f'"{ours}"', f'"{theirs}"').replace(f'"{ours}_joint"', f'"{theirs}_joint"')
    xml = xml.replace(f'filename="meshes/{d.name}/', 'filename="package://bbcpd_description/meshes/')
    pkg = ws / "bbcpd_description"
    (pkg / "urdf").mkdir(parents=True)
    (pkg / "urdf" / "head.urdf").write_text(xml, encoding="utf-8")
    for name, data in mesh_files(d).items():
        (pkg / "meshes").mkdir(exist_ok=True)
        (pkg / "meshes" / Path(name).name).write_bytes(data)
    return pkg / "urdf" / "head.urdf"


def design_text(urdf: str, name="bbcpd", joints=None, cameras=True, servos=True, extra="") -> str:
    joints = joints or {"tilt": "neck_pitch", "left_pan": "eye_l_yaw", "right_pan": "eye_r_yaw"}
    lines = ["schema_version = 1", f'name = "{name}"', "[model]", f'urdf = "{urdf}"',
             "joints = { " + ", ".join(f'{k} = "{v}"' for k, v in joints.items()) + " }"]
    if cameras:
        lines.append('cameras = { left = "cam_l_optical", right = "cam_r_optical" }')
    if servos:
        lines.append("servos = { " + ", ".join(f'{k} = "{SERVO}"' for k in joints) + " }")
    lines.append("drive_direction = { " + ", ".join(f"{k} = -1" for k in ("tilt", "right_pan") if k in joints) + " }")
    return "\n".join(lines) + "\n" + extra


@pytest.fixture(scope="module")
def box(tmp_path_factory):
    """(TOML design, URDF design) of the shipped BBCPD."""
    root = tmp_path_factory.mktemp("box")
    write_package(DESIGNS / "bbcpd.toml", root / "ws")
    (root / "head.toml").write_text(design_text("ws/bbcpd_description/urdf/head.urdf"))
    return load_design(DESIGNS / "bbcpd.toml"), load_design(root / "head.toml")


@pytest.fixture(scope="module")
def cad(tmp_path_factory):
    """(TOML design, URDF design) of the CAD BBCPD: STL meshes by package:// in the package."""
    root = tmp_path_factory.mktemp("cad")
    urdf = write_package(DESIGNS / "bbcpd_cad.toml", root / "ws")
    assert "package://bbcpd_description/meshes/camera.stl" in urdf.read_text()
    (root / "head.toml").write_text(design_text("ws/bbcpd_description/urdf/head.urdf", name="bbcpd_cad"))
    return load_design(DESIGNS / "bbcpd_cad.toml"), load_design(root / "head.toml")


# -- 1. the round trip ---------------------------------------------------------------------------
def test_the_file_as_built(box):
    _, d = box
    assert isinstance(d, UrdfDesign) and d.principle == "urdf" and d.roles == ("tilt", "left_pan", "right_pan")
    assert dict(d.joint_map) == {"tilt": "neck_pitch", "left_pan": "eye_l_yaw", "right_pan": "eye_r_yaw"}
    assert dict(d.drive_directions) == {"tilt": -1, "left_pan": 1, "right_pan": -1}
    assert d.calibration_distance_m == 0.25  # Layout's default
    # package_dirs default: every folder above the URDF (a ROS workspace)
    assert d.package_dirs[0] == d.urdf_file.parent and d.urdf_file.parents[1] in d.package_dirs
    # the limits are the URDF's (written to 12 significant digits)
    assert d.joints["tilt"].upper_rad == pytest.approx(math.radians(100), abs=1e-11)
    assert d.joints["left_pan"].lower_rad == pytest.approx(math.radians(-60), abs=1e-11)
    assert set(d.links) == {"base", "transmission_frame", "left_camera", "right_camera"}


def test_the_model_is_the_toml_routes_under_the_roles(box):
    from headdesign.dynamics import build_head_model

    t, u = (build_head_model(d) for d in box)
    assert u.joint_names == t.joint_names == ("tilt", "left_pan", "right_pan")
    for j in t.joint_names:
        i, k = t.joint_id(j), u.joint_id(j)
        np.testing.assert_array_equal(u.model.inertias[k].toDynamicParameters(), t.model.inertias[i].toDynamicParameters())
        np.testing.assert_array_equal(u.model.jointPlacements[k].homogeneous, t.model.jointPlacements[i].homogeneous)
    dt, du = t.model.createData(), u.model.createData()
    q = np.array([0.3, -0.4, 0.5])
    pin.framesForwardKinematics(t.model, dt, q)
    pin.framesForwardKinematics(u.model, du, q)
    for f in ("left_camera_optical", "right_camera_optical"):  # added by the role map at cam_l_optical, cam_r_optical
        np.testing.assert_allclose(du.oMf[u.model.getFrameId(f)].homogeneous, dt.oMf[t.model.getFrameId(f)].homogeneous, rtol=0, atol=1e-15)


def _fig12_torque_study(design_file: Path):
    from headdesign.dynamics import load_torque_study

    fig = tomllib.loads((STUDIES / "fig12.toml").read_text())
    doc = {"schema_version": 1, "kind": "torque", "title": "Fig. 12 run", "model": {"design": str(design_file)},
           "profile": fig["profile"], "readout": {"joint": "tilt", "angles_deg": fig["readout_deg"]}}
    return load_torque_study(design_file.parent / "fig12_run.toml", doc)


def test_fig12_torques_round_trip(box):
    """The Fig. 12 run (the tilt ramp to 60 deg/s, cruising past 90 deg) on both routes: the same
    torques, peak, RMS, work and load (m, D, J, J_c). Not the same arithmetic: the split of the
    load above and below the axis (m_u, m_d) cuts the catalogue's solids on the TOML route; a URDF
    has no solids, so the URDF route splits it body by body (each whole on the side of its CoM)."""
    from headdesign.dynamics import run_torque_study

    t, u = (run_torque_study(_fig12_torque_study(Path(d.source_file))) for d in box)
    print(f"\nFig. 12 run: tilt at 0/90 deg {t.readouts['tilt']} N·m (TOML) vs {u.readouts['tilt']} (URDF)")
    for a in t.readouts["tilt"]:
        assert u.readouts["tilt"][a] == pytest.approx(t.readouts["tilt"][a], rel=1e-9, abs=0)
    for j in t.joint_names:
        assert u.peak_Nm[j] == pytest.approx(t.peak_Nm[j], rel=1e-9, abs=1e-15)
        assert u.rms_Nm[j] == pytest.approx(t.rms_Nm[j], rel=1e-9, abs=1e-15)
        assert u.energy_J[j] == pytest.approx(t.energy_J[j], rel=1e-9, abs=1e-15)
    lt, lu = t.to_dict()["joints"]["tilt"]["load"], u.to_dict()["joints"]["tilt"]["load"]
    for k in ("mass_kg", "D_m", "com_height_m", "J_kgm2", "Jc_kgm2"):
        assert lu[k] == pytest.approx(lt[k], rel=1e-9), k
    assert lt["split_exact"] and not lu["split_exact"]
    assert lu["m_up_kg"] + lu["m_down_kg"] == pytest.approx(lt["m_up_kg"] + lt["m_down_kg"], rel=1e-12)


@pytest.mark.slow
def test_tuned_gains_round_trip(box, tmp_path):
    """A PID study on the URDF design, its servos the design file's (no [servos]), tuned afresh
    (the process's tuning caches emptied): the gains studies/pid.toml selects for the BBCPD, to
    1e-9 (the same loads: the same numbers into the same optimizer)."""
    import headdesign._shared as shared
    from headdesign.servo import compute_servo_load, load_pid, run_pid_study, shipped_gains
    from headdesign.servo import pid_study
    from headdesign.dynamics import build_head_model

    _, u = box
    pid = (STUDIES / "pid.toml").read_text()
    text = re.sub(r"\[servos\][^\[]*", "", pid).replace('design = "designs/bbcpd.toml"', f'design = "{Path(u.source_file).as_posix()}"')
    text = text.replace('figure = "pid_bbcpd.png"', 'figure = "pid_urdf.png"')
    (tmp_path / "pid_urdf.toml").write_text(text)
    study = load_pid(tmp_path / "pid_urdf.toml")
    assert study.servos["tilt"].resolve() == Path(SERVO).resolve()  # from the design file
    # The loads the tuner sees: the TOML route's, to the bit.
    t_head, u_head = build_head_model(box[0]), build_head_model(u)
    for j in ("tilt", "left_pan", "right_pan"):
        a, b = compute_servo_load(t_head, j), compute_servo_load(u_head, j)
        assert (a.inertia_kgm2, a.gravity_amplitude_Nm, a.gravity_phase_rad) == (b.inertia_kgm2, b.gravity_amplitude_Nm, b.gravity_phase_rad)
    pid_study._TUNING_CACHE.clear()
    shared._MEMO.clear()
    got = run_pid_study(study)
    made = json.loads((STUDIES / "gains" / "bbcpd_tuning.json").read_text()).get("environment")
    if made == pid_study.environment():  # studies/pid.toml's result, as shipped
        want = {j: g for j, (g, _, _) in shipped_gains(STUDIES / "gains" / "bbcpd_tuning.json").items()}
    else:  # other library versions: tune the TOML route here
        pid_study._TUNING_CACHE.clear()
        shared._MEMO.clear()
        want = {j: s.selected.gains for j, s in run_pid_study(load_pid(STUDIES / "pid.toml")).servos.items()}
    for j, s in got.servos.items():
        g, w = s.selected.gains, want[j]
        print(f"{j}: URDF route Kp {g.kp:.10g} Ki {g.ki:.10g} Kd {g.kd:.10g}; pid.toml Kp {w.kp:.10g} Ki {w.ki:.10g} Kd {w.kd:.10g}")
        assert (g.kp, g.ki, g.kd) == pytest.approx((w.kp, w.ki, w.kd), rel=1e-9), j
    assert got.meets_spec and got.principle == "urdf"


ENVELOPE_TAIL = """
[tolerances]
samples = 3
seed = 0
step_samples = 1

[requirements.peak_torque]
margin = 0.8
[requirements.rms_torque]
margin = 0.8
dwell_s = 1.0
[requirements.torque_speed]
margin = 0.1
[requirements.peak_speed]
margin = 1.0
[requirements.holding_power]
max_W = 1.0
[requirements.gaze_shift_energy]
max_J = 2.0
[requirements.total_mass]
max_kg = 6.0
[requirements.settling_time]
max_ms = 250.0
[requirements.steady_state_error]
max_deg = 0.022
[requirements.min_clearance]
min_mm = 1.0
samples = 2
"""


def _envelope(tmp_path: Path, design_file: str, name: str, tail: str = ENVELOPE_TAIL) -> Path:
    """studies/envelope.toml's servos, motions and shipped gains on ``design_file``, ``tail``'s
    tolerances and requirements."""
    src = (STUDIES / "envelope.toml").read_text()
    head = src[:src.index("[tolerances]")]
    head = head.replace('"servos/', f'"{STUDIES.as_posix()}/servos/').replace('"gains/', f'"{STUDIES.as_posix()}/gains/')
    head = head.replace('file = "designs/bbcpd.toml"', f'file = "{design_file}"')
    p = tmp_path / f"envelope_{name}.toml"
    p.write_text(head + tail)
    return p


def test_envelope_worst_values_round_trip(box, tmp_path):
    """The envelope's requirements on both routes, the Monte Carlo samples with no tolerance
    (every sample the nominal): the same worst values to 1e-9. With tolerances the arithmetic is
    not the same: the TOML route varies the 14 placed parts of the catalogue, the URDF route its 4
    links (what a URDF has), so the draws are of different things."""
    from headdesign.checks import load_envelope, run_envelope

    res = {}
    for route, d in zip(("toml", "urdf"), box):
        res[route] = run_envelope(load_envelope(_envelope(tmp_path, Path(d.source_file).as_posix(), route)), workers=1, progress=False)
    t = {(r.requirement, r.joint): r for r in res["toml"].results}
    u = {(r.requirement, r.joint): r for r in res["urdf"].results}
    assert set(t) == set(u) and len(t) >= 18
    for key, r in t.items():
        print(f"{key}: {r.worst!r} (TOML) {u[key].worst!r} (URDF)")
        assert u[key].status == r.status == "pass", key
        # The steady-state error is a residual of the firmware loop (quantised encoder, stick-slip):
        # the sample loads, equal to 1e-16 (the regressor's sum over 14 parts or 4 links), move it
        # by about 1e-12 rad of its 2e-4.
        atol = 1e-10 if key[0] == "steady_state_error" else 1e-15
        assert u[key].worst == pytest.approx(r.worst, rel=1e-9, abs=atol), key
        assert u[key].nominal == pytest.approx(r.nominal, rel=1e-9, abs=atol), key


def test_envelope_tolerances_by_link(box, tmp_path):
    """A URDF design's parts are its links: tolerances keyed by a link's name vary that link (its
    mass within the bound), an unknown name is refused naming the field."""
    from headdesign.checks import load_envelope, run_envelope
    from headdesign.dynamics import build_inertial_basis

    tail = ENVELOPE_TAIL.replace("step_samples = 1", "step_samples = 1\nmass_rel = { left_camera = 0.1 }").replace("samples = 3", "samples = 40")
    study = load_envelope(_envelope(tmp_path, Path(box[1].source_file).as_posix(), "tol", tail))
    basis = build_inertial_basis(box[1])
    from headdesign.checks.tolerances import sample_tolerances

    mc = sample_tolerances(basis, study.tolerances, 40, np.random.default_rng(0))
    k = basis.part_index("left_camera")
    assert np.all(np.abs(mc.mass_scale[:, k] - 1) <= 0.1) and np.ptp(mc.mass_scale[:, k]) > 0.1
    assert np.all(np.delete(mc.mass_scale, k, axis=1) == 1.0)
    res = run_envelope(study, workers=1, progress=False)
    total = next(r for r in res.results if r.requirement == "total_mass")
    assert total.worst <= 4.7873 + 0.1 * 1.109 + 1e-12 and total.worst > 4.7873
    bad = _envelope(tmp_path, Path(box[1].source_file).as_posix(), "bad", tail.replace("left_camera = 0.1", "left_eye = 0.1"))
    with pytest.raises(StudyError, match="tolerances.mass_rel.left_eye"):
        load_envelope(bad)


@pytest.mark.slow
def test_gaze_calibration_round_trip(box, tmp_path):
    """The gaze study (the paper's injected errors, one trial, two scenes) on both routes: the
    cameras sit at the frames the role map adds, so the calibration (camera poses, servo zeros,
    E_t, E_l/E_r) and the gazes are the TOML route's to 1e-9 (here: to the bit)."""
    from headdesign.checks import load_study, run_study

    src = (STUDIES / "gaze.toml").read_text()
    out = {}
    for route, d in zip(("toml", "urdf"), box):
        text = src.replace('design = "designs/bbcpd.toml"', f'design = "{Path(d.source_file).as_posix()}"')
        text = text.replace('gains = "gains/bbcpd_tuning.json"', f'gains = "{(STUDIES / "gains" / "bbcpd_tuning.json").as_posix()}"')
        text = re.sub(r"^trials = 6", "trials = 1", text, flags=re.M)
        text = re.sub(r"^scenes = 30", "scenes = 2", text, flags=re.M)
        text += '\n[matching]\nviewpoints_deg = [0, 10]\nimages = ["astronaut"]\n'
        p = tmp_path / f"gaze_{route}.toml"
        p.write_text(text)
        out[route] = run_study(load_study(p)).to_dict()

    def numbers(x, path=""):
        if isinstance(x, dict):
            for k, v in x.items():
                yield from numbers(v, f"{path}.{k}")
        elif isinstance(x, list):
            for i, v in enumerate(x):
                yield from numbers(v, f"{path}[{i}]")
        elif isinstance(x, (int, float)) and not isinstance(x, bool):
            yield path, float(x)

    for part in ("calibration", "gaze", "scenes"):
        t, u = dict(numbers(out["toml"][part])), dict(numbers(out["urdf"][part]))
        assert t.keys() == u.keys() and len(t) > 10
        worst = max(abs(t[k] - u[k]) for k in t)
        print(f"gaze study, {part}: {len(t)} numbers, largest difference {worst:.3g}")
        for k in t:
            assert u[k] == pytest.approx(t[k], rel=1e-9, abs=1e-12), f"{part}{k}"


def test_firmware_round_trip(box, tmp_path):
    """``headdesign export`` of the shipped gains on both routes: the same registers; the drive
    directions come from the design file (the BBCPD's tilt and right pan turn their servos
    backwards). The angle limits differ by the URDF's 12 significant digits (4e-12 rad)."""
    docs = {}
    for route, d in zip(("toml", "urdf"), box):
        out = tmp_path / f"fw_{route}.json"
        assert main(["export", str(STUDIES / "gains" / "bbcpd_tuning.json"), "--design", d.source_file, "-o", str(out), "--quiet"]) == 0
        docs[route] = json.loads(out.read_text())
    for a, b in zip(docs["toml"]["servos"], docs["urdf"]["servos"]):
        assert a["joint"] == b["joint"] and a["registers"] == b["registers"] and a["drive_direction"] == b["drive_direction"]
        assert b["angle_limits_rad"] == pytest.approx(a["angle_limits_rad"], rel=0, abs=1e-11)
    assert {s["joint"]: s["drive_direction"] for s in docs["urdf"]["servos"]} == {"left_pan": 1, "tilt": -1, "right_pan": -1}


def test_cad_package_clearance_on_its_meshes(cad):
    """The CAD BBCPD as a package with STL meshes named by package://: the collision stage builds
    its geometry from the package's meshes; the same pairs and distances as the TOML route's (its
    own generated meshes), to 1e-9 m, and the same torques."""
    from headdesign.collision import collision_model_for_design
    from headdesign.dynamics import compute_torques, build_head_model

    t, u = (collision_model_for_design(d) for d in cad)
    assert u.joint_names == t.joint_names and u.pairs == t.pairs and len(t.pairs) > 20
    meshes = [o.meshPath for o in u.geom_model.geometryObjects if o.meshPath.endswith(".stl")]
    assert meshes and all("bbcpd_description/meshes" in m for m in meshes)
    rng = np.random.default_rng(0)
    for q in [np.zeros(3)] + [rng.uniform([-1.5, -1, -1], [1.5, 1, 1]) for _ in range(5)]:
        np.testing.assert_allclose(u.distances(q), t.distances(q), rtol=0, atol=1e-9)
    ht, hu = (build_head_model(d) for d in cad)
    q, v, a = (rng.normal(size=(20, 3)) for _ in range(3))
    np.testing.assert_allclose(compute_torques(hu, q, v, a), compute_torques(ht, q, v, a), rtol=1e-12, atol=1e-15)


def test_values_edit_the_urdf_in_memory(box):
    """``links.<link>.mass_kg`` scales the link's whole inertia (the shape kept, as the envelope's
    mass tolerance does), ``links.<link>.com_m[i]`` moves its CoM (inertia about it kept),
    ``joints.<role>.origin_m[i]`` moves a joint: each against the inertial basis's closed forms
    and Pinocchio's model of the edited text. The file itself is never written."""
    from headdesign.dynamics import build_head_model, build_inertial_basis

    _, d = box
    text = d.urdf_file.read_text()
    basis = build_inertial_basis(d)
    k = basis.part_index("left_camera")
    assert d.get("links.left_camera.mass_kg") == pytest.approx(1.109)
    e = d.with_values({"links.left_camera.mass_kg": 1.3, "links.left_camera.com_m[0]": 0.01, "joints.left_pan.origin_m[1]": 0.07})
    assert d.urdf_file.read_text() == text and e.values and not d.values
    assert e.get("links.left_camera.mass_kg") == 1.3 and e.get("joints.left_pan.origin_m[1]") == 0.07
    scale = np.ones((1, len(basis.names)))
    scale[0, k] = 1.3 / 1.109
    co = np.zeros((1, len(basis.names), 3))
    co[0, k, 0] = 0.01 - d.get("links.left_camera.com_m[0]")
    want = basis.dynamic_parameters(scale, co)[0]
    head = build_head_model(e)
    got = np.concatenate([head.model.inertias[i].toDynamicParameters() for i in range(1, head.model.njoints)])
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-15)
    assert head.model.jointPlacements[head.joint_id("left_pan")].translation[1] == 0.07
    assert e.geometry_urdf() != d.geometry_urdf() == d.urdf_file
    with pytest.raises(DesignError, match="links.left_eye.mass_kg"):
        d.get("links.left_eye.mass_kg")
    with pytest.raises(DesignError, match="must be > 0"):
        d.with_values({"links.left_camera.mass_kg": -1.0})


def test_sweep_on_a_urdf_design(box, tmp_path):
    """A sweep of a URDF design's link mass and CoM (inertial axes) and a joint origin (kinematic):
    each point's tilt peak torque equals a plain ``pin.rnea`` loop on that point's edited URDF,
    plus the servo's own terms; its load mass and D those of Pinocchio's subtree."""
    from headdesign.checks import load_sweep, run_sweep
    from headdesign.dynamics import build_head_model, compute_load_properties

    _, d = box
    p = tmp_path / "sweep_urdf.toml"
    p.write_text(f"""schema_version = 1
kind = "sweep"
title = "BBCPD as a URDF"
design = "{Path(d.source_file).as_posix()}"
[servos]
ht_s_4315 = "{SERVO}"
[motions.fig12]
kind = "ramp_cruise"
joint = "tilt"
speed_deg_s = 60.0
accel_time_s = 0.5
end_deg = 90.0
[[axes]]
path = "joints.left_pan.origin_m[1]"
values = [0.05, 0.064]
[[axes]]
path = "links.left_camera.mass_kg"
values = [0.8, 1.5]
[[axes]]
path = "links.transmission_frame.com_m[2]"
values = [-0.07, -0.05]
[requirements.peak_torque]
margin = 0.8
""")
    st = load_sweep(p)
    assert [a.inertial for a in st.axes] == [False, True, True]
    res = run_sweep(st, workers=1, progress=False)
    c = res.columns
    servo = st.servos["ht_s_4315"].parameters
    assert res.variants == 2 and len(c["status"]) == 8 and all(s == "ok" for s in c["status"])
    for k in range(8):
        e = d.with_values({a.path: float(c[a.path][k]) for a in st.axes})
        head = build_head_model(e)
        tr = st.motions["fig12"][0].build(head.joint_names)
        t = tr.peak_times(1e-3)
        q, v, a = tr.q(t), tr.v(t), tr.a(t)
        i = tr.column("tilt")
        tau = np.array([pin.rnea(head.model, head.data, q[n], v[n], a[n])[head.v_index("tilt")] for n in range(len(t))])
        tau += servo.armature_kgm2 * a[:, i] + servo.viscous_friction_Nms_rad * v[:, i] + servo.coulomb_friction_Nm * np.sign(v[:, i])
        assert c["peak_torque_Nm.tilt"][k] == pytest.approx(float(np.max(np.abs(tau))), rel=1e-6), k
        load = compute_load_properties(head, "tilt")
        assert c["load_mass_kg.tilt"][k] == pytest.approx(load.mass_kg, rel=1e-6)
        assert c["com_distance_m.tilt"][k] == pytest.approx(load.D_m, rel=1e-5, abs=1e-9)


def test_a_pan_tilt_unit_of_our_head(box, tmp_path):
    """A pan-tilt unit maps tilt and left_pan (the one pan's role): the other pan is locked at 0.
    It tunes and checks like any head; it has no gaze."""
    from headdesign.dynamics import build_head_model
    from headdesign.gaze import load_gaze_study

    _, d = box
    p = tmp_path / "pt.toml"
    p.write_text(design_text(d.urdf_file.as_posix(), name="pt", joints={"tilt": "neck_pitch", "left_pan": "eye_l_yaw"}, cameras=False))
    pt = load_design(p)
    assert pt.roles == ("tilt", "left_pan")
    head = build_head_model(pt)
    assert head.joint_names == ("tilt", "left_pan") and head.model.nq == 2
    g = p.with_name("g.toml")
    g.write_text((STUDIES / "gaze.toml").read_text().replace('design = "designs/bbcpd.toml"', f'design = "{p.as_posix()}"')
                 .replace('gains = "gains/', f'gains = "{STUDIES.as_posix()}/gains/'))
    with pytest.raises(StudyError, match="design: .*no right_pan"):
        load_gaze_study(g, tomllib.loads(g.read_text()))


# -- 2. heads nobody here wrote -----------------------------------------------------------------
HEADS = {
    # A neck is a pan-tilt unit: its yaw (the pan) carries its pitch (the tilt); a pan-tilt unit's
    # two joints may come in either order. Romeo's HeadPitch and HeadRoll are locked at 0.
    "romeo": ("romeo_description/urdf/romeo.urdf", {"tilt": "NeckPitch", "left_pan": "NeckYaw"}, "romeo_description/srdf/romeo.srdf",
              (-20.0, 40.0)),
    "tiago_pro": ("tiago_pro_description/robots/tiago_pro.urdf", {"tilt": "head_2_joint", "left_pan": "head_1_joint"}, None, (-60.0, 20.0)),
}


@pytest.fixture(scope="module")
def heads(tmp_path_factory):
    from headdesign.dynamics import example_robot_urdf

    root = tmp_path_factory.mktemp("heads")
    out = {}
    for name, (rel, jm, srdf, tilt) in HEADS.items():
        extra = f'srdf = "{example_robot_urdf(srdf).as_posix()}"\n' if srdf else ""
        text = design_text(example_robot_urdf(rel).as_posix(), name=f"{name}_neck", joints=jm, cameras=False).replace("drive_direction = { tilt = -1 }\n", "")
        (root / f"{name}.toml").write_text(text.replace("[model]\n", "[model]\n" + extra))
        out[name] = root / f"{name}.toml"
    return root, out


def _gravity_by_hand(urdf: Path, joint: str) -> float:
    """A of the gravity torque A·sin(θ + φ) about ``joint``: every link below it (yourdfpy's
    kinematics at the zero configuration), m·|g⊥|·r⊥ with r⊥ the CoM's distance from the axis
    and g⊥ gravity's component across it."""
    import yourdfpy

    u = yourdfpy.URDF.load(str(urdf), build_scene_graph=True, load_meshes=False)
    j = u.joint_map[joint]
    below, todo = set(), [j.child]
    while todo:
        link = todo.pop()
        below.add(link)
        todo += [jj.child for jj in u.robot.joints if jj.parent == link]
    T = u.get_transform(j.child)
    p, axis = T[:3, 3], T[:3, :3] @ np.asarray(j.axis, float)
    m, mc = 0.0, np.zeros(3)
    for link in below:
        inertial = u.link_map[link].inertial
        if inertial is None or not inertial.mass:
            continue
        c = (u.get_transform(link) @ inertial.origin)[:3, 3]
        m, mc = m + inertial.mass, mc + inertial.mass * c
    r = mc / m - p
    g = np.array([0.0, 0.0, -9.81])
    return float(m * np.linalg.norm(g - axis * (g @ axis)) * np.linalg.norm(r - axis * (r @ axis)))


@pytest.mark.parametrize("name", list(HEADS))
def test_a_foreign_neck_loads_as_a_pan_tilt_unit(heads, name):
    """The neck's load from the role-mapped model: its gravity torque against a hand computation on
    yourdfpy's kinematics, and against the servo: the HT-S-4315 holds it (current-limited torque
    above the gravity torque) but not within its rating (see the envelope below)."""
    from headdesign.dynamics import build_head_model
    from headdesign.servo import compute_servo_load, load_servo_model

    d = load_design(heads[1][name])
    assert d.roles == ("tilt", "left_pan") and not d.cameras
    head = build_head_model(d)
    assert set(head.joint_names) == {"tilt", "left_pan"} and head.model.nq == 2  # everything else locked
    tilt = compute_servo_load(head, "tilt")
    want = _gravity_by_hand(d.urdf_file, d.joint_map["tilt"])
    servo = load_servo_model(SERVO).parameters
    print(f"\n{name}: tilt gravity amplitude {tilt.gravity_amplitude_Nm:.4f} N·m (by hand {want:.4f}); J {tilt.inertia_kgm2:.4g} kg·m^2; "
          f"HT-S-4315 stall {servo.stall_torque_Nm:.3f} N·m, current-limited {servo.max_torque_Nm:.3f} N·m")
    assert tilt.gravity_amplitude_Nm == pytest.approx(want, rel=1e-9)
    assert tilt.gravity_amplitude_Nm < servo.max_torque_Nm < servo.stall_torque_Nm
    assert compute_servo_load(head, "left_pan").gravity_amplitude_Nm < 1e-9  # a vertical pan axis


@pytest.mark.parametrize("name", list(HEADS))
def test_tune_and_envelope_on_a_foreign_neck(heads, name, capsys):
    """``headdesign tune`` (the design file's servos) and ``headdesign envelope`` on the neck:
    tune exits 0, or 1 naming each servo that misses the spec and by how much; the envelope runs
    every requirement (Romeo's tilt fails its peak torque: above 80 % of the servo's rating, the
    gravity of a humanoid's head) and computes the clearance on the robot's own collision meshes."""
    from headdesign.checks import load_envelope, run_envelope

    root, files = heads
    lo, hi = HEADS[name][3]
    pid = root / f"pid_{name}.toml"
    pid.write_text(f'schema_version = 1\nkind = "pid"\ntitle = "{name}"\ndesign = "{files[name].name}"\n'
                   "[spec]\namplitude_deg = 20.0\nband_deg = 0.022\nduration_s = 1.2\nhold_s = 0.3\n"
                   "[optimizer]\nmaxiter = 6\npopsize = 6\n")
    rc = main(["tune", str(pid), "--json", str(root / f"{name}_tuning.json"), "--no-figures"])
    out = capsys.readouterr()
    print(out.out)
    assert rc in (0, 1), out.err
    tuning = json.loads((root / f"{name}_tuning.json").read_text())
    assert set(tuning["servos"]) == {"tilt", "left_pan"} and tuning["assembly"] == "urdf"
    missed = [j for j, s in tuning["servos"].items() if not s["meets_spec"]]
    assert (rc == 1) == bool(missed)
    for j in missed:
        assert re.search(rf"servos\.{j}: no gains found that meet the spec; .* misses ", out.err), out.err
    env = root / f"env_{name}.toml"
    env.write_text(f"""schema_version = 1
kind = "envelope"
title = "{name} neck on two HT-S-4315"
[designs.{name}]
file = "{files[name].name}"
[motions.nod]
kind = "trapezoid"
joint = "tilt"
start_deg = {lo}
end_deg = {hi}
speed_deg_s = 60.0
accel_deg_s2 = 240.0
[motions.look_around]
kind = "saccade"
speed_deg_s = 120.0
accel_deg_s2 = 600.0
start_deg = {{ left_pan = -60.0, tilt = {lo + 10} }}
end_deg = {{ left_pan = 60.0, tilt = {hi - 10} }}
[tolerances]
samples = 50
mass_rel = {{ default = 0.05 }}
assembly_offset_m = {{ default = 0.001 }}
[requirements.peak_torque]
margin = 0.8
[requirements.rms_torque]
margin = 0.8
dwell_s = 1.0
[requirements.torque_speed]
margin = 0.1
[requirements.holding_power]
max_W = 5.0
[requirements.min_clearance]
min_mm = 5.0
samples = 5
""")
    study = load_envelope(env)
    assert set(study.servos) == {"ht_s_4315"}  # the design file's servo, named after its file
    res = run_envelope(study, workers=1, progress=False)
    r = {(x.requirement, x.joint): x for x in res.results}
    for x in r.values():
        assert x.status == ("pass" if x.worst <= x.limit else "fail") if x.requirement != "min_clearance" else x.worst >= x.limit
    assert r[("peak_torque", "left_pan")].status == "pass"
    if name == "romeo":  # the nominal head already needs 1.5 N·m, over 80 % of the 1.4 N·m rating
        assert r[("peak_torque", "tilt")].nominal > r[("peak_torque", "tilt")].limit
    c = res.clearances[name]
    print(f"{name}: tilt peak {r[('peak_torque', 'tilt')].worst:.3f} N·m, clearance {c['nominal_min_m'] * 1e3:.1f} mm at {c['nominal_pair']}, "
          f"{c['pairs_checked']} pairs of its meshes")
    assert c["pairs_checked"] > 10 and c["nominal_min_m"] > 0.005
    from headdesign.collision import collision_model_for_design

    cm = collision_model_for_design(load_design(files[name]))
    assert any(o.meshPath.endswith((".dae", ".stl", ".STL", ".obj")) for o in cm.geom_model.geometryObjects)
    out_json = root / f"env_{name}.json"
    rc = main(["envelope", str(env), "--samples", "2", "--workers", "1", "--quiet", "--json", str(out_json)])
    doc = json.loads(out_json.read_text())
    assert rc == (0 if doc["passed"] else 1)
    assert doc["designs"][name]["clearance"]["pairs_checked"] == c["pairs_checked"]


def test_icub_is_held_to_the_physical_checks(tmp_path):
    """iCub's neck (example-robot-data) is refused: its head link has mass and a zero inertia
    tensor (not positive definite), one line naming the URDF and the field."""
    from headdesign.dynamics import example_robot_urdf

    p = tmp_path / "icub.toml"
    p.write_text(design_text(example_robot_urdf("icub_description/robots/icub.urdf").as_posix(), name="icub",
                             joints={"tilt": "neck_pitch", "left_pan": "neck_yaw"}, cameras=False))
    with pytest.raises(DesignError, match=r"icub\.urdf: links\.head\.inertial\.inertia: not positive definite"):
        load_design(p)


def test_our_own_names_and_clashes(box, tmp_path):
    """A URDF whose joints and frames already have the roles' names maps them to themselves (the
    optical frames are the URDF's own); a URDF joint or frame that has a role's name but is not
    mapped to it is refused, one line naming it (the model would hold two of that name)."""
    from headdesign.dynamics import build_head_model

    ours = tmp_path / "ours.toml"
    ours.write_text(design_text((STUDIES.parent / "urdf" / "bbcpd.urdf").as_posix(), joints={r: r for r in ("tilt", "left_pan", "right_pan")},
                                cameras=False))
    text = ours.read_text().replace("[model]\n", '[model]\ncameras = { left = "left_camera_optical", right = "right_camera_optical" }\n')
    ours.write_text(text)
    head = build_head_model(load_design(ours))
    assert [f.name for f in head.model.frames].count("left_camera_optical") == 1
    clash = box[1].urdf_file.read_text().replace('"eye_r_yaw"', '"tilt"')
    (tmp_path / "clash.urdf").write_text(clash)
    p = tmp_path / "clash.toml"
    p.write_text(design_text((tmp_path / "clash.urdf").as_posix(), joints={"tilt": "neck_pitch", "left_pan": "eye_l_yaw"}, cameras=False))
    with pytest.raises(DesignError, match="model.joints.tilt: clash.urdf has another joint named 'tilt'"):
        load_design(p)
