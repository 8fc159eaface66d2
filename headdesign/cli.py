"""The ``headdesign`` command.

Exit codes: 0 ok, 1 a requirement or spec not met, 2 bad input (one line: file: field: reason).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import threading
import time
from pathlib import Path

from . import __version__
from .errors import InputError

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2


def _say(msg: str, quiet: bool = False) -> None:
    if not quiet:
        print(msg, flush=True)


def _one_line(e: Exception) -> str:
    return " ".join(str(e).split())


def find_design_files(directory: str | Path) -> list[Path]:
    """Design files in a folder: TOML files with an ``[assembly]`` table (not catalogues)."""
    import tomllib

    out = []
    for p in sorted(Path(directory).glob("*.toml")):
        try:
            with open(p, "rb") as f:
                if "assembly" in tomllib.load(f):
                    out.append(p)
        except (OSError, tomllib.TOMLDecodeError):
            out.append(p)  # let load_design report it properly
    return out


# --------------------------------------------------------------------------------------------
def cmd_urdf(args) -> int:
    from .design import load_design
    from .urdf import check_urdf_dir

    designs = [load_design(p) for p in args.designs]  # all validated before anything is written
    if args.check:
        problems = check_urdf_dir(designs, args.output)
        for p in problems:
            print(p)
        if problems:
            return EXIT_FAILED
        _say(f"{len(designs)} URDF(s) in {args.output} are up to date", args.quiet)
        return EXIT_OK
    _write_urdfs(designs, args.output, args.quiet)
    return EXIT_OK


def _write_urdfs(designs, out_dir, quiet):
    """Generate and check every URDF first, then write them all."""
    from ._io import write_text
    from .urdf import build_urdf, check_urdf_round_trip, urdf_path

    xmls = []
    for d in designs:
        xml = build_urdf(d)
        check_urdf_round_trip(d, xml)
        xmls.append((d, xml))
    for d, xml in xmls:
        _say(f"wrote {write_text(urdf_path(d, out_dir), xml)}", quiet)


def _adhoc_study(args):
    """A TorqueStudy from command-line flags (no study file)."""
    from .errors import StudyError
    from .study import ProfileSpec, TorqueStudy, UrdfSource

    given = [x for x in (args.urdf, args.design, args.example_robot_data) if x]
    if len(given) != 1:
        raise StudyError(None, "--urdf/--design/--example-robot-data", "give a study file, or exactly one model source")
    joints = tuple(j.strip() for j in args.joints.split(",")) if args.joints else None
    lock = {}
    for item in (args.lock.split(",") if args.lock else []):
        name, _, val = item.partition("=")
        try:
            lock[name.strip()] = math.radians(float(val))
        except ValueError:
            raise StudyError(None, "--lock", f"expected JOINT=DEG, got {item!r}") from None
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
    try:
        readout = tuple(float(a) for a in args.readout_deg.split(",")) if args.readout_deg else ()
    except ValueError:
        raise StudyError("command line", "--readout-deg", f"expected comma-separated angles in degrees, got {args.readout_deg!r}") from None
    name = Path(args.urdf or args.design or args.example_robot_data).stem
    return TorqueStudy(Path(f"{name}.toml"), f"{name}: {drive}, {kind}", src, profile, drive, readout, f"{name}_torque.png")


def cmd_torque(args) -> int:
    import matplotlib.pyplot as plt

    from ._io import save_figure, write_json
    from .study import Fig12Study, load_study, run_study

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
        _say(f"wrote {args.json}", args.quiet)
    save_figure(fig, figure)
    plt.close(fig)
    _say(f"wrote {figure}", args.quiet)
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


def cmd_report(args, designs=None) -> int:
    """Run every study, then (if ``designs`` are given) write their URDFs, then the report."""
    from .report import run_studies, write_report
    from .study import Fig12Study

    design_files = find_design_files(Path(args.studies) / "designs")
    results = run_studies(args.studies, progress=None if args.quiet else print)
    if designs is not None:
        _write_urdfs(designs, args.urdf_dir, args.quiet)
    _say(f"wrote {write_report(results, design_files, args.report)}", args.quiet)
    from .servo.identify import IdentifyStudy

    failed = [f"{s.path}: fit: does not reproduce the paper within tolerance" for s, r in results if isinstance(s, Fig12Study) and not r.within_tolerance]
    failed += [f"{s.path}: identification does not recover the hidden model within tolerance" for s, r in results
               if isinstance(s, IdentifyStudy) and not r.recovered]
    for f in failed:
        print(f, file=sys.stderr)
    # PID studies may legitimately report a servo that cannot meet the spec (the low-CoG tilt):
    # the report says so; `headdesign tune` exits 1 for it.
    return EXIT_FAILED if failed else EXIT_OK


def cmd_run(args) -> int:
    from .design import load_design

    designs = [load_design(p) for p in find_design_files(Path(args.studies) / "designs")]
    return cmd_report(args, designs)


def cmd_tune(args) -> int:
    import matplotlib.pyplot as plt

    from ._io import save_figure, write_json
    from .servo.pid_study import PidStudy
    from .study import load_study, run_study

    study = load_study(args.study)
    if not isinstance(study, PidStudy):
        from .errors import StudyError

        raise StudyError(args.study, "kind", 'headdesign tune takes a kind = "pid" study')
    res = run_study(study, progress=None if args.quiet else print)
    payload = res.to_dict()
    figs = {f"{Path(study.figure).stem}_steps.png": res.plot_steps(), f"{Path(study.figure).stem}_bode.png": res.plot_bode()}
    if not args.quiet:
        print(f"{res.title} ({res.design}, {res.principle}); gains {Gains_units()}")
        for j, d in payload["servos"].items():
            st = d["step"]
            print(f"  {j:<10} {d['tuner']:<9} Kp {d['Kp']:9.4g} Ki {d['Ki']:9.4g} Kd {d['Kd']:9.4g}  firmware "
                  f"{d['firmware']['Kp']:.4g}/{d['firmware']['Ki']:.4g}/{d['firmware']['Kd']:.4g}  settle {st['settling_time_s']:.3g} s  "
                  f"overshoot {st['overshoot_deg']:.4f} deg  PM {d['margins']['phase_deg']:.1f} deg  GM {d['margins']['gain_db']:.1f} dB  "
                  f"{'meets spec' if d['meets_spec'] else 'MISSES spec'}")
    if args.json:
        write_json(args.json, payload)
        _say(f"wrote {args.json}", args.quiet)
    for name, fig in figs.items():
        _say(f"wrote {save_figure(fig, Path(args.figure_dir) / name)}", args.quiet)
        plt.close(fig)
    if not res.meets_spec:
        for j, d in payload["servos"].items():
            if not d["meets_spec"]:
                miss = ", ".join(f"{k} by {v:.4g}" for k, v in d["shortfall"].items() if v)
                print(f"{study.path}: servos.{j}: no gains found that meet the spec; best ({d['tuner']}) Kp={d['Kp']:.4g} "
                      f"Ki={d['Ki']:.4g} Kd={d['Kd']:.4g} misses {miss}", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


def cmd_envelope(args) -> int:
    from ._io import write_json, write_text
    from .envelope import load_envelope, run_envelope

    study = load_envelope(args.envelope)
    if args.samples is not None and args.samples < 0:
        raise InputError(None, "--samples", f"must be >= 0, got {args.samples}")
    res = run_envelope(study, workers=args.workers, scheduler=args.scheduler, progress=not args.quiet, samples=args.samples)
    if not args.quiet:
        print(res.table())
    if args.json:
        write_json(args.json, res.to_dict())
        _say(f"wrote {args.json}", args.quiet)
    if args.junit:
        write_text(args.junit, res.junit())
        _say(f"wrote {args.junit}", args.quiet)
    for r in res.failures():
        print(f"{study.path}: design {r.design}: requirement {r.id} not met: worst {r.worst * r.scale:.4g} {r.unit} > limit "
              f"{r.limit * r.scale:.4g} {r.unit} ({r.pass_fraction:.1%} of {r.samples} samples pass)", file=sys.stderr)
    return EXIT_OK if res.passed else EXIT_FAILED


def cmd_sweep(args) -> int:
    import matplotlib.pyplot as plt

    from ._io import save_figure, write_json, write_text
    from .sweep import load_sweep, run_sweep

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
        _say(f"wrote {args.json}", args.quiet)
    return EXIT_OK


def Gains_units() -> str:
    from .servo.model import Gains

    return Gains.UNITS


def cmd_servo_identify(args) -> int:
    from ._io import write_json
    from .servo.identify import fit_servo_model, load_log
    from .servo.model import load_servo_model, save_servo_model

    nominal = load_servo_model(args.nominal)
    logs = [load_log(p) for p in args.logs]
    holdout = [load_log(p) for p in (args.holdout or [])]
    res = fit_servo_model(logs, nominal, holdout)
    payload = res.to_dict()
    if not args.quiet:
        print(f"fitted {len(logs)} log(s); free: {', '.join(res.free)}; held at nominal: {', '.join(res.held)}")
        for k, v in payload["determined_by_the_logs"].items():
            print(f"  {k:<26} {v['value']:.6g}  (rel. std {v['rel_std']:.2%})" if v["rel_std"] is not None else f"  {k:<26} {v['value']:.6g}")
        print(f"  fit RMS {res.rms_counts:.3g} counts, Jacobian condition number {res.condition_number:.3g}")
        for k, v in res.validation_nrmse.items():
            print(f"  held-out {k}: NRMSE {v:.3%}")
    if args.json:
        write_json(args.json, payload)
        _say(f"wrote {args.json}", args.quiet)
    if args.output:
        _say(f"wrote {save_servo_model(res.model, args.output)}", args.quiet)
    return EXIT_OK


def cmd_servo_logs(args) -> int:
    from .design import load_design
    from .errors import StudyError
    from .model import build_head_model
    from .servo.identify import generate_logs, save_log
    from .servo.model import compute_servo_load, load_servo_model

    model = load_servo_model(args.model)
    head = build_head_model(load_design(args.design))
    if args.joint not in head.joint_names:
        raise StudyError("command line", "--joint", f"{args.joint!r} is not a joint of the design ({', '.join(head.joint_names)})")
    load = compute_servo_load(head, args.joint)
    try:
        gains = tuple(float(x) for x in args.gains.split(","))
        amps = [math.radians(float(a)) for a in args.amplitudes_deg.split(",")]
    except ValueError:
        raise StudyError("command line", "--gains/--amplitudes-deg", "expected comma-separated numbers") from None
    if len(gains) != 3 or any(not math.isfinite(g) or g < 0 for g in gains):
        raise StudyError("command line", "--gains", "expected Kp,Ki,Kd >= 0 (SI)")
    if args.seed < 0:
        raise StudyError("command line", "--seed", f"must be >= 0, got {args.seed}")
    if not args.duration_s > 10 * model.parameters.sample_period_s:
        raise StudyError("command line", "--duration-s", f"must be longer than 10 firmware samples, got {args.duration_s}")
    if args.noise_counts < 0:
        raise StudyError("command line", "--noise-counts", f"must be >= 0, got {args.noise_counts}")
    logs = generate_logs(model, load, gains, amps, duration_s=args.duration_s,
                         noise_rad=args.noise_counts * model.parameters.resolution_rad, with_current=args.current, seed=args.seed)
    for amp, lg in zip(args.amplitudes_deg.split(","), logs):
        _say(f"wrote {save_log(lg, Path(args.output) / f'{args.joint}_step_{amp.strip()}deg.csv')}", args.quiet)
    return EXIT_OK


def _parse_pairs(text: str | None, flag: str, cast=float) -> dict:
    from .errors import StudyError

    out = {}
    for item in (text.split(",") if text else []):
        k, _, v = item.partition("=")
        try:
            out[k.strip()] = cast(v)
        except ValueError:
            raise StudyError("command line", flag, f"expected NAME=VALUE pairs, got {item!r}") from None
    return out


def cmd_export(args) -> int:
    from ._io import write_json
    from .design import load_design
    from .errors import StudyError
    from .servo.firmware import ExportError, build_firmware_config

    try:
        tuning = json.loads(Path(args.tuning).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ExportError(args.tuning, "", "file not found") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ExportError(args.tuning, "", f"not JSON: {e}") from None
    design = load_design(args.design)
    ids = _parse_pairs(args.ids, "--ids", int) or None
    doc = build_firmware_config(tuning, design, args.tuning, ids=ids, baud_rate=args.baud)
    if args.output:
        _say(f"wrote {write_json(args.output, doc)}", args.quiet)
    if args.port:
        return _write_to_port(doc, args.port, args.quiet)
    if not args.output:
        raise StudyError("command line", "-o/--port", "give an output file, a port, or both")
    return EXIT_OK


def _write_to_port(doc, port, quiet) -> int:
    from .servo.bus import Bus, BusError, write_firmware
    from .servo.protocol import load_register_map

    rmap = load_register_map(doc["bus"]["register_map"])
    try:
        bus = Bus(port, rmap, baudrate=doc["bus"]["baud_rate"])
    except BusError as e:
        from .errors import StudyError

        raise StudyError("command line", "--port", e.reason) from None
    with bus:
        missing = [s["id"] for s in doc["servos"] if not bus.ping(s["id"])]
        if missing:
            from .errors import StudyError

            raise StudyError("command line", "--port", f"no servo answers at ID(s) {', '.join(map(str, missing))} on {port}; nothing written")
        outcomes = write_firmware(bus, doc)
    for o in outcomes:
        _say(f"servo {o.servo_id} ({o.joint}): {o.status}" + (f" — {o.error}" if o.error else ""), quiet and o.status == "configured")
    return EXIT_OK if all(o.status == "configured" for o in outcomes) else EXIT_FAILED


def cmd_servo_emulate(args) -> int:
    from dataclasses import replace

    from .design import load_design
    from .model import build_head_model
    from .servo.emulator import EmulatedServo, Emulator, Faults, PtyServer
    from .servo.model import compute_servo_load, load_servo_model
    from .servo.protocol import load_register_map

    model = load_servo_model(args.model)
    truth = _parse_pairs(args.truth_scale, "--truth-scale")
    if truth:
        p = model.parameters
        model = replace(model, parameters=replace(p, **{k: getattr(p, k) * v for k, v in truth.items()}))
    rmap = load_register_map(model.register_map)
    head = build_head_model(load_design(args.design))
    ids = _parse_pairs(args.ids, "--ids", int) or {"left_pan": 1, "tilt": 2, "right_pan": 3}
    servos = [EmulatedServo(i, rmap, model, compute_servo_load(head, j)) for j, i in ids.items()]
    faults = Faults(**_parse_pairs(args.faults, "--faults"), seed=args.seed)
    with PtyServer(Emulator(servos, faults, virtual_dt_s=args.virtual_dt_s or None)) as srv:
        print(srv.path, flush=True)
        try:
            time.sleep(args.duration_s) if args.duration_s else threading.Event().wait()
        except KeyboardInterrupt:
            pass
    return EXIT_OK


def cmd_servo_record(args) -> int:
    from .design import load_design
    from .model import build_head_model
    from .servo.bus import Bus, BusError, record_step
    from .servo.identify import save_log
    from .servo.model import compute_servo_load
    from .servo.protocol import load_register_map

    rmap = load_register_map(args.register_map)
    load = compute_servo_load(build_head_model(load_design(args.design)), args.joint)
    try:
        with Bus(args.port, rmap, baudrate=args.baud, virtual_dt_s=args.virtual_dt_s or None) as bus:
            if not bus.ping(args.id):
                raise BusError(args.id, "id", f"no servo answers at ID {args.id} on {args.port}")
            log = record_step(bus, args.id, math.radians(args.step), args.duration_s, load)
    except BusError as e:
        print(f"headdesign: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT if e.register in ("port", "id") else EXIT_FAILED
    _say(f"wrote {save_log(log, args.output)}", args.quiet)
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="headdesign",
        description="Design studies for biomimetic binocular camera heads: parametric URDFs, Pinocchio torque studies, "
                    "servo models, identification and PID tuning, firmware export over an RS485 bus.",
        epilog="Exit codes: 0 ok, 1 a requirement not met, 2 bad input. SI units inside; degrees and N·mm only at the edges.",
    )
    p.add_argument("--version", action="version", version=f"headdesign {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def common(sp):
        sp.add_argument("-q", "--quiet", action="store_true", help="print errors only")

    u = sub.add_parser("urdf", help="generate URDFs from design files", description="Generate one URDF per design file (checked with yourdfpy and Pinocchio before writing).")
    u.add_argument("designs", nargs="+", metavar="DESIGN.toml")
    u.add_argument("-o", "--output", default="urdf", help="output folder (default: urdf/)")
    u.add_argument("--check", action="store_true", help="compare with the files in the output folder instead of writing; exit 1 on any difference")
    common(u)
    u.set_defaults(func=cmd_urdf)

    t = sub.add_parser("torque", help="run a torque study (a study file, or any URDF)",
                       description="Run a torque study: a study file (e.g. studies/fig12.toml), or a design/URDF with a profile given by flags.")
    t.add_argument("study", nargs="?", metavar="STUDY.toml", help="study file; omit to describe the study with the flags below")
    t.add_argument("--urdf", help="any URDF file")
    t.add_argument("--design", help="a design file")
    t.add_argument("--example-robot-data", metavar="REL", help="a URDF in example-robot-data, path below robots/ (e.g. romeo_description/urdf/romeo.urdf)")
    t.add_argument("--joints", help="comma-separated joints to study; all others are locked")
    t.add_argument("--lock", help="comma-separated JOINT=DEG values for locked joints (default: neutral)")
    t.add_argument("--drive", help="the joint the profile drives (default: first studied joint)")
    t.add_argument("--profile", choices=["ramp_cruise", "trapezoid", "s_curve", "csv"], default="ramp_cruise",
                   help="motion profile (default: the paper's ramp_cruise)")
    t.add_argument("--start-deg", type=float, default=0.0)
    t.add_argument("--end-deg", type=float, default=90.0)
    t.add_argument("--speed-deg-s", type=float, default=60.0, help="cruise speed, deg/s (default 60 = pi/3 rad/s)")
    t.add_argument("--accel-time-s", type=float, default=0.5, help="ramp_cruise: time to reach the speed, s")
    t.add_argument("--accel-deg-s2", type=float, default=240.0, help="trapezoid/s_curve: acceleration limit, deg/s^2")
    t.add_argument("--jerk-deg-s3", type=float, default=2400.0, help="s_curve: jerk limit, deg/s^3")
    t.add_argument("--csv", help="csv profile: file with t_s and <joint>_rad|_deg columns")
    t.add_argument("--readout-deg", help="comma-separated angles of the driven joint to read the torque at")
    t.add_argument("--json", metavar="OUT.json", help="write the result as JSON (SI)")
    t.add_argument("--figure", metavar="OUT.png", help="figure path (default: FIGURE_DIR/<study figure>)")
    t.add_argument("--figure-dir", default="report/figures", help="folder for the figure (default: report/figures)")
    common(t)
    t.set_defaults(func=cmd_torque)

    tu = sub.add_parser("tune", help="tune the PID gains of a design's servos (a kind = \"pid\" study)",
                        description="Tune Kp, Ki, Kd of each servo against its model and load: the paper's procedure and an optimizer, "
                                    "both reported. Exit 1 when no gains meet the spec (the best ones are printed with their shortfall).")
    tu.add_argument("study", metavar="STUDY.toml")
    tu.add_argument("--json", metavar="OUT.json")
    tu.add_argument("--figure-dir", default="report/figures")
    common(tu)
    tu.set_defaults(func=cmd_tune)

    sv = sub.add_parser("servo", help="servo models and the bus: identify, synthetic logs, emulator, step recording")
    ssub = sv.add_subparsers(dest="servo_command", required=True, metavar="SERVO_COMMAND")
    si = ssub.add_parser("identify", help="fit a servo model to step-response logs",
                         description="Fit the servo model to closed-loop step logs (CSV: t_s, command_deg, position_deg[, current_A][, duty]; "
                                     "metadata lines '# kp = ...', '# ki', '# kd', '# load_inertia_kgm2', optional gravity).")
    si.add_argument("logs", nargs="+", metavar="LOG.csv")
    si.add_argument("--nominal", default="studies/servos/ht_s_4315.toml", help="model to start from and hold unidentifiable parameters at")
    si.add_argument("--holdout", nargs="*", metavar="LOG.csv", help="logs kept out of the fit, for validation (NRMSE)")
    si.add_argument("--json", metavar="OUT.json")
    si.add_argument("-o", "--output", metavar="MODEL.toml", help="write the identified model file")
    common(si)
    si.set_defaults(func=cmd_servo_identify)
    se = ssub.add_parser("emulate", help="a servo emulator on a pseudo-terminal (prints its path)")
    se.add_argument("--pty", action="store_true", help="serve on a new pseudo-terminal (the only transport)")
    se.add_argument("--model", default="studies/servos/ht_s_4315.toml")
    se.add_argument("--design", default="studies/designs/bbcpd.toml", help="the loads the emulated servos carry")
    se.add_argument("--ids", help="joint=ID pairs (default left_pan=1,tilt=2,right_pan=3)")
    se.add_argument("--truth-scale", help="hidden parameters: name=factor pairs applied to the model")
    se.add_argument("--faults", help="drop=0.1,corrupt=0.05,bad_checksum=...,late=...,reset_mid_write=...,collision=...")
    se.add_argument("--seed", type=int, default=0)
    se.add_argument("--duration-s", type=float, default=0.0, help="stop after this long (default: until Ctrl-C)")
    se.add_argument("--virtual-dt-s", type=float, default=0.0,
                    help="run the servos on a virtual clock advancing this much per request (record with the same value)")
    common(se)
    se.set_defaults(func=cmd_servo_emulate)
    sr = ssub.add_parser("record", help="a step test through the driver, logged for identification")
    sr.add_argument("--port", required=True)
    sr.add_argument("--id", type=int, required=True)
    sr.add_argument("--step", type=float, default=20.0, help="step, deg")
    sr.add_argument("--duration-s", type=float, default=0.6)
    sr.add_argument("--design", default="studies/designs/bbcpd.toml")
    sr.add_argument("--joint", default="tilt", help="the joint the servo drives (its load goes into the log)")
    sr.add_argument("--register-map", default="studies/servos/registers_sms_sts.toml")
    sr.add_argument("--baud", type=int, default=1_000_000)
    sr.add_argument("--virtual-dt-s", type=float, default=0.0, help="the emulator's virtual clock step (emulate --virtual-dt-s)")
    sr.add_argument("-o", "--output", required=True)
    common(sr)
    sr.set_defaults(func=cmd_servo_record)

    sl = ssub.add_parser("logs", help="synthetic step logs from a known model (for testing identification)")
    sl.add_argument("--model", default="studies/servos/ht_s_4315.toml")
    sl.add_argument("--design", default="studies/designs/bbcpd.toml")
    sl.add_argument("--joint", default="tilt")
    sl.add_argument("--gains", default="40,5,0.5", help="Kp,Ki,Kd in SI (duty/rad, duty/(rad·s), duty·s/rad)")
    sl.add_argument("--amplitudes-deg", default="0.2,1,3,10,30")
    sl.add_argument("--duration-s", type=float, default=0.6)
    sl.add_argument("--noise-counts", type=float, default=0.3, help="encoder jitter, in counts (std)")
    sl.add_argument("--current", action="store_true", help="log the motor current too")
    sl.add_argument("--seed", type=int, default=0)
    sl.add_argument("-o", "--output", default="logs")
    common(sl)
    sl.set_defaults(func=cmd_servo_logs)

    ex = sub.add_parser("export", help="firmware configuration from a tuning result (and write it to the servos)",
                        description="Build the per-servo firmware configuration (IDs, baud rate, gains, zero offset, angle limits, "
                                    "drive direction, speed/acceleration/torque limits, raw registers), validated against its JSON Schema.")
    ex.add_argument("tuning", metavar="TUNING.json", help="the output of headdesign tune --json")
    ex.add_argument("--design", required=True, metavar="DESIGN.toml")
    ex.add_argument("-o", "--output", metavar="firmware.json")
    ex.add_argument("--ids", help="bus IDs, e.g. left_pan=1,tilt=2,right_pan=3 (the default)")
    ex.add_argument("--baud", type=int, default=1_000_000)
    ex.add_argument("--port", help="also write the configuration to the servos on this port (pyserial URL: /dev/ttyUSB0, a pty, loop://)")
    common(ex)
    ex.set_defaults(func=cmd_export)

    def scale_out(sp):
        sp.add_argument("--workers", type=int, default=None, help="local worker processes (default: one per CPU; 1 runs in this process)")
        sp.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="run the chunks on this Dask scheduler instead (needs headdesign[dask])")

    from .envelope import REQUIREMENTS

    ev = sub.add_parser("envelope", help="check designs against their requirements (Monte Carlo over tolerances); exit 1 on a failure",
                        description="Evaluate every design of an envelope file against its named requirements, over its motion set and "
                                    "Monte Carlo manufacturing tolerances. Prints a table; exit 0 when all pass, 1 when any fails, 2 on bad input.",
                        epilog="Requirements: " + "; ".join(f"{k}: {v.description}" for k, v in REQUIREMENTS.items()) + ".")
    ev.add_argument("envelope", metavar="ENVELOPE.toml")
    ev.add_argument("--junit", metavar="OUT.xml", help="write JUnit XML: a test case per requirement")
    ev.add_argument("--json", metavar="OUT.json", help="write the results as JSON (SI)")
    ev.add_argument("--samples", type=int, help="Monte Carlo samples (default: the file's tolerances.samples)")
    scale_out(ev)
    common(ev)
    ev.set_defaults(func=cmd_envelope)

    sw = sub.add_parser("sweep", help="sweep design parameters: torques and servo feasibility per point (regressor-batched)",
                        description="Sweep design parameters over a grid; write a CSV table (one row per point and servo choice) and a figure.")
    sw.add_argument("sweep", metavar="SWEEP.toml")
    sw.add_argument("-o", "--output", metavar="OUT.csv", help="table path (default: REPORT/data/<table of the file>)")
    sw.add_argument("--figure", metavar="OUT.png", help="figure path (default: REPORT/figures/<figure of the file>)")
    sw.add_argument("--report", default="report", help="folder for the default outputs (default: report)")
    sw.add_argument("--json", metavar="OUT.json", help="write a summary as JSON")
    scale_out(sw)
    common(sw)
    sw.set_defaults(func=cmd_sweep)

    r = sub.add_parser("report", help="run every study and rebuild the report", description="Run every study in STUDIES and rebuild REPORT/README.md and its figures.")
    r.add_argument("--studies", default="studies")
    r.add_argument("--report", default="report")
    common(r)
    r.set_defaults(func=cmd_report)

    rn = sub.add_parser("run", help="the main job: regenerate urdf/, run every study, rebuild report/",
                        description="The main job: regenerate the URDFs of studies/designs, run every study in studies/, rebuild report/.")
    rn.add_argument("--studies", default="studies")
    rn.add_argument("--report", default="report")
    rn.add_argument("--urdf-dir", default="urdf")
    common(rn)
    rn.set_defaults(func=cmd_run)
    return p


def main(argv=None) -> int:
    import matplotlib

    matplotlib.use("Agg")
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except InputError as e:
        msg = _one_line(e).replace("<memory>: ", "command line: ", 1) if e.file == "<memory>" else _one_line(e)
        print(f"headdesign: {msg}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as e:  # an output path that cannot be written (a folder, no permission ...)
        print(f"headdesign: {e.filename or ''}: cannot write: {e.strerror or e}", file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
