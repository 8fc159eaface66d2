"""PID tuning of each servo against its model and its load (python-control + scipy.optimize).

The spec is :class:`~headdesign.servo.step_metrics.StepSpec`: time-domain constraints (no
overshoot or oscillation beyond the band, settled by a deadline) with the actuator limits in
the simulation (duty ±1, current limit), and margins of the linearised loop. A margin target
alone does not prevent overshoot, so the time-domain constraints are explicit.

Two tuners:
- :func:`tune_paper_procedure` — the paper's procedure automated on the model: raise Kp from 0 until
  overshoot appears and keep the largest without; then raise Ki until the steady response
  fluctuates by more than the band and keep the largest without; then the smallest Kd that
  suppresses what remains.
- :func:`tune_optimizer` — differential evolution over log-gains, minimising the settling
  time with the spec as constraints.

Step metrics are python-control's ``step_info`` (settling band = band/amplitude, ``timepts``
given); margins ``stability_margins`` of the discrete loop; the reported responses are
``input_output_response`` of the closed loop as a discrete ``nlsys``.
"""

from __future__ import annotations

import contextvars
import itertools
import math
import threading
import warnings
from dataclasses import dataclass, field, fields, replace

import numpy as np

from .linear import build_closed_loop_nlsys, build_loop_tf, build_plant_dtf, initial_state
from .parameters import ServoModel
from .servo_load import ServoLoad
from .simulate import Gains, StepResponse, delay_command, simulate, step_command
from .step_metrics import StepMetrics, StepSpec, compute_step_metrics, compute_step_metrics_batch


def _batch_metrics(model: ServoModel, load: ServoLoad, kp, ki, kd, spec: StepSpec, variants=None):
    """Worst-case metrics over the spec's postures (and model ``variants``, a list of
    ServoParameters; default the model's own) for a batch of gains, in one simulation.

    Returns dict of arrays (B,): settling_time_s (inf if not settled), overshoot_rad,
    fluctuation_rad, sse_rad, settled (bool), reversals."""
    p = model.parameters
    variants = list(variants) if variants else [p]
    kp, ki, kd = (np.ravel(x) for x in np.broadcast_arrays(np.asarray(kp, float), np.asarray(ki, float), np.asarray(kd, float)))
    B, P, V = kp.size, len(spec.postures_rad), len(variants)
    # Column (variant v, posture k, candidate b) = (v*P + k)*B + b.
    cmds = np.stack([step_command(spec.amplitude_rad, spec.duration_s, p.sample_period_s, post, spec.t_step_s)
                     for post in spec.postures_rad], axis=1)
    params = {f.name: np.repeat([getattr(v, f.name) for v in variants], P * B) for f in fields(type(p))}
    r = _simulate_positions(params, load, (np.tile(kp, P * V), np.tile(ki, P * V), np.tile(kd, P * V)), np.tile(np.repeat(cmds, B, axis=1), (1, V)))
    # compute_step_metrics of every column, in one pass over the batch.
    m = compute_step_metrics_batch(r.t_s, r.position_rad, np.tile(np.repeat(np.asarray(spec.postures_rad, float), B), V), spec,
                                   settling_if_within=True)  # an unsettled column's settling time is not used
    worst = {"settling_time_s": np.zeros(B), "overshoot_rad": np.zeros(B), "fluctuation_rad": np.zeros(B),
             "sse_rad": np.zeros(B), "settled": np.ones(B, bool), "reversals": np.zeros(B, int)}
    for v in range(V):
        for k in range(P):
            for b in range(B):
                col = (v * P + k) * B + b
                settled = m["settled"][col]
                worst["settling_time_s"][b] = max(worst["settling_time_s"][b], m["settling_time_s"][col] if settled else math.inf)
                worst["overshoot_rad"][b] = max(worst["overshoot_rad"][b], m["overshoot_rad"][col])
                worst["fluctuation_rad"][b] = max(worst["fluctuation_rad"][b], m["fluctuation_rad"][col])
                worst["sse_rad"][b] = max(worst["sse_rad"][b], m["steady_state_error_rad"][col])
                worst["settled"][b] &= settled
                worst["reversals"][b] = max(worst["reversals"][b], m["reversals"][col])
    return worst


# --------------------------------------------------------------------------------------------
# Tunings side by side: their simulations as one batch.
_LOCAL = threading.local()


def _simulate_positions(params, load, gains, cmds) -> StepResponse:
    """``simulate(..., positions_only=True)``; in a tuning run by :func:`run_side_by_side`,
    together with the simulations the other tunings are waiting for."""
    box = getattr(_LOCAL, "side_by_side", None)
    if box is None:
        return simulate(params, load, gains, cmds, positions_only=True)
    return box.simulate(params, load, gains, cmds)


class _SideBySide:
    """The simulations of tunings running side by side (:func:`run_side_by_side`).

    Each tuning has a thread, but one thread runs at a time: it holds ``cond``'s lock while it
    works and lets it go only while it waits here for a simulation. When every tuning still
    running is waiting, their requests are simulated as the columns of one batch: the columns
    of a batch do not interact, so each gets the numbers it gets alone, and the firmware loop
    makes one pass over all of them instead of one pass each (it costs per pass more than per
    column)."""

    def __init__(self, n: int):
        self.cond = threading.Condition()
        self.active = n
        self.pending: dict = {}
        self.done: dict = {}
        self.tickets = itertools.count()

    def simulate(self, params, load, gains, cmds) -> StepResponse:  # called holding self.cond
        ticket = next(self.tickets)
        self.pending[ticket] = (params, load, gains, np.asarray(cmds, dtype=float))
        while ticket not in self.done:
            if len(self.pending) >= self.active:
                self._run_pending()
            else:
                self.cond.wait()
        ok, value = self.done.pop(ticket)
        if not ok:
            raise value
        return value

    def leave(self) -> None:  # called holding self.cond
        self.active -= 1
        self.cond.notify_all()

    def _run_pending(self) -> None:
        requests, self.pending = self.pending, {}
        try:
            groups: dict = {}
            for ticket, (params, load, gains, cmds) in requests.items():
                groups.setdefault(_merge_key(params, cmds) or ("alone", ticket), []).append(ticket)
            for key, tickets in groups.items():
                if key[0] != "alone" and len(tickets) > 1:
                    try:
                        self.done.update(zip(tickets, [(True, r) for r in _simulate_merged([requests[t] for t in tickets])]))
                        continue
                    except Exception:  # noqa: BLE001 - each request again on its own, to fail (or not) as it would alone
                        pass
                for t in tickets:
                    try:
                        self.done[t] = (True, simulate(*requests[t], positions_only=True))
                    except Exception as e:  # noqa: BLE001 - raised in the thread that asked
                        self.done[t] = (False, e)
        except BaseException as e:  # noqa: BLE001 - every request gets an answer, or its thread would wait for ever
            for t in requests:
                self.done.setdefault(t, (False, e))
        finally:
            self.cond.notify_all()


def _merge_key(params, cmds):
    """Requests with the same key can share a batch: the same number of samples and one
    sample period (a batch has one)."""
    Ts = np.asarray(params.get("sample_period_s") if isinstance(params, dict) else None, dtype=float)
    if cmds.ndim != 2 or Ts.ndim != 1 or not Ts.size or not np.all(Ts == Ts[0]):
        return None
    return ("batch", cmds.shape[0], float(Ts[0]))


def _simulate_merged(requests) -> list:
    """One simulation of the columns of several requests (params dicts of arrays, loads,
    gains, commands (K, n)); the response of each request, as :func:`simulate` gives it."""
    from ._loop import _LOAD_NAMES, _PARAM_NAMES

    sizes = [cmds.shape[1] for *_, cmds in requests]

    def column(value, n):
        return np.broadcast_to(np.asarray(value, dtype=float), (n,))

    params = {k: np.concatenate([column(p[k], n) for (p, *_), n in zip(requests, sizes)]) for k in _PARAM_NAMES}
    load = {k: np.concatenate([column(ld[k] if isinstance(ld, dict) else getattr(ld, k), n) for (_, ld, *_), n in zip(requests, sizes)])
            for k in _LOAD_NAMES}
    gains = tuple(np.concatenate([column(g[i], n) for (_, _, g, _), n in zip(requests, sizes)]) for i in range(3))
    r = simulate(params, load, gains, np.concatenate([cmds for *_, cmds in requests], axis=1), positions_only=True)
    out, start = [], 0
    for (*_, cmds), n in zip(requests, sizes):
        out.append(StepResponse(r.t_s, cmds, np.ascontiguousarray(r.position_rad[:, start:start + n]), None, None, None))
        start += n
    return out


def run_side_by_side(jobs) -> list:
    """Run the zero-argument callables ``jobs`` (tunings) with their step simulations merged
    (see :class:`_SideBySide`); their results in order. The numbers are those of running them
    one after the other; a job that raises raises here (the first such in order), after all
    have run."""
    jobs = list(jobs)
    if len(jobs) < 2:
        return [job() for job in jobs]
    box = _SideBySide(len(jobs))
    results: list = [None] * len(jobs)

    def body(i, job):
        with box.cond:
            _LOCAL.side_by_side = box
            try:
                results[i] = (True, job())
            except BaseException as e:  # noqa: BLE001 - re-raised by the caller's thread
                results[i] = (False, e)
            finally:
                _LOCAL.side_by_side = None
                box.leave()

    threads = [threading.Thread(target=contextvars.copy_context().run, args=(body, i, job), name=f"tuning-{i}", daemon=True)
               for i, job in enumerate(jobs)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for ok, value in results:
        if not ok:
            raise value
    return [value for _, value in results]


MARGIN_GRID_POINTS = 1000
"""Frequencies of the loop's response for its margins, log-spaced from 1e-3 rad/s to Nyquist."""


def margin_frequencies_rad_s(sample_period_s: float) -> np.ndarray:
    """The fixed grid the margins are found on (see :func:`compute_margins`)."""
    return np.logspace(-3.0, math.log10(math.pi / sample_period_s), MARGIN_GRID_POINTS)[:-1]


_GRIDS: dict = {}


def _margin_grid(sample_period_s: float) -> np.ndarray:
    """:func:`margin_frequencies_rad_s`, made once per sample period (read-only)."""
    if sample_period_s not in _GRIDS:
        w = margin_frequencies_rad_s(sample_period_s)
        w.setflags(write=False)
        _GRIDS[sample_period_s] = w
    return _GRIDS[sample_period_s]


def compute_margins(model: ServoModel, load: ServoLoad, gains: Gains, plant_dtf=None) -> dict:
    """Phase and gain margins of the linearised discrete loop (python-control).

    Found by python-control's frequency-response method on a fixed grid
    (:func:`margin_frequencies_rad_s`), not on the grid python-control would derive from the
    loop's poles: these loops are of high order, so python-control leaves its polynomial method
    for the frequency response anyway, and the poles it would take the grid from come from an
    eigenvalue solve whose last digits depend on the BLAS kernel of the machine. Through the
    grid's spline those digits moved the phase margin by up to 0.007 deg, enough to send the
    tuner's optimizer to another optimum on another processor (left_pan Kp 73.7 with
    OpenBLAS's Haswell kernel, 83.2 with SkylakeX). On a fixed grid the response is evaluated by
    polynomials alone and the margins are the same on every machine."""
    import control as ct

    L = build_loop_tf(model.parameters, load, gains, plant_dtf)
    with warnings.catch_warnings():
        # Expected on these loops, and harmless: the two integrators (z = 1) divide by zero
        # where python-control evaluates the loop near zero frequency. Nothing else is hidden.
        warnings.filterwarnings("ignore", message="(divide by zero|invalid value) encountered", category=RuntimeWarning,
                                module=r"control\.")
        # The response on the grid; stability_margins fits its own interpolating spline to it
        # (a smooth FRD passed in would be fitted twice, the first fit unused).
        frd = ct.frd(L, _margin_grid(model.parameters.sample_period_s))
        with _vectorised_frd_eval(frd):
            gm, pm, _, wpc, wgc, _ = ct.stability_margins(frd)
    cl = ct.feedback(L, 1)
    stable = bool(np.all(np.abs(cl.poles()) < 1.0))
    gm_db = 20 * math.log10(gm) if gm is not None and np.isfinite(gm) and gm > 0 else math.inf
    return {"phase_deg": float(pm) if np.isfinite(pm) else math.inf, "gain_db": gm_db,
            "phase_crossover_rad_s": float(wpc) if np.isfinite(wpc) else None,
            "gain_crossover_rad_s": float(wgc) if np.isfinite(wgc) else None, "closed_loop_stable": stable}


VECTORISED_FRD_EVAL = True
"""Evaluate python-control's interpolating FRD at all the frequencies of a call at once
during :func:`compute_margins` (see :func:`_vectorised_frd_eval`). False: python-control's
own evaluation, one frequency at a time (the same numbers; the margins then take about
ten times as long)."""

_FRD_PATCH = {"lock": threading.Lock(), "depth": 0, "original": None, "verified": None, "helpers": None}


def _frd_eval_at_once(self, omega, squeeze=None):
    """``FrequencyResponseData.eval`` of a SISO interpolating FRD with one ``splev`` call
    for all the frequencies instead of one call per frequency (python-control 0.10's loop):
    scipy's spline is evaluated point by point either way, so the values are the same; any
    other case goes to python-control's own ``eval``."""
    if _FRD_PATCH["helpers"] is None:
        from control.lti import _process_frequency_response
        from scipy.interpolate import splev

        _FRD_PATCH["helpers"] = (_process_frequency_response, splev)
    _process_frequency_response, splev = _FRD_PATCH["helpers"]
    w = np.array(omega, ndmin=1)
    if self._ifunc is None or self._ifunc.shape != (1, 1) or w.ndim != 1 or np.iscomplexobj(w):
        return _FRD_PATCH["original"](self, omega, squeeze=squeeze)
    out = np.empty((1, 1, len(w)), dtype=complex)
    if len(w):
        re, im = splev(w, self._ifunc[0, 0], der=0)
        out[0, 0, :] = re + 1.0j * im
    return _process_frequency_response(self, omega, out, squeeze=squeeze)


class _vectorised_frd_eval:
    """While python-control's ``stability_margins`` runs on the fixed grid: its FRD method
    evaluates the interpolated response on the whole grid three times (phase, gain, distance
    to -1), each by a Python loop of one ``splev`` per frequency, which took ~90 % of a
    tuning's margins. Inside this context the class's ``eval`` is :func:`_frd_eval_at_once`
    (the same margins algorithm, the same numbers; thread-safe, restored on exit). The first
    use in a process checks on ``frd``'s grid that both evaluations agree bit for bit, and
    keeps python-control's own if they do not (another scipy or python-control)."""

    def __init__(self, frd):
        self.frd = frd
        self.active = False

    def __enter__(self):
        from control import frdata

        if not VECTORISED_FRD_EVAL:
            return self
        P = _FRD_PATCH
        with P["lock"]:
            cls = frdata.FrequencyResponseData
            if P["depth"] == 0:
                P["original"] = cls.eval
            if P["verified"] is None:
                probe = frdata.FRD(self.frd, smooth=True)
                ref, fast = P["original"](probe, probe.omega), _frd_eval_at_once(probe, probe.omega)
                P["verified"] = bool(np.array_equal(ref, fast, equal_nan=True) and np.array_equal(np.signbit(ref.real), np.signbit(fast.real))
                                     and np.array_equal(np.signbit(ref.imag), np.signbit(fast.imag)))
            if not P["verified"]:
                return self
            cls.eval = _frd_eval_at_once
            P["depth"] += 1
            self.active = True
        return self

    def __exit__(self, *exc):
        if self.active:
            from control import frdata

            P = _FRD_PATCH
            with P["lock"]:
                P["depth"] -= 1
                if P["depth"] == 0:
                    frdata.FrequencyResponseData.eval = P["original"]
        return False


def compute_minimum_move_time(model: ServoModel, load: ServoLoad, start_rad: float, amplitude_rad: float) -> float:
    """Lower bound on the time of a rest-to-rest move, from the torque the servo has.

    Bang-bang between the most the servo can accelerate anywhere along the move (its
    current-limited torque against the least gravity torque and Coulomb friction) and the most
    it can brake (helped by the largest gravity torque and by friction), never faster than the
    no-load speed unless gravity can push the load past it. Every real move accelerates and
    brakes less, so no controller does better and a spec window shorter than this cannot be met.
    Infinite when the servo cannot start the move, or cannot stop it anywhere on the way (no
    rest-to-rest move exists)."""
    p = model.parameters
    J = load.inertia_kgm2 + p.armature_kgm2
    th = np.linspace(start_rad, start_rad + amplitude_rad, 181)
    g = load.gravity_Nm(th) * np.sign(amplitude_rad)  # torque the motion must overcome
    c = p.coulomb_friction_Nm
    a1 = (p.max_torque_Nm - np.min(g) - c) / J
    a2 = (p.max_torque_Nm + np.max(g) + c) / J
    if a1 <= 0 or a2 <= 0:
        return math.inf
    d = abs(amplitude_rad)
    t = math.sqrt(2 * d * a2 / (a1 * (a1 + a2))) + math.sqrt(2 * d * a1 / (a2 * (a1 + a2)))
    v_peak = a1 * math.sqrt(2 * d * a2 / (a1 * (a1 + a2)))
    vmax = p.no_load_speed_rad_s
    if v_peak > vmax and np.min(g) + c >= 0:  # nothing pushes it past the no-load speed: cruise there
        t = vmax / a1 + vmax / a2 + (d - vmax**2 / (2 * a1) - vmax**2 / (2 * a2)) / vmax
    return float(t)


def margins_ok(m: dict, spec: StepSpec) -> bool:
    return m["closed_loop_stable"] and m["phase_deg"] >= spec.min_phase_margin_deg and m["gain_db"] >= spec.min_gain_margin_db


# --------------------------------------------------------------------------------------------
@dataclass
class TuneOutcome:
    """One tuner's gains for one servo and how they perform."""

    tuner: str
    gains: Gains
    steps: list[StepMetrics]
    margins: dict
    spec: StepSpec
    trace: dict = field(default_factory=dict)

    @property
    def meets_spec(self) -> bool:
        return all(s.meets(self.spec) for s in self.steps) and margins_ok(self.margins, self.spec)

    @property
    def worst_step(self) -> StepMetrics:
        return max(self.steps, key=lambda s: (not s.meets(self.spec), s.settling_time_s))

    def shortfall(self) -> dict:
        """By how much the gains miss each part of the spec (0 where they meet it), SI/deg/dB."""
        w = self.worst_step
        b = self.spec.band_rad
        return {
            "overshoot_deg": max(0.0, math.degrees(max(s.overshoot_rad for s in self.steps) - b)),
            "fluctuation_deg": max(0.0, math.degrees(max(s.fluctuation_rad for s in self.steps) - b)),
            "steady_state_error_deg": max(0.0, math.degrees(max(s.steady_state_error_rad for s in self.steps) - b)),
            "settling_s": 0.0 if all(s.settled for s in self.steps) else (w.settling_time_s - self.spec.settle_by_s if math.isfinite(w.settling_time_s) else None),
            "never_settles_in_window": any(not math.isfinite(s.settling_time_s) for s in self.steps),
            "reversals_in_hold": max(0, max(s.reversals for s in self.steps) - StepMetrics.MAX_REVERSALS),
            "phase_margin_deg": max(0.0, self.spec.min_phase_margin_deg - self.margins["phase_deg"]),
            "gain_margin_db": max(0.0, self.spec.min_gain_margin_db - self.margins["gain_db"]),
        }


def verify(model: ServoModel, load: ServoLoad, gains: Gains, spec: StepSpec, tuner: str, trace=None) -> TuneOutcome:
    """Run the gains through python-control's ``input_output_response`` of the nonlinear
    closed loop at every posture of the spec, and compute margins."""
    steps = []
    for posture in spec.postures_rad:
        t, theta, duty, current = _nlsys_step(model, load, gains, spec, posture)
        m = compute_step_metrics(t, theta, posture, spec, duty, current)
        m.minimum_move_time_s = compute_minimum_move_time(model, load, posture, spec.amplitude_rad)
        steps.append(m)
    return TuneOutcome(tuner, gains, steps, compute_margins(model, load, gains), spec, trace or {})


def _nlsys_step(model: ServoModel, load: ServoLoad, gains: Gains, spec: StepSpec, posture: float):
    """(t, theta, duty, current) of one step through python-control's input_output_response."""
    import control as ct

    p = model.parameters
    cmd = step_command(spec.amplitude_rad, spec.duration_s, p.sample_period_s, posture, spec.t_step_s)
    t = np.arange(len(cmd)) * p.sample_period_s
    sys = build_closed_loop_nlsys(p, load, gains)
    x0 = initial_state(p, load, gains, posture)
    resp = ct.input_output_response(sys, t, delay_command(cmd, p), x0)
    out = np.asarray(resp.outputs)
    return t, out[0], out[2], out[3]


def step_response(model: ServoModel, load: ServoLoad, gains: Gains, spec: StepSpec, posture: float):
    """(t, theta) of one step, through python-control (for plots)."""
    return _nlsys_step(model, load, gains, spec, posture)[:2]


# --------------------------------------------------------------------------------------------
def _first_true(mask) -> int | None:
    idx = np.flatnonzero(mask)
    return int(idx[0]) if idx.size else None


def tune_paper_procedure(model: ServoModel, load: ServoLoad, spec: StepSpec, kp_range=(1e-2, 1e3), ki_range=(1e-2, 1e4), kd_range=(1e-5, 10.0),
               n_grid: int = 60) -> TuneOutcome:
    """The paper's procedure (Sec. 6.2.1), automated on the model."""
    b = spec.band_rad
    trace = {}
    # 1. Kp up from 0 (Ki = Kd = 0) until overshoot appears; keep the largest without.
    kps = np.geomspace(*kp_range, n_grid)
    m = _batch_metrics(model, load, kps, 0.0, 0.0, spec)
    k = _first_true(m["overshoot_rad"] > b)
    if k is None:
        kp = kps[-1]
    elif k == 0:
        kp = kps[0]
    else:  # refine between the last without and the first with overshoot
        fine = np.linspace(kps[k - 1], kps[k], 20)
        mf = _batch_metrics(model, load, fine, 0.0, 0.0, spec)
        kf = _first_true(mf["overshoot_rad"] > b)
        kp = fine[max(0, (kf if kf is not None else len(fine)) - 1)]
    trace["kp_scan"] = {"values": kps.tolist(), "overshoot_deg": np.degrees(m["overshoot_rad"]).tolist()}
    # 2. Ki up from 0 until the steady response fluctuates by more than the band.
    kis = np.concatenate([[0.0], np.geomspace(*ki_range, n_grid)])
    m = _batch_metrics(model, load, kp, kis, 0.0, spec)
    k = _first_true(m["fluctuation_rad"] > b)
    ki = kis[-1] if k is None else kis[max(0, k - 1)]
    trace["ki_scan"] = {"values": kis.tolist(), "fluctuation_deg": np.degrees(m["fluctuation_rad"]).tolist()}
    # 3. The smallest Kd that suppresses what remains (overshoot, oscillation, settling).
    kds = np.concatenate([[0.0], np.geomspace(*kd_range, n_grid)])
    m = _batch_metrics(model, load, kp, ki, kds, spec)
    ok = (m["settled"] & (m["overshoot_rad"] <= b * (1 + 1e-9)) & (m["fluctuation_rad"] <= b * (1 + 1e-9))
          & (m["sse_rad"] <= b * (1 + 1e-9)) & (m["reversals"] <= StepMetrics.MAX_REVERSALS))
    k = _first_true(ok)
    kd = kds[k] if k is not None else kds[int(np.argmin(m["overshoot_rad"] + m["fluctuation_rad"]))]
    trace["kd_scan"] = {"values": kds.tolist(), "meets_time_spec": ok.tolist()}
    return verify(model, load, Gains(float(kp), float(ki), float(kd)), spec, "paper", trace)


ROBUSTNESS_CASES = (
    # Friction is only weakly determined by position logs (see identify.py): allow -40/+60 %.
    ("coulomb_friction_Nm", 0.6), ("coulomb_friction_Nm", 1.6),
    # The time constant from bus-polled logs is good to a few percent: the armature to ~30 %.
    ("rotor_inertia_kgm2", 0.7), ("rotor_inertia_kgm2", 1.3),
    ("current_limit_A", 0.9),
)
"""Model perturbations the selected gains are re-checked against (static friction scales with
Coulomb friction)."""


def robustness_variants(model: ServoModel) -> list:
    """The nominal parameters and the perturbed ones of :data:`ROBUSTNESS_CASES`."""
    p = model.parameters
    out = [p]
    for name, f in ROBUSTNESS_CASES:
        kw = {name: getattr(p, name) * f}
        if name == "coulomb_friction_Nm":
            kw["static_friction_Nm"] = p.static_friction_Nm * f
        out.append(replace(p, **kw))
    return out


def tune_optimizer(model: ServoModel, load: ServoLoad, spec: StepSpec, bounds_log10=((-2, 3), (-2, 4), (-5, 1)),
                   seed: int = 0, maxiter: int = 25, popsize: int = 10, robust: bool = True) -> TuneOutcome:
    """Differential evolution over log10 gains: minimise the worst settling time subject to the
    spec (time-domain constraints from the simulation, margins from python-control). With
    ``robust`` the time-domain spec must hold on the perturbed models of
    :data:`ROBUSTNESS_CASES` too, so the gains do not sit on the edge of one model."""
    from scipy.optimize import differential_evolution

    variants = robustness_variants(model) if robust else None
    b = spec.band_rad
    cache = {}
    Gd = build_plant_dtf(model.parameters, load)

    def objective(X):
        X = np.atleast_2d(X)
        if X.shape[0] != 3:
            X = X.T
        kp, ki, kd = 10.0 ** X
        m = _batch_metrics(model, load, kp, ki, kd, spec, variants)
        viol = (np.maximum(0, m["overshoot_rad"] - b) + np.maximum(0, m["fluctuation_rad"] - b) + np.maximum(0, m["sse_rad"] - b)) / b
        viol = viol + 0.2 * np.maximum(0, m["reversals"] - StepMetrics.MAX_REVERSALS)
        ts = np.where(np.isfinite(m["settling_time_s"]), m["settling_time_s"], spec.duration_s)
        cost = ts + np.where(m["settled"], 0.0, spec.duration_s) + spec.duration_s * np.minimum(viol, 100.0)
        for i in np.flatnonzero(cost < spec.duration_s):  # time-feasible: check the margins
            key = (round(X[0, i], 6), round(X[1, i], 6), round(X[2, i], 6))
            if key not in cache:
                cache[key] = compute_margins(model, load, Gains(kp[i], ki[i], kd[i]), Gd)
            mg = cache[key]
            short = max(0.0, spec.min_phase_margin_deg - mg["phase_deg"]) / 10 + max(0.0, spec.min_gain_margin_db - mg["gain_db"]) / 2
            if not mg["closed_loop_stable"]:
                short += 10
            cost[i] += spec.duration_s * short
        return cost

    res = differential_evolution(objective, bounds_log10, seed=seed, maxiter=maxiter, popsize=popsize, tol=1e-6,
                                 polish=False, vectorized=True, updating="deferred", init="sobol")
    kp, ki, kd = 10.0 ** res.x
    out = verify(model, load, Gains(float(kp), float(ki), float(kd)), spec, "optimizer",
                 {"evaluations": int(res.nfev), "generations": int(res.nit), "cost": float(res.fun), "robust": robust})
    if robust and not out.meets_spec:
        # No gains meet the spec on every perturbed model: settle for the nominal one and say so.
        nominal = tune_optimizer(model, load, spec, bounds_log10, seed, maxiter, popsize, robust=False)
        if nominal.meets_spec:
            return nominal
    return out


def check_robustness(model: ServoModel, load: ServoLoad, gains: Gains, spec: StepSpec) -> dict:
    """Does the time-domain spec still hold when the model is off by typical amounts?

    Returns ``{"<param> x<factor>": meets}`` for :data:`ROBUSTNESS_CASES`."""
    out = {}
    b = spec.band_rad * (1 + 1e-9)
    for (name, f), variant in zip(ROBUSTNESS_CASES, robustness_variants(model)[1:]):
        w = _batch_metrics(model, load, gains.kp, gains.ki, gains.kd, spec, [variant])
        out[f"{name} x{f:g}"] = bool(w["settled"][0] and w["overshoot_rad"][0] <= b and w["fluctuation_rad"][0] <= b
                                     and w["sse_rad"][0] <= b and w["reversals"][0] <= StepMetrics.MAX_REVERSALS)
    return out
