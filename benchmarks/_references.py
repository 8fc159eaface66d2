"""Plain numpy/scipy/scikit-image versions of :func:`headdesign.gaze.interest.ft_saliency` and
:func:`~headdesign.gaze.interest.match_in_band`, which the package does not ship: this benchmark
times them against the OpenCV path the package uses. (The tests check the package against
independent truths instead: Eq. 15 written out with scikit-image, the drawn shift,
``phase_cross_correlation``.)"""

from __future__ import annotations

import math

import numpy as np

from headdesign.gaze import interest as I


def ft_saliency_numpy(image, sigma_px: float = I.DEFAULT_SIGMA_PX) -> np.ndarray:
    """:func:`headdesign.gaze.interest.ft_saliency` with scipy and scikit-image: the reference for tests and benchmark.

    ``scipy.ndimage.gaussian_filter`` (mode ``"mirror"``, OpenCV's ``BORDER_REFLECT_101``, the
    same ``ceil(3 sigma)`` radius) then ``skimage.color.rgb2lab`` (D65, 2 deg observer), in
    float64. Agrees with :func:`headdesign.gaze.interest.ft_saliency` to the accuracy of OpenCV's float Lab
    (a few tenths of a Lab unit).

    Args:
        image: ``H x W x 3`` uint8 RGB, or ``H x W`` uint8 grey.
        sigma_px: Standard deviation of the smoothing Gaussian, in px; 0 for no smoothing.

    Returns:
        ``H x W`` float32 saliency, in Lab units.
    """
    from scipy.ndimage import gaussian_filter
    from skimage.color import rgb2lab

    a = I._check_image(image, "image")
    s = I._check_sigma(sigma_px)
    rgb = a.astype(np.float64) / 255.0
    if rgb.ndim == 2:
        rgb = np.repeat(rgb[:, :, None], 3, axis=2)
    if s > 0.0:
        rgb = gaussian_filter(rgb, sigma=(s, s, 0.0), mode="mirror", radius=(math.ceil(3.0 * s), math.ceil(3.0 * s), 0))
    lab = rgb2lab(rgb)
    d = lab - lab.reshape(-1, 3).mean(axis=0)
    return np.sqrt(np.sum(d * d, axis=2)).astype(np.float32)


def _grey_numpy(image) -> np.ndarray:
    f = image.astype(np.float64)
    return f @ np.asarray(I._GREY_WEIGHTS) if f.ndim == 3 else f


def match_in_band_numpy(left, right, p_l, w_t: int, subpixel: bool = True,
                        band: float | None = 2.0) -> tuple[float, float, float]:
    """:func:`headdesign.gaze.interest.match_in_band` (``method="mse"``) as a plain numpy sliding window: the reference.

    Every window of the band (``numpy.lib.stride_tricks.sliding_window_view``) is differenced
    with the template and its squared differences averaged, in float64, one row of windows at a
    time. Same search, grey conversion, centre convention and sub-pixel fit as
    :func:`headdesign.gaze.interest.match_in_band`; about a hundred times slower. For tests and the benchmark.

    Returns:
        ``(x, y, mse)`` as :func:`headdesign.gaze.interest.match_in_band`.
    """
    from numpy.lib.stride_tricks import sliding_window_view

    left = I._check_image(left, "left")
    right = I._check_image(right, "right")
    search = I._search_geometry(left.shape, right.shape, p_l, w_t, band)
    w_t = int(w_t)
    tmpl = _grey_numpy(left[search.y0:search.y0 + w_t, search.x0:search.x0 + w_t])
    strip = _grey_numpy(right[search.ys_min:search.ys_max + w_t])
    windows = sliding_window_view(strip, (w_t, w_t))  # (rows, cols, w_t, w_t), a view
    cost = np.empty(windows.shape[:2])
    for i in range(windows.shape[0]):
        diff = windows[i] - tmpl
        cost[i] = np.mean(diff * diff, axis=(1, 2))
    return I._locate(cost, search, subpixel)
