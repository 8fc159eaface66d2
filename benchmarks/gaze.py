"""Speed of the binocular interest point (Algorithm 1) on 640 x 480 pairs, one core, one run.

The same work done two ways on the same pairs: FT saliency of the left image, its argmax away
from a w_t // 2 border, and the band search (window rows y_l +/- 2 w_t, full width, step 1) of
the w_t template in the right image with the sub-pixel fit.

1. OpenCV path (what headdesign calls): ``cv2.GaussianBlur`` + ``cv2.cvtColor`` to Lab, then
   ``cv2.matchTemplate(TM_SQDIFF)`` on the band (:func:`headdesign.gaze.interest.interest_points`).
2. Plain numpy path: ``scipy.ndimage.gaussian_filter`` + ``skimage.color.rgb2lab``, then the MSE
   of every window by a numpy sliding window (``ft_saliency_numpy``, ``match_in_band_numpy``).

Pairs are scikit-image pictures (scaled to cover 640 x 480, centre crop) and the same picture
shifted by a sub-pixel disparity (``cv2.warpAffine``, bilinear). Prints pairs per second both
ways, their ratio (target: >= 60 pairs/s for the OpenCV path) and how far the two paths' points
are apart.

Then the live gaze loop's own work per step (``headdesign gaze --live``,
:func:`headdesign.gaze.cooperative.gaze_loop`), on a 640 x 480 pair rendered from the BBCPD's
rig (a random scene of the bench): the first step (Algorithm 1 with its checks, triangulation,
the aim solve) and a re-detection step (the template tracked warped and plain, the right match
refined, the visual servo's increments); steps per second of each and of a typical gaze (one
first step, two re-detections) against the target of 30 frames per second — the servos' moving
and the frames' transport are not in it (the live command prints those).
Usage: python benchmarks/gaze.py [--w-t 30] [--seconds 3] [--quick]
"""

from __future__ import annotations

import os

# One core: no OpenMP/BLAS worker threads for numpy/scipy (set before they are imported).
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import math  # noqa: E402
import time  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402

import sys  # noqa: E402
from pathlib import Path  # noqa: E402

from headdesign.gaze.interest import ft_saliency, interest_points  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _references import ft_saliency_numpy, match_in_band_numpy  # noqa: E402  (not shipped: the benchmark's own)

IMAGES = ("astronaut", "coffee", "chelsea", "rocket")
SHIFTS_PX = ((-17.3, 0.4), (-8.6, -0.7), (-25.2, 1.3), (-12.5, -0.2))  # (dx, dy): disparity, small row error


def build_pairs(size=(640, 480)):
    """``(left, right, (dx, dy))`` 640 x 480 uint8 RGB pairs, right = left shifted by (dx, dy)."""
    import skimage.data

    w, h = size
    out = []
    for name, (dx, dy) in zip(IMAGES, SHIFTS_PX):
        img = getattr(skimage.data, name)()[:, :, :3]
        s = max(w / img.shape[1], h / img.shape[0])
        img = cv2.resize(img, (max(w, round(img.shape[1] * s)), max(h, round(img.shape[0] * s))), interpolation=cv2.INTER_CUBIC)
        oy, ox = (img.shape[0] - h) // 2, (img.shape[1] - w) // 2
        left = np.ascontiguousarray(img[oy:oy + h, ox:ox + w])
        right = cv2.warpAffine(left, np.float32([[1, 0, dx], [0, 1, dy]]), (w, h), flags=cv2.INTER_LINEAR,
                               borderMode=cv2.BORDER_REFLECT_101)
        out.append((left, right, (dx, dy)))
    return out


def numpy_interest_points(left, right, w_t):
    """The numpy path: FT saliency argmax away from a w_t // 2 border, band MSE search, sub-pixel."""
    s = ft_saliency_numpy(left)
    b = w_t // 2
    inner = s[b:s.shape[0] - b, b:s.shape[1] - b]
    iy, ix = np.unravel_index(int(np.argmax(inner)), inner.shape)
    p_l = (float(ix + b), float(iy + b))
    x, y, mse = match_in_band_numpy(left, right, p_l, w_t, subpixel=True, band=2.0)
    return p_l, (x, y), mse


def rate(fn, pairs, seconds: float, min_calls: int = 2):
    """Pairs per second of ``fn(left, right)`` cycling over ``pairs`` for about ``seconds``."""
    fn(*pairs[0][:2])  # warm-up (imports, OpenCV's first-call setup)
    n = 0
    t0 = time.perf_counter()
    while True:
        left, right, _ = pairs[n % len(pairs)]
        fn(left, right)
        n += 1
        dt = time.perf_counter() - t0
        if n >= min_calls and dt >= seconds:
            return n / dt, n


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--w-t", type=int, default=30, help="template width, px (the paper's 30)")
    ap.add_argument("--seconds", type=float, default=3.0, help="time spent on each path, s")
    ap.add_argument("--quick", action="store_true", help="0.5 s per path")
    args = ap.parse_args(argv)
    seconds = 0.5 if args.quick else args.seconds
    cv2.setNumThreads(1)
    pairs = build_pairs()

    w_t = args.w_t
    cv_rate, n_cv = rate(lambda a, b: interest_points(a, b, w_t=w_t, subpixel=True), pairs, seconds)
    np_rate, n_np = rate(lambda a, b: numpy_interest_points(a, b, w_t), pairs, seconds)

    print(f"640 x 480 pairs, w_t = {w_t} px, band y_l +/- 2 w_t, sub-pixel; one core (cv2.setNumThreads(1), "
          f"OMP_NUM_THREADS={os.environ['OMP_NUM_THREADS']})")
    print(f"OpenCV path (GaussianBlur, cvtColor Lab, matchTemplate) : {cv_rate:8.1f} pairs/s  ({n_cv} pairs; target >= 60)")
    print(f"numpy path (gaussian_filter, rgb2lab, sliding-window MSE): {np_rate:8.2f} pairs/s  ({n_np} pairs)")
    print(f"ratio OpenCV / numpy                                     : {cv_rate / np_rate:8.0f}x")
    print("agreement of the two paths on each pair (the FT maximum is flat: OpenCV's float Lab, within a few "
          "tenths of a Lab unit of scikit-image's, can pick another pixel of nearly the same saliency):")
    for left, right, (dx, dy) in pairs:
        ip = interest_points(left, right, w_t=w_t)
        p_l, p_r, _ = numpy_interest_points(left, right, w_t)
        s_cv, s_np = ft_saliency(left), ft_saliency_numpy(left)
        same = match_in_band_numpy(left, right, ip.p_l, w_t, subpixel=True, band=2.0)
        err_cv = math.hypot(ip.p_r[0] - ip.p_l[0] - dx, ip.p_r[1] - ip.p_l[1] - dy)
        err_np = math.hypot(p_r[0] - p_l[0] - dx, p_r[1] - p_l[1] - dy)
        print(f"  shift ({dx:+6.2f}, {dy:+5.2f}) px | p_l OpenCV {ip.p_l}, numpy {p_l}; numpy saliency there "
              f"{s_np[int(ip.p_l[1]), int(ip.p_l[0])]:.2f} vs {s_np[int(p_l[1]), int(p_l[0])]:.2f} "
              f"(max |map difference| {np.abs(s_cv - s_np).max():.2f}) | |p_r - p_l - shift| OpenCV {err_cv:.3f} px, "
              f"numpy {err_np:.3f} px | same p_l: p_r differ by "
              f"{math.hypot(ip.p_r[0] - same[0], ip.p_r[1] - same[1]):.1e} px")
    loop_rates(seconds)
    return 0


def loop_rates(seconds: float) -> None:
    """The live loop's steps per second (see the module docstring), printed."""
    from headdesign.checks import load_study
    from headdesign.design import load_design
    from headdesign.dynamics import build_head_model
    from headdesign.gaze import cooperative as G
    from headdesign.gaze import scene as S
    from headdesign.gaze.rig import Rig
    from headdesign.gaze.study import eye_point, random_scene

    root = Path(__file__).resolve().parents[1]
    study = load_study(root / "studies" / "gaze.toml")
    rig = Rig(build_head_model(load_design(study.design)), study.intrinsics)
    rng = np.random.default_rng(7)
    planes = random_scene(rng, eye_point(rig), study.depth_m, 0)
    q0 = np.zeros(3)
    img = {s: S.render(planes, rig.intrinsics, *rig.world_to_camera(s, q0), noise_std=1.0, rng=rng) for s in ("left", "right")}
    w_t = study.gaze_template_px

    def first():
        p_l, p_r = G.interest_point(img["left"], img["right"], w_t, G.epipolar_check(rig, q0))
        return G.aim(rig, G.triangulate(rig, q0, p_l, p_r), q0), p_l

    cmd, p_l = first()
    after = {s: S.render(planes, rig.intrinsics, *rig.world_to_camera(s, cmd), noise_std=1.0, rng=rng) for s in ("left", "right")}
    def redetect():
        new_l, new_r = G.redetect(rig, img["left"], p_l, q0, cmd, after, w_t)
        return cmd + G.exact_far(new_l, new_r, rig.intrinsics, rig.joint_signs)

    def per_second(fn):
        fn()
        n, t0 = 0, time.perf_counter()
        while (dt := time.perf_counter() - t0) < seconds or n < 2:
            fn()
            n += 1
        return n / dt

    a, b = per_second(first), per_second(redetect)
    typical = 3 / (1 / a + 2 / b)
    print(f"live gaze loop, {rig.intrinsics.width_px} x {rig.intrinsics.height_px}, w_t = {w_t} px, one core: first step "
          f"{a:6.1f} steps/s, re-detection step {b:6.1f} steps/s; a typical gaze (1 + 2 steps) {typical:6.1f} steps/s = "
          f"{typical / 30:.2f} x the 30 frames/s target")


if __name__ == "__main__":
    raise SystemExit(main())
