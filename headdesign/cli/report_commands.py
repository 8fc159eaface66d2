"""``headdesign report`` and ``headdesign run`` (the main job)."""

from __future__ import annotations

import sys
from pathlib import Path

from ..errors import InputError
from ._common import EXIT_FAILED, EXIT_OK, say
from .design_commands import stage_urdfs


def studies_folder(given: str | None) -> Path:
    """The studies folder: the one given, or the ``studies/`` of the current folder or the
    nearest folder above it that has one (as git finds its repository)."""
    if given is not None:
        p = Path(given)
        if not p.is_dir():
            raise InputError(None, "--studies", f"{given}: not a folder")
        return p
    here = Path.cwd()
    for d in (here, *here.parents):
        if (d / "studies").is_dir():
            return d / "studies"
    raise InputError(None, "--studies", f"no studies/ folder in {here} or any folder above it; give --studies FOLDER")


def _beside(studies: Path, given: str | None, name: str) -> Path:
    """An output folder: the one given, or ``name`` beside the studies folder."""
    return Path(given) if given is not None else studies.resolve().parent / name


def cmd_report(args, with_urdfs: bool = False) -> int:
    """Run every study, then write the report (and, for ``run``, the designs' URDFs), all
    staged and moved into place together."""
    from .._io import Outputs
    from ..checks import Fig12Study
    from ..design import find_design_files, load_designs
    from ..report import load_studies, run_loaded_studies, stage_report
    from ..servo import IdentifyStudy

    studies = studies_folder(args.studies)
    report = _beside(studies, args.report, "report")
    design_files = find_design_files(studies / "designs")
    designs = load_designs(design_files)  # every input validated before anything runs
    loaded = load_studies(studies)
    outputs = Outputs()
    if with_urdfs:
        stage_urdfs(designs, _beside(studies, args.urdf_dir, "urdf"), outputs)
    results = run_loaded_studies(loaded, progress=None if args.quiet else print)
    readme = stage_report(results, design_files, report, outputs)
    outputs.commit()
    say(f"wrote {readme} and {len(outputs) - 1} more file(s)", args.quiet)
    failed = [f"{s.path}: fit: does not reproduce the paper within tolerance" for s, r in results if isinstance(s, Fig12Study) and not r.within_tolerance]
    failed += [f"{s.path}: identification does not recover the hidden model within tolerance" for s, r in results
               if isinstance(s, IdentifyStudy) and not r.recovered]
    for f in failed:
        print(f, file=sys.stderr)
    # PID studies may legitimately report a servo that cannot meet the spec (the low-CoG tilt):
    # the report says so; `headdesign tune` exits 1 for it.
    return EXIT_FAILED if failed else EXIT_OK


def cmd_run(args) -> int:
    return cmd_report(args, with_urdfs=True)
