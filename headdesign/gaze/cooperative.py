"""Cooperative gaze (Sec. 5.3): the servo angles that bring an interest point to both
principal points, the paper's Eq. 16 and the exact solution, open and closed loop.

**Eq. 16** (``γ_l = arctan|Δx_l/f|``, ``γ_r = arctan|Δx_r/f|``, ``γ_y = arctan|(Δy_l+Δy_r)/2f|``)
is a small-angle form. For this gimbal (the common tilt turns the transmission frame about the
horizontal axis, each pan turns its camera about the frame's vertical axis) a camera whose
optical centre is on both axes sees a point of pixel offset (Δx, Δy) on the principal point
after ``tilt −= arctan(Δy/f)`` and ``pan −= arctan(Δx/√(f² + Δy²))``: Eq. 16's tilt is exact,
its pan is not (it overshoots by the factor √(f² + Δy²)/f in tangent), and neither holds from a
posture that is not the initial one or for optical centres off the axes. Signs: positive pan
turns a camera to the left, positive tilt looks up on this package's designs; a design whose
drive turns a joint the other way has the opposite sign, read from the model's kinematics
(:attr:`~headdesign.gaze.rig.Rig.joint_signs`, as the optimal-gaze motions read them).

**Exact.** The interest point is triangulated from the two views (:func:`cv2.triangulatePoints`
with the cameras the controller believes in: the design's frames, after calibration), and the
three joint angles are solved so that it projects on both principal points — four equations,
three unknowns (the tilt is shared: a vertical disparity between the cameras is left as a
residual), :func:`scipy.optimize.least_squares` through Pinocchio's forward kinematics. Without
depth (``depth=False``), the point is taken at 10 m along the left ray (what a monocular
controller assumes).

**Closed loop.** After a move the images are taken again at the joints reached, the interest
point is found again by matching its first template (the left image's) in both new images,
held to each camera's own track of its first template, and the correction is solved from there;
until the correction is below ``tol_rad`` or ``max_iterations``.

**E_g (Eq. 19).** ``‖p_gl − c_l‖ + ‖p_gr − c_r‖``, here with p_g the *true* projections of the
3D point the interest point was (known in simulation), not the re-detected ones: the error of
the gaze, not of its measurement. Eq. 19 prints p_gr as "in the left image": it is the right's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from . import interest as I
from . import scene as S
from .rig import SIDES, Rig


def eq16(p_l, p_r, intrinsics, signs=(1.0, 1.0, 1.0)) -> np.ndarray:
    """The paper's Eq. 16 as joint increments (tilt, left_pan, right_pan), rad. ``signs``: the
    joints' drive directions (:attr:`Rig.joint_signs`, read from the model; +1: a positive tilt
    looks up, a positive pan turns left, the convention of this package's designs)."""
    f, c = intrinsics.fx_px, intrinsics.principal_point
    dl, dr = np.asarray(p_l) - c, np.asarray(p_r) - c
    return np.asarray(signs, float) * np.array([-math.atan((dl[1] + dr[1]) / (2 * f)), -math.atan(dl[0] / f), -math.atan(dr[0] / f)])


def exact_far(p_l, p_r, intrinsics, signs=(1.0, 1.0, 1.0)) -> np.ndarray:
    """The exact increments from the initial position for optical centres on the axes and a
    far point (the closed form above); the tilt is the mean of the two cameras'. ``signs`` as
    :func:`eq16`."""
    f, c = intrinsics.fx_px, intrinsics.principal_point
    dl, dr = np.asarray(p_l) - c, np.asarray(p_r) - c
    tilt = -(math.atan(dl[1] / f) + math.atan(dr[1] / f)) / 2
    return np.asarray(signs, float) * np.array([tilt, -math.atan(dl[0] / math.hypot(f, dl[1])), -math.atan(dr[0] / math.hypot(f, dr[1]))])


def triangulate(model: Rig, joints, p_l, p_r) -> np.ndarray:
    """The world point seen at p_l and p_r by the model's cameras at ``joints``."""
    import cv2

    P = []
    for s in SIDES:
        R, t = model.world_to_camera(s, joints)
        P.append(model.intrinsics.K @ np.column_stack((R, t)))
    u = [model.intrinsics.undistort(np.atleast_2d(p)).reshape(2, 1) for p in (p_l, p_r)]
    X = cv2.triangulatePoints(P[0], P[1], u[0], u[1]).ravel()
    return X[:3] / X[3]


def aim(model: Rig, point_world, start) -> np.ndarray:
    """Joint angles (physical, as the model believes) that put ``point_world`` on both principal
    points, from ``start``."""
    from scipy.optimize import least_squares

    c = model.intrinsics.principal_point

    def residual(q):
        return np.concatenate([model.project(s, q, point_world[None])[0] - c for s in SIDES])

    return least_squares(residual, np.asarray(start, float), x_scale=0.1, xtol=1e-12, ftol=1e-12).x


@dataclass
class GazeResult:
    """One gaze trial."""

    target_world: np.ndarray
    p_l: np.ndarray
    p_r: np.ndarray
    E_g_px: list = field(default_factory=list)
    """E_g after each move (the first: the one-shot gaze)."""
    offsets_px: list = field(default_factory=list)
    """(δx_l, δy_l, δx_r, δy_r) after each move (Fig. 20a)."""
    commands_rad: list = field(default_factory=list)
    images: dict = field(default_factory=dict)
    measured_E_g_px: list = field(default_factory=list)
    """Eq. 19 with the interest point as re-detected after each move (what a real head can
    measure: it does not know the true point)."""

    @property
    def iterations(self) -> int:
        return len(self.E_g_px)


def gaze_error(truth: Rig, joints, point_world) -> tuple[float, np.ndarray]:
    """Eq. 19 at physical ``joints`` and the true cameras; and (δx_l, δy_l, δx_r, δy_r)."""
    c = truth.intrinsics.principal_point
    d = np.concatenate([truth.project(s, joints, point_world[None])[0] - c for s in SIDES])
    return float(np.hypot(d[0], d[1]) + np.hypot(d[2], d[3])), d


def gaze(truth: Rig, model: Rig, drive, planes, method: str = "exact", depth: bool = True, closed_loop: bool = True,
         w_t: int = 30, max_iterations: int = 5, tol_px: float = 1.0, render_kw=None, keep_images: bool = False) -> GazeResult:
    """One trial of Sec. 6.2.4 from where the servos stand (``drive.servo_angle``).

    Args:
        truth: The rig as built (renders the images, scores the gaze).
        model: The rig the controller believes in (design + calibration).
        drive: The servos (:class:`~headdesign.gaze.servo_drive.ServoDrive`).
        planes: The scene.
        method: ``"eq16"`` (the paper's angles) or ``"exact"``.
        depth: Triangulate the point (exact only).
        closed_loop: Re-detect and correct until the re-detected point is within ``tol_px`` of
            both principal points (the matching's own noise is about 0.1 px), at most
            ``max_iterations`` moves.
    """
    kw = render_kw or {}

    def images(q):
        return {s: S.render(planes, truth.intrinsics, *truth.world_to_camera(s, q), **kw) for s in SIDES}

    def locate(p_l, q):  # the true 3D point the interest point is: the true left camera's ray through p_l, on the scene
        R, p = truth.camera_pose("left", q)
        return scene_point(planes, p, R @ truth.intrinsics.rays(p_l[None])[0])

    return gaze_loop(model, drive.command.copy(), drive.command + drive.zeros, images, drive, method, depth, closed_loop, w_t,
                     max_iterations, tol_px, keep_images, locate=locate, score=lambda q, target: gaze_error(truth, q, target))


def gaze_loop(model: Rig, cmd, state, images, move, method: str = "exact", depth: bool = True, closed_loop: bool = True,
              w_t: int = 30, max_iterations: int = 5, tol_px: float = 1.0, keep_images: bool = False, locate=None, score=None,
              measure_last: bool = False, on_step=None) -> GazeResult:
    """The gaze of :func:`gaze` on any head: ``images(state)`` gives ``{side: RGB}`` as the
    cameras see it now, ``move(command)`` sends the command (rad, the servos' frame) and returns
    the new state (the joints reached, or anything ``images`` and ``score`` take); ``cmd`` is
    the command the servos stand at, ``state`` what ``images`` takes there. ``locate(p_l,
    state)`` and ``score(state, target)``, when given, say where the interest point truly is
    and its E_g after each move (a simulation knows; a real head does not). ``measure_last``:
    grab and re-detect after the last move too (the measured E_g of every move,
    :attr:`GazeResult.measured_E_g_px`). ``on_step(result)`` after each move."""
    img = images(state)
    p_l, p_r = interest_point(img["left"], img["right"], w_t, epipolar_check(model, cmd))
    res = GazeResult(locate(p_l, state) if locate else None, p_l, p_r)
    if keep_images:
        res.images["before"] = img
    template, t_at, start_cmd = img, {"left": p_l, "right": p_r}, cmd.copy()
    seen_l, seen_r = p_l, p_r
    c = model.intrinsics.principal_point
    signs = model.joint_signs  # the drive directions, from the model (a flipped drive turns the other way)
    moves = max_iterations if closed_loop else 1
    for it in range(moves):
        believed = cmd  # the controller knows its commands, not the zeros' or the servos' errors
        if method == "eq16":
            new = cmd + eq16(seen_l, seen_r, model.intrinsics, signs)
        elif it > 0:
            # a visual servo: the increments that null the re-detected offsets, model-free
            # (the depth-free closed form), so that the model's errors do not enter
            new = cmd + exact_far(seen_l, seen_r, model.intrinsics, signs)
        else:
            Rm, pm = model.camera_pose("left", believed)
            X = pm + 10.0 * (Rm @ model.intrinsics.rays(np.atleast_2d(seen_l))[0])  # far along the left ray
            if depth:
                Xt = triangulate(model, believed, seen_l, seen_r)
                # a rig far from the model (not calibrated) can triangulate behind a camera: then far
                if all(np.all(np.isfinite(model.project(s, believed, Xt[None]))) for s in SIDES):
                    X = Xt
            new = aim(model, X, believed)
        cmd = new
        state = move(cmd)
        res.commands_rad.append(cmd.copy())
        if score is not None:
            e, d = score(state, res.target_world)
            res.E_g_px.append(e)
            res.offsets_px.append(d)
        last = not closed_loop or it == moves - 1
        if last and not measure_last:
            break
        img = images(state)
        found = redetect(model, template, t_at, start_cmd, cmd, img, w_t)
        if found is None:
            break  # lost, untrusted, or a jump no calibrated move leaves: keep the move made
        seen_l, seen_r = found
        res.measured_E_g_px.append(float(np.linalg.norm(seen_l - c) + np.linalg.norm(seen_r - c)))
        if on_step is not None:
            on_step(res)
        if last or max(np.linalg.norm(seen_l - c), np.linalg.norm(seen_r - c)) < tol_px:
            break
    if keep_images:
        res.images["after"] = images(state)
    return res


def redetect(model: Rig, template: dict, t_at: dict, start_cmd, cmd, img, w_t: int):
    """The interest point again after a move, ``(p_l, p_r)``, or None when it is not to be
    trusted. Its first template (``template[side]``, the first images, at ``t_at[side]``, taken
    at ``start_cmd``), seen as the camera now sees it (warped by the rotation since, K·R·K⁻¹: a
    patch far off the axis is foreshortened there and not here), searched near the principal
    points, where the move should have brought it; None when the left camera's warped and plain
    template disagree by more than :data:`AGREE_PX`. The right image's point by Algorithm 1 from
    the left one now (two views of one moment), held to the right camera's own track of its
    first template: a match the other camera's view of a slanted patch pulls aside (both ways
    alike, so the match back does not see it) is off that track by more than :data:`AGREE_PX`,
    and a correction would chase it. None too when either is lost or farther than
    :data:`MAX_CORRECTION_PX` from the principal point."""
    c = model.intrinsics.principal_point
    Kc, Ki = model.intrinsics.K, np.linalg.inv(model.intrinsics.K)

    def warp(side):
        R0, R1 = model.camera_pose(side, start_cmd)[0], model.camera_pose(side, cmd)[0]
        return Kc @ R1.T @ R0 @ Ki

    new_l = track(template["left"], t_at["left"], img["left"], c, w_t, warp("left"))
    plain = track(template["left"], t_at["left"], img["left"], c, w_t)
    if new_l is None or plain is None or np.linalg.norm(plain - new_l) > AGREE_PX:
        return None
    own_r = track(template["right"], t_at["right"], img["right"], c, w_t, warp("right"))
    if own_r is None:
        return None
    try:
        new_r = refine_match(img["left"], img["right"], new_l,
                             np.array(I.match_in_band(img["left"], img["right"], np.round(new_l), w_t)[:2]) + (new_l - np.round(new_l)), w_t)
        # The right match must match back to the left point, as the first detection's did
        # (interest_point): a repetitive texture fails it. (Not the epipolar line as well: the
        # line is the believed calibration's, and a sample whose calibration is a few pixels off
        # would lose good corrections to it.)
        back = np.array(I.match_in_band(img["right"], img["left"], np.round(new_r), w_t)[:2]) + (new_r - np.round(new_r))
    except ValueError:
        return None
    if new_r is None or max(np.linalg.norm(f - c) for f in (new_l, new_r)) > MAX_CORRECTION_PX:
        return None
    if np.linalg.norm(back - new_l) > 1.0 or np.linalg.norm(own_r - new_r) > AGREE_PX:
        return None
    return new_l, new_r


MAX_CORRECTION_PX = 15.0
"""A re-detection farther than this from the principal point after a move is taken for a lost
track, not corrected for (a calibrated move leaves well under a pixel; the uncalibrated head a
few pixels)."""

CANDIDATES = 8

AGREE_PX = 1.5
"""The closed loop corrects only when the point re-detected with the template warped by the
rotation since and with the template as it was agree within this: where they do not (a
patch whose look changed with the view), a correction would chase the re-detection's error."""


def epipolar_check(model: Rig, joints, tol_px: float = 2.0):
    """A test of a match (p_l, p_r) against the epipolar geometry of the cameras the controller
    believes in: the distance of p_r from the epipolar line of p_l, under ``tol_px``."""
    K = model.intrinsics.K
    Rl, pl = model.camera_pose("left", joints)
    Rr, pr = model.camera_pose("right", joints)
    R = Rr.T @ Rl  # left camera -> right camera
    t = Rr.T @ (pl - pr)
    tx = np.array([[0, -t[2], t[1]], [t[2], 0, -t[0]], [-t[1], t[0], 0]])
    F = np.linalg.inv(K).T @ tx @ R @ np.linalg.inv(K)

    def ok(p_l, p_r) -> bool:
        line = F @ np.array([p_l[0], p_l[1], 1.0])
        return abs(line @ np.array([p_r[0], p_r[1], 1.0])) / math.hypot(line[0], line[1]) <= tol_px

    return ok


def interest_point(left, right, w_t: int, consistent=None) -> tuple[np.ndarray, np.ndarray]:
    """Algorithm 1 with checks: the most salient pixel (FT, Eq. 15) whose match in the right
    image (the band search, refined) matches back to it within a pixel, lies on its epipolar
    line (``consistent(p_l, p_r)``: a template on an occluding edge matches what it shows,
    another depth than its centre's) and whose template has texture; else the next most
    salient, at least a template away, up to
    :data:`CANDIDATES`. The paper takes the first: on a scene whose most salient pixel sits on
    an occluding edge or in a repetitive texture its match is wrong, and so is the gaze. When
    no candidate passes, the first is taken (the paper's)."""
    import cv2

    S = I.ft_saliency(left).astype(np.float64)
    h = w_t // 2 + 1
    H, W = S.shape
    mask = np.zeros_like(S, bool)
    mask[h:H - h, h:W - h] = True
    gray = cv2.cvtColor(left, cv2.COLOR_RGB2GRAY) if left.ndim == 3 else left
    first = None
    for _ in range(CANDIDATES):
        masked = np.where(mask, S, -np.inf)
        iy, ix = np.unravel_index(int(np.argmax(masked)), S.shape)
        if not np.isfinite(masked[iy, ix]):
            break
        p_l = np.array([float(ix), float(iy)])
        try:
            m = I.match_in_band(left, right, p_l, w_t)
            p_r = refine_match(left, right, p_l, np.array(m[:2]), w_t)
            back = np.array(I.match_in_band(right, left, np.round(p_r), w_t)[:2]) + (p_r - np.round(p_r))
        except ValueError:
            p_r, back = None, None
        if p_r is not None and first is None:
            first = (p_l, p_r)
        patch = gray[iy - w_t // 2:iy - w_t // 2 + w_t, ix - w_t // 2:ix - w_t // 2 + w_t]
        if back is not None and np.linalg.norm(back - p_l) <= 1.0 and float(np.std(patch)) > 4.0 and (consistent is None or consistent(p_l, p_r)):
            return p_l, p_r
        yy, xx = np.ogrid[:H, :W]
        mask &= (yy - iy) ** 2 + (xx - ix) ** 2 > w_t ** 2
    if first is None:
        raise ValueError("no interest point whose template fits and matches")
    return first


def refine_match(left, right, p_l, p_r, w_t: int) -> np.ndarray:
    """Algorithm 1's match refined by :func:`cv2.findTransformECC` (an affine warp of the
    template onto the right image, which the two views' slight perspective difference needs):
    the paraboloid on the MSE grid is good to about 0.1 px, the correlation maximised over the
    warp to a few hundredths. Falls back to ``p_r`` when ECC does not converge or moves it by
    over a pixel."""
    import cv2

    g = [cv2.cvtColor(im, cv2.COLOR_RGB2GRAY).astype(np.float32) if im.ndim == 3 else im.astype(np.float32) for im in (left, right)]
    h = w_t // 2
    xl, yl = int(round(p_l[0])), int(round(p_l[1]))
    pad = 4
    xr, yr = int(round(p_r[0])), int(round(p_r[1]))
    H, W = g[1].shape
    if not (h <= xl < g[0].shape[1] - h and h <= yl < g[0].shape[0] - h and h + pad <= xr < W - h - pad and h + pad <= yr < H - h - pad):
        return np.asarray(p_r, float)
    tmpl = g[0][yl - h:yl - h + w_t, xl - h:xl - h + w_t]
    x0, y0 = xr - h - pad, yr - h - pad
    region = g[1][y0:y0 + w_t + 2 * pad, x0:x0 + w_t + 2 * pad]
    warp = np.array([[1, 0, p_r[0] - h - x0], [0, 1, p_r[1] - h - y0]], np.float32)
    try:
        _, warp = cv2.findTransformECC(tmpl, region, warp, cv2.MOTION_AFFINE, (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 100, 1e-6), None, 3)
    except cv2.error:
        return np.asarray(p_r, float)
    # the template pixel (h, h) is p_l rounded; p_l itself is (h + p_l - round(p_l))
    c = np.array([h + p_l[0] - xl, h + p_l[1] - yl, 1.0])
    out = warp.astype(float) @ c + (x0, y0)
    return out if np.linalg.norm(out - p_r) <= 1.0 else np.asarray(p_r, float)


def track(template_image, at, image, near, w_t: int, H=None, reach: int = 3):
    """Where the ``w_t`` template of ``template_image`` at ``at`` is in ``image``, searched
    within ``reach`` template widths of ``near``; None when the window leaves the image.
    ``H``: warp the template image by this homography first (the template is then taken at
    ``H·at``)."""
    import cv2

    h, w = image.shape[:2]
    if H is not None:
        template_image = cv2.warpPerspective(template_image, H, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        a = H @ np.array([at[0], at[1], 1.0])
        at = a[:2] / a[2]
    r = reach * w_t
    x0, y0 = int(max(0, near[0] - r)), int(max(0, near[1] - r))
    x1, y1 = int(min(w, near[0] + r + 1)), int(min(h, near[1] + r + 1))
    if x1 - x0 <= w_t or y1 - y0 <= w_t:
        return None
    crop = image[y0:y1, x0:x1]
    try:
        x, y, _ = I.match_in_band(template_image, _pad_to_height(crop, template_image.shape[0]), at, w_t, band=None)
    except ValueError:
        return None
    if y >= y1 - y0:
        return None
    return refine_match(template_image, image, at, np.array([x + x0, y + y0]), w_t)


def _pad_to_height(img, height):
    """``match_in_band`` wants images of one height: pad the crop below with its edge."""
    import cv2

    return cv2.copyMakeBorder(img, 0, max(0, height - img.shape[0]), 0, 0, cv2.BORDER_REPLICATE) if img.shape[0] < height else img


def scene_point(planes, origin, direction) -> np.ndarray:
    """The nearest point of the scene's planes along a ray (inside a plane's rectangle)."""
    best, hit = np.inf, None
    for pl in planes:
        n = pl.normal
        den = n @ direction
        if abs(den) < 1e-12:
            continue
        t = n @ (np.asarray(pl.origin) - origin) / den
        if not 1e-6 < t < best:
            continue
        x = origin + t * direction
        rel = x - pl.origin
        u, v = rel @ pl.right, rel @ pl.down
        if 0 <= u <= pl.width_m and 0 <= v <= pl.height_m:
            best, hit = t, x
    if hit is None:
        raise ValueError("the ray meets no plane of the scene")
    return hit
