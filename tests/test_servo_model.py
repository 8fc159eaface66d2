"""Servo model: exact ZOH step, python-control nlsys == batch simulator, load from Pinocchio."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from scipy.signal import cont2discrete

from headdesign.dynamics import build_head_model
from headdesign.servo import (
    delay_command, Gains, ServoLoad, ServoModelError, build_closed_loop_nlsys, build_loop_tf, compute_servo_load, initial_state,
    load_servo_model, simulate, step_command, zoh_step,
)


@pytest.fixture(scope="module")
def servo(root):
    return load_servo_model(root / "studies" / "servos" / "ht_s_4315.toml")


def test_nominal_model_matches_the_catalogue_spec(servo, bbcpd):
    p = servo.parameters
    assert p.stall_torque_Nm == pytest.approx(bbcpd.catalogue.servo.stall_torque_Nm, rel=0.01)
    assert p.no_load_speed_rad_s == pytest.approx(bbcpd.catalogue.servo.no_load_speed_rad_s, rel=0.01)
    assert math.degrees(p.resolution_rad) == pytest.approx(0.022, abs=5e-5)
    assert all(src.strip() for src in servo.sources.values())


@pytest.mark.parametrize("b", [0.8, 0.005, 0.0])
def test_zoh_step_equals_scipy_cont2discrete(b):
    J, Ts = 0.03, 1e-3
    A = np.array([[0.0, 1.0], [0.0, -b / J]])
    B = np.array([[0.0], [1.0 / J]])
    Ad, Bd, *_ = cont2discrete((A, B, np.eye(2), np.zeros((2, 1))), Ts, method="zoh")
    x = np.array([0.3, -1.2])
    w = 0.7
    ref = Ad @ x + Bd[:, 0] * w
    th, om = zoh_step(x[0], x[1], w, b, J, Ts)
    np.testing.assert_allclose([th, om], ref, rtol=1e-10, atol=1e-14)


def test_nlsys_matches_the_batch_simulator(servo):
    import control as ct

    p = servo.parameters
    load = ServoLoad("tilt", 0.06, 3.5, 0.0)
    g = Gains(60.0, 80.0, 1.5)
    cmd = step_command(math.radians(20), 0.4, p.sample_period_s, start_rad=math.radians(30))
    r = simulate(p, load, (g.kp, g.ki, g.kd), cmd)
    d = int(math.ceil(p.latency_s / p.sample_period_s - 1e-9))
    seen = np.concatenate([np.full(d, cmd[0]), cmd[:-d]])
    resp = ct.input_output_response(build_closed_loop_nlsys(p, load, g), r.t_s, seen, initial_state(p, load, g, cmd[0]))
    np.testing.assert_allclose(resp.outputs[0], r.position_rad[:, 0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(resp.outputs[2], r.duty[:, 0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(resp.outputs[3], r.current_A[:, 0], rtol=0, atol=1e-12)


def test_batch_equals_one_by_one(servo):
    p = servo.parameters
    load = ServoLoad("left_pan", 6e-4)
    cmd = step_command(math.radians(10), 0.3, p.sample_period_s)
    kps = np.array([5.0, 50.0, 200.0])
    batch = simulate(p, load, (kps, 2.0, 0.5), cmd)
    for i, kp in enumerate(kps):
        one = simulate(p, load, (kp, 2.0, 0.5), cmd)
        np.testing.assert_array_equal(batch.position_rad[:, i], one.position_rad[:, 0])


def test_saturation_and_current_limit_hold(servo):
    p = servo.parameters
    load = ServoLoad("tilt", 0.06, 3.5, 0.0)
    r = simulate(p, load, (500.0, 0.0, 0.0), step_command(math.radians(45), 0.5, p.sample_period_s))
    assert np.max(np.abs(r.duty)) <= 1.0
    assert np.max(np.abs(r.current_A)) <= p.current_limit_A * (1 + 1e-12)
    # Speed never exceeds the no-load speed.
    v = np.diff(r.position_rad[:, 0]) / p.sample_period_s
    assert np.max(np.abs(v)) <= p.no_load_speed_rad_s * 1.001


def test_static_friction_holds_a_small_error(servo):
    """P-only: the servo stalls where Kp·e·k_v no longer beats static friction."""
    p = servo.parameters
    kp = 2.0
    r = simulate(p, ServoLoad("left_pan", 6e-4), (kp, 0.0, 0.0), step_command(math.radians(5), 1.0, p.sample_period_s))
    err = math.radians(5) - r.position_rad[-1, 0]
    assert 0 < err <= p.static_friction_Nm / (p.torque_per_duty_Nm * kp) + p.resolution_rad


def test_load_from_pinocchio(bbcpd, low_cog):
    for d in (bbcpd, low_cog):
        head = build_head_model(d)
        L = compute_servo_load(head, "tilt")
        M = pin.crba(head.model, head.data, head.neutral())
        assert L.inertia_kgm2 == pytest.approx(M[head.v_index("tilt"), head.v_index("tilt")], rel=1e-12)
        rng = np.random.default_rng(3)
        for th in rng.uniform(-1.5, 1.5, 5):
            q = head.neutral()
            q[head.q_index("tilt")] = th
            g = pin.computeGeneralizedGravity(head.model, head.data, q)[head.v_index("tilt")]
            assert float(L.gravity_Nm(th)) == pytest.approx(g, rel=1e-9, abs=1e-12)
    assert compute_servo_load(build_head_model(bbcpd), "left_pan").gravity_amplitude_Nm == pytest.approx(0.0, abs=1e-12)


def test_pans_and_tilt_carry_different_loads(bbcpd, low_cog):
    pb, pl = build_head_model(bbcpd), build_head_model(low_cog)
    assert compute_servo_load(pb, "tilt").inertia_kgm2 < compute_servo_load(pl, "tilt").inertia_kgm2 / 2
    assert compute_servo_load(pb, "left_pan").inertia_kgm2 == pytest.approx(compute_servo_load(pl, "left_pan").inertia_kgm2, rel=1e-12)
    assert compute_servo_load(pb, "left_pan").inertia_kgm2 < compute_servo_load(pb, "tilt").inertia_kgm2 / 10


def test_linear_loop_has_an_integrator(servo):
    L = build_loop_tf(servo.parameters, ServoLoad("tilt", 0.02), Gains(10.0, 5.0, 0.1))
    assert L.isdtime()
    assert np.sum(np.isclose(L.poles(), 1.0, atol=1e-9)) == 2  # plant integrator + PID integrator


@pytest.mark.parametrize("edit, field", [
    ("resistance_ohm = { value = 4.6", "resistance_ohm = { value = -4.6"),
    ("gear_efficiency = { value = 0.70", "gear_efficiency = { value = 1.7"),
    ('static_friction_Nm = { value = 0.05', 'static_friction_Nm = { value = 0.01'),
])
def test_non_physical_model_files(root, tmp_path, edit, field):
    text = (root / "studies" / "servos" / "ht_s_4315.toml").read_text()
    assert edit in text
    p = tmp_path / "m.toml"
    p.write_text(text.replace(edit, field))
    with pytest.raises(ServoModelError) as info:
        load_servo_model(p)
    assert info.value.file.endswith("m.toml")
    assert info.value.field.startswith("parameters.")


def test_missing_parameter_and_source(root, tmp_path):
    text = (root / "studies" / "servos" / "ht_s_4315.toml").read_text()
    lines = [ln for ln in text.splitlines() if not ln.startswith("latency_s")]
    p = tmp_path / "m.toml"
    p.write_text("\n".join(lines))
    with pytest.raises(ServoModelError, match="missing"):
        load_servo_model(p)
    p.write_text(text.replace('source = "assumed: 1 kHz firmware position loop"', 'source = " "'))
    with pytest.raises(ServoModelError, match="say where"):
        load_servo_model(p)


def test_model_file_round_trip(servo, tmp_path):
    from headdesign.servo import save_servo_model

    p = save_servo_model(servo, tmp_path / "copy.toml")
    again = load_servo_model(p)
    assert again.parameters == servo.parameters
    assert again.sources == servo.sources


def test_p_only_start_sags_under_gravity(servo):
    """Without integral action the servo cannot hold gravity at zero error: it starts sagged
    by the error where Kp·e·k_v balances the gravity torque (and stays there)."""
    p = servo.parameters
    load = ServoLoad("tilt", 0.06, 3.5, 0.0)
    post = math.radians(70)
    kp = 20.0
    cmd = np.full(200, post)
    r = simulate(p, load, (kp, 0.0, 0.0), cmd)
    sag = load.gravity_Nm(post) / p.torque_per_duty_Nm / kp
    assert r.position_rad[0, 0] == pytest.approx(post - sag, rel=1e-12)
    assert abs(r.position_rad[-1, 0] - (post - sag)) < 3 * p.resolution_rad


def test_delay_command_rounds_up_to_a_sample(servo):
    cmd = np.r_[np.zeros(5), np.ones(5)]
    np.testing.assert_array_equal(delay_command(cmd, 0.0015, 0.001), np.r_[np.zeros(7), np.ones(3)])
    np.testing.assert_array_equal(delay_command(cmd, 0.0, 0.001), cmd)


def test_register_values(servo):
    fw = servo.firmware
    regs = fw.to_registers(*fw.from_firmware(5.75, 113.0, 0.5))
    assert regs == {"Kp": 575, "Ki": 11300, "Kd": 50}
    too_big = fw.to_registers(*fw.from_firmware(1.0, 2.0**fw.register_bits, 0.0))
    assert too_big["Ki"] is None and too_big["Kp"] == 100


def test_servo_load_of_a_pendulum_is_its_closed_form():
    """A rigid pendulum on a revolute y joint, its CoM at (x, z) = (0.03, -0.08) m: the inertia
    about the axis is I_yy + m(x² + z²) (parallel axes), the holding torque m·g·(x cos θ − z sin θ)
    = A sin(θ + φ) with A = m·g·√(x² + z²) — and the load's gravity_Nm equals Pinocchio's
    generalised gravity at any angle, not only at the two it was identified from."""
    import pinocchio as pin

    from headdesign.dynamics import build_model_from_xml
    from headdesign.servo import compute_servo_load

    m, x, z, Iyy = 0.7, 0.03, -0.08, 2e-3
    xml = f"""<robot name="pendulum">
      <link name="base"/>
      <link name="arm"><inertial><origin xyz="{x} 0 {z}"/><mass value="{m}"/>
        <inertia ixx="{Iyy}" iyy="{Iyy}" izz="{Iyy}" ixy="0" ixz="0" iyz="0"/></inertial></link>
      <joint name="j" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="0 1 0"/>
        <limit lower="-3" upper="3" effort="10" velocity="5"/></joint></robot>"""
    head = build_model_from_xml(xml)
    load = compute_servo_load(head, "j")
    g0 = float(np.linalg.norm(head.model.gravity.linear))
    assert load.inertia_kgm2 == pytest.approx(Iyy + m * (x**2 + z**2), rel=1e-12)
    assert load.gravity_amplitude_Nm == pytest.approx(m * g0 * math.hypot(x, z), rel=1e-12)
    assert "pendulum" in load.source and load.joint == "j"
    for th in np.linspace(-2.5, 2.5, 7):
        q = np.array([th])
        want = float(pin.computeGeneralizedGravity(head.model, head.data, q)[0])
        assert float(load.gravity_Nm(th)) == pytest.approx(want, abs=1e-12)
    assert compute_servo_load(head, "j", source="bench").source == "bench"
    flat = build_model_from_xml(xml.replace(f'xyz="{x} 0 {z}"', 'xyz="0 0 0"'))
    fl = compute_servo_load(flat, "j")
    assert fl.gravity_amplitude_Nm < 1e-12 and fl.gravity_phase_rad == 0.0


@pytest.mark.parametrize("name, value, ok", [
    ("resistance_ohm", 0.0, False), ("resistance_ohm", -1.0, False), ("resistance_ohm", float("nan"), False),
    ("supply_voltage_V", True, False), ("sample_period_s", 1e-9, True),
    ("viscous_friction_Nms_rad", 0.0, True), ("viscous_friction_Nms_rad", -1e-9, False), ("latency_s", -1e-9, False),
    ("gear_efficiency", 1.0, True), ("gear_efficiency", 0.0, False), ("gear_efficiency", 1.0 + 1e-12, False),
    ("pwm_deadband", 0.999, True), ("pwm_deadband", 1.0, False),
    ("encoder_counts", 2, True), ("encoder_counts", 1, False), ("encoder_counts", 2.5, False),
    ("static_friction_Nm", 0.04, True), ("static_friction_Nm", 0.0399, False),  # Coulomb friction is 0.04
])
def test_a_parameter_out_of_its_range_names_its_field(servo, name, value, ok):
    """Each parameter's physical range, at its boundary: the error names the parameter and says
    why (a servo model with a zero resistance or a gear that makes energy is refused)."""
    from dataclasses import replace

    from headdesign.servo import ServoModelError

    p = servo.parameters
    assert p.coulomb_friction_Nm == 0.04
    if ok:
        assert getattr(replace(p, **{name: value}), name) == value
        return
    with pytest.raises(ServoModelError) as e:
        replace(p, **{name: value})
    assert e.value.field == f"parameters.{name}" and e.value.file == "<memory>"
    assert ("must be" in e.value.reason) and (repr(value) in e.value.reason or str(value) in e.value.reason or name == "static_friction_Nm")


def test_gain_registers_hold_what_fits(servo):
    """Register = firmware gain x scale, rounded; 0 .. 2^bits − 1 fit, one more does not."""
    from dataclasses import replace

    fw = replace(servo.firmware, kp_unit=1.0, ki_unit=1.0, kd_unit=1.0, register_bits=8, register_scale=1.0)
    assert fw.to_registers(255.0, 0.0, 0.4) == {"Kp": 255, "Ki": 0, "Kd": 0}
    assert fw.to_registers(256.0, -1.0, 1.6) == {"Kp": None, "Ki": None, "Kd": 2}
    assert fw.from_firmware(*fw.to_firmware(3.0, 4.0, 5.0).values()) == (3.0, 4.0, 5.0)


def test_step_command_in_closed_form():
    from headdesign.servo import step_command

    c = step_command(0.5, 0.01, 1e-3, start_rad=0.2, t_step_s=0.004)
    assert len(c) == 11  # t = 0, 1 ms, ..., 10 ms
    assert c.tolist() == [0.2] * 4 + [0.7] * 7  # the sample at exactly t_step has stepped


def test_delay_command_per_column_and_at_the_ends():
    """Column b sees the command ceil(latency_b / Ts) samples late; before the first sample it
    sees the first command (the servo was settled there)."""
    from headdesign.servo import delay_command

    cmd = np.column_stack([np.arange(6.0), 10 + np.arange(6.0), 20 + np.arange(6.0)])
    got = delay_command(cmd, np.array([0.0, 2.5e-3, 7e-3]), 1e-3)
    assert got[:, 0].tolist() == [0, 1, 2, 3, 4, 5]
    assert got[:, 1].tolist() == [10, 10, 10, 10, 11, 12]  # 2.5 ms -> 3 samples
    assert got[:, 2].tolist() == [20] * 6  # later than the run: the first command throughout
    assert delay_command([1, 2, 3], 1e-3, 1e-3).tolist() == [1.0, 1.0, 2.0]


def test_simulate_starts_where_it_is_told_and_broadcasts_both_ways(servo):
    """theta0 is where the servo rests before the run (not the first command); a single command
    column drives a batch of gains, and a batch of commands a single gain set, each column as
    if run alone; the returned command is the one given."""
    load = ServoLoad("left_pan", 6e-4)
    cmd = step_command(math.radians(2), 0.05, 1e-3, start_rad=0.1)
    r = simulate(servo.parameters, load, (8.0, 5.0, 0.05), cmd, theta0_rad=0.3)
    assert r.position_rad[0, 0] == pytest.approx(0.3, abs=1e-12)
    np.testing.assert_array_equal(r.command_rad[:, 0], cmd)
    kp = np.array([4.0, 8.0, 16.0])
    batch = simulate(servo.parameters, load, (kp, 5.0, 0.05), cmd)
    cmds = np.column_stack([cmd, cmd + 0.1, cmd - 0.2])
    batch2 = simulate(servo.parameters, load, (8.0, 5.0, 0.05), cmds)
    for b in range(3):
        one = simulate(servo.parameters, load, (kp[b], 5.0, 0.05), cmd)
        np.testing.assert_allclose(batch.position_rad[:, b], one.position_rad[:, 0], rtol=0, atol=1e-15)
        one2 = simulate(servo.parameters, load, (8.0, 5.0, 0.05), cmds[:, b])
        np.testing.assert_allclose(batch2.position_rad[:, b], one2.position_rad[:, 0], rtol=0, atol=1e-15)


def test_encoder_jitter_has_the_asked_spread_and_its_own_generator(servo):
    """The measured position is the true one plus Gaussian jitter, quantised: its error has the
    spread sqrt(σ² + q²/12) and no bias; the same generator state repeats the run, another
    does not; without jitter the measurement is the quantised truth."""
    load = ServoLoad("left_pan", 6e-4)
    cmd = np.zeros(4000)
    q = servo.parameters.resolution_rad
    sigma = 3 * q
    r = simulate(servo.parameters, load, (8.0, 5.0, 0.05), cmd, noise_rad=sigma, rng=np.random.default_rng(7))
    err = r.measured_rad[:, 0] - r.position_rad[:, 0]
    assert np.std(err) == pytest.approx(math.sqrt(sigma**2 + q**2 / 12), rel=0.06)
    assert abs(np.mean(err)) < 4 * sigma / math.sqrt(len(err))
    again = simulate(servo.parameters, load, (8.0, 5.0, 0.05), cmd, noise_rad=sigma, rng=np.random.default_rng(7))
    np.testing.assert_array_equal(again.measured_rad, r.measured_rad)
    other = simulate(servo.parameters, load, (8.0, 5.0, 0.05), cmd, noise_rad=sigma, rng=np.random.default_rng(8))
    assert not np.array_equal(other.measured_rad, r.measured_rad)
    clean = simulate(servo.parameters, load, (8.0, 5.0, 0.05), cmd)
    np.testing.assert_array_equal(clean.measured_rad, np.round(clean.position_rad / q) * q)
