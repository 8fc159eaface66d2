"""The gaze-error budget of a design: Monte Carlo over its assembly tolerances, with the servos'
static error and the matching error in every trial, calibrated or not.

One sample: camera rotations, optical-centre offsets and servo zeros drawn uniformly within
their ± tolerances; the rig built with them; if ``calibrated``, Sec. 4's calibration and the
pose modules' adjustment and the servos' re-zeroing; then ``trials`` cooperative gazes at random
scenes (the exact controller, closed loop) through the servo simulation with the design's
gains. A trial's gaze error is the angle between each camera's optical axis and its ray to the
interest point, the worse of the two cameras (rad; E_g in px beside it).

The ablation (:func:`ablation`) runs the same with one source at a time — camera rotation,
optical-centre offset, servo zeros, the servos' static error, matching (an otherwise ideal rig)
— so the report can say which dominates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .rig import JOINTS, CameraError, RigErrors

SOURCES = ("camera_rotation", "camera_offset", "servo_zero", "servo_static", "matching")


@dataclass(frozen=True)
class GazeTolerances:
    """± bounds of the gaze budget (uniform): camera rotation per axis (rad), optical-centre
    offset per axis (m), servo zero (rad)."""

    camera_rotation_rad: float = math.radians(3.5)
    camera_offset_m: float = 0.020
    servo_zero_rad: float = math.radians(27.0)


@dataclass(frozen=True)
class BudgetJob:
    """What one worker needs (picklable)."""

    design_file: str
    gains: object
    tolerances: GazeTolerances
    calibrated: bool
    trials: int
    calibration_distance_m: float
    sources: tuple = SOURCES


def draw_errors(rng, tol: GazeTolerances, sources=SOURCES) -> RigErrors:
    def u(b, n):
        return rng.uniform(-b, b, n)

    cams = []
    for _ in range(2):
        rot = u(tol.camera_rotation_rad, 3) if "camera_rotation" in sources else np.zeros(3)
        off = u(tol.camera_offset_m, 3) if "camera_offset" in sources else np.zeros(3)
        cams.append(CameraError(tuple(rot), tuple(off)))
    zero = {j: float(u(tol.servo_zero_rad, 1)[0]) if "servo_zero" in sources else 0.0 for j in JOINTS}
    return RigErrors(cams[0], cams[1], zero)


class _Exact:
    """Joints that reach their command plus the zeros (no static error)."""

    def __init__(self, rig):
        self.rig, self.command, self.servo_angle = rig, np.zeros(3), np.zeros(3)

    @property
    def zeros(self):
        return np.array([self.rig.errors.servo_zero_rad.get(j, 0.0) for j in JOINTS])

    def at(self, command):
        self.command = self.servo_angle = np.asarray(command, float).copy()
        return self

    def __call__(self, command):
        self.at(command)
        return self.command + self.zeros

    def move(self, start, command):
        return self(command)


def run_sample(job: BudgetJob, seed: int) -> dict:
    """One Monte Carlo sample: ``{"gaze_error_rad": worst over its trials, "E_g_px": [...]}``."""
    from . import calibrate as C
    from . import cooperative as G
    from .rig import Rig
    from .servo_drive import ServoDrive
    from .study import eye_point, random_scene

    rng = np.random.default_rng(seed)
    head = _head(job.design_file)
    err = draw_errors(rng, job.tolerances, job.sources)
    truth = Rig(head, errors=err)
    model = Rig(head)
    static = "servo_static" in job.sources

    def drive_for(rig):
        return ServoDrive(rig, job.gains) if static else _Exact(rig)

    kw = {"noise_std": 1.0 if "matching" in job.sources else 0.0, "rng": rng}
    rig = truth
    if job.calibrated:
        try:
            rig = _calibrated(job, truth, drive_for, kw)
        except C.CalibrationError:  # a rig the procedure cannot calibrate: its gaze is not bounded
            return {"gaze_error_rad": math.inf, "E_g_px": [], "calibration_failed": True}

    errs, px = [], []
    for k in range(job.trials):
        planes = random_scene(rng, eye_point(model), (0.8, 3.0), seed + k)
        drv = drive_for(rig).at(np.zeros(3))
        try:
            r = G.gaze(rig, model, drv, planes, method="exact", closed_loop=True, render_kw=kw)
        except ValueError:
            continue
        e, d = G.gaze_error(rig, drv.servo_angle + drv.zeros, r.target_world)
        f = rig.intrinsics.fx_px
        errs.append(max(math.atan(math.hypot(d[0], d[1]) / f), math.atan(math.hypot(d[2], d[3]) / f)))
        px.append(e)
    return {"gaze_error_rad": max(errs) if errs else math.inf, "E_g_px": px}


_HEADS: dict = {}


def _head(design_file):
    """The design's model, built once per process (the workers reuse it)."""
    if design_file not in _HEADS:
        from ..design import load_design
        from ..dynamics import build_head_model

        _HEADS[design_file] = build_head_model(load_design(design_file))
    return _HEADS[design_file]


def _calibrated(job, truth, drive_for, kw):
    from . import calibrate as C

    d = drive_for(truth)
    cal, rig = C.calibrate_camera_poses(truth, C.from_initial_position(d), render_kw=kw)
    d = drive_for(rig)
    initial = C.from_initial_position(d)(np.zeros(3))  # p_c: the head put at q = 0 as in Sec. 4.1
    z = C.calibrate_servo_zeros(rig, C.from_zero(d), job.calibration_distance_m, render_kw=kw, initial_q=initial)
    return rig.rezeroed(z.estimated_rad)


def _chunk(job: BudgetJob, seeds) -> list:
    return [run_sample(job, s) for s in seeds]


def run_budget(job: BudgetJob, samples: int, seed: int = 0, workers: int | None = None, scheduler: str | None = None,
               progress: bool = False) -> list[dict]:
    """``samples`` Monte Carlo samples (seeded), on the local pool or a Dask cluster."""
    from ..parallel import map_chunks

    seeds = [seed * 100_003 + i for i in range(samples)]
    chunks = [seeds[i:i + 1] for i in range(samples)]
    return [r for part in map_chunks(_chunk, job, chunks, scheduler, workers, label="gaze budget", progress=progress) for r in part]


def ablation(job: BudgetJob, samples: int, seed: int = 0, workers: int | None = None, scheduler: str | None = None) -> dict:
    """Each error source alone, calibrated and not: ``{source: {calibrated: [sample dicts]}}``."""
    from ..parallel import map_chunks

    out = {}
    jobs = [(src, cal) for src in SOURCES for cal in (False, True)]
    chunks = [(src, cal, seed * 100_003 + 7919 * i + k) for i, (src, cal) in enumerate(jobs) for k in range(samples)]
    results = map_chunks(_ablation_chunk, job, chunks, scheduler, workers, label="gaze ablation", progress=False)
    for (src, cal, _), r in zip(chunks, results):
        out.setdefault(src, {}).setdefault(cal, []).append(r)
    return out


def _ablation_chunk(job: BudgetJob, c) -> dict:
    src, cal, s = c
    return run_sample(replace(job, sources=(src,) if src != "matching" else ("matching",), calibrated=cal), s)
