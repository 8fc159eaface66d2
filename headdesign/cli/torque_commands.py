"""``headdesign torque``: a torque study file (``fig12`` included) or any URDF with a profile
given by flags."""

from __future__ import annotations

import sys
from pathlib import Path

from .._io import check_writable
from ..errors import InputError
from ._common import COMMAND_LINE, EXIT_FAILED, EXIT_OK, as_flags, figure_path, say, study_of_kind


FLAGS = {
    "model": "--urdf/--design/--example-robot-data", "model.design": "--design", "model.urdf": "--urdf",
    "model.example_robot_data": "--example-robot-data", "model.joints": "--joints", "model.lock_deg": "--lock",
    "profile.hold_deg": "--lock", "profile.joint": "--drive", "profile.kind": "--profile", "profile.start_deg": "--start-deg",
    "profile.end_deg": "--end-deg", "profile.speed_deg_s": "--speed-deg-s", "profile.accel_time_s": "--accel-time-s",
    "profile.accel_deg_s2": "--accel-deg-s2", "profile.jerk_deg_s3": "--jerk-deg-s3", "profile.path": "--csv",
    "profile": "--start-deg/--end-deg", "readout.joint": "--drive", "readout.angles_deg": "--readout-deg", "urdf": "--urdf",
}
"""Each field of a torque study and the flag that sets it on the command line."""


def _adhoc_doc(args) -> dict:
    """The torque study the flags describe, as the document a study file would hold: the same
    validator reads both (relative paths are relative to the current folder)."""
    model = {k: v for k, v in (("design", args.design), ("urdf", args.urdf), ("example_robot_data", args.example_robot_data)) if v}
    profile = {"kind": args.profile}
    if args.joints:  # (with a design the validator refuses them: its model always has its three joints)
        model["joints"] = list(args.joints)
    if args.lock and args.design:  # a design's other joints are held by the profile
        profile["hold_deg"] = dict(args.lock)
    elif args.lock:  # a URDF's are locked out of the model
        model["lock_deg"] = dict(args.lock)
    drive = args.drive or (args.joints[0] if args.joints else "tilt" if args.design else None)
    if drive is not None:
        profile["joint"] = drive
    if args.profile == "csv":
        if not args.csv:
            raise InputError(None, "--csv", "the csv profile needs --csv FILE")
        profile["path"] = args.csv
    else:
        profile.update(start_deg=args.start_deg, end_deg=args.end_deg, speed_deg_s=args.speed_deg_s)
        if args.profile == "ramp_cruise":
            profile["accel_time_s"] = args.accel_time_s
        else:
            profile["accel_deg_s2"] = args.accel_deg_s2
            if args.profile == "s_curve":
                profile["jerk_deg_s3"] = args.jerk_deg_s3
    name = Path(args.urdf or args.design or args.example_robot_data or "model").stem
    doc = {"schema_version": 1, "kind": "torque", "title": f"{name}: {drive or 'first joint'}, {args.profile}",
           "figure": f"{name}_torque.png", "model": model, "profile": profile}
    if args.readout_deg:
        doc["readout"] = {"angles_deg": list(args.readout_deg), **({"joint": drive} if drive else {})}
    return doc


def _adhoc_study(args):
    """A TorqueStudy from command-line flags, through the study file's validator."""
    from ..dynamics import load_torque_study

    if not (args.urdf or args.design or args.example_robot_data):
        raise InputError(None, "--urdf/--design/--example-robot-data", "give a study file, or exactly one model source")
    doc = _adhoc_doc(args)
    here = Path.cwd() / COMMAND_LINE
    study = load_torque_study(here, doc)
    if study.profile.joint is None and study.profile.kind in ("ramp_cruise", "trapezoid", "s_curve"):
        raise InputError(None, "--drive", "name the joint the profile drives")
    return study


def _first_joint(args) -> str:
    from ..dynamics import UrdfSource

    src = UrdfSource(urdf=Path(args.urdf) if args.urdf else None, example_robot_data=args.example_robot_data)
    return src.load()[0].joint_names[0]


def cmd_torque(args) -> int:
    import matplotlib.pyplot as plt

    from .._io import Outputs
    from ..checks import Fig12Study, run_study

    if args.study:
        if args.urdf or args.design or args.example_robot_data or args.joints or args.lock:
            flag = next(f for f, v in (("--urdf", args.urdf), ("--design", args.design), ("--example-robot-data", args.example_robot_data),
                                       ("--joints", args.joints), ("--lock", args.lock)) if v)
            raise InputError(None, flag, f"the study file {args.study} names its own model; give the file or the flags, not both")
        study = study_of_kind(args.study, ("torque", "fig12"), "torque")
    else:
        try:
            if not args.drive and not args.joints and not args.design and (args.urdf or args.example_robot_data):
                args.drive = _first_joint(args)
            study = _adhoc_study(args)
        except InputError as e:
            raise as_flags(e, FLAGS) from None
    figure = figure_path(args.figure, args.json, study.figure, args.figure_dir)
    outputs = Outputs()
    check_writable(args.json, figure)  # before the computation, not after it
    try:
        result = run_study(study)
    except InputError as e:
        raise as_flags(e, FLAGS) from None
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
        outputs.add_json(args.json, payload)
    if figure:
        outputs.add_figure(figure, fig)
    plt.close(fig)
    for p in outputs.commit():
        say(f"wrote {p}", args.quiet)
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
