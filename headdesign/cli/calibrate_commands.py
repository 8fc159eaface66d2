"""``headdesign calibrate``: Sec. 4 on the bench, over the bus, with the head's two cameras
(:mod:`headdesign.gaze.bench_session`), then the manifest route's calibration of the session it
recorded; ``--write-zeros`` puts the zeros into the servos through the export's transaction.

What is written: the session folder (``-o``: the manifest and every image, a session that
calibrates offline as it did here) and ``--json``, whole or not at all; the zeros, with
``--write-zeros``, only after both, each servo verified (journal, verify, lock: what ``export
--port`` does; a kill mid-write is completed by ``headdesign servo recover``).
"""

from __future__ import annotations

import math
import os
import shutil
import sys
from pathlib import Path

from ..errors import InputError
from ._common import EXIT_FAILED, EXIT_OK, camera_intrinsics, say

STEP_PROMPTS = {
    "initial": "Put the head at its ideal initial position (Sec. 4.1: the torque is off; turn it by hand or set it on its jig)",
    "board": "Hold the checkerboard up, square to the head, where both cameras see it",
    "rings": "Put up the two calibration rings in front of the head (Sec. 4.2)",
}


def _bench_steps(url: str | None, quiet: bool):
    """What the person at the bench does between the phases: a GET on the emulated bench's
    controls (``--bench``), or a prompt answered with Enter on a terminal."""
    if url:
        from ._head import bench_get

        paths = {"initial": "place/initial", "board": "show/board", "rings": "show/rings"}
        return lambda name, query="": bench_get(url, paths.get(name, name), query)
    if not sys.stdin.isatty():
        raise InputError(None, "--bench", "no terminal to ask at: give the emulated bench's URL (servo emulate --cameras prints it), "
                                          "or run calibrate on a terminal, which asks for each step")

    def ask(name):
        input(f"{STEP_PROMPTS[name]}, then press Enter: ")
    return ask


def _session_folder(path: Path) -> None:
    """The session folder must not hold anything yet (a session is written whole)."""
    from .._io import check_writable

    if path.exists() and (not path.is_dir() or any(path.iterdir())):
        raise InputError(None, "-o", f"{path}: exists and is not an empty folder (a session is written whole, into a new folder)")
    check_writable(path / "manifest.toml")


def _write_folder(path: Path, files: dict) -> Path:
    """``files`` into a hidden folder beside ``path``; returned (renamed onto ``path`` by the caller)."""
    for old in path.parent.glob(f".{path.name}.partial-*"):  # left by a killed run (its process gone)
        pid = old.name.rsplit("-", 1)[-1]
        if pid.isdigit() and not Path(f"/proc/{pid}").exists():
            shutil.rmtree(old, ignore_errors=True)
    stage = path.parent / f".{path.name}.partial-{os.getpid()}"
    shutil.rmtree(stage, ignore_errors=True)
    for name, data in files.items():
        p = stage / name
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(data)
    return stage


def cmd_calibrate(args) -> int:
    from .._io import Outputs, check_writable
    from ..design import JOINTS
    from ..gaze.bench_session import capture_session, zeros_from_reading
    from ..gaze.calibrate import Board, CalibrationError
    from ..checks import load_study
    from ..gaze.images import calibrate_from_images
    from ..servo import BusError
    from .gaze_commands import print_cameras, validate_output
    from ._head import open_head
    from .servo_commands import head_on_bus

    session = Path(args.output).absolute()
    _session_folder(session)
    check_writable(args.json)
    design, model, rmap, ids = head_on_bus(args)
    intrinsics = camera_intrinsics(args.camera)
    if not 1.0 <= args.board_square_mm <= 100.0:
        raise InputError(None, "--board-square-mm", f"a checkerboard square of 1..100 mm, got {args.board_square_mm:g}")
    board = Board(square_m=args.board_square_mm * 1e-3)
    bench = _bench_steps(args.bench, args.quiet)
    try:
        with open_head(args, design, model, rmap, ids, intrinsics) as (head, cams):
            rec = capture_session(head, cams, Path(args.design).absolute(), intrinsics, board, session / "manifest.toml", bench,
                                  say=None if args.quiet else print, intrinsics_views=args.intrinsics)
    except BusError as e:
        print(f"headdesign: {args.port}: {e}; nothing written", file=sys.stderr)
        return EXIT_FAILED
    except CalibrationError as e:
        print(f"headdesign: calibrate: {e}; nothing written", file=sys.stderr)
        return EXIT_FAILED
    stage = _write_folder(session, rec.files)
    try:
        res = calibrate_from_images(load_study(stage / "manifest.toml"))
        d = res.to_dict()
        r0 = rec.initial_reading_rad
        d["bench"] = {"port": args.port, "moves": rec.moves, "images": len(rec.files) - 1,
                      "initial_reading_deg": {j: math.degrees(v) for j, v in zip(JOINTS, r0)},
                      "zero_from_reading_deg": {j: math.degrees(v) for j, v in zeros_from_reading(r0).items()},
                      "intrinsics": rec.intrinsics_fit}
        validate_output(d, args.json, "calibration_images")
        outputs = Outputs()
        if args.json:
            outputs.add_json(args.json, d)
        if session.exists():
            session.rmdir()  # empty (checked): the staged folder takes its place
        os.rename(stage, session)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    outputs.commit()
    cal = d["calibration"]
    if not args.quiet:
        print_cameras(cal)
        print("  servo zeros (deg): " + ", ".join(f"{j} {v['estimated']:.3f}" for j, v in cal["servo_zero_deg"].items())
              + " from the rings; from the reading at the initial position: "
              + ", ".join(f"{j} {v:.3f}" for j, v in d["bench"]["zero_from_reading_deg"].items()))
    say(f"wrote {session} ({len(rec.files) - 1} images and manifest.toml; offline: headdesign gaze {session / 'manifest.toml'})"
        + (f" and {args.json}" if args.json else ""), args.quiet)
    if args.bench and not res.inconsistent:  # the person at the emulated bench turns the pose modules by the adjustment
        for s in ("left", "right"):
            c = cal[s]
            bench(f"adjust/{s}", "?rotation_deg=" + ",".join(f"{v:.9g}" for v in c["rotation_deg"])
                  + "&offset_mm=" + ",".join(f"{v:.9g}" for v in c["offset_mm"]))
        say("the bench's pose modules turned and moved by the adjustment", args.quiet)
    if res.inconsistent:
        rms = ", ".join(f"{s} camera {v:.2f} px" for s, v in res.inconsistent.items())
        print(f"{session / 'manifest.toml'}: pose: reprojection RMS {rms}: the calibration is not to be used"
              + ("; the zeros were not written" if args.write_zeros else ""), file=sys.stderr)
        return EXIT_FAILED
    if not args.write_zeros:
        return EXIT_OK
    zeros = {j: math.radians(v["estimated"]) for j, v in cal["servo_zero_deg"].items()}
    return write_zeros(args, rmap, model, design, ids, zeros)


def write_zeros(args, rmap, model, design, ids, zeros) -> int:
    """The zero offsets into each servo's ``position_offset`` through the export's transaction:
    every register an export writes read back from the servo (confirmed), the new offset in its
    place (:func:`~headdesign.servo.firmware.offset_count`), the torque off meanwhile (a new
    offset moves the goal's meaning), then :func:`~.servo_commands.write_to_port` (journal,
    census, verify, lock); after it, each servo's reading must have moved by its zero."""
    import numpy as np

    from ..design import JOINTS
    from ..servo import BusError
    from ..servo.firmware import EXPORT_REGISTERS, offset_count
    from ._head import open_head
    from .servo_commands import write_to_port

    params = model.parameters
    try:
        with open_head(args, design, model, rmap, ids) as (head, _):
            bus = head.bus
            head.torque(False)
            before = head.reading()
            servos = []
            for j in JOINTS:
                regs = bus.read_confirmed(ids[j], list(EXPORT_REGISTERS))
                regs["position_offset"] = offset_count(zeros[j], params, design.drive_direction(j), regs["position_offset"])
                servos.append({"id": ids[j], "joint": j, "registers": regs})
    except BusError as e:
        print(f"headdesign: {args.port}: {e}; the zeros were not written", file=sys.stderr)
        return EXIT_FAILED
    doc = {"design": design.name, "bus": {"register_map": str(Path(rmap.path).resolve()), "baud_rate": args.baud}, "servos": servos}
    code = write_to_port(doc, args.port, args.quiet, journal_path=args.journal)
    if code != EXIT_OK:
        return code
    try:
        with open_head(args, design, model, rmap, ids) as (head, _):
            after = head.reading()
            head.torque(True)
    except BusError as e:
        print(f"headdesign: {args.port}: {e}; the zeros are written and verified, the torque is off", file=sys.stderr)
        return EXIT_FAILED
    want = before + np.array([zeros[j] for j in JOINTS])
    off = np.abs(after - want) > 1.5 * params.resolution_rad
    if off.any():
        bad = ", ".join(f"{j} reads {math.degrees(a):.3f} deg, expected {math.degrees(w):.3f}"
                        for j, a, w, o in zip(JOINTS, after, want, off) if o)
        print(f"headdesign: {args.port}: the zeros are written, but the servos do not count from them: {bad}", file=sys.stderr)
        return EXIT_FAILED
    say("zeros written: the servos now read " + ", ".join(f"{j} {math.degrees(v):.3f}" for j, v in zip(JOINTS, after))
        + " deg where they read " + ", ".join(f"{math.degrees(v):.3f}" for v in before), args.quiet)
    return EXIT_OK
