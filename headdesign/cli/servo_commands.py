"""The servo stage's commands: ``tune``, ``export`` and ``servo identify|logs|emulate|record``."""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

from .._ranges import SAMPLE_STEP_S, SEED, STEP_AMPLITUDE_DEG, STEP_TIME_S, Range
from ..errors import InputError
from ._common import EXIT_FAILED, EXIT_OK, figure_path, say, study_of_kind


def cmd_tune(args) -> int:
    import matplotlib.pyplot as plt

    from .._io import Outputs, check_writable, relative_to_file
    from ..checks import run_study
    from ..servo import Gains

    study = study_of_kind(args.study, ("pid",), "tune")
    names = (f"{Path(study.figure).stem}_steps.png", f"{Path(study.figure).stem}_bode.png")
    figures = [None if args.no_figures else figure_path(None, args.json, n, args.figure_dir) for n in names]
    check_writable(args.json, *figures)
    res = run_study(study, progress=None if args.quiet else print)
    payload = res.to_dict()
    outputs = Outputs()
    if not args.quiet:
        print(f"{res.title} ({res.design}, {res.principle}); gains {Gains.UNITS}")
        for j, d in payload["servos"].items():
            st = d["step"]
            print(f"  {j:<10} {d['tuner']:<9} Kp {d['Kp']:9.4g} Ki {d['Ki']:9.4g} Kd {d['Kd']:9.4g}  firmware "
                  f"{d['firmware']['Kp']:.4g}/{d['firmware']['Ki']:.4g}/{d['firmware']['Kd']:.4g}  settle {st['settling_time_s']:.3g} s  "
                  f"overshoot {st['overshoot_deg']:.4f} deg  PM {d['margins']['phase_deg']:.1f} deg  GM {d['margins']['gain_db']:.1f} dB  "
                  f"{'meets spec' if d['meets_spec'] else 'MISSES spec'}")
    if args.json:  # the servo models' paths relative to the file, as every path inside a file is
        for d in payload["servos"].values():
            d["servo_model"] = relative_to_file(d["servo_model"], args.json)
        outputs.add_json(args.json, payload)
    if any(figures):
        for path, fig in zip(figures, (res.plot_steps(), res.plot_bode())):
            if path:
                outputs.add_figure(path, fig)
            plt.close(fig)
    for p in outputs.commit():
        say(f"wrote {p}", args.quiet)
    if not res.meets_spec:
        for j, d in payload["servos"].items():
            if not d["meets_spec"]:
                miss = ", ".join(f"{k} by {v:.4g}" for k, v in d["shortfall"].items() if v)
                print(f"{study.path}: servos.{j}: no gains found that meet the spec; best ({d['tuner']}) Kp={d['Kp']:.4g} "
                      f"Ki={d['Ki']:.4g} Kd={d['Kd']:.4g} misses {miss}", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


def cmd_servo_identify(args) -> int:
    from .._io import Outputs, check_writable
    from ..servo import fit_servo_model, load_log, load_servo_model, servo_model_text

    check_writable(args.json, args.output)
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
    outputs = Outputs()
    if args.json:
        outputs.add_json(args.json, payload)
    if args.output:
        outputs.add_text(args.output, servo_model_text(res.model, args.output))
    for p in outputs.commit():
        say(f"wrote {p}", args.quiet)
    return EXIT_OK


def cmd_servo_logs(args) -> int:
    from .._io import Outputs, check_writable
    from ..design import load_design
    from ..dynamics import build_head_model
    from ..servo import compute_servo_load, generate_logs, load_servo_model, log_text
    from ..servo.synthetic_logs import check_log_settings

    model = load_servo_model(args.model)
    head = build_head_model(load_design(args.design))
    check_joint(args.joint, head.joint_names, "--joint")
    load = compute_servo_load(head, args.joint)
    gains = args.gains
    amps = [math.radians(a) for a in args.amplitudes_deg]
    check_log_settings(None, {"gains": "--gains", "amplitudes": "--amplitudes-deg", "noise": "--noise-counts", "seed": "--seed",
                              "duration": "--duration-s"}, gains, amps, args.noise_counts, args.seed, args.duration_s,
                       model.parameters.sample_period_s)
    outputs = Outputs()
    paths = [Path(args.output) / f"{args.joint}_step_{amp:g}deg.csv" for amp in args.amplitudes_deg]
    check_writable(*paths)
    logs = generate_logs(model, load, gains, amps, duration_s=args.duration_s,
                         noise_rad=args.noise_counts * model.parameters.resolution_rad, with_current=args.current, seed=args.seed)
    for p, lg in zip(paths, logs, strict=True):
        outputs.add_text(p, log_text(lg))
    for p in outputs.commit():
        say(f"wrote {p}", args.quiet)
    return EXIT_OK


def check_joint(joint: str, joints, flag: str) -> None:
    if joint not in joints:
        raise InputError(None, flag, f"{joint!r} is not a joint of the design ({', '.join(joints)})")


def check_ids(ids: dict | None, joints, flag: str = "--ids") -> dict:
    """Bus IDs by joint, from ``--ids``: known joints, 0..253 (254 is broadcast), distinct."""
    from ..servo.firmware import DEFAULT_IDS, check_bus_ids

    if not ids:
        return dict(DEFAULT_IDS)
    for j in ids:
        if j not in joints:
            raise InputError(None, flag, f"{j}: not a servo of the design ({', '.join(joints)})")
    ids = {**{j: i for j, i in DEFAULT_IDS.items() if j not in ids}, **ids}  # the others keep their default IDs
    check_bus_ids(ids, lambda j, reason: InputError(None, flag, f"{j}: {reason}"))
    return ids


def cmd_export(args) -> int:
    from .._io import Outputs, check_writable
    from ..design import JOINTS, load_design
    from ..servo import build_firmware_config, firmware_file_doc, load_register_map, load_servo_model, load_tuning

    if not args.output and not args.port:
        raise InputError(None, "-o/--port", "give an output file, a port, or both")
    if args.output:
        check_writable(args.output)
    tuning = load_tuning(args.tuning)
    design = load_design(args.design)
    ids = check_ids(args.ids, JOINTS)
    for j, t in tuning["servos"].items():
        if Path(t["servo_model"]).is_file():
            model = load_servo_model(t["servo_model"])
            if model.register_map is not None:
                rmap = load_register_map(model.register_map)
                if rmap.baud_rates and int(args.baud) not in rmap.baud_rates:
                    raise InputError(None, "--baud", f"{args.baud} bit/s is not a rate of the {rmap.family} map "
                                                     f"({', '.join(str(b) for b in sorted(rmap.baud_rates))})")
    doc = build_firmware_config(tuning, design, args.tuning, ids=ids, baud_rate=args.baud)
    outputs = Outputs()
    if args.output:
        outputs.add_json(args.output, firmware_file_doc(doc, args.output))
    if not args.port:
        for p in outputs.commit():
            say(f"wrote {p}", args.quiet)
        return EXIT_OK
    # The port is opened and every servo pinged before anything is written; the file is
    # written with what was sent, after the servos.
    return write_to_port(doc, args.port, args.quiet, outputs, args.journal)


class _Deferred:
    """Ctrl-C and SIGTERM while servos are written: noted, acted on between two servos (the
    one in flight finishes its transaction: verified, or rolled back)."""

    def __init__(self):
        self.signal = None

    def __enter__(self):
        import signal

        self._old = {s: signal.signal(s, self._note) for s in (signal.SIGINT, signal.SIGTERM)}
        return self

    def _note(self, signum, frame):
        self.signal = signum

    def __exit__(self, *exc):
        import signal

        for s, h in self._old.items():
            signal.signal(s, h)

    def __call__(self) -> bool:
        return self.signal is not None


def _bus(port, rmap, baud):
    from ..servo import Bus, BusError

    try:
        return Bus(port, rmap, baudrate=baud)
    except BusError as e:
        raise InputError(None, "--port", e.reason) from None


def _say_outcomes(outcomes, quiet, prefix=""):
    for o in outcomes:
        say(f"{prefix}servo {o.servo_id} ({o.joint}): {o.status}" + (f" — {o.error}" if o.error else ""), quiet and o.status == "configured")


def check_census(bus, ids, port) -> None:
    """Exactly one device answers at each ID, before anything is written: a missing servo, or
    two devices set to the same ID (both would take every write, one reply would be read), is
    refused naming the IDs."""
    count = {i: bus.census(i) for i in ids}
    missing = [i for i, n in count.items() if n == 0]
    if missing:
        raise InputError(None, "--port", f"no servo answers at ID(s) {', '.join(map(str, missing))} on {port}; nothing written")
    twins = [i for i, n in count.items() if n > 1]
    if twins:
        raise InputError(None, "--port", f"more than one device answers at ID(s) {', '.join(map(str, twins))} on {port}: "
                                         "give each servo its own ID, one servo on the bus at a time; nothing written")


def _say_unlocked(bus, ids, journal) -> set[int]:
    """A servo found unlocked that no journal names (another host, a deleted journal, another
    tool): its EEPROM may hold part of another configuration. Said; the export writes it whole,
    and it stays in the journal until it is ``configured``. Returns those IDs."""
    from ..servo import BusError

    known = {s["id"] for s in (journal.load() or {}).get("servos", []) if s["state"] in ("writing", "failed-rollback")}
    try:
        lock = bus.sync_read(["lock"], ids)
    except BusError:
        return set()  # the transactions will name it
    found = {sid for sid in ids if lock[sid]["lock"] == 0 and sid not in known}
    for sid in sorted(found):
        print(f"headdesign: servo {sid}: found unlocked, and no journal names it: an interrupted save by another host or tool? "
              "Its EEPROM may hold part of another configuration; this export writes it whole", file=sys.stderr)
    return found


def _say_interrupted(outcomes, what: str = "the others were not written") -> None:
    """The one line of a command a signal stopped between two servos."""
    left = [o.servo_id for o in outcomes if o.status == "not-written"]
    if left:
        print(f"headdesign: interrupted: the servo in flight finished its transaction; servo(s) {', '.join(map(str, left))}: {what}",
              file=sys.stderr)
    else:
        print("headdesign: interrupted during the last servo: it finished its transaction; no servo was left to write", file=sys.stderr)


def _check_journal_matches(journal, doc) -> None:
    """A journal in doubt is completed with this export's bus (its map, its baud rate): they
    must be the journal's own."""
    from ..servo.journal import JournalError

    if journal.doc is None or not journal.in_doubt():
        return
    if str(Path(journal.doc["register_map"]).resolve()) != str(Path(doc["bus"]["register_map"]).resolve()):
        raise JournalError(journal.path, "register_map", f"{journal.doc['register_map']} is not this export's map "
                                                         f"({doc['bus']['register_map']}): run headdesign servo recover first")
    if journal.doc["baud_rate"] != doc["bus"]["baud_rate"]:
        raise JournalError(journal.path, "baud_rate", f"{journal.doc['baud_rate']} bit/s is not this export's "
                                                      f"({doc['bus']['baud_rate']}): run headdesign servo recover first")


def write_to_port(doc, port, quiet, outputs=None, journal_path=None) -> int:
    """Write a firmware configuration to the servos on ``port``; one line per servo. What an
    earlier, interrupted export left on this bus (its journal) is completed first. The staged
    ``outputs`` (the firmware file) are committed once the servos have been written."""
    from ..servo import Journal, default_journal, load_register_map, recover, write_firmware

    rmap = load_register_map(doc["bus"]["register_map"])
    journal = Journal(journal_path or default_journal(port), port)
    journal.load()  # checked whole before the bus is touched
    _check_journal_matches(journal, doc)
    with _bus(port, rmap, doc["bus"]["baud_rate"]) as bus:
        ids = [s["id"] for s in doc["servos"]]
        check_census(bus, ids, port)
        unlocked = _say_unlocked(bus, ids, journal)
        with _Deferred() as stop:
            earlier = recover(bus, journal, stop)
            _say_outcomes(earlier, quiet, "an interrupted export, completed: ")
            if stop():
                _say_interrupted(earlier, "still in doubt; run headdesign servo recover")
                return 130
            if any(o.status != "configured" for o in earlier):
                print(f"headdesign: {journal.path}: servos of an interrupted export are still in doubt; run headdesign servo recover",
                      file=sys.stderr)
                return EXIT_FAILED
            outcomes = write_firmware(bus, doc, journal, stop, in_doubt=unlocked)
    for p in (outputs.commit() if outputs is not None else []):
        say(f"wrote {p}", quiet)
    _say_outcomes(outcomes, quiet)
    if stop():
        _say_interrupted(outcomes)
        return 130
    return EXIT_OK if all(o.status == "configured" for o in outcomes) else EXIT_FAILED


def cmd_servo_recover(args) -> int:
    """Complete an interrupted export on ``--port`` from its journal (checked whole first: bad
    input names the journal and the field; a failed recovery keeps it)."""
    from ..servo import Journal, default_journal, recover

    journal = Journal(args.journal or default_journal(args.port), args.port)
    doc = journal.load()
    if doc is None or not journal.in_doubt():
        if doc is not None:  # killed after its last servo ended whole: nothing to do but remove it
            journal.finish()
        say(f"{journal.path}: no interrupted export on {args.port}", args.quiet)
        return EXIT_OK
    with _bus(args.port, journal.rmap, doc["baud_rate"]) as bus, _Deferred() as stop:
        check_census(bus, [s["id"] for s in journal.in_doubt()], args.port)
        outcomes = recover(bus, journal, stop)
    _say_outcomes(outcomes, args.quiet)
    if stop():
        _say_interrupted(outcomes, "still in doubt; run headdesign servo recover again")
        return 130
    if any(o.status != "configured" for o in outcomes):
        print(f"headdesign: {journal.path}: kept: servo(s) {', '.join(str(o.servo_id) for o in outcomes if o.status != 'configured')} "
              "still in doubt; run headdesign servo recover again", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


FAULT_PROBABILITIES = ("drop", "corrupt", "bad_checksum", "late", "reset_mid_write", "collision", "twin_bits", "lost")


def _faults(given: dict | None, seed: int):
    from ..servo import Faults

    out = {}
    for k, v in (given or {}).items():
        if k in FAULT_PROBABILITIES:
            if not 0.0 <= v <= 1.0:
                raise InputError(None, "--faults", f"{k}: a probability per request, 0..1, got {v:g}")
        elif k == "late_s":
            if v not in LATE_S:
                raise InputError(None, "--faults", f"late_s: the delay of a late reply, {LATE_S.text()} (later is lost), got {v:g}")
        else:
            raise InputError(None, "--faults", f"{k}: unknown fault; expected {', '.join(FAULT_PROBABILITIES)} or late_s")
        out[k] = v
    return Faults(**out, seed=seed)


def _truth(model, given: dict | None):
    """The model with its hidden parameters scaled by ``--truth-scale`` (checked like a model file)."""
    from dataclasses import fields, replace

    if not given:
        return model
    p = model.parameters
    names = [f.name for f in fields(p)]
    for k, v in given.items():
        if k not in names:
            raise InputError(None, "--truth-scale", f"{k}: not a parameter of the servo model ({', '.join(names)})")
        if not (v > 0 and math.isfinite(v)):
            raise InputError(None, "--truth-scale", f"{k}: a factor > 0, got {v:g}")
    try:
        return replace(model, parameters=replace(p, **{k: type(getattr(p, k))(getattr(p, k) * v) for k, v in given.items()}))
    except InputError as e:
        raise InputError(None, "--truth-scale", f"the scaled model is not physical: {e.field}: {e.reason}") from None


def _within(value: float, rng, flag: str, zero_ok: bool = False) -> None:
    """A flag's number in its physical range (``zero_ok``: 0 too, the flag's "off")."""
    if not (zero_ok and value == 0) and value not in rng:
        raise InputError(None, flag, rng.reason(value) + (" (or 0: off)" if zero_ok else ""))


LATE_S = Range(1e-3, 10.0, "s")
"""A late reply's delay: a millisecond (past a 1 Mbaud reply's own time) to 10 s (later is a lost one)."""
EMULATE_S = Range(1e-3, 86400.0, "s")
"""How long the emulator serves: up to a day (0: until Ctrl-C)."""


def cmd_servo_emulate(args) -> int:
    from ..design import JOINTS, load_design
    from ..dynamics import build_head_model
    from ..servo import EmulatedServo, Emulator, PtyServer, compute_servo_load, load_register_map, load_servo_model

    if not args.pty:
        raise InputError(None, "--pty", "the emulator serves on a pseudo-terminal only: give --pty")
    _within(args.duration_s, EMULATE_S, "--duration-s", zero_ok=True)
    _within(args.virtual_dt_s, SAMPLE_STEP_S, "--virtual-dt-s", zero_ok=True)
    _within(args.seed, SEED, "--seed")
    faults = _faults(args.faults, args.seed)
    ids = check_ids(args.ids, JOINTS)
    model = _truth(load_servo_model(args.model), args.truth_scale)
    if model.register_map is None:
        raise InputError(model.path, "register_map", "the servo model names no register map file")
    rmap = load_register_map(model.register_map)
    design = load_design(args.design)
    head = build_head_model(design)
    check_ids(args.ids, design.roles)
    ids = {j: i for j, i in ids.items() if j in design.roles}  # a pan-tilt unit's two servos
    servos = [EmulatedServo(i, rmap, model, compute_servo_load(head, j)) for j, i in ids.items()]
    if args.duplicate_id is not None:  # a wiring mistake to test against: a second device at a servo's ID
        by_id = {i: j for j, i in ids.items()}
        if args.duplicate_id not in by_id:
            raise InputError(None, "--duplicate-id", f"{args.duplicate_id} is not one of the emulated IDs ({', '.join(map(str, sorted(by_id)))})")
        servos.append(EmulatedServo(args.duplicate_id, rmap, model, compute_servo_load(head, by_id[args.duplicate_id])))
    bench = _bench(args, design, head, dict(zip(ids, servos))) if args.cameras else None
    with PtyServer(Emulator(servos, faults, virtual_dt_s=args.virtual_dt_s or None)) as srv:
        stream = None
        try:
            if bench is not None:
                from ..gaze.stream import FrameStream

                stream = FrameStream(bench.cameras(), controls=bench.controls()).start()
            print(srv.path, flush=True)
            for side, url in (stream.urls.items() if stream else ()):
                print(f"{side} camera: {url}", flush=True)
            if stream is not None:
                base = next(iter(stream.urls.values())).rsplit("/", 1)[0]
                print(f"bench: {base} (it shows the board; GET {base}/show/rings or /show/board to change it, "
                      f"{base}/place/initial to put the head at its ideal initial position; calibrate --bench {base})", flush=True)
            deadline = time.monotonic() + args.duration_s if args.duration_s else math.inf
            while srv.alive and time.monotonic() < deadline:
                time.sleep(0.05)
        except KeyboardInterrupt:
            pass
        finally:
            if stream is not None:
                stream.stop()
    # The server thread said why it stopped on stderr; the command fails with it.
    return EXIT_FAILED if srv.error is not None else EXIT_OK


def _bench(args, design, head, servos):
    """The ``--cameras`` gaze study's cameras on the emulated servos (its design must be ``--design``'s)."""
    from ..gaze.bench import VirtualBench

    path = Path(args.cameras)
    study = study_of_kind(path, ("gaze",), "servo emulate --cameras")
    if Path(study.design).resolve() != Path(args.design).resolve():
        raise InputError(None, "--cameras", f"{path.name} studies {study.design}, not --design {args.design}: give the same design")
    missing = [j for j in ("tilt", "left_pan", "right_pan") if j not in servos]
    if missing:
        raise InputError(None, "--cameras", f"the cameras need the servos of {', '.join(missing)} (a head with two pans)")
    return VirtualBench(study, servos, head, {j: design.drive_direction(j) for j in servos}, design.calibration_distance_m, args.seed)


def cmd_servo_record(args) -> int:
    from .._io import Outputs, check_writable
    from ..design import load_design
    from ..dynamics import build_head_model
    from ..servo import Bus, BusError, compute_servo_load, load_register_map, load_servo_model, log_text, record_step

    if not 0 <= args.id <= 253:
        raise InputError(None, "--id", f"bus IDs are 0..253 (254 is broadcast), got {args.id}")
    if not (math.isfinite(args.step) and args.step != 0):
        raise InputError(None, "--step", f"a finite, non-zero step in deg, got {args.step:g}")
    _within(abs(args.step), STEP_AMPLITUDE_DEG, "--step")
    _within(args.duration_s, STEP_TIME_S, "--duration-s")
    _within(args.virtual_dt_s, SAMPLE_STEP_S, "--virtual-dt-s", zero_ok=True)
    check_writable(args.output)
    model = load_servo_model(args.model)
    if args.register_map:
        rmap = load_register_map(args.register_map)
    elif model.register_map is not None:
        rmap = load_register_map(model.register_map)
    else:
        raise InputError(model.path, "register_map", "the servo model names no register map file; give --register-map")
    head = build_head_model(load_design(args.design))
    check_joint(args.joint, head.joint_names, "--joint")
    load = compute_servo_load(head, args.joint)
    try:
        with Bus(args.port, rmap, baudrate=args.baud, virtual_dt_s=args.virtual_dt_s or None) as bus:
            if not bus.ping(args.id):
                raise BusError(args.id, "id", f"no servo answers at ID {args.id} on {args.port}")
            log = record_step(bus, args.id, math.radians(args.step), args.duration_s, load, progress=not args.quiet)
    except BusError as e:
        if e.register == "id" or (e.register == "port" and "cannot open" in e.reason):
            raise InputError(None, "--port" if e.register == "port" else "--id", e.reason) from None
        print(f"headdesign: {e}; nothing written", file=sys.stderr)
        return EXIT_FAILED
    outputs = Outputs()
    outputs.add_text(args.output, log_text(log))
    for p in outputs.commit():
        say(f"wrote {p}", args.quiet)
    return EXIT_OK


def head_on_bus(args):
    """What a command that drives the head's three servos reads first: the design (``--design``:
    it must have the tilt and both pans), the servos' model file (``--model``, with its register
    map) and the bus IDs (``--ids``). Returns ``(design, servo model, register map, {joint: ID})``."""
    from ..design import JOINTS, load_design
    from ..servo import load_register_map, load_servo_model

    design = load_design(args.design)
    missing = [j for j in JOINTS if j not in design.roles]
    if missing:
        raise InputError(args.design, "joints", f"the head needs the servos of {', '.join(missing)} (a head with two pans)")
    model = load_servo_model(args.model)
    if model.register_map is None:
        raise InputError(model.path, "register_map", "the servo model names no register map file")
    return design, model, load_register_map(model.register_map), check_ids(args.ids, JOINTS)
