"""Aiming a real head along a gaze path (dynamics/gaze_shift.py): why the ideal gimbal's angles
are not enough, and that the exact aim puts the target on both principal points."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from conftest import DESIGNS


@pytest.fixture(scope="module")
def low_cog():
    from headdesign.design import load_design
    from headdesign.dynamics import build_head_model

    return build_head_model(load_design(DESIGNS / "low_cog.toml"))


def _lever_m(head) -> float:
    """Distance of the left optical centre from the tilt axis (a line), by Pinocchio at q = 0."""
    data = head.model.createData()
    q = head.neutral()
    pin.computeJointJacobians(head.model, data, q)
    pin.framesForwardKinematics(head.model, data, q)
    jid = head.model.getJointId("tilt")
    axis = pin.getJointJacobian(head.model, data, jid, pin.WORLD)[3:, head.model.joints[jid].idx_v]  # the axis, world frame
    c = data.oMf[head.model.getFrameId("left_camera_optical")].translation - data.oMi[jid].translation
    return float(np.linalg.norm(c - (c @ axis) * axis))


def test_the_low_cog_optical_centres_hang_72_6_mm_below_the_tilt_axis(low_cog):
    """The README's figure (72.6 mm), not D = 145 mm (the tilt load's CoM distance)."""
    assert _lever_m(low_cog) == pytest.approx(0.0726, abs=5e-5)


@pytest.mark.parametrize("beta_deg", [0.0, 20.0, 49.0])
def test_the_ideal_gimbal_misses_a_raised_target_by_r_one_minus_cos_beta(low_cog, beta_deg):
    """Tilting by the angle the target is raised, seen from the camera at rest (an ideal
    gimbal's tilt), misses it at 1 m by r (1 - cos beta): nothing for a level target, 2.5 cm
    for one raised 49 deg. The closed form is plane geometry: the camera swings on its lever."""
    from headdesign.dynamics.gaze_shift import joint_signs

    head, r = low_cog, _lever_m(low_cog)
    data = head.model.createData()
    f = head.model.getFrameId("left_camera_optical")
    pin.framesForwardKinematics(head.model, data, head.neutral())
    c0 = data.oMf[f].translation.copy()
    beta = np.radians(beta_deg)
    q = head.neutral().copy()
    q[head.q_index("tilt")] = joint_signs(head)["tilt"] * beta
    pin.framesForwardKinematics(head.model, data, q)
    M = data.oMf[f]
    target = c0 + np.array([1.0, 0.0, np.tan(beta)])
    v = target - M.translation
    miss = np.linalg.norm(v - (v @ M.rotation[:, 2]) * M.rotation[:, 2])
    assert miss == pytest.approx(r * (1 - np.cos(beta)), abs=1e-9)


def test_the_exact_aim_puts_the_target_on_both_principal_points(low_cog):
    """aim_joints' angles, checked by OpenCV: the target projects onto each camera's principal
    point (cv2.projectPoints with the pose from Pinocchio), for a raised target off to the side."""
    import cv2

    from headdesign.dynamics.gaze_shift import JOINTS, aim_joints

    head = low_cog
    target = np.array([0.9, 0.25, 0.75])
    q3 = aim_joints(head, target[None], np.zeros((1, 3)))[0]
    q = head.neutral().copy()
    q[[head.q_index(j) for j in JOINTS]] = q3
    data = head.model.createData()
    pin.framesForwardKinematics(head.model, data, q)
    K = np.array([[600.0, 0, 320], [0, 600, 240], [0, 0, 1]])
    for s in ("left", "right"):
        cam = data.oMf[head.model.getFrameId(f"{s}_camera_optical")].inverse()  # world -> camera
        px, _ = cv2.projectPoints(target[None], cv2.Rodrigues(cam.rotation)[0], cam.translation, K, None)
        np.testing.assert_allclose(px.ravel(), [320, 240], atol=1e-3)
