"""Reproduce the paper's Fig. 12: tilt torque of the BBCPD against the low-CoG device.

The paper (Sec. 6.1) ran SolidWorks Motion with "the mass of each component" but prints no
masses. This study states the assumed component properties (the catalogue), then fits the
few lumped parameters the paper leaves unknown to its four printed torques by bounded least
squares (``scipy.optimize.least_squares``) on the full Pinocchio model, and checks the paper's
claims against its own numbers and against the physics of its profile.

Units: the paper prints N·m; its numbers can only be N·mm (see :data:`UNIT_NOTE`). The study
file gives the unit; everything inside is N·m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

from .assembly import build_assembly
from .design import Design, load_design
from .errors import DesignError, StudyError
from .model import build_head_model
from .torque import TorqueResult, check_within_limits, compute_readouts, compute_torque_study, design_load_solids

G = 9.81
"""Gravity, m/s^2: Pinocchio's default model gravity, used by the torques; here for the
closed-form numbers implied by the paper."""

UNIT_NOTE = (
    "The paper labels Fig. 12's torques N·m. 3565.8 N·m at 90 deg would mean m·D = 3565.8/9.81 = 363 kg·m for "
    "the tilt load: a 1 kg load with its centre of mass 363 m below the shaft, or 363 kg at 1 m — and an "
    "HT-S-4315 bus servo delivers a few N·m. Read as N·mm, the numbers describe a load of a few kg with its "
    "centre of mass about 0.1 m below the shaft, which is what a 360 mm transmission frame carrying two camera "
    "stacks is. This study reads all four numbers as N·mm."
)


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
    for p in study.designs:
        d = load_design(p)
        base[d.name] = d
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
                except (AttributeError, KeyError, IndexError, TypeError, ValueError):
                    raise StudyError(study.path, f"fit.parameters[{i}].path", f"{p['path']!r} is not a numeric field of design {name!r}") from None
    keys = [(n, a) for n in study.paper for a in study.paper[n]]
    targets = np.array([study.paper[n][a] for n, a in keys])
    trajectories = {}

    def readouts(designs):
        out = {}
        for name, d in designs.items():
            head = build_head_model(d)
            if name not in trajectories:
                trajectories[name] = study.profile.build(head.joint_names)
                check_within_limits(head, trajectories[name], study.path)
            try:
                out[name] = compute_readouts(head, trajectories[name], study.joint, [float(a) for a in study.readout_deg])
            except StudyError as e:
                raise StudyError(study.path, "readout_deg", e.reason) from None
        return out

    def residuals(x):
        try:
            r = readouts(_apply(base, params, x))
        except DesignError as e:
            raise StudyError(study.path, "fit.parameters", f"the fit reached an impossible design ({e}); tighten the bounds") from None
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
        traj = study.profile.build(head.joint_names)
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
    return result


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
    from .inertia import compose
    from .torque import compute_axis_split

    Y = compose(solids)
    axis = tilt.axis / np.linalg.norm(tilt.axis)
    J_parts = float(axis @ (Y.inertia + Y.mass * (np.dot(Y.lever, Y.lever) * np.eye(3) - np.outer(Y.lever, Y.lever))) @ axis)
    split = compute_axis_split(solids, np.zeros(3), np.array([0.0, 0.0, 1.0]))
    g = float(np.linalg.norm(head.gravity_m_s2))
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


def compute_findings(res: Fig12Result, study) -> dict:
    """Check the paper's claims (Sec. 6.1) against its own numbers and against the model.

    Every number here is computed from the paper's printed values or from this run.
    """
    cs, lc = res._pair()
    j = res.joint
    P = res.paper_Nm
    prof = study.profile.params
    findings: dict = {}
    findings["units"] = {"paper_label": "N·m", "decided": "N·mm", "why": UNIT_NOTE,
                         "implied_mD_if_Nm_kg_m": P[lc]["90"] / G * 1e3 if "90" in P.get(lc, {}) else None}

    if study.profile.kind == "ramp_cruise" and all(k in P.get(n, {}) for n in (cs, lc) for k in ("0", "90")):
        alpha = prof["speed_rad_s"] / prof["accel_time_s"]
        ramp_end_rad = 0.5 * prof["speed_rad_s"] * prof["accel_time_s"]
        # Eq. 3 on this profile: at 0 deg only J*alpha acts (sin 0 = 0); at 90 deg only m*g*D
        # (the cruise has no acceleration). Hence J and m*D from the paper's numbers alone.
        implied = {}
        for n in (cs, lc):
            Jn = P[n]["0"] / alpha
            mD = P[n]["90"] / G
            implied[n] = {"J_kgm2": Jn, "mD_kg_m": mD,
                          "max_torque_in_run_Nm": P[n]["0"] + P[n]["90"] * math.sin(ramp_end_rad),
                          "angle_of_max_deg": math.degrees(ramp_end_rad) if P[n]["0"] + P[n]["90"] * math.sin(ramp_end_rad) > P[n]["90"] else 90.0}
        # J >= m D^2 for any mass distribution, so m >= (mD)^2 / J and D <= J / (mD).
        lcJ, lcmD = implied[lc]["J_kgm2"], implied[lc]["mD_kg_m"]
        findings["implied_by_paper"] = {
            "alpha_rad_s2": alpha,
            "ramp_ends_at_deg": math.degrees(ramp_end_rad),
            "per_design": implied,
            "low_cog_min_load_mass_kg": lcmD**2 / lcJ,
            "low_cog_max_D_m": lcJ / lcmD,
            "same_load_translated": {
                # If the two assemblies were the same load moved along the CoM line
                # (same m, same J_c): J_lc - J_cs = m (D_lc^2 - D_cs^2).
                "m_kg": None, "D_low_cog_m": None,
            },
        }
        dJ = lcJ - implied[cs]["J_kgm2"]
        mD_l, mD_c = lcmD, implied[cs]["mD_kg_m"]
        # m (D_l^2 - D_c^2) = dJ with D = mD/m  =>  (mD_l^2 - mD_c^2)/m = dJ
        if dJ > 0:
            m_tr = (mD_l**2 - mD_c**2) / dJ
            findings["implied_by_paper"]["same_load_translated"] = {"m_kg": m_tr, "D_low_cog_m": mD_l / m_tr, "D_bbcpd_m": mD_c / m_tr}

        red0 = 1 - P[cs]["0"] / P[lc]["0"]
        red90 = 1 - P[cs]["90"] / P[lc]["90"]
        # Reduction along the model's run, angle by angle (the designs' samples share angles).
        s_cs, s_lc = res.studies[cs], res.studies[lc]
        ang = np.degrees(s_cs.angle(j))
        tau_lc_on_cs = np.interp(ang, np.degrees(s_lc.angle(j)), s_lc.torque(j))
        inside = (ang >= 0) & (ang <= 90)
        red_curve = 1 - s_cs.torque(j)[inside] / tau_lc_on_cs[inside]
        k_min = int(np.argmin(red_curve))
        holds97 = bool(red0 > 0.97 and red_curve[k_min] > 0.97)
        findings["reduction_more_than_97pct_at_any_angle"] = {
            "paper_claim": "the torque could be effectively reduced by more than 97% in the BBCPD at any angle",
            "paper_numbers": {"0": red0, "90": red90},
            "model_min_reduction": float(red_curve[k_min]),
            "model_min_at_deg": float(ang[inside][k_min]),
            "holds": holds97,
            "verdict": ("Holds." if holds97 else
                        f"False by the paper's own numbers: at 0 deg 1 - {P[cs]['0'] * 1e3:g}/{P[lc]['0'] * 1e3:g} = {red0:.1%}. "
                        f"The reduction reaches {red90:.1%} only where gravity dominates; while the head accelerates, inertia "
                        "dominates and the reduction is about 1 - J_BBCPD/J_lowCoG."),
        }
        s = res.studies[cs]
        tau = s.torque(j)
        k_peak = int(np.argmax(np.abs(tau)))
        ramp_deg = math.degrees(ramp_end_rad)
        holds_cs = bool(implied[cs]["max_torque_in_run_Nm"] <= P[cs]["90"])
        holds_lc = bool(implied[lc]["max_torque_in_run_Nm"] <= P[lc]["90"])

        def max_verdict(n, label):
            if implied[n]["max_torque_in_run_Nm"] <= P[n]["90"]:
                return f"True for the {label}, where gravity dominates."
            return (f"False for the {label}: by Eq. 3 the torque just before the speed ramp ends at {ramp_deg:.0f} deg is "
                    f"J·alpha + m·g·D·sin({ramp_deg:.0f} deg) = {P[n]['0'] * 1e3:.1f} + {P[n]['90'] * 1e3:.1f}·{math.sin(ramp_end_rad):.3f} "
                    f"= {implied[n]['max_torque_in_run_Nm'] * 1e3:.1f} N·mm > {P[n]['90'] * 1e3:.1f} N·mm at 90 deg; it then drops "
                    "by J·alpha when the acceleration stops, so the curve does not rise monotonically either.")

        findings["maximum_at_90_deg"] = {
            "paper_claim": "When the angle was 90 deg, the torques reached their maximum values",
            "bbcpd_model_peak_Nm": float(abs(tau[k_peak])),
            "bbcpd_model_peak_at_deg": float(np.degrees(s.angle(j)[k_peak])),
            "bbcpd_paper_implied_peak_Nm": implied[cs]["max_torque_in_run_Nm"],
            "holds_for_bbcpd": holds_cs,
            "holds_for_low_cog": holds_lc,
            "verdict": max_verdict(cs, "BBCPD") + " " + max_verdict(lc, "low-CoG device"),
        }
        # The claim reads torque at 0 deg as inertia. True on this profile iff the gravity term
        # vanishes there (the run starts at rest at 0 deg with the CoM plumb below the axis) —
        # check it on the model: torque order at 0 deg equals inertia order.
        J_cs, J_lc = res.studies[cs].load[j].J_kgm2, res.studies[lc].load[j].J_kgm2
        t0_cs, t0_lc = res.studies[cs].readouts[j]["0"], res.studies[lc].readouts[j]["0"]
        holds_J = bool((t0_cs < t0_lc) == (J_cs < J_lc)) and abs(t0_cs / (J_cs * alpha) - 1) < 1e-6
        findings["inertia_and_braking"] = {
            "paper_claim": "the smaller the torque at 0 deg, the smaller the rotational inertia",
            "holds": holds_J,
            "verdict": (f"{'Correct' if holds_J else 'Not so'} on this profile: at 0 deg the model's torque is J·alpha to "
                        f"{abs(t0_cs / (J_cs * alpha) - 1):.1e} (sin 0 = 0); J_BBCPD/J_lowCoG = {P[cs]['0'] / P[lc]['0']:.3f} "
                        f"from the paper's torques, {J_cs / J_lc:.3f} in the fitted model."),
        }
        e_cs, e_lc = s_cs.energy_J[j], s_lc.energy_J[j]
        findings["energy"] = {
            "paper_claim": "the BBCPD greatly reduces energy consumption",
            "bbcpd_work_J": e_cs,
            "low_cog_work_J": e_lc,
            "verdict": (f"Mechanical work over the 0-90 deg run: {e_cs:.4f} J vs {e_lc:.3f} J. Most of the low-CoG work is "
                        "potential energy (m·g·D), returned when the head tilts back; what a servo really spends is "
                        "holding current (I^2 R) against that gravity torque, which the BBCPD avoids almost entirely."),
        }
    return findings
