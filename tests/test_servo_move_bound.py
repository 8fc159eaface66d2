"""The bang-bang bound on a rest-to-rest move: a lower bound that no servo beats, equal to the
closed form on a flat load, and defined (not a crash) when gravity outruns the brakes."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from headdesign.servo import ServoLoad, compute_minimum_move_time, load_servo_model

from conftest import STUDIES


@pytest.fixture(scope="module")
def servo():
    return load_servo_model(STUDIES / "servos" / "ht_s_4315.toml")


def _bang_bang_time(J, accel_Nm, brake_Nm, d):
    """Time of the fastest rest-to-rest move over ``d`` with constant torques, by integrating
    J·θ'' = accel until the braking parabola v² = 2·(brake/J)·(d − θ) is met, then braking."""
    a1, a2 = accel_Nm / J, brake_Nm / J

    def switch(t, x):
        return x[1] ** 2 - 2 * a2 * (d - x[0])

    switch.terminal, switch.direction = True, 1
    up = solve_ivp(lambda t, x: [x[1], a1], (0, 100), [0.0, 0.0], events=switch, rtol=1e-12, atol=1e-14)
    t1, (x1, v1) = up.t_events[0][0], up.y_events[0][0]

    def stop(t, x):
        return x[1]

    stop.terminal, stop.direction = True, -1
    down = solve_ivp(lambda t, x: [x[1], -a2], (0, 100), [x1, v1], events=stop, rtol=1e-12, atol=1e-14)
    assert down.y_events[0][0][0] == pytest.approx(d, rel=1e-6)
    return t1 + down.t_events[0][0]


def test_flat_load_equals_the_integrated_bang_bang(servo):
    """No gravity: accelerate at (T_max − τ_c)/J, brake at (T_max + τ_c)/J (friction helps the
    brake); short enough that the no-load speed is not reached."""
    p = servo.parameters
    load = ServoLoad("left_pan", 6e-4)
    d = math.radians(0.5)
    J = load.inertia_kgm2 + p.armature_kgm2
    want = _bang_bang_time(J, p.max_torque_Nm - p.coulomb_friction_Nm, p.max_torque_Nm + p.coulomb_friction_Nm, d)
    assert math.sqrt(2 * d * (p.max_torque_Nm / J)) < p.no_load_speed_rad_s  # the speed cap does not act
    assert compute_minimum_move_time(servo, load, 0.0, d) == pytest.approx(want, rel=1e-6)


def test_gravity_that_outruns_the_brake_is_no_crash(servo):
    """A downhill move where gravity pulls harder than the servo can brake: no rest-to-rest
    move exists (the load cannot be stopped), so the bound is infinite, not a domain error."""
    p = servo.parameters
    load = ServoLoad("tilt", 0.06, 3.0 * p.max_torque_Nm, 0.0)
    assert compute_minimum_move_time(servo, load, math.radians(60), -math.radians(20)) == math.inf
    # Gravity that helps only part of the way: a finite bound.
    mild = ServoLoad("tilt", 0.06, 0.5 * p.max_torque_Nm, 0.0)
    assert math.isfinite(compute_minimum_move_time(servo, mild, math.radians(60), -math.radians(20)))


def _time_optimal(J, T_max_Nm, c_Nm, g_of, start, amp):
    """The true minimum time of a rest-to-rest move of J·θ'' = u − g(θ) − c, |u| <= T_max (the
    move monotone, forward along +amp): full torque until the full-brake curve that ends at rest
    on the target is met, then full brake (the optimum for one degree of freedom). Integrated
    with solve_ivp in the position domain; inf when the load cannot start or be stopped."""
    s = math.copysign(1.0, amp)
    d = abs(amp)
    x = np.linspace(0.0, d, 4001)
    g = g_of(start + s * x) * s
    dec = (T_max_Nm + g + c_Nm) / J  # deceleration the brake gives at each point
    # v² of the brake curve: integrate d(v²)/dx = -2·dec backwards from the target.
    vb2 = 2 * np.concatenate([np.cumsum(((dec[1:] + dec[:-1]) / 2 * np.diff(x))[::-1])[::-1], [0.0]])
    if np.any(vb2[:-1] <= 0):
        return math.inf
    acc = lambda xx: (T_max_Nm - float(np.interp(xx, x, g)) - c_Nm) / J  # noqa: E731
    if acc(0.0) <= 0:
        return math.inf

    def meet(t, y):
        return y[1] ** 2 - float(np.interp(y[0], x, vb2))

    meet.terminal, meet.direction = True, 1
    up = solve_ivp(lambda t, y: [y[1], acc(y[0])], (0, 50), [0.0, 0.0], events=meet, max_step=1e-3, rtol=1e-10, atol=1e-12)
    if not up.t_events[0].size:
        return math.inf
    t1, (x1, v1) = up.t_events[0][0], up.y_events[0][0]

    def rest(t, y):
        return y[1]

    rest.terminal, rest.direction = True, -1
    dn = solve_ivp(lambda t, y: [y[1], -(T_max_Nm + float(np.interp(y[0], x, g)) + c_Nm) / J], (0, 50), [x1, v1],
                   events=rest, max_step=1e-3, rtol=1e-10, atol=1e-12)
    assert abs(dn.y_events[0][0][0] - d) < 1e-3 * d
    return t1 + dn.t_events[0][0]


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(J=st.floats(1e-3, 0.1), A_frac=st.floats(0.0, 0.9), phase=st.floats(-math.pi, math.pi),
       start=st.floats(-1.2, 1.2), amp=st.floats(0.02, 0.6), sign=st.sampled_from([-1.0, 1.0]))
def test_the_bound_never_exceeds_the_true_minimum_time(servo, J, A_frac, phase, start, amp, sign):
    """Against the time-optimal move of the rigid load with the servo's full torque at any speed
    (itself faster than any real move): the bound is below it, whatever the gravity on the way."""
    p = servo.parameters
    load = ServoLoad("tilt", J, A_frac * p.max_torque_Nm, phase)
    true = _time_optimal(J + p.armature_kgm2, p.max_torque_Nm, p.coulomb_friction_Nm, load.gravity_Nm, start, sign * amp)
    if math.isinf(true):
        return
    # The optimum above has the full torque at any speed: compare the bound without its
    # no-load-speed cap (a supply of a thousand times the voltage moves the cap away and leaves
    # the current-limited torque as it is), then check the cap only adds time.
    fast = servo.with_parameters(supply_voltage_V=p.supply_voltage_V * 1e3)
    assert fast.parameters.max_torque_Nm == p.max_torque_Nm
    uncapped = compute_minimum_move_time(fast, load, start, sign * amp)
    assert uncapped <= true * (1 + 1e-6), (uncapped, true)
    assert compute_minimum_move_time(servo, load, start, sign * amp) >= uncapped * (1 - 1e-12)
