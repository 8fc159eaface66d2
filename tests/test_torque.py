"""Torque study physics: Eq. 3, Pinocchio identities, work-energy, load properties."""

from __future__ import annotations

import json
import math

import numpy as np
import pinocchio as pin
import pytest

from headdesign.errors import StudyError

from headdesign.design import build_assembly
from headdesign.checks import compute_eq3_check
from headdesign.dynamics import build_head_model
from headdesign.dynamics import compute_load_properties, compute_torque_study, design_load_solids
from headdesign.dynamics import build_ramp_cruise


def _paper_run(head):
    return build_ramp_cruise("tilt", math.pi / 3, 0.5, math.radians(90), joints=head.joint_names)


def _study(design):
    head = build_head_model(design)
    asm = build_assembly(design)
    res = compute_torque_study(head, _paper_run(head), "tilt", (0, 90), load_joints=("tilt",),
                               solids_for=lambda j, q: design_load_solids(head, asm, j, q))
    return head, asm, res


def test_pinocchio_matches_eq3_to_1e9(design):
    """Eq. 3 is exact on these models (pans at 0, CoM in the axis' vertical plane)."""
    _, _, res = _study(design)
    check = compute_eq3_check(design, res)
    assert check["max_relative_difference"] < 1e-9


def test_eq3_closed_form_at_the_readouts(design):
    head, _, res = _study(design)
    L = res.load["tilt"]
    g = np.linalg.norm(head.gravity_vector_m_s2)
    alpha = (math.pi / 3) / 0.5
    # At 0 deg only inertia; at 90 deg only gravity (cruise): T = J alpha and T = m g D.
    assert res.readouts["tilt"]["0"] == pytest.approx(L.J_kgm2 * alpha, rel=1e-9)
    assert res.readouts["tilt"]["90"] == pytest.approx(-L.mass_kg * L.com_height_m * g, rel=1e-9)


def test_generalized_gravity_equals_static_rnea(design):
    head = build_head_model(design)
    rng = np.random.default_rng(7)
    for _ in range(10):
        q = rng.uniform(-1.0, 1.0, head.model.nq)
        zero = np.zeros(head.model.nv)
        g = pin.computeGeneralizedGravity(head.model, head.data, q)
        np.testing.assert_allclose(g, pin.rnea(head.model, head.data, q, zero, zero), rtol=1e-12, atol=1e-14)


def test_rnea_equals_mass_matrix_times_a_plus_nle(design):
    head = build_head_model(design)
    rng = np.random.default_rng(11)
    q, v, a = (rng.uniform(-1, 1, head.model.nv) for _ in range(3))
    M = pin.crba(head.model, head.data, q)
    M = np.triu(M) + np.triu(M, 1).T
    nle = pin.nonLinearEffects(head.model, head.data, q, v)
    np.testing.assert_allclose(pin.rnea(head.model, head.data, q, v, a), M @ a + nle, rtol=1e-10, atol=1e-13)


def test_work_equals_energy_change(design):
    """Integral of tau * qdot over the run == change of kinetic + potential energy."""
    head, _, res = _study(design)
    tr = res.trajectory
    q0, v0 = tr.q(0.0)[0], tr.v(0.0)[0]
    q1, v1 = tr.q(tr.duration_s)[0], tr.v(tr.duration_s)[0]

    def energy(q, v):
        return pin.computeKineticEnergy(head.model, head.data, q, v) + pin.computePotentialEnergy(head.model, head.data, q)

    assert sum(res.energy_J.values()) == pytest.approx(energy(q1, v1) - energy(q0, v0), rel=1e-9)


def test_load_split_identity(design):
    """m_u r_u - m_d r_d == m * (CoM height), and m_u + m_d == m (Fig. 4)."""
    _, _, res = _study(design)
    L = res.load["tilt"]
    assert L.split_exact
    assert L.m_up_kg + L.m_down_kg == pytest.approx(L.mass_kg, rel=1e-12)
    assert L.m_up_kg * L.r_up_m - L.m_down_kg * L.r_down_m == pytest.approx(L.mass_kg * L.com_height_m, rel=1e-8, abs=1e-12)
    assert L.J_kgm2 == pytest.approx(L.Jc_kgm2 + L.mass_kg * L.D_m**2, rel=1e-12)  # Eq. 1


def test_crba_inertia_equals_parts_inertia(design):
    _, _, res = _study(design)
    check = compute_eq3_check(design, res)
    assert res.load["tilt"].J_kgm2 == pytest.approx(check["J_from_parts_kgm2"], rel=1e-9)


def test_center_symmetric_needs_less_torque(bbcpd, low_cog):
    _, _, a = _study(bbcpd)
    _, _, b = _study(low_cog)
    assert a.load["tilt"].D_m < 0.1 * b.load["tilt"].D_m
    assert a.peak_Nm["tilt"] < 0.05 * b.peak_Nm["tilt"]
    assert a.load["tilt"].mass_kg == pytest.approx(b.load["tilt"].mass_kg, rel=1e-12)  # same parts


def test_finite_difference_of_the_readout(bbcpd):
    """d tau / d theta at 90 deg during cruise is m g D cos(90) = 0, at 45 deg it is m g D cos 45."""
    head, _, res = _study(bbcpd)
    L = res.load["tilt"]
    g = np.linalg.norm(head.gravity_vector_m_s2)
    q = head.neutral()
    v = np.zeros(3)
    v[0] = math.pi / 3
    h = 1e-6
    iq = head.q_index("tilt")

    def tau(th):
        qq = q.copy()
        qq[iq] = th
        return pin.rnea(head.model, head.data, qq, v, np.zeros(3))[0]

    d = (tau(math.pi / 4 + h) - tau(math.pi / 4 - h)) / (2 * h)
    assert d == pytest.approx(-L.mass_kg * L.com_height_m * g * math.cos(math.pi / 4), rel=1e-6)


def test_pans_feel_no_torque_in_the_paper_run(design):
    _, _, res = _study(design)
    assert res.peak_Nm["left_pan"] < 1e-12 and res.peak_Nm["right_pan"] < 1e-12


def test_pan_torques_of_a_mirrored_vergence(bbcpd):
    """Both pans turning mirror-wise (a vergence) with the tilt held at 40 deg: each pan's torque
    is its link's inertia about its axis times its acceleration, the same magnitude on both
    (the stacks are mirror images, their CoM on the axis: gravity does not act about it), with
    J computed by hand from the boxes of the pose module and the camera."""
    from headdesign.dynamics import build_saccade

    head = build_head_model(bbcpd)
    tr = build_saccade({"left_pan": (-0.5, 0.5), "right_pan": (0.5, -0.5)}, 3.0, 30.0, 300.0, joints=head.joint_names,
                       hold_rad={"tilt": 0.7})
    res = compute_torque_study(head, tr)
    left, right = res.torque("left_pan"), res.torque("right_pan")
    np.testing.assert_allclose(np.abs(left), np.abs(right), rtol=1e-9, atol=1e-12)
    c = bbcpd.catalogue
    J = sum(comp.mass_kg * (comp.size_m[0] ** 2 + comp.size_m[1] ** 2) / 12 for comp in (c.pose_module, c.camera))
    acc = res.a_rad_s2[:, tr.column("left_pan")]
    np.testing.assert_allclose(left, J * acc, rtol=1e-9, atol=1e-12)
    assert np.max(np.abs(left)) > 1e-3  # a real torque, not zeros
    assert res.peak_Nm["tilt"] > 0.01  # the tilt holds the tilted load against gravity


def test_load_properties_without_solids_fall_back_to_bodies(bbcpd):
    head = build_head_model(bbcpd)
    L = compute_load_properties(head, "tilt")
    assert L.split_exact is False
    assert L.m_up_kg + L.m_down_kg == pytest.approx(L.mass_kg, rel=1e-12)


def _pendulum(axis="0 1 0", com=(0.03, 0.02, -0.08), m=0.7, I=2e-3, second=None):
    from headdesign.dynamics import build_model_from_xml

    extra = ""
    if second:  # a second body further along, below the axis, on its own fixed joint
        extra = (f'<link name="tip"><inertial><origin xyz="{second[0]} {second[1]} {second[2]}"/><mass value="{second[3]}"/>'
                 f'<inertia ixx="1e-5" iyy="1e-5" izz="1e-5" ixy="0" ixz="0" iyz="0"/></inertial></link>'
                 '<joint name="tipj" type="revolute"><parent link="arm"/><child link="tip"/><axis xyz="1 0 0"/>'
                 '<limit lower="-1" upper="1" effort="1" velocity="1"/></joint>')
    xml = f"""<robot name="p"><link name="base"/>
      <link name="arm"><inertial><origin xyz="{com[0]} {com[1]} {com[2]}"/><mass value="{m}"/>
        <inertia ixx="{I}" iyy="{I}" izz="{I}" ixy="0" ixz="0" iyz="0"/></inertial></link>
      <joint name="j" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="{axis}"/>
        <limit lower="-3" upper="3" effort="10" velocity="5"/></joint>{extra}</robot>"""
    return build_model_from_xml(xml)


def test_load_properties_of_a_pendulum_in_closed_form():
    """D is the CoM's distance from the axis (its component along the axis does not count), J
    the parallel-axis inertia, the CoM height its component along 'up' perpendicular to the
    axis; at another posture of the studied joint the CoM turns about the axis, D stays."""
    m, com, I = 0.7, np.array([0.03, 0.02, -0.08]), 2e-3
    head = _pendulum()
    p = compute_load_properties(head, "j")
    D = math.hypot(com[0], com[2])  # y, along the axis, is not a lever
    assert p.mass_kg == pytest.approx(m) and p.D_m == pytest.approx(D, rel=1e-12)
    assert p.J_kgm2 == pytest.approx(I + m * D**2, rel=1e-12) and p.Jc_kgm2 == pytest.approx(I, rel=1e-12)
    assert p.com_height_m == pytest.approx(com[2], rel=1e-12)  # gravity along -z: up is +z
    turned = compute_load_properties(head, "j", np.array([0.4]))
    assert turned.D_m == pytest.approx(D, rel=1e-12)
    # A rotation by 0.4 rad about +y takes (x, z) to (x cos + z sin, -x sin + z cos).
    assert turned.com_height_m == pytest.approx(-com[0] * math.sin(0.4) + com[2] * math.cos(0.4), rel=1e-12)


def test_load_split_above_and_below_the_axis():
    """Two bodies, one above the axis and one below: the split puts each whole on its side,
    with its height above (or depth below) the axis."""
    head = _pendulum(com=(0.0, 0.0, 0.05), m=0.4, second=(0.0, 0.0, -0.12, 0.25))
    p = compute_load_properties(head, "j", np.zeros(2))
    assert p.m_up_kg == pytest.approx(0.4) and p.m_down_kg == pytest.approx(0.25)
    assert p.r_up_m == pytest.approx(0.05) and p.r_down_m == pytest.approx(0.12)
    none_below = compute_load_properties(_pendulum(com=(0.0, 0.0, 0.05)), "j")
    assert none_below.m_down_kg == 0.0 and none_below.r_down_m == 0.0


def test_up_is_perpendicular_to_an_oblique_or_vertical_axis():
    from headdesign.dynamics.load_properties import _up_perpendicular

    head = _pendulum()
    a = np.array([0.0, 0.6, 0.8])  # oblique: up is +z with its part along a removed, normalised
    want = np.array([0.0, 0.0, 1.0]) - a * 0.8
    np.testing.assert_allclose(_up_perpendicular(head, a), want / np.linalg.norm(want), atol=1e-12)
    for v in (np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, -1.0])):  # vertical: any unit perpendicular
        u = _up_perpendicular(head, v)
        assert abs(u @ v) < 1e-12 and np.linalg.norm(u) == pytest.approx(1.0)
    import pinocchio as pin

    sideways = _pendulum()
    sideways.model.gravity = pin.Motion(np.array([-9.81, 0.0, 0.0]), np.zeros(3))  # gravity along -x: the x axis is vertical
    for v in (np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.6, 0.8])):
        u = _up_perpendicular(sideways, v)
        assert abs(u @ v) < 1e-12 and np.linalg.norm(u) == pytest.approx(1.0)
    np.testing.assert_allclose(_up_perpendicular(sideways, np.array([0.0, 0.6, 0.8])), [1.0, 0.0, 0.0], atol=1e-12)


def test_a_held_pendulum_needs_its_static_torque_throughout():
    """Held still at 0.4 rad for 2 s, a pendulum needs its gravity torque (Pinocchio's
    generalised gravity), constant: peak = RMS = |τ|, zero work; the JSON carries the same
    numbers in SI, and the figure plots them."""
    import matplotlib.pyplot as plt
    import pinocchio as pin

    from headdesign.dynamics import build_spline

    head = _pendulum()
    q0 = 0.4
    tau = float(pin.computeGeneralizedGravity(head.model, head.data, np.array([q0]))[0])
    traj = build_spline([0.0, 0.5, 1.0, 2.0], np.full((4, 1), q0), ("j",), "hold")
    res = compute_torque_study(head, traj, "j", (math.degrees(q0),), load_joints=("j",))
    assert res.peak_Nm["j"] == pytest.approx(abs(tau), rel=1e-9)
    assert res.rms_Nm["j"] == pytest.approx(abs(tau), rel=1e-9)
    assert abs(res.energy_J["j"]) < 1e-9
    assert res.t_s[0] == 0.0 and res.t_s[-1] == pytest.approx(2.0) and np.all(np.diff(res.t_s) > 0)
    d = res.to_dict()
    assert set(d) == {"schema_version", "units", "name", "title", "source", "trajectory", "duration_s", "joints"}
    assert d["schema_version"] == 1 and d["trajectory"] == "hold" and d["name"] == "p"
    assert d["duration_s"] == pytest.approx(2.0) and d["units"].startswith("SI")
    j = d["joints"]["j"]
    assert (j["peak_Nm"], j["rms_Nm"], j["energy_J"]) == (res.peak_Nm["j"], res.rms_Nm["j"], res.energy_J["j"])
    assert list(j["torque_at_deg"].values()) == pytest.approx([tau], rel=1e-9)
    assert j["load"]["mass_kg"] == pytest.approx(0.7) and json.dumps(d)
    fig = res.plot_all()
    lines = [ln for ax in fig.axes for ln in ax.get_lines()]
    assert any(np.allclose(ln.get_ydata(), tau, rtol=1e-9) for ln in lines)
    assert [ax.get_ylabel() for ax in fig.axes] == ["angle (deg)", "joint torque (N·m)"] and fig.axes[0].get_title() == "p"
    assert fig.axes[1].get_xlabel() == "time (s)" and fig.axes[0].get_legend() is None  # nothing moves: no angle to label
    plt.close(fig)


def test_a_move_may_end_exactly_on_a_joint_limit_but_not_beyond():
    from headdesign.dynamics import build_trapezoid, check_within_limits

    head = _pendulum()
    hi = float(head.model.upperPositionLimit[0])
    check_within_limits(head, build_trapezoid("j", 0.0, hi, 1.0, 4.0, ("j",)))  # exactly to the limit
    with pytest.raises(StudyError) as e:
        check_within_limits(head, build_trapezoid("j", 0.0, hi + 0.01, 1.0, 4.0, ("j",)), "study.toml")
    assert e.value.field == "profile" and "'j' moves over" in e.value.reason and e.value.file == "study.toml"
