"""Binocular interest points (Sec. 5.2, Algorithm 1) against independent truths.

Truths: Lab by scikit-image's ``rgb2lab`` and pixel counts for the saliency, and Eq. 15 written
out with scikit-image's Gaussian and Lab; known integer and sub-pixel shifts for the matcher
(the drawn shift, the window's MSE computed at it, ``phase_cross_correlation``); the paper's
band bounds for the band; a look-at pinhole camera for the orbit homography.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
import skimage.data
from skimage.color import rgb2lab
from skimage.draw import disk

from headdesign.gaze.interest import (
    MATCH_TOLERANCE_PX,
    InterestPoints,
    compute_orbit_homography,
    ft_saliency,
    homography_pairs,
    interest_points,
    match_in_band,
    matching_error,
    matching_table,
    salient_point,
)

LAB_ATOL = 0.25
"""Lab units. OpenCV's float RGB->Lab approximates the sRGB gamma and cube root (up to ~0.4 from
scikit-image on a natural image, ~0.07 on the colours below); the 1 px blur mixes the two colours
only in a thin ring, which moves the mean Lab by ~0.05."""


def _texture(seed: int, shape=(120, 160), smooth_px: float = 1.5) -> np.ndarray:
    """A random RGB texture, smoothed so that it is band-limited like a camera image."""
    rng = np.random.default_rng(seed)
    noise = rng.uniform(0, 255, shape + (3,)).astype(np.float32)
    k = 2 * math.ceil(3 * smooth_px) + 1
    img = cv2.GaussianBlur(noise, (k, k), smooth_px)
    img = (img - img.min()) / (img.max() - img.min()) * 255
    return img.round().astype(np.uint8)


def _disc_image():
    h, w = 120, 160
    bg = np.array([90, 110, 140], np.uint8)
    fg = np.array([220, 40, 30], np.uint8)
    img = np.empty((h, w, 3), np.uint8)
    img[:] = bg
    rr, cc = disk((50, 100), 15, shape=(h, w))
    img[rr, cc] = fg
    return img, bg, fg, len(rr), (100, 50), 15


# --- saliency ----------------------------------------------------------------------------------

@pytest.mark.parametrize("sigma_px", [0.0, 1.0])
def test_saliency_of_a_disc_is_its_lab_distance_to_the_mean(sigma_px):
    img, bg, fg, n_disc, (cx, cy), r = _disc_image()
    lab_bg = rgb2lab(bg[None, None] / 255.0)[0, 0]
    lab_fg = rgb2lab(fg[None, None] / 255.0)[0, 0]
    mu = (n_disc * lab_fg + (img.shape[0] * img.shape[1] - n_disc) * lab_bg) / (img.shape[0] * img.shape[1])
    before = img.copy()
    s = ft_saliency(img, sigma_px=sigma_px)
    np.testing.assert_array_equal(img, before)  # the input is not touched
    assert s.dtype == np.float32 and s.shape == img.shape[:2]
    # Pixels at least 3 sigma from the disc's edge keep their colour under the blur.
    for x, y in [(cx, cy), (cx + 5, cy - 4)]:
        np.testing.assert_allclose(s[y, x], np.linalg.norm(lab_fg - mu), rtol=0, atol=LAB_ATOL)
    for x, y in [(5, 5), (20, 110), (155, 115)]:
        np.testing.assert_allclose(s[y, x], np.linalg.norm(lab_bg - mu), rtol=0, atol=LAB_ATOL)
    x, y = salient_point(img, sigma_px=sigma_px)
    assert (x, y) == (round(x), round(y))
    assert math.hypot(x - cx, y - cy) <= r


def test_grey_image_is_saliency_of_lightness_only():
    img = np.full((60, 80), 100, np.uint8)
    img[20:30, 50:60] = 200
    L = rgb2lab(np.repeat(img[:, :, None], 3, axis=2) / 255.0)[:, :, 0]
    s = ft_saliency(img, sigma_px=0.0)
    np.testing.assert_allclose(s, np.abs(L - L.mean()), rtol=0, atol=LAB_ATOL)
    assert salient_point(img, sigma_px=0.0) == (50.0, 20.0)  # ties go to the first pixel, row-major


def test_saliency_is_eq15_on_a_natural_image():
    """Eq. 15 written out with scikit-image (its Gaussian, mirror border as OpenCV's
    BORDER_REFLECT_101, truncated at 3 sigma; its exact sRGB -> Lab): S = |mean Lab - Lab|."""
    from skimage.filters import gaussian

    img = skimage.data.chelsea()[60:180, 100:260]
    lab = rgb2lab(gaussian(img / 255.0, sigma=1.0, mode="mirror", truncate=3.0, channel_axis=-1, preserve_range=True))
    truth = np.linalg.norm(lab - lab.reshape(-1, 3).mean(axis=0), axis=-1)
    s = ft_saliency(img)
    np.testing.assert_allclose(s, truth, rtol=0, atol=2 * LAB_ATOL)
    assert np.max(s) > 10 * 2 * LAB_ATOL  # a map with contrast, not a flat one within the tolerance


def test_salient_point_respects_the_border():
    img, *_ = _disc_image()
    img = img.copy()
    img[0:3, 0:3] = (255, 255, 0)  # far more salient, but inside a 10 px border
    assert salient_point(img) == (0.0, 0.0)
    x, y = salient_point(img, border_px=10)
    assert x >= 10 and y >= 10 and math.hypot(x - 100, y - 50) <= 15


# --- matching: known shifts --------------------------------------------------------------------

@pytest.mark.parametrize("name", ["coffee", "chelsea", "astronaut"])
@pytest.mark.parametrize("w_t", [30, 31])
def test_integer_shift_is_recovered_exactly(name, w_t):
    left = getattr(skimage.data, name)()
    p = salient_point(left, border_px=w_t)
    h, w = left.shape[:2]
    for dx, dy in [(-17, 3), (12, -20), (0, 0), (40, 2 * w_t - w_t // 2 - 1)]:
        # The shifted template must stay inside the right image (np.roll wraps around).
        if not (w_t <= p[0] + dx < w - w_t and w_t <= p[1] + dy < h - w_t):
            continue
        right = np.roll(left, (dy, dx), axis=(0, 1))
        x, y, mse = match_in_band(left, right, p, w_t, subpixel=False)
        assert (x, y) == (p[0] + dx, p[1] + dy)
        assert mse == pytest.approx(0.0, abs=1e-2)
        # The parabola fit of a perfect match moves by the asymmetry of the cost only.
        xs, ys, _ = match_in_band(left, right, p, w_t, subpixel=True)
        assert abs(xs - x) < 0.1 and abs(ys - y) < 0.1


@pytest.mark.parametrize("name", ["coffee", "chelsea", "astronaut"])
def test_subpixel_shift_is_recovered_within_a_tenth_of_a_pixel(name):
    left = getattr(skimage.data, name)()
    p = salient_point(left, border_px=30)
    h, w = left.shape[:2]
    for sx, sy in [(0.3, 0.0), (-0.7, 0.25), (12.4, -3.6), (-20.25, 1.75), (5.5, 0.5)]:
        m = np.float32([[1, 0, sx], [0, 1, sy]])
        right = cv2.warpAffine(left, m, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT_101)
        x, y, _ = match_in_band(left, right, p, 30, subpixel=True)
        assert abs(x - (p[0] + sx)) < 0.1 and abs(y - (p[1] + sy)) < 0.1, (sx, sy, x - p[0], y - p[1])
        # The integer minimum is a neighbour of the shift, not always the nearest pixel to it
        # (in an oblique valley of the cost).
        xi, yi, _ = match_in_band(left, right, p, 30, subpixel=False)
        assert abs(xi - (p[0] + sx)) < 1 and abs(yi - (p[1] + sy)) < 1


def test_grey_images_match_too():
    left = skimage.data.camera()  # 512 x 512 grey
    right = np.roll(left, (-6, 31), axis=(0, 1))
    assert match_in_band(left, right, (200, 300), 30, subpixel=False)[:2] == (231.0, 294.0)


def test_interest_points_end_to_end():
    left = skimage.data.coffee()
    right = np.roll(left, (4, -23), axis=(0, 1))
    ip = interest_points(left, right, w_t=30, subpixel=False)
    assert isinstance(ip, InterestPoints)
    assert ip.p_l == salient_point(left, border_px=15)
    assert ip.p_r == (ip.p_l[0] - 23, ip.p_l[1] + 4)
    assert set(ip.to_dict()) == {"p_l_px", "p_r_px", "score"}


# --- matching: OpenCV's two scores against the drawn shift ------------------------------------

@pytest.mark.parametrize("seed", [0, 1, 2])
def test_both_scores_find_the_drawn_shift_on_noisy_random_textures(seed):
    """A random texture shifted by a drawn integer (dy, dx), with sensor noise: both scores find
    the drawn shift; the MSE is the template's mean squared difference to the right image's
    window there (computed here in numpy), the SSD w_t² times it; the sub-pixel fit stays within
    a quarter pixel; ``phase_cross_correlation`` on the whole images gives the same shift."""
    from skimage.registration import phase_cross_correlation

    rng = np.random.default_rng(seed)
    left = _texture(seed)
    dy, dx = int(rng.integers(-8, 9)), int(rng.integers(-30, 31))
    shifted = np.roll(left, (dy, dx), axis=(0, 1)).astype(float)
    right = np.clip(shifted + rng.normal(0, 10, left.shape), 0, 255).astype(np.uint8)
    grey = lambda im: im.astype(np.float64) @ np.array([0.299, 0.587, 0.114])  # noqa: E731  BT.601
    shift, _, _ = phase_cross_correlation(grey(right), grey(left))
    assert tuple(shift) == (dy, dx)
    w_t, h = 21, 10
    H, W = left.shape[:2]
    tried = 0
    for p in [(80, 60), (20, 20), (140, 100), (10, 109), (100, 30)]:
        xr, yr = p[0] + dx, p[1] + dy
        if not (h <= xr < W - h and h <= yr < H - h):
            continue  # the window would wrap around (np.roll)
        tried += 1
        mse = match_in_band(left, right, p, w_t, method="mse", subpixel=False)
        ssd = match_in_band(left, right, p, w_t, method="opencv", subpixel=False)
        assert mse[:2] == ssd[:2] == (xr, yr)
        direct = np.mean((grey(left[p[1] - h:p[1] - h + w_t, p[0] - h:p[0] - h + w_t]) - grey(right[yr - h:yr - h + w_t, xr - h:xr - h + w_t])) ** 2)
        np.testing.assert_allclose(mse[2], direct, rtol=1e-3)
        np.testing.assert_allclose(ssd[2], w_t * w_t * direct, rtol=1e-3)
        xs, ys, _ = match_in_band(left, right, p, w_t, subpixel=True)
        assert abs(xs - xr) < 0.25 and abs(ys - yr) < 0.25
    assert tried >= 2


# --- the band ----------------------------------------------------------------------------------

def test_the_band_is_the_papers_window_rows():
    """Window top-left rows y_l - 2 w_t .. y_l + 2 w_t (Algorithm 1): a copy of the template
    there is found; one row beyond, a copy is not (but a whole-image search finds it)."""
    w_t, h = 20, 10
    left = _texture(3, shape=(240, 200))
    p = (100, 120)
    tmpl = left[p[1] - h:p[1] - h + w_t, p[0] - h:p[0] - h + w_t]
    for y_s, inside in [(120 - 2 * w_t, True), (120 + 2 * w_t, True), (120 - 2 * w_t - 1, False), (120 + 2 * w_t + 1, False)]:
        right = _texture(4, shape=(240, 200))
        x_s = 37
        right[y_s:y_s + w_t, x_s:x_s + w_t] = tmpl
        x, y, _ = match_in_band(left, right, p, w_t, subpixel=False)
        if inside:
            assert (x, y) == (x_s + h, y_s + h)
        else:
            # The band's edge row holds the copy shifted by a row (a near match): what is found
            # must be a window of the band, not the copy.
            assert (x, y) != (x_s + h, y_s + h)
            assert p[1] - 2 * w_t <= y - h <= p[1] + 2 * w_t
            assert match_in_band(left, right, p, w_t, subpixel=False, band=None)[:2] == (x_s + h, y_s + h)


def test_a_decoy_outside_the_band_loses_to_the_match_inside():
    w_t, h = 20, 10
    left = _texture(5, shape=(240, 200))
    p = (60, 40)
    tmpl = left[p[1] - h:p[1] - h + w_t, p[0] - h:p[0] - h + w_t]
    right = _texture(6, shape=(240, 200))
    right[180:200, 150:170] = tmpl  # identical decoy, rows far outside 40 +/- 40
    rng = np.random.default_rng(0)
    noisy = np.clip(tmpl + rng.normal(0, 8, tmpl.shape), 0, 255).astype(np.uint8)
    right[45:65, 90:110] = noisy  # the true (noisy) match, inside the band
    assert match_in_band(left, right, p, w_t, subpixel=False)[:2] == (100, 55)
    assert match_in_band(left, right, p, w_t, subpixel=False, band=None)[:2] == (160, 190)


# --- bad input ---------------------------------------------------------------------------------

def test_template_not_fitting_is_a_value_error():
    img = _texture(7)
    with pytest.raises(ValueError, match="template does not fit"):
        match_in_band(img, img, (5, 60), 30)
    with pytest.raises(ValueError, match="template does not fit"):
        match_in_band(img, img, (80, 119), 30)
    with pytest.raises(ValueError, match="template does not fit"):
        match_in_band(img, img[:, :20], (80, 60), 30)
    with pytest.raises(ValueError, match="template does not fit"):
        interest_points(img[:20, :20], img[:20, :20], w_t=30)


def test_mismatched_heights_and_bad_arguments_are_value_errors():
    img = _texture(8)
    with pytest.raises(ValueError, match="differ in height"):
        match_in_band(img, img[:100], (80, 60), 30)
    with pytest.raises(ValueError, match="method"):
        match_in_band(img, img, (80, 60), 30, method="ncc")
    with pytest.raises(ValueError, match="uint8"):
        ft_saliency(img.astype(np.float32))
    with pytest.raises(ValueError, match="w_t"):
        match_in_band(img, img, (80, 60), 0)


# --- Table 3: viewpoint change -----------------------------------------------------------------

def test_matching_error_is_euclidean():
    assert matching_error((3.0, 4.0), (0.0, 0.0)) == pytest.approx(5.0, rel=1e-12)
    assert matching_error((610, 594), (608, 594)) == pytest.approx(2.0, rel=1e-12)  # Table 3, trial 1


@pytest.mark.parametrize("deg", [0.0, 10.0, 35.0, 60.0])
def test_orbit_homography_matches_a_look_at_camera(deg):
    f, (w, h) = 600.0, (640, 480)
    K = np.array([[f, 0, (w - 1) / 2], [0, f, (h - 1) / 2], [0, 0, 1]])
    d = 2.5  # m; the homography does not depend on it
    th = math.radians(deg)
    p0 = np.array([0.0, 0.0, d])
    c2 = p0 + d * np.array([-math.sin(th), 0.0, -math.cos(th)])  # on the circle about P0, in y = 0
    z = (p0 - c2) / np.linalg.norm(p0 - c2)
    x = np.cross([0.0, 1.0, 0.0], z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z])  # world -> camera 2
    rng = np.random.default_rng(0)
    px = np.column_stack([rng.uniform(0, w - 1, 20), rng.uniform(0, h - 1, 20), np.ones(20)])
    rays = px @ np.linalg.inv(K).T
    X = rays * (d / rays[:, 2:3])  # on the plane z = d
    x2 = (X - c2) @ R.T @ K.T
    truth = x2[:, :2] / x2[:, 2:3]
    got = cv2.perspectiveTransform(px[None, :, :2], compute_orbit_homography(deg, f, (w, h)))[0]
    np.testing.assert_allclose(got, truth, rtol=0, atol=1e-9)


@pytest.fixture(scope="module")
def table():
    pairs = homography_pairs(viewpoints_deg=(0.0, 5.0, 10.0, 60.0))
    return pairs, matching_table(pairs, w_t=60)


def test_homography_pairs_are_640x480_and_identical_at_zero(table):
    pairs, _ = table
    for left, right, H, deg, name in pairs:
        assert left.shape == right.shape == (480, 640, 3) and left.dtype == right.dtype == np.uint8
        if deg == 0.0:
            np.testing.assert_array_equal(left, right)
            np.testing.assert_allclose(H, np.eye(3), rtol=0, atol=1e-12)


def test_matching_holds_for_small_viewpoint_changes_and_breaks_at_60_deg(table):
    _, t = table
    for r in t.rows:
        assert r.in_view
        if r.viewpoint_deg <= 10.0:
            assert r.E_m < MATCH_TOLERANCE_PX, r
    wrong_at_60 = [r.name for r in t.rows if r.viewpoint_deg == 60.0 and r.E_m > MATCH_TOLERANCE_PX]
    assert wrong_at_60
    assert t.breakdown_deg()[wrong_at_60[0]] == 60.0
    assert len(t.to_dict()["rows"]) == len(t.rows) and "E_m" in t.format()


def test_matching_table_plot(table):
    _, t = table
    fig = t.plot()
    assert fig.axes[0].get_xlabel() == "viewpoint change (deg)"
    import matplotlib.pyplot as plt

    plt.close(fig)
