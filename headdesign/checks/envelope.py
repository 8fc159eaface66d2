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
import os
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..design import load_design
from ..dynamics import build_inertial_basis
from ..errors import StudyError
from ..parallel import check_memory, map_chunks, note, worth_a_pool
from .._io import read_json
from ..servo.step_metrics import compute_step_metrics_batch
from ..servo import load_pid, shipped_gains, simulate, step_command, tuned_gains
from .envelope_file import DesignEntry, EnvelopeStudy
from .envelope_result import EnvelopeResult, RequirementResult
from .metrics import MotionMetrics, ServoTerms, build_evaluator, concat_metrics, finish_metrics
from .motions import build_motions, motion_table
from .clearance import clearance_summary, worst_clearance_model
from .requirements import NEEDS_COLLISION, NEEDS_GAZE, NOT_EVALUATED, Requirement, passes, requirement_values, worst_index
from .tolerances import ToleranceSamples, sample_tolerances, split_samples


def _evaluate_chunk(evaluator, chunk: ToleranceSamples) -> MotionMetrics:
    return evaluator(chunk.mass_scale, chunk.com_offset_m, chunk.assembly_offset_m)


def nbytes(obj) -> int:
    """Bytes of the arrays an object holds (dataclass fields, dicts, lists, arrays)."""
    if isinstance(obj, np.ndarray):
        return obj.nbytes
    if isinstance(obj, dict):
        return sum(nbytes(v) for v in obj.values())
    if isinstance(obj, (list, tuple)):
        return sum(nbytes(v) for v in obj)
    if hasattr(obj, "__dataclass_fields__"):
        return sum(nbytes(getattr(obj, f)) for f in obj.__dataclass_fields__)
    return 8


def memory_estimate_bytes(ev, basis, tol, n: int) -> float:
    """Memory of ``n`` Monte Carlo samples, from the arrays a probe of 8 samples makes (its part
    variations and the metrics evaluated on them), times 3: the chunks, their concatenation and
    the requirement values computed from it."""
    probe = sample_tolerances(basis, tol, 8, np.random.default_rng(tol.seed))
    per_sample = (nbytes(probe) + nbytes(_evaluate_chunk(ev, probe))) / 9
    return 3 * per_sample * (n + 1)


def _seconds_in_process(ev, basis, tol, n: int) -> float:
    """What ``n`` Monte Carlo samples would take in this process: a probe of one block of them, timed."""
    import time

    from .metrics import BLOCK

    probe = sample_tolerances(basis, tol, min(n, BLOCK), np.random.default_rng(tol.seed))
    t0 = time.perf_counter()
    _evaluate_chunk(ev, probe)
    return (time.perf_counter() - t0) * n / max(1, min(n, BLOCK))


def run_envelope(study: EnvelopeStudy, workers: int | None = None, scheduler: str | None = None, progress: bool = True,
                 samples: int | None = None, models: bool = False) -> EnvelopeResult:
    """Evaluate every design of ``study``; ``samples`` overrides the file's Monte Carlo count;
    ``models``: also the 3-D model of each design's smallest clearance (``res.worst_models``).

    A run whose memory estimate (:func:`memory_estimate_bytes`) exceeds what the machine has
    available is refused before its samples are drawn."""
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
        res.motion_tables[dname] = motion_table(basis.head, motions, study.dt_s, _human_speed(study, basis.head))
        terms = {j: ServoTerms.from_model(s, study.servos[s]) for j, s in entry.servos.items()}
        ev = build_evaluator(basis, motions, {"servos": terms}, study.dt_s)
        check_memory(memory_estimate_bytes(ev, basis, tol, n), study.path if samples is None else None,
                     "tolerances.samples" if samples is None else "--samples", f"{n} Monte Carlo samples of design {dname}")
        rng = np.random.default_rng(tol.seed)
        mc = sample_tolerances(basis, tol, n, rng)
        chunks = split_samples(mc, ev.designs_per_chunk())
        # A local pool costs its start; samples that take less than that in this process stay here.
        pool = scheduler or worth_a_pool(_seconds_in_process(ev, basis, tol, n), workers)
        parts = map_chunks(_evaluate_chunk, ev, chunks, scheduler, workers if pool else 1, label=f"envelope {dname}", progress=progress)
        raw = concat_metrics(parts)
        steps = _step_metrics(study, entry, raw, design, progress) if any(
            r.kind.needs_tuning and (r.designs is None or dname in r.designs) for r in study.requirements) else {}
        if steps and entry.tuning is not None:
            how = "shipped gains" if entry.tuning.suffix == ".json" else "tuned in this run"
            res.gains_from[dname] = f"{os.path.relpath(entry.tuning, study.path.parent)} ({how})"
        post = ev.samples.posture_q[int(raw.servo_sets["servos"].holding_posture[0])] if entry.servos else None
        if post is not None:
            res.worst_postures[dname] = {j: math.degrees(float(post[i])) for i, j in enumerate(ev.joints)}
        collision_reqs = [r for r in study.requirements if r.name in NEEDS_COLLISION and (r.designs is None or dname in r.designs)]
        clearance = None
        if collision_reqs:
            note(f"{study.path}: clearance of {design.name} along the motions"
                 f" ({max(r.gaze['samples'] for r in collision_reqs)} Monte Carlo placements)", progress)
            summary, clearance = clearance_summary(design, motions, basis, mc.assembly_offset_m, max(r.gaze["samples"] for r in collision_reqs))
            res.clearances[dname] = summary
            if models:
                res.worst_models[dname] = worst_clearance_model(design, motions, clearance, basis, mc.assembly_offset_m)
        for req in study.requirements:
            if req.designs is not None and dname not in req.designs:
                continue
            if req.name in NEEDS_COLLISION:
                res.results.append(_clearance_requirement(req, dname, clearance))
                continue
            if req.name in NEEDS_GAZE:
                res.results.append(_gaze_requirement(req, dname, entry, study, design, res, workers, scheduler, progress))
                continue
            res.results.extend(_evaluate_requirement(req, dname, entry, study, raw, motions, steps))
    return res


def _human_speed(study: EnvelopeStudy, head) -> dict:
    """Each optimal gaze motion that gives its own duration, again at the human main sequence
    (its default): not in the motion set, shown beside it."""
    out = {}
    for name, (prof, _) in study.motions.items():
        if prof.kind == "optimal_gaze" and "duration_s" in prof.params:
            human = replace(prof, params={k: v for k, v in prof.params.items() if k != "duration_s"})
            out[f"{name} (human main sequence)"] = human.build(head.joint_names, head)
    return out


def _gaze_requirement(req: Requirement, dname, entry, study, design, res, workers, scheduler, progress) -> RequirementResult:
    """The gaze-error budget (:mod:`headdesign.gaze.budget`): the nominal rig (no assembly
    error: the servos' static error and matching only), then the Monte Carlo samples of the
    file's camera and servo-zero tolerances; the ablation of each source alone beside."""
    from ..gaze.budget import BudgetJob, GazeTolerances, ablation, run_budget

    tol = study.tolerances
    g = req.gaze
    gains = _gains(study, entry, design, progress)
    job = BudgetJob(str(entry.file), gains, GazeTolerances(tol.camera_rotation_rad, tol.camera_offset_m, tol.servo_zero_rad),
                    g["calibrated"], g["trials"], design.calibration_distance_m)
    note(f"{study.path}: gaze budget of {design.name}: {g['samples']} samples x {g['trials']} gazes"
         f"{', calibrated' if g['calibrated'] else ''} (seconds each)", progress)
    nominal = run_budget(replace(job, tolerances=GazeTolerances(0.0, 0.0, 0.0)), 1, tol.seed, workers=1)
    samples = run_budget(job, g["samples"], tol.seed + 1, workers, scheduler)
    values = np.array([r["gaze_error_rad"] for r in nominal + samples])
    abl = ablation(job, g["ablation_samples"], tol.seed + 2, workers, scheduler) if g["ablation_samples"] else {}
    res.gaze_budgets[dname] = {"calibrated": g["calibrated"], "gaze_error_rad": values.tolist(), "limit_rad": req.absolute_limit,
                               "E_g_px": [r["E_g_px"] for r in nominal + samples],
                               "tolerances": {"camera_rotation_deg": math.degrees(tol.camera_rotation_rad), "camera_offset_mm": tol.camera_offset_m * 1e3,
                                              "servo_zero_deg": math.degrees(tol.servo_zero_rad)},
                               "ablation": {src: {str(cal).lower(): [r["gaze_error_rad"] for r in rs] for cal, rs in d.items()}
                                            for src, d in abl.items()},
                               "ablation_E_g_px": {src: {str(cal).lower(): [float(np.mean(r["E_g_px"])) if r["E_g_px"] else math.inf for r in rs]
                                                         for cal, rs in d.items()} for src, d in abl.items()}}
    limit = req.absolute_limit
    ok = passes(values, limit)
    worst_i = int(np.argmax(np.where(np.isnan(values), np.inf, values)))
    kind = req.kind
    return RequirementResult(dname, req.name, None, kind.description, kind.unit, kind.scale, kind.si_unit, float(values[0]), float(values[worst_i]),
                             limit, float(np.mean(ok)), int(values.size), worst_i, "pass" if bool(np.all(ok)) else "fail")


def _clearance_requirement(req: Requirement, dname, clearance) -> RequirementResult:
    """A collision requirement over the nominal design and its first ``samples`` Monte Carlo
    placements: the smallest distance between parts along every motion, held above the limit."""
    kind = req.kind
    values = clearance.min_distance_m[: 1 + req.gaze["samples"]]
    limit = req.absolute_limit
    ok = passes(values, limit, at_least=True)
    worst_i = worst_index(values, at_least=True)
    return RequirementResult(dname, req.name, None, kind.description, kind.unit, kind.scale, kind.si_unit, float(values[0]),
                             float(values[worst_i]), limit, float(np.mean(ok)), int(values.size), worst_i,
                             "pass" if bool(np.all(ok)) else "fail", at_least=True)


def _gains(study: EnvelopeStudy, entry: DesignEntry, design, progress: bool) -> dict:
    """The gains the design's servos run: ``{joint: (Gains, StepSpec, model path)}``."""
    if entry.tuning.suffix == ".json":
        return shipped_gains(entry.tuning)
    return tuned_gains(load_pid(entry.tuning))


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


def _step_metrics(study: EnvelopeStudy, entry: DesignEntry, raw: MotionMetrics, design, progress: bool = False) -> dict:
    """Settling time and steady-state error of the tuned gains, at the nominal design and the
    first ``step_samples`` Monte Carlo samples (their loads: J, gravity), worst over the
    tuning spec's postures. ``{joint: {metric: (S,)}}``."""
    if entry.tuning.suffix == ".json":  # the gains the team ships: evaluated, not re-derived
        shipped_for = read_json(entry.tuning, StudyError).get("design")
        if shipped_for not in (None, design.name):
            raise StudyError(study.path, f"designs.{entry.name}.tuning", f"{entry.tuning.name} holds the gains of design {shipped_for!r}, not {design.name!r}")
        gains = shipped_gains(entry.tuning)
    else:
        note(f"{study.path}: tuning the servos of {design.name} with {entry.tuning.name} (about 10 s; name the gains you ship in "
             f"designs.{entry.name}.tuning to skip this)", progress)
        pid = load_pid(entry.tuning)
        if pid.design.resolve() != entry.file.resolve():
            raise StudyError(study.path, f"designs.{entry.name}.tuning", f"{entry.tuning.name} tunes {pid.design}, not this design's {entry.file}")
        gains = tuned_gains(pid)
    common = raw.design
    S = min(1 + study.tolerances.step_samples, common.value("total_mass_kg").size)
    out = {}
    for j, sname in entry.servos.items():
        if j not in gains:
            raise StudyError(study.path, f"designs.{entry.name}.tuning", f"{entry.tuning.name} has no gains for {j}")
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
            sm = compute_step_metrics_batch(r.t_s, r.position_rad, np.full(S, posture), spec)  # every sample's response at once
            ts = np.maximum(ts, np.where(sm["settled"], sm["settling_time_s"], math.inf))
            sse = np.maximum(sse, sm["steady_state_error_rad"])
        out[j] = {"settling_time_s": ts, "steady_state_error_rad": sse}
    return out
