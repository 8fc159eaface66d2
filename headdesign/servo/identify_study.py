"""The identification study (``kind = "identify"``): a hidden model, synthetic logs, the fit,
and whether the fit recovers what the logs determine."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .. import _ranges as R
from .._frozen import freeze_fields
from .._toml import Reader
from ..design import JOINTS, load_design
from ..dynamics import build_head_model
from ..errors import InputError, StudyError
from .identify import IdentificationResult, fit_servo_model, lumped, simulate_logs
from .model_file import PARAMETER_RANGES, load_servo_model
from .parameters import ServoParameters
from .servo_load import compute_servo_load
from .synthetic_logs import check_log_settings, generate_logs


@dataclass(frozen=True)
class IdentifyStudy:
    path: Path
    title: str
    nominal: Path
    design: Path
    joint: str
    truth_scale: dict
    truth_values: dict
    gains: tuple[float, float, float]
    amplitudes_rad: tuple[float, ...]
    holdout_rad: tuple[float, ...]
    noise_counts: float
    seed: int
    tolerance: float
    figure: str

    def __post_init__(self):
        freeze_fields(self)


def load_identify_study(path: Path, doc: dict) -> IdentifyStudy:
    r = Reader(path, doc, "", StudyError)
    r.allow({"schema_version", "kind", "title", "figure", "nominal", "design", "joint", "truth", "logs", "tolerance"})
    tr = r.table("truth")
    Reader(path, tr, "truth.", StudyError).allow({"scale", "value"})
    names = set(ServoParameters.__dataclass_fields__)
    scale = dict(tr.get("scale", {}))
    value = dict(tr.get("value", {}))
    for k, v in {**scale, **value}.items():
        if k not in names:
            raise StudyError(path, f"truth.{'scale' if k in scale else 'value'}.{k}", f"not a servo parameter ({', '.join(sorted(names))})")
        where = f"truth.{'scale' if k in scale else 'value'}.{k}"
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not v > 0:
            raise StudyError(path, where, f"must be a number > 0, got {v!r}")
        within = R.SCALE_FACTOR if k in scale else PARAMETER_RANGES[k]
        if float(v) not in within:
            raise StudyError(path, where, within.reason(v))
    lg = Reader(path, r.table("logs"), "logs.", StudyError)
    lg.allow({"gains", "amplitudes_deg", "holdout_deg", "noise_counts", "seed"})
    gains = lg.vector("gains", 3, within=R.GAIN)
    nominal = r.existing_file("nominal", "servo model file")
    amps = tuple(math.radians(a) for a in lg.vector("amplitudes_deg", None, within=R.JOINT_ANGLE_DEG, max_len=100))
    hold = tuple(math.radians(a) for a in lg.vector("holdout_deg", None, default=(), within=R.JOINT_ANGLE_DEG, max_len=100))
    noise, seed = lg.float("noise_counts", 0.3, within=R.NOISE_COUNTS), lg.int("seed", 0, within=R.SEED)
    fields = {"gains": "logs.gains", "amplitudes": "logs.amplitudes_deg", "noise": "logs.noise_counts", "seed": "logs.seed"}
    try:
        check_log_settings(path, fields, gains, amps, noise, seed)
        if hold:
            check_log_settings(path, {**fields, "amplitudes": "logs.holdout_deg"}, gains, hold, noise, seed)
    except InputError as e:
        raise StudyError(e.file, e.field, e.reason) from None
    tolerance = r.float("tolerance", 0.05, within=R.RELATIVE_TOLERANCE)
    if not tolerance > 0:
        raise StudyError(path, "tolerance", f"the largest relative error accepted, > 0; got {tolerance}")
    design = r.existing_file("design", "design file")
    joint = r.str("joint")
    if joint not in JOINTS:
        raise StudyError(path, "joint", f"{joint!r} is not a joint of a head design ({', '.join(JOINTS)})")
    return IdentifyStudy(path, r.str("title", default=path.stem), nominal, design, joint, scale, value,
                         tuple(gains), amps, hold, noise, seed, tolerance, r.str("figure", default=f"{path.stem}.png"))


@dataclass
class IdentifyStudyResult:
    title: str
    truth: ServoParameters
    result: IdentificationResult
    truth_lumped: dict
    logs: list
    tolerance: float
    identifiable: tuple[str, ...] = ("speed_per_duty_rad_s", "time_constant_s", "max_acceleration_rad_s2")

    def errors(self) -> dict:
        return {k: self.result.lumped[k] / self.truth_lumped[k] - 1 for k in self.truth_lumped}

    @property
    def recovered(self) -> bool:
        e = self.errors()
        Ts = self.truth.sample_period_s
        return all(abs(e[k]) <= self.tolerance for k in self.identifiable) and abs(self.result.lumped["dead_time_s"] - self.truth_lumped["dead_time_s"]) <= Ts / 2

    def to_dict(self) -> dict:
        return {"schema_version": 1, "title": self.title, "truth": {k: getattr(self.truth, k) for k in ServoParameters.__dataclass_fields__},
                "truth_lumped": self.truth_lumped, "relative_errors": self.errors(), "recovered_within_tolerance": self.recovered,
                "tolerance": self.tolerance, "identifiable_checked": list(self.identifiable), "fit": self.result.to_dict()}

    def plot(self):
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(1, 2, figsize=(11, 4))
        fitted = self.result.model.parameters
        vals = {k: np.atleast_1d(float(getattr(fitted, k))) for k in ServoParameters.__dataclass_fields__}
        pos, _, _ = simulate_logs(vals, self.logs, np.array([self.result.dead_time_s]))
        for j, lg in enumerate(self.logs):
            amp = np.ptp(lg.command_rad)
            n = len(lg.t_s)
            (line,) = axes[0].plot(lg.t_s, (pos[0, j, :n] - lg.position_rad[0]) / amp, "-", lw=1, label=f"{math.degrees(amp):g}° step")
            axes[0].plot(lg.t_s, (lg.position_rad - lg.position_rad[0]) / amp, ".", ms=2, color=line.get_color())
            axes[1].plot(lg.t_s, np.degrees(pos[0, j, :n] - lg.position_rad), lw=0.8, color=line.get_color(), label=f"{math.degrees(amp):g}°")
        axes[0].set_xlabel("time (s)")
        axes[0].set_ylabel("position / step amplitude")
        axes[0].set_title("logs (dots) and the identified model (lines)", fontsize=9)
        axes[0].legend(fontsize=7)
        q = math.degrees(self.truth.resolution_rad)
        axes[1].axhspan(-q / 2, q / 2, color="tab:green", alpha=0.15, label="±½ count")
        axes[1].set_xlabel("time (s)")
        axes[1].set_ylabel("model − log (deg)")
        axes[1].set_title("residuals", fontsize=9)
        axes[1].legend(fontsize=7)
        for a in axes:
            a.grid(True, alpha=0.3)
        fig.suptitle(f"Servo identification: {len(self.logs)} step logs against the identified model", fontsize=10)
        fig.tight_layout()
        return fig


def run_identify_study(study: IdentifyStudy) -> IdentifyStudyResult:
    nominal = load_servo_model(study.nominal)
    p = nominal.parameters
    truth = replace(p, **{k: getattr(p, k) * v for k, v in study.truth_scale.items()}, **study.truth_values)
    true_model = replace(nominal, parameters=truth)
    load = compute_servo_load(build_head_model(load_design(study.design)), study.joint)
    noise = study.noise_counts * p.resolution_rad
    logs = generate_logs(true_model, load, study.gains, study.amplitudes_rad, noise_rad=noise, seed=study.seed)
    hold = generate_logs(true_model, load, study.gains, study.holdout_rad, noise_rad=noise, seed=study.seed + 1) if study.holdout_rad else []
    for i, lg in enumerate(logs):
        lg.path = f"synthetic {math.degrees(study.amplitudes_rad[i]):g} deg"
    for i, lg in enumerate(hold):
        lg.path = f"synthetic held-out {math.degrees(study.holdout_rad[i]):g} deg"
    res = fit_servo_model(logs, nominal, hold)
    tl = lumped(truth, load.inertia_kgm2)
    tl["dead_time_s"] = math.ceil(truth.latency_s / truth.sample_period_s - 1e-9) * truth.sample_period_s
    return IdentifyStudyResult(study.title, truth, res, tl, logs, study.tolerance)
