"""The servo stage's commands: ``tune``, ``export`` and ``servo identify|logs|emulate|record``."""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

from ..errors import StudyError
from ._common import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OK, say


def cmd_tune(args) -> int:
    import matplotlib.pyplot as plt

    from .._io import save_figure, write_json
    from ..checks import load_study, run_study
    from ..servo import Gains, PidStudy

    study = load_study(args.study)
    if not isinstance(study, PidStudy):
        raise StudyError(args.study, "kind", 'headdesign tune takes a kind = "pid" study')
    res = run_study(study, progress=None if args.quiet else print)
    payload = res.to_dict()
    figs = {f"{Path(study.figure).stem}_steps.png": res.plot_steps(), f"{Path(study.figure).stem}_bode.png": res.plot_bode()}
    if not args.quiet:
        print(f"{res.title} ({res.design}, {res.principle}); gains {Gains.UNITS}")
        for j, d in payload["servos"].items():
            st = d["step"]
            print(f"  {j:<10} {d['tuner']:<9} Kp {d['Kp']:9.4g} Ki {d['Ki']:9.4g} Kd {d['Kd']:9.4g}  firmware "
                  f"{d['firmware']['Kp']:.4g}/{d['firmware']['Ki']:.4g}/{d['firmware']['Kd']:.4g}  settle {st['settling_time_s']:.3g} s  "
                  f"overshoot {st['overshoot_deg']:.4f} deg  PM {d['margins']['phase_deg']:.1f} deg  GM {d['margins']['gain_db']:.1f} dB  "
                  f"{'meets spec' if d['meets_spec'] else 'MISSES spec'}")
    if args.json:
        write_json(args.json, payload)
        say(f"wrote {args.json}", args.quiet)
    for name, fig in figs.items():
        say(f"wrote {save_figure(fig, Path(args.figure_dir) / name)}", args.quiet)
        plt.close(fig)
    if not res.meets_spec:
        for j, d in payload["servos"].items():
            if not d["meets_spec"]:
                miss = ", ".join(f"{k} by {v:.4g}" for k, v in d["shortfall"].items() if v)
                print(f"{study.path}: servos.{j}: no gains found that meet the spec; best ({d['tuner']}) Kp={d['Kp']:.4g} "
                      f"Ki={d['Ki']:.4g} Kd={d['Kd']:.4g} misses {miss}", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


def cmd_servo_identify(args) -> int:
    from .._io import write_json
    from ..servo import fit_servo_model, load_log, load_servo_model, save_servo_model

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
        say(f"wrote {args.json}", args.quiet)
    if args.output:
        say(f"wrote {save_servo_model(res.model, args.output)}", args.quiet)
    return EXIT_OK


def cmd_servo_logs(args) -> int:
    from ..design import load_design
    from ..dynamics import build_head_model
    from ..servo import compute_servo_load, generate_logs, load_servo_model, save_log

    model = load_servo_model(args.model)
    head = build_head_model(load_design(args.design))
    if args.joint not in head.joint_names:
        raise StudyError("command line", "--joint", f"{args.joint!r} is not a joint of the design ({', '.join(head.joint_names)})")
    load = compute_servo_load(head, args.joint)
    gains = args.gains
    amps = [math.radians(a) for a in args.amplitudes_deg]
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
    for amp, lg in zip(args.amplitudes_deg, logs, strict=True):
        say(f"wrote {save_log(lg, Path(args.output) / f'{args.joint}_step_{amp:g}deg.csv')}", args.quiet)
    return EXIT_OK


def cmd_export(args) -> int:
    from .._io import write_json
    from ..design import load_design
    from ..servo import ExportError, build_firmware_config

    try:
        tuning = json.loads(Path(args.tuning).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ExportError(args.tuning, "", "file not found") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ExportError(args.tuning, "", f"not JSON: {e}") from None
    design = load_design(args.design)
    ids = args.ids or None
    doc = build_firmware_config(tuning, design, args.tuning, ids=ids, baud_rate=args.baud)
    if args.output:
        say(f"wrote {write_json(args.output, doc)}", args.quiet)
    if args.port:
        return write_to_port(doc, args.port, args.quiet)
    if not args.output:
        raise StudyError("command line", "-o/--port", "give an output file, a port, or both")
    return EXIT_OK


def write_to_port(doc, port, quiet) -> int:
    """Write a firmware configuration to the servos on ``port``; one line per servo."""
    from ..servo import Bus, BusError, load_register_map, write_firmware

    rmap = load_register_map(doc["bus"]["register_map"])
    try:
        bus = Bus(port, rmap, baudrate=doc["bus"]["baud_rate"])
    except BusError as e:
        raise StudyError("command line", "--port", e.reason) from None
    with bus:
        missing = [s["id"] for s in doc["servos"] if not bus.ping(s["id"])]
        if missing:
            raise StudyError("command line", "--port", f"no servo answers at ID(s) {', '.join(map(str, missing))} on {port}; nothing written")
        outcomes = write_firmware(bus, doc)
    for o in outcomes:
        say(f"servo {o.servo_id} ({o.joint}): {o.status}" + (f" — {o.error}" if o.error else ""), quiet and o.status == "configured")
    return EXIT_OK if all(o.status == "configured" for o in outcomes) else EXIT_FAILED


def cmd_servo_emulate(args) -> int:
    from dataclasses import replace

    from ..design import load_design
    from ..dynamics import build_head_model
    from ..servo import EmulatedServo, Emulator, Faults, PtyServer, compute_servo_load, load_register_map, load_servo_model

    model = load_servo_model(args.model)
    truth = args.truth_scale or {}
    if truth:
        p = model.parameters
        model = replace(model, parameters=replace(p, **{k: getattr(p, k) * v for k, v in truth.items()}))
    rmap = load_register_map(model.register_map)
    head = build_head_model(load_design(args.design))
    ids = args.ids or {"left_pan": 1, "tilt": 2, "right_pan": 3}
    servos = [EmulatedServo(i, rmap, model, compute_servo_load(head, j)) for j, i in ids.items()]
    faults = Faults(**(args.faults or {}), seed=args.seed)
    with PtyServer(Emulator(servos, faults, virtual_dt_s=args.virtual_dt_s or None)) as srv:
        print(srv.path, flush=True)
        deadline = time.monotonic() + args.duration_s if args.duration_s else math.inf
        try:
            while srv.alive and time.monotonic() < deadline:
                time.sleep(0.05)
        except KeyboardInterrupt:
            pass
    # The server thread said why it stopped on stderr; the command fails with it.
    return EXIT_FAILED if srv.error is not None else EXIT_OK


def cmd_servo_record(args) -> int:
    from ..design import load_design
    from ..dynamics import build_head_model
    from ..servo import Bus, BusError, compute_servo_load, load_register_map, record_step, save_log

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
    say(f"wrote {save_log(log, args.output)}", args.quiet)
    return EXIT_OK
