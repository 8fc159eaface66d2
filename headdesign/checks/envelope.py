"""Design-envelope checks (``kind = "envelope"``): every design against named requirements,
over a motion set and over Monte Carlo manufacturing tolerances.

The file (:mod:`headdesign.checks.envelope_file`) names servo models (``[servos]``), designs
with the servo of each joint and optionally the PID study whose gains they run
(``[designs.NAME]``), a motion set (``[motions.NAME]``, any study profile: the Fig. 12 run,
saccades), the tolerances (``[tolerances]``) and the requirements (``[requirements.NAME]``, NAME
from :data:`~headdesign.checks.requirements.REQUIREMENTS`). ``extends = "other.toml"`` takes
every table the file does not give from another envelope file.

Each requirement is ``value <= limit``. Its value is evaluated at the nominal design and at
every Monte Carlo sample (seeded, uniform within each tolerance); the requirement passes when
the worst case does. Tolerances vary each placed part independently: its mass (the shape
kept), its centre of mass within it, and its placement within its link. Joint placements stay
nominal within a variant (moving a joint is a different kinematic structure: see the sweep).

Units: limits carry their unit in the key (``max_W`` or ``max_mW``, ``max_s`` or ``max_ms``
...); everything is SI inside.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..design import load_design
from ..dynamics import build_inertial_basis
from ..errors import StudyError
from ..parallel import map_chunks
from ..servo import compute_step_metrics, load_pid, simulate, step_command, tuned_gains
from .envelope_file import DesignEntry, EnvelopeStudy
from .envelope_result import EnvelopeResult, RequirementResult
from .metrics import MotionMetrics, ServoTerms, build_evaluator, concat_metrics, finish_metrics
from .motions import build_motions
from .requirements import NOT_EVALUATED, Requirement, passes, requirement_values
from .tolerances import ToleranceSamples, sample_tolerances, split_samples


def _evaluate_chunk(evaluator, chunk: ToleranceSamples) -> MotionMetrics:
    return evaluator(chunk.mass_scale, chunk.com_offset_m, chunk.assembly_offset_m)


def run_envelope(study: EnvelopeStudy, workers: int | None = None, scheduler: str | None = None, progress: bool = True,
                 samples: int | None = None) -> EnvelopeResult:
    """Evaluate every design of ``study``; ``samples`` overrides the file's Monte Carlo count."""
    tol = study.tolerances
    n = tol.samples if samples is None else samples
    res = EnvelopeResult(study.title, str(study.path), n, tol.seed, {})
    for dname, entry in study.designs.items():
        design = load_design(entry.file)
        basis = build_inertial_basis(design)
        motions = build_motions(study, basis.head)
        if not res.motions:
            res.motions = {m.name: {"duration_s": m.trajectory.duration_s, "gaze_shift": m.gaze_shift, "kind": study.motions[m.name][0].kind}
                           for m in motions}
        terms = {j: ServoTerms.from_model(s, study.servos[s]) for j, s in entry.servos.items()}
        ev = build_evaluator(basis, motions, {"servos": terms}, study.dt_s)
        rng = np.random.default_rng(tol.seed)
        mc = sample_tolerances(basis, tol, n, rng)
        parts = map_chunks(_evaluate_chunk, ev, split_samples(mc, ev.designs_per_chunk()), scheduler, workers, label=f"envelope {dname}", progress=progress)
        raw = concat_metrics(parts)
        steps = _step_metrics(study, entry, raw, design) if any(
            r.kind.needs_tuning and (r.designs is None or dname in r.designs) for r in study.requirements) else {}
        post = ev.samples.posture_q[int(raw.servo_sets["servos"].holding_posture[0])] if entry.servos else None
        if post is not None:
            res.worst_postures[dname] = {j: math.degrees(float(post[i])) for i, j in enumerate(ev.joints)}
        for req in study.requirements:
            if req.designs is not None and dname not in req.designs:
                continue
            res.results.extend(_evaluate_requirement(req, dname, entry, study, raw, motions, steps))
    return res


def _evaluate_requirement(req: Requirement, dname, entry, study, raw, motions, steps) -> list[RequirementResult]:
    kind = req.kind
    if req.name in NOT_EVALUATED:
        return [RequirementResult(dname, req.name, None, kind.description, kind.unit, kind.scale, kind.si_unit, math.nan, math.nan,
                                  req.absolute_limit, math.nan, 0, None, "skipped", NOT_EVALUATED[req.name])]
    out = []
    finished = finish_metrics(raw, motions, req.dwell_s)
    for j, values, limit in requirement_values(req, finished["design"], finished["servos"], entry.servos, study.servos, steps):
        ok = passes(values, limit)
        worst_i = int(np.argmax(np.where(np.isnan(values), np.inf, values)))
        out.append(RequirementResult(dname, req.name, j, kind.description, kind.unit, kind.scale, kind.si_unit, float(values[0]), float(values[worst_i]),
                                     limit, float(np.mean(ok)), int(values.size), worst_i, "pass" if bool(np.all(ok)) else "fail"))
    return out


def _step_metrics(study: EnvelopeStudy, entry: DesignEntry, raw: MotionMetrics, design) -> dict:
    """Settling time and steady-state error of the tuned gains, at the nominal design and the
    first ``step_samples`` Monte Carlo samples (their loads: J, gravity), worst over the
    tuning spec's postures. ``{joint: {metric: (S,)}}``."""
    pid = load_pid(entry.tuning)
    if pid.design.resolve() != entry.file.resolve():
        raise StudyError(study.path, f"designs.{entry.name}.tuning", f"{entry.tuning.name} tunes {pid.design}, not this design's {entry.file}")
    gains = tuned_gains(pid)
    common = raw.design
    S = min(1 + study.tolerances.step_samples, common.value("total_mass_kg").size)
    out = {}
    for j, sname in entry.servos.items():
        g, spec, servo_path = gains[j]
        model = study.servos[sname]
        if Path(model.path).resolve() != servo_path:
            raise StudyError(study.path, f"designs.{entry.name}.servos.{j}", f"{sname} is {model.path}, but {entry.tuning.name} tuned {servo_path}")
        p = model.parameters
        load = {"inertia_kgm2": common.value("load_inertia_kgm2", j)[:S],
                "gravity_amplitude_Nm": common.value("gravity_amplitude_Nm", j)[:S],
                "gravity_phase_rad": common.value("gravity_phase_rad", j)[:S]}
        ts = np.zeros(S)
        sse = np.zeros(S)
        for posture in spec.postures_rad:
            cmd = step_command(spec.amplitude_rad, spec.duration_s, p.sample_period_s, posture, spec.t_step_s)
            r = simulate(p, load, (g.kp, g.ki, g.kd), np.repeat(cmd[:, None], S, axis=1))
            for b in range(S):
                sm = compute_step_metrics(r.t_s, r.position_rad[:, b], posture, spec)
                ts[b] = max(ts[b], sm.settling_time_s if sm.settled else math.inf)
                sse[b] = max(sse[b], sm.steady_state_error_rad)
        out[j] = {"settling_time_s": ts, "steady_state_error_rad": sse}
    return out
