"""The design description: loading, defaults, parameter paths, and every kind of bad input."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from headdesign.design import load_design
from headdesign.errors import DesignError, InertiaError


def test_shipped_designs_share_one_catalogue(bbcpd, low_cog):
    assert bbcpd.catalogue == low_cog.catalogue
    assert bbcpd.principle == "center_symmetric"
    assert low_cog.principle == "low_cog"


def test_layout_from_the_paper(bbcpd):
    assert bbcpd.layout.pan_offset_m == pytest.approx(0.064, abs=1e-12)
    # Sec. 3: 180 mm, refitted within its rounding (see test_fig12).
    assert bbcpd.layout.tilt_axis_height_m == pytest.approx(0.180, abs=0.003)
    assert bbcpd.layout.optical_center_height_m == pytest.approx(0.180, abs=1e-12)


def test_angles_are_converted_to_radians(bbcpd):
    assert bbcpd.joints["tilt"].upper_rad == pytest.approx(math.radians(100), rel=1e-12)
    assert bbcpd.catalogue.servo.range_rad[0] == pytest.approx(-math.pi, rel=1e-12)


def test_encoder_count_is_the_paper_band(bbcpd):
    # Sec. 6.2.1's 0.022 deg is one count of a 14-bit encoder.
    assert math.degrees(bbcpd.catalogue.servo.resolution_rad) == pytest.approx(0.022, abs=5e-5)


def test_optical_centre_defaults_to_the_tilt_axis(design_dir):
    p = design_dir / "bbcpd.toml"
    text = re.sub(r"^optical_center_height_m.*$", "", p.read_text(), flags=re.M)
    text = re.sub(r"^tilt_axis_height_m.*$", "tilt_axis_height_m = 0.180", text, flags=re.M)
    p.write_text(text)
    d = load_design(p)
    assert d.layout.optical_center_height_m == d.layout.tilt_axis_height_m


def test_get_and_with_values(bbcpd):
    assert bbcpd.get("catalogue.camera.mass_kg") == pytest.approx(0.10, rel=1e-12)
    assert bbcpd.get("catalogue.camera.size_m[2]") == pytest.approx(0.040, rel=1e-12)
    d2 = bbcpd.with_values({"catalogue.camera.mass_kg": 0.12, "catalogue.camera.size_m[0]": 0.05})
    assert d2.catalogue.camera.mass_kg == pytest.approx(0.12, rel=1e-12)
    assert d2.catalogue.camera.size_m[0] == pytest.approx(0.05, rel=1e-12)
    assert bbcpd.catalogue.camera.mass_kg == pytest.approx(0.10, rel=1e-12)  # frozen original
    with pytest.raises(DesignError, match="mass_kg"):
        bbcpd.with_values({"catalogue.camera.mass_kg": -1.0})
    with pytest.raises(DesignError, match="no such field"):
        bbcpd.with_values({"catalogue.camera.colour": 1.0})


def _edit(path, pattern, replacement, count=1):
    text = path.read_text()
    new, n = re.subn(pattern, replacement, text, count=count, flags=re.M)
    assert n == count, f"pattern {pattern!r} not found in {path}"
    path.write_text(new)


# Each case: (file to edit, regex, replacement, file named in the error, field named, reason regex)
BAD = {
    "missing field": ("catalogue.toml", r"^stall_torque_Nm = .*$", "", "catalogue.toml", "servo.stall_torque_Nm", "missing"),
    "unknown field": ("bbcpd.toml", r"^pan_offset_m = .*$", "pan_ofset_m = 0.064", "bbcpd.toml", "layout.pan_ofset_m", "unknown field"),
    "zero mass": ("catalogue.toml", r"^mass_kg = 0.10$", "mass_kg = 0.0", "catalogue.toml", "camera.mass_kg", r"must be in 0\.0001\.\.100 kg"),
    "negative mass": ("catalogue.toml", r"^mass_kg = 0.065$", "mass_kg = -0.065", "catalogue.toml", "servo.mass_kg", r"must be in 0\.0001\.\.100 kg"),
    "NaN": ("catalogue.toml", r"^mass_kg = 0.30$", "mass_kg = nan", "catalogue.toml", "braced_frame.mass_kg", "finite"),
    "inertia not positive definite": (
        "catalogue.toml", r"^density_kg_m3 = 2700.0\s+# aluminium housing.*$",
        "inertia_kgm2 = [1e-4, 1e-4, -1e-5, 0.0, 0.0, 0.0]", "catalogue.toml", "camera.inertia_kgm2", "positive definite"),
    "triangle inequality": (
        "catalogue.toml", r"^density_kg_m3 = 2700.0\s+# aluminium housing.*$",
        "inertia_kgm2 = [1e-4, 1e-4, 3e-4, 0.0, 0.0, 0.0]", "catalogue.toml", "camera.inertia_kgm2", "triangle inequality"),
    "unknown assembly": ("bbcpd.toml", r'^principle = .*$', 'principle = "upside_down"', "bbcpd.toml", "assembly.principle", "unknown assembly"),
    "joint limit beyond the servo": ("bbcpd.toml", r"^range_deg = \[-100.0, 100.0\].*$", "range_deg = [-200.0, 100.0]", "bbcpd.toml", "joints.tilt.range_deg", "exceeds the HT-S-4315 range"),
    "TOML syntax error": ("bbcpd.toml", r"^\[layout\]$", "[layout", "bbcpd.toml", "", "TOML syntax error"),
    "mass heavier than solid material": ("catalogue.toml", r"^mass_kg = 1.50$", "mass_kg = 15.0", "catalogue.toml", "base.mass_kg", "more than a solid part"),
    "stack does not reach the axis": ("bbcpd.toml", r"^optical_center_height_m = .*$", "optical_center_height_m = 0.15", "bbcpd.toml", "layout.optical_center_height_m", "travel"),
    "stacks hit the frame": ("bbcpd.toml", r"^pan_offset_m = .*$", "pan_offset_m = 0.09", "bbcpd.toml", "layout.pan_offset_m", "side bar"),
    "load hits the base": ("bbcpd.toml", r"^tilt_axis_above_base_m = .*$", "tilt_axis_above_base_m = 0.15", "bbcpd.toml", "layout.tilt_axis_above_base_m", "hits the base"),
    "wrong type": ("bbcpd.toml", r"^pan_offset_m = .*$", 'pan_offset_m = "64 mm"', "bbcpd.toml", "layout.pan_offset_m", "must be a number"),
    "missing catalogue file": ("bbcpd.toml", r'^catalogue = .*$', 'catalogue = "nope.toml"', "bbcpd.toml", "catalogue", "not found"),
    "no source": ("catalogue.toml", r'^source = "assumed: aluminium base plate"$', 'source = " "', "catalogue.toml", "base.source", "say where"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_design_names_file_field_reason(design_dir, case):
    edit_file, pattern, repl, named_file, field, reason = BAD[case]
    _edit(design_dir / edit_file, pattern, repl)
    with pytest.raises(DesignError) as info:
        load_design(design_dir / "bbcpd.toml")
    e = info.value
    assert e.file.endswith(named_file)
    assert e.field == field or (field and e.field.startswith(field)), e.field
    assert re.search(reason, e.reason), e.reason
    assert "\n" not in str(e)


def test_override_errors_name_the_design_file(design_dir):
    p = design_dir / "bbcpd.toml"
    _edit(p, r'^catalogue = .*$', '[catalogue]\nfile = "catalogue.toml"\n[catalogue.camera]\nmass_kg = -2.0\n')
    # The override table must come after the top-level keys: move [assembly] etc. below is fine in TOML.
    with pytest.raises(DesignError) as info:
        load_design(p)
    assert info.value.file.endswith("bbcpd.toml")
    assert info.value.field == "catalogue.camera.mass_kg"


def test_override_changes_one_field(design_dir):
    p = design_dir / "bbcpd.toml"
    text = p.read_text().replace('catalogue = "catalogue.toml"\n', "")
    p.write_text(text + '\n[catalogue]\nfile = "catalogue.toml"\n[catalogue.camera]\nmass_kg = 0.12\n')
    d = load_design(p)
    assert d.catalogue.camera.mass_kg == pytest.approx(0.12, rel=1e-12)
    assert d.catalogue.servo.mass_kg == pytest.approx(0.065, rel=1e-12)


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_design_through_the_cli(design_dir, tmp_path, capsys, case):
    """Every case: exit 2, one line naming file, field and reason, nothing written."""
    from headdesign.cli import main

    edit_file, pattern, repl, named_file, field, reason = BAD[case]
    _edit(design_dir / edit_file, pattern, repl)
    out = tmp_path / "out"
    rc = main(["urdf", str(design_dir / "low_cog.toml"), str(design_dir / "bbcpd.toml"), "-o", str(out)])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert len(err.splitlines()) == 1
    assert named_file in err and field in err and re.search(reason, err)
    assert not out.exists() or not any(out.iterdir())


def test_inertia_error_class(design_dir):
    _edit(design_dir / "catalogue.toml", r"^density_kg_m3 = 2700.0\s+# aluminium housing.*$", "inertia_kgm2 = [1e-4, 1e-4, 3e-4, 0.0, 0.0, 0.0]")
    with pytest.raises(InertiaError):
        load_design(design_dir / "bbcpd.toml")


def test_unknown_inline_component(design_dir):
    p = design_dir / "bbcpd.toml"
    text = p.read_text().replace('catalogue = "catalogue.toml"\n', "")
    p.write_text(text + '\n[catalogue.gearbox]\nmass_kg = 0.1\n')
    with pytest.raises(DesignError, match="unknown field") as info:
        load_design(p)
    assert info.value.field == "catalogue.gearbox"


def test_catalogue_version_checked_with_overrides(design_dir):
    _edit(design_dir / "catalogue.toml", r"^schema_version = 1$", "schema_version = 7")
    p = design_dir / "bbcpd.toml"
    text = p.read_text().replace('catalogue = "catalogue.toml"\n', "")
    p.write_text(text + '\n[catalogue]\nfile = "catalogue.toml"\n[catalogue.camera]\nmass_kg = 0.12\n')
    with pytest.raises(DesignError, match="unsupported version"):
        load_design(p)


def test_optical_centres_follow_the_shaft_when_not_given(design_dir):
    p = design_dir / "low_cog.toml"
    _edit(p, r"^optical_center_height_m.*$", "")
    _edit(p, r"^tilt_axis_height_m.*$", "tilt_axis_height_m = 0.180")
    d = load_design(p)
    d2 = d.with_values({"layout.tilt_axis_height_m": 0.185})
    assert d2.layout.optical_center_height_m == pytest.approx(0.185, abs=1e-12)
    assert d.layout.optical_center_height_m == pytest.approx(0.180, abs=1e-12)


@pytest.mark.parametrize("path, reason", [
    ("catalogue.nope", "no field 'nope'"),
    ("catalogue.camera.com_m[7]", "no element 7"),
    ("catalogue.camera.com_m[x]", "malformed path"),
    ("catalogue.servo.model", "not a numeric field"),
    ("catalogue.camera.size_m", "not a numeric field"),
    ("__class__", "no field"),
])
def test_design_get_names_a_bad_path(bbcpd, path, reason):
    """Every bad dotted path is a DesignError naming it (not an AttributeError, KeyError,
    IndexError, TypeError or ValueError for each caller to catch)."""
    from headdesign.errors import DesignError

    with pytest.raises(DesignError) as info:
        bbcpd.get(path)
    assert info.value.field == path and reason in info.value.reason
    assert bbcpd.get("catalogue.transmission_frame.com_m[2]") == bbcpd.catalogue.transmission_frame.com_m[2]


def _components():
    from headdesign.design import BracedFrame, Camera, PoseModule, Servo, TransmissionFrame

    base = dict(mass_kg=0.1, size_m=(0.04, 0.04, 0.04), source="assumed", density_kg_m3=2700.0)
    return {
        "camera": (Camera, dict(base, name="camera")),
        "servo": (Servo, dict(base, name="servo", mass_kg=0.05, stall_torque_Nm=4.2, no_load_speed_rad_s=5.0,
                              range_rad=(-3.0, 3.0), encoder_counts=4096)),
        "pose_module": (PoseModule, dict(base, name="pose_module", travel_m=(0.01, 0.01, 0.01))),
        "transmission_frame": (TransmissionFrame, dict(base, name="transmission_frame", mass_kg=0.05, size_m=(0.03, 0.24, 0.38),
                                                       bar_thickness_m=0.01)),
        "braced_frame": (BracedFrame, dict(base, name="braced_frame", size_m=(0.04, 0.06, 0.36), thickness_m=0.008)),
    }


@pytest.mark.parametrize("kind, field, value", [
    ("camera", "mass_kg", 0.0), ("camera", "size_m", (0.04, -0.04, 0.04)), ("camera", "com_m", (0.0, 0.021, 0.0)),
    ("camera", "density_kg_m3", None), ("camera", "density_kg_m3", -1.0), ("camera", "source", ""),
    ("camera", "optical_center_m", (0.0, float("nan"), 0.0)),
    ("servo", "stall_torque_Nm", 0.0), ("servo", "no_load_speed_rad_s", -1.0), ("servo", "range_rad", (3.0, -3.0)),
    ("servo", "range_rad", (float("nan"), 3.0)), ("servo", "range_rad", (-3.0, float("inf"))), ("servo", "encoder_counts", 1),
    ("pose_module", "travel_m", (0.01, -0.01, 0.01)), ("pose_module", "travel_m", (0.01, 0.01, float("nan"))),
    ("transmission_frame", "bar_thickness_m", 0.0), ("transmission_frame", "bar_thickness_m", 0.12),
    ("braced_frame", "thickness_m", 0.0), ("braced_frame", "thickness_m", 0.06),
])
def test_a_component_out_of_its_range_names_its_field(kind, field, value):
    """Each component's physical range: the error names the field (with the index of a vector
    component) — what the one line of a bad catalogue is built from."""
    cls, kw = _components()[kind]
    cls(**kw)  # the base is valid
    with pytest.raises(DesignError) as e:
        cls(**{**kw, field: value})
    name = "range_deg" if field == "range_rad" else field  # the file's field: the range is given in degrees
    assert e.value.field.split("[")[0] == name, e.value.field
    if isinstance(value, tuple) and not (field == "range_rad" and all(v == v and abs(v) != float("inf") for v in value)):
        bad = next(i for i, (a, b) in enumerate(zip(value, kw.get(field, (0.0, 0.0, 0.0)))) if a != b or a != a)
        assert e.value.field == f"{name}[{bad}]", e.value.field
    assert any(w in e.value.reason for w in ("must", "give", "lies outside", "leave no opening", "not thinner", "say where")), e.value.reason


def test_frame_volumes_in_closed_form():
    """Solid volumes of the two frames from their dimensions: a rectangular ring of bars, an L."""
    comps = _components()
    cls, kw = comps["braced_frame"]
    b = cls(**kw)
    x, y, z, t = 0.04, 0.06, 0.36, 0.008
    assert b.solid_volume_m3() == pytest.approx(x * (t * z + (y - t) * t), rel=1e-12)
    assert sum(np.prod(s) for _, s in b.boxes()) == pytest.approx(b.solid_volume_m3(), rel=1e-12)
    cls, kw = comps["transmission_frame"]
    f = cls(**kw)
    d, w, h, t = 0.03, 0.24, 0.38, 0.01
    assert f.solid_volume_m3() == pytest.approx(d * (w * h - (w - 2 * t) * (h - 2 * t)), rel=1e-12)
    assert f.inner_width_m == pytest.approx(w - 2 * t) and f.inner_height_m == pytest.approx(h - 2 * t)
