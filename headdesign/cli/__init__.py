"""The ``headdesign`` command: the parser of every subcommand, in one place, and ``main``.

Each command group's code sits in its own module (``design_commands``, ``torque_commands``,
``servo_commands``, ``check_commands``, ``report_commands``) and imports the stage it drives
when it runs, so that ``headdesign --help`` stays fast.

Exit codes: 0 ok, 1 a requirement or spec not met, 2 bad input (one line: file: field: reason).
"""

from __future__ import annotations

import argparse
import sys

from .. import __version__
from .._signals import EXIT_INTERRUPTED, INTERRUPTED
from ..errors import InputError
from ._common import EXIT_BAD_INPUT, FlagError, Parser, int_in, names, numbers, one_line, non_negative_int, pairs, positive_int, refuse_outputs_onto_inputs, scheduler_address
from .check_commands import cmd_envelope, cmd_sweep
from .gaze_commands import cmd_gaze
from .optimal_gaze_commands import cmd_optimal_gaze
from .design_commands import cmd_urdf
from .init_commands import cmd_init
from .report_commands import cmd_report, cmd_run
from .calibrate_commands import cmd_calibrate
from .servo_commands import cmd_export, cmd_servo_emulate, cmd_servo_identify, cmd_servo_logs, cmd_servo_record, cmd_servo_recover, cmd_tune
from .torque_commands import cmd_torque
from .view_commands import cmd_view


_REQUIREMENTS_EPILOG = "Requirements: (listed when this help is shown)"


class _RequirementsHelp(argparse.HelpFormatter):
    """Writes the requirement kinds into ``envelope --help`` only when it is shown: the parser is
    built on every run, and importing the checks to list them takes most of a second."""

    def _format_text(self, text):
        if text == _REQUIREMENTS_EPILOG:
            from ..checks import REQUIREMENTS

            text = "Requirements: " + "; ".join(f"{k}: {v.description}" for k, v in REQUIREMENTS.items()) + "."
        return super()._format_text(text)


def build_parser() -> argparse.ArgumentParser:
    p = Parser(
        prog="headdesign",
        description="Design studies for biomimetic binocular camera heads: parametric URDFs, Pinocchio torque studies, "
                    "servo models, identification and PID tuning, firmware export over an RS485 bus; the virtual "
                    "camera rig (calibration, interest points, cooperative gaze, the gaze-error budget) and "
                    "minimum-energy binocular gaze shifts as design motions.",
        epilog="Exit codes: 0 ok, 1 a requirement not met, 2 bad input. SI units inside; degrees and N·mm only at the edges.",
    )
    p.add_argument("--version", action="version", version=f"headdesign {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def common(sp):
        sp.add_argument("-q", "--quiet", action="store_true", help="print errors only")

    ini = sub.add_parser("init", help="start a project: DIR/studies/, a copy of the shipped studies, ready for headdesign run",
                         description="Write DIR/studies/: the studies, design files, servo models and gains headdesign ships, "
                                     "byte for byte (every path inside them is relative to its file). Then run "
                                     "`headdesign run` in DIR. Refused (exit 2, nothing written) when DIR/studies exists or DIR is a file.")
    ini.add_argument("dir", metavar="DIR", help="the project folder (made if missing)")
    ini.add_argument("--urdf", metavar="PACKAGE", help="also a head from a URDF package (its folder, or its .urdf file): the package "
                                                       "copied into DIR/studies/designs/, a design file with the role map guessed from "
                                                       "its kinematics (printed: check it), a PID study and an envelope file for it")
    ini.add_argument("--name", help="the design's name with --urdf (default: the URDF's robot name)")
    common(ini)
    ini.set_defaults(func=cmd_init)

    u = sub.add_parser("urdf", help="generate URDFs from design files", description="Generate one URDF per design file (checked with yourdfpy and Pinocchio before writing).")
    u.add_argument("designs", nargs="+", metavar="DESIGN.toml")
    u.add_argument("-o", "--output", default="urdf", help="output folder (default: urdf/)")
    u.add_argument("--check", action="store_true", help="compare with the files in the output folder instead of writing; exit 1 on any difference")
    u.add_argument("--glb", action="store_true", help="also write OUT/<design>.glb: the assembled design as glTF, a node per link, metres")
    u.add_argument("--stl", action="store_true", help="also write OUT/<design>.stl: the assembled design as one mesh, metres")
    u.add_argument("--at", type=pairs(float, "JOINT=DEG"), metavar="JOINT=DEG,...",
                   help="the joint state the 3-D models show, degrees (default: every joint at 0)")
    common(u)
    u.set_defaults(func=cmd_urdf)

    t = sub.add_parser("torque", help="run a torque study (a study file, or any URDF)",
                       description="Run a torque study: a study file (e.g. studies/fig12.toml), or a design/URDF with a profile given by flags.")
    t.add_argument("study", nargs="?", metavar="STUDY.toml", help="study file; omit to describe the study with the flags below")
    t.add_argument("--urdf", help="any URDF file")
    t.add_argument("--design", help="a design file")
    t.add_argument("--example-robot-data", metavar="REL", help="a URDF in example-robot-data, path below robots/ (e.g. romeo_description/urdf/romeo.urdf)")
    t.add_argument("--joints", type=names, help="comma-separated joints to study; all others are locked")
    t.add_argument("--lock", type=pairs(float, "JOINT=DEG"), help="comma-separated JOINT=DEG values for locked joints (default: neutral)")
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
    t.add_argument("--readout-deg", type=numbers, help="comma-separated angles of the driven joint to read the torque at")
    t.add_argument("--json", metavar="OUT.json", help="write the result as JSON (SI)")
    t.add_argument("--figure", metavar="OUT.png", help="figure path (default: FIGURE_DIR/<study figure>)")
    t.add_argument("--figure-dir", help="folder for the figure (default: beside --json; none without --json or --figure)")
    common(t)
    t.set_defaults(func=cmd_torque)

    vw = sub.add_parser("view", help="a design in the web viewer on 127.0.0.1: joint sliders, frusta, the tilt load's CoM, motions with their torques",
                        description="Serve DESIGN.toml (a design or a URDF head) as an interactive 3-D view on 127.0.0.1 (viser): a slider per "
                                    "joint (degrees), the cameras' frusta, the tilt load's centre of mass and D, and motions played back with "
                                    "their joint torques (N·m, RNEA at the instant shown): the paper's Fig. 12 run, seed 002's Example 2 "
                                    "gaze shift and each --study. Prints the URL; Ctrl-C stops it (exit 130). A port in use or a design "
                                    "that does not validate: one line, exit 2.")
    vw.add_argument("design", metavar="DESIGN.toml")
    vw.add_argument("--port", type=int_in(0, 65535), default=8080, help="TCP port on 127.0.0.1 (default 8080; 0: any free port)")
    vw.add_argument("--study", action="append", metavar="STUDY.toml", help="also play this torque study's motion (kind = \"torque\"); repeatable")
    vw.add_argument("--camera", metavar="FILE.toml", help="a file whose [camera] gives the frusta's intrinsics (default: the paper's "
                                                           "640 x 480 px, f = 532 px)")
    common(vw)
    vw.set_defaults(func=cmd_view)

    tu = sub.add_parser("tune", help="tune the PID gains of a design's servos (a kind = \"pid\" study)",
                        description="Tune Kp, Ki, Kd of each servo against its model and load: the paper's procedure and an optimizer, "
                                    "both reported. Exit 1 when no gains meet the spec (the best ones are printed with their shortfall).")
    tu.add_argument("study", metavar="STUDY.toml")
    tu.add_argument("--json", metavar="OUT.json")
    tu.add_argument("--figure-dir", help="folder for the step and Bode figures (default: beside --json; none without it)")
    tu.add_argument("--no-figures", action="store_true", help="write the JSON only (e.g. the gains a team ships, studies/gains/)")
    common(tu)
    tu.set_defaults(func=cmd_tune)

    gz = sub.add_parser("gaze", help="the virtual rig: calibrate, match, gaze (a kind = \"gaze\" study), or calibrate from real "
                                     "images (a kind = \"calibration_images\" manifest), or on the head itself (--live, --track-shift); exit 1 when "
                                     "E_g misses 3 px",
                        description="Build the design's virtual binocular rig with the study's [errors], calibrate its camera poses "
                                    "(Sec. 4.1) and servo zeros (Sec. 4.2), measure template matching under viewpoint change "
                                    "(Sec. 6.2.3) and run the cooperative gaze (Sec. 6.2.4) through the servo simulation. "
                                    "Exit 1 when the mean gaze error over the trials (gaze.trials; the paper's six) is not under the paper's 3 px; exit 2 on bad input, a study whose every random scene is skipped included. "
                                    "Given a kind = \"calibration_images\" manifest (real images and the joint angles each was "
                                    "taken at), run the same calibration on those images and print the pose modules' adjustment "
                                    "and the servo zeros.")
    gz.add_argument("study", metavar="STUDY.toml", nargs="?", help="a gaze study, or a calibration_images manifest (not with --live)")
    gz.add_argument("--json", metavar="OUT.json")
    gz.add_argument("--figure-dir", help="folder for the views and errors figures (default: beside --json; none without it)")
    gz.add_argument("--no-figures", action="store_true")
    gz.add_argument("--scenes", type=int_in(1, 10000), help="random scenes after the trials, 1..10000 (default: the file's gaze.scenes)")
    gz.add_argument("--save-images", metavar="DIR", help="write the calibration images of the study's rig as built, and their "
                                                         "manifest (DIR/manifest.toml), as a real session would capture them; "
                                                         "nothing else is run")
    gz.add_argument("--not-adjusted", action="store_true", help="with --save-images: the ring images without adjusting the "
                                                                "pose modules first (adjusted_before_zero = false)")
    gz.add_argument("--live", action="store_true", help="gaze with the head on the bench: the cameras --left, --right and the servos "
                                                        "on --port (calibrated: headdesign calibrate --write-zeros, the modules "
                                                        "adjusted); prints E_g per step and the loop rate")
    for flag, kw in (("--port", {"help": "--live: the servos' bus"}),
                     ("--left", {"metavar": "SOURCE", "help": "--live: the left camera (device, stream URL, video, folder)"}),
                     ("--right", {"metavar": "SOURCE", "help": "--live: the right camera"}),
                     ("--design", {"metavar": "DESIGN.toml", "help": "--live: the head's design"}),
                     ("--model", {"metavar": "SERVO.toml", "help": "--live: the servos' model file"}),
                     ("--camera", {"metavar": "FILE.toml", "help": "--live: a file whose [camera] gives the intrinsics (a gaze study, a "
                                                                  "calibrate session's manifest; default: Sec. 6.1's)"}),
                     ("--bench", {"metavar": "URL", "help": "--live: the emulated bench's controls: put up --scenes random scenes "
                                                           "in turn, the head back at 0 before each"})):
        gz.add_argument(flag, **kw)
    gz.add_argument("--track-shift", action="store_true", help="stream seed 002's optimal gaze shift --from C --to D (the lookup "
                                                               "table's) and a straight-line saccade to the servos on --port; print "
                                                               "the tracking errors side by side and the false torsion's cost")
    gz.add_argument("--from", dest="shift_from", type=numbers, metavar="X,Y,Z", help="--track-shift: the start fixation point, "
                                                                                         "eye separations in seed 002's frame (x up, y "
                                                                                         "left eye to right, z forward; default 1,0.5,8)")
    gz.add_argument("--to", dest="shift_to", type=numbers, metavar="X,Y,Z", help="--track-shift: the target (default 2.4,-1.2,6.3)")
    gz.add_argument("--duration-s", type=float, default=0.5, help="--track-shift: the shift's duration, s (default 0.5)")
    gz.add_argument("--rate-hz", type=float, default=100.0, help="--track-shift: the command rate, Hz (default 100; the bus may give less)")
    gz.add_argument("--ids", type=pairs(int, "JOINT=ID"), help="--live: bus IDs (default left_pan=1,tilt=2,right_pan=3)")
    gz.add_argument("--baud", type=int, default=1_000_000, help="--live: the bus's baud rate")
    common(gz)
    gz.set_defaults(func=cmd_gaze)

    ca = sub.add_parser("calibrate", help="calibrate the head on the bench: the servos over the bus, both cameras (Sec. 4)",
                        description="Drive the servos through every pose of Sec. 4.1 and 4.2 (the virtual procedure's plan), "
                                    "grab both cameras once every servo reports it has stopped, record the positions the servos "
                                    "report with each image into a calibration_images session (-o: a manifest and the images, "
                                    "re-run offline by headdesign gaze SESSION/manifest.toml), calibrate, and print the pose "
                                    "modules' adjustment and the servo zeros. The head must be at its ideal initial position when "
                                    "asked (by hand, torque off, or on a jig). Exit 1 when the bus fails, a board or ring is not "
                                    "found, or the calibration's reprojection RMS is above 1 px; 2 on bad input; 130 on Ctrl-C "
                                    "(nothing written).")
    ca.add_argument("--port", required=True, help="the servos' bus (pyserial URL: /dev/ttyUSB0, a pty)")
    ca.add_argument("--left", required=True, metavar="SOURCE", help="the left camera: a device index, a stream URL, a video, a folder")
    ca.add_argument("--right", required=True, metavar="SOURCE", help="the right camera")
    ca.add_argument("--design", required=True, metavar="DESIGN.toml")
    ca.add_argument("--model", required=True, metavar="SERVO.toml", help="the servos' model file (encoder, register map)")
    ca.add_argument("-o", "--output", required=True, metavar="SESSION_DIR", help="a new folder for the session's manifest and images")
    ca.add_argument("--json", metavar="OUT.json", help="the calibration (the manifest route's JSON, with the bench's readings)")
    ca.add_argument("--camera", metavar="FILE.toml", help="a file whose [camera] table gives the intrinsics (a gaze study, a manifest; "
                                                          "default: Sec. 6.1's 640 x 480, f = 532 px)")
    ca.add_argument("--intrinsics", action="store_true", help="first fit the intrinsics and distortion from 15 board views per "
                                                              "camera (cv2.calibrateCamera), written into the manifest's [camera]")
    ca.add_argument("--write-zeros", action="store_true", help="write the estimated zeros into each servo's position_offset "
                                                               "(the export's transaction: journal, verify, lock)")
    ca.add_argument("--board-square-mm", type=float, default=15.0, help="the checkerboard's square (8 x 11 squares), mm")
    ca.add_argument("--bench", metavar="URL", help="the emulated bench's controls (servo emulate --cameras prints it); without "
                                                   "it calibrate asks at the terminal for each step")
    ca.add_argument("--ids", type=pairs(int, "JOINT=ID"), help="bus IDs, e.g. left_pan=1,tilt=2,right_pan=3 (the default)")
    ca.add_argument("--baud", type=int, default=1_000_000)
    ca.add_argument("--journal", metavar="FILE", help="with --write-zeros: the bus's journal (as export's)")
    common(ca)
    ca.set_defaults(func=cmd_calibrate)

    og = sub.add_parser("optimal-gaze", help="minimum-energy binocular gaze shifts (seed 002), the pyramid lookup table "
                                             "(a kind = \"optimal_gaze\" study); exit 1 when the BVP and the independent method disagree",
                        description="Solve each named gaze shift of the study as the boundary-value problem of Pontryagin's "
                                    "principle on LBIN (scipy's solve_bvp), check it by direct transcription in another chart, "
                                    "measure its linear approximation, build the pyramid lookup table over the working volume "
                                    "and map its gaze error. Exit 1 when the two methods disagree by more than 1e-6.")
    og.add_argument("study", metavar="STUDY.toml")
    og.add_argument("--json", metavar="OUT.json")
    og.add_argument("--figure-dir", help="folder for the shifts and error-map figures (default: beside --json; none without it)")
    og.add_argument("--no-figures", action="store_true")
    og.add_argument("--workers", type=positive_int, default=None, help="local processes for the table's BVP solves (default: one per CPU)")
    common(og)
    og.set_defaults(func=cmd_optimal_gaze)

    sv = sub.add_parser("servo", help="servo models and the bus: identify, synthetic logs, emulator, step recording")
    ssub = sv.add_subparsers(dest="servo_command", required=True, metavar="SERVO_COMMAND")
    si = ssub.add_parser("identify", help="fit a servo model to step-response logs",
                         description="Fit the servo model to closed-loop step logs (CSV: t_s, command_deg, position_deg[, current_A][, duty]; "
                                     "metadata lines '# kp = ...', '# ki', '# kd', '# load_inertia_kgm2', optional gravity).")
    si.add_argument("logs", nargs="+", metavar="LOG.csv")
    si.add_argument("--nominal", required=True, metavar="MODEL.toml", help="servo model file to start from and hold unidentifiable parameters at")
    si.add_argument("--holdout", nargs="*", metavar="LOG.csv", help="logs kept out of the fit, for validation (NRMSE)")
    si.add_argument("--json", metavar="OUT.json")
    si.add_argument("-o", "--output", metavar="MODEL.toml", help="write the identified model file")
    common(si)
    si.set_defaults(func=cmd_servo_identify)
    se = ssub.add_parser("emulate", help="a servo emulator on a pseudo-terminal (prints its path)")
    se.add_argument("--pty", action="store_true", help="serve on a new pseudo-terminal (the only transport)")
    se.add_argument("--model", required=True, metavar="MODEL.toml", help="servo model file (it names its register map)")
    se.add_argument("--design", required=True, metavar="DESIGN.toml", help="the loads the emulated servos carry")
    se.add_argument("--ids", type=pairs(int, "JOINT=ID"), help="joint=ID pairs (default left_pan=1,tilt=2,right_pan=3)")
    se.add_argument("--truth-scale", type=pairs(float, "NAME=FACTOR"), help="hidden parameters: name=factor pairs applied to the model")
    se.add_argument("--faults", type=pairs(float, "NAME=VALUE"), help="drop=0.1,corrupt=0.05,bad_checksum=...,late=...,late_s=...,reset_mid_write=...,collision=...,"
                         "twin_bits=...,lost=... (probabilities per request; twin_bits: two bit errors the checksum cannot see; "
                         "lost: a request that never reaches the servo)")
    se.add_argument("--duplicate-id", type=int, metavar="ID", help="a second device answering at this servo's ID (a wiring mistake)")
    se.add_argument("--cameras", metavar="GAZE_STUDY.toml",
                    help="also the gaze study's two cameras as built (its [errors]: pose errors and servo zeros the encoders do "
                         "not see), served as MJPEG over HTTP on 127.0.0.1 and rendered at the servos' true angles when each frame "
                         "is taken; their URLs are printed after the pty's path")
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
    sr.add_argument("--model", required=True, metavar="MODEL.toml", help="the servo's model file (it names its register map)")
    sr.add_argument("--design", required=True, metavar="DESIGN.toml")
    sr.add_argument("--joint", default="tilt", help="the joint the servo drives (its load goes into the log)")
    sr.add_argument("--register-map", metavar="MAP.toml", help="register map (default: the one the model file names)")
    sr.add_argument("--baud", type=int, default=1_000_000)
    sr.add_argument("--virtual-dt-s", type=float, default=0.0, help="the emulator's virtual clock step (emulate --virtual-dt-s)")
    sr.add_argument("-o", "--output", required=True)
    common(sr)
    sr.set_defaults(func=cmd_servo_record)

    sv_r = ssub.add_parser("recover", help="complete an interrupted export from its journal",
                           description="Find the servos an interrupted export (killed, Ctrl-C, the port gone) left in doubt, "
                                       "from the bus's journal, and write their configuration again, verified. Exit 1 if any stays in doubt.")
    sv_r.add_argument("--port", required=True)
    sv_r.add_argument("--journal", metavar="FILE", help="the bus's journal (default: the one export keeps for this port)")
    common(sv_r)
    sv_r.set_defaults(func=cmd_servo_recover)

    sl = ssub.add_parser("logs", help="synthetic step logs from a known model (for testing identification)")
    sl.add_argument("--model", required=True, metavar="MODEL.toml")
    sl.add_argument("--design", required=True, metavar="DESIGN.toml")
    sl.add_argument("--joint", default="tilt")
    sl.add_argument("--gains", type=numbers, default="40,5,0.5", help="Kp,Ki,Kd in SI (duty/rad, duty/(rad·s), duty·s/rad)")
    sl.add_argument("--amplitudes-deg", type=numbers, default="0.2,1,3,10,30")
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
    ex.add_argument("--ids", type=pairs(int, "JOINT=ID"), help="bus IDs, e.g. left_pan=1,tilt=2,right_pan=3 (the default)")
    ex.add_argument("--baud", type=int, default=1_000_000)
    ex.add_argument("--port", help="also write the configuration to the servos on this port (pyserial URL: /dev/ttyUSB0, a pty, loop://)")
    ex.add_argument("--journal", metavar="FILE", help="the bus's journal (default: ~/.local/state/headdesign/bus-<port>.journal.json)")
    common(ex)
    ex.set_defaults(func=cmd_export)

    def pipeline_workers(sp):
        sp.add_argument("--workers", type=positive_int, default=None,
                        help="studies run at once, each in its own process (default: one per CPU; 1 runs them in this process)")

    def scale_out(sp):
        sp.add_argument("--workers", type=positive_int, default=None, help="local worker processes (default: one per CPU; 1 runs in this process)")
        sp.add_argument("--scheduler", type=scheduler_address, metavar="tcp://HOST:PORT", help="run the chunks on this Dask scheduler instead (needs headdesign[dask])")

    ev = sub.add_parser("envelope", help="check designs against their requirements (Monte Carlo over tolerances); exit 1 on a failure",
                        description="Evaluate every design of an envelope file against its named requirements, over its motion set and "
                                    "Monte Carlo manufacturing tolerances. Prints a table; exit 0 when all pass, 1 when any fails, 2 on bad input.",
                        epilog=_REQUIREMENTS_EPILOG, formatter_class=_RequirementsHelp)
    ev.add_argument("envelope", metavar="ENVELOPE.toml")
    ev.add_argument("--junit", metavar="OUT.xml", help="write JUnit XML: a test case per requirement")
    ev.add_argument("--json", metavar="OUT.json", help="write the results as JSON (SI)")
    ev.add_argument("--glb", metavar="DIR", help="also write DIR/<design>_worst_clearance.glb: the placement sample with the smallest "
                                                 "clearance along the motions, at that instant, a node per part (metres), its "
                                                 "nearest points as a segment; for a look at what fails")
    ev.add_argument("--samples", type=non_negative_int, help="Monte Carlo samples besides the nominal design (default: the file's tolerances.samples)")
    scale_out(ev)
    common(ev)
    ev.set_defaults(func=cmd_envelope)

    sw = sub.add_parser("sweep", help="sweep design parameters: torques and servo feasibility per point (regressor-batched)",
                        description="Sweep design parameters over a grid; write its table (Parquet or CSV, one row per point and servo choice; "
                                    "streamed as the grid runs) and a figure.")
    sw.add_argument("sweep", metavar="SWEEP.toml")
    sw.add_argument("-o", "--output", metavar="OUT.parquet", help="table path, .parquet or .csv (or give --report: REPORT/data/<table of the file>)")
    sw.add_argument("--figure", metavar="OUT.png", help="figure path (default: beside the table, or REPORT/figures/<figure of the file>)")
    sw.add_argument("--report", help="a report folder for the outputs (data/ and figures/), e.g. report")
    sw.add_argument("--json", metavar="OUT.json", help="write a summary as JSON")
    scale_out(sw)
    common(sw)
    sw.set_defaults(func=cmd_sweep)

    where = ("default: the studies/ folder of the current folder or the nearest folder above it; the outputs go beside it "
             "(report/, urdf/)")
    r = sub.add_parser("report", help="run every study and rebuild the report", description="Run every study in STUDIES and rebuild REPORT/README.md and its figures.",
                       epilog=where)
    r.add_argument("--studies", help="the studies folder (default: see below)")
    r.add_argument("--report", help="the report folder (default: report/ beside the studies folder)")
    r.add_argument("--check", action="store_true", help="regenerate the report in a temporary folder and compare it with REPORT/README.md "
                                                        "(the same words, the numbers to their printed digits): exit 1 and the "
                                                        "differences when they differ; nothing is written")
    pipeline_workers(r)
    common(r)
    r.set_defaults(func=cmd_report)

    rn = sub.add_parser("run", help="the main job: regenerate urdf/, run every study, rebuild report/",
                        description="The main job: regenerate the URDFs of studies/designs, run every study in studies/, rebuild report/.",
                        epilog=where)
    rn.add_argument("--studies", help="the studies folder (default: see below)")
    rn.add_argument("--report", help="the report folder (default: report/ beside the studies folder)")
    rn.add_argument("--urdf-dir", help="the URDF folder (default: urdf/ beside the studies folder)")
    pipeline_workers(rn)
    common(rn)
    rn.set_defaults(func=cmd_run)
    return p


def main(argv=None) -> int:
    """Run one command; its exit code. Ctrl-C and SIGTERM end it in one line and exit 130
    (:func:`headdesign._signals.run`, which the console script enters before importing this)."""
    from .._signals import run

    return run(lambda: _main(argv))


def _main(argv) -> int:
    import matplotlib

    matplotlib.use("Agg")
    try:
        args = build_parser().parse_args(argv)
    except FlagError as e:
        print(f"headdesign: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        refuse_outputs_onto_inputs(args)
        return args.func(args)
    except InputError as e:
        msg = one_line(e).replace("<memory>: ", "command line: ", 1) if e.file == "<memory>" else one_line(e)
        print(f"headdesign: {msg}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:  # Ctrl-C: every output is written whole or not at all (atomic renames)
        print(INTERRUPTED, file=sys.stderr)
        return EXIT_INTERRUPTED
    except OSError as e:  # outputs and the files read say so themselves; this is what is left
        where = f"{e.filename}: " if e.filename else ""
        print(f"headdesign: {where}{e.strerror or e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    finally:
        from .._io import guard_inputs

        guard_inputs({})  # the next command in this process (a test's) reads its own inputs


if __name__ == "__main__":
    sys.exit(main())
