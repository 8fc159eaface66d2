"""The checks' commands: ``headdesign envelope`` and ``headdesign sweep``."""

from __future__ import annotations

import sys
from pathlib import Path

from ..errors import InputError
from ._common import EXIT_FAILED, EXIT_OK, say, study_of_kind


def cmd_envelope(args) -> int:
    from .._io import Outputs, check_writable

    study = study_of_kind(args.envelope, ("envelope",), "envelope")
    check_writable(args.json, args.junit)
    from ..checks import run_envelope
    from ..checks.requirements import NEEDS_COLLISION

    if args.glb:
        if not any(r.name in NEEDS_COLLISION for r in study.requirements):
            raise InputError(None, "--glb", f"{study.path} has no clearance requirement ({', '.join(sorted(NEEDS_COLLISION))}): "
                                            "there is no worst placement to export")
        check_writable(*(Path(args.glb) / f"{d}_worst_clearance.glb" for d in study.designs))
    res = run_envelope(study, workers=args.workers, scheduler=args.scheduler, progress=not args.quiet, samples=args.samples,
                       models=bool(args.glb))
    if not args.quiet:
        print(res.table())
    outputs = Outputs()
    if args.json:
        outputs.add_json(args.json, res.to_dict())
    if args.junit:
        outputs.add_text(args.junit, res.junit())
    captions = {}
    for d, (scene, caption, _) in res.worst_models.items():
        path = Path(args.glb) / f"{d}_worst_clearance.glb"
        outputs.add_bytes(path, scene.export(file_type="glb"))
        captions[str(path)] = caption
    for p in outputs.commit():
        say(f"wrote {p}" + (f" ({captions[str(p)]})" if str(p) in captions else ""), args.quiet)
    for r in res.failures():
        print(f"{study.path}: design {r.design}: requirement {r.id} not met: worst {r.worst * r.scale:.4g} {r.unit} {'<' if r.at_least else '>'} limit "
              f"{r.limit * r.scale:.4g} {r.unit} ({r.pass_fraction:.1%} of {r.samples} samples pass)", file=sys.stderr)
    return EXIT_OK if res.passed else EXIT_FAILED


def cmd_sweep(args) -> int:
    import matplotlib.pyplot as plt

    from .._io import Outputs, check_writable
    from ..checks import run_sweep
    from ..checks.sweep_table import FORMATS, table_format

    study = study_of_kind(args.sweep, ("sweep",), "sweep")
    if args.output and Path(args.output).suffix not in FORMATS:
        raise InputError(None, "--output", f"the table is Parquet (.parquet) or CSV (.csv); got {args.output!r}")
    if not args.output and not args.report:
        raise InputError(None, "-o/--report", "give the table's path (-o OUT.parquet or OUT.csv) or a report folder (--report)")
    table = Path(args.output) if args.output else Path(args.report) / "data" / study.table
    figure = Path(args.figure) if args.figure else (table.parent / study.figure if args.output else Path(args.report) / "figures" / study.figure)
    check_writable(table, figure, args.json)
    outputs = Outputs()
    try:
        # The table streams into a hidden file beside its target as the sweep runs; it takes
        # the target's name with the other outputs, or is removed.
        res = run_sweep(study, workers=args.workers, scheduler=args.scheduler, progress=not args.quiet,
                        out=outputs.stream(table), fmt=table_format(table))
        fig = res.plot()
        outputs.add_figure(figure, fig)
        plt.close(fig)
        sm = res.summary()
        if args.json:
            outputs.add_json(args.json, {"schema_version": 1, "title": res.title, "file": res.path, **sm})
        written = outputs.commit()
    except BaseException:
        outputs.discard()
        raise
    if not args.quiet:
        print(f"{res.title}: {sm['points']:,} design points in {sm['kinematic_variants']} kinematic variants, "
              f"{sm['skipped_points']:,} not physical (skipped, reason in the table's status column)")
        for s, f in sm["feasible_fraction"].items():
            print(f"  feasible under {s}: {f:.1%}")
    for p in written:
        say(f"wrote {p}", args.quiet)
    return EXIT_OK
