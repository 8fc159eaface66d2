"""The design-study report: ``report/README.md`` with its figures under ``report/figures/``.

Every number in the report is computed in the same run from the studies, or its source is
named. All studies are computed before anything is written, and each file is written
atomically, so a failing study leaves the previous report in place.

Each stage writes its own section (``headdesign/<stage>/report_section.py``); this package
only puts them together (:mod:`.document`), runs the studies in parallel processes
(:mod:`.pipeline`) and compares a regenerated report with a committed one (:mod:`.compare`).

Takes in: the loaded study files of every stage and the design files.
Gives out: :func:`run_loaded_studies` (each study's result and time), :func:`stage_report` (the
report's Markdown, figures and data staged), :func:`compare_reports` (what differs from a
committed report), :func:`study_outcome` (a study's one-line result).
"""

from .compare import compare_reports
from .document import stage_report, study_outcome, write_report
from .pipeline import StudyRun, load_studies, run_loaded_studies, run_studies

__all__ = ["StudyRun", "compare_reports", "load_studies", "run_loaded_studies", "run_studies", "stage_report", "study_outcome",
           "write_report"]
