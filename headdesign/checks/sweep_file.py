"""Sweep files (``kind = "sweep"``): the design, servo choices, motions, requirements and the
grid's axes.

Axes are dotted design paths (SI, as :meth:`headdesign.design.Design.get` reads them) with
``values`` or ``start, stop, num``. :func:`classify_axis` tells the two sorts apart: an
*inertial* axis (the mass or a CoM coordinate of a uniform-solid component) varies the bodies'
inertial parameters only; any other is *kinematic* (it rebuilds the design). How each is
evaluated: :mod:`headdesign.checks.sweep`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._frozen import freeze_fields
from .._ranges import SAMPLE_STEP_S
from .._toml import Reader, read_toml
from ..design import UrdfDesign, load_design
from ..design.design_file import design_field_range
from ..errors import DesignError, StudyError
from ..parallel import check_memory
from ._servo_table import read_servo_models
from .motions import read_motions
from .requirements import read_requirements
from .sweep_table import FORMATS, bytes_per_row


@dataclass(frozen=True)
class Axis:
    """One ``[[axes]]`` table: a dotted design field and its values (SI, the field's unit)."""

    path: str
    values: np.ndarray
    """(n,) read-only, SI (an array: a grid of millions of values costs 8 bytes each)."""
    component: str | None = None
    """For an inertial axis, the catalogue component it varies."""
    com_index: int | None = None

    def __post_init__(self):
        freeze_fields(self)

    @property
    def inertial(self) -> bool:
        return self.component is not None


@dataclass(frozen=True)
class SweepStudy:
    """A loaded sweep file (paths resolved against it; ``dt_s``: the motions' sampling step, s)."""

    path: Path
    title: str
    design: Path
    servos: dict
    motions: dict
    axes: tuple[Axis, ...]
    requirements: tuple
    figure: str
    table: str
    dt_s: float = 1e-3
    joints: tuple = ()
    """The design's roles (the table's joint columns)."""

    def __post_init__(self):
        freeze_fields(self)

    @property
    def n_points(self) -> int:
        return math.prod(len(a.values) for a in self.axes)


def load_sweep(path: str | Path) -> SweepStudy:
    """Load and check a sweep file. Raises :class:`StudyError` (or DesignError) on bad input."""
    path = Path(path)
    doc = read_toml(path, StudyError)
    r = Reader(path, doc, "", StudyError)
    r.allow({"schema_version", "kind", "title", "figure", "table", "design", "servos", "motions", "axes", "requirements", "dt_s"})
    if r.int("schema_version") != 1:
        raise StudyError(path, "schema_version", "unsupported version; this headdesign reads 1")
    if r.str("kind") != "sweep":
        raise StudyError(path, "kind", 'must be "sweep"')
    dfile = r.existing_file("design", "design file")
    design = load_design(dfile)
    servos = read_servo_models(path, r)
    motions = read_motions(path, r)
    raw_axes = doc.get("axes")
    if not isinstance(raw_axes, list) or not raw_axes:
        raise StudyError(path, "axes", "give at least one [[axes]] table: path and values, or start, stop, num")
    _check_grid_memory(path, design, raw_axes)
    axes = []
    for i, a in enumerate(raw_axes):
        pre = f"axes[{i}]"
        if not isinstance(a, dict):
            raise StudyError(path, pre, "must be a table")
        ar = Reader(path, a, pre + ".", StudyError)
        ar.allow({"path", "values", "start", "stop", "num"})
        p = ar.str("path")
        try:
            design.get(p)
        except DesignError:
            raise StudyError(path, f"{pre}.path", f"{p!r} is not a numeric field of the design") from None
        within = design_field_range(p)  # the field's own range in the design file (SI)
        if "values" in a:
            if any(k in a for k in ("start", "stop", "num")):
                raise StudyError(path, pre, "give values, or start, stop and num, not both")
            vals = np.array(ar.vector("values", None, within=within), dtype=float)
        else:
            lo, hi, n = ar.float("start", within=within), ar.float("stop", within=within), ar.int("num")
            if n < 1:
                raise StudyError(path, f"{pre}.num", f"the range is empty: num = {n}")
            vals = np.linspace(lo, hi, n) if n > 1 else np.array([lo])
        if not vals.size:
            raise StudyError(path, f"{pre}.values", "the range is empty")
        axes.append(classify_axis(design, p, vals))
    if len({a.path for a in axes}) != len(axes):
        raise StudyError(path, "axes", "an axis path is given twice")
    # Each servo choice drives every joint: its requirements are checked as that assignment.
    choices = {f"with {s}": {j: s for j in design.roles} for s in servos}
    reqs = read_requirements(path, r.table("requirements"), choices, servos, sweep=True)
    dt = r.float("dt_s", 1e-3, within=SAMPLE_STEP_S)
    if dt <= 0:
        raise StudyError(path, "dt_s", f"must be > 0, got {dt}")
    table = r.str("table", default=f"{path.stem}.parquet")
    if Path(table).suffix not in FORMATS:
        raise StudyError(path, "table", f"{table!r}: the table is Parquet (.parquet) or CSV (.csv)")
    return SweepStudy(path, r.str("title", default=path.stem), dfile, servos, motions, tuple(axes), reqs,
                      r.str("figure", default=f"{path.stem}.png"), table, dt, tuple(design.roles))


BYTES_PER_GRID_VALUE = 8
"""A grid coordinate: one float. The run holds the inertial grid (M points x its axes) and the
kinematic points in this process and in each worker; everything else is a task's or a block's
(:data:`TASK_BYTES`), whatever the grid's size."""

TASK_BYTES = 256 * 2**20
"""Memory of a sweep beyond its grid, whatever the grid's size: the variants' models and
evaluators, the tasks in flight and their rows waiting for the table (the window of
:func:`headdesign.parallel.stream_chunks`: a few chunks of :data:`headdesign.checks.sweep.TASK_POINTS`
points x servo choices, ~200 B a row), the figure. ``benchmarks/memory.py`` measures 164 MiB for
341 points and 225 MiB for 124,031 (above what starting the command takes, in-process)."""


def grid_memory_bytes(counts: list[tuple[int, bool]], workers: int) -> float:
    """Memory the grid needs: ``counts`` are (values, inertial?) per axis."""
    inertial = [n for n, i in counts if i]
    kinematic = [n for n, i in counts if not i]
    M, K = math.prod(inertial), math.prod(kinematic)
    held = (M * len(inertial) + K * len(kinematic)) * BYTES_PER_GRID_VALUE
    return sum(n for n, _ in counts) * 3 * BYTES_PER_GRID_VALUE + held * (2 + workers) + TASK_BYTES  # an axis: linspace, its read-only copy


def _check_grid_memory(path, design, raw_axes) -> None:
    """Refuse a grid whose memory estimate exceeds what the machine has, before its axes are built."""
    from ..parallel import default_workers

    counts = []
    for a in raw_axes:
        if isinstance(a, dict):
            n = a.get("num", len(a["values"]) if isinstance(a.get("values"), list) else 1)
            if isinstance(n, int) and not isinstance(n, bool) and n > 0:
                try:
                    inertial = isinstance(a.get("path"), str) and classify_axis(design, a["path"], ()).inertial
                except AttributeError:  # not a field of the design: refused with its reason when the axes are read
                    inertial = False
                counts.append((n, inertial))
    points = math.prod(n for n, _ in counts)
    check_memory(grid_memory_bytes(counts, default_workers()), path, "axes", f"a grid of {points:,} points")


def check_table_fits(study: "SweepStudy", out, fmt: str) -> None:
    """Refuse, before any work, a sweep whose table would not fit where it goes: the disk of
    ``out`` (a path), or memory (``out`` None: the table is kept as bytes). The estimate is
    uncompressed (:func:`headdesign.checks.sweep_table.bytes_per_row`), so it errs on the side of room."""
    import shutil

    rows = study.n_points * max(1, len(study.servos))
    per_row = bytes_per_row(tuple(a.path for a in study.axes), study.joints, fmt)
    need = rows * per_row
    what = f"its table of {rows:,} rows needs about {_size(need)} (estimate, {per_row} B a row uncompressed)"
    if out is None:
        check_memory(need, study.path, "axes", what + " in memory")
        return
    folder = Path(out).resolve().parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    free = shutil.disk_usage(folder).free
    if need > free:
        raise StudyError(study.path, "axes", f"{what} on disk, more than the {_size(free)} free at {folder}; reduce the grid "
                                             f"or write elsewhere")


def _size(n: float) -> str:
    for unit, k in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= k:
            return f"{n / k:.3g} {unit}"
    return f"{n:.0f} B"


def classify_axis(design, p: str, values) -> Axis:
    """An inertial axis (the mass or a CoM coordinate of a uniform-solid component; of a URDF
    design, a link's), or a kinematic one (any other field: a URDF design's joint origins)."""
    parts = p.split(".")
    if isinstance(design, UrdfDesign):  # a link's mass or CoM is inertial; a joint origin moves a joint
        if len(parts) == 3 and parts[0] == "links":
            if parts[2] == "mass_kg":
                return Axis(p, values, parts[1])
            if parts[2].startswith("com_m[") and parts[2].endswith("]"):
                return Axis(p, values, parts[1], int(parts[2][6:-1]))
        return Axis(p, values)
    if len(parts) == 3 and parts[0] == "catalogue":
        comp = getattr(design.catalogue, parts[1])
        if comp.density_kg_m3 is not None:
            if parts[2] == "mass_kg":
                return Axis(p, values, parts[1])
            if parts[2].startswith("com_m[") and parts[2].endswith("]"):
                return Axis(p, values, parts[1], int(parts[2][6:-1]))
    return Axis(p, values)
