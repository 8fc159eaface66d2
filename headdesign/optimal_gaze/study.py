"""The optimal-gaze study (``kind = "optimal_gaze"``): named minimum-energy gaze shifts, each
solved as the BVP and by the independent transcription, its linear approximation measured,
and the pyramid lookup table over a working volume with its error map.

The file (lengths in eye separations, the paper's Fig. 2 frame: x up, y left eye to right eye,
z forward)::

    schema_version = 1
    kind = "optimal_gaze"
    title = "..."
    [shifts.example_2]
    C = [1.0, 2.0, 1.0]          # fixated before
    D = [5.7, -0.5, 2.3]         # fixated after
    [lut]
    C = [1.0, 2.0, 1.0]          # the table's initial fixation point
    lower = [5.0, -1.0, 2.0]     # the working volume
    upper = [7.0, 1.0, 4.0]
    edge = 2.0                   # the tile (cube) size
    refine = [1.0]               # smaller tiles, for the error map's convergence (optional)
    error_map = 4                # error-map samples per axis (optional)
    [solver]                     # optional: bvp_tol (1e-7), transcription_degree (46)

A shift whose C is not the table's, or whose D is outside it, gets ``null`` lookup fields.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .._frozen import freeze_fields
from .._ranges import EYE_SEPARATIONS, TILE_SEPARATIONS
from .._toml import Reader
from ..errors import StudyError


@dataclass(frozen=True)
class OptimalGazeStudy:
    path: Path
    title: str
    figure: str
    shifts: dict
    """name -> (C, D)"""
    lut_C: tuple
    lower: tuple
    upper: tuple
    edge: float
    refine: tuple
    error_map: int
    bvp_tol: float
    degree: int

    def __post_init__(self):
        freeze_fields(self)


MIN_AXIS_DISTANCE = 0.1
"""A fixation point's least distance from the line through the eyes, in eye separations: 13 mm
for the BBCPD's 128 mm baseline, nearer than any lens focuses (6 mm for human eyes, whose near
point is 10 cm). Nearer, the gazes turn towards each other by over 157 deg and the BVP's mesh
grows without bound (minutes, then no convergence)."""


TRANSCRIPTION_DEGREE = 46
"""The independent check's polynomial degree. Degree 22 resolved the paper's examples but not a
long shift to a point near the eyes' line: C = [1, 2, 1] to D = [0.0708, 3, 0.0708] differed from
the BVP by 1.4e-4 at degree 22, 5e-7 at 34, 6e-9 at 46 (C = [3, -1, 5] to [0.141, 3, 0.141]:
1e-3, 7e-6, 1e-8; [1, 2, 1] to [0.96, -2, 0.28]: 2.5e-5 at 22, 8e-9 at 34), while the BVP posed in
the other chart agreed with itself to 1e-10: the disagreement was the check's truncation, not the
BVP, and not the distance from the axis. 46 leaves two decades of margin below 1e-6 on those."""
AXIS_REASON = "a point a lens can focus on; nearer, the BVP's mesh grows without bound"


def _near_axis(P) -> str | None:
    r = math.hypot(P[0], P[2])
    if r < MIN_AXIS_DISTANCE:
        return f"{r:.4g} eye separations from the line through the eyes; at least {MIN_AXIS_DISTANCE:g} ({AXIS_REASON})"
    return None


def _point(path, r: Reader, key: str, what: str):
    from .lbin import PaperChart

    v = r.vector(key, 3, within=EYE_SEPARATIONS)
    try:
        PaperChart().from_point(v)
    except ValueError as e:
        raise r.err(key, f"{what}: {e}") from None
    near = _near_axis(v)
    if near:
        raise r.err(key, f"{what}: {near}")
    return v


def load_optimal_gaze_study(path: Path, doc: dict) -> OptimalGazeStudy:
    r = Reader(path, doc, "", StudyError)
    r.allow({"schema_version", "kind", "title", "figure", "shifts", "lut", "solver"})
    shifts_t = r.table("shifts")
    if not shifts_t:
        raise r.err("shifts", "at least one [shifts.<name>] table")
    shifts = {}
    for name, t in shifts_t.items():
        if not isinstance(t, dict):
            raise StudyError(path, f"shifts.{name}", "must be a table with C and D")
        sr = Reader(path, t, f"shifts.{name}.", StudyError)
        sr.allow({"C", "D"})
        C, D = _point(path, sr, "C", "the fixation before"), _point(path, sr, "D", "the fixation after")
        if np.linalg.norm(np.subtract(C, D)) < 1e-6:
            raise sr.err("D", "the same point as C: no shift")
        shifts[name] = (C, D)
    lt = Reader(path, r.table("lut"), "lut.", StudyError)
    lt.allow({"C", "lower", "upper", "edge", "refine", "error_map"})
    C = _point(path, lt, "C", "the table's initial fixation")
    lower, upper = lt.vector("lower", 3, within=EYE_SEPARATIONS), lt.vector("upper", 3, within=EYE_SEPARATIONS)
    if not all(a < b for a, b in zip(lower, upper)):
        raise lt.err("upper", f"above lower on every axis, got lower {list(lower)}, upper {list(upper)}")
    edge = lt.float("edge", within=TILE_SEPARATIONS)
    refine = lt.vector("refine", None, default=(), within=TILE_SEPARATIONS, max_len=20)
    from itertools import product

    from .lbin import PaperChart

    def corner_problem(corner) -> str | None:
        try:
            PaperChart().from_point(corner)
        except ValueError as e:
            return str(e)
        return _near_axis(corner)

    for corner in product(*zip(lower, upper)):
        if corner_problem(corner):
            raise lt.err("lower", f"the working volume's corner {list(corner)}: {corner_problem(corner)}")
    side = min(b - a for a, b in zip(lower, upper))
    for k, e in (("edge", edge), *((f"refine[{i}]", e) for i, e in enumerate(refine))):
        if not e > 0:
            raise lt.err(k, f"a tile size > 0, got {e:g}")
        if e > side * (1 + 1e-9):
            raise lt.err(k, f"a tile of {e:g} is larger than the working volume's shortest side, {side:g} (upper - lower): "
                            "the tiles must fit the box")
        counts = [math.ceil((b - a) / e - 1e-9) for a, b in zip(lower, upper)]
        cells = math.prod(counts)
        if cells > 512:
            raise lt.err(k, f"{cells} cubes over the volume (at most 512: one BVP per corner)")
        # the tiles cover the volume from lower on: their far corner may lie beyond upper, and must be a fixation too
        far = [a + c * e for a, c in zip(lower, counts)]
        for corner in product(*zip(lower, far)):
            if corner_problem(corner):
                raise lt.err(k, f"the tiles of {e:g} reach {list(corner)} beyond upper: {corner_problem(corner)}")
    n = lt.int("error_map", 4)
    if not 1 <= n <= 20:
        raise lt.err("error_map", f"1..20 samples per axis, got {n}")
    sv = Reader(path, r.table("solver", default={}), "solver.", StudyError)
    sv.allow({"bvp_tol", "transcription_degree"})
    tol, deg = sv.float("bvp_tol", 1e-7), sv.int("transcription_degree", TRANSCRIPTION_DEGREE)
    if not 1e-12 <= tol <= 1e-3:
        raise sv.err("bvp_tol", f"1e-12..1e-3, got {tol:g}")
    if not 6 <= deg <= 60:
        raise sv.err("transcription_degree", f"6..60, got {deg}")
    return OptimalGazeStudy(path, r.str("title", default=path.stem), r.str("figure", default=f"{path.stem}.png"), shifts,
                            C, lower, upper, edge, tuple(refine), n, tol, deg)


# --------------------------------------------------------------------------------------------
@dataclass
class OptimalGazeResult:
    study: OptimalGazeStudy
    shifts: dict
    lut: dict
    solutions: dict = field(default_factory=dict, repr=False)
    """name -> GazeShift"""
    replays: dict = field(default_factory=dict, repr=False)
    """name -> the lookup's replayed solve_ivp solution (or None)"""
    lookups: dict = field(default_factory=dict, repr=False)
    error_map: dict = field(default_factory=dict, repr=False)
    gimbals: dict = field(default_factory=dict)
    torsion: dict = field(default_factory=dict, repr=False)

    def to_dict(self) -> dict:
        return {"schema_version": 1, "title": self.study.title, "shifts": self.shifts, "lut": self.lut, "gimbals": self.gimbals,
                "units": "lengths in eye separations (the paper's Fig. 2 frame: x up, y left to right eye, z forward); "
                         "time in the unit interval; torques T (left x, y, z, right x, y, z) in that inertial frame, "
                         "for eyes of isotropic inertia 1/4 (the metric S³ x S³ induces); angles in deg"}


TORSION_RANGE_DEG = 30.0
"""The oculomotor range the gimbals' false torsion is mapped over (gaze azimuth and elevation)."""


def _grid(lower, upper, n):
    axes = [np.linspace(a, b, 2 * n + 1)[1::2] for a, b in zip(lower, upper)]  # cell centres of an n^3 grid
    return np.array(np.meshgrid(*axes, indexing="ij")).reshape(3, -1).T


def run_optimal_gaze_study(study: OptimalGazeStudy, progress=None, workers: int | None = None) -> OptimalGazeResult:
    """Solve, check, tabulate and map (see the module docstring). A shift or a table corner
    whose BVP does not converge is reported as a :class:`StudyError` naming it."""
    try:
        return _run(study, progress, workers)
    except _Unsolved as e:
        raise StudyError(study.path, e.field, e.reason) from None
    except ValueError as e:  # a table corner's or an error-map point's BVP (a named shift's names itself: _named)
        raise StudyError(study.path, "lut", str(e)) from None


class _Unsolved(Exception):
    def __init__(self, field: str, reason: str):
        self.field, self.reason = field, reason


def _named(name: str, fn, *args, **kw):
    """``fn(*args, **kw)`` for the named shift ``name``: its failure (its BVP, its transcription,
    its replays) names ``shifts.<name>``, not the table."""
    try:
        return fn(*args, **kw)
    except ValueError as e:
        raise _Unsolved(f"shifts.{name}", str(e)) from None


def _run(study: OptimalGazeStudy, progress, workers) -> OptimalGazeResult:
    from .lbin import gaze_error_rad
    from ..parallel import map_chunks
    from .lut import build_table, error_map, linear_replay, linear_replay_error_rad, solve_T0
    from .shift import solve_shift
    from .transcription import transcribe

    say = progress or (lambda _m: None)

    def solve(C, D):
        return solve_shift(C, D, tol=study.bvp_tol)

    out, sols, bvp_s = {}, {}, []
    for name, (C, D) in study.shifts.items():
        say(f"optimal gaze shift {name}: {list(C)} -> {list(D)}")
        t0 = time.perf_counter()
        s = _named(name, solve, C, D)
        bvp_s.append(time.perf_counter() - t0)
        tr = _named(name, transcribe, C, D, degree=study.degree)
        sols[name] = s
        out[name] = {"C": list(C), "D": list(D), "T0": s.T0.tolist(), "T1": s.T1.tolist(), "cost": s.cost,
                     "linearity_error": s.linearity_error(),
                     "linear_gaze_error_deg": math.degrees(_named(name, linear_replay_error_rad, C, s.T0, D)),
                     "bvp_nodes": s.nodes,
                     "independent": {"method": "direct transcription, plane chart", "cost": tr.cost,
                                     "T0_difference": float(np.max(np.abs(tr.T0 - s.T0))),
                                     "cost_difference": abs(tr.cost - s.cost)}}
    say(f"lookup table: edge {study.edge:g} over {list(study.lower)} .. {list(study.upper)}")
    table = build_table(study.lut_C, study.lower, study.upper, study.edge, workers=workers)
    res = OptimalGazeResult(study, out, {}, sols)
    for name, (C, D) in study.shifts.items():
        if np.allclose(C, table.C) and table.contains(D):
            corners, mu, T = table.lookup(D)
            sol, q = _named(name, linear_replay, C, T)
            out[name].update({"pyramid": corners.tolist(), "weights": mu.tolist(), "lut_T0": T.tolist(),
                              "lut_gaze_error_deg": math.degrees(gaze_error_rad(q, D))})
            res.replays[name], res.lookups[name] = sol, T
        else:
            out[name].update({"pyramid": None, "weights": None, "lut_T0": None, "lut_gaze_error_deg": None})
            res.replays[name] = res.lookups[name] = None
    # one lookup against one BVP solve, side by side in this run
    probe = np.asarray(study.lower) + 0.37 * (np.asarray(study.upper) - np.asarray(study.lower))
    reps = 2000
    t0 = time.perf_counter()
    for _ in range(reps):
        table.lookup(probe)
    lookup_s = (time.perf_counter() - t0) / reps
    points = _grid(study.lower, study.upper, study.error_map)
    say(f"error map: {len(points)} points (their own BVPs, then the replays)")
    exact = np.array([T for part in map_chunks(solve_T0, np.asarray(study.lut_C, float), [list(points[k:k + 2])
                      for k in range(0, len(points), 2)], workers=workers, label="BVP", progress=False) for T, _ in part])
    # the floor no table removes: the linear history itself (Eq. 38 with each point's exact T(0))
    floor = np.array([linear_replay_error_rad(study.lut_C, T, p) for T, p in zip(exact, points)])
    res.error_map = {"points": points, "floor": floor}
    convergence = []
    for e in (study.edge, *study.refine):
        t_e = table if e == study.edge else build_table(study.lut_C, study.lower, study.upper, e, workers=workers)
        if e != study.edge:
            say(f"lookup table: edge {e:g}")
        err = error_map(t_e, points, workers)
        T_int = np.array([t_e.lookup(p)[2] for p in points])
        rel = np.linalg.norm(T_int - exact, axis=1) / np.linalg.norm(exact, axis=1)
        res.error_map[e] = err
        convergence.append({"edge": e, "cells": t_e.cells, "max_gaze_error_deg": float(np.degrees(err.max())),
                            "mean_gaze_error_deg": float(np.degrees(err.mean())), "max_T0_error_rel": float(rel.max())})
    say("gimbals: false torsion, Example 6's free eyes")
    from .gimbal import free_eye_replay, torsion_map

    maps = {o: torsion_map(o, TORSION_RANGE_DEG) for o in ("fick", "helmholtz")}
    res.torsion = maps
    res.gimbals = {"false_torsion_range_deg": TORSION_RANGE_DEG,
                   "false_torsion_max_deg": {o: float(np.abs(m[2]).max()) for o, m in maps.items()},
                   "free_eyes": {name: {e: _named(name, free_eye_replay, sols[name], e) for e in ("left", "right")} for name in sols}}
    bvp = float(np.median(bvp_s))  # the named shifts, solved at the study's tolerance
    res.lut = {"C": list(study.lut_C), "lower": list(study.lower), "upper": table.upper.tolist(), "edge": study.edge,
               "cells": table.cells, "corners": int(np.prod(table.T0.shape[:3])),
               "max_gaze_error_deg": convergence[0]["max_gaze_error_deg"], "mean_gaze_error_deg": convergence[0]["mean_gaze_error_deg"],
               "error_map_points": len(points), "convergence": convergence,
               "linear_floor_max_gaze_error_deg": float(np.degrees(floor.max())),
               "lookup_s": lookup_s, "bvp_s": bvp, "speedup": bvp / lookup_s}
    return res


# --------------------------------------------------------------------------------------------
def plot_shifts(res: OptimalGazeResult):
    """Fig. 9-10's panels per shift: the angles and velocities (BVP solid, the lookup's replay
    dashed), the fixation point's path, the torques (BVP solid, Eq. 38 from the table dashed)."""
    import matplotlib.pyplot as plt

    from .lbin import PaperChart

    names = list(res.solutions)
    fig, axes = plt.subplots(len(names), 4, figsize=(17, 3.6 * len(names)), squeeze=False)
    t = np.linspace(0, 1, 201)
    labels = ("θL", "φL", "θR")
    chart = PaperChart()
    for row, name in zip(axes, names):
        s, rep, T_int = res.solutions[name], res.replays[name], res.lookups[name]
        x, dx, _, _ = s.state(t)
        for k in range(3):
            row[0].plot(t, np.degrees(x[k]), color=f"C{k}", label=labels[k])
            row[1].plot(t, np.degrees(dx[k]), color=f"C{k}", label=labels[k] + "'")
            if rep is not None:
                y = rep.sol(t)
                row[0].plot(t, np.degrees(y[k]), "--", color=f"C{k}")
                row[1].plot(t, np.degrees(y[3 + k]), "--", color=f"C{k}")
        row[0].set_title(f"{name}: joint angles (deg) against time", fontsize=9)
        row[1].set_title(f"{name}: angular rates (deg per unit time)", fontsize=9)
        row[0].set_ylabel("angle (deg)")
        row[1].set_ylabel("rate (deg per unit time)")
        path = np.array([chart.point(xi) for xi in x.T])
        row[2].plot(path[:, 1], path[:, 0], "b-", label="optimal (BVP)")
        if rep is not None:
            rp = np.array([chart.point(yi) for yi in rep.sol(t)[:3].T])
            row[2].plot(rp[:, 1], rp[:, 0], "r:", lw=2, label="lookup, Eq. 38")
        row[2].plot(*np.asarray(s.C)[[1, 0]], "ko")
        row[2].plot(*np.asarray(s.D)[[1, 0]], "k*", ms=10)
        row[2].set_xlabel("y, left to right (eye separations)")
        row[2].set_ylabel("x, up (eye separations)")
        row[2].set_title(f"{name}: fixation point C (●) → D (★), seen from the front", fontsize=9)
        T = s.torque(t)
        for k in range(6):
            row[3].plot(t, T[k], color=f"C{k}", label=["TxL", "TyL", "TzL", "TxR", "TyR", "TzR"][k])
            if T_int is not None:
                row[3].plot(t, T_int[k] * (1 - 2 * t), "--", color=f"C{k}")
        row[3].set_title(f"{name}: control torques T (BVP solid, lookup table dashed)", fontsize=9)
        row[3].set_ylabel("T (nondimensional, Eq. 21)")
        for ax in (row[0], row[1], row[3]):
            ax.set_xlabel("t (unit time: the shift lasts 1)")
            ax.legend(fontsize=7, ncol=2)
        row[2].legend(fontsize=7)
    fig.suptitle("Optimal gaze shifts on LBIN (seed 002): Pontryagin's BVP (solid) and the lookup table's replay (dashed)")
    fig.tight_layout()
    return fig


def plot_error_map(res: OptimalGazeResult):
    """The lookup's gaze error over the working volume (one panel per height x, coarsest
    tile), how it and the interpolated T(0) shrink with the tile size."""
    import matplotlib.pyplot as plt

    em, n = res.error_map, res.study.error_map
    P = em["points"]
    e0 = np.degrees(em[res.study.edge]).reshape(n, n, n)  # (x, y, z), the grid's order
    xs = np.unique(P[:, 0])
    (_, y0, z0), (_, y1, z1) = res.study.lower, res.study.upper
    fig, ax = plt.subplots(1, n + 2, figsize=(4.0 * (n + 2), 3.8))
    vmax = float(e0.max())
    for k in range(n):  # each sample is the centre of its cell: the panel spans the working volume (one sample too)
        im = ax[k].imshow(e0[k].T, origin="lower", extent=(y0, y1, z0, z1), vmin=0, vmax=vmax, cmap="viridis",
                          aspect="auto")
        ax[k].set_title(f"tile {res.study.edge:g}: gaze error at x = {xs[k]:.2f}", fontsize=9)
        ax[k].set_xlabel("y, left to right (eye separations)")
        ax[k].set_ylabel("z, forward (eye separations)")
    fig.colorbar(im, ax=ax[n - 1], label="gaze error at the end (deg)")
    conv = res.lut["convergence"]
    edges = np.array([c["edge"] for c in conv])
    ax[n].loglog(edges, [c["max_gaze_error_deg"] for c in conv], "o-", label="max")
    ax[n].loglog(edges, [c["mean_gaze_error_deg"] for c in conv], "s-", label="mean")
    ax[n].axhline(res.lut["linear_floor_max_gaze_error_deg"], color="k", ls=":", label="floor: Eq. 38 with exact T(0), max")
    ax[n].set_xlabel("tile size (eye separations)")
    ax[n].set_ylabel("gaze error at the end (deg)")
    ax[n].set_title("lookup gaze error vs tile size", fontsize=9)
    ax[n].legend(fontsize=7)
    rel = np.array([c["max_T0_error_rel"] for c in conv])
    ax[n + 1].loglog(edges, rel, "o-", label="max |T_int(0) − T(0)| / |T(0)|")
    ax[n + 1].loglog(edges, rel[0] * (edges / edges[0]) ** 2, "k:", label="∝ tile²")
    ax[n + 1].set_xlabel("tile size (eye separations)")
    ax[n + 1].set_ylabel("relative error of T(0)")
    ax[n + 1].set_title("interpolated initial torque (Eq. 37)", fontsize=9)
    ax[n + 1].legend(fontsize=7)
    fig.tight_layout()
    return fig


def plot_torsion(res: OptimalGazeResult):
    """The camera roll (false torsion) each roll-free gimbal order has against Listing's law."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(10, 4.2))
    lim = max(float(np.abs(m[2]).max()) for m in res.torsion.values())
    for a, (order, (az, el, t)) in zip(ax, res.torsion.items()):
        im = a.imshow(t.T, origin="lower", extent=(az[0], az[-1], el[0], el[-1]), cmap="RdBu_r", vmin=-lim, vmax=lim)
        a.set_title(f"{order}: roll against Listing (deg)" + ("  — the BBCPD's order" if order == "helmholtz" else ""), fontsize=9)
        a.set_xlabel("gaze azimuth (deg)")
        a.set_ylabel("gaze elevation (deg)")
        fig.colorbar(im, ax=a)
    fig.tight_layout()
    return fig
