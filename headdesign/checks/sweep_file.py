"""Sweep files (``kind = "sweep"``): the design, servo choices, motions, requirements and the
grid's axes.

Axes are dotted design paths (SI, as :meth:`headdesign.design.Design.get` reads them) with
``values`` or ``start, stop, num``. :func:`classify_axis` tells the two sorts apart: an
*inertial* axis (the mass or a CoM coordinate of a uniform-solid component) varies the bodies'
inertial parameters only; any other is *kinematic* (it rebuilds the design). How each is
evaluated: :mod:`headdesign.checks.sweep`.
"""

from __future__ import annotations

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


@dataclass(frozen=True)
class Axis:
    """One ``[[axes]]`` table: a dotted design field and its values (SI, the field's unit)."""

    path: str
    values: tuple[float, ...]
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

    def __post_init__(self):
        freeze_fields(self)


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
    _check_grid_memory(path, raw_axes, max(1, len(servos)))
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
            vals = ar.vector("values", None, within=within)
        else:
            lo, hi, n = ar.float("start", within=within), ar.float("stop", within=within), ar.int("num")
            if n < 1:
                raise StudyError(path, f"{pre}.num", f"the range is empty: num = {n}")
            vals = tuple(np.linspace(lo, hi, n)) if n > 1 else (lo,)
        if not vals:
            raise StudyError(path, f"{pre}.values", "the range is empty")
        axes.append(classify_axis(design, p, tuple(float(v) for v in vals)))
    if len({a.path for a in axes}) != len(axes):
        raise StudyError(path, "axes", "an axis path is given twice")
    # Each servo choice drives every joint: its requirements are checked as that assignment.
    choices = {f"with {s}": {j: s for j in design.roles} for s in servos}
    reqs = read_requirements(path, r.table("requirements"), choices, servos, sweep=True)
    dt = r.float("dt_s", 1e-3, within=SAMPLE_STEP_S)
    if dt <= 0:
        raise StudyError(path, "dt_s", f"must be > 0, got {dt}")
    return SweepStudy(path, r.str("title", default=path.stem), dfile, servos, motions, tuple(axes), reqs,
                      r.str("figure", default=f"{path.stem}.png"), r.str("table", default=f"{path.stem}.csv"), dt)


BYTES_PER_POINT_PER_SERVO = 3600
"""Memory a sweep holds per grid point and servo choice (the point's part variations, its table
rows, its share of the figure): the slope of the peak resident memory of the shipped sweep over
grid sizes, measured by ``benchmarks/memory.py`` (7.0 kB per point with two servo choices)."""


def _check_grid_memory(path, raw_axes, n_servos: int) -> None:
    """Refuse a grid whose memory estimate exceeds what the machine has, before its axes are built."""
    points = 1
    for a in raw_axes:
        if isinstance(a, dict):
            n = a.get("num", len(a["values"]) if isinstance(a.get("values"), list) else 1)
            if isinstance(n, int) and not isinstance(n, bool) and n > 0:
                points *= n
    check_memory(points * n_servos * BYTES_PER_POINT_PER_SERVO, path, "axes", f"a grid of {points:,} points with {n_servos} servo choice(s)")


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
