"""Scenes of textured planes, rendered exactly by homography and composited by depth.

A :class:`Plane` is a texture (an image) on a rectangle in the base frame: its top-left
corner, the directions of its rows and columns, its size in metres. A pinhole camera sees a
plane through a homography, so :func:`render` warps each texture with
:func:`cv2.warpPerspective` (supersampled, then averaged down with ``INTER_AREA``: no aliasing
of fine texture), computes each pixel's depth along its ray in closed form, and keeps the
nearest plane per pixel. Pixels that see no plane get the background grey. Sensor noise
(Gaussian, in grey levels) and blur (Gaussian, px) are optional, seeded.

The textures: the 8 x 11 checkerboard of Sec. 6.2.2, the calibration rings (a dark ring on a
light disc on their posts, at the positions the design gives: :func:`ring_centres`), and
natural images shipped with scikit-image (a stereo pair among them).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from .camera import Intrinsics


@dataclass(frozen=True)
class Plane:
    """A textured rectangle. ``origin``: the world point of the texture's top-left corner
    (the outer corner of its first pixel); ``right``/``down``: unit vectors along its rows and
    columns; ``width_m``: its size along ``right`` (the height follows the texture's aspect)."""

    texture: np.ndarray
    origin: np.ndarray
    right: np.ndarray
    down: np.ndarray
    width_m: float
    name: str = ""

    @property
    def height_m(self) -> float:
        h, w = self.texture.shape[:2]
        return self.width_m * h / w

    @property
    def normal(self) -> np.ndarray:
        n = np.cross(self.right, self.down)
        return n / np.linalg.norm(n)

    def point(self, u_px: float, v_px: float) -> np.ndarray:
        """The world point at texture pixel coordinates (pixel centres at integers)."""
        s = self.width_m / self.texture.shape[1]
        return np.asarray(self.origin) + (u_px + 0.5) * s * np.asarray(self.right) + (v_px + 0.5) * s * np.asarray(self.down)

    def texture_to_world(self) -> np.ndarray:
        """3x3 M with world = M · (u, v, 1) for the plane's points."""
        s = self.width_m / self.texture.shape[1]
        r, d, o = (np.asarray(x, float) for x in (self.right, self.down, self.origin))
        return np.column_stack((s * r, s * d, o + 0.5 * s * (r + d)))


def facing_plane(texture: np.ndarray, center, width_m: float, facing=(-1.0, 0.0, 0.0), up=(0.0, 0.0, 1.0), name: str = "") -> Plane:
    """A plane centred at ``center`` whose texture faces ``facing`` (towards the head: -x) with
    its top edge towards ``up``."""
    n = np.asarray(facing, float) / np.linalg.norm(facing)
    down = -np.asarray(up, float)
    down = down - n * (down @ n)
    down /= np.linalg.norm(down)
    right = np.cross(down, -n)  # seen from the front (looking along -n): right x down = -n, as image x x y = forward
    h, w = texture.shape[:2]
    height = width_m * h / w
    origin = np.asarray(center, float) - right * width_m / 2 - down * height / 2
    return Plane(texture, origin, right, down, width_m, name)


def checkerboard(rows: int = 8, cols: int = 11, square_px: int = 40, margin_squares: float = 0.5) -> np.ndarray:
    """The calibration checkerboard: ``rows`` x ``cols`` squares (inner corners (rows-1) x
    (cols-1)), black at the top-left, on a white margin. RGB uint8."""
    m = int(round(margin_squares * square_px))
    img = np.full((rows * square_px + 2 * m, cols * square_px + 2 * m), 255, np.uint8)
    for r in range(rows):
        for c in range(cols):
            if (r + c) % 2 == 0:
                img[m + r * square_px:m + (r + 1) * square_px, m + c * square_px:m + (c + 1) * square_px] = 0
    return np.dstack([img] * 3)


def checkerboard_corners(rows: int = 8, cols: int = 11, square_px: int = 40, margin_squares: float = 0.5) -> np.ndarray:
    """Texture pixel coordinates (N, 2) of the inner corners, row by row from the top-left
    (OpenCV's order for a board whose first square is black)."""
    m = margin_squares * square_px
    ys, xs = np.mgrid[1:rows, 1:cols]
    return np.column_stack((m + xs.ravel() * square_px - 0.5, m + ys.ravel() * square_px - 0.5))


def ring_texture(outer_px: int = 120, ring_frac: float = 0.25) -> np.ndarray:
    """A dark ring (outer radius ``outer_px/2``, width ``ring_frac`` of the radius) on a light
    square: the calibration object's ring, as Hough circle detection wants it."""
    n = outer_px
    y, x = np.mgrid[0:n, 0:n] + 0.5
    r = np.hypot(x - n / 2, y - n / 2)
    R = n / 2 * 0.95
    img = np.where((r <= R) & (r >= R * (1 - ring_frac)), 30, 235).astype(np.uint8)
    return np.dstack([img] * 3)


NATURAL_IMAGES = ("astronaut", "coffee", "chelsea", "rocket", "immunohistochemistry", "motorcycle_left", "motorcycle_right",
                  "hubble_deep_field")
"""Every natural image the package uses (scikit-image's shipped colour images, no download): the
one list that :func:`natural_image` loads, the gaze study's ``[matching] images`` are checked
against, and the matching table (:mod:`headdesign.gaze.interest`) and the gaze scenes draw from."""

SCENE_IMAGES = NATURAL_IMAGES[:6]
"""The textures of the gaze study's random scenes, in turn."""


def natural_image(name: str) -> np.ndarray:
    """An RGB uint8 image of :data:`NATURAL_IMAGES` (``motorcycle_left``/``_right``: the two
    views of scikit-image's stereo pair); ValueError for any other name."""
    if name not in NATURAL_IMAGES:
        raise ValueError(f"{name!r}: not one of the natural images shipped with scikit-image ({', '.join(NATURAL_IMAGES)})")
    return _natural_image(name).copy()


@functools.lru_cache(maxsize=None)
def _natural_image(name: str) -> np.ndarray:
    """:func:`natural_image`'s image, read from scikit-image's files once per process."""
    import skimage.data as data

    if name.startswith("motorcycle_"):
        left, right, _ = data.stereo_motorcycle()
        img = left if name.endswith("left") else right
    else:
        img = getattr(data, name)()
    img = np.asarray(img)
    return np.dstack([img] * 3) if img.ndim == 2 else np.ascontiguousarray(img[..., :3]).astype(np.uint8)


def render(planes, intrinsics: Intrinsics, R_cw: np.ndarray, t_cw: np.ndarray, background: int = 128, supersample: int = 2,
           noise_std: float = 0.0, blur_px: float = 0.0, rng=None) -> np.ndarray:
    """The image (H, W, 3) uint8 a camera sees: ``x_cam = R_cw · x_world + t_cw``.

    Each plane is warped by its homography ``K_s · [R_cw | t_cw] · M`` (``M`` its texture-to-
    world map, ``K_s`` the supersampled intrinsics), masked to the pixels where its depth along
    the ray is positive and nearest (computed within the bounding box of the plane's pixels,
    :func:`cv2.boundingRect`). With distortion, the ideal image is rendered and then
    distorted by remapping: each distorted pixel takes the ideal image at the pixel
    :func:`cv2.undistortPoints` gives for it. What depends only on the intrinsics (the rays
    of the supersampled pixels, the distortion map) is computed once and kept
    (:func:`_pixel_rays`, :func:`_distortion_map`).
    """
    import cv2

    s = int(supersample)
    W, H = intrinsics.size
    Ws, Hs = W * s, H * s
    K, rays = _pixel_rays(intrinsics, s)
    bg = np.float32(background)
    out = depth = None  # the image; the depth of what it shows (made when a later plane needs it)
    for k, pl in enumerate(planes):
        M = pl.texture_to_world()
        A = R_cw @ M
        A[:, 2] += t_cw
        Hm = K @ A
        tex = pl.texture.astype(np.float32)
        inside = cv2.warpPerspective(np.ones(tex.shape[:2], np.float32), Hm, (Ws, Hs), flags=cv2.INTER_NEAREST, borderValue=0) > 0.5
        x0, y0, w, h = cv2.boundingRect(inside.view(np.uint8))  # the plane's pixels: nothing changes outside
        if w == 0:
            continue
        roi = np.s_[y0:y0 + h, x0:x0 + w]
        # depth along the ray: the plane n·x = c in camera coordinates, x = z·ray
        n = R_cw @ pl.normal
        c = n @ (R_cw @ np.asarray(pl.origin, float) + t_cw)
        z = _depth(rays[roi], n, c)
        warped = cv2.warpPerspective(tex, Hm, (Ws, Hs), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=(-1, -1, -1))
        keep = inside[roi] & (z > 1e-6) & (z < (np.inf if depth is None else depth[roi]))
        if out is None:  # the first plane seen: its warp is the image, the background where it is not kept
            out = warped
            out[:y0], out[y0 + h:], out[y0:y0 + h, :x0], out[y0:y0 + h, x0 + w:] = bg, bg, bg, bg
            out[roi][~keep] = bg
        else:
            _copy_where(warped[roi], keep.view(np.uint8), out[roi])
        if k < len(planes) - 1:  # the last plane's depth is not needed
            if depth is None:
                depth = np.full((Hs, Ws), np.inf)
            _copy_where(z, keep.view(np.uint8), depth[roi])
    if out is None:
        out = np.full((Hs, Ws, 3), bg, np.float32)
    img = cv2.resize(out, (W, H), interpolation=cv2.INTER_AREA) if s > 1 else out
    if intrinsics.distortion:  # each distorted pixel shows what the ideal image has where it undistorts to
        mx, my = _distortion_map(intrinsics)
        img = cv2.remap(img, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=(background,) * 3)
    if blur_px > 0:
        img = cv2.GaussianBlur(img, (0, 0), blur_px)
    # img is this call's own float32 array from here: rounded in place
    if noise_std > 0:
        rng = rng if rng is not None else np.random.default_rng(0)
        img += rng.normal(0.0, noise_std, img.shape).astype(np.float32)
    np.rint(img, out=img)
    np.clip(img, 0, 255, out=img)
    return img.astype(np.uint8)


def _depth(rays, n, c) -> np.ndarray:
    """The depth ``c / (n·ray)`` of the plane ``n·x = c`` along each ray (z = 1), inf where the
    ray runs parallel to it (``|n·ray| <= 1e-12``)."""
    denom = rays @ n
    parallel = ~((denom > 1e-12) | (denom < -1e-12))  # |denom| <= 1e-12, NaN included
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.divide(c, denom, out=denom)
    np.copyto(z, np.inf, where=parallel)
    return z


def _copy_where(src, mask, dst) -> None:
    """``dst = src`` where ``mask`` (uint8), in place (:func:`cv2.copyTo` into the view)."""
    import cv2

    r = cv2.copyTo(src, mask, dst)
    if r is not dst:  # OpenCV wrote elsewhere (it does not for these views): copy it in
        dst[...] = r


_RAYS: dict = {}
_DISTORTION_MAPS: dict = {}
_CACHE_SIZE = 4  # intrinsics x supersampling kept (a 640 x 480 camera at 2x: 29 MB of rays)


def _kept(cache: dict, key, make):
    """``cache[key]``, made by ``make()`` the first time (the oldest entry dropped beyond
    :data:`_CACHE_SIZE`); its arrays read-only, shared by every caller."""
    try:
        hash(key)
    except TypeError:  # intrinsics given a list (not hashable): made each time
        return make()
    if key not in cache:
        if len(cache) >= _CACHE_SIZE:
            cache.pop(next(iter(cache)))
        value = make()
        for a in value:
            a.flags.writeable = False
        cache[key] = value
    return cache[key]


def _pixel_rays(intrinsics: Intrinsics, s: int):
    """``(K_s, rays)``: the intrinsics of the ``s``-times supersampled image and the ray (z = 1)
    through each of its pixels, (H·s, W·s, 3)."""
    def make():
        W, H = intrinsics.size
        S = np.array([[s, 0.0, (s - 1) / 2], [0.0, s, (s - 1) / 2], [0.0, 0.0, 1.0]])
        K = S @ intrinsics.K
        Kinv = np.linalg.inv(K)
        ys, xs = np.mgrid[0:H * s, 0:W * s].astype(np.float64)
        return K, np.stack((xs, ys, np.ones_like(xs)), axis=-1) @ Kinv.T  # z = 1 along each ray

    return _kept(_RAYS, (intrinsics, s), make)


def _distortion_map(intrinsics: Intrinsics):
    """``(map_x, map_y)`` float32 (H, W): where each distorted pixel undistorts to."""
    def make():
        W, H = intrinsics.size
        grid = np.stack(np.mgrid[0:H, 0:W][::-1], axis=-1).reshape(-1, 1, 2).astype(np.float64)
        und = intrinsics.undistort(grid.reshape(-1, 2)).reshape(H, W, 2).astype(np.float32)
        return np.ascontiguousarray(und[..., 0]), np.ascontiguousarray(und[..., 1])

    return _kept(_DISTORTION_MAPS, intrinsics, make)


def save_png(path, image: np.ndarray) -> None:
    """Write an RGB image as PNG (OpenCV writes BGR: converted)."""
    import cv2

    if not cv2.imwrite(str(path), cv2.cvtColor(image, cv2.COLOR_RGB2BGR)):
        raise OSError(f"{path}: cannot write the PNG")
