"""Design-envelope checks (``kind = "envelope"``): every design against named requirements,
over a motion set and over Monte Carlo manufacturing tolerances.

An envelope file names servo models (``[servos]``), designs with the servo of each joint and
optionally the PID study whose gains they run (``[designs.NAME]``), a motion set
(``[motions.NAME]``, any study profile: the Fig. 12 run, saccades), the tolerances
(``[tolerances]``) and the requirements (``[requirements.NAME]``, NAME from
:data:`REQUIREMENTS`). ``extends = "other.toml"`` takes every table the file does not give
from another envelope file.

Each requirement is ``value <= limit``. Its value is evaluated at the nominal design and at
every Monte Carlo sample (seeded, uniform within each tolerance); the requirement passes when
the worst case does. Tolerances vary each placed part independently: its mass (the shape
kept), its centre of mass within it, and its placement within its link. Joint placements stay
nominal within a variant (moving a joint is a different kinematic structure: see the sweep).

Units: limits carry their unit in the key (``max_W`` or ``max_mW``, ``max_s`` or ``max_ms``
...); everything is SI inside.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ._toml import Reader, read_toml
from .errors import StudyError

from .design import JOINTS


@dataclass(frozen=True)
class Kind:
    """A requirement kind.

    Attributes:
        per_joint: Evaluated for each servo (``name[joint]``) or once per design.
        metric: The metric key (``.joint`` appended when per joint).
        rating: The servo rating the limit is a fraction (``margin``) of, if any.
        limit_units: ``{key: scale to SI}`` of an absolute limit (``max_W`` ...), if any.
        unit, scale: Display unit and SI -> display factor.
        needs_tuning: Evaluated from the step responses of the tuned gains.
    """

    per_joint: bool
    metric: str
    description: str
    rating: str | None = None
    limit_units: dict = field(default_factory=dict)
    unit: str = ""
    scale: float = 1.0
    needs_tuning: bool = False


REQUIREMENTS = {
    "peak_torque": Kind(True, "peak_torque_Nm", "peak servo torque <= margin x rated torque", rating="rated_torque_Nm", unit="N·m"),
    "rms_torque": Kind(True, "rms_torque_Nm", "RMS servo torque over the duty cycle <= margin x continuous torque",
                       rating="continuous_torque_Nm", unit="N·m"),
    "torque_speed": Kind(True, "torque_speed_use", "every point under the torque-speed line: torque / available torque <= 1 - margin",
                         unit="%", scale=100.0),
    "peak_speed": Kind(True, "peak_speed_rad_s", "peak joint speed <= margin x rated speed", rating="rated_speed_rad_s",
                       unit="deg/s", scale=180 / math.pi),
    "holding_power": Kind(False, "holding_power_W", "I^2 R of all servos at the worst posture <= budget",
                          limit_units={"max_W": 1.0, "max_mW": 1e-3}, unit="W"),
    "gaze_shift_energy": Kind(False, "gaze_shift_energy_J", "electrical energy of the costliest gaze shift <= budget",
                              limit_units={"max_J": 1.0, "max_mJ": 1e-3}, unit="J"),
    "total_mass": Kind(False, "total_mass_kg", "mass of the whole head <= budget", limit_units={"max_kg": 1.0, "max_g": 1e-3}, unit="kg"),
    "settling_time": Kind(True, "settling_time_s", "settling time of the tuning spec's step <= limit",
                          limit_units={"max_s": 1.0, "max_ms": 1e-3}, unit="s", needs_tuning=True),
    "steady_state_error": Kind(True, "steady_state_error_rad", "steady-state error of the tuning spec's step <= limit",
                               limit_units={"max_deg": math.pi / 180, "max_rad": 1.0}, unit="deg", scale=180 / math.pi,
                               needs_tuning=True),
    "gaze_error": Kind(False, "gaze_error_rad", "gaze error budget (needs the gaze simulation)",
                       limit_units={"max_deg": math.pi / 180, "max_rad": 1.0}, unit="deg", scale=180 / math.pi),
}
"""Every requirement name an envelope file may use."""

NOT_EVALUATED = {"gaze_error": "not evaluated: the gaze simulation (calibration and gaze control, Sec. 4-5) does not exist yet"}


@dataclass(frozen=True)
class Requirement:
    name: str
    kind: Kind
    designs: tuple[str, ...] | None
    joints: tuple[str, ...] | None
    servo: str | None
    margin: float
    limit_si: float | None
    dwell_s: float = 0.0


@dataclass(frozen=True)
class DesignEntry:
    name: str
    file: Path
    servos: dict
    tuning: Path | None


@dataclass(frozen=True)
class Tolerances:
    samples: int
    seed: int
    step_samples: int
    mass_rel: dict
    com_offset_m: dict
    assembly_offset_m: dict

    def of(self, table: dict, component: str) -> float:
        return table.get(component, table.get("default", 0.0))


@dataclass(frozen=True)
class EnvelopeStudy:
    path: Path
    title: str
    servos: dict
    designs: dict
    motions: dict
    tolerances: Tolerances
    requirements: tuple[Requirement, ...]
    dt_s: float = 1e-3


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
    servos, motions = load_envelope_tables(path, r)
    designs = {}
    dt = r.table("designs")
    if not dt:
        raise StudyError(path, "designs", "name at least one design")
    for name, entry in dt.items():
        er = Reader(path, entry if isinstance(entry, dict) else {}, f"designs.{name}.", StudyError)
        if not isinstance(entry, dict):
            raise StudyError(path, f"designs.{name}", "must be a table with file and servos")
        er.allow({"file", "servos", "tuning"})
        f = path.parent / er.str("file")
        if not f.is_file():
            raise StudyError(path, f"designs.{name}.file", f"design file {f} not found")
        st = er.table("servos")
        Reader(path, st, f"designs.{name}.servos.", StudyError).allow(set(JOINTS))
        ds = {}
        for j, sname in st.items():
            if sname not in servos:
                raise StudyError(path, f"designs.{name}.servos.{j}", f"unknown servo {sname!r}; [servos] names {', '.join(servos)}")
            ds[j] = sname
        tuning = er.str("tuning", default=None)
        tp = path.parent / tuning if tuning else None
        if tp is not None and not tp.is_file():
            raise StudyError(path, f"designs.{name}.tuning", f"PID study {tp} not found")
        designs[name] = DesignEntry(name, f, ds, tp)
    tol = _read_tolerances(path, r.table("tolerances", default={}))
    reqs = _read_requirements(path, r.table("requirements"), designs, servos)
    step_dt = r.float("dt_s", 1e-3)
    if step_dt <= 0:
        raise StudyError(path, "dt_s", f"must be > 0, got {step_dt}")
    return EnvelopeStudy(path, r.str("title", default=path.stem), servos, designs, motions, tol, reqs, step_dt)


def load_envelope_tables(path: Path, r: Reader):
    """The ``[servos]`` (name -> ServoModel) and ``[motions]`` (name -> (ProfileSpec, gaze
    shift)) tables an envelope or sweep file shares."""
    from .servo.model import load_servo_model
    from .study import read_profile

    sv = r.table("servos")
    if not sv:
        raise StudyError(path, "servos", "name at least one servo model file")
    servos = {}
    for name in sv:
        f = path.parent / Reader(path, sv, "servos.", StudyError).str(name)
        if not f.is_file():
            raise StudyError(path, f"servos.{name}", f"servo model file {f} not found")
        servos[name] = load_servo_model(f)
    mt = r.table("motions")
    if not mt:
        raise StudyError(path, "motions", "give at least one motion")
    motions = {}
    for name, tbl in mt.items():
        if not isinstance(tbl, dict):
            raise StudyError(path, f"motions.{name}", "must be a profile table")
        tbl = dict(tbl)
        shift = tbl.pop("gaze_shift", None)
        if shift is not None and not isinstance(shift, bool):
            raise StudyError(path, f"motions.{name}.gaze_shift", f"must be true or false, got {shift!r}")
        prof = read_profile(path, tbl, f"motions.{name}.")
        motions[name] = (prof, prof.kind == "saccade" if shift is None else shift)
    return servos, motions


def _read_tolerances(path, t) -> Tolerances:
    from .design import COMPONENTS

    r = Reader(path, t, "tolerances.", StudyError)
    r.allow({"samples", "seed", "step_samples", "mass_rel", "com_offset_m", "assembly_offset_m"})
    samples, seed, steps = r.int("samples", 1000), r.int("seed", 0), r.int("step_samples", 100)
    for k, v in (("samples", samples), ("seed", seed), ("step_samples", steps)):
        if v < 0:
            raise StudyError(path, f"tolerances.{k}", f"must be >= 0, got {v}")
    tables = {}
    for key in ("mass_rel", "com_offset_m", "assembly_offset_m"):
        tt = r.table(key, default={})
        rr = Reader(path, tt, f"tolerances.{key}.", StudyError)
        rr.allow(set(COMPONENTS) | {"default"})
        vals = {}
        for c in tt:
            v = rr.float(c)
            if v < 0:
                raise StudyError(path, f"tolerances.{key}.{c}", f"a tolerance is a +- bound, >= 0; got {v}")
            if key == "mass_rel" and v >= 1:
                raise StudyError(path, f"tolerances.{key}.{c}", f"a mass tolerance of +-{v:.0%} allows zero or negative masses")
            vals[c] = v
        tables[key] = vals
    return Tolerances(samples, seed, steps, tables["mass_rel"], tables["com_offset_m"], tables["assembly_offset_m"])


def _read_requirements(path, t, designs, servos, sweep: bool = False) -> tuple[Requirement, ...]:
    if not t:
        raise StudyError(path, "requirements", "give at least one requirement")
    out = []
    for name, tbl in t.items():
        prefix = f"requirements.{name}"
        if name not in REQUIREMENTS:
            raise StudyError(path, prefix, f"unknown requirement {name!r}; expected one of {', '.join(REQUIREMENTS)}")
        if not isinstance(tbl, dict):
            raise StudyError(path, prefix, "must be a table")
        kind = REQUIREMENTS[name]
        if sweep and (kind.needs_tuning or name in NOT_EVALUATED):
            raise StudyError(path, prefix, f"{name} is checked by the envelope (it needs {'tuned gains' if kind.needs_tuning else 'the gaze simulation'}), not in a sweep")
        r = Reader(path, tbl, prefix + ".", StudyError)
        allowed = {"joints", "servo"} if kind.per_joint else set()
        if not sweep:
            allowed |= {"designs"}
        allowed |= {"margin"} if kind.rating or name == "torque_speed" else set(kind.limit_units)
        if name == "rms_torque":
            allowed |= {"dwell_s"}
        for k in tbl:
            if k not in allowed and k.startswith("max_") and kind.limit_units:
                raise StudyError(path, f"{prefix}.{k}", f"inconsistent unit: {name} is in {kind.unit}; give one of {', '.join(kind.limit_units)}")
        r.allow(allowed)
        ds = _names(path, f"{prefix}.designs", tbl.get("designs"), designs, "design")
        js = _names(path, f"{prefix}.joints", tbl.get("joints"), JOINTS, "joint")
        servo = r.str("servo", default=None)
        if servo is not None and servo not in servos:
            raise StudyError(path, f"{prefix}.servo", f"unknown servo {servo!r}; [servos] names {', '.join(servos)}")
        for dname in ds or tuple(designs):
            d = designs[dname]
            for j in js or ():
                if j not in d.servos:
                    raise StudyError(path, f"{prefix}.joints", f"design {dname!r} has no servo on {j!r} (it drives {', '.join(d.servos) or 'none'})")
            if servo is not None and servo not in d.servos.values():
                raise StudyError(path, f"{prefix}.servo", f"servo {servo!r} is not in design {dname!r} (it uses {', '.join(sorted(set(d.servos.values())))})")
            if kind.needs_tuning and d.tuning is None:
                raise StudyError(path, f"designs.{dname}.tuning", f"missing: requirement {name} needs the PID study whose gains the servos run")
        margin, limit = 1.0 if kind.rating else 0.0, None
        if "margin" in allowed:
            margin = r.float("margin", margin)
            if kind.rating and not 0 < margin <= 1:
                raise StudyError(path, f"{prefix}.margin", f"a fraction of the rating, in (0, 1]; got {margin}")
            if not kind.rating and not 0 <= margin < 1:
                raise StudyError(path, f"{prefix}.margin", f"a fraction of the available torque kept in reserve, in [0, 1); got {margin}")
        if kind.limit_units:
            given = [k for k in kind.limit_units if k in tbl]
            if len(given) != 1:
                raise StudyError(path, prefix, f"give exactly one limit of {', '.join(kind.limit_units)}")
            limit = r.float(given[0]) * kind.limit_units[given[0]]
            if limit <= 0:
                raise StudyError(path, f"{prefix}.{given[0]}", f"must be > 0, got {tbl[given[0]]}")
        dwell = r.float("dwell_s", 0.0) if name == "rms_torque" else 0.0
        if dwell < 0:
            raise StudyError(path, f"{prefix}.dwell_s", f"must be >= 0, got {dwell}")
        if kind.rating:
            for dname in ds or tuple(designs):
                for j, sname in designs[dname].servos.items():
                    if (js is None or j in js) and kind.rating not in servos[sname].ratings:
                        raise StudyError(servos[sname].path, f"ratings.{kind.rating}", f"missing: requirement {name} of {path.name} needs it")
        out.append(Requirement(name, kind, ds, js, servo, margin, limit, dwell))
    return tuple(out)


def _names(path, field_name, value, known, what):
    if value is None:
        return None
    if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
        raise StudyError(path, field_name, f"must be a non-empty list of {what} names")
    for v in value:
        if v not in known:
            raise StudyError(path, field_name, f"unknown {what} {v!r}; expected one of {', '.join(known)}")
    return tuple(value)


# --------------------------------------------------------------------------------------------
# Evaluation
# --------------------------------------------------------------------------------------------
@dataclass
class RequirementResult:
    """One requirement of one design (one servo for per-joint requirements). SI values.

    ``status`` is ``pass``, ``fail`` or ``skipped`` (not evaluated; ``reason`` says why)."""

    design: str
    requirement: str
    joint: str | None
    description: str
    unit: str
    scale: float
    nominal: float
    worst: float
    limit: float
    pass_fraction: float
    samples: int
    worst_sample: int | None
    status: str
    reason: str = ""

    @property
    def id(self) -> str:
        return f"{self.requirement}[{self.joint}]" if self.joint else self.requirement

    @property
    def margin(self) -> float:
        """1 - worst / limit (negative: by how much it fails)."""
        return 1.0 - self.worst / self.limit if self.status != "skipped" and self.limit else math.nan

    def to_dict(self) -> dict:
        return {"id": self.id, "requirement": self.requirement, "joint": self.joint, "description": self.description,
                "status": self.status, "reason": self.reason, "nominal": self.nominal, "worst": self.worst, "limit": self.limit,
                "margin": self.margin, "pass_fraction": self.pass_fraction, "samples": self.samples,
                "worst_sample": self.worst_sample, "display_unit": self.unit, "display_scale": self.scale}


@dataclass
class EnvelopeResult:
    title: str
    path: str
    samples: int
    seed: int
    motions: dict
    results: list = field(default_factory=list)
    worst_postures: dict = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        return all(r.status != "fail" for r in self.results)

    def design_names(self) -> list[str]:
        return list(dict.fromkeys(r.design for r in self.results))

    def failures(self) -> list[RequirementResult]:
        return [r for r in self.results if r.status == "fail"]

    def to_dict(self) -> dict:
        return {
            "schema_version": 1,
            "units": "SI (N·m, rad, rad/s, W, J, kg, s); display_scale converts to display_unit",
            "title": self.title, "file": self.path, "monte_carlo": {"samples": self.samples, "seed": self.seed},
            "motions": self.motions, "passed": self.passed,
            "designs": {d: {"passed": all(r.status != "fail" for r in self.results if r.design == d),
                            "worst_holding_posture_deg": self.worst_postures.get(d),
                            "requirements": [r.to_dict() for r in self.results if r.design == d]} for d in self.design_names()},
        }

    def table(self) -> str:
        lines = [f"{self.title}: {self.samples} Monte Carlo samples (seed {self.seed}) and the nominal design"]
        for d in self.design_names():
            rows = [r for r in self.results if r.design == d]
            ok = all(r.status != "fail" for r in rows)
            lines.append(f"design {d}: {'PASS' if ok else 'FAIL'}")
            lines.append(f"  {'requirement':<28} {'worst':>13} {'limit':>13} {'margin':>8} {'pass':>7}  result")
            for r in rows:
                if r.status == "skipped":
                    lines.append(f"  {r.id:<28} {'—':>13} {_fmt(r.limit * r.scale, r.unit):>13} {'':>8} {'':>7}  skipped ({r.reason})")
                    continue
                lines.append(f"  {r.id:<28} {_fmt(r.worst * r.scale, r.unit):>13} {_fmt(r.limit * r.scale, r.unit):>13} "
                             f"{r.margin:>7.1%} {r.pass_fraction:>7.1%}  {r.status}")
        return "\n".join(lines)

    def junit(self) -> str:
        """JUnit XML: a test suite per design, a test case per requirement."""
        import xml.etree.ElementTree as ET

        root = ET.Element("testsuites", name=f"headdesign envelope {self.path}", tests=str(len(self.results)),
                          failures=str(len(self.failures())), skipped=str(sum(r.status == "skipped" for r in self.results)))
        for d in self.design_names():
            rows = [r for r in self.results if r.design == d]
            suite = ET.SubElement(root, "testsuite", name=f"envelope.{d}", tests=str(len(rows)),
                                  failures=str(sum(r.status == "fail" for r in rows)), skipped=str(sum(r.status == "skipped" for r in rows)))
            for r in rows:
                case = ET.SubElement(suite, "testcase", classname=f"envelope.{d}", name=r.id, time="0")
                text = (f"{r.description}: worst {_fmt(r.worst * r.scale, r.unit)} (nominal {_fmt(r.nominal * r.scale, r.unit)}) "
                        f"against limit {_fmt(r.limit * r.scale, r.unit)}; {r.pass_fraction:.1%} of {r.samples} samples pass")
                if r.status == "fail":
                    ET.SubElement(case, "failure", message=text, type="RequirementNotMet").text = text
                elif r.status == "skipped":
                    ET.SubElement(case, "skipped", message=r.reason)
                else:
                    ET.SubElement(case, "system-out").text = text
        ET.indent(root)
        return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def _fmt(x: float, unit: str) -> str:
    if x is None or not math.isfinite(x):
        return f"{x} {unit}".strip()
    return f"{x:.4g} {unit}".strip()


@dataclass(frozen=True)
class McChunk:
    mass_scale: np.ndarray
    com_offset_m: np.ndarray
    assembly_offset_m: np.ndarray


def _evaluate_chunk(evaluator, chunk: McChunk) -> dict:
    return evaluator(chunk.mass_scale, chunk.com_offset_m, chunk.assembly_offset_m)


def sample_tolerances(basis, tol: Tolerances, n: int, rng) -> McChunk:
    """Draw ``n`` designs (uniform within each +- tolerance, each part independently); row 0
    of the result is the nominal design, then the samples."""
    P = len(basis.names)
    mr = np.array([tol.of(tol.mass_rel, c) for c in basis.components])
    cr = np.array([tol.of(tol.com_offset_m, c) for c in basis.components])
    ar = np.array([tol.of(tol.assembly_offset_m, c) for c in basis.components])
    s = 1.0 + rng.uniform(-1.0, 1.0, (n, P)) * mr
    co = rng.uniform(-1.0, 1.0, (n, P, 3)) * cr[None, :, None]
    ao = rng.uniform(-1.0, 1.0, (n, P, 3)) * ar[None, :, None]
    return McChunk(np.vstack([np.ones((1, P)), s]), np.vstack([np.zeros((1, P, 3)), co]), np.vstack([np.zeros((1, P, 3)), ao]))


def _chunks(mc: McChunk, size: int) -> list[McChunk]:
    n = mc.mass_scale.shape[0]
    return [McChunk(mc.mass_scale[i:i + size], mc.com_offset_m[i:i + size], mc.assembly_offset_m[i:i + size]) for i in range(0, n, size)]


def chunk_size(evaluator, target_elements: float = 4e6) -> int:
    """Designs per task so that one task's torque array stays near ``target_elements``."""
    return int(max(16, target_elements // max(1, evaluator.regressor.Y.shape[0])))


def build_motions_for(study, head):
    """The motion set of an envelope or sweep study, built on ``head``'s joints and checked
    against their ranges."""
    from .requirements import Motion
    from .torque import check_within_limits

    out = []
    for name, (prof, shift) in study.motions.items():
        traj = prof.build(head.joint_names)
        try:
            check_within_limits(head, traj, study.path)
        except StudyError as e:
            raise StudyError(study.path, f"motions.{name}", e.reason) from None
        out.append(Motion(name, traj, shift))
    return out


def run_envelope(study: EnvelopeStudy, workers: int | None = None, scheduler: str | None = None, progress: bool = True,
                 samples: int | None = None) -> EnvelopeResult:
    """Evaluate every design of ``study``; ``samples`` overrides the file's Monte Carlo count."""
    from .batch import build_inertial_basis
    from .design import load_design
    from .parallel import map_chunks
    from .requirements import ServoTerms, build_evaluator, concat_metrics

    tol = study.tolerances
    n = tol.samples if samples is None else samples
    res = EnvelopeResult(study.title, str(study.path), n, tol.seed, {})
    for dname, entry in study.designs.items():
        design = load_design(entry.file)
        basis = build_inertial_basis(design)
        motions = build_motions_for(study, basis.head)
        if not res.motions:
            res.motions = {m.name: {"duration_s": m.trajectory.duration_s, "gaze_shift": m.gaze_shift, "kind": study.motions[m.name][0].kind}
                           for m in motions}
        terms = {j: ServoTerms.from_model(s, study.servos[s]) for j, s in entry.servos.items()}
        ev = build_evaluator(basis, motions, {"servos": terms}, study.dt_s)
        rng = np.random.default_rng(tol.seed)
        mc = sample_tolerances(basis, tol, n, rng)
        parts = map_chunks(_evaluate_chunk, ev, _chunks(mc, chunk_size(ev)), scheduler, workers, label=f"envelope {dname}", progress=progress)
        raw = concat_metrics(parts)
        steps = _step_metrics(study, entry, raw, design) if any(
            r.kind.needs_tuning and (r.designs is None or dname in r.designs) for r in study.requirements) else {}
        post = ev.samples.posture_q[int(raw["servos"]["holding_posture"][0])] if entry.servos else None
        if post is not None:
            res.worst_postures[dname] = {j: math.degrees(float(post[i])) for i, j in enumerate(ev.joints)}
        for req in study.requirements:
            if req.designs is not None and dname not in req.designs:
                continue
            res.results.extend(_evaluate_requirement(req, dname, entry, study, raw, motions, steps))
    return res


def requirement_values(req: Requirement, metrics: dict, servo_of: dict, servos: dict, steps: dict | None = None) -> list:
    """``[(joint or None, values (N,), limit)]`` of one requirement over N designs.

    Args:
        metrics: Finished metrics (:func:`headdesign.requirements.finish_metrics`) with the
            requirement's dwell.
        servo_of: ``{joint: servo name}`` of the design.
        servos: ``{servo name: ServoModel}`` (for the ratings).
        steps: ``{joint: {metric: (N,)}}`` for the tuning requirements.
    """
    kind = req.kind
    per = {k: v for d in metrics.values() for k, v in d.items()}
    if kind.per_joint:
        joints = [j for j in JOINTS if j in servo_of and (req.joints is None or j in req.joints)
                  and (req.servo is None or servo_of[j] == req.servo)]
    else:
        joints = [None]
    out = []
    for j in joints:
        values = steps[j][kind.metric] if kind.needs_tuning else per[f"{kind.metric}.{j}" if j else kind.metric]
        if kind.rating:
            limit = req.margin * servos[servo_of[j]].ratings[kind.rating][0]
        elif req.name == "torque_speed":
            limit = 1.0 - req.margin
        else:
            limit = req.limit_si
        out.append((j, np.asarray(values, float), float(limit)))
    return out


def passes(values: np.ndarray, limit: float) -> np.ndarray:
    return np.asarray(values) <= limit * (1 + 1e-12)


def _evaluate_requirement(req: Requirement, dname, entry, study, raw, motions, steps) -> list[RequirementResult]:
    from .requirements import finish_metrics

    kind = req.kind
    if req.name in NOT_EVALUATED:
        return [RequirementResult(dname, req.name, None, kind.description, kind.unit, kind.scale, math.nan, math.nan,
                                  req.limit_si, math.nan, 0, None, "skipped", NOT_EVALUATED[req.name])]
    out = []
    for j, values, limit in requirement_values(req, finish_metrics(raw, motions, req.dwell_s), entry.servos, study.servos, steps):
        ok = passes(values, limit)
        worst_i = int(np.argmax(np.where(np.isnan(values), np.inf, values)))
        out.append(RequirementResult(dname, req.name, j, kind.description, kind.unit, kind.scale, float(values[0]), float(values[worst_i]),
                                     limit, float(np.mean(ok)), int(values.size), worst_i, "pass" if bool(np.all(ok)) else "fail"))
    return out


def _step_metrics(study: EnvelopeStudy, entry: DesignEntry, raw: dict, design) -> dict:
    """Settling time and steady-state error of the tuned gains, at the nominal design and the
    first ``step_samples`` Monte Carlo samples (their loads: J, gravity), worst over the
    tuning spec's postures. ``{joint: {metric: (S,)}}``."""
    from .servo.model import simulate, step_command
    from .servo.pid_study import load_pid, tuned_gains
    from .servo.tune import compute_step_metrics

    pid = load_pid(entry.tuning)
    if pid.design.resolve() != entry.file.resolve():
        raise StudyError(study.path, f"designs.{entry.name}.tuning", f"{entry.tuning.name} tunes {pid.design}, not this design's {entry.file}")
    gains = tuned_gains(pid)
    common = raw["design"]
    S = min(1 + study.tolerances.step_samples, common["total_mass_kg"].size)
    out = {}
    for j, sname in entry.servos.items():
        g, spec, servo_path = gains[j]
        model = study.servos[sname]
        if Path(model.path).resolve() != servo_path:
            raise StudyError(study.path, f"designs.{entry.name}.servos.{j}", f"{sname} is {model.path}, but {entry.tuning.name} tuned {servo_path}")
        p = model.parameters
        load = {"inertia_kgm2": common[f"load_inertia_kgm2.{j}"][:S], "gravity_amplitude_Nm": common[f"gravity_amplitude_Nm.{j}"][:S],
                "gravity_phase_rad": common[f"gravity_phase_rad.{j}"][:S]}
        ts = np.zeros(S)
        sse = np.zeros(S)
        for posture in spec.postures_rad:
            cmd = step_command(spec.amplitude_rad, spec.duration_s, p.sample_period_s, posture, spec.t_step_s)
            r = simulate(p, load, (g.kp, g.ki, g.kd), np.repeat(cmd[:, None], S, axis=1))
            for b in range(S):
                sm = compute_step_metrics(r.t_s, r.position_rad[:, b], posture, spec)
                ts[b] = max(ts[b], sm.settling_time_s if sm.settled else math.inf)
                sse[b] = max(sse[b], sm.steady_state_error_rad)
        out[j] = {"settling_time_s": ts, "steady_state_error_rad": sse}
    return out
