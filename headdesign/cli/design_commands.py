"""``headdesign urdf``: the design stage's command."""

from __future__ import annotations

from ._common import EXIT_FAILED, EXIT_OK, say


def cmd_urdf(args) -> int:
    from .._io import Outputs
    from ..design import check_urdf_dir, load_designs

    designs = load_designs(args.designs)  # all validated before anything is written
    if args.check:
        problems = check_urdf_dir(designs, args.output)
        for p in problems:
            print(p)
        if problems:
            return EXIT_FAILED
        say(f"{len(designs)} URDF(s) in {args.output} are up to date", args.quiet)
        return EXIT_OK
    outputs = Outputs()
    stage_urdfs(designs, args.output, outputs)
    for p in outputs.commit():
        say(f"wrote {p}", args.quiet)
    return EXIT_OK


def stage_urdfs(designs, out_dir, outputs) -> None:
    """Generate and check every URDF, staged in ``outputs`` (written when it is committed)."""
    from ..design.urdf import stage_urdf

    for d in designs:
        stage_urdf(d, out_dir, outputs)
