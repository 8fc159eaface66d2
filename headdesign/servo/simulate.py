"""Simulation of a geared DC bus servo with its firmware PID loop, carrying its load from the
multibody model.

Physics (SI, at the output shaft unless said otherwise):

- motor: ``i = (V·u − Kt·N·ω)/R`` (inductance neglected: L/R ≪ the 1 ms firmware period),
  limited to ±``current_limit_A``; back-EMF constant = torque constant (SI);
- output torque ``η·N·Kt·i``; inertia ``J_load + N²·J_rotor`` (the rotor reflected through the
  gear ratio: Pinocchio's *armature*);
- friction: viscous ``b·ω``, Coulomb ``τ_c·sign(ω)``, static ``τ_s`` (stick while the net
  drive stays below it);
- load gravity ``A·sin(θ + φ)`` from Pinocchio (exact for one revolute joint of a rigid load);
- firmware: a discrete PID (Eq. 14) at ``Ts`` on the encoder's quantised position, duty
  saturated to ±1 with conditional-integration anti-windup, a PWM deadband; the host's command
  reaches the loop after ``latency_s``.

The closed loop is a discrete-time system at the firmware's sample instants. Between them the
duty is held (ZOH) and the plant is linear in each regime (current-limited or not), so each
step uses the exact ZOH solution (the same matrices ``scipy.signal.cont2discrete`` gives; a test
checks). :func:`simulate` runs it for a batch of parameter sets at once (tuning and
identification evaluate many); :func:`headdesign.servo.linear.build_closed_loop_nlsys` wraps the same update as a
python-control discrete ``nlsys`` for ``input_output_response``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._loop import loop_step, make_loop, settled_start
from .parameters import ServoParameters
from .servo_load import ServoLoad


@dataclass(frozen=True)
class Gains:
    """PID gains of the firmware loop (Eq. 14), SI; duty is the PWM fraction (±1).

    Attributes:
        kp: Proportional gain, duty/rad.
        ki: Integral gain, duty/(rad·s).
        kd: Derivative gain, duty·s/rad.
    """

    kp: float
    ki: float
    kd: float

    UNITS = "SI: Kp duty/rad, Ki duty/(rad·s), Kd duty·s/rad (duty = PWM fraction)"


@dataclass
class StepResponse:
    """A simulated (or logged) response. Arrays are (K,) or (K, B) for a batch."""

    t_s: np.ndarray
    command_rad: np.ndarray
    position_rad: np.ndarray
    measured_rad: np.ndarray
    duty: np.ndarray
    current_A: np.ndarray


def delay_command(command, latency_s_or_params, Ts: float | None = None):
    """The command as the firmware loop sees it: ``latency`` later, rounded up to a sample.

    ``command`` is (K,) or (K, B); the latency a float, an array (B,), or ServoParameters."""
    if isinstance(latency_s_or_params, ServoParameters):
        lat, Ts = latency_s_or_params.latency_s, latency_s_or_params.sample_period_s
    else:
        lat = latency_s_or_params
    cmd = np.asarray(command, dtype=float)
    one = cmd.ndim == 1
    cmd2 = cmd[:, None] if one else cmd
    K, B = cmd2.shape
    delay = np.broadcast_to(np.ceil(np.asarray(lat, float) / Ts - 1e-9).astype(int), (B,))
    if B and np.all(delay == delay[0]) and delay[0] >= 0:  # one delay for all: a shift of the rows
        d = min(int(delay[0]), K)
        seen = np.empty((K, B))
        seen[d:] = cmd2[:K - d]
        seen[:d] = cmd2[0]
    else:
        rows = np.arange(K)[:, None] - delay[None, :]
        seen = np.where(rows >= 0, cmd2[np.clip(rows, 0, K - 1), np.arange(B)], cmd2[0])
    return seen[:, 0] if one else seen


def simulate(params: ServoParameters | dict, load: ServoLoad | dict, gains, command_rad,
             theta0_rad=None, noise_rad: float = 0.0, rng=None, positions_only: bool = False) -> StepResponse:
    """Closed-loop response of a batch of servos to a command trajectory.

    Args:
        params: Servo parameters, or a dict of arrays (B,) with the same field names (batched).
        load: The load, or a dict of arrays ``inertia_kgm2``, ``gravity_amplitude_Nm``,
            ``gravity_phase_rad``.
        gains: (kp, ki, kd) in SI, each a float or an array (B,).
        command_rad: Host command at each firmware sample, (K,) or (K, B); it reaches the loop
            ``latency_s`` later (rounded up to a sample).
        theta0_rad: The command the servo has settled at before the run (default: the first
            command); with integral action it rests there, without it it sags under gravity.
        noise_rad: Standard deviation of encoder jitter added before quantisation.
        positions_only: Keep the true positions only (``measured_rad``, ``duty``, ``current_A``
            None): what the tuner's step metrics need, and cheaper.

    Returns:
        :class:`StepResponse` with arrays (K, B).
    """
    cmd = np.asarray(command_rad, dtype=float)
    if cmd.ndim == 1:
        cmd = cmd[:, None]
    c = make_loop(params, load, gains)
    B = max(cmd.shape[1], c.kp.shape[0])
    if c.kp.shape[0] != B:
        c = make_loop(params, load, gains, B)
    K = cmd.shape[0]
    cmd = np.broadcast_to(cmd, (K, B))
    r_seen = delay_command(cmd, c.p["latency_s"], c.Ts)
    theta0 = cmd[0].copy() if theta0_rad is None else np.broadcast_to(np.asarray(theta0_rad, float), (B,)).copy()
    theta, integ = settled_start(c, theta0)
    omega = np.zeros(B)
    rng = rng if rng is not None else np.random.default_rng(0)
    e_prev = r_seen[0] - np.round(theta / c.count_rad) * c.count_rad
    noisy = noise_rad > 0
    th_out = np.empty((K, B))
    if positions_only:
        y_out = u_out = i_out = None
        for k in range(K):
            th_out[k] = theta
            theta, omega, integ, e_prev, *_ = loop_step(c, theta, omega, integ, e_prev, r_seen[k],
                                                        rng.normal(0.0, noise_rad, B) if noisy else 0.0, current=False)
    else:
        y_out, u_out, i_out = (np.empty((K, B)) for _ in range(3))
        for k in range(K):
            th_out[k] = theta
            theta, omega, integ, e_prev, y_out[k], u_out[k], i_out[k] = loop_step(
                c, theta, omega, integ, e_prev, r_seen[k], rng.normal(0.0, noise_rad, B) if noisy else 0.0)
    t = np.arange(K) * c.Ts
    return StepResponse(t, np.asarray(cmd, float), th_out, y_out, u_out, i_out)


def step_command(amplitude_rad: float, t_end_s: float, Ts: float, start_rad: float = 0.0, t_step_s: float = 0.01) -> np.ndarray:
    """A step command sampled at the firmware period: ``start`` then ``start + amplitude``."""
    t = np.arange(int(round(t_end_s / Ts)) + 1) * Ts
    return np.where(t >= t_step_s - 1e-12, start_rad + amplitude_rad, start_rad)
