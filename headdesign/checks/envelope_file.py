"""Envelope files (``kind = "envelope"``): servo models, designs, a motion set, tolerances and
requirements, read and checked before anything runs.

``[servos]`` names servo model files; ``[designs.NAME]`` a design file, the servo of each joint
(a URDF design's entry may leave them out: its design file's servos, added to ``[servos]`` under
their file names) and optionally the PID study whose gains they run; ``[motions.NAME]`` any study profile;
``[tolerances]`` the Monte Carlo run (:mod:`headdesign.checks.tolerances`); ``[requirements.NAME]``
the requirements (:mod:`headdesign.checks.requirements`). ``extends = "other.toml"`` takes every
table the file does not give from another envelope file in the same folder. Paths are
relative to the file. How a file is evaluated: :mod:`headdesign.checks.envelope`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from .._frozen import freeze_fields
from .._ranges import SAMPLE_STEP_S
from .._toml import Reader, read_toml
from ..design import COMPONENTS, UrdfDesign, load_design
from ..errors import StudyError
from ..gaze.study import check_gaze_design
from ..servo import load_servo_model, shipped_gains
from ._servo_table import read_servo_models
from .motions import read_motions
from .requirements import NEEDS_GAZE, Requirement, read_requirements
from .tolerances import Tolerances, read_tolerances


@dataclass(frozen=True)
class DesignEntry:
    """One ``[designs.NAME]`` table: the design file, the servo of each joint (by name in
    ``[servos]``) and the PID study whose gains the servos run, if any."""

    name: str
    file: Path
    servos: dict
    tuning: Path | None

    def __post_init__(self):
        freeze_fields(self)


@dataclass(frozen=True)
class EnvelopeStudy:
    """A loaded envelope file. ``servos``: ``{name: ServoModel}``; ``motions``: ``{name:
    (ProfileSpec, gaze shift)}``; ``dt_s``: the sampling step of the motions, s."""

    path: Path
    title: str
    servos: dict
    designs: dict
    motions: dict
    tolerances: Tolerances
    requirements: tuple[Requirement, ...]
    dt_s: float = 1e-3

    def __post_init__(self):
        freeze_fields(self)


def _merged_doc(path: Path, seen=()) -> dict:
    doc = read_toml(path, StudyError)
    parent = doc.get("extends")
    if parent is None:
        return doc
    if not isinstance(parent, str):
        raise StudyError(path, "extends", "must be the path of another envelope file")
    pp = (path.parent / parent).resolve()
    if pp in seen or pp == path.resolve():
        raise StudyError(path, "extends", f"{parent!r} extends itself")
    if not pp.is_file():
        raise StudyError(path, "extends", f"file {parent!r} not found (looked for {pp})")
    base = _merged_doc(pp, seen + (path.resolve(),))
    # Paths inside the parent are relative to it: both files sit side by side in studies/.
    if pp.parent != path.resolve().parent:
        raise StudyError(path, "extends", "the extended file must be in the same folder (its paths are relative to it)")
    out = dict(base)
    out.update({k: v for k, v in doc.items() if k != "extends"})
    return out


def _servo_name(servos: dict, file: Path) -> str:
    """The ``[servos]`` name of a servo model file, added (under its file's stem) when the file
    names none that is that file."""
    for n, m in servos.items():
        if Path(m.path).resolve() == Path(file).resolve():
            return n
    name, k = Path(file).stem, 2
    while name in servos:
        name, k = f"{Path(file).stem}_{k}", k + 1
    servos[name] = load_servo_model(file)
    return name


def load_envelope(path: str | Path) -> EnvelopeStudy:
    """Load and check an envelope file (see the module docstring). Raises :class:`StudyError`."""
    path = Path(path)
    doc = _merged_doc(path)
    r = Reader(path, doc, "", StudyError)
    r.allow({"schema_version", "kind", "title", "servos", "designs", "motions", "tolerances", "requirements", "dt_s"})
    if r.int("schema_version") != 1:
        raise StudyError(path, "schema_version", "unsupported version; this headdesign reads 1")
    if r.str("kind") != "envelope":
        raise StudyError(path, "kind", 'must be "envelope"')
    dt = r.table("designs")
    if not dt:
        raise StudyError(path, "designs", "name at least one design")
    loaded = {}
    for name, entry in dt.items():
        if not isinstance(entry, dict):
            raise StudyError(path, f"designs.{name}", "must be a table with file and servos")
        loaded[name] = load_design(Reader(path, entry, f"designs.{name}.", StudyError).existing_file("file", "design file"))
    # A URDF design's file may name its servos: a design entry without servos takes those, and
    # then the file needs no [servos] of its own.
    own = {name: dict(getattr(d, "servos", {})) for name, d in loaded.items()}
    servos = read_servo_models(path, r) if "servos" in doc or not any(own.values()) else {}
    motions = read_motions(path, r)
    designs = {}
    for name, entry in dt.items():
        er = Reader(path, entry, f"designs.{name}.", StudyError)
        er.allow({"file", "servos", "tuning"})
        f = er.existing_file("file", "design file")
        roles = loaded[name].roles
        ds = {}
        if "servos" not in entry and own[name]:
            ds = {j: _servo_name(servos, own[name][j]) for j in roles if j in own[name]}
        st = er.table("servos") if not ds else {}
        Reader(path, st, f"designs.{name}.servos.", StudyError).allow(set(roles))
        for j, sname in st.items():
            if sname not in servos:
                raise StudyError(path, f"designs.{name}.servos.{j}", f"unknown servo {sname!r}; [servos] names {', '.join(servos)}")
            ds[j] = sname
        tuning = er.str("tuning", default=None)
        tp = path.parent / tuning if tuning else None
        if tp is not None and not tp.is_file():
            raise StudyError(path, f"designs.{name}.tuning", f"{tp}: not found (a PID study, or the tuning or firmware JSON the team ships)")
        if tp is not None and tp.suffix == ".json":
            shipped_gains(tp)  # the whole document validated now, not after the Monte Carlo run
        elif tp is not None and tp.suffix != ".toml":
            raise StudyError(path, f"designs.{name}.tuning", f"{tp.name}: give a PID study (.toml) or a tuning or firmware JSON (.json)")
        designs[name] = DesignEntry(name, f, ds, tp)
    # tolerances by catalogue component, or by link of a URDF design (its parts are its links)
    links = {link for d in loaded.values() if isinstance(d, UrdfDesign) for link in d.links}
    tol = read_tolerances(path, r.table("tolerances", default={}), set(COMPONENTS) | links)
    reqs = read_requirements(path, r.table("requirements"), {n: d.servos for n, d in designs.items()}, servos,
                             tuning={n: d.tuning for n, d in designs.items()})
    for req in reqs:
        if req.name in NEEDS_GAZE:
            for dname in req.designs or designs:
                check_gaze_design(path, f"requirements.{req.name}", designs[dname].file)
    step_dt = r.float("dt_s", 1e-3, within=SAMPLE_STEP_S)
    if step_dt <= 0:
        raise StudyError(path, "dt_s", f"must be > 0, got {step_dt}")
    return EnvelopeStudy(path, r.str("title", default=path.stem), servos, designs, motions, tol, reqs, step_dt)
