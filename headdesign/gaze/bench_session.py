"""Sec. 4 on the bench: the head's servos driven over the bus through every pose of the
calibration, both cameras grabbed at each, recorded as a ``calibration_images`` session
(:mod:`headdesign.gaze.images`) that calibrates offline as it calibrates here.

The plan is the virtual procedure's (:func:`~headdesign.gaze.images.write_calibration_images`):

1. The head stands at its *ideal initial position*, put there by other means (Sec. 4.1: by hand
   with the torque off, on the calibration objects' jig). The positions the servos report there,
   ``r0``, are where every pose view starts from. This is what separates a camera's yaw on its
   pose module from its pan servo's zero (one and the same rotation about the pan axis: nothing
   the cameras see tells them apart, :mod:`headdesign.gaze.rig`).
2. With the checkerboard up, for each camera, each of :data:`~headdesign.gaze.calibrate.TRANSLATION_VIEWS_DEG`:
   back to ``r0``, then to ``r0`` plus the view's increment; the image is taken once every servo
   reports it has stopped, and the manifest's ``joints_deg`` is what the servos *report* then,
   less ``r0`` (not what they were told: the static error of Sec. 6.2.4 is in it).
3. With the rings up: both cameras at ``r0`` (Eq. 13's ``p_c``, the ``[[initial]]`` images), then
   Fig. 8's search from the servos' zero (:func:`~headdesign.gaze.calibrate.zero_search`, every
   move from the zero as the virtual one), and at the command where both rings are seen and
   3 deg either side of it, both cameras: the ``[[zero]]`` images, with the reported positions.

The pose modules are not touched during the session (``adjusted_before_zero = false``): the
adjustment is printed at the end, for a person to turn the modules by.

A servo that reports its position makes Sec. 4.2 a check rather than the only measure of the
zero: its zero is also minus the position it reports at the ideal initial position (``r0``),
which :func:`zeros_from_reading` gives beside the ring solve's (the two agree when the head stood
where step 1 says; they disagree by as much as it did not).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import calibrate as C
from .rig import JOINTS, SIDES

INTRINSICS_VIEWS_DEG = tuple((t, p) for t in (-8, 0, 8) for p in (-12, -6, 0, 6, 12))
"""The board views ``--intrinsics`` takes per camera, (tilt, pan) increments from the initial
position, deg: 15, turned up to 12 deg so that the board, 0.25 m away, stays whole in the
640 x 480 frame and is seen at angles that fix the focal length (Zhang's method needs views of
the plane at different orientations)."""
ZERO_SPREAD_DEG = (0.0, 3.0, -3.0)
"""The ``[[zero]]`` images: at the search's command and 3 deg either side of it (every joint)."""


@dataclass
class Session:
    """What :func:`capture_session` recorded."""

    files: dict
    """``{relative path: bytes}``; the manifest at ``manifest.toml``."""
    initial_reading_rad: np.ndarray
    """``r0``: what the servos reported at the ideal initial position (tilt, left_pan, right_pan)."""
    intrinsics: object
    """The cameras' intrinsics the manifest holds (fitted with ``intrinsics=True``)."""
    intrinsics_fit: dict | None = None
    moves: int = 0


def fit_intrinsics(views: list, board: C.Board, size, distortion_terms: int = 4) -> tuple:
    """``cv2.calibrateCamera`` on board views (``[(corners (N, 2))]``) of cameras alike: one
    focal length (square pixels, as the manifest's ``[camera]``), the principal point and
    OpenCV's ``(k1, k2, p1, p2)`` (``k3`` too with ``distortion_terms = 5``). Returns
    ``(Intrinsics, RMS px)``."""
    import cv2

    from .camera import Intrinsics

    obj = board.object_points().astype(np.float32)
    w, h = size
    K0 = np.array([[max(w, h), 0.0, (w - 1) / 2], [0.0, max(w, h), (h - 1) / 2], [0.0, 0.0, 1.0]])
    flags = cv2.CALIB_FIX_ASPECT_RATIO | cv2.CALIB_USE_INTRINSIC_GUESS | (0 if distortion_terms == 5 else cv2.CALIB_FIX_K3)
    rms, K, dist, _, _ = cv2.calibrateCamera([obj] * len(views), [np.asarray(v, np.float32).reshape(-1, 1, 2) for v in views],
                                             (w, h), K0, np.zeros(5), flags=flags)
    d = tuple(float(x) for x in dist.ravel()[:distortion_terms])
    return Intrinsics(w, h, float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]), d), float(rms)


def capture_session(head, cameras: dict, design_path, intrinsics, board: C.Board, manifest_path, bench, say=None,
                    intrinsics_views: bool = False, title: str | None = None) -> Session:
    """Run the plan of the module docstring.

    Args:
        head: A :class:`~headdesign.gaze.bus_head.BusHead` (torque is turned on, holding).
        cameras: ``{side: CameraSource}``.
        design_path: The design file (the manifest names it relative to itself).
        intrinsics: The cameras' intrinsics (replaced by the fitted ones with ``intrinsics_views``).
        board: The checkerboard.
        manifest_path: Where the manifest will be (its paths are relative to it).
        bench: ``bench(step)`` for the person at the bench: ``"initial"`` (put the head at its
            ideal initial position), ``"board"``, ``"rings"`` (put up the scene).
        intrinsics_views: Take :data:`INTRINSICS_VIEWS_DEG` of the board first and fit the
            intrinsics (:func:`fit_intrinsics`).

    Raises:
        CalibrationError: a board not found in a view, the rings not found by the search.
        BusError, SourceError: from the bus and the cameras.
    """
    from .images import _manifest_text, png_bytes

    say = say or (lambda _m: None)
    files, pose, zero, initial = {}, [], [], []

    def grab(side):
        return cameras[side].grab(settled=True)

    bench("initial")
    head.torque(False)
    r0 = head.wait_stopped()
    head.torque(True)
    say("initial position: servos report " + ", ".join(f"{j} {math.degrees(v):.3f}" for j, v in zip(JOINTS, r0)) + " deg")
    bench("board")
    fit = None
    if intrinsics_views:
        views = []
        for side in SIDES:
            for k, v in enumerate(INTRINSICS_VIEWS_DEG):
                head.move(r0 + C.view_command(side, *v))
                img = grab(side)
                try:
                    views.append(C.find_corners(img, board.pattern))
                except C.CalibrationError as e:
                    raise C.CalibrationError(f"{e} (intrinsics view {side} {k}: tilt {v[0]}, pan {v[1]} deg)") from None
                files[f"intrinsics/{side}_{k:02d}.png"] = png_bytes(img)
        intrinsics, rms = fit_intrinsics(views, board, intrinsics.size, max(4, len(intrinsics.distortion)))
        fit = {"views": len(views), "rms_px": rms, "focal_px": intrinsics.fx_px, "principal_px": [intrinsics.cx_px, intrinsics.cy_px],
               "distortion": list(intrinsics.distortion)}
        say(f"intrinsics from {len(views)} board views: f {intrinsics.fx_px:.2f} px, principal point ({intrinsics.cx_px:.2f}, "
            f"{intrinsics.cy_px:.2f}) px, RMS {rms:.3f} px")
    for side in SIDES:  # Sec. 4.1: each view from the initial position
        for k, v in enumerate(C.TRANSLATION_VIEWS_DEG):
            head.move(r0)
            reached = head.move(r0 + C.view_command(side, *v))
            name = f"pose/{side}_{k:02d}.png"
            files[name] = png_bytes(grab(side))
            pose.append((side, name, reached - r0))
        say(f"{side} camera: {len(C.TRANSLATION_VIEWS_DEG)} board views")
    bench("rings")
    head.move(r0)
    for side in SIDES:  # Eq. 13's p_c
        name = f"initial/{side}.png"
        files[name] = png_bytes(grab(side))
        initial.append((side, name, None))

    def drive(command):  # Fig. 8: every move from the servos' zero
        head.move(np.zeros(3))
        return head.move(command)

    def look(side, _q):
        return C.find_ring(grab(side), side)

    steps, _ = C.zero_search(look, drive)
    say("rings seen at " + ", ".join(f"{j} {math.degrees(v):g}" for j, v in zip(JOINTS, steps)) + " deg from the servos' zeros")
    for k, d in enumerate(ZERO_SPREAD_DEG):
        reached = drive(steps + math.radians(d))
        for side in SIDES:
            name = f"zero/{side}_{k:02d}.png"
            files[name] = png_bytes(grab(side))
            zero.append((side, name, reached))
    head.move(r0)  # left where it was found
    comments = ["Calibration images taken on the bench by headdesign calibrate: the servos driven over the bus,",
                "each image with the positions the servos reported when it was taken (pose: less those at the",
                "ideal initial position, " + ", ".join(f"{j} {math.degrees(v):.4f}" for j, v in zip(JOINTS, r0)) + " deg).",
                f"Run: headdesign gaze {manifest_path.name} --json calibration.json"]
    files["manifest.toml"] = _manifest_text(manifest_path, design_path, intrinsics, board, False, pose, zero, initial,
                                            title=title or "taken on the bench by headdesign calibrate", comments=comments).encode()
    return Session(files, r0, intrinsics, fit, head.moves)


def zeros_from_reading(r0) -> dict:
    """Each servo's zero offset from what it reported at the ideal initial position (rad): the
    joint stands at the reading plus the zero, and there it stands at 0."""
    return {j: -float(v) for j, v in zip(JOINTS, r0)}
