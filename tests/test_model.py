"""Loading URDFs nobody here wrote (example-robot-data) and reducing them to chosen joints."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from headdesign.errors import StudyError
from headdesign.dynamics import example_robot_urdf, load_urdf
from headdesign.dynamics import compute_torque_study
from headdesign.dynamics import build_trapezoid

ROMEO = "romeo_description/urdf/romeo.urdf"
NECK = ["NeckYaw", "NeckPitch", "HeadPitch", "HeadRoll"]


def test_example_robot_data_located_from_the_distribution():
    p = example_robot_urdf(ROMEO)
    assert p.is_file() and p.name == "romeo.urdf"
    assert "site-packages" in str(p) or "dist-packages" in str(p)


def test_reduced_romeo_keeps_mass_and_neck_joints():
    full = pin.buildModelFromUrdf(str(example_robot_urdf(ROMEO)))
    head = load_urdf(example_robot_urdf(ROMEO), NECK)
    assert head.joint_names == tuple(NECK)
    assert head.model.nv == 4
    full_mass = sum(full.inertias[i].mass for i in range(full.njoints))
    assert head.total_mass_kg == pytest.approx(full_mass, rel=1e-12)


def test_romeo_neck_torque_at_rest_is_inertia_plus_gravity():
    head = load_urdf(example_robot_urdf(ROMEO), NECK)
    tr = build_trapezoid("NeckPitch", 0.0, math.radians(30), 1.0, 4.0, joints=head.joint_names)
    res = compute_torque_study(head, tr, "NeckPitch", (0, 30))
    # The last instant: at rest (v = 0) at 30 deg, still decelerating (a = -4 rad/s^2).
    q, v, a = res.q_rad[-1], res.v_rad_s[-1], res.a_rad_s2[-1]
    np.testing.assert_allclose(v, 0.0, atol=1e-12)
    assert a[head.joint_names.index("NeckPitch")] == pytest.approx(-4.0, rel=1e-12)
    M = pin.crba(head.model, head.data, q)
    M = np.triu(M) + np.triu(M, 1).T
    g = pin.computeGeneralizedGravity(head.model, head.data, q)
    np.testing.assert_allclose(res.tau_Nm[-1], M @ a + g, rtol=1e-9, atol=1e-12)


def test_unknown_joint_is_bad_input():
    with pytest.raises(StudyError, match="no joint 'Neck'"):
        load_urdf(example_robot_urdf(ROMEO), ["Neck"])


def test_missing_and_malformed_urdf(tmp_path):
    with pytest.raises(StudyError, match="not found"):
        load_urdf(tmp_path / "nope.urdf")
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'></robot>")
    with pytest.raises(StudyError, match="Pinocchio cannot read it"):
        load_urdf(bad)


PENDULUM = """<?xml version="1.0"?>
<robot name="pt">
  <link name="base"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="frame"><inertial><mass value="0"/><inertia ixx="0" iyy="0" izz="0" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="head"><inertial><origin xyz="0 0 0.05"/><mass value="{mass}"/>
    <inertia ixx="{ixx}" iyy="{iyy}" izz="0.002" ixy="{ixy}" ixz="0" iyz="0"/></inertial></link>
  <joint name="fix" type="fixed"><parent link="base"/><child link="frame"/><axis xyz="0 0 0"/></joint>
  <joint name="tilt" type="revolute"><parent link="frame"/><child link="head"/><axis xyz="{axis}"/>
    <limit lower="-2" upper="2" effort="10" velocity="5"/></joint>
</robot>
"""


def _urdf(tmp_path, **kw):
    values = {"mass": "0.5", "ixx": "0.002", "iyy": "0.002", "ixy": "0", "axis": "0 1 0", **kw}
    p = tmp_path / "pt.urdf"
    p.write_text(PENDULUM.format(**values))
    return p


@pytest.mark.parametrize("edit, field, words", [
    ({"mass": "-1"}, "links.head.inertial.mass", "> 0"),
    ({"mass": "0"}, "links.head.inertial.mass", "> 0"),
    ({"mass": "nan"}, "links.head.inertial.mass", "> 0"),
    ({"ixx": "nan"}, "links.head.inertial.inertia.ixx", "finite"),
    ({"iyy": "inf"}, "links.head.inertial.inertia.iyy", "finite"),
    ({"ixy": "nan"}, "links.head.inertial.inertia.ixy", "finite"),
    ({"ixx": "0.01"}, "links.head.inertial.inertia", "triangle inequality"),
    ({"ixx": "-0.002"}, "links.head.inertial.inertia", "positive definite"),
    ({"axis": "0 0 0"}, "joints.tilt.axis", "unit vector"),
    ({"axis": "0 2 0"}, "joints.tilt.axis", "unit vector"),
    ({"axis": "0 nan 0"}, "joints.tilt.axis", "unit vector"),
])
def test_a_foreign_urdf_is_held_to_the_physics_of_our_designs(tmp_path, edit, field, words):
    """Each of the checks our own designs pass, on a URDF nobody here wrote: the error names the
    link or joint and what is wrong, before Pinocchio ever reads the file."""
    from headdesign.dynamics.model import check_urdf_file

    with pytest.raises(StudyError) as e:
        check_urdf_file(_urdf(tmp_path, **edit))
    assert e.value.field == field and words in e.value.reason and e.value.file.endswith("pt.urdf")
    with pytest.raises(StudyError):
        load_urdf(_urdf(tmp_path, **edit), ["tilt"])


def test_a_physical_urdf_with_a_massless_frame_passes(tmp_path):
    """A link whose inertial is all zeros is a frame (Romeo's `gaze`), not a bad mass; the
    pendulum then loads, its mass that of the three links."""
    from headdesign.dynamics.model import check_urdf_file

    p = _urdf(tmp_path)
    check_urdf_file(p)
    head = load_urdf(p, ["tilt"])
    assert head.joint_names == ("tilt",) and head.total_mass_kg == pytest.approx(1.5)
    for rel in ("romeo_description/urdf/romeo.urdf", "tiago_pro_description/robots/tiago_pro.urdf"):
        check_urdf_file(example_robot_urdf(rel))


@pytest.mark.parametrize("text, words", [
    ("<robot name='x'><link", "not a URDF"),
    ("<html><body>hello</body></html>", "not a URDF"),
    ("", "not a URDF"),
])
def test_what_is_not_a_urdf_is_one_line(tmp_path, capfd, text, words):
    from headdesign.dynamics.model import check_urdf_file

    p = tmp_path / "x.urdf"
    p.write_text(text)
    with pytest.raises(StudyError) as e:
        load_urdf(p)
    assert words in e.value.reason and e.value.field == "" and "\n" not in str(e.value)
    assert capfd.readouterr().err == ""  # nothing from urdfdom or yourdfpy on the terminal
    with pytest.raises(StudyError, match="not found"):
        check_urdf_file(tmp_path / "missing.urdf")
    with pytest.raises(StudyError, match="not a file"):
        check_urdf_file(tmp_path)


def test_captured_stderr_keeps_both_pythons_and_c_s_output(capfd):
    import os
    import sys

    from headdesign.dynamics.model import captured_stderr

    with captured_stderr() as said:
        print("from python", file=sys.stderr)
        os.write(2, b"from C\n")
    assert sorted(said().splitlines()) == ["from C", "from python"]
    print("after", file=sys.stderr)
    assert capfd.readouterr().err == "after\n"


def test_example_robot_data_misses_are_one_line(monkeypatch):
    import importlib.metadata

    with pytest.raises(StudyError) as e:
        example_robot_urdf("nope/urdf/nope.urdf")
    assert e.value.field == "example_robot_data" and "robots/nope/urdf/nope.urdf" in e.value.reason
    assert example_robot_urdf("/romeo_description/urdf/romeo.urdf").name == "romeo.urdf"  # a leading / is tolerated

    def missing(name):
        raise importlib.metadata.PackageNotFoundError(name)

    monkeypatch.setattr(importlib.metadata, "distribution", missing)
    with pytest.raises(StudyError, match="not installed"):
        example_robot_urdf("romeo_description/urdf/romeo.urdf")


TWO = """<robot name="two"><link name="base"/>
  <link name="a"><inertial><origin xyz="0.1 0 0"/><mass value="0.5"/><inertia ixx="1e-3" iyy="1e-3" izz="1e-3" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="b"><inertial><origin xyz="0.1 0 0"/><mass value="0.3"/><inertia ixx="1e-3" iyy="1e-3" izz="1e-3" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="a"/><axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="9" velocity="9"/></joint>
  <joint name="j2" type="{j2type}"><parent link="a"/><child link="b"/><origin xyz="0.2 0 0"/>{axis}<limit lower="-3" upper="3" effort="9" velocity="9"/></joint>
</robot>"""


def _two(tmp_path, j2type="revolute", axis='<axis xyz="0 1 0"/>'):
    p = tmp_path / "two.urdf"
    p.write_text(TWO.format(j2type=j2type, axis=axis))
    return p


def test_a_locked_joint_is_held_where_it_is_told(tmp_path):
    """Locking j2 at 0.5 rad: the reduced model's gravity torque on j1 is the full model's at
    (q1, 0.5), not at (q1, 0)."""
    p = _two(tmp_path)
    full = load_urdf(p)
    reduced = load_urdf(p, ["j1"], {"j2": 0.5})
    for q1 in (-0.7, 0.3):
        want = pin.computeGeneralizedGravity(full.model, full.data, np.array([q1, 0.5]))[0]
        got = pin.computeGeneralizedGravity(reduced.model, reduced.data, np.array([q1]))[0]
        assert got == pytest.approx(want, rel=1e-12)
    assert reduced.joint_names == ("j1",) and full.joint_names == ("j1", "j2")


@pytest.mark.parametrize("joints, lock, field, words", [
    (["neck"], None, "joints", "no joint 'neck' in 'two'; it has j1, j2"),
    (["j1"], {"neck": 0.1}, "lock", "no joint 'neck' in 'two'"),
    (["j1"], {"j1": 0.1}, "lock", "joint 'j1' is studied, not locked"),
])
def test_joint_choices_that_do_not_fit_the_urdf(tmp_path, joints, lock, field, words):
    p = _two(tmp_path)
    with pytest.raises(StudyError) as e:
        load_urdf(p, joints, lock)
    assert e.value.field == field and words in e.value.reason and e.value.file == str(p)


def test_only_one_degree_of_freedom_joints_can_be_studied(tmp_path):
    p = _two(tmp_path, "floating", "")
    with pytest.raises(StudyError) as e:
        load_urdf(p, ["j2"])
    assert e.value.field == "joints" and "not a one-degree-of-freedom joint" in e.value.reason and e.value.file == str(p)


def test_axes_default_to_x_and_prismatic_axes_are_checked(tmp_path):
    from headdesign.dynamics.model import check_urdf_file

    check_urdf_file(_two(tmp_path, "revolute", ""))  # no <axis>: the URDF default (1 0 0), a unit vector
    with pytest.raises(StudyError, match="unit vector"):
        check_urdf_file(_two(tmp_path, "prismatic", '<axis xyz="0 0 0"/>'))
    with pytest.raises(StudyError, match="unit vector"):
        check_urdf_file(_two(tmp_path, "continuous", '<axis xyz="0 0.5 0"/>'))


def test_a_foreign_inertia_is_held_to_one_part_in_a_million(tmp_path):
    """Rounded CAD exports break the triangle inequality by round-off: 1e-6 relative is allowed,
    more is not."""
    from headdesign.dynamics.model import check_urdf_file

    ok = PENDULUM.format(mass="0.5", ixx="0.004", iyy="0.002", ixy="0", axis="0 1 0").replace('izz="0.002"', 'izz="0.0020000019"')
    (tmp_path / "ok.urdf").write_text(ok)
    check_urdf_file(tmp_path / "ok.urdf")  # 0.004 <= 0.002 + 0.0020000019 ... by 1.9e-9 over: allowed


def test_robot_model_names_what_it_lacks():
    from headdesign.dynamics import build_ramp_cruise, build_model_from_xml

    head = build_model_from_xml(TWO.format(j2type="revolute", axis='<axis xyz="0 1 0"/>'))
    with pytest.raises(StudyError) as e:
        head.joint_id("neck")
    assert e.value.field == "joints" and "no joint 'neck' in model 'two'; it has j1, j2" in e.value.reason
    traj = build_ramp_cruise("j1", 1.0, 0.5, 1.0, joints=("j1",))
    with pytest.raises(StudyError) as e:
        head.trajectory_columns(traj)
    assert e.value.field == "trajectory" and "do not match the model's free joints" in e.value.reason
    point, axis = head.joint_axis_world("j2")
    np.testing.assert_allclose(point, [0.2, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(axis, [0.0, 1.0, 0.0], atol=1e-12)
    point, axis = head.joint_axis_world("j2", np.array([math.pi / 2, 0.0]))  # j1 turned: j2 moved with it
    np.testing.assert_allclose(point, [0.0, 0.0, -0.2], atol=1e-12)
