"""Initial-position calibration (Sec. 4): camera poses from a checkerboard, servo zeros from
the calibration rings.

**Rotation (Sec. 4.1, Eq. 4-6).** The checkerboard stands parallel to the rings' plane, which is
parallel to the base's y-z plane (Sec. 4.1), so its orientation in the base frame is known. Its
inner corners are found by :func:`cv2.findChessboardCorners` and refined by
:func:`cv2.cornerSubPix`; the board-to-camera rotation comes from Eq. 5 by least squares: the
homography of the normalised corners ``K⁻¹p`` to the board's (``cv2.findHomography``, all
corners) gives ``s[r1 r2 t]``, and the nearest rotation to ``[r1 r2 r1×r2]`` (SVD) is R. The
camera's error relative to its frame is ``R_err = R_frameᵀ·R_board·R_cbᵀ``, its ZYX angles the
rotation parameters (Eq. 6).

**Translation (Sec. 4.1, Eq. 7-12).** Eq. 9-12 as printed solve one rotation about one axis at a
time for a camera already parallel to the base, and Eq. 9's ``sin α`` takes the sign of M away
(the garbled part). We solve the exact relation instead: for every view k at joint angles q_k,
the camera centre seen from the board, ``C_k`` (board frame), and the design's frame pose
(``R_f(q_k)``, ``F(q_k)``) satisfy ``R_board·C_k + p_board = F(q_k) + R_f(q_k)·o``, linear in the
offset o (the frame's axes) and in the board's unknown position; all views (pan and tilt
rotations from the initial position) go into one least-squares solve. It is Eq. 7-12 for one
rotation, and holds for any number of rotations about any of the joints.

**Servo zeros (Sec. 4.2, Eq. 13).** The ring centre by :func:`cv2.HoughCircles`. Eq. 13
(``γ = arctan|Δ/f|``) is exact only for a point on the principal row or column and a camera that
turns about its optical centre. We solve the exact relation: at commanded zero the joints stand
at the unknown zeros z; the rings' design positions must project where the rings are seen —
four equations (both cameras, x and y), three unknowns (the tilt is shared), by
:func:`scipy.optimize.least_squares` through the rig's own forward kinematics. When a ring is
outside the field of view at zero (Fig. 8), the servos turn by known steps n (pan), m (tilt)
until it is found, and the known steps go into the same equations (the paper's n + γ). A ring
0.25 m ahead cannot tell a pan's zero from an optical centre beside its axis (0.1 mm of offset
looks like 0.023°), and what the pose calibration left of each offset is not known; so the
rings seen at the ideal initial position (Eq. 13's p_c, joints known to be 0) go into the same
solve, with each camera's optical centre across its axis (x, y) as unknowns beside the zeros:
the zeros then rest on the difference of the two views, as Eq. 13's Δ does, whatever the offsets
(and the cameras' residual rotations, which the same two unknowns absorb) left.

**E_t (Eq. 17).** As printed, ``|(φi0 − φj0) − (φi1 − φj1)|`` with φ the angle of a corner's ray
to the optical axis is not zero for a camera that turns about its optical centre (two corners
symmetric about the axis: φ_i = φ_j before, not after). The invariant the paper means is the
angle between the two rays: ``E_t = |∠(r_i0, r_j0) − ∠(r_i1, r_j1)|``, zero for any rotation
about the optical centre whatever the corners' depths, non-zero only by parallax. We use that.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from .rig import JOINTS, SIDES, CameraError, Rig, RigErrors, rot_zyx, zyx_angles
from . import scene as S


class CalibrationError(ValueError):
    """A calibration image in which the pattern is not found. ``field``: where the image came
    from (a manifest's ``pose[3].image``), when known."""

    def __init__(self, message: str, field: str | None = None):
        super().__init__(message)
        self.field = field


# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Board:
    """The checkerboard as placed: ``rows`` x ``cols`` squares of ``square_m``, centred
    ``distance_m`` in front of a camera's initial optical centre, facing the head."""

    rows: int = 8
    cols: int = 11
    square_m: float = 0.015
    distance_m: float = 0.25
    square_px: int = 40

    @property
    def pattern(self) -> tuple[int, int]:
        """Inner corners (per row, per column) as OpenCV takes them."""
        return self.cols - 1, self.rows - 1

    def plane(self, center) -> S.Plane:
        tex = S.checkerboard(self.rows, self.cols, self.square_px)
        width = (self.cols + 1) * self.square_m  # half a square of margin each side
        return S.facing_plane(tex, center, width, name="checkerboard")

    def object_points(self) -> np.ndarray:
        """Inner corners in the board frame (x along rows, y down, z into the board), m, in
        OpenCV's order."""
        ys, xs = np.mgrid[1:self.rows, 1:self.cols]
        return np.column_stack((xs.ravel(), ys.ravel(), np.zeros(xs.size))) * self.square_m


def find_corners(image: np.ndarray, pattern: tuple[int, int]) -> np.ndarray:
    """Sub-pixel inner corners (N, 2) of a checkerboard, OpenCV's order; CalibrationError
    when the board is not found."""
    import cv2

    gray = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY) if image.ndim == 3 else image
    ok, c = cv2.findChessboardCorners(gray, pattern, flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
    if not ok:
        raise CalibrationError(f"no {pattern[0]}x{pattern[1]}-corner checkerboard found")
    c = cv2.cornerSubPix(gray, c, (5, 5), (-1, -1), (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-4))
    c = c.reshape(-1, 2)
    # OpenCV may return the corners in the reverse order (the board is symmetric under 180 deg
    # for even x odd inner corners only up to its colours): put the first one top-left.
    if c[0, 0] + c[0, 1] > c[-1, 0] + c[-1, 1]:
        c = c[::-1].copy()
    if (pattern[0] + pattern[1]) % 2 == 1:  # a board whose colours tell its top from its bottom
        # the square up-left of the first corner is black (the board's first), the one up-right
        # white; a board seen turned by 180 deg has them the other way round
        a, b = c[1] - c[0], c[pattern[0]] - c[0]
        inside = np.array([c[0] - (a + b) / 2, c[0] + (a - b) / 2])
        h, w = gray.shape
        if np.all((inside >= 0) & (inside < [w, h])):
            first, second = (float(gray[int(round(y)), int(round(x))]) for x, y in inside)
            if first > second:
                raise CalibrationError("the checkerboard is seen turned by 180 deg (its black corner square at the "
                                       "bottom right): an upside-down camera's image not turned upright")
    return c


def board_pose(corners: np.ndarray, board: Board, intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """(R_cb, t_cb) of the board in the camera (x_cam = R_cb·x_board + t_cb) from Eq. 5 by
    least squares: the homography of the normalised corners, then the nearest rotation."""
    import cv2

    norm = np.column_stack((intrinsics.undistort(corners), np.ones(len(corners)))) @ np.linalg.inv(intrinsics.K).T
    obj = board.object_points()[:, :2]
    Hm, _ = cv2.findHomography(obj, norm[:, :2] / norm[:, 2:3], 0)
    h1, h2, h3 = Hm[:, 0], Hm[:, 1], Hm[:, 2]
    lam = 2.0 / (np.linalg.norm(h1) + np.linalg.norm(h2))
    if lam * h3[2] < 0:  # the board is in front of the camera
        lam = -lam
    r1, r2, t = lam * h1, lam * h2, lam * h3
    U, _, Vt = np.linalg.svd(np.column_stack((r1, r2, np.cross(r1, r2))))
    R = U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt
    # refine t for the orthonormal R (least squares over all corners, the same equations)
    ok, rvec, tvec = cv2.solvePnP(board.object_points(), intrinsics.undistort(corners), intrinsics.K, None,
                                  cv2.Rodrigues(R)[0], t.reshape(3, 1), useExtrinsicGuess=True, flags=cv2.SOLVEPNP_ITERATIVE)
    return cv2.Rodrigues(rvec)[0], tvec.ravel()


def board_in_world(plane: S.Plane | None = None) -> np.ndarray:
    """The board frame's axes in the base frame: its orientation, known by construction (Sec.
    4.1: parallel to the rings' plane, the base's y-z plane, facing the head, top edge up)."""
    if plane is None:
        plane = S.facing_plane(np.zeros((2, 2, 3), np.uint8), np.zeros(3), 1.0)
    return np.column_stack((plane.right, plane.down, plane.normal))


# --------------------------------------------------------------------------------------------
@dataclass
class PoseCalibration:
    """Per camera: the estimated rotation and offset (and the views they came from)."""

    estimates: dict = field(default_factory=dict)
    views: dict = field(default_factory=dict)
    """{side: [(joints, corners)]}"""
    residual_rotation_rad: dict = field(default_factory=dict)
    """What the joint refinement found left after the first rotation adjustment."""


TRANSLATION_VIEWS_DEG = ((0, 0), (0, 5), (0, -5), (0, 10), (0, -10), (4, 0), (-4, 0), (7, 0), (-7, 0), (4, 5), (-4, -5))
"""(tilt, pan) increments from the initial position of the translation calibration's views."""


def view_command(side: str, tilt_deg: float, pan_deg: float) -> np.ndarray:
    """The joint command (rad) of a (tilt, pan) increment for one camera's pan."""
    cmd = np.zeros(3)
    cmd[0], cmd[1 if side == "left" else 2] = math.radians(tilt_deg), math.radians(pan_deg)
    return cmd


def rotation_from_corners(model: Rig, side: str, corners: np.ndarray, board: Board, joints=np.zeros(3)) -> np.ndarray:
    """Eq. 4-6: the camera's rotation relative to its frame (ZYX angles, rad) from the board's
    corners in one view at ``joints`` (the initial position: q = 0)."""
    R_f, _ = model.frame_pose(side, joints)
    R_cb, _ = board_pose(corners, board, model.intrinsics)
    return zyx_angles(R_f.T @ board_in_world() @ R_cb.T)


def pose_from_views(model: Rig, side: str, board: Board, views, rotation0_rad=(0.0, 0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 7-12 in their exact form, then refined jointly (see the module docstring).

    Args:
        model: The design's rig (only its kinematics and intrinsics are used).
        side: The camera.
        board: The checkerboard (its orientation known, its position not).
        views: ``[(command, corners)]``: joint angles (rad) the calibration believes, and the
            corners seen there.
        rotation0_rad: The camera's rotation relative to its frame as the images were taken
            (ZYX, rad): what the rotation step found, or zero after the modules were turned.

    Returns:
        (rotation, offset, rms): the camera's rotation relative to its frame (ZYX, rad) and its
        optical centre's offset (m), both in the upright camera frame; the corners' RMS
        reprojection error after the fit, px.
    """
    Rwb = board_in_world()
    A, b = [], []
    for cmd, corners in views:
        R_cb, t_cb = board_pose(corners, board, model.intrinsics)
        C = -R_cb.T @ t_cb  # camera centre in the board frame
        R_f, F = model.frame_pose(side, cmd)
        # Rwb·C + p_board = F + R_f·o  ->  [R_f, -I] [o; p_board] = Rwb·C - F
        A.append(np.hstack((R_f, -np.eye(3))))
        b.append(Rwb @ C - F)
    A = np.vstack(A)
    sv = np.linalg.svd(A, compute_uv=False)
    if sv[-1] < 1e-3 * sv[0]:
        raise CalibrationError(f"the {side} camera's pose views do not fix its optical centre: "
                               "they need rotations about both the tilt and the pan axis")
    x, *_ = np.linalg.lstsq(A, np.concatenate(b), rcond=None)
    # Refined jointly over every corner of every view (a bundle adjustment with the
    # kinematics: the camera's rotation, its offset, the board's position; its orientation is
    # known): a single view's rotation is weak (a small board tilts with its position), the
    # views at known increments pin it.
    return _bundle(model, side, board, views, np.asarray(rotation0_rad, float), x[:3], x[3:])


def calibrate_camera_poses(rig: Rig, drive, board: Board | None = None, views_deg=TRANSLATION_VIEWS_DEG,
                           render_kw: dict | None = None) -> PoseCalibration:
    """Sec. 4.1 on a rig at its initial position: rotations from the board at q = 0, then the
    pose modules turned; offsets from views at known pan/tilt increments, then moved.

    Args:
        rig: The rig as built (it renders the images; the estimates use only its design).
        drive: Moves the joints to physical angles (:class:`~headdesign.gaze.servo_drive.ServoDrive`
            or :func:`exact_drive`): increments from the initial position are commanded, the
            joints reach them within the servos' static error.
        board: The checkerboard.
        views_deg: (tilt, pan) increments, deg.

    Returns:
        The calibration and the rig after both adjustments (``(cal, rig)``).
    """
    board = board or Board()
    kw = render_kw or {}
    model = rig.with_errors(RigErrors())
    cal = PoseCalibration()

    # every view's joints at once where the drive can batch them (each view is its own move
    # from the initial position: the same joints as one at a time, the drive left as the last)
    drive = _prefetched(drive, [np.zeros(3)] * len(SIDES) + [view_command(s, *v) for s in SIDES for v in views_deg])

    def look(r: Rig, side: str, cmd) -> np.ndarray:
        plane = board.plane(_in_view(r, side, board.distance_m))
        return find_corners(S.render([plane], r.intrinsics, *r.world_to_camera(side, drive(cmd)), **kw), board.pattern)

    est_rot = {s: CameraError(tuple(rotation_from_corners(model, s, look(rig, s, np.zeros(3)), board))) for s in SIDES}
    rig_r = rig.adjusted(est_rot, offset=False)
    est = {}
    for side in SIDES:
        views = [(cmd, look(rig_r, side, cmd)) for cmd in (view_command(side, *v) for v in views_deg)]
        d_rot, off, _ = pose_from_views(model, side, board, views)
        R_total = rot_zyx(est_rot[side].rotation_rad) @ rot_zyx(d_rot)  # R_err = R_adjusted · dR
        est[side] = CameraError(tuple(zyx_angles(R_total)), tuple(off))
        cal.residual_rotation_rad[side] = d_rot
        cal.views[side] = views
    cal.estimates = est
    # the modules turned again by what the refinement found, then moved
    rig_t = rig_r.adjusted({s: CameraError(tuple(cal.residual_rotation_rad[s]), est[s].offset_m) for s in SIDES})
    return cal, rig_t


def _bundle(model: Rig, side: str, board: Board, views, rotation0, offset0, p_board0):
    """Least squares of the corners' reprojection over all views: unknowns the camera's
    rotation relative to its frame (from ``rotation0``), its offset, the board's position.
    Returns (rotation ZYX, offset, RMS reprojection error px)."""
    from scipy.optimize import least_squares

    Rwb = board_in_world()
    obj = board.object_points()
    seen = np.vstack([model.intrinsics.undistort(v[1]) for v in views])
    frames = [model.frame_pose(side, v[0]) for v in views]
    K = replace(model.intrinsics, distortion=())
    R0 = rot_zyx(rotation0)

    def residual(x):
        Rc0 = R0 @ rot_zyx(x[:3])
        out = []
        W = obj @ Rwb.T + x[6:9]
        for R_f, F in frames:
            P = (W - (F + R_f @ x[3:6])) @ (R_f @ Rc0)
            out.append(K.project(P))
        return (np.vstack(out) - seen).ravel()

    sol = least_squares(residual, np.concatenate((np.zeros(3), offset0, p_board0)), x_scale=np.r_[[1e-3] * 3, [1e-3] * 3, [1e-2] * 3])
    rms = float(np.sqrt(np.mean(sol.fun.reshape(-1, 2) ** 2) * 2))
    return zyx_angles(R0 @ rot_zyx(sol.x[:3])), sol.x[3:6], rms


def _in_view(rig: Rig, side: str, distance_m: float) -> np.ndarray:
    """Where the board goes: in its plane (parallel to the rings', ``distance_m`` ahead of the
    camera's frame), slid to where the camera as built looks at the initial position — as a
    person does who slides it until it fills the view. Its orientation, what the calibration
    relies on, is unchanged; its position is an unknown of the calibration."""
    R_f, p_f = rig.frame_pose(side, np.zeros(3))
    R, p = rig.camera_pose(side, np.zeros(3))
    x = p_f[0] + distance_m
    return p + R[:, 2] * (x - p[0]) / R[0, 2]


def from_initial_position(drive):
    """A drive for Sec. 4.1 (``drive``: a :class:`~headdesign.gaze.servo_drive.ServoDrive`
    or anything with ``zeros``, ``at`` and a call): for each view the servos are first brought
    to the ideal initial position (q = 0, by other means: the paper's order), then moved by the
    commanded increment from there; returns the joints' physical angles. With a drive that
    batches moves (``moves``, as :class:`ServoDrive` does), ``move.many(increments)`` gives
    the joints of several views at once, as many calls in turn would."""
    def move(increment):
        start = -drive.zeros
        return drive.at(start)(start + np.asarray(increment, float))

    if hasattr(drive, "moves"):
        def many(increments):
            start = -drive.zeros
            return drive.at(start).moves([start + np.asarray(i, float) for i in increments])
        move.many = many
    return move


def from_zero(drive):
    """A drive for Sec. 4.2: from rest at the servos' commanded zero to each command (with
    ``many`` as :func:`from_initial_position`'s)."""
    def move(command):
        return drive.at(np.zeros(3))(command)

    if hasattr(drive, "moves"):
        move.many = lambda commands: drive.at(np.zeros(3)).moves(commands)
    return move


def _prefetched(drive, commands):
    """``drive``, its joints for ``commands`` computed in one batch first when it can
    (``drive.many``: every call a move of its own from one start, so the joints of a command do
    not depend on the calls before); a command not among them is driven. The servos are left
    where the last of ``commands`` leaves them: list last the command the caller drives last."""
    many = getattr(drive, "many", None)
    if many is None or not commands:
        return drive
    cmds = [np.asarray(c, float) for c in commands]
    table = {c.tobytes(): q for c, q in zip(cmds, many(cmds))}

    def move(command):
        q = table.get(np.asarray(command, float).tobytes())
        return q.copy() if q is not None else drive(command)
    return move


def exact_drive(q_cmd) -> np.ndarray:
    """Joints that reach exactly what they are told (an ideal servo, the initial position as 0)."""
    return np.asarray(q_cmd, float)


# --------------------------------------------------------------------------------------------
def ray_angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angles (rad) between rays a and b, row by row."""
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, axis=-1))


E_T_GROUPS_DEG = ((3, 2), (5, 3), (8, 5), (12, 9), (15, 13), (20, 16))
"""Sec. 6.2.2: six groups of (horizontal-axis, vertical-axis) rotations, deg."""

E_T_PAIRS = ((0, 69), (9, 60), (20, 44))
"""Corner index pairs (OpenCV order on a 10 x 7 grid): the diagonals and a middle pair, as
LA-LB, LC-LD, LE-LF of Fig. 15 span the board."""


def e_t(rig: Rig, drive, side: str, board: Board, groups_deg=E_T_GROUPS_DEG, pairs=E_T_PAIRS, render_kw=None) -> np.ndarray:
    """Eq. 17 (the ray-angle form, see the module docstring) per group: the largest over the
    corner pairs, rad. For each group the board stands ``board.distance_m`` away along the
    optical axis of half the group's rotation, so that it is whole in both views."""
    kw = render_kw or {}
    pan_i = 1 if side == "left" else 2

    def group_command(tilt_deg, pan_deg):
        cmd = np.zeros(3)
        cmd[0], cmd[pan_i] = math.radians(tilt_deg), math.radians(pan_deg)
        return cmd

    drive = _prefetched(drive, [c for g in groups_deg for c in (np.zeros(3), group_command(*g))])
    out = []
    for tilt_deg, pan_deg in groups_deg:
        cmd = group_command(tilt_deg, pan_deg)
        R_h, p_h = rig.frame_pose(side, cmd / 2)
        plane = board.plane(p_h + R_h[:, 2] * board.distance_m)
        r = []
        for c in (np.zeros(3), cmd):
            img = S.render([plane], rig.intrinsics, *rig.world_to_camera(side, drive(c)), **kw)
            r.append(rig.intrinsics.rays(find_corners(img, board.pattern)))
        i, j = np.array(pairs).T
        out.append(float(np.max(np.abs(ray_angle(r[0][i], r[0][j]) - ray_angle(r[1][i], r[1][j])))))
    return np.array(out)


# --------------------------------------------------------------------------------------------
def ring_centres(rig: Rig, distance_m: float) -> dict:
    """The calibration rings' centres in the base frame: straight ahead of each camera's frame
    at the initial position, ``distance_m`` in front of the tilt axis (the design's
    ``calibration_distance_m``)."""
    out = {}
    for side in SIDES:
        R_f, p_f = rig.frame_pose(side, np.zeros(3))
        axis = R_f[:, 2]
        out[side] = p_f + axis * (distance_m - p_f[0]) / axis[0]
    return out


RING_WIDTH = {"left": 0.25, "right": 0.45}
"""Each ring's width as a fraction of its outer radius: the two rings differ, so that a camera
knows its own whatever the other is doing in its view (the inner-to-outer radius ratio of a
ring survives perspective to second order)."""


def ring_planes(rig: Rig, distance_m: float, diameter_m: float = 0.06) -> list:
    return [S.facing_plane(S.ring_texture(ring_frac=RING_WIDTH[s]), c, diameter_m / 0.95, name=f"{s}_ring")
            for s, c in ring_centres(rig, distance_m).items()]


def find_rings(image: np.ndarray, radius_px: tuple[int, int] | None = None, with_ratio: bool = False) -> list:
    """The centres (x, y) of the whole rings in an image, left to right (with ``with_ratio``:
    (centre, inner/outer radius ratio) pairs): circles by
    :func:`cv2.HoughCircles`, each refined to sub-pixel by the centroid of the dark pixels
    within 1.2 radii (Hough's centre is good to about a pixel). A ring cut by the image border
    is not measured."""
    import cv2

    gray = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY) if image.ndim == 3 else image
    g = cv2.GaussianBlur(gray, (5, 5), 1.2)
    lo, hi = radius_px or (8, 200)
    found = cv2.HoughCircles(g, cv2.HOUGH_GRADIENT, dp=1, minDist=40, param1=120, param2=30, minRadius=lo, maxRadius=hi)
    out = []
    h, w = gray.shape
    for x, y, r in ([] if found is None else found[0]):
        if not (1.2 * r <= x <= w - 1 - 1.2 * r and 1.2 * r <= y <= h - 1 - 1.2 * r):
            continue
        found_ = _ring_centre(gray, x, y, r)
        if found_ is not None and all(np.linalg.norm(found_[0] - o[0]) > r for o in out):  # one per ring (Hough can answer twice)
            out.append(found_)
    out.sort(key=lambda c: c[0][0])
    return out if with_ratio else [c for c, _ in out]


def _conic(ellipse) -> np.ndarray:
    """The 3x3 conic matrix of an OpenCV ellipse ((cx, cy), (width, height), angle deg)."""
    (cx, cy), (w, h), ang = ellipse
    a, b, t = w / 2, h / 2, math.radians(ang)
    c, s = math.cos(t), math.sin(t)
    R = np.array([[c, -s], [s, c]])
    A = R @ np.diag([1 / a**2, 1 / b**2]) @ R.T
    ctr = np.array([cx, cy])
    Q = np.zeros((3, 3))
    Q[:2, :2] = A
    Q[:2, 2] = Q[2, :2] = -A @ ctr
    Q[2, 2] = ctr @ A @ ctr - 1
    return Q


def _ring_centre(gray, x, y, r) -> np.ndarray | None:
    """The image of the ring's centre, exact under perspective: ellipses fitted
    (:func:`cv2.fitEllipse`) to the ring's outer and inner edges are the images of two
    concentric circles, and the image of their centre is the eigenvector of ``Q1⁻¹·Q2`` for
    its single eigenvalue (the other two are equal). Neither the centroid of the dark pixels
    (a ring seen obliquely is denser on its near side) nor an ellipse's centre (off by
    f·(r/d)²·tan θ, 2 px for this ring at 16 deg) is the projected centre."""
    import cv2

    y0, x0 = max(0, int(y - 2.8 * r)), max(0, int(x - 2.8 * r))
    patch = gray[y0:int(y + 2.8 * r) + 1, x0:int(x + 2.8 * r) + 1]
    dark = (patch < 80).astype(np.uint8)  # between the ring (30) and the grey background (128)
    contours, hier = cv2.findContours(dark, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_NONE)
    outer = inner = None
    for k, cnt in enumerate(contours):
        if hier[0][k][3] != -1 or len(cnt) < 20:
            continue  # outer boundaries only
        bx, by, bw, bh = cv2.boundingRect(cnt)
        if bx + x0 <= 0 or by + y0 <= 0 or bx + x0 + bw >= gray.shape[1] or by + y0 + bh >= gray.shape[0]:
            continue  # cut by the image border: its ellipse would be wrong
        e = cv2.fitEllipse(cnt)
        a = max(e[1]) / 2  # Hough may have found the ring's outer or its inner edge
        if 0.7 * r < a < 2.6 * r and np.hypot(e[0][0] + x0 - x, e[0][1] + y0 - y) < 0.3 * a:
            outer, child = e, hier[0][k][2]
            while child != -1:  # the ring's hole
                if len(contours[child]) >= 20:
                    inner = cv2.fitEllipse(contours[child])
                    break
                child = hier[0][child][0]
            break
    if outer is None or inner is None:
        return None
    w, V = np.linalg.eig(np.linalg.inv(_conic(outer)) @ _conic(inner))
    w, V = w.real, V.real
    k = int(np.argmax([min(abs(w[i] - w[j]) for j in range(3) if j != i) for i in range(3)]))
    v = V[:, k]
    return np.array([v[0] / v[2] + x0, v[1] / v[2] + y0]), max(inner[1]) / max(outer[1])


def find_ring(image: np.ndarray, side: str, radius_px: tuple[int, int] | None = None) -> np.ndarray | None:
    """The centre of a camera's own calibration ring, or None: the ring whose inner-to-outer
    radius ratio is nearest its own (:data:`RING_WIDTH`), if within half the two rings'
    difference."""
    own = 1 - RING_WIDTH[side]
    other = 1 - RING_WIDTH["right" if side == "left" else "left"]
    best = min(find_rings(image, radius_px, with_ratio=True), key=lambda c: abs(c[1] - own), default=None)
    if best is None or abs(best[1] - own) > abs(own - other) / 2:
        return None
    return best[0]


@dataclass
class ZeroCalibration:
    estimated_rad: dict
    eq13_rad: dict
    """The paper's Eq. 13 from the same images (the small-angle form), for comparison."""
    steps_rad: dict
    """The n, m of Fig. 8 that brought the rings into view."""
    p_c: dict
    p_0: dict
    centre_offset_m: dict = field(default_factory=dict)
    """{side: (x, y)}: the optical centre across its axis that the joint solve found (what the
    pose adjustment left, with the residual rotation's look-alike), m."""


SEARCH_STEPS_DEG = (0, 10, -10, 20, -20, 30, -30, 40, -40)


def calibrate_servo_zeros(rig: Rig, drive, distance_m: float, render_kw=None, initial_q=None) -> ZeroCalibration:
    """Sec. 4.2 (see the module docstring). ``drive`` maps a command to the joints' physical
    angles (zeros and static error included); the rig's cameras are already adjusted (it
    renders the images; the solve knows only its design). ``initial_q``: the physical joints
    at which the head stands when it is put at its ideal initial position by other means (the
    Sec. 4.1 drive's; default exactly 0), where p_c is seen; the solve takes them as 0."""
    kw = render_kw or {}
    rings = ring_planes(rig, distance_m)

    def look(side, q):
        return find_ring(S.render(rings, rig.intrinsics, *rig.world_to_camera(side, q), **kw), side)

    q_c = np.zeros(3) if initial_q is None else np.asarray(initial_q, float)
    p_c = {s: look(s, q_c) for s in SIDES}  # the ideal initial position: q = 0
    if any(v is None for v in p_c.values()):
        raise CalibrationError("a calibration ring is not seen at the initial position")
    steps, p_0 = zero_search(look, drive)
    model = rig.with_errors(RigErrors())  # the design, its cameras as adjusted: what the solve knows
    est, centre = solve_zeros(model, [(s, steps, p_0[s]) for s in SIDES], distance_m, initial=p_c, with_offsets=True)
    return ZeroCalibration(est, eq13_zeros(model, steps, p_c, p_0), {j: float(steps[i]) for i, j in enumerate(JOINTS)}, p_c, p_0,
                           centre)


def zero_search(look, drive, steps_deg=SEARCH_STEPS_DEG):
    """Fig. 8: from the servos' zero, turn by known steps until both rings are seen — for each
    tilt step m, each pan on its own (the two pans are independent) by steps n. ``look(side,
    q)`` is the ring centre seen at physical joints q (or None), ``drive(command)`` the joints
    a command reaches. Returns (the steps, rad; {side: ring centre}) at the one command where
    both are seen; CalibrationError when none is within the steps.

    With a drive that batches (``drive.many``, every command a move from the servos' zero), the
    joints of every pan step of one tilt step are computed at once; the command the images are
    compared at, and on failure the last one tried, are driven after them, so that the servos
    are left as the calls in turn leave them."""
    def step_for(m, i, n):
        step = np.radians([m, 0.0, 0.0])
        step[i] = math.radians(n)
        return step

    last = None
    for m in steps_deg:
        found = {}
        pans = (("left", 1), ("right", 2))
        move = _prefetched(drive, [step_for(m, i, n) for _, i in pans for n in steps_deg])
        for side, i in pans:
            for n in steps_deg:
                last = step_for(m, i, n)
                if look(side, move(last)) is not None:
                    found[side] = n
                    break
        if len(found) == 2:
            steps = last = np.radians([m, found["left"], found["right"]])
            q = drive(steps)
            p_0 = {s: look(s, q) for s in SIDES}  # both at the one command the solve uses
            if all(v is not None for v in p_0.values()):
                return steps, p_0
    if last is not None and getattr(drive, "many", None) is not None:
        drive(last)
    raise CalibrationError(f"the rings are not found within ±{max(steps_deg)} deg of the servos' zeros")


def solve_zeros(model: Rig, observations, distance_m: float, initial: dict | None = None, with_offsets: bool = False):
    """The servos' zero offsets (rad) from where the rings are seen: ``observations``
    ``[(side, command, ring centre px)]``, commands from the servos' zero (rad). At a command
    the joints stand at command + zero; the rings' design positions must project where they
    are seen — two equations per observation, three unknowns (the tilt is shared), through
    the model's forward kinematics.

    ``initial`` ({side: ring centre px}, Eq. 13's p_c): where each ring is seen at the ideal
    initial position (joints 0). Then each camera's optical centre across its axis (x, y of its
    upright frame, m) is solved with the zeros — two more equations and two more unknowns per
    camera — so that what the pose calibration left of the offsets (unknown: its error) does not
    pass into the zeros. With ``with_offsets``: (zeros, {side: (x, y)}) ."""
    from scipy.optimize import least_squares

    centres = ring_centres(model, distance_m)
    if {s for s, _, _ in observations} != set(SIDES):
        raise CalibrationError("the servo zeros need each camera's ring seen at least once")
    base = {s: model.errors.camera(s) for s in SIDES}
    n_off = 4 if initial is not None else 0

    def rig_for(x):
        if not n_off:
            return model
        cams = {s: replace(base[s], offset_m=tuple(base[s].o + np.array([x[3 + 2 * i], x[4 + 2 * i], 0.0])))
                for i, s in enumerate(SIDES)}
        return model.with_errors(replace(model.errors, left=cams["left"], right=cams["right"]))

    def residual(x):
        m = rig_for(x)
        out = [m.project(s, np.asarray(cmd) + x[:3], centres[s][None])[0] - np.asarray(p) for s, cmd, p in observations]
        if n_off:
            out += [m.project(s, np.zeros(3), centres[s][None])[0] - np.asarray(initial[s]) for s in SIDES]
        return np.concatenate(out)

    sol = least_squares(residual, np.zeros(3 + n_off), x_scale=np.r_[[0.1] * 3, [1e-3] * n_off])
    if not np.all(np.isfinite(sol.fun)):
        raise CalibrationError("a ring seen where the design puts it behind the camera")
    zeros = {j: float(sol.x[i]) for i, j in enumerate(JOINTS)}
    if not with_offsets:
        return zeros
    return zeros, {s: (tuple(float(v) for v in sol.x[3 + 2 * i:5 + 2 * i]) if n_off else (0.0, 0.0)) for i, s in enumerate(SIDES)}


def eq13_zeros(model: Rig, steps, p_c: dict, p_0: dict) -> dict:
    """The paper's Eq. 13 (the small-angle form) from the ring centres at the initial
    position (``p_c``) and at the search steps from the zeros (``p_0``), for comparison. Signs by
    Sec. 4.2's convention (positive pan turns left, positive tilt up; a joint turned by γ (left,
    up) moves the ring by f·tan γ (right, down): zero = atan(Δ/f) − step, the paper's n + γ),
    times each joint's drive direction from the model (:attr:`Rig.joint_signs`)."""
    f = model.intrinsics.fx_px
    sg = dict(zip(JOINTS, model.joint_signs))
    dl, dr = p_0["left"] - p_c["left"], p_0["right"] - p_c["right"]
    return {"left_pan": sg["left_pan"] * math.atan(dl[0] / f) - steps[1], "right_pan": sg["right_pan"] * math.atan(dr[0] / f) - steps[2],
            "tilt": sg["tilt"] * math.atan((dl[1] + dr[1]) / 2 / f) - steps[0]}


ZEROING_GROUPS_DEG = (3, 5, 6, 15, 10, 13)
"""Sec. 6.2.2's "rotating-zeroing" groups: all servos turn by this much, then back to zero."""


def rotating_zeroing(rig: Rig, drive_from, distance_m: float, p_c: dict, groups_deg=ZEROING_GROUPS_DEG, render_kw=None) -> dict:
    """E_l, E_r (Table 2): the distance of the ring centre from p_c after each group's
    rotation and return to zero, px. ``drive_from(start_cmd, cmd)`` moves from one command to
    another (the static error depends on where a move starts)."""
    kw = render_kw or {}
    rings = ring_planes(rig, distance_m)
    out = {s: [] for s in SIDES}
    for g in groups_deg:
        q = drive_from(np.radians([g, g, g]), np.zeros(3))
        for s in SIDES:
            p = find_ring(S.render(rings, rig.intrinsics, *rig.world_to_camera(s, q), **kw), s)
            out[s].append(float(np.linalg.norm(p - p_c[s])) if p is not None else math.inf)
    return out
