"""Design-space sweeps (``kind = "sweep"``): a grid of design parameters, each point's servo
torques along a motion set, and which servo choices can carry it (the file:
:mod:`headdesign.checks.sweep_file`).

Axes are dotted design paths (SI, as :meth:`headdesign.design.Design.get` reads them). Two sorts:

- *inertial* axes (``catalogue.<component>.mass_kg`` of a uniform-solid component, its
  ``com_m[i]``; of a URDF design, ``links.<link>.mass_kg`` and ``links.<link>.com_m[i]``) change the bodies' inertial parameters only: every point of them is a column
  of the one regressor product of its kinematic variant (:mod:`headdesign.dynamics.inertial_basis`);
- every other axis (``layout.tilt_axis_height_m`` moves the tilt joint and with it the CoM
  offset D, ``layout.pan_offset_m`` is the baseline, component sizes ...) makes a kinematic
  variant: the design is rebuilt and validated, its regressor built once.

Each kinematic variant's clearance along the motion set (:mod:`headdesign.checks.clearance`:
the smallest distance between parts that may collide, nominal placements) is the
``min_clearance_mm`` column, and the ``no_self_collision`` and ``min_clearance`` requirements
hold it. The servo choice (``[servos]``) costs nothing more: the same torques are held to each servo's
torque-speed line and ratings. A point that is not physical (a part heavier than solid
material, a CoM outside its part, a layout that does not fit) is reported with its reason and
skipped; an axis none of whose values is physical is bad input.

How it runs: the grid is cut into tasks of at most :data:`TASK_POINTS` inertial points of one
kinematic variant. A task builds its variant (the design, its motions — an optimal gaze shift
aims that variant's own cameras —, its clearance and regressor; a worker keeps the last ones
it built), reduces its points' metrics in blocks (:mod:`headdesign.checks.reduce`: memory is a
block's) and returns its rows as columns. The rows reach the table (:mod:`headdesign.checks.sweep_table`,
Parquet or CSV) in grid order as the tasks finish, a bounded number held at a time
(:func:`headdesign.parallel.stream_chunks`): memory does not grow with the grid, and the same
grid gives the same table on one process, a local pool or a Dask cluster.
"""

from __future__ import annotations

import math
import secrets
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .._frozen import freeze_fields
from ..design import UrdfDesign, load_design
from ..dynamics import build_inertial_basis
from ..errors import DesignError, StudyError
from ..parallel import stream_chunks
from .clearance import motion_set_clearance
from .metrics import ServoTerms, build_evaluator, finish_metrics
from .motions import build_motions
from .requirements import NEEDS_COLLISION, passes, requirement_values
from .sweep_file import SweepStudy, check_table_fits
from .sweep_table import PER_JOINT_DESIGN, PER_JOINT_SERVO, Coded, TableWriter, column_names, read_table

TASK_POINTS = 20000
"""Inertial points of one variant per task: a task's rows (two servo choices: 40,000) are a few MB."""


def inertial_validity(design, axes, grid: np.ndarray) -> np.ndarray:
    """(M,) per point of the inertial grid, "" or why it is not physical (as the design's own
    checks would say); the reason of each point's first failing axis."""
    reasons = np.full(grid.shape[0], "", dtype=object)
    bad = np.zeros(grid.shape[0], bool)

    def fail(mask, why):
        new = np.flatnonzero(mask & ~bad)
        for n in new:  # only the points that fail: the physical ones cost no Python
            reasons[n] = why(grid[n])
        bad[new] = True

    for k, a in enumerate(axes):
        v = grid[:, k]
        if a.com_index is None:
            fail(v <= 0, lambda row, a=a, k=k: f"{a.path}: {row[k]:.6g} kg; a mass must be > 0")
        if isinstance(design, UrdfDesign):  # a URDF link: a mass > 0 (its range was checked on reading); any CoM
            continue
        comp = getattr(design.catalogue, a.component)
        if a.com_index is None:
            solid = comp.density_kg_m3 * comp.solid_volume_m3()
            fail(v > solid * (1 + 1e-9), lambda row, a=a, k=k, solid=solid:
                 f"{a.path}: {row[k]:.6g} kg is more than solid material of its shape ({solid:.6g} kg)")
        else:
            half = comp.size_m[a.com_index] / 2
            fail(np.abs(v) > half + 1e-12, lambda row, a=a, k=k, half=half:
                 f"{a.path}: {row[k]:.6g} m puts the CoM outside the part (half-size {half} m)")
    return reasons


@dataclass(frozen=True)
class _Shared:
    """What every task needs, sent to each worker once."""

    token: str
    study: SweepStudy
    base: object
    kinematic: tuple
    inertial: tuple
    in_grid: np.ndarray
    kin_points: np.ndarray
    joints: tuple
    servo_sets: dict

    def __post_init__(self):
        freeze_fields(self)


@dataclass
class _Variant:
    """A kinematic variant as a worker built it: why its points are not physical, and if any
    is, what evaluates them."""

    reasons: np.ndarray
    evaluator: object = None
    motions: list = None
    clearance_m: float = math.nan
    n_parts: int = 0
    axis_parts: list = None
    """Per inertial axis: (the parts it varies, their nominal value, CoM coordinate or None)."""


_VARIANTS: dict = {}
"""The variants this process built last: {(run token, variant): _Variant}."""


def _variant(sh: _Shared, v: int) -> _Variant:
    key = (sh.token, v)
    if key in _VARIANTS:
        return _VARIANTS[key]
    values = {a.path: float(x) for a, x in zip(sh.kinematic, sh.kin_points[v])}
    M = sh.in_grid.shape[0]
    try:
        d = sh.base.with_values(values) if values else sh.base
    except DesignError as e:
        built = _Variant(np.full(M, f"{e.field}: {e.reason}", dtype=object))
    else:
        # Each inertial point is held to the varied design's parts (a smaller part holds less mass).
        built = _Variant(inertial_validity(d, sh.inertial, sh.in_grid))
        if (built.reasons == "").any():
            basis = build_inertial_basis(d)
            built.motions = build_motions(sh.study, basis.head)  # this variant's own (its cameras aim an optimal gaze shift)
            # Geometry is the kinematic variant's: its clearance holds for every inertial point of it.
            built.clearance_m = float(motion_set_clearance(d, built.motions).min_distance_m[0])
            built.evaluator = build_evaluator(basis, built.motions, sh.servo_sets, sh.study.dt_s, posture_steps=41)
            built.n_parts = len(basis.names)
            built.axis_parts = [(basis.parts_of(a.component), d.get(a.path), a.com_index) for a in sh.inertial]
    while len(_VARIANTS) >= 2:
        _VARIANTS.pop(next(iter(_VARIANTS)))
    _VARIANTS[key] = built
    return built


@dataclass(frozen=True)
class _Task:
    variant: int
    start: int
    stop: int


@dataclass
class _Chunk:
    """A task's rows as columns, and what the run's summary needs of them."""

    columns: dict
    counts: dict
    skipped: dict
    built: bool
    first_reason: str
    regressor_shape: tuple = ()


def _sweep_chunk(sh: _Shared, task: _Task) -> _Chunk:
    study, S = sh.study, len(sh.servo_sets)
    var = _variant(sh, task.variant)
    pts = np.arange(task.start, task.stop)
    n = pts.size
    reasons = var.reasons[task.start:task.stop]
    ok = reasons == ""
    rows = n * S
    # Text columns as codes into their distinct values: no Python string per row.
    why, first_at, code = np.unique(reasons.astype(str), return_index=True, return_inverse=True)
    status = Coded(np.repeat(code.ravel(), S), ["ok" if not w else f"skipped: {w}" for w in why])
    cols = {"point": np.repeat(task.variant * sh.in_grid.shape[0] + pts, S).astype(np.int64),
            "servo": Coded(np.tile(np.arange(S), n), list(sh.servo_sets)), "status": status}
    for a, val in zip(sh.kinematic, sh.kin_points[task.variant]):
        cols[a.path] = np.full(rows, float(val))
    for k, a in enumerate(sh.inertial):
        cols[a.path] = np.repeat(sh.in_grid[pts, k], S)

    def put(name, per_point=None, per_servo=None):
        """Fill a column over the task's rows: NaN where skipped; ``per_point`` (n_ok,) is the
        same for every servo, ``per_servo`` {servo: (n_ok,)} is not."""
        out = np.full((n, S), np.nan)
        if per_point is not None:
            out[ok] = np.asarray(per_point)[:, None]
        else:
            for i, s in enumerate(sh.servo_sets):
                out[ok, i] = per_servo[s]
        cols[name] = out.ravel()

    feasible = np.zeros((n, S), bool)
    failed = np.zeros((n, S), np.int32)  # codes into failed_names; 0: none failed
    failed_names = {"": 0}
    shape = ()
    if ok.any():
        ev = var.evaluator
        sel = pts[ok]
        scale = np.ones((sel.size, var.n_parts))
        co = np.zeros((sel.size, var.n_parts, 3))
        for k, (idx, nominal, com) in enumerate(var.axis_parts):
            if com is None:
                scale[:, idx] = (sh.in_grid[sel, k] / nominal)[:, None]
            else:
                co[:, idx, com] = (sh.in_grid[sel, k] - nominal)[:, None]
        raw = ev(scale, co)
        finished = {req.name: finish_metrics(raw, var.motions, req.dwell_s) for req in study.requirements}
        # The table's RMS is over the rms_torque requirement's duty cycle (its dwell), if any.
        table = finished.get("rms_torque") or finish_metrics(raw, var.motions, 0.0)
        dm = table["design"]
        put("total_mass_kg", dm.value("total_mass_kg"))
        for j in sh.joints:
            for name in PER_JOINT_DESIGN:
                put(f"{name}.{j}", dm.value(name, j))
        for name in PER_JOINT_SERVO:
            for j in sh.joints:
                put(f"{name}.{j}", per_servo={s: table[s].value(name, j) for s in sh.servo_sets})
        put("holding_power_W", per_servo={s: table[s].value("holding_power_W") for s in sh.servo_sets})
        put("gaze_shift_energy_J", per_servo={s: table[s].value("gaze_shift_energy_J") for s in sh.servo_sets})
        put("min_clearance_mm", np.full(sel.size, var.clearance_m * 1e3))
        # Pass/fail of every requirement instance, every point at once; the names that fail,
        # joined per row through the distinct patterns (a handful), not per row.
        for i, s in enumerate(sh.servo_sets):
            verdicts = [(f"{req.name}[{j}]" if j else req.name, passes(vals, limit))
                        for req in study.requirements if req.name not in NEEDS_COLLISION
                        for j, vals, limit in requirement_values(req, finished[req.name]["design"], finished[req.name][s],
                                                                 {jj: s for jj in sh.joints}, study.servos)]
            verdicts += [(req.name, passes(np.full(sel.size, var.clearance_m), req.absolute_limit, at_least=True))
                         for req in study.requirements if req.name in NEEDS_COLLISION]
            fails = np.stack([~v for _, v in verdicts], axis=1) if verdicts else np.zeros((sel.size, 0), bool)
            patterns, which = np.unique(fails, axis=0, return_inverse=True)
            names = [" ".join(nm for (nm, _), f in zip(verdicts, pat) if f) for pat in patterns]
            codes = np.array([failed_names.setdefault(nm, len(failed_names)) for nm in names], np.int32)
            failed[ok, i] = codes[which.ravel()]
            feasible[ok, i] = ~fails.any(axis=1)
        reg = ev.regressor
        shape = (reg.U.shape[0], int(reg.columns.size), reg.rank)
    else:  # no physical point: every number NaN
        for name in column_names(tuple(a.path for a in study.axes), sh.joints):
            cols.setdefault(name, np.full(rows, np.nan))
    cols["feasible"] = feasible.ravel()
    cols["failed"] = Coded(failed.ravel(), list(failed_names))
    counts = {s: (int(ok.sum()), int(feasible[:, i].sum())) for i, s in enumerate(sh.servo_sets)}
    skipped = {}
    counted = np.bincount(code.ravel(), minlength=len(why))
    for i in np.argsort(first_at):  # each field's first reason: that of its first point in the grid
        w, c = why[i], counted[i]
        if w:
            f = w.split(":", 1)[0]
            k, first = skipped.get(f, (0, w))
            skipped[f] = (k + int(c), first)
    first_reason = str(reasons[np.flatnonzero(~ok)[0]]) if (~ok).any() else ""
    return _Chunk(cols, counts, skipped, var.evaluator is not None, first_reason, shape)


@dataclass
class SweepResult:
    """A finished sweep: its counts, and where its table is (one row per design point and
    servo choice; :mod:`headdesign.checks.sweep_table` for the columns).

    Attributes:
        table_source: The table's path, or its Parquet bytes (a sweep run without a path).
        counts: ``{servo: (physical points, feasible points)}``.
        skipped_counts: ``{field: (points skipped for it, the first reason)}``.
    """

    title: str
    path: str
    axes: tuple[str, ...]
    servos: tuple[str, ...]
    table_source: object = None
    counts: dict = field(default_factory=dict)
    skipped_counts: dict = field(default_factory=dict)
    n_points: int = 0
    variants: int = 0
    rows: int = 0
    regressor_shape: tuple = ()

    def table(self, columns=None):
        """The table as a pandas DataFrame (``columns`` only, if given)."""
        return read_table(self.table_source, columns)

    @property
    def columns(self) -> dict:
        """``{column: numpy array}`` of the whole table, read into memory."""
        df = self.table()
        return {c: np.asarray(df[c]) for c in df.columns}

    @property
    def n_skipped(self) -> int:
        return sum(n for n, _ in self.skipped_counts.values())

    def skipped_by_field(self) -> dict:
        """``{field: (count, first reason)}`` of the skipped points."""
        return dict(self.skipped_counts)

    def summary(self) -> dict:
        out = {"points": self.n_points, "kinematic_variants": self.variants, "skipped_points": self.n_skipped,
               "feasible_fraction": {}}
        for s in self.servos:
            n, f = self.counts.get(s, (0, 0))
            out["feasible_fraction"][s] = f / n if n else math.nan
        return out

    PLOT_POINTS = 100_000
    """Points drawn per panel at most: a larger table is drawn every k-th row (the caption says so)."""

    def plot(self):
        """Top: peak and RMS tilt servo torque against D, coloured by the load mass. Bottom: the
        feasible region under each servo choice in the (D, load mass) plane. Read from the table."""
        import matplotlib.pyplot as plt

        df = self.table(["servo", "status", "com_distance_m.tilt", "load_mass_kg.tilt", "peak_torque_Nm.tilt",
                         "rms_torque_Nm.tilt", "feasible"])
        step = max(1, math.ceil(len(df) / (self.PLOT_POINTS * max(1, len(self.servos)))))
        df = df.iloc[::step]
        ok = np.asarray(df["status"] == "ok")
        servo = np.asarray(df["servo"])
        first = ok & (servo == self.servos[0])
        ncol = max(2, len(self.servos))
        fig, axs = plt.subplots(2, ncol, figsize=(4.6 * ncol, 8), squeeze=False)
        D = np.asarray(df["com_distance_m.tilt"]) * 1e3
        mass = np.asarray(df["load_mass_kg.tilt"])
        thin = f", every {step}th row" if step > 1 else ""
        for ax, key, label in ((axs[0, 0], "peak_torque_Nm.tilt", "peak tilt servo torque (N·m)"),
                               (axs[0, 1], "rms_torque_Nm.tilt", "RMS tilt servo torque, duty cycle (N·m)")):
            sc = ax.scatter(D[first], np.asarray(df[key])[first], c=mass[first], s=6, cmap="viridis", rasterized=True)
            ax.set_xlabel("tilt-load CoM offset D (mm)")
            ax.set_ylabel(label)
            ax.grid(True, alpha=0.3)
            fig.colorbar(sc, ax=ax, label="tilt load mass (kg)")
            ax.set_title(f"{self.title}\n(servo torque with {self.servos[0]}{thin})", fontsize=9)
        for ax in axs[0, 2:]:
            ax.axis("off")
        feasible = np.asarray(df["feasible"]).astype(bool)
        for k, s in enumerate(self.servos):
            ax = axs[1, k]
            sel = ok & (servo == s)
            feas = sel & feasible
            ax.scatter(D[sel & ~feas], mass[sel & ~feas], s=7, color="tab:red", label="infeasible", rasterized=True)
            ax.scatter(D[feas], mass[feas], s=7, color="tab:green", label="feasible", rasterized=True)
            ax.set_xlabel("tilt-load CoM offset D (mm)")
            ax.set_ylabel("tilt load mass (kg)")
            ax.grid(True, alpha=0.3)
            ax.set_title(f"feasible under {s}", fontsize=9)
            ax.legend(fontsize=7, loc="upper right")
        for ax in axs[1, len(self.servos):]:
            ax.axis("off")
        fig.tight_layout()
        return fig


def sweep_grid(study: SweepStudy):
    """(kinematic axes, inertial axes, inertial grid (M, d), kinematic points)."""
    kin = tuple(a for a in study.axes if not a.inertial)
    ine = tuple(a for a in study.axes if a.inertial)
    return kin, ine, _product(ine), _product(kin)


def _product(axes) -> np.ndarray:
    """(points, axes) every combination of the axes' values, the last axis fastest."""
    if not axes:
        return np.zeros((1, 0))
    return np.stack(np.meshgrid(*[np.asarray(a.values, float) for a in axes], indexing="ij"), axis=-1).reshape(-1, len(axes))


def run_sweep(study: SweepStudy, workers: int | None = None, scheduler: str | None = None, progress: bool = True,
              out=None, fmt: str = "parquet") -> SweepResult:
    """Evaluate every point of the grid (see :mod:`headdesign.checks.sweep_file`), writing the
    table (``fmt``: "parquet" or "csv") to ``out`` (a path or binary file; None: its bytes are
    kept in the result) as the tasks finish. Refused before any work if the table would not
    fit (:func:`~headdesign.checks.sweep_file.check_table_fits`). A grid none of whose points is physical raises :class:`StudyError` (what was
    written is then the caller's to discard)."""
    import io

    check_table_fits(study, out if isinstance(out, (str, Path)) else None, fmt)
    base = load_design(study.design)
    kin, ine, in_grid, kin_points = sweep_grid(study)
    M = in_grid.shape[0]
    joints = tuple(base.roles)  # a URDF design's mapped roles (a pan-tilt unit's two)
    servo_sets = {s: {j: ServoTerms.from_model(s, m) for j in joints} for s, m in study.servos.items()}
    shared = _Shared(secrets.token_hex(8), study, base, kin, ine, in_grid, kin_points, joints, servo_sets)
    per_task = max(1, math.ceil(M / math.ceil(M / TASK_POINTS)))
    tasks = [_Task(v, i, min(i + per_task, M)) for v in range(len(kin_points)) for i in range(0, M, per_task)]
    sink = io.BytesIO() if out is None else out
    writer = TableWriter(sink, fmt, [a.path for a in study.axes], joints)
    res = SweepResult(study.title, str(study.path), tuple(a.path for a in study.axes), tuple(study.servos))
    counts = {s: [0, 0] for s in study.servos}
    built, first_reason = set(), ""
    try:
        for task, chunk in zip(tasks, stream_chunks(_sweep_chunk, shared, tasks, scheduler, workers, label="sweep", progress=progress)):
            writer.write(chunk.columns)
            for s, (n, f) in chunk.counts.items():
                counts[s][0] += n
                counts[s][1] += f
            for f, (n, why) in chunk.skipped.items():
                c, first = res.skipped_counts.get(f, (0, why))
                res.skipped_counts[f] = (c + n, first)
            if chunk.built:
                built.add(task.variant)
                res.regressor_shape = res.regressor_shape or chunk.regressor_shape
            first_reason = first_reason or chunk.first_reason
    finally:
        writer.close()
    if not built:
        raise StudyError(study.path, "axes", f"no point of the sweep is a physical design: {first_reason or 'empty grid'}")
    res.counts = {s: tuple(v) for s, v in counts.items()}
    res.n_points = len(kin_points) * M
    res.variants = len(built)
    res.rows = writer.rows
    res.table_source = sink.getvalue() if out is None else (Path(out) if isinstance(out, (str, Path)) else None)
    return res
