"""Reproduce the paper's Fig. 12: tilt torque of the BBCPD against the low-CoG device.

The paper (Sec. 6.1) ran SolidWorks Motion with "the mass of each component" but prints no
masses. This study states the assumed component properties (the catalogue), then fits the
few lumped parameters the paper leaves unknown to its four printed torques by bounded least
squares (``scipy.optimize.least_squares``) on the full Pinocchio model, and checks the paper's
claims against its own numbers and against the physics of its profile.

Units: the paper prints N·m; its numbers can only be N·mm (see
:data:`headdesign.checks.fig12_findings.UNIT_NOTE`). The study
file gives the unit; everything inside is N·m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from .._frozen import freeze_fields
from .. import _ranges as R
from .._toml import Reader
from ..design import Design, UrdfDesign, build_assembly, compose, load_design
from ..dynamics import (
    ProfileSpec,
    TorqueResult,
    build_head_model,
    check_within_limits,
    compute_axis_split,
    compute_readouts,
    compute_torque_study,
    design_load_solids,
    read_profile_study,
)
from ..design.design_file import design_field_range
from ..errors import DesignError, StudyError
from ..servo import compute_servo_load
from .clearance import motion_set_clearance, usable_ranges
from .fig12_findings import compute_findings
from .motions import Motion


def _tolerance(fr) -> float:
    tol = fr.float("tolerance", 0.02, within=R.RELATIVE_TOLERANCE)
    if not 0 < tol < 1:
        raise StudyError(fr.file, "fit.tolerance", f"the largest relative error accepted, between 0 and 1; got {tol:g}")
    return tol


@dataclass(frozen=True)
class Fig12Study:
    """A ``kind = "fig12"`` study: designs, the paper's run and numbers, the fit."""

    path: Path
    title: str
    designs: tuple[Path, ...]
    joint: str
    readout_deg: tuple[float, ...]
    profile: ProfileSpec
    paper_unit_scale: float
    paper_unit: str
    paper: dict[str, dict[str, float]]
    fit_parameters: tuple[dict, ...]
    tolerance: float
    figure: str
    compare: tuple[Path, ...] = ()
    """Designs run beside the fitted ones (not fitted): each takes the fitted values of the design
    of its assembly principle, so their torques differ from it by their parts' shapes alone."""

    def __post_init__(self):
        freeze_fields(self)


def load_fig12_study(path: Path, doc: dict) -> Fig12Study:
    """A ``kind = "fig12"`` study from its parsed file (``schema_version`` and ``kind`` checked)."""
    r = Reader(path, doc, "", StudyError)
    title, figure, profile = read_profile_study(path, r)
    r.allow({"schema_version", "kind", "title", "figure", "profile", "designs", "joint", "readout_deg", "paper", "fit", "compare"})
    designs = doc.get("designs")
    if not isinstance(designs, list) or len(designs) < 2 or not all(isinstance(d, str) for d in designs):
        raise StudyError(path, "designs", "must list at least two design files")
    compare = doc.get("compare", [])
    if not isinstance(compare, list) or not all(isinstance(d, str) for d in compare):
        raise StudyError(path, "compare", "must be a list of design files")
    for i, c in enumerate(compare):
        if not (path.parent / c).is_file():
            raise StudyError(path, f"compare[{i}]", f"design file {c!r} not found (looked for {path.parent / c})")
    readout = tuple(r.vector("readout_deg", None, within=R.JOINT_ANGLE_DEG, max_len=1000))
    pr = Reader(path, r.table("paper"), "paper.", StudyError)
    readout_keys = {f"{a:g}" for a in readout}
    unit = pr.str("unit")
    scales = {"N·m": 1.0, "N*m": 1.0, "N·mm": 1e-3, "N*mm": 1e-3}
    if unit not in scales:
        raise StudyError(path, "paper.unit", f"unknown unit {unit!r}; expected N·m or N·mm")
    paper = {}
    for k, v in pr.t.items():
        if k == "unit":
            continue
        if not isinstance(v, dict):
            raise StudyError(path, f"paper.{k}", "must be a table of angle_deg = torque")
        vr = Reader(path, v, f"paper.{k}.", StudyError)
        paper[k] = {}
        for a in v:
            try:
                key = f"{float(a):g}"
            except ValueError:
                raise StudyError(path, f"paper.{k}.{a}", "keys are angles in degrees, e.g. \"90\"") from None
            if key not in readout_keys:
                raise StudyError(path, f"paper.{k}.{a}", f"angle not in readout_deg {list(readout)}")
            paper[k][key] = vr.float(a, within=R.SIGNED_TORQUE_NM.scaled(1 / scales[unit], unit)) * scales[unit]
    fr = Reader(path, r.table("fit"), "fit.", StudyError)
    fr.allow({"tolerance", "parameters"})
    params = []
    raw = fr.t.get("parameters")
    if not isinstance(raw, list) or not raw:
        raise StudyError(path, "fit.parameters", "must be a non-empty list of {path, start, lower, upper[, design]}")
    for i, p in enumerate(raw):
        if not isinstance(p, dict):
            raise StudyError(path, f"fit.parameters[{i}]", "must be a table")
        pr_ = Reader(path, p, f"fit.parameters[{i}].", StudyError)
        pr_.allow({"path", "start", "lower", "upper", "design", "label"})
        within = design_field_range(pr_.str("path"))  # the field's own range in the design file (SI)
        lo, hi, st = pr_.float("lower", within=within), pr_.float("upper", within=within), pr_.float("start", within=within)
        if not lo < hi:
            raise StudyError(path, f"fit.parameters[{i}].lower", f"lower {lo} must be below upper {hi}")
        if not lo <= st <= hi:
            raise StudyError(path, f"fit.parameters[{i}].start", f"{st} is outside [{lo}, {hi}]")
        if str(p.get("path", "")).endswith("mass_kg") and not lo > 0:
            raise StudyError(path, f"fit.parameters[{i}].lower", f"a mass is > 0 kg: the bound {lo} lets the fit reach a massless or negative part")
        params.append(dict(path=pr_.str("path"), start=st, lower=lo, upper=hi,
                           design=pr_.str("design", default=None),
                           label=pr_.str("label", default=p["path"])))
    return Fig12Study(path, title, tuple(path.parent / d for d in designs), r.str("joint"), readout, profile,
                      scales[unit], unit, paper, tuple(params), _tolerance(fr), figure, tuple(path.parent / c for c in compare))


@dataclass
class Fig12Result:
    """The fitted designs, their torque curves, and the checks of the paper's claims.

    Attributes:
        designs: ``{name: Design}`` after the fit.
        studies: ``{name: TorqueResult}`` along the paper's run.
        paper_Nm: The paper's numbers, in N·m (``{name: {angle: torque}}``).
        fit: Fitted parameters, start values, bounds, residuals, Jacobian condition number.
        findings: Named checks of the paper's statements, each with the numbers behind it.
    """

    title: str
    joint: str
    readout_deg: tuple[float, ...]
    designs: dict[str, Design]
    studies: dict[str, TorqueResult]
    paper_Nm: dict[str, dict[str, float]]
    fit: dict
    findings: dict = field(default_factory=dict)
    tolerance: float = 0.02
    compared: dict = field(default_factory=dict)
    """``{name: {...}}`` of the study's ``compare`` designs: the fitted design of the same principle
    they are held against, both loads (m, J, gravity A sin(θ+φ)) and the readouts with their
    difference split by Eq. 3 into the inertia part ΔJ·α and the gravity part."""

    @property
    def within_tolerance(self) -> bool:
        return all(abs(e) <= self.tolerance for e in self.fit["relative_errors"].values())

    def reduction(self, angle_key: str, source: str = "model") -> float:
        """1 - tau_bbcpd/tau_low_cog at an angle (``source``: model or paper)."""
        cs, lc = self._pair()
        if source == "paper":
            return 1 - self.paper_Nm[cs][angle_key] / self.paper_Nm[lc][angle_key]
        a = self.studies[cs].readouts[self.joint][angle_key]
        b = self.studies[lc].readouts[self.joint][angle_key]
        return 1 - a / b

    def _pair(self):
        cs = next(n for n, d in self.designs.items() if d.principle == "center_symmetric")
        lc = next(n for n, d in self.designs.items() if d.principle == "low_cog")
        return cs, lc

    def to_dict(self) -> dict:
        """The JSON of ``headdesign torque studies/fig12.toml --json`` (SI, N·m)."""
        designs = {}
        for name, d in self.designs.items():
            s = self.studies[name]
            L = s.load[self.joint]
            designs[name] = {
                "assembly": d.principle,
                "mass_kg": L.mass_kg,
                "D_m": L.D_m,
                "com_height_m": L.com_height_m,
                f"J_{self.joint}_kgm2": L.J_kgm2,
                "Jc_kgm2": L.Jc_kgm2,
                "m_up_kg": L.m_up_kg,
                "m_down_kg": L.m_down_kg,
                "r_up_m": L.r_up_m,
                "r_down_m": L.r_down_m,
                "total_mass_kg": build_assembly(d).total_mass_kg,
                self.joint: {
                    "torque_at_deg": s.readouts[self.joint],
                    "peak_Nm": s.peak_Nm[self.joint],
                    "rms_Nm": s.rms_Nm[self.joint],
                    "energy_J": s.energy_J[self.joint],
                },
                "paper_torque_at_deg_Nm": self.paper_Nm.get(name, {}),
            }
        keys = [f"{a:g}" for a in self.readout_deg]
        cs, lc = self._pair()
        paper_keys = [k for k in keys if k in self.paper_Nm.get(cs, {}) and k in self.paper_Nm.get(lc, {})]
        return {
            "schema_version": 1,
            "units": "SI (kg, m, kg·m^2, N·m, J); the paper's numbers were read as N·mm and converted",
            "designs": designs,
            "reduction": {k: self.reduction(k) for k in keys},
            "paper_reduction": {k: self.reduction(k, "paper") for k in paper_keys},
            "assumed_components": self.assumed_components(),
            "fit": self.fit,
            "findings": self.findings,
            "compared": self.compared,
        }

    def assumed_components(self) -> dict:
        """The catalogue the fitted designs share: mass properties and their sources."""
        d = next(iter(self.designs.values()))
        out = {}
        for name in d.catalogue.__dataclass_fields__:
            c = getattr(d.catalogue, name)
            out[name] = {"mass_kg": c.mass_kg, "size_m": list(c.size_m), "density_kg_m3": c.density_kg_m3,
                         "inertia_kgm2": list(c.inertia_kgm2) if c.inertia_kgm2 else None, "com_m": list(c.com_m), "source": c.source}
        return out

    def plot(self, ax=None):
        """Tilt torque against angle for both designs, in N·mm, the paper's points marked.

        Two panels: both designs on a log scale, and the BBCPD on a linear one."""
        import matplotlib.pyplot as plt

        if ax is None:
            fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
        else:
            axes, fig = ax, ax[0].figure
        colors = {"center_symmetric": "tab:blue", "low_cog": "tab:red"}
        labels = {"center_symmetric": "BBCPD (center-symmetric)", "low_cog": "low-CoG device (Fig. 11)"}
        cs, _ = self._pair()
        for k, axis in enumerate(axes):
            for name, s in self.studies.items():
                d = self.designs[name]
                if k == 1 and name != cs:
                    continue
                x = np.degrees(s.angle(self.joint))
                axis.plot(x, s.torque(self.joint) * 1e3, color=colors[d.principle], label=f"{labels[d.principle]}: Pinocchio, fitted")
                pts = self.paper_Nm.get(name, {})
                if pts:
                    axis.plot([float(a) for a in pts], [v * 1e3 for v in pts.values()], "o", mfc="none", mew=1.6, ms=9,
                              color=colors[d.principle], label=f"{labels[d.principle]}: paper (read as N·mm)")
            axis.set_xlabel(f"{self.joint} angle (deg)")
            axis.set_ylabel(f"{self.joint} servo torque (N·mm)")
            axis.grid(True, which="both", alpha=0.3)
            axis.set_xlim(min(self.readout_deg) - 3, max(self.readout_deg) + 3)
        axes[0].set_yscale("log")
        axes[0].set_title("(a) both assemblies (log scale)")
        axes[1].set_title("(b) BBCPD (linear scale)")
        axes[0].legend(fontsize=7.5, loc="lower right")
        axes[1].legend(fontsize=7.5, loc="upper right")
        speed = self.fit.get("profile", "")
        fig.suptitle(f"Tilt torque along the paper's run {speed}", fontsize=10)
        fig.tight_layout()
        return fig


def _apply(designs: dict[str, Design], params, x) -> dict[str, Design]:
    out = {}
    for name, d in designs.items():
        values = {p["path"]: v for p, v in zip(params, x) if p["design"] in (None, name)}
        out[name] = d.with_values(values)
    return out


def run_fig12(study) -> Fig12Result:
    """Fit the study's parameters to the paper's numbers and run the torque study."""
    base = {}
    for k, p in enumerate(study.designs):
        d = load_design(p)
        if isinstance(d, UrdfDesign):
            raise StudyError(study.path, f"designs[{k}]", f"{Path(p).name} is a URDF design: Fig. 12 compares two catalogue assemblies "
                                                          f"(their parts, Eq. 3); run a torque study on it")
        base[d.name] = d
    for k, p in enumerate(study.compare):
        if isinstance(load_design(p), UrdfDesign):
            raise StudyError(study.path, f"compare[{k}]", f"{Path(p).name} is a URDF design: the comparison takes the fitted values "
                                                          f"of a catalogue design of the same assembly")
    principles = sorted(d.principle for d in base.values())
    if principles != ["center_symmetric", "low_cog"]:
        raise StudyError(study.path, "designs", f"needs one center_symmetric and one low_cog design, got {principles}")
    for name in study.paper:
        if name not in base:
            raise StudyError(study.path, f"paper.{name}", f"no design named {name!r} in designs ({', '.join(base)})")
    params = list(study.fit_parameters)
    for i, p in enumerate(params):
        if p["design"] is not None and p["design"] not in base:
            raise StudyError(study.path, f"fit.parameters[{i}].design", f"no design named {p['design']!r}")
        for name, d in base.items():
            if p["design"] in (None, name):
                try:
                    d.get(p["path"])
                except DesignError:
                    raise StudyError(study.path, f"fit.parameters[{i}].path", f"{p['path']!r} is not a numeric field of design {name!r}") from None
    keys = [(n, a) for n in study.paper for a in study.paper[n]]
    targets = np.array([study.paper[n][a] for n, a in keys])
    trajectories = {}

    def readouts(designs):
        out = {}
        for name, d in designs.items():
            head = build_head_model(d)
            if name not in trajectories:
                trajectories[name] = study.profile.build(head.joint_names, head)
                check_within_limits(head, trajectories[name], study.path)
            try:
                out[name] = compute_readouts(head, trajectories[name], study.joint, [float(a) for a in study.readout_deg])
            except StudyError as e:
                raise StudyError(study.path, "readout_deg", e.reason) from None
        return out

    seen = {}  # (design name, its values to the bit) -> its readouts: a Jacobian step leaves the other design as it was

    def residuals(x):
        r, todo = {}, {}
        try:
            for name, d in base.items():  # _apply, skipping the designs already made with these values
                values = {p["path"]: v for p, v in zip(params, x) if p["design"] in (None, name)}
                key = (name, tuple((k, float(v).hex()) for k, v in values.items()))
                if key in seen:
                    r[name] = seen[key]
                else:
                    todo[name] = (key, d.with_values(values))
        except DesignError as e:
            raise StudyError(study.path, "fit.parameters", f"the fit reached an impossible design ({e}); tighten the bounds") from None
        if todo:
            got = readouts({name: d for name, (_, d) in todo.items()})
            for name, (key, _) in todo.items():
                seen[key] = r[name] = got[name]
        return np.array([r[n][a] for n, a in keys]) / targets - 1.0

    x0 = np.array([p["start"] for p in params])
    lb = np.array([p["lower"] for p in params])
    ub = np.array([p["upper"] for p in params])
    sol = least_squares(residuals, x0, bounds=(lb, ub), x_scale="jac", xtol=1e-12, ftol=1e-12, gtol=1e-12)
    fitted = _apply(base, params, sol.x)
    J = sol.jac
    cond = float(np.linalg.cond(J)) if J.size else math.nan
    shipped = {p["label"]: _shipped_value(base, p) for p in params}
    fit = {
        "method": "scipy.optimize.least_squares (trf, bounded) on relative errors of the paper's torques",
        "parameters": [
            {"path": p["path"], "design": p["design"] or "all", "label": p["label"], "start": p["start"],
             "lower": p["lower"], "upper": p["upper"], "value": float(v), "shipped": shipped[p["label"]]}
            for p, v in zip(params, sol.x)
        ],
        "relative_errors": {f"{n}@{a}": float(e) for (n, a), e in zip(keys, sol.fun)},
        "max_abs_relative_error": float(np.max(np.abs(sol.fun))),
        "jacobian_condition_number": cond,
        "active_bounds": [params[i]["label"] for i in np.flatnonzero(sol.active_mask)],
        "evaluations": int(sol.nfev),
    }

    studies, heads = {}, {}
    for name, d in fitted.items():
        head = heads[name] = build_head_model(d)
        asm = build_assembly(d)
        traj = study.profile.build(head.joint_names, head)
        studies[name] = compute_torque_study(
            head, traj, study.joint, study.readout_deg, name=name, load_joints=(study.joint,),
            solids_for=lambda j, q, head=head, asm=asm: design_load_solids(head, asm, j, q),
        )
    p = study.profile.params
    fit["profile"] = (f"(speed ramps to {math.degrees(p['speed_rad_s']):g} deg/s in {p['accel_time_s']:g} s, then cruises)"
                      if study.profile.kind == "ramp_cruise" else f"({study.profile.kind})")
    result = Fig12Result(study.title, study.joint, study.readout_deg, fitted, studies, study.paper, fit, tolerance=study.tolerance)
    result.findings = compute_findings(result, study)
    result.findings["eq3_check"] = {name: compute_eq3_check(fitted[name], studies[name], study.joint, heads[name]) for name in fitted}
    result.compared = {}
    for path in study.compare:
        d = load_design(path)
        against = next(n for n, f in fitted.items() if f.principle == d.principle)
        values = {p["path"]: v for p, v in zip(params, sol.x) if p["design"] in (None, against)}
        try:
            d = d.with_values(values)
        except DesignError as e:
            raise StudyError(study.path, "compare", f"{path.name} cannot take the fitted values of {against}: {e}") from None
        result.compared[d.name] = compare_loads(d, fitted[against], study)
    return result


def compare_loads(design, against, study) -> dict:
    """A design beside another along the study's run: each one's tilt load (m, J, gravity
    A sin(θ + φ), :func:`headdesign.servo.compute_servo_load`) and the readouts of both (RNEA);
    with the other joints at rest the joint's torque is exactly τ = J·α + A sin(θ + φ) (Eq. 3),
    so the difference of the readouts is ΔJ·α (the shapes' inertia) plus the gravity terms'
    difference (where the shapes put the CoM)."""
    out = {"against": against.name, "loads": {}, "readouts_Nm": {}, "inertia_part_Nm": {}, "gravity_part_Nm": {}, "eq3_residual_Nm": 0.0}
    heads = {}
    for d in (design, against):
        head = heads[d.name] = build_head_model(d)
        load = compute_servo_load(head, study.joint)
        out["loads"][d.name] = {"mass_kg": float(sum(head.model.inertias[i].mass for i in head.subtree_joint_ids(study.joint))),
                                "inertia_kgm2": load.inertia_kgm2, "gravity_amplitude_Nm": load.gravity_amplitude_Nm,
                                "gravity_phase_rad": load.gravity_phase_rad}
    traj = study.profile.build(heads[design.name].joint_names, heads[design.name])
    k = traj.column(study.joint)
    la, lb = out["loads"][design.name], out["loads"][against.name]
    for ang in study.readout_deg:
        key = f"{ang:g}"
        t = traj.time_at_angle(study.joint, math.radians(ang))
        th, alpha = float(traj.q(t)[0, k]), float(traj.a(t)[0, k])
        both = {n: compute_readouts(h, traj, study.joint, [ang])[key] for n, h in heads.items()}
        out["readouts_Nm"][key] = both
        out["inertia_part_Nm"][key] = (la["inertia_kgm2"] - lb["inertia_kgm2"]) * alpha
        grav = [l["gravity_amplitude_Nm"] * math.sin(th + l["gravity_phase_rad"]) for l in (la, lb)]
        out["gravity_part_Nm"][key] = grav[0] - grav[1]
        explained = out["inertia_part_Nm"][key] + out["gravity_part_Nm"][key]
        out["eq3_residual_Nm"] = max(out["eq3_residual_Nm"], abs(both[design.name] - both[against.name] - explained))
    # Clearance along the run (the collision stage, on the parts' own shapes: meshes for CAD
    # parts) and each joint's usable range, for both.
    run = [Motion("fig12", traj)]
    out["clearance"] = {}
    for d in (design, against):
        c = motion_set_clearance(d, run)
        out["clearance"][d.name] = {"min_m": float(c.min_distance_m[0]), "pair": list(c.pair[0]), "time_s": float(c.time_s[0]),
                                    "usable_ranges": usable_ranges(d)}
    return out


def compute_eq3_check(design: Design, res: TorqueResult, joint: str = "tilt", head=None) -> dict:
    """Eq. 3 from the design's parameters against Pinocchio's RNEA along the run.

    Eq. 3 (with the physics' signs): T = J·alpha + (m_d·r_d - m_u·r_u)·g·sin(theta), where J is
    the load's inertia about the axis composed from the parts (``pin.Inertia`` algebra, not
    CRBA) and m_u, r_u, m_d, r_d come from cutting the solids at the axis plane. Exact when
    the pans are at 0 and the load's CoM lies in the vertical plane of the axis at theta = 0.

    Returns:
        ``max_relative_difference`` over the run's samples, and the J used.
    """
    asm = build_assembly(design)
    head = head if head is not None else build_head_model(design)
    tilt = asm.joint(joint)
    # Parts of the load in the tilt link frame (the tilt origin lies on the axis).
    solids = [s for p in asm.parts if p.link == "transmission_frame" for s in p.solids]
    for j in asm.joints:
        if j.parent == "transmission_frame":
            solids += [s.moved(j.origin) for p in asm.link_parts(j.child) for s in p.solids]
    Y = compose(solids)
    axis = tilt.axis / np.linalg.norm(tilt.axis)
    J_parts = float(axis @ (Y.inertia + Y.mass * (np.dot(Y.lever, Y.lever) * np.eye(3) - np.outer(Y.lever, Y.lever))) @ axis)
    split = compute_axis_split(solids, np.zeros(3), np.array([0.0, 0.0, 1.0]))
    g = float(np.linalg.norm(head.gravity_vector_m_s2))
    moment = split["m_down_kg"] * split["r_down_m"] - split["m_up_kg"] * split["r_up_m"]
    th = res.angle(joint)
    alpha = res.a_rad_s2[:, res.trajectory.column(joint)]
    eq3 = J_parts * alpha + moment * g * np.sin(th)
    tau = res.torque(joint)
    scale = np.max(np.abs(tau))
    return {"J_from_parts_kgm2": J_parts, "moment_kg_m": moment,
            "max_relative_difference": float(np.max(np.abs(eq3 - tau)) / scale)}


def _shipped_value(designs, p):
    for name, d in designs.items():
        if p["design"] in (None, name):
            return d.get(p["path"])
    return None
