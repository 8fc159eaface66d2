"""Every numeric field has a physical range (``headdesign/_ranges.py``), documented beside the
field in the README and checked by its one validator: a value at an open edge or beyond any
edge — just past it, or absurd (1e300, 1e12) — is bad input.

A property test per field of every input kind (design and catalogue files, servo model files
and register maps, step and current logs, profile CSVs, every study kind, the calibration_images
manifest): the CLI run in-process on a copy of ``studies/`` with that one field changed exits 2
with exactly one line on stderr naming the file and the field, no Python warning, and nothing
written. Plus the regressions of the issue's findings (a calibration image without its joint
angles; a calibration whose residual is far above the detection's noise exits 1).
"""

from __future__ import annotations

import contextlib
import io
import math
import shutil
import warnings
from dataclasses import dataclass
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import STUDIES
from headdesign import _ranges as R

D, CAT = "studies/designs/bbcpd.toml", "studies/designs/catalogue.toml"
SM, RM = "studies/servos/ht_s_4315.toml", "studies/servos/registers_sms_sts.toml"
PID, ID, ENV, SW = "studies/pid.toml", "studies_id/identify_synthetic.toml", "studies/envelope.toml", "studies/sweep.toml"
GZ, OG, TQ, FIG, MF = "studies/gaze.toml", "studies/optimal_gaze.toml", "studies/romeo_head.toml", "studies/fig12.toml", "cal/manifest.toml"

COMMANDS = {
    D: ["urdf", "{w}/" + D, "-o", "{o}/urdf"],
    CAT: ["urdf", "{w}/" + D, "-o", "{o}/urdf"],
    SM: ["servo", "logs", "--model", "{w}/" + SM, "--design", "{w}/" + D, "-o", "{o}/logs"],
    RM: ["servo", "emulate", "--pty", "--model", "{w}/" + SM, "--design", "{w}/" + D, "--duration-s", "0.1"],
    PID: ["tune", "{w}/" + PID, "--json", "{o}/t.json"],
    ID: ["report", "--studies", "{w}/studies_id", "--report", "{o}/rep"],
    ENV: ["envelope", "{w}/" + ENV, "--json", "{o}/e.json"],
    SW: ["sweep", "{w}/" + SW, "-o", "{o}/s.csv"],
    GZ: ["gaze", "{w}/" + GZ, "--json", "{o}/g.json"],
    OG: ["optimal-gaze", "{w}/" + OG, "--json", "{o}/o.json"],
    TQ: ["torque", "{w}/" + TQ, "--json", "{o}/t.json"],
    FIG: ["torque", "{w}/" + FIG, "--json", "{o}/f.json"],
    MF: ["gaze", "{w}/" + MF, "--json", "{o}/c.json"],
    "l.csv": ["servo", "identify", "{w}/l.csv", "--nominal", "{w}/" + SM, "--json", "{o}/j.json"],
    "p.csv": ["torque", "--design", "{w}/" + D, "--profile", "csv", "--csv", "{w}/p.csv", "--json", "{o}/r.json"],
    "pt.urdf": ["torque", "--urdf", "{w}/pt.urdf", "--joints", "tilt", "--json", "{o}/u.json"],
}

URDF = """<?xml version="1.0"?>
<robot name="pt">
  <link name="base"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="head"><inertial><origin xyz="0 0 0.05"/><mass value="{mass!r}"/>
    <inertia ixx="0.002" iyy="0.002" izz="0.002" ixy="{ixy!r}" ixz="0" iyz="0"/></inertial></link>
  <joint name="tilt" type="revolute"><parent link="base"/><child link="head"/><axis xyz="0 1 0"/>
    <limit lower="-2" upper="2" effort="10" velocity="5"/></joint>
</robot>
"""

MANIFEST = """schema_version = 1
kind = "calibration_images"
design = "../studies/designs/bbcpd.toml"
[camera]
focal_px = 532.0
distortion = [0.0, 0.0, 0.0, 0.0]
[board]
rows = 8
cols = 11
square_mm = 15.0
[rings]
distance_m = 0.25
[[pose]]
camera = "left"
image = "l0.png"
joints_deg = { tilt = 0.0, left_pan = 0.0 }
[[pose]]
camera = "right"
image = "r0.png"
joints_deg = { tilt = 0.0, right_pan = 0.0 }
[[zero]]
camera = "left"
image = "zl.png"
joints_deg = { tilt = 10.0, left_pan = 0.0 }
[[zero]]
camera = "right"
image = "zr.png"
joints_deg = { tilt = 10.0, right_pan = 0.0 }
"""

LOG_META = {"kp": 40.0, "ki": 5.0, "kd": 0.5, "load_inertia_kgm2": 0.0224, "gravity_amplitude_Nm": 0.049, "gravity_phase_rad": 0.0}
LOG_COLUMNS = ("t_s", "command_deg", "position_deg", "current_A", "duty")


def log_text(meta=None, cell=None) -> str:
    """A step log with current and duty columns (a current log); ``cell = (column, value)``
    puts one value in row 50 of a column."""
    meta = {**LOG_META, **(meta or {})}
    lines = ["# headdesign servo step log v1", *(f"# {k} = {v!r}" for k, v in meta.items()), ",".join(LOG_COLUMNS)]
    for k in range(200):
        row = [k * 0.001, 0 if k < 10 else 5, 0 if k < 20 else 5, 0.1, 0.05]
        if cell and k == 50:
            row[LOG_COLUMNS.index(cell[0])] = cell[1]
        lines.append(",".join(repr(x) for x in row))
    return "\n".join(lines) + "\n"


def profile_csv(cell=None) -> str:
    rows = [[k * 0.1, 10.0 * k] for k in range(5)]
    if cell:
        rows[2][("t_s", "tilt_deg").index(cell[0])] = cell[1]
    return "t_s,tilt_deg\n" + "\n".join(f"{t!r},{q!r}" for t, q in rows) + "\n"


@dataclass(frozen=True)
class F:
    """One numeric field: the file, the key path inside it (an int indexes a list), its range
    and integer-ness, the field the error must name, and edits the field needs beside it."""

    file: str
    path: tuple
    rng: R.Range
    integer: bool = False
    name: str = ""
    setup: tuple = ()

    @property
    def field(self) -> str:
        if self.name:
            return self.name
        out = ""
        for p in self.path:
            out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else p)
        return out

    @property
    def id(self) -> str:
        return f"{Path(self.file).stem}:{self.field}"


def P(*path):
    return tuple(path)


COMPONENT = [F(CAT, P(c, "mass_kg"), R.MASS_KG) for c in ("camera", "servo", "base")] + [
    F(CAT, P("camera", "size_m", 1), R.PART_SIZE_M),
    F(CAT, P("base", "size_m", 0), R.PART_SIZE_M),
    F(CAT, P("camera", "density_kg_m3"), R.DENSITY_KG_M3),
    F(CAT, P("camera", "optical_center_m", 2), R.PART_OFFSET_M),
    F(CAT, P("camera", "com_m", 0), R.PART_OFFSET_M, setup=((P("camera", "com_m"), [0.0, 0.0, 0.0]),)),
    F(CAT, P("camera", "inertia_kgm2", 3), R.INERTIA_KGM2,
      setup=((P("camera", "density_kg_m3"), None), (P("camera", "inertia_kgm2"), [3e-5, 3e-5, 3e-5, 0.0, 0.0, 0.0]))),
    F(CAT, P("servo", "stall_torque_Nm"), R.TORQUE_NM),
    F(CAT, P("servo", "no_load_speed_rad_s"), R.SPEED_RAD_S),
    F(CAT, P("servo", "range_deg", 0), R.JOINT_ANGLE_DEG),
    F(CAT, P("servo", "encoder_counts"), R.ENCODER_COUNTS, integer=True),
    F(CAT, P("pose_module", "travel_m", 2), R.TRAVEL_M),
    F(CAT, P("transmission_frame", "bar_thickness_m"), R.PART_SIZE_M),
    F(CAT, P("braced_frame", "thickness_m"), R.PART_SIZE_M),
]
DESIGN = [F(D, P("layout", k), R.LAYOUT_M) for k in ("pan_offset_m", "tilt_axis_height_m", "optical_center_height_m", "tilt_axis_above_base_m")] + [
    F(D, P("layout", "calibration_distance_m"), R.CALIBRATION_DISTANCE_M),
    F(D, P("joints", "tilt", "range_deg", 1), R.JOINT_ANGLE_DEG),
]
SERVO_PARAMETERS = {
    "supply_voltage_V": R.SUPPLY_V, "resistance_ohm": R.RESISTANCE_OHM, "torque_constant_Nm_A": R.TORQUE_CONSTANT_NM_A,
    "gear_ratio": R.GEAR_RATIO, "gear_efficiency": R.GEAR_EFFICIENCY, "rotor_inertia_kgm2": R.ROTOR_INERTIA_KGM2,
    "viscous_friction_Nms_rad": R.VISCOUS_NMS_RAD, "coulomb_friction_Nm": R.FRICTION_NM, "static_friction_Nm": R.FRICTION_NM,
    "current_limit_A": R.CURRENT_A, "pwm_deadband": R.DEADBAND, "sample_period_s": R.FIRMWARE_PERIOD_S, "latency_s": R.LATENCY_S,
}
SERVO = [F(SM, P("parameters", k, "value"), r) for k, r in SERVO_PARAMETERS.items()] + [
    F(SM, P("parameters", "encoder_counts", "value"), R.ENCODER_COUNTS, integer=True),
    F(SM, P("ratings", "rated_torque_Nm", "value"), R.TORQUE_NM),
    F(SM, P("ratings", "rated_speed_rad_s", "value"), R.SPEED_RAD_S),
    F(SM, P("firmware", "kp_unit"), R.GAIN_UNIT),
    F(SM, P("firmware", "register_scale"), R.REGISTER_SCALE),
    F(RM, P("registers", "present_position", "scale"), R.RAW_COUNT_SCALE),
]
LOGS = [F("l.csv", ("meta", k), r, name=k) for k, r in (("kp", R.GAIN), ("kd", R.GAIN), ("load_inertia_kgm2", R.LOAD_INERTIA_KGM2),
                                                      ("gravity_amplitude_Nm", R.SIGNED_TORQUE_NM), ("gravity_phase_rad", R.PHASE_RAD))] + [
    F("l.csv", ("cell", c), r, name=c) for c, r in (("t_s", R.LOG_TIME_S), ("position_deg", R.JOINT_ANGLE_DEG),
                                                    ("command_deg", R.JOINT_ANGLE_DEG), ("current_A", R.SIGNED_CURRENT_A), ("duty", R.DUTY))] + [
    F("p.csv", ("cell", "tilt_deg"), R.JOINT_ANGLE_DEG, name="tilt_deg"),
    F("p.csv", ("cell", "t_s"), R.MOTION_TIME_S, name="t_s"),
    F("pt.urdf", ("mass",), R.Range(0.0, 1000.0, "kg", lo_open=True), name="links.head.inertial.mass"),
    F("pt.urdf", ("ixy",), R.Range(-1e4, 1e4, "kg·m^2"), name="links.head.inertial.inertia.ixy"),
]
STUDY = [
    F(PID, P("spec", "amplitude_deg"), R.STEP_AMPLITUDE_DEG), F(PID, P("spec", "band_deg"), R.BAND_DEG),
    F(PID, P("spec", "duration_s"), R.STEP_TIME_S), F(PID, P("spec", "min_phase_margin_deg"), R.PHASE_MARGIN_DEG),
    F(PID, P("spec", "min_gain_margin_db"), R.GAIN_MARGIN_DB), F(PID, P("spec", "postures_deg", "tilt", 1), R.JOINT_ANGLE_DEG),
    F(PID, P("paper_gains", "tilt", "Ki"), R.FIRMWARE_GAIN), F(PID, P("optimizer", "maxiter"), R.Range(1, 1000), integer=True),
    F(PID, P("optimizer", "popsize"), R.Range(1, 100), integer=True),
    F(ID, P("logs", "gains", 0), R.GAIN), F(ID, P("logs", "amplitudes_deg", 2), R.JOINT_ANGLE_DEG),
    F(ID, P("logs", "noise_counts"), R.NOISE_COUNTS), F(ID, P("tolerance"), R.RELATIVE_TOLERANCE),
    F(ID, P("truth", "scale", "torque_constant_Nm_A"), R.SCALE_FACTOR),
    F(ID, P("truth", "value", "latency_s"), R.LATENCY_S),
    F(ENV, P("motions", "fig12", "speed_deg_s"), R.SPEED_DEG_S), F(ENV, P("motions", "fig12", "accel_time_s"), R.MOTION_DURATION_S),
    F(ENV, P("motions", "fig12", "end_deg"), R.JOINT_ANGLE_DEG), F(ENV, P("motions", "tilt_saccade", "accel_deg_s2"), R.ACCEL_DEG_S2),
    F(ENV, P("motions", "tilt_saccade", "jerk_deg_s3"), R.JERK_DEG_S3), F(ENV, P("motions", "vergence", "end_deg", "right_pan"), R.JOINT_ANGLE_DEG),
    F(ENV, P("motions", "optimal_gaze_shift", "duration_s"), R.GAZE_SHIFT_S),
    F(ENV, P("motions", "optimal_gaze_shift", "to_m", 0), R.FIXATION_M),
    F(ENV, P("tolerances", "com_offset_m", "default"), R.TOLERANCE_OFFSET_M),
    F(ENV, P("requirements", "rms_torque", "dwell_s"), R.MOTION_TIME_S),
    F(ENV, P("requirements", "holding_power", "max_W"), R.POWER_W),
    F(ENV, P("requirements", "gaze_shift_energy", "max_J"), R.ENERGY_J),
    F(ENV, P("requirements", "total_mass", "max_kg"), R.HEAD_MASS_KG),
    F(ENV, P("requirements", "settling_time", "max_ms"), R.STEP_TIME_S.scaled(1e3, "ms")),
    F(ENV, P("requirements", "steady_state_error", "max_deg"), R.ERROR_ANGLE_DEG),
    F(ENV, P("dt_s"), R.SAMPLE_STEP_S, setup=((P("dt_s"), 1e-3),)),
    F(SW, P("axes", 1, "start"), R.MASS_KG), F(SW, P("axes", 0, "stop"), R.LAYOUT_M),
    F(SW, P("motions", "fig12", "speed_deg_s"), R.SPEED_DEG_S),
    F(SW, P("motions", "fig12", "duration_s"), R.GAZE_SHIFT_S,
      setup=((P("motions", "fig12"), {"kind": "optimal_gaze", "from_m": [0.8, 0.7, 0.78], "to_m": [0.8, -0.7, -0.14], "duration_s": 0.8}),)),
    F(GZ, P("errors", "left_camera_rotation_deg", 1), R.CAMERA_ROTATION_DEG),
    F(GZ, P("errors", "right_camera_offset_mm", 0), R.CAMERA_OFFSET_MM),
    F(GZ, P("errors", "servo_zero_deg", "tilt"), R.SERVO_ZERO_DEG),
    F(GZ, P("camera", "noise_std"), R.NOISE_GREY), F(GZ, P("camera", "blur_px"), R.BLUR_PX, setup=((P("camera", "blur_px"), 0.0),)),
    F(GZ, P("camera", "focal_px"), R.FOCAL_PX, setup=((P("camera", "focal_px"), 532.0),)),
    F(GZ, P("gaze", "depth_m", 1), R.GAZE_DEPTH_M, setup=((P("gaze", "depth_m"), [0.8, 3.0]),)),
    F(GZ, P("calibration", "board_square_mm"), R.BOARD_SQUARE_MM, setup=((P("calibration"), {"board_square_mm": 15.0}),)),
    F(GZ, P("calibration", "board_distance_m"), R.CALIBRATION_DISTANCE_M, setup=((P("calibration"), {"board_distance_m": 0.25}),)),
    F(MF, P("board", "square_mm"), R.BOARD_SQUARE_MM), F(MF, P("board", "rows"), R.Range(3, 40), integer=True),
    F(MF, P("rings", "distance_m"), R.CALIBRATION_DISTANCE_M), F(MF, P("camera", "focal_px"), R.FOCAL_PX),
    F(MF, P("camera", "distortion", 0), R.DISTORTION),
    F(MF, P("pose", 0, "joints_deg", "tilt"), R.COMMAND_DEG), F(MF, P("zero", 1, "joints_deg", "right_pan"), R.COMMAND_DEG),
    F(OG, P("shifts", "example_2", "D", 0), R.EYE_SEPARATIONS), F(OG, P("shifts", "example_3", "C", 2), R.EYE_SEPARATIONS),
    F(OG, P("lut", "upper", 0), R.EYE_SEPARATIONS), F(OG, P("lut", "edge"), R.TILE_SEPARATIONS),
    F(TQ, P("profile", "speed_deg_s"), R.SPEED_DEG_S), F(TQ, P("profile", "accel_deg_s2"), R.ACCEL_DEG_S2),
    F(TQ, P("profile", "start_deg"), R.JOINT_ANGLE_DEG), F(TQ, P("readout", "angles_deg", 1), R.JOINT_ANGLE_DEG),
    F(FIG, P("profile", "overrun_s"), R.MOTION_TIME_S, setup=((P("profile", "overrun_s"), 0.0),)),
    F(FIG, P("readout_deg", 1), R.JOINT_ANGLE_DEG),
    F(FIG, P("fit", "tolerance"), R.RELATIVE_TOLERANCE),
    F(FIG, P("fit", "parameters", 0, "upper"), R.MASS_KG),
    F(FIG, P("paper", "bbcpd", "0"), R.SIGNED_TORQUE_NM.scaled(1e3, "N·mm")),
]
FIELDS = COMPONENT + DESIGN + SERVO + LOGS + STUDY


def _beyond(rng: R.Range, integer: bool):
    """Values at an open edge or beyond an edge: just past it, anywhere past it, absurd."""
    if integer:
        lo, hi = int(rng.lo), int(rng.hi)
        out = st.one_of(st.just(hi + 1), st.just(lo - 1), st.integers(min_value=hi + 1, max_value=2**62),
                        st.integers(min_value=-(2**62), max_value=lo - 1))
        return out.filter(lambda v: v not in rng)
    hi = rng.hi if rng.hi_open else math.nextafter(rng.hi, math.inf)
    lo = rng.lo if rng.lo_open else math.nextafter(rng.lo, -math.inf)
    out = st.one_of(st.just(hi), st.just(lo), st.floats(min_value=hi, max_value=1e300), st.floats(min_value=-1e300, max_value=lo),
                    st.sampled_from([1e300, -1e300, 1e12, -1e12, 1e9]))
    return out.filter(lambda v: v not in rng)


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    """One copy of the inputs for all cases: studies/, an identify-only studies folder, the
    manifest, the logs. Each example changes one file and restores it."""
    w = tmp_path_factory.mktemp("ranges")
    shutil.copytree(STUDIES, w / "studies")
    ids = w / "studies_id"
    shutil.copytree(STUDIES, ids, ignore=lambda d, names: [n for n in names if Path(d) == STUDIES and n.endswith(".toml")
                                                           and n != "identify_synthetic.toml"])
    (w / "cal").mkdir()
    (w / MF).write_text(MANIFEST, encoding="utf-8")
    (w / "l.csv").write_text(log_text(), encoding="utf-8")
    (w / "p.csv").write_text(profile_csv(), encoding="utf-8")
    (w / "pt.urdf").write_text(URDF.format(mass=0.5, ixy=0.0), encoding="utf-8")
    return w


def _set(doc, path, value):
    import tomlkit

    node = doc
    for p in path[:-1]:
        node = node[p]
    if value is None:
        del node[path[-1]]
    else:
        node[path[-1]] = tomlkit.item(value) if isinstance(value, dict) else value


def _edited(f: F, value, original: str) -> str:
    if f.file == "l.csv":
        kind, key = f.path
        return log_text(meta={key: value}) if kind == "meta" else log_text(cell=(key, value))
    if f.file == "p.csv":
        return profile_csv(cell=(f.path[1], value))
    if f.file == "pt.urdf":
        return URDF.format(**{"mass": 0.5, "ixy": 0.0, f.path[0]: value})
    import tomlkit

    doc = tomlkit.parse(original)
    for path, v in f.setup:
        _set(doc, path, v)
    _set(doc, f.path, value)
    return tomlkit.dumps(doc)


def run_cli(argv) -> tuple[int, str, list]:
    """The CLI in-process: (exit code, stderr, warnings other than the deprecations Python
    never shows a user)."""
    from headdesign.cli import main

    err = io.StringIO()
    with warnings.catch_warnings(record=True) as caught, contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        warnings.simplefilter("always")
        rc = main(argv)
    shown = [w for w in caught if not issubclass(w.category, (DeprecationWarning, PendingDeprecationWarning, ImportWarning))]
    return rc, err.getvalue(), shown


def _files(d: Path) -> dict:
    return {p: p.stat().st_mtime_ns for p in d.rglob("*")}


@pytest.mark.parametrize("f", FIELDS, ids=[f.id for f in FIELDS])
@settings(max_examples=4, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_a_value_beyond_the_range_is_bad_input(f, data, work, tmp_path_factory):
    value = data.draw(_beyond(f.rng, f.integer), label="value")
    target = work / f.file
    original = target.read_text(encoding="utf-8")
    out = tmp_path_factory.mktemp("out")
    argv = [a.format(w=work, o=out) for a in COMMANDS[f.file]]
    before = _files(work)
    try:
        target.write_text(_edited(f, value, original), encoding="utf-8")
        edited = _files(work)
        rc, err, shown = run_cli(argv)
        after = _files(work)
    finally:
        target.write_text(original, encoding="utf-8")
    lines = err.strip().splitlines()
    where = f"{f.id} = {value!r}: exit {rc}\n{err}"
    assert rc == 2, where
    assert len(lines) == 1, where
    assert Path(f.file).name in lines[0] and f.field in lines[0], where
    assert "must be" in lines[0], where
    assert not shown, f"{where}\nwarnings: {[str(w.message) for w in shown]}"
    assert not any(out.iterdir()), f"{where}\nwritten: {list(out.rglob('*'))}"
    assert after == edited and set(before) == set(after), where


def test_every_field_kind_is_covered():
    """Each input kind of the issue has fields in the property test."""
    files = {f.file for f in FIELDS}
    assert set(COMMANDS) <= files


def test_the_range_text_says_the_unit():
    assert R.GAZE_DEPTH_M.reason(1e300) == "must be in 0.3..300 m, got 1e+300"
    assert R.DEADBAND.text() == ">= 0 and < 1 duty"
    assert R.GAIN.reason(1000001.0) == "must be in 0..1e+06 SI, got 1000001"  # never rounded into the range
    assert R.GAIN.reason(1e6 * (1 + 1e-12)) == f"must be in 0..1e+06 SI, got {1e6 * (1 + 1e-12)!r}"
    assert R.FIRMWARE_GAIN.text() == "in 0..1e+06 firmware units"
    assert 300.0 in R.GAZE_DEPTH_M and math.nextafter(300.0, 1e9) not in R.GAZE_DEPTH_M and math.nan not in R.GAZE_DEPTH_M


# ---------------------------------------------------------------------------- the calibration route
def test_a_calibration_image_without_joint_angles_is_bad_input(work):
    text = MANIFEST.replace('image = "r0.png"\njoints_deg = { tilt = 0.0, right_pan = 0.0 }\n', 'image = "r0.png"\n')
    assert text != MANIFEST
    (work / "cal" / "m2.toml").write_text(text, encoding="utf-8")
    rc, err, shown = run_cli(["gaze", str(work / "cal" / "m2.toml"), "--json", str(work / "cal" / "x.json")])
    assert rc == 2 and len(err.strip().splitlines()) == 1 and "m2.toml: pose[1].joints_deg: missing" in err, err
    assert not (work / "cal" / "x.json").exists() and not shown


def test_a_calibration_image_must_name_the_joints_that_move_its_camera(work):
    text = MANIFEST.replace("joints_deg = { tilt = 10.0, left_pan = 0.0 }", "joints_deg = { left_pan = 0.0 }")
    (work / "cal" / "m3.toml").write_text(text, encoding="utf-8")
    rc, err, _ = run_cli(["gaze", str(work / "cal" / "m3.toml"), "--json", str(work / "cal" / "x.json")])
    assert rc == 2 and "m3.toml: zero[0].joints_deg.tilt: missing" in err, err


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    """A calibration_images folder rendered from the shipped gaze study's rig (its injected
    errors): the manifest's path."""
    from headdesign.checks.registry import load_study
    from headdesign.gaze.images import write_calibration_images

    folder = tmp_path_factory.mktemp("rendered")
    shutil.copytree(STUDIES, folder / "studies")
    study = load_study(folder / "studies" / "gaze.toml")
    for name, data in write_calibration_images(study, folder / "cal").items():
        (folder / "cal" / name).parent.mkdir(parents=True, exist_ok=True)
        (folder / "cal" / name).write_bytes(data)
    return folder / "cal" / "manifest.toml"


def test_a_calibration_far_above_its_noise_says_so_and_exits_1(rendered, tmp_path):
    """One pose image's joint angles given as q = 0 (what a missing joints_deg used to be read
    as): the corners' reprojection RMS is tens of px, not the detection's 0.1 px — exit 1, one
    line naming the residual; the same images with their own angles calibrate (exit 0)."""
    import json

    import tomlkit

    rc, err, shown = run_cli(["gaze", str(rendered), "--json", str(tmp_path / "ok.json"), "--no-figures"])
    assert rc == 0 and not err.strip() and not shown, err
    ok = json.loads((tmp_path / "ok.json").read_text())["calibration"]
    assert max(ok[s]["reprojection_rms_px"] for s in ("left", "right")) < 0.5

    doc = tomlkit.parse(rendered.read_text(encoding="utf-8"))
    k = next(i for i, p in enumerate(doc["pose"]) if p["camera"] == "right" and p["joints_deg"]["tilt"] != 0)
    doc["pose"][k]["joints_deg"] = {"tilt": 0.0, "left_pan": 0.0, "right_pan": 0.0}
    wrong = rendered.with_name("wrong.toml")
    wrong.write_text(tomlkit.dumps(doc), encoding="utf-8")
    rc, err, shown = run_cli(["gaze", str(wrong), "--json", str(tmp_path / "bad.json"), "--no-figures"])
    lines = err.strip().splitlines()
    assert rc == 1 and len(lines) == 1 and not shown, err
    assert "wrong.toml: pose: reprojection RMS right camera" in lines[0] and "above the 1 px" in lines[0], err
    assert json.loads((tmp_path / "bad.json").read_text())["calibration"]["right"]["reprojection_rms_px"] > 1.0


# ---------------------------------------------------------------------------- text syntax
def test_a_utf8_byte_order_mark_is_accepted_by_every_text_reader(tmp_path):
    from headdesign._io import read_json
    from headdesign._toml import read_toml
    from headdesign.dynamics.trajectory import load_csv
    from headdesign.servo.step_log import load_log

    bom = "\ufeff"
    (tmp_path / "a.toml").write_text(bom + "x = 1\n", encoding="utf-8")
    (tmp_path / "a.json").write_text(bom + '{"x": 1}', encoding="utf-8")
    (tmp_path / "p.csv").write_text(bom + "t_s,tilt_deg\n0,0\n0.1,10\n0.2,20\n0.3,30\n", encoding="utf-8")
    rows = "\n".join(f"{k * 0.001:.6f},{0 if k < 10 else 5},{0 if k < 20 else 5}" for k in range(200))
    (tmp_path / "l.csv").write_text(bom + "# headdesign servo step log v1\n# kp = 40.0\n# ki = 5.0\n# kd = 0.5\n"
                                    "# load_inertia_kgm2 = 0.0224\nt_s,command_deg,position_deg\n" + rows, encoding="utf-8")
    assert read_toml(tmp_path / "a.toml") == {"x": 1} and read_json(tmp_path / "a.json") == {"x": 1}
    assert load_csv(tmp_path / "p.csv").joint_names == ("tilt",)
    assert load_log(tmp_path / "l.csv").meta["kp"] == 40.0


@pytest.mark.parametrize("cell", ["1_0", "１０", "0x10", "1e", ".", "--1", "1.0.0"])
def test_a_csv_cell_is_a_decimal_number_only(cell):
    from headdesign._csv import numeric_rows
    from headdesign.errors import InputError

    with pytest.raises(InputError) as e:
        numeric_rows("p.csv", ["t_s", "tilt_deg"], [["0", "0"], ["0.1", cell]])
    assert e.value.field == "tilt_deg" and "sample 2" in e.value.reason


def test_decimal_csv_cells_are_read():
    from headdesign._csv import numeric_rows

    assert numeric_rows("p.csv", ["a"], [["12"], ["-0.5"], ["+1e-3"], [" 2.5 "], [".5"], ["5."], ["1E+2"]])[:, 0].tolist() == \
        [12.0, -0.5, 1e-3, 2.5, 0.5, 5.0, 100.0]


def test_a_too_long_trapezoid_names_the_field_that_makes_it_long():
    from headdesign.dynamics.profile import read_profile
    from headdesign.errors import StudyError

    base = {"kind": "trapezoid", "joint": "tilt", "start_deg": -720.0, "end_deg": 720.0, "speed_deg_s": 60.0, "accel_deg_s2": 0.01}
    with pytest.raises(StudyError) as e:
        read_profile("s.toml", base)
    assert e.value.field == "profile.accel_deg_s2"
    with pytest.raises(StudyError) as e:
        read_profile("s.toml", {**base, "speed_deg_s": 0.01, "accel_deg_s2": 240.0})
    assert e.value.field == "profile.speed_deg_s"
    read_profile("s.toml", {**base, "start_deg": 0.0, "end_deg": 90.0})  # a triangular move of 190 s: within 600 s
