"""The tuning spec and the metrics of one step response (python-control's ``step_info``).

The spec (Sec. 6.2.1 of the paper, made explicit): a step of ``amplitude`` (20 deg) enters and
stays within ±``band`` (0.022 deg, one encoder count) of the target; no overshoot beyond the
band; no oscillation (the response over the final hold window fluctuates by at most the band,
with at most :attr:`StepMetrics.MAX_REVERSALS` reversals); the linearised loop has a phase
margin >= 45 deg and a gain margin >= 6 dB.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class StepSpec:
    """The tuning spec. Angles in rad, times in s."""

    amplitude_rad: float = math.radians(20.0)
    band_rad: float = math.radians(0.022)
    duration_s: float = 0.8
    hold_s: float = 0.3
    t_step_s: float = 0.01
    min_phase_margin_deg: float = 45.0
    min_gain_margin_db: float = 6.0
    postures_rad: tuple[float, ...] = (0.0,)

    @property
    def settle_by_s(self) -> float:
        """Latest settling time (after the command) that leaves the hold window to check."""
        return self.duration_s - self.hold_s - self.t_step_s


@dataclass
class StepMetrics:
    """Metrics of one step response (true output angle), SI."""

    posture_rad: float
    rise_time_s: float
    settling_time_s: float
    overshoot_rad: float
    steady_state_error_rad: float
    fluctuation_rad: float
    peak_duty: float
    peak_current_A: float
    settled: bool
    reversals: int = 0
    minimum_move_time_s: float = math.nan

    MAX_REVERSALS = 2
    """More direction reversals than this in the hold window is a limit cycle ("hunting"),
    even inside the band: the servo must come to rest."""

    def meets(self, spec: StepSpec) -> bool:
        b = spec.band_rad * (1 + 1e-9)
        return (self.settled and self.overshoot_rad <= b and self.fluctuation_rad <= b
                and self.steady_state_error_rad <= b and self.reversals <= self.MAX_REVERSALS)

    def to_dict(self, spec: StepSpec) -> dict:
        return {
            "amplitude_deg": math.degrees(spec.amplitude_rad),
            "minimum_move_time_s": self.minimum_move_time_s,
            "start_deg": math.degrees(self.posture_rad),
            "rise_time_s": self.rise_time_s,
            "settling_time_s": self.settling_time_s,
            "overshoot_deg": math.degrees(self.overshoot_rad),
            "steady_state_error_deg": math.degrees(self.steady_state_error_rad),
            "fluctuation_deg": math.degrees(self.fluctuation_rad),
            "reversals_in_hold": self.reversals,
            "peak_duty": self.peak_duty,
            "peak_current_A": self.peak_current_A,
            "meets_spec": self.meets(spec),
        }


def compute_step_metrics(t, theta, posture, spec: StepSpec, duty=None, current=None) -> StepMetrics:
    """Step metrics of one response with python-control's ``step_info``."""
    import control as ct

    A = spec.amplitude_rad
    sel = t >= spec.t_step_s - 1e-12
    tt = t[sel] - t[sel][0]
    y = theta[sel] - posture
    try:
        info = ct.step_info(y, timepts=tt, final_output=A, SettlingTimeThreshold=spec.band_rad / A)
    except IndexError:  # python-control 0.10 fails when the response never reaches 10 %
        info = {"SettlingTime": math.inf, "RiseTime": math.inf}
    hold = t >= t[-1] - spec.hold_s + 1e-12
    yh = theta[hold] - posture
    ts = float(info["SettlingTime"])
    overshoot = max(0.0, float(np.max(y)) - A)
    settled = math.isfinite(ts) and ts <= spec.settle_by_s + 1e-12 and bool(np.all(np.abs(yh - A) <= spec.band_rad * (1 + 1e-9)))
    # Fluctuation of the steady response: peak-to-peak about its linear trend, so that a slow
    # monotone creep is not taken for an oscillation (the creep shows in `settled`).
    th_ = t[hold]
    trend = np.polyval(np.polyfit(th_ - th_[0], yh, 1), th_ - th_[0]) if len(yh) > 2 else yh
    dv = np.diff(yh)
    dv = dv[np.abs(dv) > 1e-12]
    reversals = int(np.count_nonzero(np.diff(np.sign(dv)) != 0)) if dv.size > 1 else 0
    return StepMetrics(
        posture_rad=posture,
        rise_time_s=float(info["RiseTime"]),
        settling_time_s=ts if math.isfinite(ts) else math.inf,
        overshoot_rad=overshoot,
        steady_state_error_rad=float(abs(np.mean(yh) - A)),
        fluctuation_rad=float(np.ptp(yh - trend)),
        peak_duty=float(np.max(np.abs(duty))) if duty is not None else math.nan,
        peak_current_A=float(np.max(np.abs(current))) if current is not None else math.nan,
        settled=settled,
        reversals=reversals,
    )


def compute_step_metrics_batch(t, theta, postures, spec: StepSpec, settling_if_within: bool = False) -> dict:
    """:func:`compute_step_metrics` of many responses at once, the numbers the tuner uses.

    ``theta`` is (K, n), ``postures`` (n,). Returns lists (n,): ``settling_time_s``,
    ``overshoot_rad``, ``steady_state_error_rad``, ``fluctuation_rad``, ``settled``,
    ``reversals``, each the value :func:`compute_step_metrics` gives for that column (the
    same operations on the same numbers: python-control's ``step_info`` is called once on
    the columns as the outputs of one response, the trend is fitted column by column).

    ``settling_if_within``: the settling time only of the columns that stay in the band over
    the hold window (inf for the others: they are not settled whatever it is)."""
    import control as ct

    A = spec.amplitude_rad
    theta = np.asarray(theta, dtype=float)
    n = theta.shape[1]
    post = np.asarray(postures, dtype=float)
    sel = t >= spec.t_step_s - 1e-12
    tt = t[sel] - t[sel][0]
    Y = np.ascontiguousarray(theta[sel].T) - post[:, None]  # (n, steps): row i is compute_step_metrics' y
    hold = t >= t[-1] - spec.hold_s + 1e-12
    Yh = np.ascontiguousarray(theta[hold].T) - post[:, None]
    peak = np.max(Y, axis=1).tolist()
    within_rows = np.all(np.abs(Yh - A) <= spec.band_rad * (1 + 1e-9), axis=1)
    within = within_rows.tolist()
    if settling_if_within:
        settling = [math.nan] * n
        rows = np.flatnonzero(within_rows)
        for r, ts in zip(rows.tolist(), _settling_times(ct, Y[rows], tt, A, spec.band_rad / A)):
            settling[r] = ts
    else:
        settling = _settling_times(ct, Y, tt, A, spec.band_rad / A)
    th_ = t[hold]
    x = th_ - th_[0]
    if Yh.shape[1] > 2:
        coef = np.array([np.polyfit(x, Yh[i], 1) for i in range(n)]).T  # (2, n)
        trend = np.polyval(coef[:, :, None], x[None, :])
    else:
        trend = Yh
    fluct = np.ptp(Yh - trend, axis=1).tolist()
    sse = np.abs(np.mean(Yh, axis=1) - A).tolist()
    reversals = _reversals(np.diff(Yh, axis=1)).tolist()
    out = {"settling_time_s": [], "overshoot_rad": [], "steady_state_error_rad": sse, "fluctuation_rad": fluct, "settled": [],
           "reversals": reversals}
    for i in range(n):
        ts = settling[i]
        out["overshoot_rad"].append(max(0.0, peak[i] - A))
        out["settled"].append(within[i] and math.isfinite(ts) and ts <= spec.settle_by_s + 1e-12)
        out["settling_time_s"].append(ts if math.isfinite(ts) else math.inf)
    return out


def _settling_times(ct, Y, tt, A, threshold) -> list:
    """``step_info``'s settling time of each row of ``Y`` (inf where it fails, as in
    :func:`compute_step_metrics`). The rows that reach 90 % of the step go to one call (its
    outputs); python-control 0.10 raises on a row that never does, so those go one by one."""
    reach = np.any(Y - 0.9 * A >= 0, axis=1)
    out = [math.inf] * Y.shape[0]
    rows = np.flatnonzero(reach)
    alone = np.flatnonzero(~reach).tolist()
    if rows.size:
        try:
            info = ct.step_info(Y[rows][:, None, :], timepts=tt, final_output=[[A]] * rows.size, SettlingTimeThreshold=threshold)
        except IndexError:
            alone = list(range(Y.shape[0]))
        else:
            for r, row in zip(rows.tolist(), info):
                out[r] = float(row[0]["SettlingTime"])
    for r in alone:
        try:
            out[r] = float(ct.step_info(Y[r], timepts=tt, final_output=A, SettlingTimeThreshold=threshold)["SettlingTime"])
        except IndexError:  # python-control 0.10 fails when the response never reaches 10 %
            out[r] = math.inf
    return out


def _reversals(dv):
    """Direction reversals of each row of ``dv`` (the steps of the hold window), steps of at
    most 1e-12 rad left out: :func:`compute_step_metrics`' count, row by row."""
    s = np.where(np.abs(dv) > 1e-12, np.sign(dv), 0.0)
    kept = s != 0
    m = s.shape[1]
    if m == 0:
        return np.zeros(s.shape[0], dtype=int)
    last = np.maximum.accumulate(np.where(kept, np.arange(m), -1), axis=1)  # the last kept step at or before
    prev = np.concatenate([np.full((s.shape[0], 1), -1), last[:, :-1]], axis=1)
    prev_sign = np.take_along_axis(s, np.maximum(prev, 0), axis=1)
    return np.count_nonzero(kept & (prev >= 0) & (s != prev_sign), axis=1)
