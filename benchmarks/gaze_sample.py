"""Speed of one gaze-budget Monte Carlo sample (:func:`headdesign.gaze.budget.run_sample`), one
core, and of the renderer (:func:`headdesign.gaze.scene.render`) alone.

The job is the envelope check's nominal one (``headdesign/checks/envelope.py``
``_gaze_requirement``): the first design of ``studies/envelope.toml`` (the BBCPD) with its
shipped gains, its ``[requirements.gaze_error]`` (calibrated, ``trials`` gazes), the tolerances
zeroed, seed ``tolerances.seed * 100_003``. The renders: the calibration board at q = 0, the
rings, a random gaze scene (with and without the sensor noise) and the three composited by
depth, each on the rig as designed; and once each the renderer's other paths (occlusion, planes
behind the camera, no supersampling, distortion and blur).

Prints the seconds of ``run_sample`` and the mean seconds of one ``render`` call (wall clock,
and CPU time: on a shared machine the CPU seconds are the steadier).

``--save PATH``: write ``run_sample``'s dict to PATH (JSON) and the rendered images beside it
(PATH with ``.npz``), to compare a later run against. ``--compare PATH``: print the largest
difference of ``gaze_error_rad`` and ``E_g_px`` from the saved dict, and of the images (grey
levels, and how many pixels differ).

``--mc K``: time the budget's Monte Carlo sample K (the file's tolerances) instead of the nominal.

Usage: python benchmarks/gaze_sample.py [--save /tmp/gaze_sample_before.json]
       [--compare /tmp/gaze_sample_before.json] [--render-only] [--repeat 5] [--mc K]
"""

from __future__ import annotations

import os

# One core: no OpenMP/BLAS worker threads (set before numpy and OpenCV are imported).
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import time  # noqa: E402
from dataclasses import replace  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
STUDY = ROOT / "studies" / "envelope.toml"


def nominal_job(mc: int | None = None):
    """The envelope check's nominal gaze-budget job and its seed, as ``_gaze_requirement`` builds
    them; with ``mc``, its Monte Carlo sample ``mc`` instead (the file's tolerances)."""
    from headdesign.checks import load_study
    from headdesign.gaze.budget import BudgetJob, GazeTolerances
    from headdesign.design import load_design
    from headdesign.servo import shipped_gains

    study = load_study(STUDY)
    entry = next(iter(study.designs.values()))
    design = load_design(entry.file)
    req = next(r for r in study.requirements if r.name == "gaze_error")
    g = req.gaze
    gains = shipped_gains(entry.tuning)
    tol = study.tolerances
    job = BudgetJob(str(entry.file), gains, GazeTolerances(tol.camera_rotation_rad, tol.camera_offset_m, tol.servo_zero_rad),
                    g["calibrated"], g["trials"], design.layout.calibration_distance_m)
    if mc is not None:
        return job, (tol.seed + 1) * 100_003 + mc
    return replace(job, tolerances=GazeTolerances(0.0, 0.0, 0.0)), tol.seed * 100_003


def render_cases(job):
    """``[(name, planes, intrinsics, R_cw, t_cw, kwargs)]``: what a sample renders, on the design's rig."""
    from headdesign.gaze import calibrate as C
    from headdesign.gaze import scene as S
    from headdesign.gaze.budget import _head
    from headdesign.gaze.rig import Rig
    from headdesign.gaze.study import eye_point, random_scene

    rig = Rig(_head(job.design_file))
    board = C.Board()
    out = []
    for side in ("left", "right"):
        pose = rig.world_to_camera(side, np.zeros(3))
        out.append((f"board_{side}", [board.plane(C._in_view(rig, side, board.distance_m))], rig.intrinsics, *pose, {}))
        out.append((f"rings_{side}", C.ring_planes(rig, job.calibration_distance_m), rig.intrinsics, *pose, {}))
        scene = random_scene(np.random.default_rng(3), eye_point(rig), (0.8, 3.0), 3)
        out.append((f"scene_{side}", scene, rig.intrinsics, *pose, {}))
        out.append((f"scene_noise_{side}", scene, rig.intrinsics, *pose, {"noise_std": 1.0, "rng": np.random.default_rng(5)}))
        # depth compositing: the board before the scene, the rings before both
        both = scene + [board.plane(C._in_view(rig, side, 0.6))] + C.ring_planes(rig, 0.3)
        out.append((f"composite_{side}", both, rig.intrinsics, *pose, {}))
    # the renderer's other paths, once: nearest plane first (occlusion by depth), a plane partly
    # behind the camera, one wholly behind it, no supersampling, distortion and blur
    pose = rig.world_to_camera("left", np.zeros(3))
    eye = eye_point(rig)
    out.append(("composite_reversed", both[::-1], rig.intrinsics, *pose, {}))
    through = S.facing_plane(S.checkerboard(), eye + np.array([0.02, 0.0, 0.0]), 3.0, facing=(-0.2, -1.0, 0.0))
    behind = S.facing_plane(S.ring_texture(), eye - np.array([1.0, 0.0, 0.0]), 0.5)
    out.append(("partly_behind", [behind, through] + scene, rig.intrinsics, *pose, {}))
    out.append(("no_supersampling", scene, rig.intrinsics, *pose, {"supersample": 1, "noise_std": 1.0, "rng": np.random.default_rng(5)}))
    distorted = replace(rig.intrinsics, distortion=(-0.2, 0.05, 0.001, -0.001))
    out.append(("distorted_blurred", both, distorted, *pose, {"blur_px": 1.2}))
    return out


def run_renders(cases, repeat: int):
    """(images {name: uint8}, mean seconds per call: wall clock, CPU)."""
    from headdesign.gaze.scene import render

    images, t, cpu = {}, 0.0, 0.0
    n = 0
    for name, planes, K, R, tv, kw in cases:
        for r in range(repeat):
            kw_r = dict(kw)
            if "rng" in kw_r:
                kw_r["rng"] = np.random.default_rng(5)
            t0, c0 = time.perf_counter(), time.process_time()
            img = render(planes, K, R, tv, **kw_r)
            t += time.perf_counter() - t0
            cpu += time.process_time() - c0
            n += 1
        images[name] = img
    return images, t / n, cpu / n


def _jsonable(d):
    return {k: (v if not isinstance(v, float) or math.isfinite(v) else str(v)) for k, v in d.items()}


def _floats(v):
    return np.array([float(x) for x in np.atleast_1d(v)], float)


def compare(path: Path, sample: dict | None, images: dict):
    if sample is not None:
        before = json.loads(path.read_text())
        for key in ("gaze_error_rad", "E_g_px"):
            a, b = _floats(before[key]), _floats(sample[key])
            if a.shape != b.shape:
                print(f"{key}: lengths differ ({a.size} before, {b.size} now)")
            else:
                print(f"{key}: max |now - before| = {float(np.max(np.abs(a - b))) if a.size else 0.0:.3e}"
                      f" (identical: {bool(np.array_equal(a, b))})")
    npz = path.with_suffix(".npz")
    if npz.exists():
        old = np.load(npz)
        for name, img in images.items():
            if name not in old:
                print(f"render {name}: not among the saved renders")
                continue
            d = np.abs(old[name].astype(int) - img.astype(int))
            print(f"render {name}: max |diff| = {int(d.max())} grey levels, {int(np.count_nonzero(d))} of {d.size} values differ")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--save", type=Path, help="write run_sample's dict here (JSON) and the renders beside it (.npz)")
    ap.add_argument("--compare", type=Path, help="compare with a dict (and renders) written by --save")
    ap.add_argument("--render-only", action="store_true", help="time render only")
    ap.add_argument("--repeat", type=int, default=5, help="render calls per case")
    ap.add_argument("--mc", type=int, metavar="K", help="run the budget's Monte Carlo sample K (the file's tolerances), not the nominal")
    a = ap.parse_args()

    from headdesign.gaze.budget import _head, run_sample

    job, seed = nominal_job(a.mc)
    _head(job.design_file)  # the model, built once per process (a worker's reuse): not timed
    from headdesign.gaze.scene import SCENE_IMAGES, natural_image

    for name in SCENE_IMAGES:  # scikit-image's modules imported, its files read once: not timed either
        natural_image(name)
    cases = render_cases(job)
    run_renders(cases, 1)  # warm-up (imports, skimage textures)
    images, t_render, cpu_render = run_renders(cases, a.repeat)
    print(f"render: {t_render:.4f} s per call, {cpu_render:.4f} s CPU ({len(cases)} cases x {a.repeat})")
    sample = None
    if not a.render_only:
        t0, c0 = time.perf_counter(), time.process_time()
        sample = run_sample(job, seed)
        t_sample, cpu_sample = time.perf_counter() - t0, time.process_time() - c0
        print(f"run_sample ({'nominal' if a.mc is None else f'Monte Carlo sample {a.mc}'}, calibrated={job.calibrated}, trials={job.trials}, seed={seed}): {t_sample:.2f} s, "
              f"{cpu_sample:.2f} s CPU")
        print(f"  gaze_error_rad = {sample['gaze_error_rad']!r}, E_g_px = {sample['E_g_px']!r}")
    if a.save:
        if sample is not None:
            a.save.write_text(json.dumps(_jsonable(sample), indent=1))
        np.savez_compressed(a.save.with_suffix(".npz"), **images)
        print(f"saved {a.save} and {a.save.with_suffix('.npz')}")
    if a.compare:
        compare(a.compare, sample, images)


if __name__ == "__main__":
    main()
