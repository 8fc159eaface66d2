"""Stage 5, the checks: the paper's Fig. 12 reproduced and its claims checked, design-envelope
requirements over Monte Carlo tolerances, design-space sweeps, and the study-file registry.

Takes in study files (``studies/*.toml``: fig12, envelope, sweep; the registry also dispatches
the torque, pid and identify kinds of the lower stages) and everything below: designs, their
Pinocchio models and regressors, servo models and tuned gains. Gives out results that own
their exports (``.to_dict()``, tables, JUnit, CSV, ``.plot()``): :class:`Fig12Result`,
:class:`EnvelopeResult`, :class:`SweepResult`. Imports the design, dynamics and servo stages.

Modules: :mod:`~.metrics` (batched motion metrics of many designs), :mod:`~.motions`,
:mod:`~.requirements`, :mod:`~.tolerances`, :mod:`~.envelope_file`, :mod:`~.envelope`,
:mod:`~.envelope_result`, :mod:`~.sweep_file`, :mod:`~.sweep`, :mod:`~.fig12`,
:mod:`~.fig12_findings` (its sentences in ``_fig12_verdicts``), :mod:`~.registry`.
"""

from .envelope import run_envelope
from .envelope_file import DesignEntry, EnvelopeStudy, load_envelope
from .envelope_result import EnvelopeResult, RequirementResult
from .fig12 import Fig12Result, Fig12Study, compute_eq3_check, load_fig12_study, run_fig12
from .fig12_findings import UNIT_NOTE, compute_findings
from .metrics import (
    DutyCycle,
    Evaluator,
    Metrics,
    MotionMetrics,
    SampleSet,
    ServoSetMetrics,
    ServoTerms,
    build_evaluator,
    build_sample_set,
    concat_metrics,
    finish_metrics,
)
from .motions import Motion, build_motions, read_motions
from .registry import KINDS, STUDY_KINDS, StudyKind, load_study, run_study
from .requirements import NOT_EVALUATED, REQUIREMENTS, Requirement, RequirementKind, passes, read_requirements, requirement_values
from .sweep import SweepResult, inertial_validity, run_sweep
from .sweep_file import Axis, SweepStudy, classify_axis, load_sweep
from .tolerances import ToleranceSamples, Tolerances, read_tolerances, sample_tolerances, split_samples

__all__ = [
    "KINDS", "NOT_EVALUATED", "REQUIREMENTS", "STUDY_KINDS", "UNIT_NOTE",
    "Axis", "DesignEntry", "DutyCycle", "EnvelopeResult", "EnvelopeStudy", "Evaluator", "Fig12Result", "Fig12Study",
    "Metrics", "Motion", "MotionMetrics", "Requirement", "RequirementKind", "RequirementResult", "SampleSet", "ServoSetMetrics",
    "ServoTerms", "StudyKind", "SweepResult", "SweepStudy", "ToleranceSamples", "Tolerances",
    "build_evaluator", "build_motions", "build_sample_set", "classify_axis", "compute_eq3_check", "compute_findings",
    "concat_metrics", "finish_metrics", "inertial_validity", "load_envelope", "load_fig12_study", "load_study", "load_sweep",
    "passes", "read_motions", "read_requirements", "read_tolerances", "requirement_values", "run_envelope", "run_fig12",
    "run_study", "run_sweep", "sample_tolerances", "split_samples",
]
