"""The checks' commands: ``headdesign envelope`` and ``headdesign sweep``."""

from __future__ import annotations

import sys
from pathlib import Path

from ..errors import InputError
from ._common import EXIT_FAILED, EXIT_OK, say


def cmd_envelope(args) -> int:
    from .._io import write_json, write_text
    from ..checks import load_envelope, run_envelope

    study = load_envelope(args.envelope)
    if args.samples is not None and args.samples < 0:
        raise InputError(None, "--samples", f"must be >= 0, got {args.samples}")
    res = run_envelope(study, workers=args.workers, scheduler=args.scheduler, progress=not args.quiet, samples=args.samples)
    if not args.quiet:
        print(res.table())
    if args.json:
        write_json(args.json, res.to_dict())
        say(f"wrote {args.json}", args.quiet)
    if args.junit:
        write_text(args.junit, res.junit())
        say(f"wrote {args.junit}", args.quiet)
    for r in res.failures():
        print(f"{study.path}: design {r.design}: requirement {r.id} not met: worst {r.worst * r.scale:.4g} {r.unit} > limit "
              f"{r.limit * r.scale:.4g} {r.unit} ({r.pass_fraction:.1%} of {r.samples} samples pass)", file=sys.stderr)
    return EXIT_OK if res.passed else EXIT_FAILED


def cmd_sweep(args) -> int:
    import matplotlib.pyplot as plt

    from .._io import save_figure, write_json, write_text
    from ..checks import load_sweep, run_sweep

    study = load_sweep(args.sweep)
    if args.output and not args.output.endswith(".csv"):
        raise InputError(None, "--output", f"the table is written as CSV; give a .csv path, got {args.output!r}")
    res = run_sweep(study, workers=args.workers, scheduler=args.scheduler, progress=not args.quiet)
    table = Path(args.output) if args.output else Path(args.report) / "data" / study.table
    figure = Path(args.figure) if args.figure else Path(args.report) / "figures" / study.figure
    text = res.to_csv()
    fig = res.plot()
    write_text(table, text)
    save_figure(fig, figure)
    plt.close(fig)
    sm = res.summary()
    if not args.quiet:
        print(f"{res.title}: {sm['points']} design points in {sm['kinematic_variants']} kinematic variants, "
              f"{sm['skipped_points']} not physical (skipped, reason in the table's status column)")
        for s, f in sm["feasible_fraction"].items():
            print(f"  feasible under {s}: {f:.1%}")
        print(f"wrote {table}\nwrote {figure}")
    if args.json:
        write_json(args.json, {"schema_version": 1, "title": res.title, "file": res.path, **sm})
        say(f"wrote {args.json}", args.quiet)
    return EXIT_OK
