"""The gaze stage's command: ``gaze`` (a ``kind = "gaze"`` study, or a ``kind =
"calibration_images"`` manifest of real images)."""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

from ._common import EXIT_FAILED, EXIT_OK, camera_intrinsics, figure_path, say, study_of_kind, write_result


def validate_output(doc: dict, json_path, schema: str) -> None:
    """The JSON about to be written, checked against ``headdesign/schemas/<schema>.schema.json``
    (as the tuning and firmware files are): a document that does not match is an
    :class:`~headdesign.errors.OutputError` naming the field, and nothing is written."""
    from ..errors import OutputError
    from ..servo.firmware import validate_schema

    if json_path:
        validate_schema(doc, json_path, schema, OutputError)


def cmd_gaze(args) -> int:
    from .._io import check_writable
    from ..gaze import run_gaze_study
    from ..gaze.study import plot_errors, plot_views

    from ..errors import InputError
    from ..gaze import ImageManifest

    live_flags = ("port", "left", "right", "design", "model", "camera", "bench", "ids", "shift_from", "shift_to")
    if args.live and args.track_shift:
        raise InputError(None, "--track-shift", "not with --live: one or the other")
    if args.live:
        return _live(args)
    if args.track_shift:
        return _track_shift(args)
    given = [f"--{f}" for f in live_flags if getattr(args, f)]
    if given:
        raise InputError(None, given[0], "only with --live")
    if args.study is None:
        raise InputError(None, "STUDY.toml", "missing: a gaze study or a calibration_images manifest (or --live)")
    study = study_of_kind(args.study, ("gaze", "calibration_images"), "gaze")
    if isinstance(study, ImageManifest):
        for flag, given in (("--save-images", args.save_images), ("--scenes", args.scenes), ("--not-adjusted", args.not_adjusted)):
            if given:
                raise InputError(None, flag, f"a gaze study's option; {study.path} is a calibration_images manifest")
        return _calibrate_images(study, args)
    if args.not_adjusted and not args.save_images:
        raise InputError(None, "--not-adjusted", "only with --save-images")
    if args.save_images:
        return _save_images(study, args)
    if args.scenes is not None:
        study = replace(study, scenes=args.scenes)
    stem = Path(study.figure).stem
    names = (f"{stem}_views.png", f"{stem}_errors.png")
    figures = [None if args.no_figures else figure_path(None, args.json, n, args.figure_dir) for n in names]
    check_writable(args.json, *figures)
    res = run_gaze_study(study, progress=None if args.quiet else print)
    d = res.to_dict()
    if not args.quiet:
        cal, gz, sc = d["calibration"], d["gaze"], d["scenes"]
        for s in ("left", "right"):
            c = cal[s]
            print(f"  {s} camera: rotation {_v(c['rotation_deg'])} deg (injected {_v(c['injected_rotation_deg'])}), "
                  f"offset {_v(c['offset_mm'])} mm (injected {_v(c['injected_offset_mm'])})")
        print("  servo zeros (deg): " + ", ".join(f"{j} {v['estimated']:.3f} (injected {v['injected']:.3f}, Eq. 13 {v['eq13']:.3f})"
                                            for j, v in cal["servo_zero_deg"].items()))
        print(f"  E_t max {max(max(v) for v in cal['E_t_deg'].values()):.4f} deg; E_l mean {sum(cal['E_l_px']) / len(cal['E_l_px']):.2f} px, "
              f"E_r mean {sum(cal['E_r_px']) / len(cal['E_r_px']):.2f} px")
        m = d["matching"]
        print(f"  matching: {m['pairs']} pairs up to {m['viewpoints_up_to_deg']:g} deg, E_m mean {m['mean_E_m_px']:.2f} px, "
              f"max {m['max_E_m_px']:.2f} px")
        print(f"  gaze, {gz['trials']} trials: E_g mean {gz['mean_E_g_px']:.2f} px, max {gz['max_E_g_px']:.2f} px "
              f"(Eq. 16: mean {gz['eq16']['mean_E_g_px']:.2f} px; closed loop: {gz['closed_loop']['mean_E_g_px']:.2f} px; "
              f"uncalibrated: {gz['uncalibrated_closed_loop']['mean_E_g_px']:.2f} px)")
        print(f"  {sc['scenes']} random scenes, closed loop: E_g mean {sc['closed_loop']['mean_E_g_px']:.2f} px, "
              f"max {sc['closed_loop']['max_E_g_px']:.2f} px")
    validate_output(d, args.json, "gaze")
    write_result(args.json, d, zip(figures, (plot_views, plot_errors)), res, args.quiet)
    if not res.meets_paper:
        print(f"{study.path}: gaze: {d['gaze']['trials']}-trial mean E_g {d['gaze']['mean_E_g_px']:.2f} px, not under the paper's 3 px", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


def print_cameras(cal: dict) -> None:
    """A calibration's two cameras (the manifest route's JSON), one line each, with the adjustment."""
    for s in ("left", "right"):
        c = cal[s]
        print(f"  {s} camera: rotation {_v(c['rotation_deg'])} deg, offset {_v(c['offset_mm'])} mm "
              f"({c['views']} views, reprojection RMS {c['reprojection_rms_px']:.2f} px); adjust its pose module by "
              f"{_v(c['adjustment']['rotation_deg'])} deg, {_v(c['adjustment']['offset_mm'])} mm")


def _v(x) -> str:
    return "[" + ", ".join(f"{a:.3f}" for a in x) + "]"


def _save_images(study, args) -> int:
    from .._io import Outputs
    from ..gaze.calibrate import CalibrationError
    from ..errors import StudyError
    from ..gaze.images import write_calibration_images

    folder = Path(args.save_images)
    say(f"rendering the calibration images of {study.path.name}'s rig as built into {folder}", args.quiet)
    try:
        files = write_calibration_images(study, folder, adjusted=not args.not_adjusted)
    except CalibrationError as e:
        raise StudyError(study.path, "errors", f"the calibration fails on this rig: {e}") from None
    outputs = Outputs()
    for name, data in files.items():
        outputs.add_bytes(folder / name, data)
    outputs.commit()
    say(f"wrote {folder / 'manifest.toml'} and {len(files) - 1} images; calibrate from them with: "
        f"headdesign gaze {folder / 'manifest.toml'}", args.quiet)
    return EXIT_OK


def _calibrate_images(man, args) -> int:
    from .._io import check_writable
    from ..gaze.images import calibrate_from_images, plot_image_calibration

    figure = None if args.no_figures else figure_path(None, args.json, f"{man.path.stem}_images.png", args.figure_dir)
    check_writable(args.json, figure)
    res = calibrate_from_images(man, progress=None if args.quiet else print)
    d = res.to_dict()
    if not args.quiet:
        cal = d["calibration"]
        print_cameras(cal)
        print("  servo zeros (deg): " + ", ".join(f"{j} {v['estimated']:.3f}" for j, v in cal["servo_zero_deg"].items())
              + f" from {cal['zero_images']['used']} ring images"
              + (f" and {cal['zero_images']['initial']} at the initial position (each optical centre across its axis solved too)"
                 if cal["zero_solve_centre_mm"] else "; no [[initial]] ring images: the zeros take the estimated offsets as exact"))
        for name in cal["zero_images"]["ring_not_found"]:
            print(f"  {name}: the camera's ring is not found; not used")
    validate_output(d, args.json, "calibration_images")
    write_result(args.json, d, [(figure, plot_image_calibration)], res, args.quiet)
    bad = res.inconsistent
    if bad:  # a requirement not met: the views disagree with their joint angles, design or intrinsics
        from ..gaze.images import MAX_REPROJECTION_RMS_PX

        rms = ", ".join(f"{s} camera {v:.2f} px" for s, v in bad.items())
        print(f"{man.path}: pose: reprojection RMS {rms}, above the {MAX_REPROJECTION_RMS_PX:g} px a detected corner allows "
              "(about 0.1 px): check each image's joints_deg, the design and [camera]; the calibration is not to be used",
              file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


def _live(args) -> int:
    """``gaze --live``: the cooperative gaze with the head on the bench (:mod:`headdesign.gaze.live`)."""
    import math

    import numpy as np

    from ..dynamics import build_head_model
    from ..errors import InputError
    from ..gaze.live import live_gaze
    from ..gaze.rig import Rig
    from ..servo import BusError
    from ._head import bench_get, open_head
    from .servo_commands import head_on_bus

    if args.study is not None:
        raise InputError(None, "--live", f"takes no study ({args.study}): the head on --port is gazed with")
    for f in ("port", "left", "right", "design", "model"):
        if not getattr(args, f):
            raise InputError(None, f"--{f}", "missing: --live needs --port, --left, --right, --design and --model")
    for f in ("json", "save_images", "not_adjusted"):
        if getattr(args, f):
            raise InputError(None, "--" + f.replace("_", "-"), "not with --live")
    scenes = args.scenes or 1
    if scenes > 1 and not args.bench:
        raise InputError(None, "--scenes", "more than one live scene needs --bench (the emulated bench puts each up)")
    design, model_file, rmap, ids = head_on_bus(args)
    intrinsics = camera_intrinsics(args.camera)
    rig = Rig(build_head_model(design), intrinsics)
    rates, finals = [], []
    try:
        with open_head(args, design, model_file, rmap, ids, intrinsics) as (head, cams):
            head.torque(True)
            for k in range(scenes):
                if args.bench:
                    head.move(np.zeros(3))
                    bench_get(args.bench, f"show/scene/{k}")

                def step(res, k=k):
                    if not args.quiet:
                        print(f"  scene {k} move {len(res.commands_rad)}: E_g {res.measured_E_g_px[-1]:.2f} px (re-detected)")
                g = live_gaze(head, cams, rig, max_iterations=5, on_step=step)
                r = g.result
                final = r.measured_E_g_px[-1] if r.measured_E_g_px else math.nan
                finals.append(final)
                rates.append((g.steps, g.seconds, g.moving_s))
                got = f"E_g {final:.2f} px" if math.isfinite(final) else "E_g not measured (its re-detection not trusted)"
                say(f"scene {k}: {g.steps} move(s) to {got}; {g.loop_hz:.2f} steps/s ({g.vision_hz:.1f} steps/s "
                    "without the servos' moving)", args.quiet)
    except BusError as e:
        print(f"headdesign: {args.port}: {e}", file=sys.stderr)
        return EXIT_FAILED
    except ValueError as e:  # no interest point with a match (a template off the image)
        print(f"headdesign: gaze --live: {e}", file=sys.stderr)
        return EXIT_FAILED
    steps, secs, mov = (sum(x) for x in zip(*rates))
    seen = [f for f in finals if math.isfinite(f)]
    print(f"live gaze: {len(finals)} scene(s), E_g mean {np.mean(seen) if seen else math.nan:.2f} px, max "
          f"{max(seen) if seen else math.nan:.2f} px (re-detected in {len(seen)}); "
          f"loop {steps / secs:.2f} steps/s, {steps / (secs - mov):.1f} steps/s without the servos' moving")
    if np.nanmax(finals + [0.0]) >= 3.0:
        print(f"headdesign: gaze --live: E_g up to {max(seen):.2f} px, not under the paper's 3 px", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


def _track_shift(args) -> int:
    """``gaze --track-shift``: seed 002's shift and a straight-line saccade streamed to the servos."""
    import math

    import numpy as np

    from .._io import Outputs, check_writable
    from ..design import JOINTS
    from ..dynamics import build_head_model
    from ..errors import InputError
    from ..gaze import shift_tracking as T
    from ..gaze.rig import Rig
    from ..optimal_gaze.lut import lut_gaze_error_rad
    from ..servo import BusError
    from ._head import open_head
    from .servo_commands import head_on_bus

    for f in ("port", "design", "model"):
        if not getattr(args, f):
            raise InputError(None, f"--{f}", "missing: --track-shift needs --port, --design and --model")
    if args.study is not None:
        raise InputError(None, "--track-shift", f"takes no study ({args.study})")
    C = np.array(args.shift_from or T.SHIFT_FROM, float)
    D = np.array(args.shift_to or T.SHIFT_TO, float)
    for flag, P in (("--from", C), ("--to", D)):
        if P.shape != (3,) or P[2] <= 0.5 or np.linalg.norm(P) > 100:
            raise InputError(None, flag, f"a point x,y,z ahead of the eyes (z > 0.5, within 100 eye separations), got {P.tolist()}")
    if not 0.05 <= args.duration_s <= 10.0:
        raise InputError(None, "--duration-s", f"0.05..10 s, got {args.duration_s:g}")
    if not 1.0 <= args.rate_hz <= 1000.0:
        raise InputError(None, "--rate-hz", f"1..1000 Hz, got {args.rate_hz:g}")
    check_writable(args.json)
    design, model_file, rmap, ids = head_on_bus(args)
    rig = Rig(build_head_model(design), camera_intrinsics(args.camera))
    lower = np.floor(D / T.TABLE_EDGE) * T.TABLE_EDGE
    say(f"lookup table: the cube {lower.tolist()} .. {(lower + T.TABLE_EDGE).tolist()} (8 BVP corners)", args.quiet)
    try:
        table = T.table_for(C, D)
    except ValueError as e:
        raise InputError(None, "--to", f"no optimal shift from {C.tolist()} into its cube: {e}") from None
    opt = T.optimal_path(table, D, rig, args.duration_s)
    line = T.straight_path(opt(0.0), opt(args.duration_s), args.duration_s)
    lim = rig.head.model
    for name, q in (("start", opt(0.0)), ("end", opt(args.duration_s))):
        for k, j in enumerate(JOINTS):
            i = rig.head.q_index(j)
            if not lim.lowerPositionLimit[i] <= q[k] <= lim.upperPositionLimit[i]:
                raise InputError(None, "--from" if name == "start" else "--to",
                                 f"the shift's {name} needs {j} at {math.degrees(q[k]):.1f} deg, beyond the design's limits")
    try:
        with open_head(args, design, model_file, rmap, ids) as (head, _):
            head.torque(True)
            runs = [T.stream(head, p, rig, args.rate_hz) for p in (opt, line)]
    except BusError as e:
        print(f"headdesign: {args.port}: {e}", file=sys.stderr)
        return EXIT_FAILED
    torsion = T.torsion_cost(rig, opt(0.0), opt(args.duration_s))
    d = {"schema_version": 1, "kind": "shift_tracking", "design": design.name, "from": C.tolist(), "to": D.tolist(),
         "lut_gaze_error_deg": math.degrees(lut_gaze_error_rad(table, D)), "rate_hz_asked": args.rate_hz,
         "paths": [r.summary() for r in runs], "false_torsion": torsion,
         "units": "deg and px as the field names say; points in eye separations (seed 002's frame)"}
    for s in d["paths"]:
        s["rate_hz"] = s["commands"] / s["duration_s"]
    if not args.quiet:
        print(f"shift {C.tolist()} -> {D.tolist()} eye separations in {args.duration_s:g} s "
              f"(the table's gaze error at the target {d['lut_gaze_error_deg']:.3f} deg):")
        print(f"  {'':34s} {'optimal (table)':>18s} {'straight line':>18s}")
        a, b = d["paths"]
        rows = [("commands sent (rate)", lambda s: f"{s['commands']} ({s['rate_hz']:.0f} Hz)")]
        rows += [(f"max |error| {j}, deg", lambda s, j=j: f"{s['max_error_deg'][j]:.3f}") for j in JOINTS]
        rows += [("rms error, deg", lambda s: f"{s['rms_error_deg']:.3f}"), ("max fixation error, px", lambda s: f"{s['max_error_px']:.1f}"),
                 ("rms fixation error, px", lambda s: f"{s['rms_error_px']:.1f}"),
                 ("at rest after, px", lambda s: f"{s['final_error_px']:.2f}")]
        for name, fmt in rows:
            print(f"  {name:34s} {fmt(a):>18s} {fmt(b):>18s}")
        for side, t in torsion.items():
            print(f"  {side} camera at the end: false torsion {t['false_torsion_deg']:.2f} deg (Helmholtz against Listing), the "
                  f"fixation point's patch turned {t['patch_roll_deg']:.2f} deg since the start; tracked with the warped template "
                  f"{_px(t['warped_error_px'])} off, with the plain one {_px(t['plain_error_px'])}")
    if args.json:
        outputs = Outputs()
        outputs.add_json(args.json, d)
        for p in outputs.commit():
            say(f"wrote {p}", args.quiet)
    return EXIT_OK


def _px(v) -> str:
    return "lost" if v is None else f"{v:.2f} px"
