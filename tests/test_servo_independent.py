"""The servo model against truths written without it: an independent integration of the
continuous plant (scipy's solve_ivp, events for stiction) with the firmware sampled, and the
linear loop built from the parameters with python-control.

A model that drives the motor too weakly, mis-states friction or mis-discretises the plant
fails here, not only where the model is compared with itself.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from headdesign.servo import (
    Gains,
    ServoLoad,
    build_loop_tf,
    compute_margins,
    compute_step_metrics,
    load_servo_model,
    simulate,
    step_command,
)
from headdesign.servo import StepSpec

from conftest import STUDIES


@pytest.fixture(scope="module")
def servo():
    return load_servo_model(STUDIES / "servos" / "ht_s_4315.toml")



def independent_response(p, load, gains, cmd, theta0, integ0):
    """The servo's response, formulated and integrated independently of headdesign.servo:
    the continuous plant J·ω' = η·N·Kt·i − b·ω − τ_c·sign(ω) − A·sin(θ + φ) with the current
    i = clip((V·u − Kt·N·ω)/R, ±I_max) solved by solve_ivp (DOP853) across each firmware sample,
    friction handled by an event where ω reaches 0 (it sticks there while static friction holds
    the net drive); the firmware PID of Eq. 14 sampled every Ts on the quantised position,
    backward-Euler integral with conditional integration, the duty clipped to ±1 and its
    deadband; the command seen after the latency (whole samples). From the parameter names
    only: no lumped quantity of the servo model is used."""
    Ts = p.sample_period_s
    q = 2 * math.pi / p.encoder_counts
    N, Kt, R, V, eta = p.gear_ratio, p.torque_constant_Nm_A, p.resistance_ohm, p.supply_voltage_V, p.gear_efficiency
    J = load.inertia_kgm2 + N**2 * p.rotor_inertia_kgm2
    kp, ki, kd = gains
    delay = math.ceil(p.latency_s / Ts - 1e-9)
    K = len(cmd)
    seen = np.array([cmd[max(k - delay, 0)] for k in range(K)])

    def drive(w, u):
        i = min(max((V * u - Kt * N * w) / R, -p.current_limit_A), p.current_limit_A)
        return eta * N * Kt * i

    def grav(th):
        return load.gravity_amplitude_Nm * math.sin(th + load.gravity_phase_rad)

    def sample(th, w, u):
        t = 0.0
        while t < Ts - 1e-15:
            if w == 0.0:
                net = drive(0.0, u) - grav(th)
                if abs(net) <= p.static_friction_Nm:
                    return th, 0.0
                s = math.copysign(1.0, net)
            else:
                s = math.copysign(1.0, w)

            def rhs(_, x, s=s):
                return [x[1], (drive(x[1], u) - p.viscous_friction_Nms_rad * x[1] - p.coulomb_friction_Nm * s - grav(x[0])) / J]

            def stop(_, x, s=s):
                return s * x[1]

            stop.terminal, stop.direction = True, -1
            sol = solve_ivp(rhs, (t, Ts), [th, w], events=stop, method="DOP853", rtol=1e-11, atol=1e-14)
            if sol.t_events[0].size:
                t, th, w = float(sol.t_events[0][0]), float(sol.y_events[0][0][0]), 0.0
            else:
                th, w, t = float(sol.y[0, -1]), float(sol.y[1, -1]), Ts
        return th, w

    th, w, integ = theta0, 0.0, integ0
    e_prev = seen[0] - round(th / q) * q
    out = np.empty(K)
    for k in range(K):
        out[k] = th
        y = round(th / q) * q
        e = seen[k] - y
        d = (e - e_prev) / Ts
        integ_new = integ + e * Ts
        u_raw = kp * e + ki * integ_new + kd * d
        if not (abs(u_raw) > 1.0 and math.copysign(1, u_raw) == math.copysign(1, e)):
            integ = integ_new
        u = min(max(kp * e + ki * integ + kd * d, -1.0), 1.0)
        u_eff = 0.0 if abs(u) < p.pwm_deadband else u
        e_prev = e
        th, w = sample(th, w, u_eff)
    return out


CASES = {
    # name: (load, gains SI, step, start posture, duration)
    "bbcpd tilt, 20 deg (current-limited)": (ServoLoad("tilt", 0.0224, 0.049, 0.0), (60.0, 80.0, 1.5), 20.0, 30.0, 0.5),
    "pan, 1 deg creep (friction-dominated)": (ServoLoad("left_pan", 6e-4), (5.0, 20.0, 0.05), 1.0, 0.0, 0.6),
    "pan, 2 deg at low gains (sticks)": (ServoLoad("left_pan", 6e-4), (2.0, 5.0, 0.0), 2.0, 0.0, 1.0),
    "low-CoG tilt, 20 deg against gravity": (ServoLoad("tilt", 0.06, 3.5, 0.0), (60.0, 80.0, 1.5), 20.0, 50.0, 0.8),
}


@pytest.mark.parametrize("case", list(CASES))
def test_model_follows_an_independent_integration(servo, case):
    """Position traces agree to quantisation: at most 1.5 encoder counts apart anywhere and
    0.6 counts RMS (the model holds gravity and the current regime over a sample, the ODE
    does not; the quantised feedback turns that into the odd count)."""
    load, gains, amp_deg, start_deg, dur = CASES[case]
    p = servo.parameters
    cmd = step_command(math.radians(amp_deg), dur, p.sample_period_s, math.radians(start_deg))
    model = simulate(p, load, gains, cmd).position_rad[:, 0]
    integ0 = load.gravity_Nm(math.radians(start_deg)) / p.torque_per_duty_Nm / gains[1]  # settled at the start
    truth = independent_response(p, load, gains, cmd, model[0], integ0)
    d = (model - truth) / p.resolution_rad
    rms, worst = float(np.sqrt(np.mean(d**2))), float(np.max(np.abs(d)))
    assert worst <= 1.5 and rms <= 0.6, (
        f"{case}: the servo model and an independent solve_ivp integration differ by {worst:.2f} counts at worst, "
        f"{rms:.2f} counts RMS (allowed 1.5 and 0.6): the model's motor, friction or integration is off")
    # The same responses give the same step metrics.
    spec = StepSpec(amplitude_rad=math.radians(amp_deg), duration_s=dur, hold_s=0.2)
    t = np.arange(len(cmd)) * p.sample_period_s
    a, b = (compute_step_metrics(t, x, math.radians(start_deg), spec) for x in (model, truth))
    assert a.overshoot_rad == pytest.approx(b.overshoot_rad, abs=2 * p.resolution_rad)
    if math.isfinite(a.settling_time_s) or math.isfinite(b.settling_time_s):
        assert a.settling_time_s == pytest.approx(b.settling_time_s, abs=0.01), f"{case}: settling times differ"


def _linear(p):
    """The servo with everything nonlinear taken out: no friction, no deadband, no latency,
    no current limit, a fine encoder."""
    return replace(p, coulomb_friction_Nm=0.0, static_friction_Nm=0.0, pwm_deadband=0.0, latency_s=0.0,
                   current_limit_A=1e6, encoder_counts=2**40)


def _loop_from_parameters(p, load, g):
    """L(z) = C(z)·G(z) from the parameters alone: the plant as the state space of
    [θ, ω], ω' = (k_v·u − (b + b_e)·ω)/J with k_v = η·N·Kt·V/R and b_e = η·N²·Kt²/R,
    discretised with a zero-order hold by python-control; the PID from its difference equation
    u_k = Kp·e_k + Ki·Ts·Σe + Kd·(e_k − e_{k−1})/Ts written as a ratio of polynomials in z."""
    import control as ct

    N, Kt, R, V, eta = p.gear_ratio, p.torque_constant_Nm_A, p.resistance_ohm, p.supply_voltage_V, p.gear_efficiency
    J = load.inertia_kgm2 + N**2 * p.rotor_inertia_kgm2
    kv, be = eta * N * Kt * V / R, eta * N**2 * Kt**2 / R
    G = ct.c2d(ct.ss([[0.0, 1.0], [0.0, -(p.viscous_friction_Nms_rad + be) / J]], [[0.0], [kv / J]], [[1.0, 0.0]], [[0.0]]),
               p.sample_period_s, method="zoh")
    Ts = p.sample_period_s
    # C(z) = [Kp·z(z−1) + Ki·Ts·z² + (Kd/Ts)·(z−1)²] / [z(z−1)]
    num = np.polyadd(np.polyadd(g.kp * np.array([1.0, -1.0, 0.0]), g.ki * Ts * np.array([1.0, 0.0, 0.0])),
                     g.kd / Ts * np.array([1.0, -2.0, 1.0]))
    C = ct.tf(num, [1.0, -1.0, 0.0], Ts)
    return C, G


@pytest.mark.filterwarnings("ignore:stability_margins. Falling back to 'frd':UserWarning")
@pytest.mark.parametrize("J, gains", [(0.0224, (60.0, 80.0, 1.5)), (6e-4, (5.0, 20.0, 0.05)), (0.06, (200.0, 300.0, 3.0))])
def test_linear_loop_equals_python_control_from_the_parameters(servo, J, gains):
    import control as ct

    p = servo.parameters
    load = ServoLoad("tilt", J)
    g = Gains(*gains)
    C, G = _loop_from_parameters(p, load, g)
    mine, ref = build_loop_tf(p, load, g), C * ct.ss2tf(G)
    w = np.logspace(-1, math.log10(0.99 * math.pi / p.sample_period_s), 200)
    np.testing.assert_allclose(ct.frequency_response(mine, w).complex, ct.frequency_response(ref, w).complex, rtol=1e-5,
                               err_msg="the linearised loop differs from python-control's built from the parameters")
    gm, pm, *_ = ct.stability_margins(ref)
    mg = compute_margins(servo, load, g)
    assert mg["phase_deg"] == pytest.approx(pm, rel=1e-6)
    # In its linear regime (small step, nothing saturates) the simulator is that loop, closed.
    lin = _linear(p)
    amp = math.radians(0.005)
    cmd = step_command(amp, 0.3, p.sample_period_s, 0.0)
    sim = simulate(lin, load, gains, cmd)
    assert np.max(np.abs(sim.duty)) < 1.0
    C, G = _loop_from_parameters(lin, load, g)
    closed = ct.feedback(ct.series(ct.tf2ss(C), G), 1)  # in state space: well conditioned with poles near z = 1
    resp = ct.forced_response(closed, np.arange(len(cmd)) * p.sample_period_s, cmd)
    np.testing.assert_allclose(sim.position_rad[:, 0], np.asarray(resp.outputs).ravel(), rtol=0, atol=1e-6 * amp,  # quantum of a 2**40 encoder: 6e-12 rad
                               err_msg="the simulated linear loop differs from python-control's closed loop")


_MARGINS_IN_A_SUBPROCESS = """
import json, sys
from headdesign.servo import ServoLoad, load_servo_model
from headdesign.servo.simulate import Gains
from headdesign.servo.tune import compute_margins
m = load_servo_model(sys.argv[1])
out = [compute_margins(m, ServoLoad("tilt", J), Gains(*g))["phase_deg"] for J, g in json.loads(sys.argv[2])]
print(json.dumps(out))
"""


def test_margins_do_not_depend_on_the_machines_blas_kernel(servo):
    """The tuner's optimizer follows the phase margin into its optimum, so the margin must be
    the same on every machine: computed in a process whose OpenBLAS runs another kernel
    (Haswell's, not this processor's own), every margin is the same to round-off. Before the
    fixed grid, python-control's grid from the loop's poles moved it by up to 0.007 deg and the
    tuned left_pan Kp from 73.7 to 83.2. The truth of the value itself: the crossover found by
    brentq on the loop's exact response (python-control's TF evaluated at e^{jωT})."""
    import json
    import os
    import subprocess
    import sys

    import control as ct
    from scipy.optimize import brentq

    from headdesign.servo.tune import build_loop_tf

    cases = [(0.0224, (60.0, 80.0, 1.5)), (6e-4, (5.0, 20.0, 0.05)), (0.06, (200.0, 300.0, 3.0)), (0.0224, (73.66, 0.2554, 0.4142)),
             (0.02, (44.4, 11.8, 0.797)), (0.001, (12.0, 3.0, 0.2))]
    here = [compute_margins(servo, ServoLoad("tilt", J), Gains(*g))["phase_deg"] for J, g in cases]
    env = dict(os.environ, OPENBLAS_CORETYPE="Haswell")
    r = subprocess.run([sys.executable, "-c", _MARGINS_IN_A_SUBPROCESS, str(servo.path), json.dumps(cases)], env=env,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    np.testing.assert_allclose(json.loads(r.stdout), here, rtol=1e-12, atol=1e-10)
    Ts = servo.parameters.sample_period_s
    for (J, g), pm in zip(cases, here):
        L = build_loop_tf(servo.parameters, ServoLoad("tilt", J), Gains(*g))
        mag = lambda w: abs(complex(L(np.exp(1j * w * Ts)))) - 1.0  # noqa: E731
        w = np.logspace(-3, math.log10(0.999 * math.pi / Ts), 20000)
        m = np.array([mag(x) for x in w])
        crossings = [brentq(mag, w[i], w[i + 1], xtol=1e-12) for i in np.flatnonzero(np.diff(np.sign(m)))]
        exact = [np.remainder(np.degrees(np.angle(complex(L(np.exp(1j * wc * Ts))))), 360.0) - 180.0 for wc in crossings]
        assert pm == pytest.approx(min(exact, key=abs), abs=1e-3), (J, g)
