"""``headdesign report`` and ``headdesign run`` (the main job)."""

from __future__ import annotations

import sys
from pathlib import Path

from ._common import EXIT_FAILED, EXIT_OK, say
from .design_commands import write_urdfs


def cmd_report(args, designs=None) -> int:
    """Run every study, then (if ``designs`` are given) write their URDFs, then the report."""
    from ..checks import Fig12Study
    from ..design import find_design_files
    from ..report import run_studies, write_report
    from ..servo import IdentifyStudy

    design_files = find_design_files(Path(args.studies) / "designs")
    results = run_studies(args.studies, progress=None if args.quiet else print)
    if designs is not None:
        write_urdfs(designs, args.urdf_dir, args.quiet)
    say(f"wrote {write_report(results, design_files, args.report)}", args.quiet)
    failed = [f"{s.path}: fit: does not reproduce the paper within tolerance" for s, r in results if isinstance(s, Fig12Study) and not r.within_tolerance]
    failed += [f"{s.path}: identification does not recover the hidden model within tolerance" for s, r in results
               if isinstance(s, IdentifyStudy) and not r.recovered]
    for f in failed:
        print(f, file=sys.stderr)
    # PID studies may legitimately report a servo that cannot meet the spec (the low-CoG tilt):
    # the report says so; `headdesign tune` exits 1 for it.
    return EXIT_FAILED if failed else EXIT_OK


def cmd_run(args) -> int:
    from ..design import find_design_files, load_design

    designs = [load_design(p) for p in find_design_files(Path(args.studies) / "designs")]
    return cmd_report(args, designs)
