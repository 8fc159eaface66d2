"""The study-file registry: every ``kind`` a file in ``studies/`` may be, its loader and runner.

A study file is TOML with ``schema_version = 1`` and a ``kind``; each kind's own module reads
its fields and runs it: ``torque`` (:mod:`headdesign.dynamics.torque_study`), ``fig12``
(:mod:`headdesign.checks.fig12`), ``pid`` (:mod:`headdesign.servo.pid_study`), ``identify``
(:mod:`headdesign.servo.identify_study`), ``envelope`` (:mod:`headdesign.checks.envelope_file`),
``sweep`` (:mod:`headdesign.checks.sweep_file`), ``gaze`` (:mod:`headdesign.gaze.study`) and
``calibration_images`` (a manifest of real images, :mod:`headdesign.gaze.images`) and
``optimal_gaze`` (:mod:`headdesign.optimal_gaze.study`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from .._toml import read_study_head
from ..dynamics import TorqueStudy, load_torque_study, run_torque_study
from ..errors import StudyError
from ..optimal_gaze import OptimalGazeStudy, load_optimal_gaze_study, run_optimal_gaze_study
from ..gaze import GazeStudy, ImageManifest, calibrate_from_images, load_gaze_study, load_image_manifest, run_gaze_study
from ..servo import IdentifyStudy, PidStudy, load_identify_study, load_pid_study, run_identify_study, run_pid_study
from .envelope import run_envelope
from .envelope_file import EnvelopeStudy, load_envelope
from .fig12 import Fig12Study, load_fig12_study, run_fig12
from .sweep import run_sweep
from .sweep_table import table_format
from .sweep_file import SweepStudy, load_sweep


@dataclass(frozen=True)
class StudyKind:
    """How one kind of study file is loaded (``load(path, parsed document)``) and run
    (``run(study, progress)``, ``progress`` a callable taking a line of text, or None)."""

    study: type
    load: Callable
    run: Callable


KINDS = {
    "fig12": StudyKind(Fig12Study, load_fig12_study, lambda s, progress: run_fig12(s)),
    "torque": StudyKind(TorqueStudy, load_torque_study, lambda s, progress: run_torque_study(s)),
    "pid": StudyKind(PidStudy, load_pid_study, run_pid_study),
    "identify": StudyKind(IdentifyStudy, load_identify_study, lambda s, progress: run_identify_study(s)),
    # Envelope files may extend another file: their loaders read the files themselves.
    "envelope": StudyKind(EnvelopeStudy, lambda path, doc: load_envelope(path), lambda s, progress: run_envelope(s)),
    "sweep": StudyKind(SweepStudy, lambda path, doc: load_sweep(path), lambda s, progress: run_sweep(s, fmt=table_format(s.table))),
    "gaze": StudyKind(GazeStudy, load_gaze_study, run_gaze_study),
    "calibration_images": StudyKind(ImageManifest, load_image_manifest, calibrate_from_images),
    "optimal_gaze": StudyKind(OptimalGazeStudy, load_optimal_gaze_study, run_optimal_gaze_study),
}
"""Every study kind, in the order the CLI lists them."""

STUDY_KINDS = tuple(KINDS)


def load_study(path: str | Path):
    """Load and validate a study file of any kind; returns that kind's study dataclass."""
    path = Path(path)
    kind, doc = read_study_head(path, STUDY_KINDS, StudyError)
    return KINDS[kind].load(path, doc)


def run_study(study, progress=None):
    """Run any loaded study; returns its Result."""
    for kind in KINDS.values():
        if isinstance(study, kind.study):
            return kind.run(study, progress)
    raise TypeError(f"not a study: {type(study).__name__}")
