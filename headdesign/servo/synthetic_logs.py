"""Synthetic step logs from a known servo model, to exercise identification."""

from __future__ import annotations

import math

import numpy as np

from ..errors import InputError
from .parameters import ServoModel
from .servo_load import ServoLoad
from .simulate import simulate, step_command
from .step_log import StepLog


def generate_logs(model: ServoModel, load: ServoLoad, gains, amplitudes_rad, duration_s: float = 0.6, start_rad: float = 0.0,
                  noise_rad: float = 0.0, current_noise_A: float = 0.0, with_current: bool = False, seed: int = 0) -> list[StepLog]:
    """Synthetic step logs from a known model: encoder jitter and quantisation, friction,
    small (linear) and large (saturating) steps."""
    p = model.parameters
    rng = np.random.default_rng(seed)
    logs = []
    for amp in amplitudes_rad:
        cmd = step_command(amp, duration_s, p.sample_period_s, start_rad)
        r = simulate(p, load, gains, cmd, noise_rad=noise_rad, rng=rng)
        cur = r.current_A[:, 0] + (rng.normal(0, current_noise_A, len(r.t_s)) if current_noise_A > 0 else 0.0)
        meta = {"kp": gains[0], "ki": gains[1], "kd": gains[2], "load_inertia_kgm2": load.inertia_kgm2,
                "gravity_amplitude_Nm": load.gravity_amplitude_Nm, "gravity_phase_rad": load.gravity_phase_rad,
                "joint": load.joint, "servo_model": model.model, "t_step_s": 0.01}
        logs.append(StepLog(r.t_s, cmd, r.measured_rad[:, 0], cur if with_current else None, r.duty[:, 0], meta))
    return logs


def check_log_settings(file, fields: dict, gains, amplitudes_rad, noise_counts: float, seed: int, duration_s: float | None = None,
                       sample_period_s: float | None = None) -> None:
    """The one check of what synthetic logs are made from, for a study's ``[logs]`` table and
    ``headdesign servo logs`` alike: ``fields`` names each setting where it was given
    (``logs.gains`` or ``--gains``). Raises :class:`InputError`."""
    from .. import _ranges as R

    if len(gains) != 3 or any(g not in R.GAIN for g in gains):
        raise InputError(file, fields["gains"], f"three gains Kp, Ki, Kd (SI), each {R.GAIN.text()}, got {list(gains)}")
    if not amplitudes_rad or any(not math.isfinite(a) or a == 0 for a in amplitudes_rad):
        raise InputError(file, fields["amplitudes"], "non-zero, finite steps (a step of 0 has no response to fit)")
    if len(amplitudes_rad) > 100 or any(a not in R.JOINT_ANGLE_RAD for a in amplitudes_rad):
        raise InputError(file, fields["amplitudes"], f"at most 100 steps, each {R.JOINT_ANGLE_DEG.text()}")
    if noise_counts not in R.NOISE_COUNTS:
        raise InputError(file, fields["noise"], f"encoder jitter in counts: {R.NOISE_COUNTS.reason(noise_counts)}")
    if seed not in R.SEED:
        raise InputError(file, fields["seed"], R.SEED.reason(seed))
    if duration_s is not None and not (math.isfinite(duration_s) and duration_s > 10 * (sample_period_s or 0.0)):
        raise InputError(file, fields["duration"], f"must be longer than 10 firmware samples, got {duration_s}")
    if duration_s is not None and duration_s not in R.STEP_TIME_S:
        raise InputError(file, fields["duration"], R.STEP_TIME_S.reason(duration_s))
