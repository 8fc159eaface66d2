"""Synthetic step logs from a known servo model, to exercise identification."""

from __future__ import annotations

import numpy as np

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
