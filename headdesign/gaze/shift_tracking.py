"""An optimal gaze shift of seed 002 on the head: streamed as position commands over the bus,
the present positions read back, the tracking error in degrees and in pixels of the fixation
point — beside a straight-line saccade between the same postures.

**From the table to the joints.** The shift is the lookup table's (:mod:`headdesign.optimal_gaze.lut`:
the initial torque interpolated in the pyramid that holds the target, Eq. 38's linear history
replayed from rest at the start, Eq. 30). LBIN's frame (Fig. 2: lengths in eye separations, the
left eye at the origin, x up, y towards the right eye, z forward) is put on the head: the left
camera's optical centre at the initial position is the origin, one eye separation is the
distance between the two optical centres, y points from the left one to the right one, z along
the design's forward direction, x = y × z. LBIN keeps both gaze lines in one plane through the
eyes (binocular coplanarity): the plane's angle about the interocular axis is the common
elevation — the BBCPD's tilt — and each gaze's angle in it is its camera's pan (the Helmholtz
order, interocular axis outer: the BBCPD's). Each joint's sign is the design's (:attr:`Rig.joint_signs`).

**The straight-line saccade** goes between the same two postures in joint space, over the same
time, with the minimum-jerk profile ``10 s³ − 15 s⁴ + 6 s⁵`` (at rest at both ends, as the
optimal shift is).

**Streaming.** At ``rate_hz`` the reference is sampled and sent (one SYNC_WRITE for the three
servos, its goals read back), and the present positions read (one SYNC_READ); each reading is
compared with the reference at its own instant. After the last command the servos are waited for
(they report stopped) and the final error is read. The fixation point's pixels: the reference's
fixation point (where the two optical axes meet at the reference joints; on the optimal shift
LBIN's own, scaled) projected into each camera at the joints read back, its distance from the
principal point summed over both cameras (Eq. 19's form).

**False torsion.** A roll-free gimbal cannot turn a camera as Listing's law turns an eye: at the
same gaze it is rolled about the line of sight by the false torsion
(:func:`~headdesign.optimal_gaze.gimbal.false_torsion_rad`, the Helmholtz order). The two cameras
share the tilt, so between them there is no roll (their relative rotation is about the common
tilted vertical: Algorithm 1's row band holds at any posture); the roll is of each image against
the view before the shift, which the gaze loop's template warp ``K·R₁ᵀR₀·K⁻¹`` contains
(:func:`~headdesign.gaze.cooperative.gaze_loop`). :func:`torsion_cost` measures what ignoring it
costs: the fixation point's patch tracked from the view at the start to the view at the end with
the plain template against the warped one, in pixels from where the point truly projects.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from .rig import SIDES, Rig


@dataclass
class HeadFrame:
    """LBIN's frame on the head (see the module docstring): ``base = origin + scale · R · p``."""

    origin: np.ndarray
    R: np.ndarray
    scale_m: float

    @classmethod
    def of(cls, rig: Rig) -> "HeadFrame":
        pl = rig.camera_pose("left", np.zeros(3))[1]
        pr = rig.camera_pose("right", np.zeros(3))[1]
        b = float(np.linalg.norm(pr - pl))
        y = (pr - pl) / b
        fwd = rig.camera_pose("left", np.zeros(3))[0][:, 2]
        z = fwd - (fwd @ y) * y
        z /= np.linalg.norm(z)
        return cls(pl, np.column_stack((np.cross(y, z), y, z)), b)

    def to_base(self, p) -> np.ndarray:
        return self.origin + self.scale_m * (self.R @ np.asarray(p, float))


def helmholtz_angles(gL, gR) -> np.ndarray:
    """(elevation, left azimuth, right azimuth), rad, of a coplanar gaze pair in LBIN's frame:
    ``g = R_y(e) R_x(a) ẑ = (cos a sin e, −sin a, cos a cos e)``; the elevation is the pair's mean
    (equal on LBIN)."""
    e = 0.5 * (math.atan2(gL[0], gL[2]) + math.atan2(gR[0], gR[2]))
    return np.array([e, math.asin(max(-1.0, min(1.0, -gL[1]))), math.asin(max(-1.0, min(1.0, -gR[1])))])


@dataclass
class JointPath:
    """A reference motion of the three joints over ``duration_s``: ``q(t)`` (rad)."""

    name: str
    duration_s: float
    q: object
    """``q(t)`` -> (3,) at time t (s), clamped to the motion's ends."""
    lbin_point: object = None
    """``t`` -> LBIN's fixation point (eye separations), for the optimal shift."""

    def __call__(self, t) -> np.ndarray:
        return self.q(min(max(float(t), 0.0), self.duration_s))


def optimal_path(table, D, rig: Rig, duration_s: float) -> JointPath:
    """The lookup table's shift to ``D`` (eye separations) as joint angles (see the module docstring)."""
    from ..optimal_gaze.lbin import PaperChart, fixation_point, gaze
    from ..optimal_gaze.lut import linear_replay

    _, _, T0 = table.lookup(D)
    sol, _ = linear_replay(table.C, T0)
    chart, signs = PaperChart(), rig.joint_signs

    def pair(t):
        q = chart.q(sol.sol(t / duration_s)[:3])
        return gaze(q[:4]), gaze(q[4:])

    return JointPath("optimal (lookup table)", duration_s, lambda t: signs * helmholtz_angles(*pair(t)),
                     lambda t: fixation_point(*pair(t)))


def straight_path(start, end, duration_s: float) -> JointPath:
    """The minimum-jerk straight line in joint space between two postures."""
    a, b = np.asarray(start, float), np.asarray(end, float)

    def q(t):
        s = t / duration_s
        return a + (b - a) * (10 * s**3 - 15 * s**4 + 6 * s**5)

    return JointPath("straight line (minimum jerk)", duration_s, q)


def fixation_of(rig: Rig, q) -> np.ndarray:
    """Where the two cameras' optical axes meet (the closest point of the two), base frame, m."""
    (Rl, pl), (Rr, pr) = rig.camera_pose("left", q), rig.camera_pose("right", q)
    gl, gr = Rl[:, 2], Rr[:, 2]
    s, *_ = np.linalg.lstsq(np.column_stack((gl, -gr)), pr - pl, rcond=None)
    return 0.5 * (pl + s[0] * gl + pr + s[1] * gr)


def fixation_px(rig: Rig, q, point) -> float:
    """Eq. 19's sum over both cameras of the point's distance from the principal point, px."""
    c = rig.intrinsics.principal_point
    return float(sum(np.linalg.norm(rig.project(s, q, np.asarray(point)[None])[0] - c) for s in SIDES))


@dataclass
class Tracking:
    """One streamed path: what was sent and read, and the errors."""

    path: JointPath
    t_s: np.ndarray
    reference: np.ndarray
    """(n, 3) the reference at each reading's instant, rad."""
    reading: np.ndarray
    """(n, 3) what the servos reported, rad."""
    final: np.ndarray
    """The reading once the servos stopped after the last command."""
    error_px: np.ndarray = field(default_factory=lambda: np.zeros(0))
    final_px: float = 0.0
    commands: int = 0

    def scored(self, rig: Rig) -> "Tracking":
        """With :attr:`error_px` and :attr:`final_px`: the reference's fixation point seen from
        the joints read (each reading, and at rest after)."""
        self.error_px = np.array([fixation_px(rig, q, fixation_of(rig, r)) for q, r in zip(self.reading, self.reference)])
        self.final_px = fixation_px(rig, self.final, fixation_of(rig, self.path(self.path.duration_s)))
        return self

    @property
    def error_deg(self) -> np.ndarray:
        return np.degrees(self.reading - self.reference)

    def summary(self) -> dict:
        e = np.abs(self.error_deg)
        end = np.degrees(self.final - self.path(self.path.duration_s))
        return {"path": self.path.name, "duration_s": self.path.duration_s, "commands": self.commands, "readings": len(self.t_s),
                "max_error_deg": {j: float(v) for j, v in zip(("tilt", "left_pan", "right_pan"), e.max(axis=0))},
                "rms_error_deg": float(np.sqrt(np.mean(self.error_deg ** 2))),
                "max_error_px": float(self.error_px.max()), "rms_error_px": float(np.sqrt(np.mean(self.error_px ** 2))),
                "final_error_deg": {j: float(v) for j, v in zip(("tilt", "left_pan", "right_pan"), end)},
                "final_error_px": float(self.final_px)}


def stream(head, path: JointPath, rig: Rig, rate_hz: float = 100.0) -> Tracking:
    """Stream ``path`` to the servos (see the module docstring) from where it starts."""
    head.move(path(0.0))
    period = 1.0 / rate_hz
    t, ref, got = [], [], []
    n = 0
    t0 = time.monotonic()
    while True:
        now = time.monotonic() - t0
        head.command(path(now))
        n += 1
        r = head.reading()
        at = time.monotonic() - t0
        t.append(at), ref.append(path(at)), got.append(r)
        if now >= path.duration_s:
            break
        pause = (n * period) - (time.monotonic() - t0)
        if pause > 0:
            time.sleep(pause)
    final = head.wait_stopped()
    return Tracking(path, np.array(t), np.array(ref), np.array(got), final, commands=n).scored(rig)


def torsion_cost(rig: Rig, start, end, w_t: int = 30, seed: int = 0) -> dict:
    """The false torsion at the end posture (each camera, Helmholtz order, against Listing's law)
    and what ignoring it costs the tracking of the fixation point from the start view to the end
    view: px from its true projection, the plain template against the warped one (a natural
    image on a plane through the end's fixation point, facing the head)."""
    from ..optimal_gaze.gimbal import false_torsion_rad
    from . import cooperative as G
    from . import scene as S

    frame = HeadFrame.of(rig)
    F = fixation_of(rig, end)
    start, end = np.asarray(start, float), np.asarray(end, float)
    rng = np.random.default_rng(seed)
    eye = 0.5 * (rig.camera_pose("left", np.zeros(3))[1] + rig.camera_pose("right", np.zeros(3))[1])
    plane = S.facing_plane(S.natural_image("coffee"), F, 1.2 * np.linalg.norm(F - eye), facing=tuple(-(F - eye) / np.linalg.norm(F - eye)))
    out = {}
    Kc = rig.intrinsics.K
    for s in SIDES:
        g = frame.R.T @ rig.camera_pose(s, end)[0][:, 2]  # the camera's gaze in LBIN's frame
        img0 = S.render([plane], rig.intrinsics, *rig.world_to_camera(s, start), rng=rng)
        img1 = S.render([plane], rig.intrinsics, *rig.world_to_camera(s, end), rng=rng)
        at0 = rig.project(s, start, F[None])[0]
        truth = rig.project(s, end, F[None])[0]
        H = Kc @ rig.camera_pose(s, end)[0].T @ rig.camera_pose(s, start)[0] @ np.linalg.inv(Kc)
        warped = G.track(img0, at0, img1, truth, w_t, H)
        plain = G.track(img0, at0, img1, truth, w_t)
        out[s] = {"false_torsion_deg": math.degrees(false_torsion_rad("helmholtz", g)),
                  "patch_roll_deg": math.degrees(_patch_roll(H, at0)),
                  "warped_error_px": None if warped is None else float(np.linalg.norm(warped - truth)),
                  "plain_error_px": None if plain is None else float(np.linalg.norm(plain - truth))}
    return out


def _patch_roll(H, at) -> float:
    """The angle a small patch at ``at`` turns by under the homography ``H`` (the rotation of
    the polar decomposition of its Jacobian there), rad."""
    x = np.array([at[0], at[1], 1.0])
    w = H[2] @ x
    J = (H[:2, :2] * w - np.outer(H[:2] @ x, H[2, :2])) / w**2
    U, _, Vt = np.linalg.svd(J)
    Rm = U @ Vt
    return math.atan2(Rm[1, 0], Rm[0, 0])


def simulated(path: JointPath, rig: Rig, gains, rate_hz: float = 100.0, settle_s: float = 0.3) -> Tracking:
    """``path`` through the servo simulation instead of the bus: the command held between the
    ``rate_hz`` samples (what :func:`stream` sends), each servo the firmware loop the emulator
    runs (:class:`~headdesign.gaze.servo_drive.ServoDrive`'s, the shipped gains, the load at the
    start posture), read at every sample of the firmware. Deterministic: what the report shows."""
    from .servo_drive import ServoDrive

    drive = ServoDrive(rig, gains)
    Ts = drive.params["tilt"].sample_period_s
    t = np.arange(int(round((path.duration_s + settle_s) / Ts)) + 1) * Ts
    held = np.floor(t * rate_hz + 1e-9) / rate_hz
    cmd = np.array([path(x) for x in held])
    start = path(0.0)
    loads = [drive._load(i, start) for i in range(3)]
    pos = drive._simulate(loads, cmd, start).position_rad
    moving = t <= path.duration_s
    return Tracking(path, t[moving], np.array([path(x) for x in t[moving]]), pos[moving], pos[-1],
                    commands=int(np.floor(path.duration_s * rate_hz)) + 1).scored(rig)


SHIFT_FROM, SHIFT_TO = (1.0, 0.5, 8.0), (2.4, -1.2, 6.3)
"""The shift the report and ``gaze --track-shift`` stream by default (eye separations, seed 002's
frame): from 8 ahead and a little up, between the eyes, to 20 deg up and left — within the
BBCPD's joint range (seed 002's own examples look 60-70 deg up, beyond its tilt's reach)."""
TABLE_EDGE = 0.5
"""The lookup table's cube around the target, eye separations: one cube, its 8 corners solved."""


def table_for(C, D):
    """The one-cube lookup table that holds ``D`` (corners on a :data:`TABLE_EDGE` grid)."""
    from ..optimal_gaze.lut import build_table

    lower = np.floor(np.asarray(D, float) / TABLE_EDGE) * TABLE_EDGE
    return build_table(np.asarray(C, float), lower, lower + TABLE_EDGE, TABLE_EDGE, workers=1)


def tracking_summary(rig: Rig, gains, duration_s: float = 0.5, rate_hz: float = 100.0, C=SHIFT_FROM, D=SHIFT_TO) -> dict:
    """The report's piece: both paths through the servo simulation, side by side, and the false
    torsion's cost (JSON-ready)."""
    from ..optimal_gaze.lut import lut_gaze_error_rad

    table = table_for(C, D)
    opt = optimal_path(table, D, rig, duration_s)
    line = straight_path(opt(0.0), opt(duration_s), duration_s)
    return {"from": list(map(float, C)), "to": list(map(float, D)), "duration_s": duration_s, "rate_hz": rate_hz,
            "lut_gaze_error_deg": math.degrees(lut_gaze_error_rad(table, D)),
            "start_deg": [float(v) for v in np.degrees(opt(0.0))], "end_deg": [float(v) for v in np.degrees(opt(duration_s))],
            "paths": [simulated(p, rig, gains, rate_hz).summary() for p in (opt, line)],
            "false_torsion": torsion_cost(rig, opt(0.0), opt(duration_s))}
