"""The servo loop in python-control: the linearised plant, the firmware's discrete PID, the open
loop for margins and Bode plots, and the nonlinear closed loop as a discrete ``nlsys``.

python-control is imported inside the functions that use it: it takes about a second to import.
"""

from __future__ import annotations

import numpy as np

from ._loop import loop_step, make_loop, settled_start
from .parameters import ServoParameters
from .servo_load import ServoLoad
from .simulate import Gains


def build_plant_tf(params: ServoParameters, load: ServoLoad):
    """Continuous plant from duty to output angle, linearised (no friction, no saturation,
    gravity linearised away): ``k_v / (s (J s + b + b_e))``, as a python-control TransferFunction."""
    import control as ct

    J = load.inertia_kgm2 + params.armature_kgm2
    return ct.tf([params.torque_per_duty_Nm], [J, params.viscous_friction_Nms_rad + params.emf_damping_Nms_rad, 0.0])


_Z_TERMS: dict = {}


def _z_terms(Ts: float):
    """``z``, ``z - 1`` and ``Ts·z`` at the sample period (built once per period: the tuner
    builds thousands of PIDs; the same transfer functions every time)."""
    import control as ct

    if Ts not in _Z_TERMS:
        z = ct.tf([1.0, 0.0], [1.0], Ts)
        _Z_TERMS[Ts] = (z, z - 1, Ts * z)
    return _Z_TERMS[Ts]


def build_pid_tf(gains: Gains, Ts: float):
    """The firmware's discrete PID: backward-Euler integral, backward-difference derivative."""
    z, z_minus_1, Ts_z = _z_terms(Ts)
    return gains.kp + gains.ki * Ts * z / z_minus_1 + gains.kd * z_minus_1 / Ts_z


def build_plant_dtf(params: ServoParameters, load: ServoLoad):
    """The ZOH discretisation of :func:`build_plant_tf` at the firmware period."""
    import control as ct

    return ct.c2d(build_plant_tf(params, load), params.sample_period_s, method="zoh")


def build_loop_tf(params: ServoParameters, load: ServoLoad, gains: Gains, plant_dtf=None):
    """Open loop L(z) = C(z)·G(z), G the ZOH discretisation of the plant (pass it to reuse)."""
    Gd = plant_dtf if plant_dtf is not None else build_plant_dtf(params, load)
    return build_pid_tf(gains, params.sample_period_s) * Gd


def build_closed_loop_nlsys(params: ServoParameters, load: ServoLoad, gains: Gains):
    """The nonlinear closed loop as a python-control discrete-time ``nlsys``.

    Input: the command as the loop sees it (rad; delay it by the latency first). States: θ,
    ω, integrator, previous error. Outputs: θ and the measured (quantised) θ. The update is
    the same sample step as :func:`simulate`'s.
    """
    import control as ct

    c = make_loop(params, load, (gains.kp, gains.ki, gains.kd), 1)
    last = [(None, None)]  # python-control asks for the output, then the update, of the same (x, u)

    def step(x, u):
        key = (np.asarray(x).tobytes(), np.asarray(u).tobytes())
        seen, out = last[0]
        if seen != key:
            theta, omega, integ, e_prev = (np.array([v]) for v in x)
            out = loop_step(c, theta, omega, integ, e_prev, np.atleast_1d(u)[:1])
            last[0] = (key, out)
        return out

    def updfcn(t, x, u, params_):
        th, om, integ, e, *_ = step(x, u)
        return np.array([th[0], om[0], integ[0], e[0]])

    def outfcn(t, x, u, params_):
        *_, y, duty, current = step(x, u)
        return np.array([x[0], y[0], duty[0], current[0]])

    return ct.nlsys(updfcn, outfcn, dt=c.Ts, states=["theta", "omega", "integral", "e_prev"], inputs=["command"],
                    outputs=["theta", "measured", "duty", "current"], name="servo_closed_loop")


def initial_state(params: ServoParameters, load: ServoLoad, gains: Gains, command0_rad: float) -> np.ndarray:
    """The settled state :func:`simulate` starts from, for :func:`build_closed_loop_nlsys`."""
    c = make_loop(params, load, (gains.kp, gains.ki, gains.kd), 1)
    th, integ = settled_start(c, np.array([command0_rad]))
    e0 = command0_rad - np.round(th[0] / c.count_rad[0]) * c.count_rad[0]
    return np.array([th[0], 0.0, integ[0], e0])
