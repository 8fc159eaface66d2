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
"""

from __future__ import annotations

import csv
import io
import itertools
import math
from dataclasses import dataclass, field

import numpy as np

from .._frozen import freeze_fields
from ..design import UrdfDesign, load_design
from ..dynamics import build_inertial_basis
from ..errors import DesignError, StudyError
from ..parallel import map_chunks
from .metrics import MotionMetrics, ServoTerms, build_evaluator, concat_metrics, finish_metrics
from .motions import build_motions
from .clearance import motion_set_clearance
from .requirements import NEEDS_COLLISION, passes, requirement_values
from .sweep_file import SweepStudy


def inertial_validity(design, axes, grid: np.ndarray) -> list[str]:
    """Per point of the inertial grid, "" or why it is not physical (as the design's own
    checks would say)."""
    reasons = [""] * grid.shape[0]
    if isinstance(design, UrdfDesign):  # a URDF link: a mass > 0 (its range was checked on reading); any CoM
        for k, a in enumerate(axes):
            for n, v in enumerate(grid[:, k]):
                if not reasons[n] and a.com_index is None and v <= 0:
                    reasons[n] = f"{a.path}: {v:.6g} kg; a mass must be > 0"
        return reasons
    for k, a in enumerate(axes):
        comp = getattr(design.catalogue, a.component)
        for n, v in enumerate(grid[:, k]):
            if reasons[n]:
                continue
            if a.com_index is None:
                solid = comp.density_kg_m3 * comp.solid_volume_m3()
                if v <= 0:
                    reasons[n] = f"{a.path}: {v:.6g} kg; a mass must be > 0"
                elif v > solid * (1 + 1e-9):
                    reasons[n] = f"{a.path}: {v:.6g} kg is more than solid material of its shape ({solid:.6g} kg)"
            elif abs(v) > comp.size_m[a.com_index] / 2 + 1e-12:
                reasons[n] = f"{a.path}: {v:.6g} m puts the CoM outside the part (half-size {comp.size_m[a.com_index] / 2} m)"
    return reasons


@dataclass(frozen=True)
class _Task:
    variant: int
    rows: np.ndarray
    mass_scale: np.ndarray
    com_offset_m: np.ndarray

    def __post_init__(self):
        freeze_fields(self)


def _evaluate_task(evaluators: dict, task: _Task) -> MotionMetrics:
    return evaluators[task.variant](task.mass_scale, task.com_offset_m, None)


@dataclass
class SweepResult:
    """One row per (design point, servo choice). ``columns`` hold arrays of equal length, SI,
    each named with its unit (the CSV's columns)."""

    title: str
    path: str
    axes: tuple[str, ...]
    servos: tuple[str, ...]
    columns: dict = field(default_factory=dict)
    skipped: list = field(default_factory=list)
    n_points: int = 0
    variants: int = 0
    regressor_shape: tuple = ()

    def to_csv(self) -> str:
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        keys = list(self.columns)
        w.writerow(keys)
        cols = [self.columns[k] for k in keys]
        for i in range(len(cols[0])):
            w.writerow([_cell(c[i]) for c in cols])
        return buf.getvalue()

    def skipped_by_field(self) -> dict:
        """``{field: (count, first reason)}`` of the skipped points."""
        out = {}
        for _point, why in self.skipped:
            f = why.split(":", 1)[0]
            n, first = out.get(f, (0, why))
            out[f] = (n + 1, first)
        return out

    def summary(self) -> dict:
        ok = self.columns["status"] == "ok"
        out = {"points": self.n_points, "kinematic_variants": self.variants, "skipped_points": len(self.skipped),
               "feasible_fraction": {}}
        for s in self.servos:
            sel = ok & (self.columns["servo"] == s)
            out["feasible_fraction"][s] = float(np.mean(self.columns["feasible"][sel])) if sel.any() else math.nan
        return out

    def plot(self):
        """Top: peak and RMS tilt servo torque against D, coloured by the load mass. Bottom: the
        feasible region under each servo choice in the (D, load mass) plane."""
        import matplotlib.pyplot as plt

        c = self.columns
        ok = c["status"] == "ok"
        first = ok & (c["servo"] == self.servos[0])
        ncol = max(2, len(self.servos))
        fig, axs = plt.subplots(2, ncol, figsize=(4.6 * ncol, 8), squeeze=False)
        D = c["com_distance_m.tilt"] * 1e3
        mass = c["load_mass_kg.tilt"]
        for ax, key, label in ((axs[0, 0], "peak_torque_Nm.tilt", "peak tilt servo torque (N·m)"),
                               (axs[0, 1], "rms_torque_Nm.tilt", "RMS tilt servo torque, duty cycle (N·m)")):
            sc = ax.scatter(D[first], c[key][first], c=mass[first], s=6, cmap="viridis")
            ax.set_xlabel("tilt-load CoM offset D (mm)")
            ax.set_ylabel(label)
            ax.grid(True, alpha=0.3)
            fig.colorbar(sc, ax=ax, label="tilt load mass (kg)")
            ax.set_title(f"{self.title}\n(servo torque with {self.servos[0]})", fontsize=9)
        for ax in axs[0, 2:]:
            ax.axis("off")
        for k, s in enumerate(self.servos):
            ax = axs[1, k]
            sel = ok & (c["servo"] == s)
            feas = sel & c["feasible"].astype(bool)
            ax.scatter(D[sel & ~feas], mass[sel & ~feas], s=7, color="tab:red", label="infeasible")
            ax.scatter(D[feas], mass[feas], s=7, color="tab:green", label="feasible")
            ax.set_xlabel("tilt-load CoM offset D (mm)")
            ax.set_ylabel("tilt load mass (kg)")
            ax.grid(True, alpha=0.3)
            ax.set_title(f"feasible under {s}", fontsize=9)
            ax.legend(fontsize=7, loc="upper right")
        for ax in axs[1, len(self.servos):]:
            ax.axis("off")
        fig.tight_layout()
        return fig


def _cell(v):
    if isinstance(v, (float, np.floating)):
        return f"{float(v):.7g}" if math.isfinite(v) else ("nan" if math.isnan(v) else ("inf" if v > 0 else "-inf"))
    if isinstance(v, (bool, np.bool_)):
        return "1" if v else "0"
    return str(v)


def run_sweep(study: SweepStudy, workers: int | None = None, scheduler: str | None = None, progress: bool = True) -> SweepResult:
    """Evaluate every point of the grid; see :mod:`headdesign.checks.sweep_file`."""
    base = load_design(study.design)
    kin = [a for a in study.axes if not a.inertial]
    ine = [a for a in study.axes if a.inertial]
    in_grid = np.array(list(itertools.product(*[a.values for a in ine])), float).reshape(-1, len(ine))
    M = in_grid.shape[0]
    kin_points = list(itertools.product(*[a.values for a in kin]))
    joints = base.roles  # a URDF design's mapped roles (a pan-tilt unit's two)
    servo_sets = {s: {j: ServoTerms.from_model(s, m) for j in joints} for s, m in study.servos.items()}
    evaluators, tasks, variant_info, clearance_m = {}, [], [], {}
    skipped = []
    motions = None
    for v, kp in enumerate(kin_points):
        values = dict(zip([a.path for a in kin], kp))
        try:
            d = base.with_values(values) if values else base
        except DesignError as e:
            variant_info.append((kp, [f"{e.field}: {e.reason}"] * M))
            continue
        # Each inertial point is held to the varied design's parts (a smaller part holds less mass).
        reasons = inertial_validity(d, ine, in_grid)
        variant_info.append((kp, reasons))
        rows = np.flatnonzero([not r for r in reasons])
        if not rows.size:
            continue
        basis = build_inertial_basis(d)
        motions = motions or build_motions(study, basis.head)
        # Geometry is the kinematic variant's: its clearance holds for every inertial point of it.
        clearance_m[v] = float(motion_set_clearance(d, motions).min_distance_m[0])
        ev = build_evaluator(basis, motions, servo_sets, study.dt_s, posture_steps=41)
        evaluators[v] = ev
        P = len(basis.names)
        scale = np.ones((M, P))
        co = np.zeros((M, P, 3))
        for k, a in enumerate(ine):
            idx = basis.parts_of(a.component)
            nominal = d.get(a.path)  # the component's (or a URDF link's) mass or CoM coordinate
            if a.com_index is None:
                scale[:, idx] = (in_grid[:, k] / nominal)[:, None]
            else:
                co[:, idx, a.com_index] = (in_grid[:, k] - nominal)[:, None]
        size = ev.designs_per_chunk()
        for i in range(0, rows.size, size):
            rr = rows[i:i + size]
            tasks.append(_Task(v, rr, scale[rr], co[rr]))
    if not evaluators:
        first = next((r for _, reasons in variant_info for r in reasons if r), "empty grid")
        raise StudyError(study.path, "axes", f"no point of the sweep is a physical design: {first}")
    results = map_chunks(_evaluate_task, evaluators, tasks, scheduler, workers, label="sweep", progress=progress)

    # Assemble rows: (variant, inertial point) x servo.
    per_variant: dict = {}
    for task, raw in zip(tasks, results):
        per_variant.setdefault(task.variant, []).append((task.rows, raw))
    cols: dict = {}
    res = SweepResult(study.title, str(study.path), tuple(a.path for a in study.axes), tuple(study.servos), cols)
    rows_out = []
    for v, (kp, reasons) in enumerate(variant_info):
        finished = {}
        if v in per_variant:
            parts = per_variant[v]
            raw = concat_metrics([p for _, p in parts])
            idx = np.concatenate([r for r, _ in parts])
            finished = {req.name: finish_metrics(raw, motions, req.dwell_s) for req in study.requirements}
            # The table's RMS is over the rms_torque requirement's duty cycle (its dwell), if any.
            base_metrics = finished.get("rms_torque") or finish_metrics(raw, motions, 0.0)
            # Pass/fail of every requirement instance over all of the variant's points at once.
            verdicts = {s: [(f"{req.name}[{j}]" if j else req.name, passes(vals, limit))
                            for req in study.requirements if req.name not in NEEDS_COLLISION
                            for j, vals, limit in requirement_values(req, finished[req.name]["design"], finished[req.name][s],
                                                                     {jj: s for jj in joints}, study.servos)]
                        + [(req.name, passes(np.full(idx.size, clearance_m[v]), req.absolute_limit, at_least=True))
                           for req in study.requirements if req.name in NEEDS_COLLISION]
                        for s in study.servos}
            pos = {int(n): i for i, n in enumerate(idx)}
        for n in range(M):
            point = dict(zip([a.path for a in kin], kp)) | dict(zip([a.path for a in ine], in_grid[n]))
            why = reasons[n]
            if why:
                skipped.append((point, why))
            for s in study.servos:
                row = {"point": str(v * M + n), "servo": s, "status": "ok" if not why else f"skipped: {why}"}
                row.update({a.path: point[a.path] for a in study.axes})
                if not why:
                    i = pos[n]
                    dm, sm = base_metrics["design"], base_metrics[s]
                    row["total_mass_kg"] = float(dm.value("total_mass_kg")[i])
                    for j in dm.per_joint["load_mass_kg"]:
                        row[f"load_mass_kg.{j}"] = float(dm.value("load_mass_kg", j)[i])
                        row[f"com_distance_m.{j}"] = float(dm.value("com_distance_m", j)[i])
                    for k in ("peak_torque_Nm", "rms_torque_Nm", "torque_speed_use"):
                        for j in joints:
                            row[f"{k}.{j}"] = float(sm.value(k, j)[i])
                    row["holding_power_W"] = float(sm.value("holding_power_W")[i])
                    row["gaze_shift_energy_J"] = float(sm.value("gaze_shift_energy_J")[i])
                    row["min_clearance_mm"] = clearance_m[v] * 1e3  # mm, the CSV's one non-SI column (a clearance reads in mm)
                    failed = [name for name, ok in verdicts[s] if not ok[i]]
                    row["feasible"] = not failed
                    row["failed"] = " ".join(failed)
                rows_out.append(row)
    keys = list(dict.fromkeys(k for r in rows_out for k in r))
    for k in keys:
        vals = [r.get(k, math.nan if k not in ("point", "servo", "status", "failed") else "") for r in rows_out]
        if k == "feasible":
            vals = [bool(x) if isinstance(x, (bool, np.bool_)) else False for x in vals]  # a skipped point is not feasible
        cols[k] = np.array(vals, dtype=object if k in ("point", "servo", "status", "failed") else (bool if k == "feasible" else float))
    res.skipped = skipped
    res.n_points = len(kin_points) * M
    res.variants = len(evaluators)
    reg = next(iter(evaluators.values())).regressor
    res.regressor_shape = (reg.U.shape[0], int(reg.columns.size), reg.rank)
    return res
