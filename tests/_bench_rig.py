"""An emulated bench in this process: the three servos of the BBCPD on a pty (the shipped gains
in their registers), the gaze study's two cameras with errors the test chooses, served as MJPEG
streams, and the bench's controls — what ``headdesign servo emulate --cameras`` runs, with the
truth (the shafts, the cameras as built) in the test's hands."""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import replace
from types import SimpleNamespace

from conftest import STUDIES

IDS = {"left_pan": 1, "tilt": 2, "right_pan": 3}


def bench_errors(rotation_deg, offset_mm, zero_deg) -> dict:
    """A gaze study's ``[errors]`` from ``{side: [rx, ry, rz]}``, ``{side: [x, y, z]}``, ``{joint: deg}``."""
    out = {f"{s}_camera_rotation_deg": list(map(float, rotation_deg[s])) for s in ("left", "right")}
    out |= {f"{s}_camera_offset_mm": list(map(float, offset_mm[s])) for s in ("left", "right")}
    out["servo_zero_deg"] = {j: float(v) for j, v in zero_deg.items()}
    return out


@contextmanager
def emulated_bench(errors: dict, faults=None, intrinsics=None, noise_std: float = 1.0, fps: float = 30.0, seed: int = 3):
    from headdesign.checks import load_study
    from headdesign.design import load_design
    from headdesign.dynamics import build_head_model
    from headdesign.gaze.bench import VirtualBench
    from headdesign.gaze.stream import FrameStream
    from headdesign.servo import EmulatedServo, Emulator, PtyServer, compute_servo_load, load_register_map, load_servo_model
    from headdesign.servo.firmware import shipped_gains

    study = load_study(STUDIES / "gaze.toml")
    study = replace(study, errors=errors, noise_std=noise_std, **({"intrinsics": intrinsics} if intrinsics else {}))
    design = load_design(study.design)
    head = build_head_model(design)
    model_path = STUDIES / "servos" / "ht_s_4315.toml"
    model = load_servo_model(model_path)
    rmap = load_register_map(model.register_map)
    gains = shipped_gains(study.gains)
    servos = {j: EmulatedServo(i, rmap, model, compute_servo_load(head, j), gains=(gains[j][0].kp, gains[j][0].ki, gains[j][0].kd))
              for j, i in IDS.items()}
    bench = VirtualBench(study, servos, head, {j: design.drive_direction(j) for j in servos}, design.calibration_distance_m, seed)
    emulator = Emulator(list(servos.values()), faults)
    with PtyServer(emulator) as srv, FrameStream(bench.cameras(), controls=bench.controls(), fps=fps) as stream:
        base = stream.urls["left"].rsplit("/", 1)[0]
        yield SimpleNamespace(port=srv.path, urls=stream.urls, control=base, bench=bench, servos=servos, study=study,
                              design=design, design_path=study.design, model_path=model_path, model=model, emulator=emulator,
                              stream=stream, rmap=rmap)
