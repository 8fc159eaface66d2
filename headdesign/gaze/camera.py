"""The pinhole camera of the rig: intrinsics, projection, rays (OpenCV conventions).

Pixel coordinates: x right, y down, origin at the centre of the top-left pixel (OpenCV's). The
camera frame: origin at the optical centre, z forward along the optical axis, x right, y down
in the image. Distortion, when given, is OpenCV's ``(k1, k2, p1, p2[, k3])``: images are
rendered distorted through :func:`cv2.initUndistortRectifyMap`'s inverse, points through
:func:`cv2.projectPoints`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

PAPER_SIZE_PX = (640, 480)
PAPER_FOCAL_PX = 532.0
PAPER_PRINCIPAL_PX = (319.0, 242.0)
"""Sec. 6.1 of the paper: 640 x 480 pixels, f = 532 px, principal point (319, 242)."""


@dataclass(frozen=True)
class Intrinsics:
    """A pinhole camera with optional OpenCV distortion.

    Attributes:
        width_px, height_px: Image size.
        fx_px, fy_px: Focal lengths, px.
        cx_px, cy_px: Principal point, px.
        distortion: OpenCV coefficients (k1, k2, p1, p2[, k3]); empty: none.
    """

    width_px: int = PAPER_SIZE_PX[0]
    height_px: int = PAPER_SIZE_PX[1]
    fx_px: float = PAPER_FOCAL_PX
    fy_px: float = PAPER_FOCAL_PX
    cx_px: float = PAPER_PRINCIPAL_PX[0]
    cy_px: float = PAPER_PRINCIPAL_PX[1]
    distortion: tuple[float, ...] = field(default=())

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx_px, 0.0, self.cx_px], [0.0, self.fy_px, self.cy_px], [0.0, 0.0, 1.0]])

    @property
    def principal_point(self) -> np.ndarray:
        return np.array([self.cx_px, self.cy_px])

    @property
    def size(self) -> tuple[int, int]:
        """(width, height), as OpenCV takes it."""
        return self.width_px, self.height_px

    @property
    def dist(self) -> np.ndarray:
        return np.asarray(self.distortion, dtype=float)

    def project(self, points_cam: np.ndarray) -> np.ndarray:
        """Pixels (N, 2) of points (N, 3) in the camera frame (in front of it: z > 0)."""
        P = np.atleast_2d(np.asarray(points_cam, dtype=float))
        if self.distortion:
            import cv2

            px, _ = cv2.projectPoints(P.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), self.K, self.dist)
            return px.reshape(-1, 2)
        return np.column_stack((self.fx_px * P[:, 0] / P[:, 2] + self.cx_px, self.fy_px * P[:, 1] / P[:, 2] + self.cy_px))

    def undistort(self, pixels: np.ndarray) -> np.ndarray:
        """Undistorted pixels (N, 2) (the same K, no distortion) of measured ones."""
        px = np.atleast_2d(np.asarray(pixels, dtype=float))
        if not self.distortion:
            return px
        import cv2

        return cv2.undistortPoints(px.reshape(-1, 1, 2), self.K, self.dist, P=self.K).reshape(-1, 2)

    def rays(self, pixels: np.ndarray) -> np.ndarray:
        """Unit rays (N, 3) in the camera frame through pixels (N, 2) (distortion removed)."""
        px = self.undistort(pixels)
        d = np.column_stack(((px[:, 0] - self.cx_px) / self.fx_px, (px[:, 1] - self.cy_px) / self.fy_px, np.ones(len(px))))
        return d / np.linalg.norm(d, axis=1, keepdims=True)


def read_camera(path, table: dict, rendering: bool = False):
    from .. import _ranges as R
    from .._toml import Reader
    from ..errors import StudyError

    """The ``[camera]`` table, checked: the cameras' intrinsics (both alike), with
    ``rendering`` also the rendered images' ``(noise_std, blur_px)``. Defaults: Sec. 6.1."""
    cam = Reader(path, table, "camera.", StudyError)
    cam.allow({"width_px", "height_px", "focal_px", "principal_px", "distortion"} | ({"noise_std", "blur_px"} if rendering else set()))
    size = R.Range(64, 4096, "px")  # a sensor of 64 px (a thumbnail) to 4096 px (4K) a side
    w, h = cam.int("width_px", 640, within=size), cam.int("height_px", 480, within=size)
    f = cam.float("focal_px", 532.0, within=R.FOCAL_PX)
    pp = cam.vector("principal_px", 2, default=(319.0, 242.0))
    if not (0 <= pp[0] < w and 0 <= pp[1] < h):
        raise StudyError(path, "camera.principal_px", f"inside the {w} x {h} image, got {list(pp)}")
    dist = cam.vector("distortion", None, default=(), within=R.DISTORTION)
    if len(dist) not in (0, 4, 5):
        raise StudyError(path, "camera.distortion", f"OpenCV's (k1, k2, p1, p2[, k3]): 4 or 5 numbers, got {len(dist)}")
    intrinsics = Intrinsics(w, h, f, f, pp[0], pp[1], tuple(dist))
    if not rendering:
        return intrinsics
    noise, blur = cam.float("noise_std", 1.0, within=R.NOISE_GREY), cam.float("blur_px", 0.0, within=R.BLUR_PX)
    return intrinsics, (noise, blur)
