"""Identification of a servo model from step-response logs (scipy ``least_squares``).

A log is a closed-loop step recorded with known firmware gains: time, command and measured
position, optionally current and duty. What the logs determine:

- position only: the lumped combinations — speed per unit duty ``K = k_v/b`` (rad/s), the
  mechanical time constant ``τ = J/b`` (s), the current-limited acceleration ``a_max`` (rad/s²),
  the friction deadband ``u_c = τ_c/k_v`` (duty) and the dead time (s). Torque constant,
  resistance and inertia are not separable; the fit moves Kt, the rotor inertia, the current
  limit, Coulomb friction and the dead time and holds the rest at nominal;
- with current logs the resistance and the viscous friction are freed as well.

The fit simulates the firmware loop (:func:`headdesign.servo.model.simulate`) for all logs at
once and compares positions (in encoder counts) and currents. Uncertainty comes from the
Jacobian (covariance ``s² (JᵀJ)⁻¹``, condition number); a held-out log validates (NRMSE).
"""

from __future__ import annotations

import csv
import datetime as _dt
import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from ..errors import InputError
from .model import ServoLoad, ServoModel, ServoParameters, simulate, step_command


class LogError(InputError):
    """A step log is malformed or unusable."""


LOG_HEADER = "# headdesign servo step log v1"
META_KEYS = ("kp", "ki", "kd", "load_inertia_kgm2", "gravity_amplitude_Nm", "gravity_phase_rad", "joint", "servo_model", "t_step_s", "servo_id")


@dataclass
class StepLog:
    """One logged step. Angles in rad, time in s, current in A, duty in [-1, 1]."""

    t_s: np.ndarray
    command_rad: np.ndarray
    position_rad: np.ndarray
    current_A: np.ndarray | None
    duty: np.ndarray | None
    meta: dict
    path: str | None = None

    @property
    def gains(self) -> tuple[float, float, float]:
        return float(self.meta["kp"]), float(self.meta["ki"]), float(self.meta["kd"])

    @property
    def load(self) -> ServoLoad:
        return ServoLoad(str(self.meta.get("joint", "")), float(self.meta["load_inertia_kgm2"]),
                         float(self.meta.get("gravity_amplitude_Nm", 0.0)), float(self.meta.get("gravity_phase_rad", 0.0)), "log metadata")


def save_log(log: StepLog, path: str | Path) -> Path:
    """Write a log as CSV (degrees for angles, as bench tools show them) with metadata."""
    from .._io import atomic_path

    path = Path(path)
    with atomic_path(path) as tmp, open(tmp, "w", newline="", encoding="utf-8") as f:
        f.write(LOG_HEADER + "\n")
        for k in META_KEYS:
            if log.meta.get(k) is not None:
                f.write(f"# {k} = {log.meta[k]}\n")
        cols = ["t_s", "command_deg", "position_deg"] + (["current_A"] if log.current_A is not None else []) + (["duty"] if log.duty is not None else [])
        w = csv.writer(f)
        w.writerow(cols)
        for k in range(len(log.t_s)):
            row = [f"{log.t_s[k]:.6f}", f"{math.degrees(log.command_rad[k]):.9g}", f"{math.degrees(log.position_rad[k]):.9g}"]
            if log.current_A is not None:
                row.append(f"{log.current_A[k]:.6g}")
            if log.duty is not None:
                row.append(f"{log.duty[k]:.6g}")
            w.writerow(row)
    return path


def load_log(path: str | Path) -> StepLog:
    """Read and check a step log: at least 20 samples, time strictly increasing, finite, a
    step that moves, and the metadata the fit needs (gains, load)."""
    path = Path(path)
    if not path.is_file():
        raise LogError(path, "", "file not found")
    meta, rows = {}, []
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except UnicodeDecodeError as e:
        raise LogError(path, "", f"not UTF-8 text: {e}") from None
    for line in lines:
        if line.startswith("#"):
            if "=" in line:
                k, _, v = line[1:].partition("=")
                meta[k.strip()] = v.strip()
            continue
        if line.strip():
            rows.append(line.strip())
    if not rows:
        raise LogError(path, "", "no header line and no samples")
    header = [h.strip() for h in next(csv.reader([rows[0]]))]
    need = ["t_s", "command_deg", "position_deg"]
    alt = ["t_s", "command_rad", "position_rad"]
    if header[:3] == need:
        scale = math.pi / 180
    elif header[:3] == alt:
        scale = 1.0
    else:
        raise LogError(path, "header", f"first columns must be {', '.join(need)} (or *_rad), got {', '.join(header[:3])}")
    for h in header[3:]:
        if h not in ("current_A", "duty"):
            raise LogError(path, h, "unknown column; optional columns are current_A and duty")
    try:
        data = np.array([[float(x) for x in next(csv.reader([r]))] for r in rows[1:]], dtype=float)
    except ValueError as e:
        raise LogError(path, "", f"non-numeric value: {e}") from None
    if data.ndim != 2 or data.shape[0] < 20:
        raise LogError(path, "t_s", f"too few samples ({0 if data.ndim != 2 else data.shape[0]}); a step log needs at least 20")
    if data.shape[1] != len(header):
        raise LogError(path, "", f"rows have {data.shape[1]} values for {len(header)} columns")
    if not np.all(np.isfinite(data)):
        r, c = np.argwhere(~np.isfinite(data))[0]
        raise LogError(path, header[c], f"NaN or infinite value in row {r + 1}")
    t = data[:, 0]
    if np.any(np.diff(t) <= 0):
        k = int(np.argmax(np.diff(t) <= 0))
        raise LogError(path, "t_s", f"time must increase (row {k + 2}: {t[k + 1]} after {t[k]})")
    cmd, pos = data[:, 1] * scale, data[:, 2] * scale
    if np.ptp(cmd) == 0:
        raise LogError(path, "command_deg", "the command never steps")
    if np.ptp(pos) < 0.1 * np.ptp(cmd):
        raise LogError(path, "position_deg", f"the servo never moves ({math.degrees(np.ptp(pos)):.3g} deg for a {math.degrees(np.ptp(cmd)):.3g} deg step)")
    for k in ("kp", "ki", "kd", "load_inertia_kgm2"):
        if k not in meta:
            raise LogError(path, k, "missing metadata line '# %s = ...' (the fit needs the gains and load of the run)" % k)
    out_meta = dict(meta)
    for k in ("kp", "ki", "kd", "load_inertia_kgm2", "gravity_amplitude_Nm", "gravity_phase_rad", "t_step_s"):
        if k in meta:
            try:
                out_meta[k] = float(meta[k])
            except ValueError:
                raise LogError(path, k, f"must be a number, got {meta[k]!r}") from None
            if not math.isfinite(out_meta[k]):
                raise LogError(path, k, f"must be finite, got {meta[k]}")
    for k in ("kp", "ki", "kd"):
        if out_meta[k] < 0:
            raise LogError(path, k, f"gains must be >= 0, got {out_meta[k]}")
    if out_meta["load_inertia_kgm2"] <= 0:
        raise LogError(path, "load_inertia_kgm2", f"must be > 0, got {out_meta['load_inertia_kgm2']}")
    cur = data[:, header.index("current_A")] if "current_A" in header else None
    duty = data[:, header.index("duty")] if "duty" in header else None
    return StepLog(t, cmd, pos, cur, duty, out_meta, str(path))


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


# --------------------------------------------------------------------------------------------
POSITION_FREE = ("torque_constant_Nm_A", "rotor_inertia_kgm2", "current_limit_A", "coulomb_friction_Nm")
CURRENT_FREE = POSITION_FREE + ("resistance_ohm", "viscous_friction_Nms_rad")


def lumped(p: ServoParameters, load_inertia_kgm2: float) -> dict[str, float]:
    """The combinations position logs determine (see the module docstring)."""
    J = load_inertia_kgm2 + p.armature_kgm2
    b = p.viscous_friction_Nms_rad + p.emf_damping_Nms_rad
    return {
        "speed_per_duty_rad_s": p.torque_per_duty_Nm / b,
        "time_constant_s": J / b,
        "max_acceleration_rad_s2": p.max_torque_Nm / J,
        "friction_deadband_duty": p.coulomb_friction_Nm / p.torque_per_duty_Nm,
    }


@dataclass
class IdentificationResult:
    """Fitted model, what was free and held, uncertainties, validation."""

    model: ServoModel
    free: tuple[str, ...]
    held: tuple[str, ...]
    dead_time_s: float
    lumped: dict[str, float]
    lumped_rel_std: dict[str, float]
    param_rel_std: dict[str, float]
    condition_number: float
    rms_counts: float
    validation_nrmse: dict[str, float] = field(default_factory=dict)
    logs: list[str] = field(default_factory=list)
    not_excited: tuple[str, ...] = ()

    def to_dict(self) -> dict:
        p = self.model.parameters
        return {
            "schema_version": 1,
            "units": "SI (rad, s, A, N·m, kg·m^2); duty is the PWM fraction",
            "servo_model": self.model.model,
            "logs": self.logs,
            "free": {k: {"value": getattr(p, k), "rel_std": self.param_rel_std.get(k)} for k in self.free},
            "held_at_nominal": {k: getattr(p, k) for k in self.held},
            "not_excited_by_the_logs": list(self.not_excited),
            "tied": {"static_friction_Nm": "nominal static/Coulomb ratio x the fitted Coulomb friction"},
            "dead_time_s": self.dead_time_s,
            "determined_by_the_logs": {k: {"value": v, "rel_std": self.lumped_rel_std.get(k)} for k, v in self.lumped.items()},
            "jacobian_condition_number": self.condition_number,
            "fit_rms_counts": self.rms_counts,
            "validation_nrmse": self.validation_nrmse,
        }


def _command_on_grid(lg: StepLog, t_sim: np.ndarray) -> np.ndarray:
    """The log's command held between its samples (zero-order), on the firmware grid."""
    idx = np.searchsorted(lg.t_s - lg.t_s[0], t_sim + 1e-12, side="right") - 1
    return lg.command_rad[np.clip(idx, 0, len(lg.t_s) - 1)]


def _simulate_logs(params_batch: dict, logs: list[StepLog], dead_time_s):
    """Simulate every log with a batch of parameter sets on the firmware grid, then read the
    positions, currents and duties at the log's own times, shifted by the dead time (logs
    polled over a bus are not sampled at the firmware period). Shapes (n_sets, n_logs, K)."""
    Ts = float(np.atleast_1d(params_batch["sample_period_s"])[0])
    n_sim = max(int(math.ceil((lg.t_s[-1] - lg.t_s[0]) / Ts)) + 1 for lg in logs)
    K = max(len(lg.t_s) for lg in logs)
    t_sim = np.arange(n_sim) * Ts
    n_sets = len(np.atleast_1d(dead_time_s))
    cmds = np.zeros((n_sim, n_sets * len(logs)))
    kp, ki, kd, Jl, gA, gphi, theta0 = (np.zeros(n_sets * len(logs)) for _ in range(7))
    for j, lg in enumerate(logs):
        c = _command_on_grid(lg, t_sim)
        for s in range(n_sets):
            col = s * len(logs) + j
            cmds[:, col] = c
            kp[col], ki[col], kd[col] = lg.gains
            L = lg.load
            Jl[col], gA[col], gphi[col] = L.inertia_kgm2, L.gravity_amplitude_Nm, L.gravity_phase_rad
            theta0[col] = lg.command_rad[0]
    P = {k: np.repeat(np.atleast_1d(v), len(logs)) for k, v in params_batch.items()}
    P["latency_s"] = np.zeros(n_sets * len(logs))
    r = simulate(P, {"inertia_kgm2": Jl, "gravity_amplitude_Nm": gA, "gravity_phase_rad": gphi}, (kp, ki, kd), cmds, theta0_rad=theta0)
    pos = np.empty((n_sets, len(logs), K))
    cur = np.empty((n_sets, len(logs), K))
    duty = np.empty((n_sets, len(logs), K))
    dts = np.atleast_1d(dead_time_s)
    for s in range(n_sets):
        for j, lg in enumerate(logs):
            col = s * len(logs) + j
            tt = lg.t_s - lg.t_s[0] - dts[s]
            pos[s, j, : len(tt)] = np.interp(tt, t_sim, r.position_rad[:, col], left=r.position_rad[0, col])
            cur[s, j, : len(tt)] = np.interp(tt, t_sim, r.current_A[:, col], left=r.current_A[0, col])
            duty[s, j, : len(tt)] = np.interp(tt, t_sim, r.duty[:, col], left=r.duty[0, col])
    return pos, cur, duty


def _position_rms_counts(res, logs, has_current) -> float:
    """RMS of the position part of the residual vector, in encoder counts."""
    parts, k = [], 0
    for lg in logs:
        n = len(lg.t_s)
        parts.append(res[k:k + n])
        k += 2 * n if has_current else n
    return float(np.sqrt(np.mean(np.concatenate(parts) ** 2)))


def fit_servo_model(logs: list[StepLog], nominal: ServoModel, holdout: list[StepLog] | None = None,
                    free: tuple[str, ...] | None = None) -> IdentificationResult:
    """Fit the servo model to step logs. See the module docstring for what is identifiable."""
    if not logs:
        raise LogError(None, "logs", "give at least one step log")
    for lg in logs + list(holdout or []):
        if np.median(np.diff(lg.t_s)) > 0.02:
            raise LogError(lg.path, "t_s", f"samples every {np.median(np.diff(lg.t_s)):.3g} s: too sparse to identify a servo (20 ms at most)")
    has_current = all(lg.current_A is not None for lg in logs)
    free = tuple(free or (CURRENT_FREE if has_current else POSITION_FREE))
    p0 = nominal.parameters
    names = [f for f in ServoParameters.__dataclass_fields__]
    # static friction is tied to the Coulomb friction by the nominal ratio (not held, not free)
    held = tuple(n for n in names if n not in free and n not in ("latency_s", "encoder_counts", "sample_period_s", "static_friction_Nm"))
    static_ratio = p0.static_friction_Nm / p0.coulomb_friction_Nm if p0.coulomb_friction_Nm > 0 else 1.0
    q = p0.resolution_rad
    x0 = np.zeros(len(free) + 1)  # log-ratios to nominal, then the dead time in ms
    x0[-1] = p0.latency_s * 1e3

    def params_from(X):
        X = np.atleast_2d(X)
        batch = {n: np.full(len(X), float(getattr(p0, n))) for n in names}
        for i, n in enumerate(free):
            batch[n] = getattr(p0, n) * np.exp(X[:, i])
        batch["static_friction_Nm"] = batch["coulomb_friction_Nm"] * static_ratio
        return batch, X[:, -1] * 1e-3

    def residuals_batch(X):
        batch, dead = params_from(X)
        pos, cur, duty = _simulate_logs(batch, logs, dead)
        res = []
        for s in range(len(X)):
            parts = []
            for j, lg in enumerate(logs):
                n = len(lg.t_s)
                parts.append((pos[s, j, :n] - lg.position_rad) / q)
                if has_current:
                    parts.append((cur[s, j, :n] - lg.current_A) / 0.01)  # 10 mA

            res.append(np.concatenate(parts))
        return np.array(res)

    def fun(x):
        return residuals_batch(x[None, :])[0]

    def jac(x):
        # All finite-difference columns in one batched simulation.
        # Steps well above the quantisation-induced roughness of the residual.
        h = np.where(np.arange(len(x)) < len(free), 2e-2, 0.1)
        X = np.vstack([x] + [x + np.eye(len(x))[i] * h[i] for i in range(len(x))])
        R = residuals_batch(X)
        return ((R[1:] - R[0]) / h[:, None]).T

    lo = np.concatenate([np.full(len(free), -3.0), [0.0]])
    hi = np.concatenate([np.full(len(free), 3.0), [max(50.0, 3 * x0[-1] + 10.0)]])
    sol = least_squares(fun, x0, jac=jac, bounds=(lo, hi), x_scale="jac", max_nfev=200)
    # Friction acts through stick-slip: the residual is rough in it and the local fit can stall
    # near its start. Scan it (one batched simulation) with the rest at the fit, refit from the best.
    if "coulomb_friction_Nm" in free:
        ifr = free.index("coulomb_friction_Nm")
        X = np.tile(sol.x, (25, 1))
        X[:, ifr] = sol.x[ifr] + np.log(np.geomspace(0.3, 3.0, 25))
        X[:, ifr] = np.clip(X[:, ifr], lo[ifr], hi[ifr])
        costs = np.sum(residuals_batch(X) ** 2, axis=1)
        best = X[int(np.argmin(costs))]
        if costs.min() < np.sum(sol.fun**2):
            sol = least_squares(fun, best, jac=jac, bounds=(lo, hi), x_scale="jac", max_nfev=200)
    batch, dead = params_from(sol.x)
    fitted_vals = {n: (int(round(batch[n][0])) if n == "encoder_counts" else float(batch[n][0])) for n in names}
    fitted_vals["latency_s"] = float(dead[0])
    fitted = replace(p0, **fitted_vals)
    J = sol.jac
    # Parameters the logs do not excite (a current limit never reached ...) have a null
    # Jacobian column: hold them at nominal and refit, rather than "identify" noise.
    col = np.linalg.norm(J, axis=0)
    unexcited = [i for i in range(len(free)) if col[i] < 1e-6 * col.max()]
    if unexcited:
        keep = tuple(f for i, f in enumerate(free) if i not in unexcited)
        res = fit_servo_model(logs, nominal, holdout, keep)
        res.not_excited = tuple(free[i] for i in unexcited) + res.not_excited
        return res
    m, n = J.shape
    s2 = float(np.sum(sol.fun**2) / max(1, m - n))
    try:
        cov = s2 * np.linalg.inv(J.T @ J)
    except np.linalg.LinAlgError:
        cov = np.full((n, n), np.inf)
    if not np.all(np.isfinite(np.diag(cov))):
        raise LogError(None, "logs", "the logs do not determine the free parameters (singular Jacobian); log larger and smaller steps")
    cond = float(np.linalg.cond(J))
    param_std = {name: float(math.sqrt(max(cov[i, i], 0.0))) for i, name in enumerate(free)}  # log-space std = rel std
    Jl = logs[0].load.inertia_kgm2
    lump = lumped(fitted, Jl)
    lump["dead_time_s"] = float(dead[0])
    # Delta method for the lumped quantities.
    G = np.zeros((len(lump), n))
    keys = list(lump)
    for i in range(n):
        dx = np.zeros(n)
        dx[i] = 1e-6
        bb, dd = params_from(sol.x + dx)
        pp = replace(p0, **{k: float(bb[k][0]) for k in free}, static_friction_Nm=float(bb["static_friction_Nm"][0]))
        l2 = lumped(pp, Jl)
        l2["dead_time_s"] = float(dd[0])
        G[:, i] = [(l2[k] - lump[k]) / 1e-6 for k in keys]
    lcov = G @ cov @ G.T
    lump_std = {k: float(math.sqrt(max(lcov[i, i], 0.0)) / abs(lump[k])) if lump[k] else None for i, k in enumerate(keys)}
    sources = dict(nominal.sources)
    when = _dt.date.today().isoformat()
    for k in free:
        sources[k] = f"identified {when} from {len(logs)} step log(s) (rel. std {param_std[k]:.2%}); position-only logs fix only the lumped combinations"
    sources["latency_s"] = f"identified {when}: dead time of the command from the logs"
    sources["static_friction_Nm"] = f"{static_ratio:.3g} x the identified Coulomb friction (held ratio)"
    result = IdentificationResult(
        model=replace(nominal, parameters=fitted, sources=sources),
        free=free, held=held, dead_time_s=float(dead[0]), lumped=lump, lumped_rel_std=lump_std, param_rel_std=param_std,
        condition_number=cond, rms_counts=_position_rms_counts(sol.fun, logs, has_current),
        logs=[lg.path or f"<generated {i}>" for i, lg in enumerate(logs)],
    )
    for i, lg in enumerate(holdout or []):
        pos, _, _ = _simulate_logs({k: np.atleast_1d(v) for k, v in fitted_vals.items() if k != "latency_s"} | {"latency_s": np.zeros(1)},
                                [lg], np.array([dead[0]]))
        err = pos[0, 0, : len(lg.t_s)] - lg.position_rad
        result.validation_nrmse[lg.path or f"<holdout {i}>"] = float(np.sqrt(np.mean(err**2)) / np.ptp(lg.position_rad))
    result.model = replace(result.model, provenance={
        "method": "scipy.optimize.least_squares on the simulated firmware loop (headdesign servo identify)",
        "date": when, "logs": result.logs, "free": list(free), "held_at_nominal": list(held),
        "fit_rms_counts": result.rms_counts, "jacobian_condition_number": cond,
        "validation_nrmse": max(result.validation_nrmse.values()) if result.validation_nrmse else "none (no held-out log)",
    })
    return result


# --------------------------------------------------------------------------------------------
# The identification study (kind = "identify"): a hidden model, synthetic logs, the fit.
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


def load_identify_study(path: Path, doc: dict) -> IdentifyStudy:
    from .._toml import Reader
    from ..errors import StudyError

    r = Reader(path, doc, "", StudyError)
    r.allow({"schema_version", "kind", "title", "figure", "nominal", "design", "joint", "truth", "logs", "tolerance"})
    tr = r.table("truth")
    Reader(path, tr, "truth.", StudyError).allow({"scale", "value"})
    names = set(ServoParameters.__dataclass_fields__)
    scale = dict(tr.get("scale", {}))
    value = dict(tr.get("value", {}))
    for k, v in {**scale, **value}.items():
        if k not in names:
            raise StudyError(path, f"truth.{k}", "not a servo parameter")
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not v > 0:
            raise StudyError(path, f"truth.{k}", f"must be a number > 0, got {v!r}")
    lg = Reader(path, r.table("logs"), "logs.", StudyError)
    lg.allow({"gains", "amplitudes_deg", "holdout_deg", "noise_counts", "seed"})
    gains = lg.vector("gains", 3)
    nominal = path.parent / r.str("nominal")
    if not nominal.is_file():
        raise StudyError(path, "nominal", f"servo model file {nominal} not found")
    return IdentifyStudy(path, r.str("title", default=path.stem), nominal, path.parent / r.str("design"), r.str("joint"), scale, value,
                         tuple(gains), tuple(math.radians(a) for a in lg.vector("amplitudes_deg", None)),
                         tuple(math.radians(a) for a in lg.vector("holdout_deg", None, default=())), lg.float("noise_counts", 0.3),
                         lg.int("seed", 0), r.float("tolerance", 0.05), r.str("figure", default=f"{path.stem}.png"))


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
        pos, _, _ = _simulate_logs(vals, self.logs, np.array([self.result.dead_time_s]))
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
        fig.tight_layout()
        return fig


def run_identify_study(study: IdentifyStudy) -> IdentifyStudyResult:
    from ..design import load_design
    from ..model import build_head_model
    from .model import compute_servo_load, load_servo_model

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
