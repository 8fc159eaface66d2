"""Binocular interest points: frequency-tuned saliency and band-limited template matching.

Takes a left and a right camera image (``H x W x 3`` uint8 RGB, or ``H x W`` uint8 grey) and
gives the interest point of the leading (left) eye and its match in the right image, the
paper's Sec. 5.2 and Algorithm 1 (Qin et al. 2024):

1. :func:`ft_saliency` / :func:`salient_point`: frequency-tuned saliency (Achanta et al. 2009),
   :math:`S(p) = \\lVert I_\\mu - I(p) \\rVert_2` in Lab (Eq. 15); ``p_l`` is its argmax.
2. :func:`match_in_band`: a ``w_t x w_t`` template centred on ``p_l`` is slid over the right
   image with step 1 in a band of rows, scored by the mean square error; the best match is the
   *minimum* MSE (the paper's "maximum S" read as maximum similarity).
3. :func:`interest_points`: both steps, Algorithm 1 end to end.
4. :func:`matching_error`, :func:`homography_pairs`, :func:`matching_table`: the analogue of the
   paper's Table 3 (Sec. 6.2.3, Eq. 18) on scikit-image's shipped colour images warped by known
   plane-induced homographies of increasing viewpoint change (HPatches is not reachable here).

Conventions. Pixel coordinates are ``(x, y)`` in pixels, x to the right, y down, origin at the
centre of the top-left pixel (OpenCV's convention, so ``cv2.warpPerspective`` and
``cv2.perspectiveTransform`` agree with it). A template "centred" on the integer pixel
``(x, y)`` covers columns ``x - w_t // 2 .. x - w_t // 2 + w_t - 1`` (and the same rows); a
window whose top-left pixel is ``(x_s, y_s)`` is reported at ``(x_s + w_t // 2, y_s + w_t // 2)``,
the same offset back. The paper's ``x_s + 0.5 w_t`` is the window's geometric centre with the
origin at the top-left pixel's *corner*; with the origin at its centre that is
``x_s + (w_t - 1) / 2``, which for the paper's even ``w_t`` (30, 60) falls between pixels, half a
pixel before ``x_s + w_t // 2``. Using one offset both ways keeps the template's anchor pixel:
a right image shifted by ``(dx, dy)`` gives exactly ``p_l + (dx, dy)``.

Template matching is done on grey float32 images (ITU-R BT.601 luma,
``0.299 R + 0.587 G + 0.114 B`` on 0..255 grey levels): one channel is a third of the work, and
the paper's scenes are matched for position, not colour. MSE scores are in (grey level)^2.

Plain numpy/scipy/scikit-image references of the same steps (``ft_saliency_numpy``,
``match_in_band_numpy``) live with the tests, ``tests/_references.py``, where the tests and the
benchmark (``benchmarks/gaze.py``) take them: the OpenCV path is the one the package calls.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import cv2
import numpy as np

DEFAULT_SIGMA_PX = 1.0
"""Standard deviation of the smoothing Gaussian, in px. Achanta et al. smooth with the 5-tap
binomial kernel ``[1, 4, 6, 4, 1] / 16``, whose variance is exactly 1 px^2: a Gaussian of
sigma 1 px (sampled over +/- 3 sigma, 7 taps) is its continuous counterpart."""

MATCH_TOLERANCE_PX = 3.0
"""A match is correct when ``E_m`` (Eq. 18) is within 3 px: the paper's criterion (Sec. 6.2.3),
which allows for errors in the dataset's homographies."""

DEFAULT_IMAGES = ("astronaut", "coffee", "chelsea", "rocket", "immunohistochemistry", "hubble_deep_field")
"""Colour images shipped with scikit-image (``skimage.data``, no download) used for Table 3: names
of :data:`headdesign.gaze.scene.NATURAL_IMAGES`, the one list of the package's images."""

DEFAULT_VIEWPOINTS_DEG = (0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0, 35.0, 40.0, 50.0, 60.0)
"""Viewpoint changes of :func:`homography_pairs`, in deg."""

_GREY_WEIGHTS = (0.299, 0.587, 0.114)
_SUM_CHANNELS = np.ones((1, 3), np.float32)
_METHODS = ("mse", "opencv")


# --- input checks ------------------------------------------------------------------------------

def _check_image(image, name: str) -> np.ndarray:
    a = np.asarray(image)
    if a.dtype != np.uint8:
        raise ValueError(f"{name}: expected a uint8 image (0..255), got dtype {a.dtype}")
    if not (a.ndim == 2 or (a.ndim == 3 and a.shape[2] == 3)):
        raise ValueError(f"{name}: expected an H x W x 3 RGB or H x W grey image, got shape {a.shape}")
    if a.shape[0] < 1 or a.shape[1] < 1:
        raise ValueError(f"{name}: the image is empty, shape {a.shape}")
    return a


def _kernel_size(sigma_px: float) -> int:
    """Odd kernel width covering +/- 3 sigma (``ceil(3 sigma)`` taps each side)."""
    return 2 * math.ceil(3.0 * sigma_px) + 1


def _check_sigma(sigma_px: float) -> float:
    s = float(sigma_px)
    if not (math.isfinite(s) and s >= 0.0):
        raise ValueError(f"sigma_px must be a finite number >= 0 (0: no smoothing), got {sigma_px!r}")
    return s


# --- saliency ----------------------------------------------------------------------------------

def ft_saliency(image, sigma_px: float = DEFAULT_SIGMA_PX) -> np.ndarray:
    """Frequency-tuned saliency map (Achanta et al. 2009; the paper's Eq. 15).

    The image is smoothed with a Gaussian of ``sigma_px`` (``cv2.GaussianBlur``, 7 taps for the
    default 1 px, reflected border ``BORDER_REFLECT_101``), converted to CIE Lab (D65, L in
    0..100) by ``cv2.cvtColor`` on float32 RGB in [0, 1], and each pixel's saliency is its
    Euclidean distance to the mean Lab vector of the smoothed image,
    :math:`S(p) = \\lVert I_\\mu - I(p) \\rVert_2`. The smoothing is done in RGB before the
    conversion, as the paper's Sec. 5.2 orders it (Achanta's own code blurs the Lab planes; the
    two differ only at colour edges).

    Args:
        image: ``H x W x 3`` uint8 RGB, or ``H x W`` uint8 grey (taken as the RGB grey of that
            level: a = b = 0 in Lab, only L varies).
        sigma_px: Standard deviation of the smoothing Gaussian, in px; 0 for no smoothing.

    Returns:
        ``H x W`` float32 saliency, in Lab units (Delta E 1976).

    Raises:
        ValueError: The image is not uint8 RGB or grey, or ``sigma_px`` is negative.
    """
    a = _check_image(image, "image")
    s = _check_sigma(sigma_px)
    # One float32 buffer carries RGB, blurred RGB, Lab, then the squared differences (in place).
    buf = np.multiply(a, np.float32(1.0 / 255.0), dtype=np.float32)
    if buf.ndim == 2:
        buf = cv2.cvtColor(buf, cv2.COLOR_GRAY2RGB)
    if s > 0.0:
        k = _kernel_size(s)
        cv2.GaussianBlur(buf, (k, k), sigmaX=s, dst=buf, sigmaY=s, borderType=cv2.BORDER_REFLECT_101)
    cv2.cvtColor(buf, cv2.COLOR_RGB2Lab, dst=buf)
    mu = cv2.mean(buf)  # per-channel means of Lab, accumulated in double by OpenCV
    cv2.subtract(buf, mu, dst=buf)
    cv2.multiply(buf, buf, dst=buf)
    s2 = cv2.transform(buf, _SUM_CHANNELS)  # dL^2 + da^2 + db^2, one channel
    return cv2.sqrt(s2, dst=s2)


def _argmax_inside(saliency: np.ndarray, border_px: int) -> tuple[float, float]:
    b = int(border_px)
    if b < 0:
        raise ValueError(f"border_px must be >= 0, got {border_px!r}")
    h, w = saliency.shape
    if 2 * b >= h or 2 * b >= w:
        raise ValueError(f"border_px = {b} leaves no pixel of the {w} x {h} px image to choose from")
    inner = saliency[b:h - b, b:w - b]
    iy, ix = np.unravel_index(int(np.argmax(inner)), inner.shape)
    return float(ix + b), float(iy + b)


def salient_point(image, sigma_px: float = DEFAULT_SIGMA_PX, border_px: int = 0) -> tuple[float, float]:
    """The interest point of one image: the pixel of maximum frequency-tuned saliency.

    The point is a pixel (no sub-pixel refinement: Algorithm 1 cuts its template on the pixel
    grid). Ties go to the first pixel in row-major order (``numpy.argmax``).

    Args:
        image: ``H x W x 3`` uint8 RGB, or ``H x W`` uint8 grey.
        sigma_px: Standard deviation of the smoothing Gaussian, in px (see :func:`ft_saliency`).
        border_px: Pixels closer than this to an image edge are not candidates; pass
            ``w_t // 2`` so that a ``w_t x w_t`` template centred on the point fits.

    Returns:
        ``(x, y)`` in px, x right, y down, origin at the top-left pixel's centre (integral values).

    Raises:
        ValueError: Bad image, or a border that leaves no candidate pixel.
    """
    return _argmax_inside(ft_saliency(image, sigma_px), border_px)


# --- template matching -------------------------------------------------------------------------

@dataclass(frozen=True)
class _Search:
    """Where Algorithm 1 cuts the template and which window positions it scores."""

    x0: int  # template's top-left pixel in the left image
    y0: int
    ys_min: int  # rows of window top-left pixels searched, inclusive
    ys_max: int  # (window columns: all, 0 .. W - w_t)
    half: int  # w_t // 2: from a window's top-left pixel to its centre pixel


def _search_geometry(left_shape, right_shape, p_l, w_t, band) -> _Search:
    if isinstance(w_t, bool) or not isinstance(w_t, (int, np.integer)) or w_t < 1:
        raise ValueError(f"w_t must be a positive integer number of pixels, got {w_t!r}")
    w_t = int(w_t)
    h_l, w_l = left_shape[:2]
    h_r, w_r = right_shape[:2]
    if h_l != h_r:
        raise ValueError(f"left and right images differ in height ({h_l} px vs {h_r} px): Algorithm 1 "
                         "needs the two cameras' images of the same size in rows")
    p = np.asarray(p_l, dtype=float).ravel()
    if p.size != 2 or not np.all(np.isfinite(p)):
        raise ValueError(f"p_l must be a finite (x, y) pixel position, got {p_l!r}")
    x_l, y_l = int(round(p[0])), int(round(p[1]))
    half = w_t // 2
    x0, y0 = x_l - half, y_l - half
    if x0 < 0 or y0 < 0 or x0 + w_t > w_l or y0 + w_t > h_l:
        raise ValueError(f"template does not fit: a {w_t} x {w_t} px template centred on p_l = ({x_l}, {y_l}) "
                         f"runs off the {w_l} x {h_l} px left image (p_l must be at least {half} px from the "
                         f"left/top and {w_t - half - 1} px from the right/bottom edge)")
    if w_r < w_t or h_r < w_t:
        raise ValueError(f"template does not fit: the {w_r} x {h_r} px right image is smaller than the "
                         f"{w_t} x {w_t} px template")
    if band is None:
        ys_min, ys_max = 0, h_r - w_t
    else:
        b = float(band)
        if not (math.isfinite(b) and b >= 0.0):
            raise ValueError(f"band must be a finite number of template widths >= 0, or None, got {band!r}")
        ys_min = max(0, math.ceil(y_l - b * w_t - 1e-9))
        ys_max = min(h_r - w_t, math.floor(y_l + b * w_t + 1e-9))
        if ys_min > ys_max:
            raise ValueError(f"the search band is empty: window rows {y_l - b * w_t:g}..{y_l + b * w_t:g} "
                             f"leave no {w_t} px window inside the {h_r} px high right image")
    return _Search(x0, y0, ys_min, ys_max, half)


def _grey(image) -> np.ndarray:
    f = image.astype(np.float32)
    return cv2.cvtColor(f, cv2.COLOR_RGB2GRAY) if f.ndim == 3 else f


def _parabola_offset(c_minus: float, c_0: float, c_plus: float) -> float:
    """Vertex of the parabola through costs at -1, 0, +1, relative to 0 (0 if not a strict minimum)."""
    den = c_minus - 2.0 * c_0 + c_plus
    if not (den > 0.0):
        return 0.0
    return float(np.clip(0.5 * (c_minus - c_plus) / den, -0.5, 0.5))


def _paraboloid_offset(n: np.ndarray) -> tuple[float, float] | None:
    """Vertex ``(dx, dy)`` of the least-squares quadratic through a 3 x 3 cost neighbourhood.

    The model :math:`c_0 + g^T d + d^T H d / 2` fitted to the nine costs has the closed form
    below (central differences of the row and column means, and the corner cross difference);
    None when ``H`` is not positive definite or the vertex is more than a pixel away.
    """
    gx = (n[:, 2].sum() - n[:, 0].sum()) / 6.0
    gy = (n[2, :].sum() - n[0, :].sum()) / 6.0
    hxx = (n[:, 0].sum() - 2.0 * n[:, 1].sum() + n[:, 2].sum()) / 3.0
    hyy = (n[0, :].sum() - 2.0 * n[1, :].sum() + n[2, :].sum()) / 3.0
    hxy = (n[0, 0] - n[0, 2] - n[2, 0] + n[2, 2]) / 4.0
    det = hxx * hyy - hxy * hxy
    if not (hxx > 0.0 and det > 0.0):
        return None
    dx = -(hyy * gx - hxy * gy) / det
    dy = -(hxx * gy - hxy * gx) / det
    if abs(dx) > 1.0 or abs(dy) > 1.0:
        return None
    return float(dx), float(dy)


def _vertex_near(c: np.ndarray, cx: int, cy: int) -> np.ndarray | None:
    """Absolute ``(x, y)`` vertex of the paraboloid fitted on the 3 x 3 centred on ``(cx, cy)``."""
    h, w = c.shape
    if not (0 < cx < w - 1 and 0 < cy < h - 1):
        return None
    v = _paraboloid_offset(c[cy - 1:cy + 2, cx - 1:cx + 2])
    return None if v is None else np.array([cx + v[0], cy + v[1]])


def _refine(c: np.ndarray, ix: int, iy: int) -> tuple[float, float]:
    """Sub-pixel vertex ``(x, y)`` of the cost ``c`` near its integer minimum ``(ix, iy)``."""
    u = _vertex_near(c, ix, iy)
    h, w = c.shape
    if u is None and 0 < ix < w - 1 and 0 < iy < h - 1:
        # Not a bowl here (a saddle across a diagonal valley): fit around the lowest neighbour.
        n = c[iy - 1:iy + 2, ix - 1:ix + 2].copy()
        n[1, 1] = np.inf
        jy, jx = np.unravel_index(int(np.argmin(n)), (3, 3))
        u2 = _vertex_near(c, ix + int(jx) - 1, iy + int(jy) - 1)
        if u2 is not None and np.all(np.abs(u2 - (ix, iy)) <= 1.0):
            return float(u2[0]), float(u2[1])
    if u is None:
        dx = _parabola_offset(c[iy, ix - 1], c[iy, ix], c[iy, ix + 1]) if 0 < ix < w - 1 else 0.0
        dy = _parabola_offset(c[iy - 1, ix], c[iy, ix], c[iy + 1, ix]) if 0 < iy < h - 1 else 0.0
        return ix + dx, iy + dy
    # In an oblique valley of the cost the discrete minimum can sit more than half a pixel from
    # the true one, where the quadratic centred on it is a poor model: refit on the pixel nearest
    # the vertex. When the two fits point at each other along an axis (the minimum is near the
    # half pixel between them), their biases are opposite: take their mean on that axis.
    m = np.rint(u - (ix, iy)).astype(int)
    if not m.any():
        return float(u[0]), float(u[1])
    u2 = _vertex_near(c, ix + int(m[0]), iy + int(m[1]))
    if u2 is None or np.any(np.abs(u2 - (ix, iy)) > 1.0):
        return float(u[0]), float(u[1])
    back = np.rint(u2 - (ix + m[0], iy + m[1])).astype(int)
    out = np.where((m != 0) & (back == -m), 0.5 * (u + u2), u2)
    return float(out[0]), float(out[1])


def _locate(cost: np.ndarray, search: _Search, subpixel: bool) -> tuple[float, float, float]:
    iy, ix = np.unravel_index(int(np.argmin(cost)), cost.shape)
    x, y = _refine(cost.astype(np.float64), int(ix), int(iy)) if subpixel else (float(ix), float(iy))
    return float(x + search.half), float(search.ys_min + y + search.half), float(cost[iy, ix])


def match_in_band(left, right, p_l, w_t: int, method: str = "mse", subpixel: bool = True,
                  band: float | None = 2.0) -> tuple[float, float, float]:
    """Match the template around ``p_l`` of the left image in the right image (Algorithm 1).

    The template is the ``w_t x w_t`` patch of the left image centred on ``p_l`` (rounded to the
    nearest pixel; see the module docstring for the centre convention). It is slid with step 1
    over the right image, window top-left pixel from ``[0, y_l - band w_t]`` to
    ``[W - w_t, y_l + band w_t]`` (clipped to the image), exactly the paper's bounds for
    ``band = 2``. The bounds are on the window's *top* row, as the paper writes them, so the
    matched centre may lie from ``band w_t - w_t // 2`` rows above ``p_l`` to
    ``band w_t + w_t // 2`` rows below it. Each window is scored by the mean square error to the
    template, computed as ``cv2.matchTemplate(..., cv2.TM_SQDIFF)`` divided by the ``w_t^2``
    pixels; the match is the window of *minimum* error (the paper's "maximum S" is the maximum
    similarity, i.e. the minimum MSE). Matching is on grey float32 images (BT.601 luma).

    With ``subpixel``, the minimum is refined to the vertex of the least-squares paraboloid
    (quadratic in x and y, with the xy term) through the 3 x 3 neighbourhood of the cost. When
    that vertex is nearer a neighbouring pixel, the paraboloid is refitted on the 3 x 3 centred
    there; along an axis where each fit points at the other's centre (a minimum near the half
    pixel), the mean of the two vertices is taken, which cancels their opposite biases. The
    result stays within one pixel of the integer minimum. Where the fit is not a minimum (a
    saddle across a diagonal valley), the paraboloid around the lowest neighbour is used; failing
    that, or with the minimum on the edge of the searched range, each free axis is refined on its
    own by the parabola through the minimum and its two neighbours along that axis. Separate x and y
    parabolas alone (the cross of the 3 x 3) miss the xy term: on an oblique edge they are off by
    up to 0.2-0.3 px for a 30 px template; this fit stays within about 0.1 px on bilinearly
    shifted natural images.

    Args:
        left: Left image, ``H x W x 3`` uint8 RGB or ``H x W`` uint8 grey.
        right: Right image, same height as ``left``.
        p_l: ``(x, y)`` of the interest point in the left image, in px.
        w_t: Template width, in px (the paper uses 30 for the head, 60 for Table 3).
        method: ``"mse"``: score is the mean square error, in (grey level)^2. ``"opencv"``: the
            raw ``TM_SQDIFF`` sum of squared differences (``w_t^2`` times the MSE; same location).
        subpixel: Refine the location by a parabola fit of the cost (else the integer pixel).
        band: Half-height of the searched band of window rows, in template widths (the paper's
            2); ``None`` searches every row of the right image (for pairs not rectified).

    Returns:
        ``(x, y, score)``: the matched point in the right image, in px (same convention as
        ``p_l``), and the cost at the best integer window (MSE or SSD, per ``method``).

    Raises:
        ValueError: The images differ in height, the template does not fit around ``p_l`` (too
            close to the border) or in the right image, the band is empty, or a bad argument.
    """
    if method not in _METHODS:
        raise ValueError(f"method must be one of {_METHODS}, got {method!r}")
    left = _check_image(left, "left")
    right = _check_image(right, "right")
    search = _search_geometry(left.shape, right.shape, p_l, w_t, band)
    w_t = int(w_t)
    tmpl = _grey(left[search.y0:search.y0 + w_t, search.x0:search.x0 + w_t])
    strip = _grey(right[search.ys_min:search.ys_max + w_t])
    cost = cv2.matchTemplate(strip, tmpl, cv2.TM_SQDIFF)
    # OpenCV forms sum(T^2) + sum(W^2) - 2 T.W in float32: the cancellation can leave a small
    # negative value at a perfect match, which no squared error can be.
    np.maximum(cost, 0.0, out=cost)
    if method == "mse":
        cost *= np.float32(1.0 / (w_t * w_t))
    return _locate(cost, search, subpixel)


# --- Algorithm 1 -------------------------------------------------------------------------------

@dataclass(frozen=True)
class InterestPoints:
    """The binocular interest point of Algorithm 1.

    Attributes:
        p_l: ``(x, y)`` in the left image, in px: the salient pixel.
        p_r: ``(x, y)`` of its match in the right image, in px (sub-pixel when refined).
        score: Cost of the best integer window: MSE in (grey level)^2 for ``method="mse"``,
            sum of squared differences for ``"opencv"``.
    """

    p_l: tuple[float, float]
    p_r: tuple[float, float]
    score: float

    def __post_init__(self):
        for name in ("p_l", "p_r"):
            p = getattr(self, name)
            if len(p) != 2 or not all(math.isfinite(float(v)) for v in p):
                raise ValueError(f"{name} must be a finite (x, y) pixel position, got {p!r}")
            object.__setattr__(self, name, (float(p[0]), float(p[1])))
        object.__setattr__(self, "score", float(self.score))

    def to_dict(self) -> dict:
        return {"p_l_px": list(self.p_l), "p_r_px": list(self.p_r), "score": self.score}


def interest_points(left, right, w_t: int = 30, *, sigma_px: float = DEFAULT_SIGMA_PX, method: str = "mse",
                    subpixel: bool = True, band: float | None = 2.0) -> InterestPoints:
    """Algorithm 1 end to end: FT salient point in the left image, its match in the right.

    The salient point is searched away from a ``w_t // 2`` px border so that its template fits.

    Args:
        left: Left (leading-eye) image, ``H x W x 3`` uint8 RGB or ``H x W`` uint8 grey.
        right: Right image, same height.
        w_t: Template width, in px (the paper's 30 on the head).
        sigma_px: Saliency smoothing, in px (see :func:`ft_saliency`).
        method: ``"mse"`` or ``"opencv"`` (see :func:`match_in_band`).
        subpixel: Parabola refinement of the match.
        band: Half-height of the search band in template widths (2 in the paper), or ``None``.

    Returns:
        The :class:`InterestPoints`.

    Raises:
        ValueError: As :func:`match_in_band`, or an image too small for a ``w_t`` template.
    """
    if isinstance(w_t, bool) or not isinstance(w_t, (int, np.integer)) or w_t < 1:
        raise ValueError(f"w_t must be a positive integer number of pixels, got {w_t!r}")
    left = _check_image(left, "left")
    if left.shape[0] < w_t or left.shape[1] < w_t:
        raise ValueError(f"template does not fit: the {left.shape[1]} x {left.shape[0]} px left image is smaller "
                         f"than the {w_t} x {w_t} px template")
    p_l = salient_point(left, sigma_px, border_px=int(w_t) // 2)
    x, y, score = match_in_band(left, right, p_l, w_t, method=method, subpixel=subpixel, band=band)
    return InterestPoints(p_l=p_l, p_r=(x, y), score=score)


def matching_error(p_i, p_r) -> float:
    """Eq. 18: :math:`E_m = \\lVert p_i - p_r \\rVert_2`, in px.

    Args:
        p_i: ``(x, y)`` matched point, in px.
        p_r: ``(x, y)`` ground-truth point, in px.

    Returns:
        The Euclidean distance, in px.
    """
    a = np.asarray(p_i, dtype=float).ravel()
    b = np.asarray(p_r, dtype=float).ravel()
    if a.size != 2 or b.size != 2:
        raise ValueError(f"p_i and p_r must be (x, y) pixel positions, got {p_i!r} and {p_r!r}")
    return float(math.hypot(a[0] - b[0], a[1] - b[1]))


# --- Table 3: matching under viewpoint change --------------------------------------------------

class HomographyPair(NamedTuple):
    """One image pair with a known mapping: ``right(H x) = left(x)`` for every left pixel ``x``.

    Unpacks as ``left, right, H, viewpoint_deg, name``.
    """

    left: np.ndarray
    right: np.ndarray
    H: np.ndarray
    viewpoint_deg: float
    name: str


def _intrinsics(focal_px: float, size: tuple[int, int]) -> np.ndarray:
    w, h = size
    return np.array([[focal_px, 0.0, (w - 1) / 2.0], [0.0, focal_px, (h - 1) / 2.0], [0.0, 0.0, 1.0]])


def compute_orbit_homography(viewpoint_deg: float, focal_px: float = 600.0, size: tuple[int, int] = (640, 480)) -> np.ndarray:
    """Homography from a fronto-parallel view of a plane to a view orbited about a vertical axis.

    Camera 1 (intrinsics ``K``: focal ``focal_px``, principal point at the image centre) looks
    along +z at the plane :math:`n^T X = d`, ``n = (0, 0, 1)``. Camera 2, with the same ``K``,
    has orbited by ``viewpoint_deg`` about the vertical (y) axis through the plane point on
    camera 1's optical axis, ``P_0 = (0, 0, d)``, and still looks at it: centre
    :math:`C_2 = P_0 - d R_y(\\theta) e_z`, orientation :math:`R = R_y(\\theta)^T`,
    :math:`X_2 = R X_1 + t`, :math:`t = -R C_2`. The plane-induced homography is
    :math:`H = K (R + t n^T / d) K^{-1}` (independent of ``d``).

    Args:
        viewpoint_deg: Orbit angle, in deg (positive: camera 2 moves to camera 1's left, -x).
        focal_px: Focal length, in px (600 px: a 56 deg horizontal field on 640 px).
        size: ``(width, height)`` of the images, in px.

    Returns:
        ``3 x 3`` homography mapping camera-1 pixels to camera-2 pixels (``H[2, 2] = 1``).
    """
    th = math.radians(float(viewpoint_deg))
    K = _intrinsics(float(focal_px), size)
    c, s = math.cos(th), math.sin(th)
    Ry = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    R = Ry.T
    C2_over_d = np.array([0.0, 0.0, 1.0]) - Ry @ np.array([0.0, 0.0, 1.0])
    t_over_d = -R @ C2_over_d
    H = K @ (R + np.outer(t_over_d, [0.0, 0.0, 1.0])) @ np.linalg.inv(K)
    return H / H[2, 2]


def _load_texture(name: str, size: tuple[int, int]) -> np.ndarray:
    from .scene import natural_image

    img = natural_image(name)  # the one loader of the names of scene.NATURAL_IMAGES; ValueError for another
    w, h = size
    scale = max(w / img.shape[1], h / img.shape[0])
    if scale != 1.0:
        new = (max(w, round(img.shape[1] * scale)), max(h, round(img.shape[0] * scale)))
        img = cv2.resize(img, new, interpolation=cv2.INTER_CUBIC if scale > 1.0 else cv2.INTER_AREA)
    return img


def homography_pairs(images=DEFAULT_IMAGES, viewpoints_deg=DEFAULT_VIEWPOINTS_DEG, *, focal_px: float = 600.0,
                     size: tuple[int, int] = (640, 480)) -> list[HomographyPair]:
    """Image pairs of a textured plane seen from two viewpoints, with their true homography.

    Each scikit-image picture is scaled to cover ``size`` and laid on a plane; the left image is
    the centred ``size`` crop (camera 1, fronto-parallel), the right image is the same plane seen
    by camera 2 orbited by ``viewpoint_deg`` about a vertical axis through the plane point at the
    image centre (:func:`compute_orbit_homography`), rendered with ``cv2.warpPerspective``
    (bilinear). Beyond the picture's edges the plane carries the picture's mirror image
    (``BORDER_REFLECT_101``), so no view has empty regions; the homography holds everywhere.

    Args:
        images: Names of colour images in ``skimage.data``.
        viewpoints_deg: Orbit angles, in deg, one pair per image and angle.
        focal_px: Focal length of both cameras, in px.
        size: ``(width, height)`` of the images, in px.

    Returns:
        The pairs, image by image, angles in the given order.
    """
    w, h = int(size[0]), int(size[1])
    pairs = []
    for name in images:
        tex = _load_texture(name, (w, h))
        ox, oy = (tex.shape[1] - w) // 2, (tex.shape[0] - h) // 2
        left = np.ascontiguousarray(tex[oy:oy + h, ox:ox + w])
        crop = np.array([[1.0, 0.0, -ox], [0.0, 1.0, -oy], [0.0, 0.0, 1.0]])  # texture -> camera 1 px
        for deg in viewpoints_deg:
            H = compute_orbit_homography(deg, focal_px, (w, h))
            right = cv2.warpPerspective(tex, H @ crop, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT_101)
            pairs.append(HomographyPair(left, right, H, float(deg), name))
    return pairs


@dataclass(frozen=True)
class MatchingRow:
    """One pair of Table 3: interest point, its true and matched position, and ``E_m``, in px.

    ``in_view`` is False when the true point is too close to the right image's border for a
    ``w_t`` window centred on it (no window could match it); ``E_m`` is still reported.
    """

    name: str
    viewpoint_deg: float
    p_l: tuple[float, float]
    p_r: tuple[float, float]
    p_i: tuple[float, float]
    E_m: float
    score: float
    in_view: bool

    @property
    def correct(self) -> bool:
        """``E_m`` within :data:`MATCH_TOLERANCE_PX` (the paper's 3 px)."""
        return self.E_m <= MATCH_TOLERANCE_PX

    def to_dict(self) -> dict:
        return {"image": self.name, "viewpoint_deg": self.viewpoint_deg, "p_l_px": list(self.p_l),
                "p_r_px": list(self.p_r), "p_i_px": list(self.p_i), "E_m_px": self.E_m, "mse": self.score,
                "in_view": self.in_view, "correct": self.correct}


@dataclass(frozen=True)
class MatchingTable:
    """Table 3 over viewpoint changes: one :class:`MatchingRow` per pair, template ``w_t`` px."""

    rows: tuple[MatchingRow, ...]
    w_t: int

    def viewpoints_deg(self) -> list[float]:
        return sorted({r.viewpoint_deg for r in self.rows})

    def breakdown_deg(self) -> dict[str, float | None]:
        """Per image, the smallest viewpoint change, in deg, whose match is wrong (``E_m`` > 3 px);
        None if every match of that image is correct."""
        out: dict[str, float | None] = {}
        for r in self.rows:
            out.setdefault(r.name, None)
            if not r.correct and (out[r.name] is None or r.viewpoint_deg < out[r.name]):
                out[r.name] = r.viewpoint_deg
        return out

    def fraction_correct(self) -> dict[float, float]:
        """Per viewpoint change (deg), the fraction of images matched within 3 px."""
        out = {}
        for v in self.viewpoints_deg():
            sel = [r.correct for r in self.rows if r.viewpoint_deg == v]
            out[v] = sum(sel) / len(sel)
        return out

    def to_dict(self) -> dict:
        return {"w_t_px": self.w_t, "tolerance_px": MATCH_TOLERANCE_PX, "rows": [r.to_dict() for r in self.rows],
                "breakdown_deg": self.breakdown_deg(),
                "fraction_correct": {f"{k:g}": v for k, v in self.fraction_correct().items()}}

    def format(self) -> str:
        """The table as text: E_m (px) per image (rows) and viewpoint change (columns)."""
        views = self.viewpoints_deg()
        names = list(dict.fromkeys(r.name for r in self.rows))
        em = {(r.name, r.viewpoint_deg): r for r in self.rows}
        width = max(len(n) for n in names) + 2
        lines = [f"{'E_m (px), w_t = ' + str(self.w_t):<{width + 6}}" + "".join(f"{v:>8g}" for v in views),
                 "image / viewpoint (deg)"]
        for n in names:
            cells = []
            for v in views:
                r = em.get((n, v))
                cells.append(f"{'':>8}" if r is None else f"{r.E_m:>7.2f}{'*' if not r.correct else ' '}")
            lines.append(f"{n:<{width + 6}}" + "".join(cells))
        frac = self.fraction_correct()
        lines.append(f"{'correct (<= 3 px)':<{width + 6}}" + "".join(f"{frac[v]:>8.0%}" for v in views))
        lines.append("* E_m > 3 px: wrong match (the paper's criterion)")
        return "\n".join(lines)

    def plot(self, ax=None):
        """``E_m`` against the viewpoint change, one line per image, and the 3 px criterion.

        Returns:
            The matplotlib figure.
        """
        import matplotlib.pyplot as plt

        if ax is None:
            fig, ax = plt.subplots(figsize=(6, 4))
        else:
            fig = ax.figure
        for n in dict.fromkeys(r.name for r in self.rows):
            rs = sorted((r for r in self.rows if r.name == n), key=lambda r: r.viewpoint_deg)
            ax.semilogy([r.viewpoint_deg for r in rs], [max(r.E_m, 1e-2) for r in rs], "o-", label=n)
        ax.axhline(MATCH_TOLERANCE_PX, color="k", ls="--", lw=1, label="3 px")
        ax.set_xlabel("viewpoint change (deg)")
        ax.set_ylabel("E_m (px)")
        ax.set_title(f"Template matching under viewpoint change, w_t = {self.w_t} px")
        ax.legend(fontsize=7)
        return fig


def matching_table(pairs, w_t: int = 60, *, sigma_px: float = DEFAULT_SIGMA_PX, subpixel: bool = True) -> MatchingTable:
    """The paper's Table 3 on known homographies (Sec. 6.2.3).

    For each pair: the FT salient point ``p_l`` of the left image (``w_t // 2`` px away from the
    border), the ground truth ``p_r = H p_l`` (``cv2.perspectiveTransform``), the match ``p_i``
    of the ``w_t`` template found over the *whole* right image (``band=None``: a band around the
    true row would use the truth, and the pairs are not rectified), and ``E_m`` (Eq. 18).

    Args:
        pairs: :class:`HomographyPair` items (or ``(left, right, H, viewpoint_deg[, name])``).
        w_t: Template width, in px (the paper's 60).
        sigma_px: Saliency smoothing, in px.
        subpixel: Parabola refinement of the match.

    Returns:
        The :class:`MatchingTable`.
    """
    rows = []
    for k, pair in enumerate(pairs):
        left, right, H, deg = pair[:4]
        name = pair[4] if len(pair) > 4 else f"pair {k}"
        p_l = salient_point(left, sigma_px, border_px=int(w_t) // 2)
        truth = cv2.perspectiveTransform(np.array([[p_l]], dtype=np.float64), np.asarray(H, dtype=np.float64))[0, 0]
        x, y, score = match_in_band(left, right, p_l, w_t, method="mse", subpixel=subpixel, band=None)
        half = int(w_t) // 2
        hr, wr = np.asarray(right).shape[:2]
        in_view = bool(half <= truth[0] <= wr - (w_t - half) and half <= truth[1] <= hr - (w_t - half))
        p_r = (float(truth[0]), float(truth[1]))
        rows.append(MatchingRow(name=str(name), viewpoint_deg=float(deg), p_l=p_l, p_r=p_r, p_i=(x, y),
                                E_m=matching_error((x, y), p_r), score=score, in_view=in_view))
    return MatchingTable(rows=tuple(rows), w_t=int(w_t))
