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
are apart. Usage: python benchmarks/gaze.py [--w-t 30] [--seconds 3] [--quick]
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
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
