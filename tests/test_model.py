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
