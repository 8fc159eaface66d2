"""``headdesign urdf``: the design stage's command."""

from __future__ import annotations

from ._common import EXIT_FAILED, EXIT_OK, say


def cmd_urdf(args) -> int:
    from ..design import check_urdf_dir, load_design

    designs = [load_design(p) for p in args.designs]  # all validated before anything is written
    if args.check:
        problems = check_urdf_dir(designs, args.output)
        for p in problems:
            print(p)
        if problems:
            return EXIT_FAILED
        say(f"{len(designs)} URDF(s) in {args.output} are up to date", args.quiet)
        return EXIT_OK
    write_urdfs(designs, args.output, args.quiet)
    return EXIT_OK


def write_urdfs(designs, out_dir, quiet):
    """Generate and check every URDF first, then write them all."""
    from .._io import write_text
    from ..design import build_urdf, check_urdf_round_trip, urdf_path

    xmls = []
    for d in designs:
        xml = build_urdf(d)
        check_urdf_round_trip(d, xml)
        xmls.append((d, xml))
    for d, xml in xmls:
        say(f"wrote {write_text(urdf_path(d, out_dir), xml)}", quiet)
