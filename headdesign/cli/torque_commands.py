"""``headdesign torque``: a torque study file (``fig12`` included) or any URDF with a profile
given by flags."""

from __future__ import annotations

import math
import sys
from pathlib import Path

from ..errors import StudyError
from ._common import EXIT_FAILED, EXIT_OK, say


def _adhoc_study(args):
    """A TorqueStudy from command-line flags (no study file)."""
    from ..dynamics import ProfileSpec, TorqueStudy, UrdfSource

    given = [x for x in (args.urdf, args.design, args.example_robot_data) if x]
    if len(given) != 1:
        raise StudyError(None, "--urdf/--design/--example-robot-data", "give a study file, or exactly one model source")
    joints = args.joints or None
    lock = {name: math.radians(deg) for name, deg in (args.lock or {}).items()}
    src = UrdfSource(design=Path(args.design) if args.design else None, urdf=Path(args.urdf) if args.urdf else None,
                     example_robot_data=args.example_robot_data, joints=joints, lock_rad=lock)
    head, _ = src.load()
    drive = args.drive or head.joint_names[0]
    if drive not in head.joint_names:
        raise StudyError(None, "--drive", f"{drive!r} is not a studied joint ({', '.join(head.joint_names)})")
    rad = math.radians
    kind = args.profile
    params = dict(start_rad=rad(args.start_deg), end_rad=rad(args.end_deg), speed_rad_s=rad(args.speed_deg_s))
    if kind == "ramp_cruise":
        params.update(accel_time_s=args.accel_time_s, overrun_s=0.0)
    elif kind in ("trapezoid", "s_curve"):
        params.update(accel_rad_s2=rad(args.accel_deg_s2))
        if kind == "s_curve":
            params.update(jerk_rad_s3=rad(args.jerk_deg_s3))
    elif kind == "csv":
        if not args.csv:
            raise StudyError(None, "--csv", "the csv profile needs --csv FILE")
        params = dict(path=Path(args.csv))
    profile = ProfileSpec(kind, drive, params, {})
    readout = args.readout_deg or ()
    name = Path(args.urdf or args.design or args.example_robot_data).stem
    return TorqueStudy(Path(f"{name}.toml"), f"{name}: {drive}, {kind}", src, profile, drive, readout, f"{name}_torque.png")


def cmd_torque(args) -> int:
    import matplotlib.pyplot as plt

    from .._io import save_figure, write_json
    from ..checks import Fig12Study, load_study, run_study

    study = load_study(args.study) if args.study else _adhoc_study(args)
    result = run_study(study)
    figure = Path(args.figure) if args.figure else Path(args.figure_dir) / study.figure
    payload = result.to_dict()  # everything is computed before anything is written
    if isinstance(study, Fig12Study):
        fig = result.plot()
        _print_fig12(result, args.quiet)
        ok = result.within_tolerance
    else:
        fig = result.plot_all()
        _print_torque(result, args.quiet)
        ok = True
    if args.json:
        write_json(args.json, payload)
        say(f"wrote {args.json}", args.quiet)
    save_figure(fig, figure)
    plt.close(fig)
    say(f"wrote {figure}", args.quiet)
    if not ok:
        print(f"{study.path}: fit: the model misses the paper's numbers by more than {result.tolerance:.0%} "
              f"(largest {result.fit['max_abs_relative_error']:.2%})", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


def _print_fig12(res, quiet):
    if quiet:
        return
    d = res.to_dict()
    print(res.title)
    print("fitted parameters:")
    for p in d["fit"]["parameters"]:
        print(f"  {p['label']:<45} {p['value']:.6g}   ({p['path']}, {p['design']})")
    print(f"{'design':<10} {'angle':>6} {'paper N·mm':>11} {'model N·mm':>11} {'error':>10}")
    for name, v in d["designs"].items():
        for a, tau in v[res.joint]["torque_at_deg"].items():
            pap = v["paper_torque_at_deg_Nm"].get(a)
            err = f"{tau / pap - 1:+.2e}" if pap else "-"
            print(f"{name:<10} {a:>6} {pap * 1e3 if pap else float('nan'):>11.1f} {tau * 1e3:>11.2f} {err:>10}")
    for a, r in d["reduction"].items():
        print(f"reduction at {a} deg: model {r:.1%}, paper's numbers {d['paper_reduction'][a]:.1%}")


def _print_torque(res, quiet):
    if quiet:
        return
    print(f"{res.title} [{res.source}]")
    for j in res.joint_names:
        ro = res.readouts.get(j, {})
        extra = "  " + ", ".join(f"{v:.4g} N·m at {a} deg" for a, v in ro.items()) if ro else ""
        print(f"  {j:<16} peak {res.peak_Nm[j]:.4g} N·m  RMS {res.rms_Nm[j]:.4g} N·m  work {res.energy_J[j]:.4g} J{extra}")
