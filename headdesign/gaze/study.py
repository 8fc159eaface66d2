"""The gaze study (``kind = "gaze"``): a virtual BBCPD built with errors, calibrated (Sec. 4),
its interest-point matching measured (Sec. 6.2.3), and its cooperative gaze run (Sec. 6.2.4).

The file::

    schema_version = 1
    kind = "gaze"
    design = "designs/bbcpd.toml"        # relative to this file
    gains = "gains/bbcpd_tuning.json"    # the servos' shipped gains (their static error)
    [errors]                             # what the built head gets wrong
    left_camera_rotation_deg = [rx, ry, rz]   # ZYX, about the upright camera frame's axes
    left_camera_offset_mm = [x, y, z]         # x right, y down, z forward
    right_camera_rotation_deg = [...]
    right_camera_offset_mm = [...]
    servo_zero_deg = { tilt = ..., left_pan = ..., right_pan = ... }
    seed = 1
    [camera]    # optional: width_px, height_px, focal_px, principal_px, distortion, noise_std, blur_px
    [calibration]   # optional: board_square_mm, board_distance_m, e_t_square_mm, e_t_distance_m
    [matching]      # optional: template_px, viewpoints_deg, images
    [gaze]          # optional: trials, scenes, template_px, depth_m = [near, far], max_iterations

Degrees and millimetres in the file (``*_deg``, ``*_mm``), SI inside.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .._frozen import freeze_fields
from .. import _ranges as R
from .._toml import Reader
from ..errors import StudyError
from .camera import Intrinsics, read_camera
from .rig import JOINTS, SIDES, RigErrors
from .scene import NATURAL_IMAGES, SCENE_IMAGES

SMALL_VIEWPOINT_DEG = 20.0
"""The matching error's mean and maximum are over pairs up to this viewpoint change (the
paper's Table 3 left out its fifth group, where matching broke down); all pairs are listed."""



@dataclass(frozen=True)
class GazeStudy:
    path: Path
    title: str
    design: Path
    gains: Path
    errors: dict
    seed: int
    intrinsics: Intrinsics
    noise_std: float
    blur_px: float
    board_square_m: float
    board_distance_m: float
    e_t_square_m: float
    e_t_distance_m: float
    matching_template_px: int
    viewpoints_deg: tuple
    images: tuple
    trials: int
    scenes: int
    gaze_template_px: int
    depth_m: tuple
    max_iterations: int
    figure: str

    def __post_init__(self):
        freeze_fields(self)

    @property
    def rig_errors(self) -> RigErrors:
        return RigErrors.from_units(self.errors)

    def render_kw(self, rng) -> dict:
        """The rendering options of the study's cameras (sensor noise, blur) with ``rng``."""
        return {"noise_std": self.noise_std, "blur_px": self.blur_px, "rng": rng}


def read_errors(path, table: dict, prefix: str = "errors.") -> tuple[dict, int]:
    """The ``[errors]`` table, checked: (the table in file units, seed)."""
    r = Reader(path, table, prefix, StudyError)
    keys = {f"{s}_camera_{k}" for s in SIDES for k in ("rotation_deg", "offset_mm")} | {"servo_zero_deg", "seed"}
    r.allow(keys)
    out = {}
    for s in SIDES:
        # per axis: at most 15 deg (the calibration board must stay in view), 50 mm (the module's reach)
        rot = r.vector(f"{s}_camera_rotation_deg", 3, default=(0.0, 0.0, 0.0), within=R.CAMERA_ROTATION_DEG)
        off = r.vector(f"{s}_camera_offset_mm", 3, default=(0.0, 0.0, 0.0), within=R.CAMERA_OFFSET_MM)
        out[f"{s}_camera_rotation_deg"], out[f"{s}_camera_offset_mm"] = list(rot), list(off)
    z = r.table("servo_zero_deg", default={})
    zr = Reader(path, z, f"{prefix}servo_zero_deg.", StudyError)
    zr.allow(set(JOINTS))
    zeros = {j: zr.float(j, 0.0, within=R.SERVO_ZERO_DEG) for j in JOINTS}  # the zero search of Fig. 8 covers ±40 deg
    out["servo_zero_deg"] = zeros
    seed = r.int("seed", 0, within=R.SEED)
    return out, seed


def check_gaze_design(path, field: str, design_file) -> None:
    """Raise :class:`StudyError` naming ``field`` of ``path`` unless the design has what the rig
    needs: a tilt, two pans and a camera on each (a URDF design maps them; a pan-tilt unit or a
    map without cameras has no gaze)."""
    from ..design import UrdfDesign, load_design

    d = load_design(design_file)
    if isinstance(d, UrdfDesign) and (not d.cameras or set(JOINTS) - set(d.roles)):
        lacks = "cameras (model.cameras)" if set(JOINTS) <= set(d.roles) else f"{', '.join(j for j in JOINTS if j not in d.roles)}"
        raise StudyError(path, field, f"design {d.name!r} ({Path(design_file).name}) has no {lacks}: the gaze turns two cameras, "
                                      f"each on its pan, on a common tilt")


def load_gaze_study(path: Path, doc: dict) -> GazeStudy:
    r = Reader(path, doc, "", StudyError)
    r.allow({"schema_version", "kind", "title", "figure", "design", "gains", "errors", "camera", "calibration", "matching", "gaze"})
    design = r.existing_file("design", "design file", "the study file")
    check_gaze_design(path, "design", design)
    gains = r.existing_file("gains", "gains file", "the study file")
    errors, seed = read_errors(path, r.table("errors", default={}))
    intrinsics, (noise, blur) = read_camera(path, r.table("camera", default={}), rendering=True)
    w, h = intrinsics.size
    cal = Reader(path, r.table("calibration", default={}), "calibration.", StudyError)
    cal.allow({"board_square_mm", "board_distance_m", "e_t_square_mm", "e_t_distance_m"})
    nums = {k: cal.float(k, d, within=rng) for k, d, rng in (
        ("board_square_mm", 15.0, R.BOARD_SQUARE_MM), ("board_distance_m", 0.25, R.CALIBRATION_DISTANCE_M),
        ("e_t_square_mm", 20.0, R.BOARD_SQUARE_MM), ("e_t_distance_m", 0.5, R.CALIBRATION_DISTANCE_M))}
    m = Reader(path, r.table("matching", default={}), "matching.", StudyError)
    m.allow({"template_px", "viewpoints_deg", "images"})
    vps = m.vector("viewpoints_deg", None, default=(0, 5, 10, 15, 20, 25, 30, 40), within=R.Range(0.0, 80.0, "deg", hi_open=True),
                   max_len=100)
    if not vps:
        raise StudyError(path, "matching.viewpoints_deg", f"viewpoint changes of 0..80 deg, got {list(vps)}")
    images = m.t.get("images", list(SCENE_IMAGES[:5]))
    if not isinstance(images, list) or not images or any(i not in NATURAL_IMAGES for i in images):
        raise StudyError(path, "matching.images", f"a list of scikit-image's shipped images ({', '.join(NATURAL_IMAGES)}), got {images!r}")
    g = Reader(path, r.table("gaze", default={}), "gaze.", StudyError)
    g.allow({"trials", "scenes", "template_px", "depth_m", "max_iterations"})
    trials, scenes, iters = g.int("trials", 6), g.int("scenes", 100), g.int("max_iterations", 5)
    for k, v in (("trials", trials), ("scenes", scenes), ("max_iterations", iters)):
        if not 1 <= v <= 10000:
            raise StudyError(path, f"gaze.{k}", f"1..10000, got {v}")
    depth = g.vector("depth_m", 2, default=(0.8, 3.0), within=R.GAZE_DEPTH_M)
    if not depth[0] <= depth[1]:
        raise StudyError(path, "gaze.depth_m", f"[near, far] with near <= far, got {list(depth)}")
    templates = {}
    for rr, key, default in ((m, "template_px", 60), (g, "template_px", 30)):
        t = rr.int(key, default)
        if not 8 <= t <= min(w, h) // 4:
            raise StudyError(path, f"{rr.prefix}{key}", f"8..{min(w, h) // 4} px, got {t}")
        templates[rr.prefix] = t
    return GazeStudy(path, r.str("title", default=path.stem), design, gains, errors, seed,
                     intrinsics, noise, blur,
                     nums["board_square_mm"] * 1e-3, nums["board_distance_m"], nums["e_t_square_mm"] * 1e-3, nums["e_t_distance_m"],
                     templates["matching."], tuple(vps), tuple(images), trials, scenes, templates["gaze."], tuple(depth), iters,
                     r.str("figure", default=f"{path.stem}.png"))


# --------------------------------------------------------------------------------------------
@dataclass
class GazeStudyResult:
    """What :func:`run_gaze_study` measured; ``to_dict`` is the JSON of ``headdesign gaze``."""

    study: GazeStudy
    design: str
    calibration: dict
    matching: dict
    gaze: dict
    scenes: dict
    timings_s: dict
    views: dict = field(default_factory=dict)
    """Rendered images for the figures: name -> RGB array."""
    marks: dict = field(default_factory=dict)
    trials: list = field(default_factory=list)
    matching_table: object = None
    e_t_rad: dict = field(default_factory=dict)
    shift_tracking: dict = field(default_factory=dict)
    """Seed 002's optimal gaze shift and a straight-line saccade through the servo simulation
    (:func:`~headdesign.gaze.shift_tracking.tracking_summary`)."""

    def to_dict(self) -> dict:
        return {"schema_version": 1, "title": self.study.title, "design": self.design, "calibration": self.calibration,
                "matching": self.matching, "gaze": self.gaze, "scenes": self.scenes, "shift_tracking": self.shift_tracking,
                "timings_s": self.timings_s,
                "units": "deg, mm and px as the field names say (the paper's units); SI inside"}

    @property
    def meets_paper(self) -> bool:
        """The paper's headline: mean E_g < 3 px over the trials (six in Sec. 6.2.4; ``gaze.trials``)."""
        return self.gaze["mean_E_g_px"] < 3.0


def eye_point(rig) -> np.ndarray:
    """Midway between the two cameras' optical frames at the initial position (base frame, m):
    where a design's scenes are centred — its cameras' own height, not the BBCPD's."""
    return (rig.frame_pose("left", np.zeros(3))[1] + rig.frame_pose("right", np.zeros(3))[1]) / 2


def random_scene(rng, eye, depth_m=(0.8, 3.0), k: int = 0) -> list:
    """A natural image on one plane that fills both views, at a random depth ahead of ``eye``
    (:func:`eye_point` of the design), offset and slant.

    One plane, not an object before a wall: the interest point's 3D point (the truth E_g is
    measured against) is then the point under its pixel. On an occluding edge it is not — a
    template there matches the nearer surface, whose depth is not its centre's, and the gaze
    centres the edge (26 px from the pixel's own point in one of 21 trials of an earlier
    scene set with a wall behind)."""
    from . import scene as S

    d = rng.uniform(*depth_m)
    name = SCENE_IMAGES[k % len(SCENE_IMAGES)]
    centre = np.asarray(eye, float) + np.array([d, rng.uniform(-0.1, 0.1) * d, rng.uniform(-0.08, 0.08) * d])
    yaw = rng.uniform(-0.3, 0.3)
    facing = (-math.cos(yaw), -math.sin(yaw), 0.0)
    return [S.facing_plane(S.natural_image(name), centre, 2.6 * d, facing=facing, name=name)]


def run_gaze_study(study: GazeStudy, progress=None) -> GazeStudyResult:
    """Build, calibrate, match and gaze (see the module docstring). A rig whose calibration
    pattern cannot be found (errors beyond what the procedure covers) is bad input: a
    :class:`StudyError` naming ``errors``."""
    from .calibrate import CalibrationError

    try:
        return _run_gaze_study(study, progress)
    except CalibrationError as e:
        raise StudyError(study.path, "errors", f"the calibration fails on this rig: {e}") from None


def _run_gaze_study(study: GazeStudy, progress=None) -> GazeStudyResult:
    from ..design import load_design
    from ..dynamics import build_head_model
    from . import calibrate as C
    from . import cooperative as G
    from . import interest as I
    from .rig import Rig
    from .servo_drive import ServoDrive

    say = progress or (lambda _m: None)
    rng = np.random.default_rng(study.seed)
    kw = study.render_kw(rng)
    design = load_design(study.design)
    head = build_head_model(design)
    truth = Rig(head, study.intrinsics, study.rig_errors)
    model = Rig(head, study.intrinsics)
    dist = design.calibration_distance_m
    eye = eye_point(model)  # the scenes ahead of this design's cameras
    t = {}

    say("calibrating the camera poses (Sec. 4.1)")
    t0 = time.perf_counter()
    board = C.Board(square_m=study.board_square_m, distance_m=study.board_distance_m)
    drive0 = ServoDrive(truth, study.gains)
    # Sec. 4.1 at the ideal initial position: increments from it, through the servos
    pose_drive = C.from_initial_position(drive0)
    cal, rig_a = C.calibrate_camera_poses(truth, pose_drive, board, render_kw=kw)
    e_t_board = C.Board(square_m=study.e_t_square_m, distance_m=study.e_t_distance_m)
    e_t = {s: C.e_t(rig_a, C.from_initial_position(ServoDrive(rig_a, study.gains)), s, e_t_board, render_kw=kw) for s in SIDES}
    e_t_before = {s: C.e_t(truth, C.from_initial_position(ServoDrive(truth, study.gains)), s, e_t_board, render_kw=kw) for s in SIDES}
    t["camera_pose_s"] = time.perf_counter() - t0

    say("calibrating the servo zeros (Sec. 4.2)")
    t0 = time.perf_counter()
    drive_a = ServoDrive(rig_a, study.gains)
    initial = C.from_initial_position(ServoDrive(rig_a, study.gains))(np.zeros(3))  # p_c: the head put at q = 0 as in Sec. 4.1
    zc = C.calibrate_servo_zeros(rig_a, C.from_zero(drive_a), dist, render_kw=kw, initial_q=initial)
    rig_c = rig_a.rezeroed(zc.estimated_rad)
    drive_c = ServoDrive(rig_c, study.gains)
    zeroing = C.rotating_zeroing(rig_c, lambda a, b: drive_c.move(a, b), dist, zc.p_c, render_kw=kw)
    t["servo_zero_s"] = time.perf_counter() - t0

    inj = study.rig_errors
    calib = {}
    for s in SIDES:
        est, e = cal.estimates[s], inj.camera(s)
        res = rig_c.errors.camera(s)
        calib[s] = {"rotation_deg": list(np.degrees(est.rotation_rad)), "offset_mm": list(np.asarray(est.offset_m) * 1e3),
                    "injected_rotation_deg": list(np.degrees(e.rotation_rad)), "injected_offset_mm": list(e.o * 1e3),
                    "residual_rotation_deg": list(np.degrees(res.rotation_rad)), "residual_offset_mm": list(res.o * 1e3)}
    calib["servo_zero_deg"] = {j: {"estimated": math.degrees(zc.estimated_rad[j]), "injected": math.degrees(inj.servo_zero_rad[j]),
                                   "eq13": math.degrees(zc.eq13_rad[j])} for j in JOINTS}
    calib["zero_search_steps_deg"] = {k: math.degrees(v) for k, v in zc.steps_rad.items()}
    calib["zero_centre_offset_mm"] = {side: [v * 1e3 for v in xy] for side, xy in zc.centre_offset_m.items()}
    calib["E_t_deg"] = {s: list(np.degrees(e_t[s])) for s in SIDES}
    calib["E_t_before_adjustment_deg"] = {s: list(np.degrees(e_t_before[s])) for s in SIDES}
    calib["E_t_groups_deg"] = [list(g) for g in C.E_T_GROUPS_DEG]
    calib["E_l_px"], calib["E_r_px"] = zeroing["left"], zeroing["right"]
    calib["zeroing_groups_deg"] = list(C.ZEROING_GROUPS_DEG)
    calib["ring_distance_m"] = dist

    say("template matching under viewpoint change (Sec. 6.2.3)")
    t0 = time.perf_counter()
    pairs = I.homography_pairs(images=study.images, viewpoints_deg=study.viewpoints_deg)
    table = I.matching_table(pairs, w_t=study.matching_template_px)
    small = [r.E_m for r in table.rows if r.viewpoint_deg <= SMALL_VIEWPOINT_DEG]
    every = [r.E_m for r in table.rows]
    matching = {"pairs": len(small), "viewpoints_up_to_deg": SMALL_VIEWPOINT_DEG, "template_px": study.matching_template_px,
                "mean_E_m_px": float(np.mean(small)) if small else None, "max_E_m_px": float(np.max(small)) if small else None,
                "all_pairs": {"pairs": len(every), "correct": int(sum(r.correct for r in table.rows)),
                              "median_E_m_px": float(np.median(every))},
                "breakdown_deg": table.breakdown_deg(), "rows": table.to_dict()["rows"]}
    t["matching_s"] = time.perf_counter() - t0

    say(f"cooperative gaze: {study.trials} trials, then {study.scenes} scenes (Sec. 6.2.4)")
    t0 = time.perf_counter()
    trials = []
    for k in range(study.trials):
        planes = random_scene(rng, eye, study.depth_m, k)
        row = {}
        for name, method, loop in (("eq16", "eq16", False), ("exact", "exact", False), ("closed_loop", "exact", True)):
            drv = ServoDrive(rig_c, study.gains).at(np.zeros(3))
            row[name] = _trial(study, k, lambda: G.gaze(rig_c, model, drv, planes, method=method, closed_loop=loop, w_t=study.gaze_template_px,
                                                        max_iterations=study.max_iterations, render_kw=kw, keep_images=(k == 0 and loop)))
        trials.append(row)
    gz = {"trials": study.trials, "method": "exact (triangulated, one move): the paper's procedure with Eq. 16 replaced by its exact form"}
    for name in ("eq16", "exact", "closed_loop"):
        e = np.array([row[name].E_g_px[-1] for row in trials])
        gz[name] = {"E_g_px": list(e), "mean_E_g_px": float(e.mean()), "max_E_g_px": float(e.max()),
                    "offsets_px": [list(row[name].offsets_px[-1]) for row in trials],
                    "iterations": [row[name].iterations for row in trials]}
    gz["mean_E_g_px"], gz["max_E_g_px"] = gz["exact"]["mean_E_g_px"], gz["exact"]["max_E_g_px"]
    gz["iterations"] = gz["closed_loop"]["iterations"]
    # the uncalibrated rig, for comparison: the same trials' scenes, re-drawn
    rng_u = np.random.default_rng(study.seed + 1)
    un = []
    for k in range(study.trials):
        planes = random_scene(rng_u, eye, study.depth_m, k)
        drv = ServoDrive(truth, study.gains).at(np.zeros(3))
        un.append(_trial(study, k, lambda: G.gaze(truth, model, drv, planes, method="exact", closed_loop=True, w_t=study.gaze_template_px,
                                                  max_iterations=study.max_iterations, render_kw=kw)).E_g_px[-1])
    gz["uncalibrated_closed_loop"] = {"E_g_px": un, "mean_E_g_px": float(np.mean(un)), "max_E_g_px": float(np.max(un))}
    t["trials_s"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    sc = []
    rng_s = np.random.default_rng(study.seed + 2)
    for k in range(study.scenes):
        planes = random_scene(rng_s, eye, study.depth_m, k)
        drv = ServoDrive(rig_c, study.gains).at(np.zeros(3))
        try:
            r = G.gaze(rig_c, model, drv, planes, method="exact", closed_loop=True, w_t=study.gaze_template_px,
                       max_iterations=study.max_iterations, render_kw=kw)
        except ValueError as e:  # the interest point has no match (a template off the image)
            say(f"  scene {k}: skipped: {e}")
            continue
        sc.append((r.E_g_px[0], r.E_g_px[-1], r.iterations))
    scenes = summarise_scenes(study, sc)
    t["scenes_s"] = time.perf_counter() - t0

    say("tracking seed 002's optimal gaze shift through the servo simulation")
    t0 = time.perf_counter()
    from .shift_tracking import tracking_summary

    tracking = tracking_summary(model, study.gains)
    t["shift_tracking_s"] = time.perf_counter() - t0
    out = GazeStudyResult(study, design.name, calib, matching, gz, scenes, t, trials=trials, matching_table=table, e_t_rad=e_t,
                          shift_tracking=tracking)
    _views(out, rig_a, rig_c, board, dist, kw, trials)
    return out


def summarise_scenes(study: GazeStudy, rows) -> dict:
    """The random scenes' JSON from ``rows`` ``[(one-shot E_g, closed-loop E_g, iterations)]``
    of the scenes not skipped. None left (every scene's interest point without a match) is bad
    input, a :class:`StudyError` naming ``gaze.scenes``: the study's template, sensor and depths
    leave nothing to measure — no gaze error was measured, so none can fail the paper's bound."""
    if not len(rows):
        raise StudyError(study.path, "gaze.scenes", f"every one of the {study.scenes} random scenes was skipped (no interest point "
                                                    f"whose template matches in both views): no gaze error measured; check "
                                                    f"gaze.template_px, gaze.depth_m and [camera] noise_std, blur_px")
    from .._stats import CONFIDENCE, coverage_of_max, mean_interval

    sc = np.asarray(rows, float)

    def stats(col):
        mean, half = mean_interval(col)
        return {"mean_E_g_px": mean, "mean_E_g_px_half_width": half, "max_E_g_px": float(col.max())}

    return {"scenes": int(len(sc)), "skipped": int(study.scenes - len(sc)), "confidence": CONFIDENCE,
            "max_bounds_fraction_of_scenes": coverage_of_max(len(sc)),
            "one_shot": stats(sc[:, 0]),
            "closed_loop": {**stats(sc[:, 1]), "mean_iterations": float(sc[:, 2].mean())},
            "E_g_px": [float(v) for v in sc[:, 1]]}


def _trial(study: GazeStudy, k: int, fn):
    """One of the study's trials; a trial whose interest point has no match is bad input naming
    ``gaze.trials`` (the paper's trials are not skipped: their count is the headline's)."""
    from .calibrate import CalibrationError

    try:
        return fn()
    except (StudyError, CalibrationError):
        raise
    except ValueError as e:
        raise StudyError(study.path, "gaze.trials", f"trial {k + 1} of {study.trials}: {e}; check gaze.template_px, "
                                                    f"gaze.depth_m and [camera] noise_std, blur_px") from None


def _views(out: GazeStudyResult, rig_a, rig_c, board, dist, kw, trials) -> None:
    """The images the report shows, with what was found in them."""
    from . import calibrate as C
    from . import scene as S

    R_f, p_f = rig_a.frame_pose("left", np.zeros(3))
    plane = board.plane(p_f + R_f @ np.array([0.0, 0.0, board.distance_m]))
    img = S.render([plane], rig_a.intrinsics, *rig_a.world_to_camera("left", np.zeros(3)), **kw)
    out.views["corners"] = img
    out.marks["corners"] = C.find_corners(img, board.pattern)
    rings = C.ring_planes(rig_c, dist)
    img = S.render(rings, rig_c.intrinsics, *rig_c.world_to_camera("left", np.zeros(3)), **kw)
    out.views["rings"] = img
    out.marks["rings"] = np.array(C.find_rings(img))
    first = trials[0]["closed_loop"]
    for when in ("before", "after"):
        for s in SIDES:
            out.views[f"gaze_{when}_{s}"] = first.images[when][s]
    out.marks["gaze"] = (first.p_l, first.p_r)


# --------------------------------------------------------------------------------------------
def plot_views(res: GazeStudyResult):
    """Rendered views with what was found: corners, rings, the interest point before and after
    the gaze (both cameras)."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 3, figsize=(15, 7.6))
    c = res.study.intrinsics.principal_point
    panels = [("corners", "checkerboard, left camera (findChessboardCorners + cornerSubPix)"),
              ("rings", "calibration rings, left camera (HoughCircles, ellipse-pair centre)"),
              ("gaze_before_left", "interest point (FT saliency), left, before"),
              ("gaze_before_right", "its match (Algorithm 1), right, before"),
              ("gaze_after_left", "left after the gaze"), ("gaze_after_right", "right after the gaze")]
    p_l, p_r = res.marks["gaze"]
    for ax, (name, title) in zip(axes.ravel(), panels):
        ax.imshow(res.views[name])
        ax.set_title(title, fontsize=9)
        ax.set_axis_off()
        if name == "corners":
            m = res.marks["corners"]
            ax.plot(m[:, 0], m[:, 1], "r+", ms=5)
        elif name == "rings" and len(res.marks["rings"]):
            m = res.marks["rings"]
            ax.plot(m[:, 0], m[:, 1], "r+", ms=14, mew=2)
        elif name.startswith("gaze_before"):
            p = p_l if name.endswith("left") else p_r
            ax.plot(*p, "o", mfc="none", mec="yellow", ms=16, mew=2)
        if name.startswith("gaze") or name == "rings":
            ax.plot(*c, "c+", ms=20, mew=1)
    fig.tight_layout()
    return fig


def plot_errors(res: GazeStudyResult):
    """E_t per rotation group (Eq. 17), E_l/E_r (Table 2), E_g of the trials and the scenes."""
    import matplotlib.pyplot as plt

    from .._plots import plain_log_x

    cal, gz = res.calibration, res.gaze
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.2))
    groups = [f"{a}°/{b}°" for a, b in cal["E_t_groups_deg"]]
    x = np.arange(len(groups))
    for k, (s, m) in enumerate((("left", "o"), ("right", "s"))):
        ax[0].plot(x, cal["E_t_before_adjustment_deg"][s], m + "--", color=f"C{k}", label=f"{s}, before adjustment")
        ax[0].plot(x, cal["E_t_deg"][s], m + "-", color=f"C{k}", label=f"{s}, calibrated")
    ax[0].set_xticks(x, groups)
    ax[0].set_xlabel("rotation (horizontal/vertical axis)")
    ax[0].set_ylabel("E_t (deg)")
    ax[0].set_title("camera poses: E_t per rotation group (Eq. 17, ray angles)", fontsize=10)
    ax[0].legend(fontsize=8)
    g = np.arange(len(cal["zeroing_groups_deg"]))
    ax[1].bar(g - 0.2, cal["E_l_px"], 0.4, label="E_l")
    ax[1].bar(g + 0.2, cal["E_r_px"], 0.4, label="E_r")
    ax[1].set_xticks(g, [f"{a}°" for a in cal["zeroing_groups_deg"]])
    ax[1].set_xlabel("rotating-zeroing group")
    ax[1].set_ylabel("E_l, E_r (px)")
    ax[1].set_title("servo zeros: E_l, E_r per group (Table 2)", fontsize=10)
    ax[1].legend(fontsize=8)
    # E_g on a log axis: Eq. 16's trials miss by tens of pixels, the exact ones and the scenes by
    # tenths; on a linear axis the outlier sets the scale and squeezes the scenes' histogram.
    e = np.asarray(res.scenes["E_g_px"], dtype=float)
    trials = {name: np.asarray(gz[name]["E_g_px"], dtype=float) for name in ("eq16", "exact")}
    every = np.concatenate([e, *trials.values()])
    pos = every[np.isfinite(every) & (every > 0)]
    lo, hi = (pos.min() / 1.5, max(pos.max() * 1.5, 4.0)) if len(pos) else (0.01, 10.0)
    ax[2].hist(np.clip(e, lo, None), bins=np.geomspace(lo, hi, 30), color="C2", alpha=0.8,
               label=f"{len(e)} random scenes (closed loop)")
    for name, col in (("eq16", "C3"), ("exact", "C0")):
        for v in trials[name]:
            ax[2].axvline(max(v, lo), color=col, lw=1, alpha=0.7)
    n = gz["trials"]
    ax[2].plot([], [], color="C3", label=f"{n} trials, Eq. 16")
    ax[2].plot([], [], color="C0", label=f"{n} trials, exact")
    ax[2].axvline(3.0, color="k", ls=":", label="paper: 3 px")
    plain_log_x(ax[2], lo, hi)
    ax[2].set_xlabel("E_g (px, log scale)")
    ax[2].set_ylabel("scenes")
    ax[2].set_title("gaze error E_g (Eq. 19): trials and random scenes", fontsize=10)
    ax[2].legend(fontsize=8)
    fig.tight_layout()
    return fig
