"""The optimal-gaze stage's command: ``optimal-gaze`` (a ``kind = "optimal_gaze"`` study)."""

from __future__ import annotations

import sys
from pathlib import Path

from ._common import EXIT_FAILED, EXIT_OK, figure_path, study_of_kind, write_result

AGREEMENT = 1e-6
"""The BVP and the independent transcription must agree this closely on T(0) and the cost."""


def cmd_optimal_gaze(args) -> int:
    from .._io import check_writable
    from ..optimal_gaze.study import plot_error_map, plot_shifts, plot_torsion, run_optimal_gaze_study

    study = study_of_kind(args.study, ("optimal_gaze",), "optimal-gaze")
    stem = Path(study.figure).stem
    names = (f"{stem}_shifts.png", f"{stem}_error_map.png", f"{stem}_torsion.png")
    figures = [None if args.no_figures else figure_path(None, args.json, n, args.figure_dir) for n in names]
    check_writable(args.json, *figures)
    res = run_optimal_gaze_study(study, progress=None if args.quiet else print, workers=args.workers)
    d = res.to_dict()
    bad = []
    if not args.quiet:
        for name, s in d["shifts"].items():
            lut = "outside the table" if s["lut_gaze_error_deg"] is None else f"lookup gaze error {s['lut_gaze_error_deg']:.3f} deg"
            print(f"  {name}: cost {s['cost']:.6f}, T(0) = [{', '.join(f'{x:.4f}' for x in s['T0'])}], linearity error "
                  f"{s['linearity_error']:.3f} ({s['linear_gaze_error_deg']:.3f} deg), {lut}; independent method: "
                  f"ΔT(0) {s['independent']['T0_difference']:.1e}, Δcost {s['independent']['cost_difference']:.1e}")
        lut = d["lut"]
        print(f"  table: {lut['cells']} cubes, max gaze error {lut['max_gaze_error_deg']:.3f} deg; "
              + ", ".join(f"tile {c['edge']:g}: {c['max_gaze_error_deg']:.3f} deg" for c in lut["convergence"])
              + f"; one lookup {lut['lookup_s'] * 1e6:.0f} µs vs one BVP {lut['bvp_s']:.2f} s ({lut['speedup']:.0f}x)")
    for name, s in d["shifts"].items():
        ind = s["independent"]
        if ind["T0_difference"] > AGREEMENT or ind["cost_difference"] > AGREEMENT:
            bad.append(name)
    from .gaze_commands import validate_output

    validate_output(d, args.json, "optimal_gaze")
    write_result(args.json, d, zip(figures, (plot_shifts, plot_error_map, plot_torsion)), res, args.quiet)
    if bad:
        print(f"{study.path}: optimal gaze: the BVP and the independent transcription disagree by more than {AGREEMENT:g} "
              f"for {', '.join(bad)}", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK
