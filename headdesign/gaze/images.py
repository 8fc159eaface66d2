"""Calibration from real images (``kind = "calibration_images"``): the same Sec. 4 estimates
as the virtual rig's, from a folder of PNG/JPG images and a manifest of the joint angles each
was taken at — so the code calibrates hardware.

The manifest::

    schema_version = 1
    kind = "calibration_images"
    title = "BBCPD #3, 2026-12-16"
    design = "../designs/bbcpd.toml"   # relative to this file
    images_upright = true              # false: a camera the design mounts upside down delivers
                                       # its images unturned; they are turned by 180 deg here
    adjusted_before_zero = true        # the pose modules were adjusted by the pose result
                                       # before the [[zero]] images were taken (the paper's order)
    [camera]    # the cameras' intrinsics (both alike): width_px, height_px, focal_px,
                # principal_px, distortion; defaults: Sec. 6.1
    [board]     # rows = 8, cols = 11 (squares), square_mm = 15
    [rings]     # distance_m: the rings' plane ahead of the tilt axis (default: the design's)

    # Sec. 4.1: the head at its ideal initial position (q = 0, found by other means), then
    # turned by known increments (commanded, deg); the pose modules untouched meanwhile. Each
    # camera needs one image at q = 0 and views about both the tilt and its pan axis.
    [[pose]]
    camera = "left"
    image = "pose/left_00.png"         # relative to this file
    joints_deg = { tilt = 0.0, left_pan = 0.0 }   # joints not named: 0

    # Sec. 4.2, optional but recommended: the rings seen with the head at its ideal initial
    # position (Eq. 13's p_c; no joints: they are 0 by definition). With one per camera the
    # zero solve takes each camera's optical centre across its axis as unknowns too, so that
    # what the pose calibration left of the offsets does not pass into the zeros.
    [[initial]]
    camera = "left"
    image = "initial/left.png"

    # Sec. 4.2: commands from the servos' zero (the n, m of Fig. 8) at which the rings were
    # looked for; an image in which the camera's own ring is not found is listed, not used.
    [[zero]]
    camera = "left"
    image = "zero/left_00.png"
    joints_deg = { tilt = 10.0, left_pan = 0.0, right_pan = 10.0 }

Every image is checked when the manifest is loaded: it exists, OpenCV reads it, and it has the
camera's size. A checkerboard that is not found in a pose image is bad input, naming the image.

The estimates are :mod:`headdesign.gaze.calibrate`'s, from the same functions the virtual rig
uses: the rotation from the q = 0 view (Eq. 4-6), the offset from every view by the exact form
of Eq. 7-12 and the joint refinement, and the zeros by the exact solve of Sec. 4.2 through the
design's kinematics (every image in which a ring is seen adds two equations; with the
``[[initial]]`` images, jointly with each optical centre across its axis). One difference
from the virtual procedure: the pose images are all taken before any adjustment, so the
rotation the q = 0 view finds is the refinement's starting point rather than a turn of the
modules between the two sets of images.

:func:`write_calibration_images` renders such a folder from a virtual rig (``headdesign gaze
STUDY.toml --save-images DIR``): what a real session would capture, with a manifest, so that
the hardware route is tested against injected errors.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .._frozen import freeze_fields
from .._ranges import BOARD_SQUARE_MM, CALIBRATION_DISTANCE_M, COMMAND_DEG, Range
from .._toml import Reader
from ..errors import StudyError
from .calibrate import (Board, CalibrationError, eq13_zeros, find_corners, find_ring, pose_from_views, ring_centres,
                        rotation_from_corners, solve_zeros)
from .camera import Intrinsics
from .rig import ADJUST_OFFSET_STEP_M, ADJUST_ROTATION_STEP_RAD, JOINTS, SIDES, CameraError, Rig, RigErrors, zyx_angles

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")
MAX_REPROJECTION_RMS_PX = 1.0
"""The corners' reprojection RMS a calibration from images accepts. A detected corner is good to
about 0.1 px (0.11 px RMS on the virtual rig's images with its sensor noise), and a lens
calibrated by ``cv2.calibrateCamera`` leaves a few tenths; 1 px is ten times the detection's
noise and, at the paper's f = 532 px, an angle of 0.11 deg (five counts of the 14-bit encoder).
Above it the images disagree with their joint angles, the design or the intrinsics (a wrong
``joints_deg``, a board moved between images) by more than the calibration resolves, and its
result is not to be used."""


@dataclass(frozen=True)
class Shot:
    """One image of the manifest: which camera, the file, the joint command (rad) and the
    manifest field it came from (for error messages)."""

    camera: str
    image: Path
    command: tuple
    field: str


@dataclass(frozen=True)
class ImageManifest:
    path: Path
    title: str
    design: Path
    intrinsics: Intrinsics
    board: Board
    ring_distance_m: float | None
    images_upright: bool
    adjusted_before_zero: bool
    pose: tuple
    zero: tuple
    initial: tuple = ()
    """Ring images at the ideal initial position (joints 0), at most one per camera."""

    def __post_init__(self):
        freeze_fields(self)


def read_image(manifest_path, shot: Shot, intrinsics: Intrinsics, upside_down: bool = False) -> np.ndarray:
    """The image of a shot as RGB uint8, upright; a StudyError naming the shot's field when
    it is missing, unreadable or not the camera's size."""
    import cv2

    p = shot.image
    if p.suffix.lower() not in IMAGE_SUFFIXES:
        raise StudyError(manifest_path, shot.field, f"{p.name}: a PNG or JPG image (.png, .jpg), got {p.suffix or 'no suffix'}")
    if not p.is_file():
        raise StudyError(manifest_path, shot.field, f"image file {p} not found (relative to the manifest)")
    from .._io import captured_stderr

    with captured_stderr() as said:  # libpng and libjpeg write their complaints straight to fd 2
        bgr = cv2.imread(str(p), cv2.IMREAD_COLOR)
    if bgr is None:  # a warning beside a decoded image is the library's business, not the user's
        why = " ".join(said().split())
        raise StudyError(manifest_path, shot.field, f"{p.name}: not an image OpenCV can read" + (f" ({why[:200]})" if why else ""))
    h, w = bgr.shape[:2]
    if (w, h) != intrinsics.size:
        raise StudyError(manifest_path, shot.field, f"{p.name} is {w} x {h} px; the camera's is {intrinsics.width_px} x "
                                                    f"{intrinsics.height_px} (camera.width_px, camera.height_px)")
    rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    return np.ascontiguousarray(rgb[::-1, ::-1]) if upside_down else rgb


def _shots(path, r: Reader, key: str, intrinsics: Intrinsics, joints: bool = True) -> tuple:
    """The ``[[key]]`` images; ``joints``: each names its ``joints_deg`` (required), else none
    may (taken at the initial position, joints 0 by definition)."""
    entries = r.t.get(key, [])
    if not isinstance(entries, list) or any(not isinstance(e, dict) for e in entries):
        raise StudyError(path, key, f"an array of tables ([[{key}]]), got {type(entries).__name__}")
    out = []
    for k, e in enumerate(entries):
        er = Reader(path, e, f"{key}[{k}].", StudyError)
        er.allow({"camera", "image", "joints_deg"} if joints else {"camera", "image"})
        cam = er.str("camera")
        if cam not in SIDES:
            raise er.err("camera", f"one of {', '.join(SIDES)}, got {cam!r}")
        if not joints:
            out.append(Shot(cam, path.parent / er.str("image"), (0.0, 0.0, 0.0), f"{key}[{k}].image"))
            continue
        # Required: an image without its joint angles would be read as taken at q = 0. The
        # joints that move this camera (the tilt and its own pan) are required in it; the
        # other pan, which does not move it, is 0 when not named.
        if "joints_deg" not in er.t:
            raise er.err("joints_deg", "missing: the joint command the image was taken at, e.g. "
                                       f"joints_deg = {{ tilt = 0.0, {cam}_pan = 0.0 }} (deg)")
        jr = Reader(path, er.table("joints_deg"), f"{key}[{k}].joints_deg.", StudyError)
        jr.allow(set(JOINTS))
        q = []
        for j in JOINTS:
            moves_it = j == "tilt" or j == f"{cam}_pan"
            v = jr.float(j, Reader._REQUIRED if moves_it else 0.0, within=COMMAND_DEG)
            q.append(math.radians(v))
        out.append(Shot(cam, path.parent / er.str("image"), tuple(q), f"{key}[{k}].image"))
    return tuple(out)


def load_image_manifest(path: Path, doc: dict) -> ImageManifest:
    """Read and check a manifest (see the module docstring), every image included."""
    from .camera import read_camera

    r = Reader(path, doc, "", StudyError)
    r.allow({"schema_version", "kind", "title", "design", "images_upright", "adjusted_before_zero", "camera", "board", "rings", "pose", "zero", "initial"})
    design = r.existing_file("design", "design file", "the manifest")
    flags = {}
    for k in ("images_upright", "adjusted_before_zero"):
        v = doc.get(k, True)
        if not isinstance(v, bool):
            raise StudyError(path, k, f"must be true or false, got {v!r}")
        flags[k] = v
    intrinsics = read_camera(path, r.table("camera", default={}))
    b = Reader(path, r.table("board", default={}), "board.", StudyError)
    b.allow({"rows", "cols", "square_mm"})
    squares = Range(3, 40, "squares")  # OpenCV finds no inner corners of fewer; 40 fill 640 px at 16 px a square
    rows, cols = b.int("rows", 8, within=squares), b.int("cols", 11, within=squares)
    square = b.float("square_mm", 15.0, within=BOARD_SQUARE_MM)
    rg = Reader(path, r.table("rings", default={}), "rings.", StudyError)
    rg.allow({"distance_m"})
    dist = rg.float("distance_m", None, within=CALIBRATION_DISTANCE_M)
    pose, zero = _shots(path, r, "pose", intrinsics), _shots(path, r, "zero", intrinsics)
    initial = _shots(path, r, "initial", intrinsics, joints=False)
    for k, shot in enumerate(initial):
        if any(o.camera == shot.camera for o in initial[:k]):
            raise StudyError(path, f"initial[{k}].camera", f"a second {shot.camera}-camera image at the initial position: give one per camera")
    for side in SIDES:
        mine = [s for s in pose if s.camera == side]
        if not any(not any(s.command) for s in mine):
            raise StudyError(path, "pose", f"no {side}-camera image at the initial position (every joint 0): the rotation (Eq. 4-6) needs one")
        if not any(s.camera == side for s in zero):
            raise StudyError(path, "zero", f"no {side}-camera image of the rings (Sec. 4.2)")
    m = ImageManifest(path, r.str("title", default=path.stem), design, intrinsics, Board(rows, cols, square * 1e-3),
                      dist, flags["images_upright"], flags["adjusted_before_zero"], pose, zero, initial)
    for shot in pose + zero + initial:  # every image readable, of the camera's size: before any work
        read_image(path, shot, intrinsics)
    return m


# --------------------------------------------------------------------------------------------
@dataclass
class ImageCalibrationResult:
    """What :func:`calibrate_from_images` estimated; ``to_dict`` is the JSON of ``headdesign
    gaze MANIFEST.toml``."""

    manifest: ImageManifest
    design: str
    calibration: dict
    views: dict = field(default_factory=dict)
    """Images for the figure, with what was found in them: name -> (RGB, points (N, 2))."""

    @property
    def inconsistent(self) -> dict:
        """``{camera: RMS px}`` of the cameras whose corners' reprojection RMS is above
        :data:`MAX_REPROJECTION_RMS_PX`: a requirement the calibration does not meet."""
        return {s: self.calibration[s]["reprojection_rms_px"] for s in SIDES
                if self.calibration[s]["reprojection_rms_px"] > MAX_REPROJECTION_RMS_PX}

    def to_dict(self) -> dict:
        return {"schema_version": 1, "kind": "calibration_images", "title": self.manifest.title, "design": self.design,
                "calibration": self.calibration,
                "units": "deg, mm and px as the field names say; the adjustment is what to turn and move each pose "
                         "module by (ZYX angles of the estimate's inverse, the negated offset; in the modules' 0.01 deg "
                         "and 0.01 mm steps)"}


def estimate_poses(model: Rig, board: Board, shots) -> dict:
    """Sec. 4.1 from images: ``shots`` ``[(side, command, RGB image, field)]`` taken before any
    adjustment. Returns {side: (CameraError, RMS px, views)}; a checkerboard not found is a
    CalibrationError naming the shot's field."""
    out = {}
    for side in SIDES:
        views = []
        for s, cmd, img, fld in shots:
            if s != side:
                continue
            try:
                views.append((np.asarray(cmd, float), find_corners(img, board.pattern)))
            except CalibrationError as e:
                raise CalibrationError(str(e), fld) from None
        at_zero = next(c for q, c in views if not np.any(q))
        rot0 = rotation_from_corners(model, side, at_zero, board)
        rot, off, rms = pose_from_views(model, side, board, views, rot0)
        out[side] = (CameraError(tuple(rot), tuple(off)), rms, views)
    return out


def adjustment(estimate: CameraError) -> CameraError:
    """What to turn and move a pose module by, in the module's steps: the rotation whose ZYX
    angles undo the estimate exactly (``Rz·Ry·Rx`` of them is ``R_estᵀ``) and the negated
    offset. The paper's "negated parameters" are the inverse only to first order: for
    rotations of a few degrees about two axes they differ by their product (3 deg x 3 deg:
    0.16 deg), more than the calibration's error."""
    inverse = zyx_angles(estimate.R.T)
    return CameraError(tuple(np.round(inverse / ADJUST_ROTATION_STEP_RAD) * ADJUST_ROTATION_STEP_RAD),
                       tuple(-np.round(np.asarray(estimate.offset_m) / ADJUST_OFFSET_STEP_M) * ADJUST_OFFSET_STEP_M))


def zero_model(model: Rig, poses: dict, adjusted: bool) -> Rig:
    """The rig the zero solve sees through: the design with the estimated camera errors, less
    the adjustment when the modules were adjusted before the ring images."""
    m = model.with_errors(RigErrors(poses["left"], poses["right"]))
    return m.adjusted(poses) if adjusted else m


def calibrate_from_images(man: ImageManifest, progress=None) -> ImageCalibrationResult:
    """The manifest's images through Sec. 4.1 and 4.2 (see the module docstring). Bad input (a
    board or ring not found) is a :class:`StudyError` naming the image's field."""
    from ..design import load_design
    from ..dynamics import build_head_model

    say = progress or (lambda _m: None)
    design = load_design(man.design)
    model = Rig(build_head_model(design), man.intrinsics)
    dist = man.ring_distance_m if man.ring_distance_m is not None else design.calibration_distance_m

    def image(shot):
        return read_image(man.path, shot, man.intrinsics, upside_down=not man.images_upright and model.upside_down(shot.camera))

    say(f"camera poses (Sec. 4.1) from {len(man.pose)} images")
    pose_images = [image(s) for s in man.pose]
    try:
        poses = estimate_poses(model, man.board, [(s.camera, s.command, img, s.field) for s, img in zip(man.pose, pose_images)])
    except CalibrationError as e:  # a board not found names its image; views that fix no centre name the list
        raise StudyError(man.path, e.field or "pose", str(e)) from None
    est = {s: poses[s][0] for s in SIDES}
    cal = {}
    for s in SIDES:
        e, rms, views = poses[s]
        a = adjustment(e)
        cal[s] = {"rotation_deg": list(np.degrees(e.rotation_rad)), "offset_mm": list(np.asarray(e.offset_m) * 1e3),
                  "adjustment": {"rotation_deg": list(np.degrees(a.rotation_rad)), "offset_mm": list(np.asarray(a.offset_m) * 1e3)},
                  "views": len(views), "reprojection_rms_px": rms}
    say(f"servo zeros (Sec. 4.2) from {len(man.zero)} images")
    mz = zero_model(model, est, man.adjusted_before_zero)
    obs, missed, by_cmd = [], [], {}
    res = ImageCalibrationResult(man, design.name, cal)
    for shot in man.zero:
        img = image(shot)
        p = find_ring(img, shot.camera)
        if p is None:
            missed.append(str(shot.image.relative_to(man.path.parent)) if shot.image.is_relative_to(man.path.parent) else str(shot.image))
            continue
        obs.append((shot.camera, np.asarray(shot.command), p))
        by_cmd.setdefault(shot.command, {})[shot.camera] = p
        res.views.setdefault(f"rings_{shot.camera}", (img, p[None]))  # the first image of each camera's ring
    p_c = {}
    for shot in man.initial:  # Eq. 13's p_c: the rings at the ideal initial position
        p = find_ring(image(shot), shot.camera)
        if p is None:
            raise StudyError(man.path, shot.field, f"{shot.image.name}: the {shot.camera} camera's ring is not found in its "
                                                   "image at the initial position")
        p_c[shot.camera] = p
    initial = p_c if set(p_c) == set(SIDES) else None
    try:
        zeros, centre = solve_zeros(mz, obs, dist, initial=initial, with_offsets=True)
    except CalibrationError as e:
        raise StudyError(man.path, "zero", f"{e} (not found in: {', '.join(missed) or 'none'})") from None
    both = next(((c, seen) for c, seen in by_cmd.items() if len(seen) == 2), None)
    eq13 = None
    if both:  # Eq. 13 against p_c as seen, else where the design (as calibrated) puts the rings at q = 0
        centres = ring_centres(mz, dist)
        pc = initial or {s: mz.project(s, np.zeros(3), centres[s][None])[0] for s in SIDES}
        eq13 = eq13_zeros(mz, np.asarray(both[0]), pc, both[1])
    cal["servo_zero_deg"] = {j: {"estimated": math.degrees(zeros[j]), "eq13": None if eq13 is None else math.degrees(eq13[j])} for j in JOINTS}
    cal["zero_images"] = {"used": len(obs), "ring_not_found": missed, "initial": len(p_c)}
    cal["zero_solve_centre_mm"] = None if initial is None else {s: [1e3 * v for v in centre[s]] for s in SIDES}
    cal["adjusted_before_zero"] = man.adjusted_before_zero
    cal["ring_distance_m"] = dist
    for s in SIDES:
        k = next(i for i, sh in enumerate(man.pose) if sh.camera == s and not any(sh.command))
        res.views[f"corners_{s}"] = (pose_images[k], next(c for q, c in poses[s][2] if not np.any(q)))
    return res


def plot_image_calibration(res: ImageCalibrationResult):
    """The manifest's q = 0 pose images with the corners found, and a ring image per camera
    with its ring's centre."""
    import matplotlib.pyplot as plt

    names = [n for n in ("corners_left", "corners_right", "rings_left", "rings_right") if n in res.views]
    fig, axes = plt.subplots(1, len(names), figsize=(4.2 * len(names), 3.4), squeeze=False)
    for ax, n in zip(axes[0], names):
        img, pts = res.views[n]
        ax.imshow(img)
        ax.plot(pts[:, 0], pts[:, 1], "r+", ms=5 if n.startswith("corners") else 16, mew=1 if n.startswith("corners") else 2)
        ax.set_title(n.replace("_", ", ").replace("corners", "checkerboard at q = 0").replace("rings", "own ring"), fontsize=9)
        ax.set_axis_off()
    fig.tight_layout()
    return fig


# --------------------------------------------------------------------------------------------
def png_bytes(img) -> bytes:
    """An RGB image as the bytes of a PNG file (a session's image)."""
    import cv2

    ok, buf = cv2.imencode(".png", cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
    if not ok:
        raise OSError("cannot encode a PNG")
    return buf.tobytes()


def write_calibration_images(study, folder, adjusted: bool = True) -> dict:
    """The images a real session would capture of the gaze study's rig as built (its
    ``[errors]``, its servos through the simulation), and their manifest: ``{relative path:
    bytes}``, the manifest at ``manifest.toml`` (its design path relative to ``folder``). With ``adjusted``, the pose modules are
    adjusted by what the pose images give before the ring images are taken (the paper's order).
    """
    from ..design import load_design
    from ..dynamics import build_head_model
    from . import calibrate as C
    from . import scene as S
    from .servo_drive import ServoDrive

    rng = np.random.default_rng(study.seed)
    kw = study.render_kw(rng)
    design = load_design(study.design)
    head = build_head_model(design)
    truth = Rig(head, study.intrinsics, study.rig_errors)
    model = Rig(head, study.intrinsics)
    board = C.Board(square_m=study.board_square_m, distance_m=study.board_distance_m)
    dist = design.calibration_distance_m
    files, pose, zero, initial = {}, [], [], []

    move = C.from_initial_position(ServoDrive(truth, study.gains))
    shots = []
    for side in SIDES:
        plane = board.plane(C._in_view(truth, side, board.distance_m))
        for k, v in enumerate(C.TRANSLATION_VIEWS_DEG):
            cmd = C.view_command(side, *v)
            img = S.render([plane], truth.intrinsics, *truth.world_to_camera(side, move(cmd)), **kw)
            name = f"pose/{side}_{k:02d}.png"
            files[name] = png_bytes(img)
            pose.append((side, name, cmd))
            shots.append((side, cmd, img, name))
    rig = truth
    if adjusted:
        est = {s: e for s, (e, _, _) in estimate_poses(model, board, shots).items()}
        rig = truth.adjusted(est)
    drive = C.from_zero(ServoDrive(rig, study.gains))
    rings = C.ring_planes(rig, dist)

    def look(side, q):
        return C.find_ring(S.render(rings, rig.intrinsics, *rig.world_to_camera(side, q), **kw), side)

    steps, _ = C.zero_search(look, drive)
    at_initial = move(np.zeros(3))  # Eq. 13's p_c: the head put at its ideal initial position, as for the pose images
    for side in SIDES:
        name = f"initial/{side}.png"
        files[name] = png_bytes(S.render(rings, rig.intrinsics, *rig.world_to_camera(side, at_initial), **kw))
        initial.append((side, name, None))
    for k, d in enumerate((np.zeros(3), np.radians([3.0, 3.0, 3.0]), np.radians([-3.0, -3.0, -3.0]))):
        cmd = steps + d
        q = drive(cmd)
        for side in SIDES:
            name = f"zero/{side}_{k:02d}.png"
            files[name] = png_bytes(S.render(rings, rig.intrinsics, *rig.world_to_camera(side, q), **kw))
            zero.append((side, name, cmd))
    e = study.errors
    comments = ["Calibration images rendered by headdesign from the virtual rig of",
                f"{study.path.name} ({design.name}), built with:"]
    comments += [f"  {s} camera: rotation {list(e[f'{s}_camera_rotation_deg'])} deg, offset {list(e[f'{s}_camera_offset_mm'])} mm"
                 for s in SIDES]
    comments += ["  servo zeros " + ", ".join(f"{j} {v:g}" for j, v in e["servo_zero_deg"].items()) + " deg",
                 "Run: headdesign gaze manifest.toml --json calibration.json"]
    files["manifest.toml"] = _manifest_text(Path(folder) / "manifest.toml", study.design, study.intrinsics, board, adjusted, pose,
                                            zero, initial, title=f"rendered from {study.path.name}", comments=comments).encode()
    return files


def _manifest_text(manifest: Path, design, intrinsics, board, adjusted, pose, zero, initial=(), title: str = "", comments=()) -> str:
    """A manifest (the module docstring's) written by tomlkit (a title or a path with quotes or
    backslashes is escaped as TOML wants, never pasted into a string); ``design`` is a path,
    written relative to ``manifest``; ``comments`` head the file."""
    import tomlkit

    from .._io import relative_to_file

    doc = tomlkit.document()
    for line in comments:
        doc.add(tomlkit.comment(str(line).replace("\n", " ").replace("\r", " ")))
    doc["schema_version"] = 1
    doc["kind"] = "calibration_images"
    doc["title"] = title or manifest.parent.name
    doc["design"] = str(relative_to_file(design, manifest))
    doc["images_upright"] = True
    doc["adjusted_before_zero"] = bool(adjusted)
    K = intrinsics
    cam = tomlkit.table()
    cam["width_px"], cam["height_px"], cam["focal_px"] = int(K.width_px), int(K.height_px), float(K.fx_px)
    cam["principal_px"] = [float(K.cx_px), float(K.cy_px)]
    cam["distortion"] = [float(d) for d in K.distortion]
    doc["camera"] = cam
    b = tomlkit.table()
    b["rows"], b["cols"], b["square_mm"] = int(board.rows), int(board.cols), float(board.square_m * 1e3)
    doc["board"] = b
    for key, entries in (("pose", pose), ("initial", initial), ("zero", zero)):
        shots = tomlkit.aot()
        for side, name, cmd in entries:
            t = tomlkit.table()
            t["camera"], t["image"] = side, str(name)
            if cmd is None:  # at the initial position: no joints
                shots.append(t)
                continue
            joints = tomlkit.inline_table()
            joints.update({n: float(math.degrees(v)) for n, v in zip(JOINTS, cmd)})
            t["joints_deg"] = joints
            shots.append(t)
        doc[key] = shots
    return tomlkit.dumps(doc)
