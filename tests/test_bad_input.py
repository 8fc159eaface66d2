"""Every bad input: exit 2, one line on stderr naming the file (or flag) and the field, no
traceback, and nothing created or changed (inputs included).

Each case runs in a fresh, empty folder outside the checkout, on a copy of ``studies/`` (and of
any file the case makes) in a sibling folder, and snapshots both folders (and the case's own
``HEADDESIGN_STATE_DIR``) before and after. The cases cover every input kind (design and
catalogue files, every study kind, servo model files and register maps, step logs, profile CSVs,
foreign URDFs, tuning JSONs, flags) and every class of the issue: tracebacks, garbage accepted,
partial outputs, lines that do not name the file or field, questionable values.

How the cases run: in this process, one after another, through ``headdesign.cli.main(argv)``
(:func:`_in_process`) — the current folder changed to the case's folder, Python's stdout and
stderr captured, file descriptor 2 too (what C and C++ libraries write), warnings shown as a
fresh interpreter shows them, an exception escaping ``main`` reported as the interpreter would
(exit 1 and the traceback). Running each case as a process of the installed console script
cost minutes, nearly all of it re-importing Pinocchio, OpenCV and SciPy per case. No state
leaks from one case into the next that could matter: every case has its own copy of
``studies/`` in its own folder (so path-keyed caches cannot collide); the process-wide caches
(``headdesign._shared``, the tuning cache of ``headdesign.servo.pid_study``, the natural images
of ``headdesign.gaze.scene``) are keyed by content, and ``main`` clears the registry of
the command's inputs (``headdesign._io.guard_inputs``) when it returns.

What ``main`` in this process cannot show — signal handling of the console script, warnings
printed while it imports, anything else the interpreter does before ``main`` — is covered by
:data:`SUBPROCESS_CASES`: one or two cases of every input kind that also run as before, through
the installed ``headdesign`` in a fresh folder, and must give the same outcome as in this
process (:func:`test_the_console_script_does_what_main_does`).
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import traceback
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from conftest import STUDIES

HEADDESIGN = str(Path(sys.executable).with_name("headdesign"))
TIMEOUT_S = 300

URDF = """<?xml version="1.0"?>
<robot name="pt">
  <link name="base"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="head"><inertial><origin xyz="0 0 0.05"/><mass value="{mass}"/>
    <inertia ixx="{ixx}" iyy="0.002" izz="0.002" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="tilt" type="revolute"><parent link="base"/><child link="head"/><axis xyz="{axis}"/>
    <limit lower="-2" upper="2" effort="10" velocity="5"/></joint>
</robot>
"""

LOG = """# headdesign servo step log v1
# kp = 40.0                      (SI gains of the run)
# ki = 5.0
# kd = 0.5
# load_inertia_kgm2 = 0.0224     (the load the servo carried)
t_s,command_deg,position_deg
{rows}"""


def _log(rows=None, header=None):
    rows = rows or "\n".join(f"{k * 0.001:.6f},{0 if k < 10 else 5},{0 if k < 20 else 5}" for k in range(200))
    text = LOG.format(rows=rows)
    return text if header is None else text.replace("# kp = 40.0                      (SI gains of the run)", header)


def _tuning(**servo_edits):
    """A tuning JSON as ``headdesign tune --json`` writes it (the fields export reads)."""
    unit = 0.5729577951308232  # ht_s_4315.toml's firmware gain unit: the firmware gains are the SI gains in it
    s = {"Kp": 20.0, "Ki": 5.0, "Kd": 0.05, "units": "SI", "firmware": {"Kp": 20.0 / unit, "Ki": 5.0 / unit, "Kd": 0.05 / unit},
         "servo_model": "studies/servos/ht_s_4315.toml", "load": {"inertia_kgm2": 0.001}, "meets_spec": True}
    doc = {"schema_version": 1, "design": "bbcpd", "assembly": "center_symmetric", "meets_spec": True,
           "servos": {j: dict(s) for j in ("left_pan", "tilt", "right_pan")}}
    for k, v in servo_edits.items():
        if v is None:
            del doc["servos"]["tilt"][k]
        else:
            doc["servos"]["tilt"][k] = v
    return json.dumps(doc)


@dataclass
class Case:
    id: str
    argv: list[str]
    names: tuple[str, ...]
    """What the one line must name: the file (or flag) and the field."""
    edits: dict = field(default_factory=dict)
    """``{path below the work folder: (old, new)}`` replaces text once; ``{path: text | bytes}`` writes a file."""
    drop: tuple = ()
    """Paths below the work folder removed before the run."""


def C(id, argv, *names, edits=None, drop=()):
    return Case(id, argv.split() if isinstance(argv, str) else argv, names, edits or {}, drop)


D = "studies/designs/bbcpd.toml"
DC = "studies/designs/bbcpd_cad.toml"
CAT = "studies/designs/catalogue.toml"
SM = "studies/servos/ht_s_4315.toml"
RM = "studies/servos/registers_sms_sts.toml"
PID = "studies/pid.toml"
ENV = "studies/envelope.toml"
SW = "studies/sweep.toml"
ID = "studies/identify_synthetic.toml"
FIG = "studies/fig12.toml"
TQ = "studies/romeo_head.toml"
GZ = "studies/gaze.toml"
OG = "studies/optimal_gaze.toml"


def _png(w=640, h=480, value=128) -> bytes:
    import cv2
    import numpy as np

    ok, buf = cv2.imencode(".png", np.full((h, w, 3), value, np.uint8))
    return buf.tobytes()


MF = "cal/manifest.toml"
MANIFEST = """schema_version = 1
kind = "calibration_images"
design = "../studies/designs/bbcpd.toml"
[[pose]]
camera = "left"
image = "l0.png"
joints_deg = { tilt = 0.0, left_pan = 0.0 }
[[pose]]
camera = "right"
image = "r0.png"
joints_deg = { tilt = 0.0, right_pan = 0.0 }
[[pose]]
camera = "left"
image = "l1.png"
joints_deg = { tilt = 5.0, left_pan = 0.0 }
[[zero]]
camera = "left"
image = "zl.png"
joints_deg = { tilt = 10.0, left_pan = 0.0 }
[[zero]]
camera = "right"
image = "zr.png"
joints_deg = { tilt = 0.0, left_pan = 0.0, right_pan = 0.0 }
"""
IMAGES = {f"cal/{n}.png": _png() for n in ("l0", "r0", "l1", "zl", "zr")}


def images_case(id, *names, old=None, new=None, argv=f"gaze {MF} --json c.json", files=None):
    """A calibration_images manifest (grey images of the camera's size) with one edit."""
    edits = {**IMAGES, MF: MANIFEST if old is None else MANIFEST.replace(old, new, 1), **(files or {})}
    assert old is None or old in MANIFEST
    return C(id, argv, *names, edits=edits)


def _open_box_stl() -> bytes:
    """A 40 mm box with one face missing: not watertight, no volume."""
    import trimesh

    box = trimesh.creation.box((40.0, 40.0, 40.0))
    box.update_faces(list(range(2, len(box.faces))))
    return trimesh.exchange.stl.export_stl(box)


def design_edit(old, new):
    return {D: (old, new)}


def _head_urdf() -> str:
    """The BBCPD's generated URDF as a CAD exporter would name it (a URDF design's input)."""
    xml = (STUDIES.parent / "urdf" / "bbcpd.urdf").read_text(encoding="utf-8")
    for ours, theirs in {"tilt": "neck_pitch", "left_pan": "eye_l_yaw", "right_pan": "eye_r_yaw",
                         "left_camera_optical": "cam_l_optical", "right_camera_optical": "cam_r_optical"}.items():
        xml = xml.replace(f'"{ours}"', f'"{theirs}"').replace(f'"{ours}_joint"', f'"{theirs}_joint"')
    return xml


HEAD_URDF = _head_urdf()
UD = "studies/designs/head.toml"
HU = "studies/designs/head_description/urdf/head.urdf"
HEAD = """schema_version = 1
name = "head"
[model]
urdf = "head_description/urdf/head.urdf"
joints = { tilt = "neck_pitch", left_pan = "eye_l_yaw", right_pan = "eye_r_yaw" }
cameras = { left = "cam_l_optical", right = "cam_r_optical" }
servos = { tilt = "../servos/ht_s_4315.toml" }
drive_direction = { tilt = -1, right_pan = -1 }
"""


def urdf_design_case(id, *names, old=None, new=None, urdf=None, argv=f"torque --design {UD} --json t.json", edits=None):
    """A URDF design (the BBCPD's URDF renamed, mapped back) with one edit of its design file
    (``old`` -> ``new``) or of its URDF (``urdf``: (old, new))."""
    assert old is None or HEAD.count(old) == 1
    text = HEAD if old is None else HEAD.replace(old, new)
    xml = HEAD_URDF if urdf is None else HEAD_URDF.replace(*urdf)
    assert urdf is None or HEAD_URDF.count(urdf[0]) == 1
    return C(id, argv, *names, edits={UD: text, HU: xml, **(edits or {})})


CASES = [
    # ------------------------------------------------------------------ design files
    C("design-missing", "urdf nope.toml -o out", "nope.toml", "file not found"),
    C("design-directory", "urdf studies -o out", "studies", "directory"),
    C("design-toml-syntax", f"urdf {D} -o out", "bbcpd.toml", "TOML", edits=design_edit('name = "bbcpd"', 'name = "bbcpd')),
    C("design-not-utf8", f"urdf {D} -o out", "bbcpd.toml", "UTF-8", edits={D: b'name = "\xff\xfe"\n'}),
    C("design-unknown-field", f"urdf {D} -o out", "bbcpd.toml", "colour", edits=design_edit('name = "bbcpd"', 'name = "bbcpd"\ncolour = 1')),
    C("design-no-name", f"urdf {D} -o out", "bbcpd.toml", "name", edits=design_edit('name = "bbcpd"\n', "")),
    C("design-name-number", f"urdf {D} -o out", "bbcpd.toml", "name", edits=design_edit('name = "bbcpd"', "name = 3")),
    C("design-name-path", f"urdf {D} -o out", "bbcpd.toml", "name", edits=design_edit('name = "bbcpd"', 'name = "../evil"')),
    C("design-schema-version", f"urdf {D} -o out", "bbcpd.toml", "schema_version", edits=design_edit("schema_version = 1", "schema_version = 2")),
    C("design-catalogue-missing", f"urdf {D} -o out", "nope.toml", edits=design_edit('catalogue = "catalogue.toml"', 'catalogue = "nope.toml"')),
    C("design-offset-string", f"urdf {D} -o out", "bbcpd.toml", "layout.pan_offset_m", edits=design_edit("pan_offset_m = 0.064", 'pan_offset_m = "wide"')),
    C("design-offset-nan", f"urdf {D} -o out", "bbcpd.toml", "layout.pan_offset_m", edits=design_edit("pan_offset_m = 0.064", "pan_offset_m = nan")),
    C("design-offset-negative", f"urdf {D} -o out", "bbcpd.toml", "layout.pan_offset_m", edits=design_edit("pan_offset_m = 0.064", "pan_offset_m = -0.064")),
    C("design-offset-inf", f"urdf {D} -o out", "bbcpd.toml", "layout.pan_offset_m", edits=design_edit("pan_offset_m = 0.064", "pan_offset_m = inf")),
    C("design-offset-huge-int", f"urdf {D} -o out", "bbcpd.toml", "layout.pan_offset_m", edits=design_edit("pan_offset_m = 0.064", "pan_offset_m = 1" + "0" * 18)),
    C("design-range-reversed", f"urdf {D} -o out", "bbcpd.toml", "joints.tilt.range_deg", edits=design_edit("range_deg = [-100.0, 100.0]", "range_deg = [100.0, -100.0]")),
    C("design-range-three", f"urdf {D} -o out", "bbcpd.toml", "joints.tilt.range_deg", edits=design_edit("range_deg = [-100.0, 100.0]", "range_deg = [-100.0, 0.0, 100.0]")),
    C("design-range-beyond-servo", f"urdf {D} -o out", "bbcpd.toml", "joints.tilt.range_deg", edits=design_edit("range_deg = [-100.0, 100.0]", "range_deg = [-200.0, 100.0]")),
    C("design-unknown-joint", f"urdf {D} -o out", "bbcpd.toml", "joints.neck", edits=design_edit("[joints.tilt]", "[joints.neck]\nrange_deg = [-1.0, 1.0]\n\n[joints.tilt]")),
    C("design-principle", f"urdf {D} -o out", "bbcpd.toml", "assembly.principle", edits=design_edit('principle = "center_symmetric"', 'principle = "sideways"')),
    C("design-layout-table", f"urdf {D} -o out", "bbcpd.toml", "layout", edits=design_edit("[layout]", "layout = 3\n[layout_]")),
    C("design-is-catalogue", f"urdf {CAT} -o out", "catalogue.toml", "catalogue"),
    C("design-same-name", f"urdf {D} studies/designs/low_cog.toml -o out", "low_cog.toml", "name",
      edits={"studies/designs/low_cog.toml": ('name = "low_cog"', 'name = "bbcpd"')}),
    C("design-output-is-file", f"urdf {D} -o {D}", "bbcpd.toml", "cannot write"),
    # ------------------------------------------------------------------ catalogue
    C("catalogue-mass-negative", f"urdf {D} -o out", "catalogue.toml", "camera.mass_kg", edits={CAT: ("mass_kg = 0.10", "mass_kg = -0.1")}),
    C("catalogue-mass-zero", f"urdf {D} -o out", "catalogue.toml", "camera.mass_kg", edits={CAT: ("mass_kg = 0.10", "mass_kg = 0.0")}),
    C("catalogue-mass-400-digits", f"urdf {D} -o out", "catalogue.toml", "camera.mass_kg", edits={CAT: ("mass_kg = 0.10", "mass_kg = " + "9" * 400)}),
    C("catalogue-mass-over-solid", f"urdf {D} -o out", "catalogue.toml", "pose_module.mass_kg", edits={CAT: ("mass_kg = 1.009", "mass_kg = 1.3")}),
    C("catalogue-size-two", f"urdf {D} -o out", "catalogue.toml", "camera.size_m", edits={CAT: ("size_m = [0.045, 0.040, 0.040]", "size_m = [0.045, 0.040]")}),
    C("catalogue-size-negative", f"urdf {D} -o out", "catalogue.toml", "camera.size_m", edits={CAT: ("size_m = [0.045, 0.040, 0.040]", "size_m = [0.045, -0.040, 0.040]")}),
    C("catalogue-density-zero", f"urdf {D} -o out", "catalogue.toml", "camera.density_kg_m3",
      edits={CAT: ("density_kg_m3 = 2700.0                 # aluminium housing", "density_kg_m3 = 0.0 # aluminium housing")}),
    C("catalogue-unknown-part", f"urdf {D} -o out", "catalogue.toml", "wheel", edits={CAT: ("[camera]", "[wheel]\nmass_kg = 1.0\n\n[camera]")}),
    C("catalogue-unknown-field", f"urdf {D} -o out", "catalogue.toml", "camera.colour", edits={CAT: ("mass_kg = 0.10", "mass_kg = 0.10\ncolour = 2")}),
    C("catalogue-missing-camera", f"urdf {D} -o out", "catalogue.toml", "camera", edits={CAT: ("[camera]", "[camera_]")}),
    C("catalogue-counts-float", f"urdf {D} -o out", "catalogue.toml", "servo.encoder_counts",
      edits={CAT: ("encoder_counts = 16384                 # 14 bits: 360/16384 = 0.022 deg, the paper's tolerance band\nsource = \"assumed: no",
                   "encoder_counts = 16384.5\nsource = \"assumed: no")}),
    C("catalogue-frame-bar", f"urdf {D} -o out", "catalogue.toml", "transmission_frame.bar_thickness_m",
      edits={CAT: ("bar_thickness_m = 0.010", "bar_thickness_m = 0.5")}),
    # ------------------------------------------------------------------ torque: flags and foreign URDFs
    C("urdf-negative-mass", "torque --urdf pt.urdf --joints tilt", "pt.urdf", "head", "mass",
      edits={"pt.urdf": URDF.format(mass="-1", ixx="0.002", axis="0 1 0")}),
    C("urdf-zero-mass", "torque --urdf pt.urdf --joints tilt", "pt.urdf", "head", "mass",
      edits={"pt.urdf": URDF.format(mass="0", ixx="0.002", axis="0 1 0")}),
    C("urdf-nan-inertia", "torque --urdf pt.urdf --joints tilt", "pt.urdf", "head", "ixx",
      edits={"pt.urdf": URDF.format(mass="0.5", ixx="nan", axis="0 1 0")}),
    C("urdf-triangle", "torque --urdf pt.urdf --joints tilt", "pt.urdf", "head", "inertia",
      edits={"pt.urdf": URDF.format(mass="0.5", ixx="0.01", axis="0 1 0")}),
    C("urdf-zero-axis", "torque --urdf pt.urdf --joints tilt", "pt.urdf", "tilt", "axis",
      edits={"pt.urdf": URDF.format(mass="0.5", ixx="0.002", axis="0 0 0")}),
    C("urdf-not-xml", "torque --urdf pt.urdf --joints tilt", "pt.urdf", edits={"pt.urdf": "<robot name='x'><link"}),
    C("urdf-not-a-robot", "torque --urdf pt.urdf --joints tilt", "pt.urdf", edits={"pt.urdf": "<html><body>hello</body></html>"}),
    C("urdf-missing", "torque --urdf nope.urdf --joints tilt", "nope.urdf", "not found"),
    C("urdf-unknown-joint", "torque --urdf pt.urdf --joints neck", "--joints", "neck",
      edits={"pt.urdf": URDF.format(mass="0.5", ixx="0.002", axis="0 1 0")}),
    C("torque-design-unknown-joint", f"torque --design {D} --joints neck", "--joints", "neck"),
    C("torque-design-unknown-lock", f"torque --design {D} --lock neck=10", "--lock", "neck"),
    C("torque-lock-nan", f"torque --design {D} --lock left_pan=nan", "--lock", "left_pan"),
    C("torque-lock-studied", "torque --urdf pt.urdf --joints tilt --lock tilt=10", "--lock", "tilt",
      edits={"pt.urdf": URDF.format(mass="0.5", ixx="0.002", axis="0 1 0")}),
    C("torque-drive-unknown", f"torque --design {D} --drive neck", "--drive", "neck"),
    C("torque-end-inf", f"torque --design {D} --end-deg inf", "--end-deg"),
    C("torque-end-nan", f"torque --design {D} --end-deg nan", "--end-deg"),
    C("torque-end-beyond-range", f"torque --design {D} --end-deg 170", "--end-deg", "tilt"),
    C("torque-speed-zero", f"torque --design {D} --speed-deg-s 0", "--speed-deg-s"),
    C("torque-speed-negative", f"torque --design {D} --speed-deg-s -60", "--speed-deg-s"),
    C("torque-accel-time-negative", f"torque --design {D} --accel-time-s -1", "--accel-time-s"),
    C("torque-readout-nan", f"torque --design {D} --readout-deg nan", "--readout-deg"),
    C("torque-two-models", f"torque --design {D} --urdf pt.urdf --joints tilt", "--urdf", "--design",
      edits={"pt.urdf": URDF.format(mass="0.5", ixx="0.002", axis="0 1 0")}),
    C("torque-no-model", "torque --joints tilt", "--urdf"),
    C("torque-csv-missing-flag", f"torque --design {D} --profile csv", "--csv"),
    C("torque-csv-missing-file", f"torque --design {D} --profile csv --csv nope.csv", "nope.csv"),
    C("torque-csv-no-time", f"torque --design {D} --profile csv --csv p.csv", "p.csv", "t_s",
      edits={"p.csv": "time,tilt_deg\n0,0\n1,10\n"}),
    C("torque-csv-time-backwards", f"torque --design {D} --profile csv --csv p.csv", "p.csv", "t_s",
      edits={"p.csv": "t_s,tilt_deg\n0,0\n1,10\n0.5,20\n"}),
    C("torque-csv-text-cell", f"torque --design {D} --profile csv --csv p.csv", "p.csv", "tilt_deg",
      edits={"p.csv": "t_s,tilt_deg\n0,0\n0.1,ten\n0.2,20\n0.3,30\n0.4,40\n"}),
    C("torque-csv-nan-cell", f"torque --design {D} --profile csv --csv p.csv", "p.csv", "tilt_deg",
      edits={"p.csv": "t_s,tilt_deg\n0,0\n0.1,nan\n0.2,20\n0.3,30\n0.4,40\n"}),
    C("torque-csv-unknown-joint", f"torque --design {D} --profile csv --csv p.csv", "p.csv", "neck",
      edits={"p.csv": "t_s,tilt_deg,neck_deg\n0,0,0\n0.1,1,1\n0.2,2,2\n"}),
    C("torque-csv-not-utf8", f"torque --design {D} --profile csv --csv p.csv", "p.csv", "UTF-8", edits={"p.csv": b"t_s,tilt_deg\n0,\xff\n"}),
    C("export-id-clashes-with-a-default", f"export t.json --design {D} -o fw.json --ids tilt=1", "--ids", "left_pan", edits={"t.json": _tuning()}),
    C("export-tuning-folder", f"export studies --design {D} -o fw.json", "studies", "folder"),
    C("export-tuning-nan", f"export t.json --design {D} -o fw.json", "t.json", "NaN", edits={"t.json": _tuning().replace('"Kp": 20.0', '"Kp": NaN', 1)}),
    C("torque-erd-missing", "torque --example-robot-data nope/urdf/nope.urdf --joints a", "--example-robot-data", "nope"),
    C("torque-on-pid-study", f"torque {PID}", "pid.toml", "kind", "tune"),
    C("torque-on-envelope-study", f"torque {ENV}", "envelope.toml", "kind", "envelope"),
    C("torque-on-identify-study", f"torque {ID}", "identify_synthetic.toml", "kind"),
    C("torque-study-and-flags", f"torque {TQ} --design {D}", "--design", "romeo_head.toml"),
    C("torque-study-profile-joint", f"torque {TQ}", "romeo_head.toml", "profile.joint", edits={TQ: ('kind = "trapezoid"\njoint = "NeckPitch"', 'kind = "trapezoid"\njoint = "Neck"')}),
    C("torque-study-model-both", f"torque {TQ}", "romeo_head.toml", "model",
      edits={TQ: ('example_robot_data = "romeo_description/urdf/romeo.urdf"', 'example_robot_data = "romeo_description/urdf/romeo.urdf"\ndesign = "designs/bbcpd.toml"')}),
    C("torque-partial-figure", f"torque {FIG} --json r.json --figure {D}/f.png", "f.png", "cannot write"),
    C("torque-json-is-folder", f"torque --design {D} --json studies", "studies", "cannot write"),
    # ------------------------------------------------------------------ fig12 study
    C("fig12-unit", f"torque {FIG}", "fig12.toml", "paper.unit", edits={FIG: ('unit = "N·mm"', 'unit = "furlong"')}),
    C("fig12-fit-path", f"torque {FIG}", "fig12.toml", "fit.parameters[0].path",
      edits={FIG: ('path = "catalogue.transmission_frame.mass_kg"', 'path = "catalogue.transmission_frame.colour"')}),
    C("fig12-fit-bounds", f"torque {FIG}", "fig12.toml", "fit.parameters[0]",
      edits={FIG: ("start = 0.8, lower = 0.05, upper = 0.97", "start = 0.8, lower = 0.97, upper = 0.05")}),
    C("fig12-tolerance-negative", f"torque {FIG}", "fig12.toml", "fit.tolerance", edits={FIG: ("tolerance = 0.02", "tolerance = -0.02")}),
    C("fig12-design-missing", f"torque {FIG}", "nope.toml", edits={FIG: ('"designs/low_cog.toml"', '"designs/nope.toml"')}),
    # ------------------------------------------------------------------ pid study
    C("pid-kind", f"tune {PID}", "pid.toml", "kind", edits={PID: ('kind = "pid"', 'kind = "pidd"')}),
    C("pid-on-torque-study", f"tune {TQ}", "romeo_head.toml", "kind", "torque"),
    C("pid-band-negative", f"tune {PID}", "pid.toml", "spec.band_deg", edits={PID: ("band_deg = 0.022", "band_deg = -0.022")}),
    C("pid-amplitude-zero", f"tune {PID}", "pid.toml", "spec.amplitude_deg", edits={PID: ("amplitude_deg = 20.0", "amplitude_deg = 0.0")}),
    C("pid-hold-longer", f"tune {PID}", "pid.toml", "spec.hold_s", edits={PID: ("hold_s = 0.3", "hold_s = 3.0")}),
    C("pid-unknown-servo", f"tune {PID}", "pid.toml", "servos.neck", edits={PID: ('tilt = "servos/ht_s_4315.toml"\n', 'tilt = "servos/ht_s_4315.toml"\nneck = "servos/ht_s_4315.toml"\n')}),
    C("pid-servo-file-missing", f"tune {PID}", "nope.toml", edits={PID: ('tilt = "servos/ht_s_4315.toml"', 'tilt = "servos/nope.toml"')}),
    C("pid-popsize-zero", f"tune {PID}", "pid.toml", "optimizer.popsize", edits={PID: ("popsize = 10", "popsize = 0")}),
    C("pid-posture-joint", f"tune {PID}", "pid.toml", "spec.postures_deg", edits={PID: ("postures_deg = { tilt", "postures_deg = { neck")}),
    C("pid-paper-gain-text", f"tune {PID}", "pid.toml", "paper_gains.tilt.Kp", edits={PID: ("tilt = { Kp = 0.60", 'tilt = { Kp = "fast"')}),
    C("pid-partial-json", f"tune {PID} --json {D}/t.json", "t.json", "cannot write"),
    # ------------------------------------------------------------------ servo model files
    C("model-resistance-negative", f"servo logs --model {SM} --design {D} -o logs", "ht_s_4315.toml", "parameters.resistance_ohm",
      edits={SM: ("resistance_ohm = { value = 4.6", "resistance_ohm = { value = -4.6")}),
    C("model-no-source", f"servo logs --model {SM} --design {D} -o logs", "ht_s_4315.toml", "parameters.gear_ratio",
      edits={SM: ('gear_ratio = { value = 345.0, source = "assumed: typical 1:345 spur train of 40-mm bus servos" }', "gear_ratio = { value = 345.0 }")}),
    C("model-unknown-parameter", f"servo logs --model {SM} --design {D} -o logs", "ht_s_4315.toml", "parameters.warp",
      edits={SM: ("[parameters]", '[parameters]\nwarp = { value = 1.0, source = "x" }')}),
    C("model-static-below-coulomb", f"servo logs --model {SM} --design {D} -o logs", "ht_s_4315.toml", "static_friction_Nm",
      edits={SM: ("static_friction_Nm = { value = 0.05", "static_friction_Nm = { value = 0.01")}),
    C("model-counts-zero", f"servo logs --model {SM} --design {D} -o logs", "ht_s_4315.toml", "parameters.encoder_counts",
      edits={SM: ("encoder_counts = { value = 16384", "encoder_counts = { value = 0")}),
    C("model-register-bits", f"servo logs --model {SM} --design {D} -o logs", "ht_s_4315.toml", "firmware.register_bits",
      edits={SM: ("register_bits = 16", "register_bits = 7")}),
    C("model-rating-negative", f"servo logs --model {SM} --design {D} -o logs", "ht_s_4315.toml", "ratings.rated_torque_Nm",
      edits={SM: ("rated_torque_Nm = { value = 1.4", "rated_torque_Nm = { value = -1.4")}),
    C("model-register-map-missing", f"servo emulate --pty --model {SM} --design {D} --duration-s 0.1", "nope.toml",
      edits={SM: ('register_map = "registers_sms_sts.toml"', 'register_map = "nope.toml"')}),
    # ------------------------------------------------------------------ register maps
    C("map-size-three", f"servo emulate --pty --model {SM} --design {D} --duration-s 0.1", "registers_sms_sts.toml", "registers.id.size",
      edits={RM: ("address = 5\nsize = 1", "address = 5\nsize = 3")}),
    C("map-overlap", f"servo emulate --pty --model {SM} --design {D} --duration-s 0.1", "registers_sms_sts.toml", "baud_rate",
      edits={RM: ("address = 6\nsize = 1", "address = 5\nsize = 1")}),
    C("map-missing-required", f"servo emulate --pty --model {SM} --design {D} --duration-s 0.1", "registers_sms_sts.toml", "id",
      edits={RM: ("[registers.id]", "[registers.idx]")}),
    C("map-area", f"servo emulate --pty --model {SM} --design {D} --duration-s 0.1", "registers_sms_sts.toml", "registers.id.area",
      edits={RM: ('size = 1\narea = "eeprom"\naccess = "rw"\nsigned = false\nmin = 0\nmax = 253', 'size = 1\narea = "flash"\naccess = "rw"\nsigned = false\nmin = 0\nmax = 253')}),
    # ------------------------------------------------------------------ step logs (servo identify)
    C("log-missing", f"servo identify nope.csv --nominal {SM}", "nope.csv", "not found"),
    C("log-no-kp", f"servo identify l.csv --nominal {SM}", "l.csv", "kp", edits={"l.csv": _log(header="# note = nothing")}),
    C("log-kp-text", f"servo identify l.csv --nominal {SM}", "l.csv", "kp", edits={"l.csv": _log(header="# kp = fast")}),
    C("log-kp-negative", f"servo identify l.csv --nominal {SM}", "l.csv", "kp", edits={"l.csv": _log(header="# kp = -40")}),
    C("log-text-cell", f"servo identify l.csv --nominal {SM}", "l.csv", "position_deg", edits={"l.csv": _log(rows="0,0,0\n0.001,5,x\n0.002,5,5\n")}),
    C("log-nan-cell", f"servo identify l.csv --nominal {SM}", "l.csv", "position_deg", edits={"l.csv": _log(rows="0,0,0\n0.001,5,nan\n0.002,5,5\n")}),
    C("log-ragged", f"servo identify l.csv --nominal {SM}", "l.csv", "line", edits={"l.csv": _log(rows="0,0,0\n0.001,5\n0.002,5,5\n")}),
    C("log-time-backwards", f"servo identify l.csv --nominal {SM}", "l.csv", "t_s", edits={"l.csv": _log(rows="0,0,0\n0.002,5,1\n0.001,5,5\n")}),
    C("log-no-rows", f"servo identify l.csv --nominal {SM}", "l.csv", edits={"l.csv": _log(rows=" ")}),
    C("log-not-utf8", f"servo identify l.csv --nominal {SM}", "l.csv", "UTF-8", edits={"l.csv": b"# kp = 4\xff\n"}),
    C("log-no-position", f"servo identify l.csv --nominal {SM}", "l.csv", "position", edits={"l.csv": _log().replace("t_s,command_deg,position_deg", "t_s,command_deg,where")}),
    C("log-holdout-missing", f"servo identify l.csv --nominal {SM} --holdout nope.csv", "nope.csv", edits={"l.csv": _log()}),
    C("log-partial-output", f"servo identify l.csv --nominal {SM} --json j.json -o {D}/m.toml", "m.toml", "cannot write", edits={"l.csv": _log()}),
    # ------------------------------------------------------------------ identify study
    C("identify-gains-negative", "report --studies studies --report rep", "identify_synthetic.toml", "logs.gains",
      edits={ID: ("gains = [40.0, 5.0, 0.5]", "gains = [-40.0, 5.0, 0.5]")}),
    C("identify-noise-negative", "report --studies studies --report rep", "identify_synthetic.toml", "logs.noise_counts",
      edits={ID: ("noise_counts = 0.3", "noise_counts = -0.3")}),
    C("identify-tolerance-negative", "report --studies studies --report rep", "identify_synthetic.toml", "tolerance",
      edits={ID: ("tolerance = 0.05", "tolerance = -0.05")}),
    C("identify-truth-unknown", "report --studies studies --report rep", "identify_synthetic.toml", "truth.scale.warp",
      edits={ID: ("scale = { torque_constant_Nm_A = 1.08", "scale = { warp = 2.0, torque_constant_Nm_A = 1.08")}),
    C("identify-joint", "report --studies studies --report rep", "identify_synthetic.toml", "joint",
      edits={ID: ('joint = "tilt"', 'joint = "neck"')}),
    # ------------------------------------------------------------------ gaze study
    C("gaze-rotation-length", f"gaze {GZ} --json g.json", "gaze.toml", "errors.left_camera_rotation_deg",
      edits={GZ: ("left_camera_rotation_deg = [-3.12, 0.89, 2.33]", "left_camera_rotation_deg = [-3.12, 0.89]")}),
    C("gaze-rotation-too-big", f"gaze {GZ} --json g.json", "gaze.toml", "errors.right_camera_rotation_deg", "15 deg",
      edits={GZ: ("right_camera_rotation_deg = [-1.56, 1.45, -3.42]", "right_camera_rotation_deg = [-1.56, 40.0, -3.42]")}),
    C("gaze-offset-text", f"gaze {GZ} --json g.json", "gaze.toml", "errors.left_camera_offset_mm[1]",
      edits={GZ: ("left_camera_offset_mm = [15.11, -20.42, 16.27]", 'left_camera_offset_mm = [15.11, "far", 16.27]')}),
    C("gaze-zero-unknown-joint", f"gaze {GZ} --json g.json", "gaze.toml", "errors.servo_zero_deg.neck",
      edits={GZ: ("servo_zero_deg = { tilt = 8.5", "servo_zero_deg = { neck = 1.0, tilt = 8.5")}),
    C("gaze-zero-too-big", f"gaze {GZ} --json g.json", "gaze.toml", "errors.servo_zero_deg.left_pan", "40 deg",
      edits={GZ: ("left_pan = 26.2", "left_pan = 75.0")}),
    C("gaze-errors-unknown", f"gaze {GZ} --json g.json", "gaze.toml", "errors.wobble", edits={GZ: ("seed = 1", "seed = 1\nwobble = 2")}),
    C("gaze-design-missing", f"gaze {GZ} --json g.json", "gaze.toml", "design", edits={GZ: ('design = "designs/bbcpd.toml"', 'design = "designs/nope.toml"')}),
    C("gaze-noise-negative", f"gaze {GZ} --json g.json", "gaze.toml", "camera.noise_std", edits={GZ: ("noise_std = 1.0", "noise_std = -1.0")}),
    C("gaze-trials-zero", f"gaze {GZ} --json g.json", "gaze.toml", "gaze.trials", edits={GZ: ("trials = 6", "trials = 0")}),
    C("gaze-scenes-flag", f"gaze {GZ} --json g.json --scenes 0", "--scenes"),
    C("gaze-of-another-kind", f"gaze {PID} --json g.json", "pid.toml", "kind"),
    # ------------------------------------------------------------------ calibration images (manifest)
    images_case("images-missing", "manifest.toml", "pose[2].image", "not found", old='image = "l1.png"', new='image = "l9.png"'),
    images_case("images-wrong-size", "manifest.toml", "pose[1].image", "320 x 240", files={"cal/r0.png": _png(320, 240)}),
    images_case("images-board-not-found", "manifest.toml", "pose[0].image", "checkerboard"),
    images_case("images-not-an-image", "manifest.toml", "zero[0].image", "not an image", files={"cal/zl.png": b"not a png"}),
    images_case("images-suffix", "manifest.toml", "pose[0].image", "PNG or JPG", old='image = "l0.png"', new='image = "l0.bmp"'),
    images_case("images-no-initial-view", "manifest.toml", "pose", "initial position", old="{ tilt = 0.0, right_pan = 0.0 }",
                new="{ tilt = 5.0, right_pan = 0.0 }"),
    images_case("images-no-zero-view", "manifest.toml", "zero", "right", old='camera = "right"\nimage = "zr.png"', new='camera = "left"\nimage = "zr.png"'),
    images_case("images-unknown-camera", "manifest.toml", "pose[0].camera", old='camera = "left"', new='camera = "middle"'),
    images_case("images-unknown-joint", "manifest.toml", "pose[2].joints_deg.neck", old="{ tilt = 5.0,", new="{ neck = 5.0, tilt = 5.0,"),
    images_case("images-joint-range", "manifest.toml", "pose[2].joints_deg.tilt", "90 deg", old="{ tilt = 5.0,", new="{ tilt = 500.0,"),
    images_case("images-upright-text", "manifest.toml", "images_upright", old='design = "../', new='images_upright = "yes"\ndesign = "../'),
    images_case("images-board-rows", "manifest.toml", "board.rows", old="[[pose]]", new="[board]\nrows = 1\n\n[[pose]]"),
    images_case("images-scenes-flag", "--scenes", argv=f"gaze {MF} --json c.json --scenes 3"),
    # ------------------------------------------------------------------ finite but absurd values (the issue's findings)
    C("absurd-gaze-depth", f"gaze {GZ} --json g.json", "gaze.toml", "gaze.depth_m[1]", "0.3..300 m",
      edits={GZ: ("template_px = 30", "template_px = 30\ndepth_m = [0.8, 1e300]")}),
    images_case("absurd-board-square", "manifest.toml", "board.square_mm", "1..200 mm", old="[[pose]]",
                new="[board]\nsquare_mm = 1e300\n\n[[pose]]"),
    C("absurd-og-duration-envelope", f"envelope {ENV}", "envelope.toml", "motions.optimal_gaze_shift.duration_s", "s",
      edits={ENV: ("duration_s = 0.8 ", "duration_s = 1e300 ")}),
    C("absurd-og-duration-sweep", f"sweep {SW} -o s.csv", "sweep.toml", "motions.fig12.duration_s",
      edits={SW: ('kind = "ramp_cruise"\njoint = "tilt"\nspeed_deg_s = 60.0\naccel_time_s = 0.5\nend_deg = 90.0',
                  'kind = "optimal_gaze"\nfrom_m = [0.8, 0.7, 0.78]\nto_m = [0.8, -0.7, -0.14]\nduration_s = 1e300')}),
    C("absurd-og-shift-D", f"optimal-gaze {OG} --json o.json", "optimal_gaze.toml", "shifts.example_2.D[0]", "eye separations",
      edits={OG: ("D = [5.7, -0.5, 2.3]", "D = [1e12, -0.5, 2.3]")}),
    C("absurd-log-position", f"servo identify l.csv --nominal {SM}", "l.csv", "position_deg", "sample 3",
      edits={"l.csv": _log(rows="0,0,0\n0.001,5,1\n0.002,5,1e300\n" + "\n".join(f"{k * 0.001:.6f},5,5" for k in range(3, 200)))}),
    C("absurd-gaze-noise", f"gaze {GZ} --json g.json", "gaze.toml", "camera.noise_std", "grey levels",
      edits={GZ: ("noise_std = 1.0", "noise_std = 1e300")}),
    C("absurd-og-to-far", f"envelope {ENV}", "envelope.toml", "motions.optimal_gaze_shift.to_m[0]", "m",
      edits={ENV: ("to_m = [0.8, -0.7, -0.14]", "to_m = [1e9, -0.7, -0.14]")}),
    images_case("images-joints-missing", "manifest.toml", "pose[1].joints_deg", "missing",
                old='image = "r0.png"\njoints_deg = { tilt = 0.0, right_pan = 0.0 }\n', new='image = "r0.png"\n'),
    images_case("images-joint-of-its-camera-missing", "manifest.toml", "zero[0].joints_deg.tilt", "missing",
                old="{ tilt = 10.0, left_pan = 0.0 }", new="{ left_pan = 0.0 }"),
    C("gaze-not-adjusted-alone", f"gaze {GZ} --json g.json --not-adjusted", "--not-adjusted"),
    # ------------------------------------------------------------------ optimal_gaze profile (design motions)
    C("profile-og-no-cameras", f"torque {TQ} --json t.json", "romeo_head.toml", "profile.kind", "left_camera_optical",
      edits={TQ: ('kind = "trapezoid"\njoint = "NeckPitch"\nstart_deg = -20.0\nend_deg = 40.0\nspeed_deg_s = 60.0\naccel_deg_s2 = 240.0',
                  'kind = "optimal_gaze"\nfrom_m = [1.0, 0.2, 0.5]\nto_m = [1.0, -0.2, 0.5]')}),
    C("profile-og-same-point", f"envelope {ENV}", "envelope.toml", "motions.optimal_gaze_shift.to_m",
      edits={ENV: ("to_m = [0.8, -0.7, -0.14]", "to_m = [0.8, 0.7, 0.78]")}),
    C("profile-og-behind", f"envelope {ENV}", "envelope.toml", "motions.optimal_gaze_shift.from_m", "ahead",
      edits={ENV: ("from_m = [0.8, 0.7, 0.78]", "from_m = [-0.8, 0.7, 0.78]")}),
    C("profile-og-duration", f"envelope {ENV}", "envelope.toml", "motions.optimal_gaze_shift.duration_s",
      edits={ENV: ("duration_s = 0.8 ", "duration_s = -0.8 ")}),
    C("profile-og-point-short", f"envelope {ENV}", "envelope.toml", "motions.optimal_gaze_shift.to_m",
      edits={ENV: ("to_m = [0.8, -0.7, -0.14]", "to_m = [0.8, -0.7]")}),
    # ------------------------------------------------------------------ optimal gaze study
    C("og-D-equals-C", f"optimal-gaze {OG} --json o.json", "optimal_gaze.toml", "shifts.example_2.D", "same point",
      edits={OG: ("D = [5.7, -0.5, 2.3]", "D = [1.0, 2.0, 1.0]")}),
    C("og-D-below-the-eyes", f"optimal-gaze {OG} --json o.json", "optimal_gaze.toml", "shifts.example_3.D", "above the eyes",
      edits={OG: ("D = [6.0, 0.0, 4.0]", "D = [-1.0, 0.0, 4.0]")}),
    C("og-D-short", f"optimal-gaze {OG} --json o.json", "optimal_gaze.toml", "shifts.example_3.D",
      edits={OG: ("D = [6.0, 0.0, 4.0]", "D = [6.0, 0.0]")}),
    C("og-shift-unknown-field", f"optimal-gaze {OG} --json o.json", "optimal_gaze.toml", "shifts.example_2.wobble",
      edits={OG: ("D = [5.7, -0.5, 2.3]", "D = [5.7, -0.5, 2.3]\nwobble = 1")}),
    C("og-lut-inverted", f"optimal-gaze {OG} --json o.json", "optimal_gaze.toml", "lut.upper",
      edits={OG: ("upper = [7.0, 1.0, 4.0]", "upper = [4.0, 1.0, 4.0]")}),
    C("og-lut-too-fine", f"optimal-gaze {OG} --json o.json", "optimal_gaze.toml", "lut.edge", "512",
      edits={OG: ("edge = 2.0", "edge = 0.05")}),
    C("og-refine-negative", f"optimal-gaze {OG} --json o.json", "optimal_gaze.toml", "lut.refine[1]",
      edits={OG: ("refine = [1.0, 0.5]", "refine = [1.0, -0.5]")}),
    C("og-no-shifts", f"optimal-gaze {OG} --json o.json", "optimal_gaze.toml", "shifts",
      edits={OG: "schema_version = 1\nkind = \"optimal_gaze\"\n[shifts]\n[lut]\nC = [1.0, 2.0, 1.0]\n"}),
    C("og-of-another-kind", f"optimal-gaze {GZ} --json o.json", "gaze.toml", "kind"),
    C("og-workers-zero", f"optimal-gaze {OG} --json o.json --workers 0", "--workers"),
    C("envelope-gaze-calibrated", f"envelope {ENV}", "envelope.toml", "requirements.gaze_error.calibrated",
      edits={ENV: ("calibrated = true", 'calibrated = "yes"')}),
    C("envelope-gaze-tolerance", f"envelope {ENV}", "envelope.toml", "tolerances.camera_rotation_deg",
      edits={ENV: ("camera_rotation_deg = 3.5", "camera_rotation_deg = 30.0")}),
    # ------------------------------------------------------------------ tuning JSON (export)
    C("export-list", f"export t.json --design {D} -o fw.json", "t.json", edits={"t.json": "[1, 2]"}),
    C("export-kp-text", f"export t.json --design {D} -o fw.json", "t.json", "servos.tilt.Kp", edits={"t.json": _tuning(Kp="fast")}),
    C("export-kp-missing", f"export t.json --design {D} -o fw.json", "t.json", "servos.tilt", "Kp", edits={"t.json": _tuning(Kp=None)}),
    C("export-kp-negative", f"export t.json --design {D} -o fw.json", "t.json", "servos.tilt.Kp", edits={"t.json": _tuning(Kp=-1.0)}),
    C("export-servo-number", f"export t.json --design {D} -o fw.json", "t.json", "servos.tilt",
      edits={"t.json": json.dumps({"schema_version": 1, "design": "bbcpd", "servos": {"left_pan": 1, "tilt": 2, "right_pan": 3}})}),
    C("export-model-missing", f"export t.json --design {D} -o fw.json", "t.json", "servos.tilt.servo_model", edits={"t.json": _tuning(servo_model="nope.toml")}),
    C("export-not-json", f"export t.json --design {D} -o fw.json", "t.json", "JSON", edits={"t.json": "{kp: 1"}),
    C("export-schema-version", f"export t.json --design {D} -o fw.json", "t.json", "schema_version",
      edits={"t.json": _tuning().replace('"schema_version": 1', '"schema_version": 7')}),
    C("export-wrong-design", "export t.json --design studies/designs/low_cog.toml -o fw.json", "t.json", "design", edits={"t.json": _tuning()}),
    C("export-id-range", f"export t.json --design {D} -o fw.json --ids tilt=999", "--ids", "tilt", edits={"t.json": _tuning()}),
    C("export-id-unknown-joint", f"export t.json --design {D} -o fw.json --ids neck=4", "--ids", "neck", edits={"t.json": _tuning()}),
    C("export-id-duplicate", f"export t.json --design {D} -o fw.json --ids left_pan=1,tilt=1,right_pan=3", "--ids", "tilt", edits={"t.json": _tuning()}),
    C("export-baud", f"export t.json --design {D} -o fw.json --baud 12345", "--baud", edits={"t.json": _tuning()}),
    C("export-port-missing", f"export t.json --design {D} -o fw.json --port /dev/nonexistent-port", "--port", edits={"t.json": _tuning()}),
    C("export-no-output", f"export t.json --design {D}", "-o", edits={"t.json": _tuning()}),
    # ------------------------------------------------------------------ an output onto the command's own input
    C("io-export-o-is-its-tuning", f"export t.json --design {D} -o t.json", "command line", "-o", "is an input of this command",
      edits={"t.json": _tuning()}),
    C("io-export-o-is-its-design", f"export t.json --design {D} -o {D}", "command line", "-o", "is an input of this command",
      edits={"t.json": _tuning()}),
    C("io-torque-json-is-its-csv", f"torque --design {D} --profile csv --csv p.csv --json p.csv", "command line", "--json",
      "is an input of this command", edits={"p.csv": "t_s,tilt_deg\n0,0\n0.1,10\n0.2,20\n0.3,30\n0.4,40\n"}),
    C("io-identify-o-is-its-nominal", f"servo identify l.csv --nominal {SM} -o {SM}", "command line", "-o", "is an input of this command",
      edits={"l.csv": _log()}),
    C("io-identify-json-is-its-log", f"servo identify l.csv --nominal {SM} --json l.csv", "--json", "is an input of this command",
      edits={"l.csv": _log()}),
    C("io-torque-figure-dir-onto-its-csv", "torque --design studies/designs/bbcpd.toml --profile csv --csv studies/designs/bbcpd_torque.png "
      "--figure-dir studies/designs", "bbcpd_torque.png", "is an input of this command",
      edits={"studies/designs/bbcpd_torque.png": "t_s,tilt_deg\n0,0\n0.1,10\n0.2,20\n0.3,30\n0.4,40\n"}),
    # ------------------------------------------------------------------ profile CSVs and step logs: strict syntax
    C("torque-csv-joint-twice", f"torque --design {D} --profile csv --csv p.csv", "p.csv", "tilt_deg", "tilt_rad", "twice",
      edits={"p.csv": "t_s,tilt_deg,tilt_rad\n0,0,0\n0.1,45,0\n0.2,90,0\n"}),
    C("torque-csv-underscore-number", f"torque --design {D} --profile csv --csv p.csv", "p.csv", "tilt_deg", "sample 2", "1_0",
      edits={"p.csv": "t_s,tilt_deg\n0,0\n0.1,1_0\n0.2,20\n"}),
    C("torque-csv-bom-then-bad-time", f"torque --design {D} --profile csv --csv p.csv", "p.csv: t_s:", "increase",
      edits={"p.csv": "\ufefft_s,tilt_deg\n0,0\n1,10\n0.5,20\n2,30\n3,40\n".encode("utf-8")}),
    C("log-meta-twice", f"servo identify l.csv --nominal {SM}", "l.csv", "kp", "twice", edits={"l.csv": _log(header="# kp = 40.0\n# kp = 400.0")}),
    C("log-meta-unknown", f"servo identify l.csv --nominal {SM}", "l.csv", "foo", "unknown", edits={"l.csv": _log(header="# kp = 40.0\n# foo = 1")}),
    C("log-kp-just-beyond", f"servo identify l.csv --nominal {SM}", "l.csv", "kp", "got 1000001", edits={"l.csv": _log(header="# kp = 1000001")}),
    C("log-bom-then-bad-cell", f"servo identify l.csv --nominal {SM}", "l.csv", "position_deg", "sample 2",
      edits={"l.csv": ("\ufeff" + _log(rows="0,0,0\n0.001,5,x\n0.002,5,5\n")).encode("utf-8")}),
    # ------------------------------------------------------------------ flags have their field's range, and name themselves
    C("gaze-scenes-flag-huge", f"gaze {GZ} --json g.json --scenes 10001", "--scenes", "10000"),
    C("torque-trapezoid-accel-too-slow", f"torque --design {D} --profile trapezoid --accel-deg-s2 0.01 --start-deg -720 --end-deg 720",
      "--accel-deg-s2", "600 s"),
    # ------------------------------------------------------------------ optimal gaze: the tiles fit the box; a shift the methods agree on
    C("og-lut-edge-beyond-the-box", f"optimal-gaze {OG} --json o.json", "optimal_gaze.toml", "lut.edge", "fit",
      edits={OG: ("edge = 2.0", "edge = 100.0")}),
    images_case("images-truncated-png", "manifest.toml", "zero[0].image", "not an image", files={"cal/zl.png": _png()[:300]}),
    # ------------------------------------------------------------------ envelope files
    C("envelope-samples-huge", f"envelope {ENV}", "envelope.toml", "tolerances.samples", "memory", edits={ENV: ("samples = 1000", "samples = 1000000000")}),
    C("envelope-samples-negative", f"envelope {ENV}", "envelope.toml", "tolerances.samples", edits={ENV: ("samples = 1000", "samples = -1")}),
    C("envelope-requirement-unknown", f"envelope {ENV}", "envelope.toml", "requirements.beauty", edits={ENV: ("[requirements.total_mass]", "[requirements.beauty]\nmax_kg = 1.0\n\n[requirements.total_mass]")}),
    C("envelope-margin-negative", f"envelope {ENV}", "envelope.toml", "requirements.peak_torque.margin", edits={ENV: ("margin = 0.8                     # at most 80 % of the rated", "margin = -0.8 # at most 80 % of the rated")}),
    C("envelope-mass-tol-negative", f"envelope {ENV}", "envelope.toml", "tolerances.mass_rel", edits={ENV: ("mass_rel = { default = 0.05 }", "mass_rel = { default = -0.05 }")}),
    C("envelope-design-missing", f"envelope {ENV}", "nope.toml", edits={ENV: ('file = "designs/bbcpd.toml"', 'file = "designs/nope.toml"')}),
    C("envelope-servo-unknown", f"envelope {ENV}", "envelope.toml", "designs.bbcpd.servos.tilt", edits={ENV: ('servos = { tilt = "ht_s_4315"', 'servos = { tilt = "ht_s_9999"')}),
    C("envelope-motion-kind", f"envelope {ENV}", "envelope.toml", "motions.fig12.kind", edits={ENV: ('kind = "ramp_cruise"', 'kind = "wobble"')}),
    C("envelope-motion-joint", f"envelope {ENV}", "envelope.toml", "motions.fig12.joint", edits={ENV: ('joint = "tilt"', 'joint = "neck"')}),
    C("envelope-samples-flag-negative", f"envelope {ENV} --samples -1", "--samples"),
    C("envelope-samples-flag-huge", f"envelope {ENV} --samples 2000000000", "--samples", "memory"),
    C("envelope-workers-negative", f"envelope {ENV} --workers -3", "--workers"),
    C("envelope-scheduler-no-port", f"envelope {ENV} --scheduler tcp://127.0.0.1", "--scheduler", "port"),
    C("envelope-scheduler-scheme", f"envelope {ENV} --scheduler http://127.0.0.1:8786", "--scheduler"),
    C("envelope-partial-junit", f"envelope {ENV} --json e.json --junit {D}/e.xml", "e.xml", "cannot write"),
    C("envelope-on-sweep", f"envelope {SW}", "sweep.toml", "kind", "sweep"),
    C("envelope-tuning-missing", f"envelope {ENV}", "nope.toml", edits={ENV: ('tuning = "gains/bbcpd_tuning.json"', 'tuning = "nope.toml"')}),
    C("envelope-tuning-json-bad", f"envelope {ENV}", "t.json", "servos.tilt", edits={ENV: ('tuning = "gains/bbcpd_tuning.json"', 'tuning = "../t.json"'), "t.json": _tuning(Kp="fast")}),
    # ------------------------------------------------------------------ sweep files
    C("sweep-num-huge", f"sweep {SW} -o s.csv", "sweep.toml", "axes", "memory", edits={SW: ("num = 41", "num = 1000000000000")}),
    C("sweep-num-zero", f"sweep {SW} -o s.csv", "sweep.toml", "axes[1].num", edits={SW: ("num = 41", "num = 0")}),
    C("sweep-path-unknown", f"sweep {SW} -o s.csv", "sweep.toml", "axes[1].path", edits={SW: ('path = "catalogue.pose_module.mass_kg"', 'path = "catalogue.pose_module.colour"')}),
    C("sweep-path-text-field", f"sweep {SW} -o s.csv", "sweep.toml", "axes[1].path", edits={SW: ('path = "catalogue.pose_module.mass_kg"', 'path = "catalogue.pose_module.source"')}),
    C("sweep-stop-nan", f"sweep {SW} -o s.csv", "sweep.toml", "axes[1].stop", edits={SW: ("stop = 1.2", "stop = nan")}),
    C("sweep-partial-figure", f"sweep {SW} -o s.csv --figure {D}/f.png", "f.png", "cannot write"),
    C("sweep-on-envelope", f"sweep {ENV}", "envelope.toml", "kind", "envelope"),
    # ------------------------------------------------------------------ emulator, recorder, synthetic logs
    C("emulate-truth-unknown", f"servo emulate --pty --model {SM} --design {D} --truth-scale bogus=2", "--truth-scale", "bogus"),
    C("emulate-truth-negative", f"servo emulate --pty --model {SM} --design {D} --truth-scale resistance_ohm=-1", "--truth-scale", "resistance_ohm"),
    C("emulate-fault-unknown", f"servo emulate --pty --model {SM} --design {D} --faults bogus=0.1", "--faults", "bogus"),
    C("emulate-fault-probability", f"servo emulate --pty --model {SM} --design {D} --faults drop=2", "--faults", "drop"),
    C("emulate-fault-twice", f"servo emulate --pty --model {SM} --design {D} --duration-s 0.5 --faults drop=0.1,drop=0.2",
      "--faults", "drop", "twice"),
    C("torque-lock-twice", f"torque --design {D} --lock left_pan=1,left_pan=2", "--lock", "left_pan", "twice"),
    C("export-firmware-gain-contradicts-si", f"export t.json --design {D} -o fw.json", "t.json", "servos.tilt.firmware.Kp",
      edits={"t.json": _tuning(firmware={"Kp": 5.0, "Ki": 5.0 / 0.5729577951308232, "Kd": 0.05 / 0.5729577951308232})}),
    C("export-firmware-gain-huge", f"export t.json --design {D} -o fw.json", "t.json", "servos.tilt.firmware.Kp",
      edits={"t.json": _tuning(firmware={"Kp": 1e308, "Ki": 5.0 / 0.5729577951308232, "Kd": 0.05 / 0.5729577951308232})}),
    C("export-map-gain-read-only", f"export studies/gains/bbcpd_tuning.json --design {D} -o fw.json", "registers_sms_sts.toml",
      "registers.p_gain.access", edits={RM: ('[registers.p_gain]\naddress = 96\nsize = 2\narea = "eeprom"\naccess = "rw"',
                                             '[registers.p_gain]\naddress = 96\nsize = 2\narea = "eeprom"\naccess = "r"')}),
    C("emulate-ids-range", f"servo emulate --pty --model {SM} --design {D} --ids tilt=999", "--ids", "tilt"),
    C("emulate-ids-joint", f"servo emulate --pty --model {SM} --design {D} --ids neck=1", "--ids", "neck"),
    C("emulate-virtual-dt-negative", f"servo emulate --pty --model {SM} --design {D} --virtual-dt-s -1", "--virtual-dt-s"),
    C("emulate-duration-negative", f"servo emulate --pty --model {SM} --design {D} --duration-s -1", "--duration-s"),
    C("emulate-no-pty", f"servo emulate --model {SM} --design {D}", "--pty"),
    C("emulate-late-s-absurd", f"servo emulate --pty --model {SM} --design {D} --faults late=0.1,late_s=1e9", "--faults", "late_s"),
    C("emulate-duration-absurd", f"servo emulate --pty --model {SM} --design {D} --duration-s 1e12", "--duration-s"),
    C("emulate-virtual-dt-absurd", f"servo emulate --pty --model {SM} --design {D} --virtual-dt-s 1e300", "--virtual-dt-s"),
    C("record-step-absurd", f"servo record --port /dev/nonexistent --id 2 --step 1e300 --model {SM} --design {D} -o r.csv", "--step"),
    C("record-duration-absurd", f"servo record --port /dev/nonexistent --id 2 --duration-s 1e300 --model {SM} --design {D} -o r.csv", "--duration-s"),
    C("recover-not-a-journal", "servo recover --port /dev/nonexistent --journal j.json", "j.json", "journal", edits={"j.json": "[1, 2]"}),
    C("recover-journal-not-json", "servo recover --port /dev/nonexistent --journal j.json", "j.json", "JSON", edits={"j.json": "{"}),
    C("recover-no-port", "servo recover", "--port"),
    C("record-id-range", f"servo record --port /dev/nonexistent --id 300 --model {SM} --design {D} -o r.csv", "--id"),
    C("record-port-missing", f"servo record --port /dev/nonexistent --id 2 --model {SM} --design {D} -o r.csv", "--port"),
    C("record-step-nan", f"servo record --port /dev/nonexistent --id 2 --step nan --model {SM} --design {D} -o r.csv", "--step"),
    C("record-duration-zero", f"servo record --port /dev/nonexistent --id 2 --duration-s 0 --model {SM} --design {D} -o r.csv", "--duration-s"),
    C("record-joint", f"servo record --port /dev/nonexistent --id 2 --joint neck --model {SM} --design {D} -o r.csv", "--joint", "neck"),
    C("logs-amplitude-nan", f"servo logs --model {SM} --design {D} --amplitudes-deg nan -o logs", "--amplitudes-deg"),
    C("logs-amplitude-zero", f"servo logs --model {SM} --design {D} --amplitudes-deg 0 -o logs", "--amplitudes-deg"),
    C("logs-gains-two", f"servo logs --model {SM} --design {D} --gains 1,2 -o logs", "--gains"),
    C("logs-noise-negative", f"servo logs --model {SM} --design {D} --noise-counts -1 -o logs", "--noise-counts"),
    C("logs-joint", f"servo logs --model {SM} --design {D} --joint neck -o logs", "--joint", "neck"),
    C("logs-output-is-file", f"servo logs --model {SM} --design {D} -o {D}", "bbcpd.toml", "cannot write"),
    # ------------------------------------------------------------------ report / run
    C("report-studies-missing", "report --studies nope --report rep", "nope"),
    C("report-studies-empty", "report --studies empty --report rep", "empty", edits={"empty/README": "nothing here"}),
    C("run-non-utf8-design", "run --studies studies --report rep --urdf-dir u", "x.toml", "UTF-8", edits={"studies/designs/x.toml": b"name = \"\xff\"\n"}),
    C("run-same-name", "run --studies studies --report rep --urdf-dir u", "low_cog.toml", "name",
      edits={"studies/designs/low_cog.toml": ('name = "low_cog"', 'name = "bbcpd"')}),
    C("run-unknown-kind", "run --studies studies --report rep --urdf-dir u", "odd.toml", "kind",
      edits={"studies/odd.toml": 'schema_version = 1\nkind = "dance"\ntitle = "x"\n'}),
    C("run-bad-study-late", "run --studies studies --report rep --urdf-dir u", "tiago_pro_head.toml", "profile.speed_deg_s",
      edits={"studies/tiago_pro_head.toml": ("speed_deg_s = 90.0", "speed_deg_s = -90.0")}),
    C("envelope-clearance-negative", f"envelope {ENV}", "envelope.toml", "requirements.min_clearance.min_mm",
      edits={ENV: ("min_mm = 1.0", "min_mm = -1.0")}),
    C("envelope-clearance-no-limit", f"envelope {ENV}", "envelope.toml", "requirements.min_clearance", "min_mm",
      edits={ENV: ("min_mm = 1.0", "")}),
    C("envelope-clearance-wrong-unit", f"envelope {ENV}", "envelope.toml", "requirements.min_clearance.max_mm", "inconsistent unit",
      edits={ENV: ("min_mm = 1.0", "max_mm = 1.0")}),
    C("envelope-clearance-samples", f"envelope {ENV}", "envelope.toml", "requirements.no_self_collision.samples",
      edits={ENV: ("[requirements.no_self_collision]\nsamples = 100", "[requirements.no_self_collision]\nsamples = -3")}),
    # ------------------------------------------------------------------ mesh parts (catalogue meshes)
    C("mesh-missing", f"urdf {DC} -o out", "bbcpd_cad.toml", "catalogue.camera.mesh", "not found",
      edits={DC: ("parts/camera.stl", "parts/nope.stl")}),
    C("mesh-unknown-format", f"urdf {DC} -o out", "bbcpd_cad.toml", "catalogue.camera.mesh", ".xyz",
      edits={DC: ("parts/camera.stl", "parts/camera.xyz"), "studies/designs/parts/camera.xyz": "0 0 0\n1 0 0\n0 1 0\n"}),
    C("mesh-unit-absent", f"urdf {DC} -o out", "bbcpd_cad.toml", "catalogue.camera.mesh_unit",
      edits={DC: ('camera = { mesh = "parts/camera.stl", mesh_unit = "mm", ', 'camera = { mesh = "parts/camera.stl", ')}),
    C("mesh-unit-inch", f"urdf {DC} -o out", "bbcpd_cad.toml", "catalogue.camera.mesh_unit",
      edits={DC: ('camera = { mesh = "parts/camera.stl", mesh_unit = "mm"', 'camera = { mesh = "parts/camera.stl", mesh_unit = "in"')}),
    C("mesh-not-watertight-density-only", f"urdf {DC} -o out", "bbcpd_cad.toml", "catalogue.camera.mesh", "watertight",
      edits={DC: ('camera = { mesh = "parts/camera.stl", mesh_unit = "mm"', 'camera = { mesh = "parts/open.stl", mesh_unit = "mm"'),
             "studies/designs/parts/open.stl": _open_box_stl(), CAT: ("mass_kg = 0.10\n", "")}),
    C("mesh-not-a-mesh", f"urdf {DC} -o out", "bbcpd_cad.toml", "catalogue.camera.mesh",
      edits={"studies/designs/parts/camera.stl": b"solid nothing here\n"}),
    C("mesh-too-big-for-box", f"urdf {DC} -o out", "bbcpd_cad.toml", "catalogue.camera.mesh", "mesh_unit",
      edits={DC: ('camera = { mesh = "parts/camera.stl", mesh_unit = "mm"', 'camera = { mesh = "parts/camera.stl", mesh_unit = "m"')}),
    C("mesh-field-without-mesh", f"urdf {D} -o out", "catalogue.toml", "camera.mesh_unit",
      edits={CAT: ("mass_kg = 0.10", 'mass_kg = 0.10\nmesh_unit = "mm"')}),
    # ------------------------------------------------------------------ URDF designs ([model] and a role map)
    urdf_design_case("urdf-design-missing-joint", "head.toml", "model.joints.tilt", "'neck'", "neck_pitch",
                     old='tilt = "neck_pitch"', new='tilt = "neck"'),
    urdf_design_case("urdf-design-fixed-joint", "head.toml", "model.joints.tilt", "fixed", old='tilt = "neck_pitch"', new='tilt = "cam_l_optical_joint"'),
    urdf_design_case("urdf-design-continuous-joint", "head.toml", "model.joints.right_pan", "continuous",
                     urdf=('<joint name="eye_r_yaw" type="revolute">', '<joint name="eye_r_yaw" type="continuous">')),
    urdf_design_case("urdf-design-pans-above-tilt", "head.toml", "model.joints.left_pan", "not below the tilt",
                     old='tilt = "neck_pitch", left_pan = "eye_l_yaw"', new='tilt = "eye_l_yaw", left_pan = "neck_pitch"'),
    urdf_design_case("urdf-design-one-pan-right", "head.toml", "model.joints.right_pan", "left_pan",
                     old='left_pan = "eye_l_yaw", right_pan', new="right_pan"),
    urdf_design_case("urdf-design-unknown-role", "head.toml", "model.joints.neck", "roles",
                     old='right_pan = "eye_r_yaw" }', new='right_pan = "eye_r_yaw", neck = "neck_pitch" }'),
    urdf_design_case("urdf-design-missing-camera", "head.toml", "model.cameras.left", "cam_left", old='left = "cam_l_optical"', new='left = "cam_left"'),
    urdf_design_case("urdf-design-camera-not-below-pan", "head.toml", "model.cameras.left", "not below the left pan",
                     old='left = "cam_l_optical", right = "cam_r_optical"', new='left = "cam_r_optical", right = "cam_l_optical"'),
    urdf_design_case("urdf-design-camera-body-link", "head.toml", "model.cameras.left", "optical frame",
                     old='left = "cam_l_optical"', new='left = "left_camera"'),
    urdf_design_case("urdf-design-servo-missing", "head.toml", "model.servos.tilt", "nope.toml",
                     old='"../servos/ht_s_4315.toml"', new='"../servos/nope.toml"'),
    urdf_design_case("urdf-design-drive-direction", "head.toml", "model.drive_direction.tilt", old="tilt = -1,", new="tilt = 2,"),
    urdf_design_case("urdf-design-and-catalogue", "head.toml", "catalogue", old='name = "head"', new='name = "head"\ncatalogue = "catalogue.toml"'),
    urdf_design_case("urdf-design-urdf-missing", "head.toml", "model.urdf", "nope.urdf", old='urdf = "head_description/urdf/head.urdf"', new='urdf = "nope.urdf"'),
    urdf_design_case("urdf-design-urdf-negative-mass", "head.urdf", "links.transmission_frame.inertial.mass",
                     urdf=('<mass value="0.2843"/>', '<mass value="-0.2843"/>')),
    urdf_design_case("urdf-design-mesh-missing", "head.urdf", "links.base.collision[0].mesh", "package://nope",
                     urdf=('<collision name="base">\n      <geometry>\n        <box size="0.6 0.46 0.015"/>',
                           '<collision name="base">\n      <geometry>\n        <mesh filename="package://nope/base.stl"/>')),
    urdf_design_case("urdf-design-urdf-command", "head.toml", "model.urdf", "given", argv=f"urdf {UD} -o out"),
    urdf_design_case("urdf-design-gaze-pan-tilt", "gaze.toml", "design", "right_pan", argv=f"gaze {GZ} --json g.json",
                     old=', right_pan = "eye_r_yaw" }\ncameras = { left = "cam_l_optical", right = "cam_r_optical" }\n'
                         'servos = { tilt = "../servos/ht_s_4315.toml" }\ndrive_direction = { tilt = -1, right_pan = -1 }',
                     new=' }\nservos = { tilt = "../servos/ht_s_4315.toml" }\ndrive_direction = { tilt = -1 }', edits={GZ: ('design = "designs/bbcpd.toml"', 'design = "designs/head.toml"')}),
    urdf_design_case("urdf-design-pid-no-servo", "pid.toml", "servos.left_pan", "missing", argv=f"tune {PID} --json t.json",
                     edits={PID: ('design = "designs/bbcpd.toml"\n\n[servos]\nleft_pan = "servos/ht_s_4315.toml"\nright_pan = "servos/ht_s_4315.toml"\ntilt = "servos/ht_s_4315.toml"',
                                  'design = "designs/head.toml"')}),
    # ------------------------------------------------------------------ flags (argparse)
    C("flag-unknown", "urdf --colour red x.toml", "--colour", "--help"),
    C("flag-missing-required", "export", "TUNING.json", "--help"),
    C("flag-not-int", f"envelope {ENV} --workers many", "--workers"),
    C("flag-no-command", "", "COMMAND"),
    C("flag-unknown-command", "dance", "dance"),
    C("flag-pairs", f"servo emulate --pty --model {SM} --design {D} --ids tilt", "--ids", "JOINT=ID"),
]


SUBPROCESS_CASES = (
    # Also run through the installed console script (and compared with main() in this process):
    # one or two per input kind, preferring those where a process could differ from a call —
    # C/C++ libraries writing on fd 2 (urdfdom, libpng), Pinocchio, pools, argparse's own exits.
    "design-toml-syntax",          # design file: TOML syntax
    "catalogue-mass-negative",     # catalogue
    "urdf-not-xml",                # foreign URDF: urdfdom writes on fd 2
    "urdf-negative-mass",          # foreign URDF: Pinocchio's model
    "torque-csv-text-cell",        # profile CSV
    "torque-study-profile-joint",  # torque study
    "fig12-unit",                  # fig12 study
    "pid-band-negative",           # pid study (tune)
    "model-resistance-negative",   # servo model file
    "map-overlap",                 # register map (the emulator)
    "log-nan-cell",                # step log (servo identify)
    "identify-gains-negative",     # identify study, through report (the pipeline)
    "gaze-rotation-length",        # gaze study
    "og-D-short",                  # optimal gaze study
    "envelope-margin-negative",    # envelope study
    "sweep-num-zero",              # sweep study
    "images-not-an-image",         # manifest and images: libpng/OpenCV on fd 2
    "export-kp-text",              # tuning JSON (export)
    "mesh-not-a-mesh",             # a mesh part: trimesh reading a broken STL
    "urdf-design-missing-joint",   # a URDF design's role map (yourdfpy reading the URDF)
    "flag-unknown",                # a flag error from argparse
    "flag-no-command",             # argparse: no command at all
)


def _snapshot(*dirs: Path) -> dict:
    out = {}
    for d in dirs:
        for p in sorted(d.rglob("*")):
            key = str(p.relative_to(d.parent))
            if p.is_symlink() or not p.is_file():
                out[key] = ("dir" if p.is_dir() else "other", p.stat().st_mode if p.exists() else None)
            else:
                st = p.stat()
                out[key] = (hashlib.sha256(p.read_bytes()).hexdigest(), st.st_mode, st.st_mtime_ns)
    return out


def _prepare(tmp: Path, case: Case) -> tuple[Path, Path, Path]:
    work, here, state = tmp / "work", tmp / "elsewhere", tmp / "state"
    here.mkdir()
    state.mkdir()
    shutil.copytree(STUDIES, work / "studies")
    for rel in case.drop:
        (work / rel).unlink()
    for rel, e in case.edits.items():
        p = work / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(e, tuple):
            text = p.read_text(encoding="utf-8")
            assert text.count(e[0]) == 1, f"{case.id}: {e[0]!r} is not in {rel} exactly once"
            p.write_text(text.replace(e[0], e[1]), encoding="utf-8")
        elif isinstance(e, bytes):
            p.write_bytes(e)
        else:
            p.write_text(e, encoding="utf-8")
    return work, here, state


NOT_PATH_FLAGS = {"--example-robot-data", "--port", "--scheduler"}
PATH_FLAGS = {"--journal", "-o", "--output", "--design", "--urdf", "--csv", "--json", "--figure", "--junit", "--model", "--nominal",
              "--holdout", "--studies", "--report", "--urdf-dir", "--figure-dir"}
EXTENSIONS = (".csv", ".json", ".toml", ".urdf", ".xml", ".png")


def _argv(case: Case, work: Path) -> list[str]:
    """Paths below the work folder made absolute (the command runs elsewhere); the rest as given."""
    out = []
    for prev, a in zip(["", *case.argv], case.argv):
        is_path = (prev not in NOT_PATH_FLAGS and not a.startswith(("-", "/")) and "://" not in a
                   and ("/" in a or a.endswith(EXTENSIONS) or (work / a).exists() or prev in PATH_FLAGS))
        out.append(str(work / a) if is_path else a)
    return out


def _env(state: Path) -> dict:
    """What the command's environment adds: no display, and a bus-journal folder of its own."""
    return {"MPLBACKEND": "Agg", "HEADDESIGN_STATE_DIR": str(state)}


def _run(case: Case, tmp: Path, how) -> dict:
    """Run one case in its own folder (``how``: :func:`_in_process` or :func:`_console_script`);
    what the tests assert on."""
    work, here, state = _prepare(tmp, case)
    before = _snapshot(work, here, state)
    argv = _argv(case, work)
    rc, stdout, stderr = how(argv, here, _env(state))
    after = _snapshot(work, here, state)
    return {"argv": argv, "rc": rc, "stdout": stdout, "stderr": stderr, "tmp": str(tmp),
            "changed": sorted(k for k in set(before) | set(after) if before.get(k) != after.get(k))}


def _console_script(argv: list[str], here: Path, env: dict) -> tuple:
    """The installed ``headdesign``, a process of its own in ``here``."""
    r = subprocess.run([HEADDESIGN, *argv], cwd=here, capture_output=True, text=True, timeout=TIMEOUT_S, env={**os.environ, **env})
    return r.returncode, r.stdout, r.stderr


PYTHON_DEFAULT_WARNING_FILTERS = [("default", None, DeprecationWarning, "__main__", 0), ("ignore", None, DeprecationWarning, None, 0),
                                  ("ignore", None, PendingDeprecationWarning, None, 0), ("ignore", None, ImportWarning, None, 0),
                                  ("ignore", None, ResourceWarning, None, 0)]
"""``warnings.filters`` of a fresh interpreter (no -W, no PYTHONWARNINGS), as the console script starts."""


class _TimedOut(BaseException):
    """Raised in a case that runs longer than TIMEOUT_S (a BaseException: main() catches OSError,
    so TimeoutError would be reported as a bad input)."""


class _InProcess:
    """Runs cases through ``headdesign.cli.main`` in this process, one after another (the current
    folder is process-wide: no threads). File descriptor 2 goes to one file for as long as the
    runner is open, so that what C libraries (and any process started meanwhile, a pool's
    forkserver included) write there is the case's stderr, as it would be a process's."""

    def __enter__(self):
        from headdesign.cli import main  # imported once: what the per-case processes paid for

        self.main = main
        self.filters = list(PYTHON_DEFAULT_WARNING_FILTERS)
        sys.stderr.flush()
        self.fd2 = tempfile.TemporaryFile()
        self.saved_fd2 = os.dup(2)
        os.dup2(self.fd2.fileno(), 2)
        return self

    def __exit__(self, *exc):
        os.dup2(self.saved_fd2, 2)
        os.close(self.saved_fd2)
        self.fd2.close()

    def __call__(self, argv: list[str], here: Path, env: dict) -> tuple:
        out, err = io.StringIO(), io.StringIO()
        start = os.fstat(self.fd2.fileno()).st_size
        saved_env = {k: os.environ.get(k) for k in env}
        cwd = os.getcwd()

        def show(message, category, filename, lineno, file=None, line=None):  # as the interpreter prints one
            sys.stderr.write(warnings.formatwarning(message, category, filename, lineno, line))

        def timed_out(signum, frame):
            raise _TimedOut

        alarm = threading.current_thread() is threading.main_thread()  # signals are the main thread's
        previous_alarm = signal.signal(signal.SIGALRM, timed_out) if alarm else None
        try:
            os.environ.update(env)
            os.chdir(here)
            with warnings.catch_warnings(), contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
                warnings.resetwarnings()  # the registries of what was shown go too: shown again, as in a fresh process
                warnings.filters[:] = self.filters  # Python's defaults, and what the modules imported so far added
                warnings.showwarning = show
                if alarm:
                    signal.alarm(TIMEOUT_S)
                try:
                    rc = self.main(argv)
                except SystemExit as e:  # as the interpreter exits on it
                    rc = 0 if e.code is None else e.code if isinstance(e.code, int) else 1
                    if not isinstance(e.code, (int, type(None))):
                        print(e.code, file=sys.stderr)
                except (Exception, _TimedOut) as e:  # as the interpreter reports an uncaught exception
                    rc = 1
                    sys.stderr.write("".join(traceback.format_exception(e)))
                    if isinstance(e, _TimedOut):
                        sys.stderr.write(f"timed out after {TIMEOUT_S} s\n")
                finally:
                    if alarm:
                        signal.alarm(0)
                    sys.stdout.flush()
                    sys.stderr.flush()
                    self.filters = list(warnings.filters)
        finally:
            if alarm:
                signal.signal(signal.SIGALRM, previous_alarm)
            os.chdir(cwd)
            for k, v in saved_env.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
        self.fd2.seek(start)
        c_stderr = self.fd2.read().decode("utf-8", "replace")
        self.fd2.seek(0, os.SEEK_END)
        return rc, out.getvalue(), err.getvalue() + c_stderr


def _selected(request, test) -> set[str]:
    """The ids of the cases of ``test`` this session runs (all, or those ``-k`` keeps)."""
    return {item.callspec.params["case"].id for item in request.session.items
            if getattr(item, "module", None) is request.module and getattr(item, "originalname", None) == test.__name__
            and "case" in getattr(getattr(item, "callspec", None), "params", {})}


@pytest.fixture(scope="module")
def runs(request, tmp_path_factory):
    """Every selected case run in this process, one after another, and those of
    :data:`SUBPROCESS_CASES` selected also by the console script, two at a time in threads
    meanwhile (a process in its own folder: no chdir, no fd shared): ``{"main": {id: outcome},
    "console": {id: outcome}}``."""
    from concurrent.futures import ThreadPoolExecutor

    console = _selected(request, test_the_console_script_does_what_main_does)
    in_process = _selected(request, test_bad_input_is_one_line_exit_2_and_nothing_written) | console
    with ThreadPoolExecutor(max_workers=2) as pool:
        futures = {c.id: pool.submit(_run, c, tmp_path_factory.mktemp(f"{c.id}-console"), _console_script)
                   for c in CASES if c.id in console}
        with _InProcess() as main:
            done = {c.id: _run(c, tmp_path_factory.mktemp(c.id), main) for c in CASES if c.id in in_process}
        return {"main": done, "console": {k: f.result() for k, f in futures.items()}}


def test_the_cases_are_many_and_distinct():
    assert len(CASES) >= 120
    assert len({c.id for c in CASES}) == len(CASES)
    assert set(SUBPROCESS_CASES) <= {c.id for c in CASES} and len(set(SUBPROCESS_CASES)) == len(SUBPROCESS_CASES)


def _check(case: Case, r: dict, how: str) -> None:
    err = r["stderr"].strip().splitlines()
    where = f"headdesign {' '.join(r['argv'])} ({how})\nstdout: {r['stdout'][-800:]}\nstderr: {r['stderr'][-2000:]}"
    assert r["rc"] == 2, where
    assert "Traceback" not in r["stderr"], where
    assert len(err) == 1, where
    for name in case.names:
        assert name in err[0], f"the line does not name {name!r}:\n{where}"
    assert not r["changed"], f"written or changed: {r['changed']}\n{where}"


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input_is_one_line_exit_2_and_nothing_written(case, runs):
    _check(case, runs["main"][case.id], "headdesign.cli.main in this process")


CONSOLE = [c for c in CASES if c.id in SUBPROCESS_CASES]


@pytest.mark.parametrize("case", CONSOLE, ids=[c.id for c in CONSOLE])
def test_the_console_script_does_what_main_does(case, runs):
    """The installed console script, a process of its own, gives the case's outcome — the same as
    ``main`` in this process (the paths of the two runs' folders aside)."""
    sub, here = runs["console"][case.id], runs["main"][case.id]
    _check(case, sub, "the installed console script")

    def seen(r):
        return {k: r[k].replace(r["tmp"], "<tmp>") if isinstance(r[k], str) else r[k] for k in ("rc", "stdout", "stderr", "changed")}

    assert seen(sub) == seen(here)


def test_a_step_part_without_the_cad_extra_is_one_line_naming_it(tmp_path):
    """A STEP part needs the [cad] extra (OCP): without it, one line naming the file, the field
    and the extra, exit 2, nothing written. OCP is hidden from the process, as if not installed."""
    shutil.copytree(STUDIES, tmp_path / "studies")
    cad = tmp_path / "studies" / "designs" / "bbcpd_cad.toml"
    cad.write_text(cad.read_text(encoding="utf-8").replace("parts/camera.stl", "parts/camera.step"), encoding="utf-8")
    code = ("import sys; sys.modules['OCP'] = None; from headdesign._console import main; "
            "sys.argv = ['headdesign', 'urdf', 'studies/designs/bbcpd_cad.toml', '-o', 'out']; sys.exit(main())")
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=TIMEOUT_S)
    err = r.stderr.strip().splitlines()
    assert r.returncode == 2, r.stderr
    assert len(err) == 1 and "Traceback" not in r.stderr, r.stderr
    for name in ("bbcpd_cad.toml", "catalogue.camera.mesh", "headdesign[cad]"):
        assert name in err[0], err[0]
    assert not (tmp_path / "out").exists()
