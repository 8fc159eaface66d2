"""Identification of a servo model from step-response logs (scipy ``least_squares``).

A log is a closed-loop step recorded with known firmware gains: time, command and measured
position, optionally current and duty. What the logs determine:

- position only: the lumped combinations — speed per unit duty ``K = k_v/b`` (rad/s), the
  mechanical time constant ``τ = J/b`` (s), the current-limited acceleration ``a_max`` (rad/s²),
  the friction deadband ``u_c = τ_c/k_v`` (duty) and the dead time (s). Torque constant,
  resistance and inertia are not separable; the fit moves Kt, the rotor inertia, the current
  limit, Coulomb friction and the dead time and holds the rest at nominal;
- with current logs the resistance and the viscous friction are freed as well.

The fit simulates the firmware loop (:func:`headdesign.servo.simulate.simulate`) for all logs at
once and compares positions (in encoder counts) and currents. Uncertainty comes from the
Jacobian (covariance ``s² (JᵀJ)⁻¹``, condition number); a held-out log validates (NRMSE).
"""

from __future__ import annotations

import datetime as _dt
import math
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.optimize import least_squares

from .parameters import ServoModel, ServoParameters
from .simulate import simulate
from .step_log import LogError, StepLog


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


def command_on_grid(lg: StepLog, t_sim: np.ndarray) -> np.ndarray:
    """The log's command held between its samples (zero-order), on the firmware grid."""
    idx = np.searchsorted(lg.t_s - lg.t_s[0], t_sim + 1e-12, side="right") - 1
    return lg.command_rad[np.clip(idx, 0, len(lg.t_s) - 1)]


def simulate_logs(params_batch: dict, logs: list[StepLog], dead_time_s):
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
        c = command_on_grid(lg, t_sim)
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
        pos, cur, duty = simulate_logs(batch, logs, dead)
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
        pos, _, _ = simulate_logs({k: np.atleast_1d(v) for k, v in fitted_vals.items() if k != "latency_s"} | {"latency_s": np.zeros(1)},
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
