"""The design-study report: ``report/README.md`` with its figures under ``report/figures/``.

Every number in the report is computed in the same run from the studies, or its source is
named. All studies are computed before anything is written, and each file is written
atomically, so a failing study leaves the previous report in place.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import __version__
from ._io import Outputs
from .checks import EnvelopeStudy, Fig12Study, SweepStudy, load_study, run_study
from .design import LINKS, build_assembly, load_design
from .errors import StudyError
from .gaze import GazeStudy, ImageManifest
from .optimal_gaze import OptimalGazeStudy
from .servo import IdentifyStudy, PidStudy, StepMetrics, verify


def _fmt(x: float, digits: int = 4) -> str:
    if x is None:
        return "–"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if x == 0:
        return "0"
    return f"{x:.{digits}g}"


def _display_path(p) -> str:
    """A path as the report shows it: from the last ``studies`` folder on, so that the report
    does not depend on where the checkout lives."""
    parts = Path(p).parts
    if "studies" in parts:
        i = len(parts) - 1 - parts[::-1].index("studies")
        return Path(*parts[i:]).as_posix()
    return Path(p).name


def _table(header, rows) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


@dataclass
class ReportPiece:
    """Markdown text and the figures it references (name -> matplotlib figure)."""

    markdown: str
    figures: dict
    files: dict = None
    """Other outputs (path below the report folder -> text), e.g. a sweep's table."""


def design_section(design_paths) -> ReportPiece:
    """Per-design masses and per-link inertias from the parameters (Pinocchio merges links)."""
    lines = ["## The designs", ""]
    lines.append(
        "Both designs use one catalogue (`studies/designs/catalogue.toml`); only the arrangement differs. "
        "Link inertias below are composed from the components' parameters with `pin.Inertia` algebra, "
        "about each link's centre of mass, in the link frame (m, kg, kg·m²). "
        "Frames: x forward, y left, z up; the tilt link's origin is on the tilt axis."
    )
    lines.append("")
    for p in design_paths:
        d = load_design(p)
        asm = build_assembly(d)
        lines.append(f"### `{d.name}` — {d.principle}")
        lines.append("")
        lines.append(f"{d.description}. Source: `{_display_path(p)}`; URDF: `urdf/{d.name}.urdf`; "
                     f"total mass {_fmt(asm.total_mass_kg)} kg.")
        lines.append("")
        rows = []
        for link in LINKS:
            Y = asm.link_inertia(link)
            ev = np.linalg.eigvalsh(Y.inertia)
            parts = ", ".join(pp.name for pp in asm.link_parts(link))
            rows.append([f"`{link}`", _fmt(Y.mass), " ".join(_fmt(c, 3) for c in Y.lever), " ".join(_fmt(e, 3) for e in ev), parts])
        lines.append(_table(["link", "mass (kg)", "CoM (m)", "principal moments (kg·m²)", "parts"], rows))
        lines.append("")
        rows = [[f"`{j.name}`", f"{_fmt(math.degrees(j.lower_rad))} … {_fmt(math.degrees(j.upper_rad))}", _fmt(j.effort_Nm),
                 _fmt(j.velocity_rad_s), " ".join(_fmt(a) for a in j.axis), f"{j.drive_direction:+d}"] for j in asm.joints]
        lines.append(_table(["joint", "range (deg)", "effort (N·m)", "velocity (rad/s)", "axis (joint frame)", "servo drive direction"], rows))
        lines.append("")
    return ReportPiece("\n".join(lines), {})


def fig12_section(res, figure_name: str) -> ReportPiece:
    """Fig. 12 reproduction, fit, and the checks of the paper's claims."""
    d = res.to_dict()
    j = res.joint
    L = ["## Fig. 12 reproduced: tilt torque of the BBCPD and the low-CoG device", ""]
    L.append(f"Study: `studies/fig12.toml`. Run: {res.fit['profile']}; pans held at 0. "
             "Torques by Pinocchio RNEA on the generated URDFs; the state at 0° and 90° is evaluated at the exact instant "
             "the tilt angle passes it.")
    L.append("")
    L.append(f"![Fig. 12 reproduced](figures/{figure_name})")
    L.append("")
    rows = []
    for name, v in d["designs"].items():
        for a, tau in v[j]["torque_at_deg"].items():
            paper = v["paper_torque_at_deg_Nm"].get(a)
            err = None if paper is None else tau / paper - 1
            rows.append([name, f"{a}°", _fmt(paper * 1e3 if paper is not None else None), _fmt(tau * 1e3), f"{err:+.2e}" if err is not None else "–"])
    L.append(_table(["design", "angle", "paper (N·mm)", "model (N·mm)", "relative error"], rows))
    L.append("")
    L.append(f"All four within ±{res.tolerance:.0%}: **{'yes' if res.within_tolerance else 'NO'}** "
             f"(largest |error| {d['fit']['max_abs_relative_error']:.1e}).")
    L.append("")
    L.append("### The fit")
    L.append("")
    L.append("The paper gives no masses. The catalogue states the assumed component properties (each with its source); "
             "the four lumped parameters below are fitted to the paper's four numbers by "
             f"{d['fit']['method']}, starting from the study file's start values. "
             f"Jacobian condition number {d['fit']['jacobian_condition_number']:.3g}; "
             f"{d['fit']['evaluations']} model evaluations; active bounds: {', '.join(d['fit']['active_bounds']) or 'none'}.")
    L.append("")
    rows = [[p["label"], f"`{p['path']}`", p["design"], _fmt(p["start"]), f"[{_fmt(p['lower'])}, {_fmt(p['upper'])}]", _fmt(p["value"], 5), _fmt(p["shipped"], 5)]
            for p in d["fit"]["parameters"]]
    L.append(_table(["parameter", "field", "design", "start", "bounds", "fitted", "in the shipped design files"], rows))
    L.append("")
    L.append("### The tilt load (Fig. 4, Eq. 1)")
    L.append("")
    rows = []
    for name, v in d["designs"].items():
        rows.append([name, v["assembly"], _fmt(v["mass_kg"]), _fmt(v["D_m"] * 1e3), _fmt(v["com_height_m"] * 1e3), _fmt(v[f"J_{j}_kgm2"]), _fmt(v["Jc_kgm2"]),
                     _fmt(v["m_up_kg"]), _fmt(v["m_down_kg"]), _fmt(v["r_up_m"] * 1e3), _fmt(v["r_down_m"] * 1e3),
                     _fmt(v[j]["peak_Nm"] * 1e3), _fmt(v[j]["rms_Nm"] * 1e3), _fmt(v[j]["energy_J"])])
    L.append(_table(["design", "assembly", "m (kg)", "D (mm)", "CoM height (mm)", "J (kg·m²)", "J_c (kg·m²)", "m_u (kg)", "m_d (kg)",
                     "r_u (mm)", "r_d (mm)", "peak (N·mm)", "RMS (N·mm)", "work (J)"], rows))
    L.append("")
    L.append(f"J is the CRBA mass-matrix entry of `{j}`; m, D and J_c (about the parallel axis through the CoM) from "
             "Pinocchio's subtree inertia, so Eq. 1, J = J_c + m·D², is a check (tests); m_u, m_d, r_u, r_d by cutting the "
             "design's solids with the horizontal plane through the axis, and m_u·r_u − m_d·r_d = m·(CoM height).")
    L.append("")
    L.append("Component mass properties the fitted designs assume (the shared catalogue):")
    L.append("")
    L.append(_table(["component", "mass (kg)", "size (m)", "inertia from", "source"],
                    [[f"`{k}`", _fmt(c["mass_kg"]), " × ".join(_fmt(x, 3) for x in c["size_m"]),
                      f"uniform solid, ρ ≤ {_fmt(c['density_kg_m3'])} kg/m³" if c["density_kg_m3"] else "explicit tensor", c["source"]]
                     for k, c in d["assumed_components"].items()]))
    L.append("")
    L.append("### Reduction")
    L.append("")
    rows = [[f"{a}°", f"{d['paper_reduction'][a]:.1%}" if a in d["paper_reduction"] else "–", f"{d['reduction'][a]:.1%}"] for a in d["reduction"]]
    L.append(_table(["angle", "paper's numbers", "model"], rows))
    L.append("")
    f = d["findings"]
    cs, lc = res._pair()
    L.append("### What the paper got wrong, and what we decided")
    L.append("")
    L.append(f"1. **Units.** {f['units']['why']}")
    if "implied_by_paper" in f:
        ip = f["implied_by_paper"]
        pc = ip["per_design"]
        pcs, plc = pc[cs], pc[lc]
        st = ip["same_load_translated"]
        L.append(f"2. **What the four numbers imply, by Eq. 3 alone.** The speed ramp ends at {ip['ramp_ends_at_deg']:.0f}°; before it "
                 f"only α = {ip['alpha_rad_s2']:.4g} rad/s² acts at 0° (sin 0 = 0), after it only gravity at 90°. So J = τ(0°)/α and "
                 f"m·D = τ(90°)/g: BBCPD J = {pcs['J_kgm2']:.4g} kg·m², m·D = {pcs['mD_kg_m'] * 1e3:.3g} kg·mm; low-CoG "
                 f"J = {plc['J_kgm2']:.4g} kg·m², m·D = {plc['mD_kg_m']:.4g} kg·m. Since J ≥ m·D² for any body, the "
                 f"low-CoG tilt load weighs at least {ip['low_cog_min_load_mass_kg']:.3g} kg with D ≤ {ip['low_cog_max_D_m'] * 1e3:.0f} mm — "
                 f"heavy for 'lightweight aluminium'. If both assemblies were the same load shifted along its CoM line, "
                 f"m = {st['m_kg']:.3g} kg and D = {st['D_low_cog_m'] * 1e3:.0f} mm (low-CoG) vs {st['D_bbcpd_m'] * 1e3:.2f} mm (BBCPD). "
                 "The fitted parametric design lands between these bounds.")
        r97 = f["reduction_more_than_97pct_at_any_angle"]
        L.append(f"3. **'Reduced by more than 97 % at any angle'** — {r97['verdict']} Smallest reduction along the modelled run: "
                 f"{r97['model_min_reduction']:.1%} at {r97['model_min_at_deg']:.0f}°.")
        mx = f["maximum_at_90_deg"]
        L.append(f"4. **'Maximum at 90°'** — {mx['verdict']} Model: BBCPD peak {mx['bbcpd_model_peak_Nm'] * 1e3:.1f} N·mm at "
                 f"{mx['bbcpd_model_peak_at_deg']:.1f}°. The paper's '98.6 % reduction of the maximum torque' compares 90° values; "
                 f"peak to peak it is {1 - mx['bbcpd_model_peak_Nm'] / d['designs'][lc][j]['peak_Nm']:.1%}.")
        L.append(f"5. **Inertia and braking** — {f['inertia_and_braking']['verdict']}")
        L.append(f"6. **Energy** — {f['energy']['verdict']}")
        L.append("7. **Eq. 3's notation.** The text writes T = Jω − M with ω 'the angular acceleration'; we read ω as the angular "
                 "acceleration α (dimensionally required) and T as the motor torque against gravity, so for a load hanging "
                 "below the axis T = J·α + (m_d·r_d − m_u·r_u)·g·sin θ = J·α + m·g·D·sin θ. Evaluated from the design's parts "
                 "(J composed with `pin.Inertia`, the split by cutting the solids) it matches Pinocchio's RNEA along the whole run "
                 "to a largest relative difference of "
                 + ", ".join(f"{v['max_relative_difference']:.1e} ({n})" for n, v in f["eq3_check"].items())
                 + "; the tests hold this to 1e-9.")
    lay_cs, lay_lc = res.designs[cs].layout, res.designs[lc].layout
    L.append("8. **Assembly details the text leaves open** (decided, stated in `headdesign/design/assembly.py`): in the BBCPD the right "
             "camera hangs upside down under the top bar (its image is rotated 180°) and its servo drives reversed; the "
             "low-CoG device of Fig. 11 keeps the same pan stacks upright on the bottom bar and hangs from a shaft "
             f"{(lay_lc.tilt_axis_height_m - lay_lc.optical_center_height_m) * 1e3:.1f} mm above its optical centres (fitted); "
             f"after the fit the BBCPD's shaft sits {(lay_cs.tilt_axis_height_m - lay_cs.optical_center_height_m) * 1e3:+.1f} mm "
             "from its optical centres, within the rounding of the paper's 180 mm.")
    L.append("")
    return ReportPiece("\n".join(L), {figure_name: res.plot()})


def torque_section(res, figure_name: str) -> ReportPiece:
    """A generic torque study (a design or any URDF)."""
    L = [f"## {res.title or res.name}", ""]
    L.append(f"Model: {res.source} (`{res.name}`); studied joints {', '.join(f'`{j}`' for j in res.joint_names)}; all others locked "
             f"at neutral. Profile: {res.trajectory.name}, {res.trajectory.duration_s:.3g} s.")
    L.append("")
    L.append(f"![{res.title}](figures/{figure_name})")
    L.append("")
    rows = []
    for jn in res.joint_names:
        ro = res.readouts.get(jn, {})
        rows.append([f"`{jn}`", _fmt(res.peak_Nm[jn]), _fmt(res.rms_Nm[jn]), _fmt(res.energy_J[jn]),
                     ", ".join(f"{_fmt(v)} at {a}°" for a, v in ro.items()) or "–"])
    L.append(_table(["joint", "peak (N·m)", "RMS (N·m)", "work (J)", "torque at"], rows))
    L.append("")
    for jn, lp in res.load.items():
        L.append(f"Load of `{jn}`: m = {_fmt(lp.mass_kg)} kg, D = {_fmt(lp.D_m * 1e3)} mm (CoM {_fmt(lp.com_height_m * 1e3)} mm "
                 f"above the axis), J = {_fmt(lp.J_kgm2)} kg·m², J_c = {_fmt(lp.Jc_kgm2)} kg·m².")
        L.append("")
    return ReportPiece("\n".join(L), {figure_name: res.plot_all()})


def pid_section(res, figure_name: str, other=None) -> ReportPiece:
    """PID tuning of one design's servos; ``other`` is another design's PidResult to compare."""
    d = res.to_dict()
    stem = Path(figure_name).stem
    spec = next(iter(res.servos.values())).selected.spec
    amp, band = math.degrees(spec.amplitude_rad), math.degrees(spec.band_rad)
    models = sorted({f"`{_display_path(s.model.path)}`" for s in res.servos.values()})
    L = [f"## {res.title}", ""]
    L.append(f"Design `{res.design}` ({res.principle}). Each servo's plant: its model file ({', '.join(models)}: every "
             "parameter states its source) carrying its own load from the Pinocchio model — CRBA inertia at the posture and "
             f"the gravity torque A·sin(θ+φ). Spec (Sec. 6.2.1, made explicit): a {amp:g}° step enters and stays within "
             f"±{band:g}° (one 14-bit encoder count) by {spec.settle_by_s:.3g} s after the command, then holds for {spec.hold_s:g} s: "
             f"no overshoot beyond the band, no fluctuation beyond it and at most {StepMetrics.MAX_REVERSALS} direction "
             f"reversals in the hold window (no hunting), phase margin ≥ {spec.min_phase_margin_deg:g}°, gain margin ≥ "
             f"{spec.min_gain_margin_db:g} dB; duty and current saturate in the simulation. Gains in SI: Kp duty/rad, "
             "Ki duty/(rad·s), Kd duty·s/rad; firmware units by the model file's scale table.")
    L.append("")
    L.append(f"![step responses](figures/{stem}_steps.png)")
    L.append("")
    L.append(f"![Bode](figures/{stem}_bode.png)")
    L.append("")
    rows = []
    for j, v in d["servos"].items():
        for t in ("optimizer", "paper"):
            o = v["tuners"][t]
            st = o["step"]
            rows.append([f"`{j}`", t + (" ✔" if v["tuner"] == t else ""), _fmt(o["Kp"]), _fmt(o["Ki"]), _fmt(o["Kd"]),
                         "/".join(_fmt(o["firmware"][k]) for k in ("Kp", "Ki", "Kd")), _fmt(st["settling_time_s"]),
                         _fmt(st["minimum_move_time_s"], 3), _fmt(st["overshoot_deg"], 3), _fmt(st["steady_state_error_deg"], 3),
                         _fmt(st["fluctuation_deg"], 3), st["reversals_in_hold"], _fmt(o["margins"]["phase_deg"], 3),
                         _fmt(o["margins"]["gain_db"], 3), "yes" if o["meets_spec"] else "**no**"])
    L.append(_table(["servo", "tuner (✔ selected)", "Kp", "Ki", "Kd", "firmware Kp/Ki/Kd", "settling (s)", "bang-bang bound (s)",
                     "overshoot (°)", "steady error (°)", "fluctuation (°)", "reversals", "PM (°)", "GM (dB)", "meets spec"], rows))
    L.append("")
    L.append("Worst posture of each servo's steps shown; the bang-bang bound is the fastest any controller could move the "
             "load with the current-limited torque left over after gravity. Load per servo: " + "; ".join(
                 f"`{j}` J = {_fmt(v['load']['inertia_kgm2'])} kg·m² (+ armature {_fmt(v['load']['armature_kgm2'])}), gravity "
                 f"amplitude {_fmt(v['load']['gravity_amplitude_Nm'])} N·m" for j, v in d["servos"].items()) + ".")
    L.append("")
    L.append("Robustness of the selected gains (time-domain spec re-checked on perturbed models): " + "; ".join(
        f"`{j}` {sum(v['robustness'].values())}/{len(v['robustness'])}"
        + (f" (fails: {', '.join(k for k, ok in v['robustness'].items() if not ok)})" if not all(v["robustness"].values()) else "")
        for j, v in d["servos"].items()) + ". The optimizer asks for the time-domain spec on these perturbed models "
             "as well as the nominal one (an optimum on one model sits on the edge of every constraint); where no gains meet "
             "it on all of them it falls back to the nominal model, and the count above says how fragile those gains are.")
    L.append("")
    for j, v in d["servos"].items():
        if v["meets_spec"]:
            continue
        sh = v["shortfall"]
        bounds = ", ".join(f"{_fmt(st['minimum_move_time_s'], 3)} s from {_fmt(st['start_deg'])}°" for st in v["steps"])
        L.append(f"**`{j}` does not meet the spec with its servo model**: the best gains ({v['tuner']}) miss it by "
                 + ", ".join(f"{k.replace('_', ' ')} {_fmt(x)}" for k, x in sh.items() if x)
                 + f". No controller can move the load {amp:g}° faster than {bounds} (bang-bang bound) against "
                 f"{_fmt(spec.settle_by_s, 3)} s allowed to settle.")
        L.append("")
    pg = {j: v["paper_gains_in_model"] for j, v in d["servos"].items() if "paper_gains_in_model" in v}
    if pg:
        first = next(iter(res.servos.values()))
        L.append(f"**The paper's printed gains** are in the real firmware's unknown units; under this model file's scale table "
                 f"({first.model.firmware.source}) they give: " + "; ".join(
                     f"`{j}` overshoot {_fmt(v['step']['overshoot_deg'], 3)}°, fluctuation {_fmt(v['step']['fluctuation_deg'], 3)}°, "
                     f"PM {_fmt(v['margins']['phase_deg'], 3)}° — {'meets' if v['meets_spec'] else 'misses'} the spec"
                     + ("" if all(x is not None for x in v["firmware_registers"].values()) else
                        f" (and {', '.join(k for k, x in v['firmware_registers'].items() if x is None)} does not fit the assumed "
                        f"{first.model.firmware.register_bits}-bit register at ×{_fmt(first.model.firmware.register_scale)})")
                     for j, v in pg.items()) + ". This says nothing about the paper's servos, only that their units are not "
                 "the ones assumed here. One ratio is unit-free if Kp and Ki share a unit and the firmware integrates over "
                 "seconds: Ki/Kp = " + ", ".join(f"{_fmt(s.printed_gains.gains.ki / s.printed_gains.gains.kp)} 1/s (`{j}`)"
                                                for j, s in res.servos.items() if s.printed_gains is not None)
                 + ", against " + ", ".join(f"{_fmt(s.selected.gains.ki / s.selected.gains.kp, 3)} 1/s" for s in res.servos.values())
                 + " for the selected gains: the paper's loops are integral-dominated.")
        L.append("")
    for j, v in d["servos"].items():
        pt = v["tuners"]["paper"]
        if pt["meets_spec"]:
            continue
        st = pt["step"]
        L.append(f"**The paper's procedure, automated, on `{j}`** (Kp up to the onset of overshoot: {_fmt(pt['Kp'])}; then the "
                 f"largest Ki without a fluctuation beyond the band: {_fmt(pt['Ki'])}; then the smallest Kd that suppresses what "
                 f"remains: {_fmt(pt['Kd'])}) misses the spec: steady error {_fmt(st['steady_state_error_deg'], 3)}°, "
                 f"{'never settles in the window' if st['settling_time_s'] is None or not math.isfinite(st['settling_time_s']) else 'settles in ' + _fmt(st['settling_time_s']) + ' s'}. "
                 "With friction the P-only loop stalls where static friction balances Kp·e·k_v; the Ki it then allows removes "
                 "that error too slowly, and Kd cannot help. Tuning one gain at a time cannot trade them off.")
        L.append("")
    if other is not None and "tilt" in res.servos and "tilt" in other.servos:
        mine, theirs = res.servos["tilt"], other.servos["tilt"]
        cross = verify(mine.model, mine.load, theirs.selected.gains, mine.selected.spec, f"{other.design} gains")
        w = cross.worst_step
        L.append(f"**Different tilt gains for different assemblies.** The `{other.design}` tilt gains (Kp {_fmt(theirs.selected.gains.kp)}, "
                 f"Ki {_fmt(theirs.selected.gains.ki)}, Kd {_fmt(theirs.selected.gains.kd)}) on the `{res.design}` tilt servo: "
                 f"worst step from {_fmt(math.degrees(w.posture_rad))}° — overshoot {_fmt(math.degrees(w.overshoot_rad), 3)}°, steady error "
                 f"{_fmt(math.degrees(w.steady_state_error_rad), 3)}°, settling {_fmt(w.settling_time_s)} s: "
                 f"{'meets' if cross.meets_spec else 'misses'} the spec. The load inertias differ by "
                 f"{_fmt(mine.load.inertia_kgm2 / theirs.load.inertia_kgm2, 3)}x, the gravity torque by "
                 f"{_fmt(mine.load.gravity_amplitude_Nm / max(theirs.load.gravity_amplitude_Nm, 1e-12), 3)}x; the selected tilt "
                 f"settles in {_fmt(mine.selected.worst_step.settling_time_s, 3)} s here against "
                 f"{_fmt(theirs.selected.worst_step.settling_time_s, 3)} s there.")
        L.append("")
    return ReportPiece("\n".join(L), {f"{stem}_steps.png": res.plot_steps(), f"{stem}_bode.png": res.plot_bode()})


def identify_section(res, figure_name: str) -> ReportPiece:
    d = res.to_dict()
    L = [f"## {res.title}", ""]
    L.append("Synthetic closed-loop step logs from a hidden model (parameters off nominal, `studies/identify_synthetic.toml`), "
             "with encoder jitter and 14-bit quantisation, Coulomb/static friction, small (linear) and large (current-limited) "
             "steps; `headdesign servo identify` fits them with `scipy.optimize.least_squares` on the simulated firmware loop.")
    L.append("")
    L.append(f"![identification](figures/{figure_name})")
    L.append("")
    rows = []
    fit = d["fit"]["determined_by_the_logs"]
    for k, v in d["truth_lumped"].items():
        rows.append([k, _fmt(v), _fmt(fit[k]["value"]), f"{d['relative_errors'][k]:+.2%}", f"{fit[k]['rel_std']:.2%}" if fit[k]["rel_std"] is not None else "–",
                     "checked ±{:.0%}".format(res.tolerance) if k in res.identifiable else ("checked ±½ sample" if k == "dead_time_s" else "weakly determined")])
    L.append(_table(["lumped quantity (SI)", "truth", "identified", "error", "Jacobian rel. std", "test"], rows))
    L.append("")
    L.append(f"Recovered within tolerance: **{'yes' if d['recovered_within_tolerance'] else 'NO'}**. Free: {', '.join(d['fit']['free'])}; "
             f"held at nominal: {', '.join(d['fit']['held_at_nominal'])}. Fit RMS {d['fit']['fit_rms_counts']:.2f} counts, Jacobian "
             f"condition number {d['fit']['jacobian_condition_number']:.3g}; held-out NRMSE "
             + ", ".join(f"{v:.3%}" for v in d["fit"]["validation_nrmse"].values()) + ".")
    L.append("")
    L.append("What position logs determine: the speed per unit duty K = k_v/b, the time constant J/b, the current-limited "
             "acceleration (when the limit engages — large steps, heavy loads) and the dead time to a fraction of a sample. "
             "Torque constant, resistance and inertia are not separable from them, so the individual physical values depend on "
             "the ones held at nominal. The friction deadband τ_c/k_v is only weakly determined: the integrator hides it, the "
             "residual is rough in it (stick-slip, quantisation) and the Jacobian's standard deviation understates the spread; "
             "log the duty or current, or a slow ramp, to pin it down.")
    L.append("")
    return ReportPiece("\n".join(L), {figure_name: res.plot()})


def envelope_section(res, explain: bool = True) -> ReportPiece:
    """Each design of an envelope check: every requirement's worst case against its limit."""
    L = [f"## {res.title}", ""]
    figures = {}
    L.append(f"`headdesign envelope {_display_path(res.path)}`: {res.samples} Monte Carlo samples (seed {res.seed}, uniform within "
             "each ± tolerance, every placed part drawn independently) and the nominal design, over the motion set "
             + ", ".join(f"`{n}` ({m['kind']}, {_fmt(m['duration_s'], 3)} s{', a gaze shift' if m['gaze_shift'] else ''})"
                         for n, m in res.motions.items()) + ". A requirement passes when its worst case does.")
    L.append("")
    for d in res.design_names():
        rows = [r for r in res.results if r.design == d]
        ok = all(r.status != "fail" for r in rows)
        L.append(f"**{d}: {'all requirements pass' if ok else 'FAILS ' + ', '.join(f'`{r.id}`' for r in rows if r.status == 'fail')}.**")
        L.append("")
        table = []
        for r in rows:
            if r.status == "skipped":
                table.append([f"`{r.id}`", "–", "–", f"{_fmt(r.limit * r.scale)} {r.unit}", "–", "–", f"not evaluated ({r.reason.split(': ', 1)[-1]})"])
                continue
            table.append([f"`{r.id}`", f"{_fmt(r.nominal * r.scale)} {r.unit}", f"{_fmt(r.worst * r.scale)} {r.unit}",
                          f"{_fmt(r.limit * r.scale)} {r.unit}", f"{r.margin:.1%}", f"{r.pass_fraction:.1%}", r.status])
        L.append(_table(["requirement", "nominal", "worst", "limit", "margin", "samples passing", "result"], table))
        L.append("")
        if d in res.gains_from:
            where, _, how = res.gains_from[d].partition(" (")
            L.append(f"Settling time and steady-state error of the gains in `{where}` ({how}.")
            L.append("")
        wp = res.worst_postures.get(d)
        if wp:
            L.append("Worst holding posture (nominal): " + ", ".join(f"{j} {_fmt(v, 3)}°" for j, v in wp.items()) + ".")
            L.append("")
        mt = res.motion_tables.get(d)
        if mt and any("optimal_gaze" == res.motions.get(n, {}).get("kind") for n in res.motions):
            L.extend(_motion_table_lines(d, mt, res.motions))
        gb = res.gaze_budgets.get(d)
        if gb:
            L.extend(_gaze_budget_lines(d, gb))
            figures[f"gaze_budget_{d}.png"] = _gaze_budget_figure(d, gb)
    if not explain:
        return ReportPiece("\n".join(L), figures)
    L.append("How the values are computed (decided here, the paper says nothing on it): the servo torque is the load's "
             "inverse dynamics (Pinocchio, through the joint-torque regressor) plus the servo's own rotor inertia reflected "
             "through its gear (N²·J_rotor·q̈), viscous and Coulomb friction, from the servo model file. The torque-speed line "
             "is the motor model's, k_v(1 ∓ |ω|/ω₀) for motoring/braking, capped by the current limit. Holding power is "
             "I²R with I = τ/(η·N·K_t) at the worst posture of a grid over the joint ranges; static friction, which could "
             "hold part of the load for free, is ignored (conservative). Electrical energy integrates the positive part of "
             "I²R + K_t·N·ω·I: the supply takes no braking energy back. Assembly offsets move parts on their links, not "
             "the joints. Settling time and steady-state error come from the gains the envelope file names for the design — the "
             "tuning JSON the team ships (`headdesign tune --json`, evaluated as shipped; a test checks the BBCPD's equals what "
             "`studies/pid.toml` selects) or a PID study tuned in the run — simulated against each sample's load (J from CRBA, gravity A·sin(θ+φ)) for the nominal and the first "
             "`step_samples` samples.")
    L.append("")
    return ReportPiece("\n".join(L), figures)


_SOURCE_NAMES = {"camera_rotation": "camera rotation on its pose module", "camera_offset": "optical centre off its frame",
                 "servo_zero": "servo zeros", "servo_static": "servos' static error (simulated, shipped gains)",
                 "matching": "matching and sensor noise only (an ideal rig)"}


def _motion_table_lines(d, mt, motions) -> list:
    """Each motion's peak torque and energy on the nominal design: the optimal gaze shifts
    (seed 002) beside the straight-line joint-space saccades."""
    joints = list(next(iter(mt.values()))["peak_torque_Nm"])
    rows = []
    for name, m in mt.items():
        kind = motions.get(name, {}).get("kind", "optimal_gaze (not in the motion set)")
        rows.append([f"`{name}`", kind, _fmt(m["duration_s"], 3)] + [_fmt(m["peak_torque_Nm"][j], 3) for j in joints]
                    + [_fmt(m["energy_J"], 3)])
    L = [f"Motions of the nominal {d} (inverse dynamics, Pinocchio): peak |torque| per joint and the mechanical energy the servos "
         "put in, ∫ Σ|τ·q̇| dt. The optimal gaze shift is seed 002's minimum-energy binocular shift, its fixation-point path aimed "
         "at by both cameras exactly through the model's kinematics, at the file's duration and at the human main sequence "
         "(2.2 ms/deg + 21 ms, Carpenter 1988).", ""]
    L.append(_table(["motion", "kind", "duration (s)"] + [f"peak {j} (N·m)" for j in joints] + ["energy (J)"], rows))
    L.append("")
    return L


def _gaze_budget_lines(d, gb) -> list:
    t = gb["tolerances"]
    v = np.degrees(gb["gaze_error_rad"])
    L = [f"Gaze-error budget of {d} (`gaze_error`): the nominal rig and {len(v) - 1} Monte Carlo samples of ±"
         f"{_fmt(t['camera_rotation_deg'])}° camera rotation, ±{_fmt(t['camera_offset_mm'])} mm optical-centre offset and "
         f"±{_fmt(t['servo_zero_deg'])}° servo zeros, {'calibrated (Sec. 4) before' if gb['calibrated'] else 'as assembled (no calibration)'}"
         f", each with {len(gb['E_g_px'][0])} gazes at random scenes through the servo simulation: worst "
         f"{_fmt(float(np.max(v)), 3)}° (E_g up to {_fmt(max(max(e) for e in gb['E_g_px'] if e), 3)} px), median "
         f"{_fmt(float(np.median(v)), 3)}°.", ""]
    if gb.get("ablation"):
        rows = []
        for src, by in gb["ablation"].items():
            px = gb["ablation_E_g_px"][src]
            rows.append([_SOURCE_NAMES.get(src, src),
                         f"{_fmt(float(np.degrees(np.max(by['false']))), 3)}° / {_fmt(float(np.mean(px['false'])), 3)} px",
                         f"{_fmt(float(np.degrees(np.max(by['true']))), 3)}° / {_fmt(float(np.mean(px['true'])), 3)} px"])
        worst = max(gb["ablation"], key=lambda k: max(gb["ablation"][k]["false"]))
        worst_cal = max(gb["ablation"], key=lambda k: max(gb["ablation"][k]["true"]))
        L.append(_table(["error source alone (at its full tolerance)", "not calibrated: worst angle / mean E_g",
                         "calibrated: worst angle / mean E_g"], rows))
        L.append("")
        L.append(f"Dominant source: **{_SOURCE_NAMES.get(worst, worst)}** before calibration; after it, "
                 f"**{_SOURCE_NAMES.get(worst_cal, worst_cal)}**. Every row also carries the matching error (the controller "
                 "finds the point in the images), and the servos' static error is in every row that names it only.")
        L.append("")
    L.append(f"![gaze budget](figures/gaze_budget_{d}.png)")
    L.append("")
    return L


def _gaze_budget_figure(d, gb):
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 3.2))
    px = [e for row in gb["E_g_px"] for e in row]
    ax.hist(px, bins=20, color="C0")
    ax.set_xlabel("E_g (px), every gaze of every sample")
    ax.set_ylabel("gazes")
    ax.set_title(f"{d}: gaze error, {'calibrated' if gb['calibrated'] else 'not calibrated'}")
    fig.tight_layout()
    return fig


def sweep_section(res, study) -> ReportPiece:
    """A design-space sweep: feasible fractions, the frontier, what was skipped."""
    c = res.columns
    L = [f"## {res.title}", ""]
    axes = ", ".join(f"`{a.path}` ({len(a.values)} values, {_fmt(min(a.values))} to {_fmt(max(a.values))}"
                     f"{', inertial: batched' if a.inertial else ', kinematic: a variant each'})" for a in study.axes)
    L.append(f"`headdesign sweep {_display_path(res.path)}`: {res.n_points} design points over {axes}; "
             f"{res.variants} kinematic variants, each one regressor of {res.regressor_shape[0]} rows × {res.regressor_shape[1]} "
             f"non-zero parameter columns (rank {res.regressor_shape[2]}: the base parameters this motion can see), multiplied by the "
             f"inertial parameters of all its points at once. Each point is held "
             f"to the requirements {', '.join(f'`{r.name}`' for r in study.requirements)} under each servo choice. "
             f"Table: [`data/{study.table}`](data/{study.table}) (one row per point and servo).")
    L.append("")
    L.append(f"![{res.title}](figures/{study.figure})")
    L.append("")
    ok = c["status"] == "ok"
    rows = []
    for s in res.servos:
        sel = ok & (c["servo"] == s)
        feas = sel & c["feasible"].astype(bool)
        D = c["com_distance_m.tilt"]
        m = c["load_mass_kg.tilt"]
        small_D = feas & (D <= 0.01)
        rows.append([f"`{s}`", f"{np.mean(c['feasible'][sel]):.1%}", f"{_fmt(D[feas].max() * 1e3) if feas.any() else '–'} mm",
                     f"{_fmt(m[small_D].max()) if small_D.any() else '–'} kg",
                     f"{_fmt(m[feas & (D >= 0.1)].max()) + ' kg' if (feas & (D >= 0.1)).any() else 'none'}"])
    L.append(_table(["servo", "feasible points", "largest feasible D", "heaviest feasible load at D ≤ 10 mm",
                     "heaviest feasible load at D ≥ 100 mm"], rows))
    L.append("")
    sk = res.skipped_by_field()
    if sk:
        L.append(f"{len(res.skipped)} points are not physical and were skipped (listed in the table's `status` column): "
                 + "; ".join(f"{n} for `{f}` (e.g. {why.split(': ', 1)[-1]})" for f, (n, why) in sk.items()) + ".")
        L.append("")
    return ReportPiece("\n".join(L), {study.figure: res.plot()}, {f"data/{study.table}": res.to_csv()})


def _decade(x: float) -> str:
    """The power of ten just above x (an agreement shown as a bound: its last digits are the
    optimizer's round-off, which another library version moves)."""
    return f"1e{math.floor(math.log10(x)) + 1:d}" if x > 0 else "1e-16"


def optimal_gaze_section(res) -> ReportPiece:
    """Minimum-energy binocular gaze shifts and the pyramid lookup table (``kind = "optimal_gaze"``)."""
    from .optimal_gaze.study import plot_error_map, plot_shifts, plot_torsion

    d = res.to_dict()
    st, lut = res.study, d["lut"]
    stem = Path(st.figure).stem
    L = [f"## {st.title}", ""]
    L.append(f"`{_display_path(st.path)}`, after Ghosh & Athukorallage (seed 002). Lengths in eye separations in the paper's "
             "frame (Fig. 2: left eye at the origin, right eye at (0, 1, 0), x up, z forward), time in the unit interval, the "
             "torques T = (left x, y, z, right x, y, z) in that inertial frame for eyes of isotropic inertia 1/4 (the metric "
             "S³ x S³ induces: |ω|² = 4|q̇|², so Mᵀ M = 4 G, Eq. 19). Each shift minimises ∫ ½|T|² dt from rest to rest "
             "(Eq. 21), solved as the boundary-value problem of Pontryagin's principle with scipy's `solve_bvp` in place of "
             "COMSOL, and again by direct transcription (a Legendre polynomial in another chart of LBIN, the cost by Gauss "
             "quadrature, `least_squares`; no costates) as the independent check.")
    L.append("")
    rows = []
    for name, s in d["shifts"].items():
        lut_e = "outside" if s["lut_gaze_error_deg"] is None else _fmt(s["lut_gaze_error_deg"], 3)
        rows.append([name, " → ".join("(" + ", ".join(_fmt(v, 3) for v in p) + ")" for p in (s["C"], s["D"])), f"{s['cost']:.6f}",
                     f"< {_decade(s['independent']['cost_difference'])} / < {_decade(s['independent']['T0_difference'])}",
                     _fmt(s["linearity_error"], 3), _fmt(s["linear_gaze_error_deg"], 3), lut_e])
    L.append(_table(["shift", "C → D", "cost ∫½|T|²", "independent method: |Δcost| / max |ΔT(0)|", "linearity error",
                     "gaze error of T(0)(1−2t) (°)", "lookup gaze error (°)"], rows))
    L.append("")
    for name, s in d["shifts"].items():
        if s["pyramid"] is not None:
            L.append(f"- `{name}`: D lies in the pyramid " + ", ".join("(" + ", ".join(_fmt(v, 3) for v in c) + ")" for c in s["pyramid"])
                     + " with weights " + ", ".join(_fmt(w, 3) for w in s["weights"]) + ".")
    L.append("")
    L.append(f"![shifts](figures/{stem}_shifts.png)")
    L.append("")
    L.append("Panels as Fig. 9-10: angles and rates (BVP solid, the lookup's replay dashed), the fixation point's path, "
             "the torques (BVP solid, Eq. 38 from the table dashed).")
    L.append("")
    conv = lut["convergence"]
    L.append(f"**Lookup table** from C = ({', '.join(_fmt(v, 3) for v in lut['C'])}) over "
             f"({', '.join(_fmt(v, 3) for v in lut['lower'])}) .. ({', '.join(_fmt(v, 3) for v in lut['upper'])}): the gaze "
             f"error at the end of the replayed shift over {lut['error_map_points']} points of the volume, per tile size:")
    L.append("")
    L.append(_table(["tile", "cubes", "max gaze error (°)", "mean (°)", "max |T_int(0) − T(0)| / |T(0)|"],
                    [[_fmt(c["edge"]), str(c["cells"]), _fmt(c["max_gaze_error_deg"], 3), _fmt(c["mean_gaze_error_deg"], 3),
                      _fmt(c["max_T0_error_rel"], 3)] for c in conv]))
    L.append("")
    L.append(f"The interpolated initial torque converges as the tile squared (Eq. 37 is linear interpolation); the gaze error "
             f"also carries the linear history's own, which no table removes: Eq. 38 with each point's exact T(0) misses by up to "
             f"{_fmt(lut['linear_floor_max_gaze_error_deg'], 3)}°. Speed, one lookup (pyramid, weights, torque) against one BVP: "
             "`python benchmarks/optimal_gaze.py` measures both side by side (a wall-clock figure, not a report number; the "
             "JSON's `lut.lookup_s`, `bvp_s` and `speedup` are a run's own).")
    L.append("")
    L.append(f"![error map](figures/{stem}_error_map.png)")
    L.append("")
    L.append("What was decided where the paper is ambiguous (each tested in `tests/test_optimal_gaze.py`):")
    L.append("")
    L.append("- **The paper's chart is singular for level gaze.** With Θ = (θL, φL, θR) and φR from coplanarity (Eq. 13), "
             "a gaze level with the eyes (θL = θR = 0) leaves φR free: Eq. 10 reads 0 = 0. The paper's examples all look up "
             "(x > 0); the second chart (β, the gaze plane's tilt about the eyes' axis, and γL, γR, each gaze's angle in it) is "
             "regular there, and the two charts' solutions agree.")
    L.append("- **Eq. 13 is an arctan of a ratio**: the branch taken is the one where both eyes look forward, "
             "(sin φR, cos φR) ∝ (sin θL sin φL, sin θR cos φL).")
    L.append("- **Pyramids on a face.** Theorem 1 needs distinct offsets; on a shared face the first pyramid of Array II whose "
             "ordering holds is taken, which is the paper's pyramid for Example 3.")
    L.append("- **'These graphs are straight lines'** (Sec. 5-6): close, not exact; the table's linearity error is "
             "max_t |T(t) − T(0)(1−2t)| / max_t |T(t)| and the gaze error that the straight line costs is replayed through Eq. 30.")
    L.append("")
    g = d["gimbals"]
    L.append("### Gimbals and the torque transformer (Sec. 7-8)")
    L.append("")
    L.append("Eq. 46-47 (the free eye in Tait-Bryan angles) and Eq. 58 (the pan-tilt) agree with Pinocchio's forward dynamics "
             "(`pin.aba`) on generated URDFs of the same gimbals with the same inertia (¼, isotropic), over random states and "
             "torques, to 1e-9 rad/s² (a check of the equations, not of this run: `tests/test_optimal_gaze.py`).")
    L.append("")
    L.append("What the paper printed wrong, decided from its own consistent equations:")
    L.append("")
    L.append("- **Eq. 43** repeats sin φ2/2 for sin φ3/2 in its first component, cos φ2/2 for cos φ3/2 in its second, and carries "
             "an extra cos φ2/2 in its third. Eq. 53 and Eq. 49 agree on q = q_y(φ1)·q_x(φ2)·q_z(φ3); that product is used.")
    L.append("- **M_FG** as printed, [[0, 1], [1, 0], [0, 0]], is the pan-tilt's M at φ1 = 0 only: the inner axis turns with "
             "the outer joint, (cos φ1, 0, −sin φ1). So τ_φ2 = cos φ1·T_x − sin φ1·T_z, not T_x (Eq. 61). The metric is ¼·I "
             "either way, so Eq. 58 stands. The transformer (Eq. 64) gives the joints' torques, which the paper's T_FG = (T2, T1) "
             "equals only at φ1 = 0.")
    L.append("- **'Pan' and 'tilt'.** In Fig. 2's frame (x up) the outer axis y is the line between the eyes. The paper's "
             "pan-tilt is therefore physically the Helmholtz order (interocular axis outer): the BBCPD's order, common tilt "
             "outer, each pan inner.")
    fe = g["free_eyes"]
    worst = max(v[e]["optimal_torque"]["final_gaze_deviation_deg"] for v in fe.values() for e in ("left", "right"))
    tors = max(v[e]["optimal_torque"]["max_torsion_deg"] for v in fe.values() for e in ("left", "right"))
    follow = max(v[e]["with_reactions"]["max_gaze_deviation_deg"] for v in fe.values() for e in ("left", "right"))
    L.append(f"- **Example 6's claim**, that an eye driven alone on SO(3) by its part of the LBIN optimal torque follows the "
             f"LBIN gaze exactly and stays on LIST, is only close. Over this study's shifts the free eye ends up to "
             f"{_fmt(worst, 3)}° off the LBIN gaze and leaves Listing's law by up to {_fmt(tors, 2)}°. The same eye driven by the "
             f"whole torque the constrained motion needs, coplanarity's reactions included, follows to {_fmt(follow, 2)}°. The "
             "gap is the reaction torque of binocular coplanarity, which couples the eyes. Listing's law alone (a great sphere "
             "of S³, totally geodesic) needs no reaction.")
    fx = g["false_torsion_max_deg"]
    L.append(f"- **False torsion.** A roll-free gimbal cannot follow Listing's law. Over gazes within ±{_fmt(g['false_torsion_range_deg'])}° "
             f"its camera rolls against Listing's orientation by up to {_fmt(fx['fick'], 3)}° (Fick order: vertical axis "
             f"outer) or {_fmt(fx['helmholtz'], 3)}° (Helmholtz order, the BBCPD's). The image turns by this much where a human "
             "eye's would not.")
    L.append("")
    L.append(f"![torsion](figures/{stem}_torsion.png)")
    L.append("")
    return ReportPiece("\n".join(L), {f"{stem}_shifts.png": plot_shifts(res), f"{stem}_error_map.png": plot_error_map(res),
                                      f"{stem}_torsion.png": plot_torsion(res)})


def image_calibration_section(res) -> ReportPiece:
    """A head calibrated from its images (``kind = "calibration_images"``)."""
    from .gaze.images import plot_image_calibration

    d = res.to_dict()
    man, cal = res.manifest, d["calibration"]
    L = [f"## Calibration from images: {man.title}", ""]
    L.append(f"`{_display_path(man.path)}`: design `{d['design']}`, {len(man.pose)} pose images and {len(man.zero)} ring images "
             f"({cal['zero_images']['used']} with the camera's own ring found), through the same Sec. 4 estimates as the virtual "
             "rig. The adjustment is what to turn and move each pose module by (the ZYX angles of the estimate's inverse, the "
             "negated offset, in the modules' 0.01° and 0.01 mm steps).")
    L.append("")
    rows = [[s, " / ".join(f"{x:.3f}" for x in cal[s]["rotation_deg"]), " / ".join(f"{x:.2f}" for x in cal[s]["offset_mm"]),
             " / ".join(f"{x:.2f}" for x in cal[s]["adjustment"]["rotation_deg"]),
             " / ".join(f"{x:.2f}" for x in cal[s]["adjustment"]["offset_mm"]), f"{cal[s]['reprojection_rms_px']:.2f}"] for s in ("left", "right")]
    L.append(_table(["camera", "θx/θy/θz (°)", "l_x/l_y/l_z (mm)", "adjust by (°)", "move by (mm)", "reprojection RMS (px)"], rows))
    L.append("")
    L.append("Servo zeros: " + ", ".join(f"{j} {v['estimated']:.3f}°" for j, v in cal["servo_zero_deg"].items()) + ".")
    name = f"{man.path.stem}_images.png"
    L += ["", f"![images](figures/{name})", ""]
    return ReportPiece("\n".join(L), {name: plot_image_calibration(res)})


def gaze_section(res) -> ReportPiece:
    """The virtual rig: calibration, matching, gaze (``kind = "gaze"``)."""
    from .gaze.study import plot_errors, plot_views

    d = res.to_dict()
    st = res.study
    cal, m, gz, sc = d["calibration"], d["matching"], d["gaze"], d["scenes"]
    stem = Path(st.figure).stem
    L = [f"## {st.title}", ""]
    L.append(f"`{_display_path(st.path)}`: design `{d['design']}` built with the `[errors]` of the study file (the paper's Table 1 "
             "camera errors and its Sec. 6.2.2 servo zeros), its cameras placed by Pinocchio at the URDF's optical frames, the "
             f"paper's pinhole ({st.intrinsics.width_px} x {st.intrinsics.height_px}, f = {_fmt(st.intrinsics.fx_px)} px, "
             f"principal point ({_fmt(st.intrinsics.cx_px)}, {_fmt(st.intrinsics.cy_px)})), sensor noise σ = {_fmt(st.noise_std)} grey "
             "levels. Every image is rendered by homography (`cv2.warpPerspective`, composited by depth); the joints reach what the "
             f"servo simulation with the shipped gains (`{_display_path(st.gains)}`) leaves them at, so the servos' static error is in "
             "every view. The right camera hangs upside down on the BBCPD: its images are delivered turned by 180°.")
    L.append("")
    L.append(f"![views](figures/{stem}_views.png)")
    L.append("")
    L.append("### Calibration (Sec. 4)")
    L.append("")
    rows = []
    for s in ("left", "right"):
        c = cal[s]
        rows.append([s, " / ".join(_fmt(x, 3) for x in c["injected_rotation_deg"]), " / ".join(_fmt(x, 3) for x in c["rotation_deg"]),
                     " / ".join(_fmt(x, 2) for x in c["residual_rotation_deg"]), " / ".join(_fmt(x, 3) for x in c["injected_offset_mm"]),
                     " / ".join(_fmt(x, 3) for x in c["offset_mm"]), " / ".join(_fmt(x, 2) for x in c["residual_offset_mm"])])
    L.append(_table(["camera", "injected θx/θy/θz (°)", "calibrated (°)", "left after adjustment (°)", "injected l_x/l_y/l_z (mm)",
                     "calibrated (mm)", "left after adjustment (mm)"], rows))
    L.append("")
    rows = [[j, _fmt(v["injected"], 4), _fmt(v["estimated"], 4), _fmt(v["estimated"] - v["injected"], 2), _fmt(v["eq13"], 4)]
            for j, v in cal["servo_zero_deg"].items()]
    L.append(_table(["servo", "injected zero (°)", "calibrated, exact (°)", "error (°)", "Eq. 13 (°)"], rows))
    L.append("")
    L.append(f"E_t (Eq. 17) over the six rotation groups: max {_fmt(max(max(v) for v in cal['E_t_deg'].values()), 3)}° after "
             f"adjustment, {_fmt(max(max(v) for v in cal['E_t_before_adjustment_deg'].values()), 3)}° before (the paper: under "
             f"0.05°). Rotating-zeroing (Table 2's analogue): E_l mean {_fmt(np.mean(cal['E_l_px']), 2)} px "
             f"(max {_fmt(max(cal['E_l_px']), 2)}), E_r mean {_fmt(np.mean(cal['E_r_px']), 2)} px (max {_fmt(max(cal['E_r_px']), 2)}) "
             "— the paper: both under 1 px on average.")
    L.append("")
    L.append(f"The zeros are solved through the design's kinematics with the cameras as adjusted, and with the rings seen at "
             f"the ideal initial position (Eq. 13's p_c) in the same solve, each camera's optical centre across its axis an "
             f"unknown beside them: a ring {_fmt(cal['ring_distance_m'], 2)} m ahead cannot tell a pan's zero from an optical centre "
             f"beside its axis (0.1 mm there is {_fmt(math.degrees(math.atan(1e-4 / cal['ring_distance_m'])), 3)}°), so through the "
             "design alone the zeros would inherit what the adjustment left of the offsets (the table above); with p_c they rest "
             "on the difference of the two views, as Eq. 13's Δ does. Across the axes the solve puts the optical centres at "
             + ", ".join(f"{s} {' / '.join(_fmt(v, 2) for v in cal['zero_centre_offset_mm'][s])} mm" for s in ("left", "right"))
             + " (what the adjustment left, with the residual rotation's look-alike).")
    L.append("")
    L.append("**The hardware route** (`headdesign gaze STUDY.toml --save-images DIR`, then `headdesign gaze DIR/manifest.toml`: "
             "the code a real head's images go through) is not run here: writing and re-reading this rig's images proves the file "
             "route, not the head, and `tests/test_gaze_images.py` checks it on random rigs (rotations within 0.05°, offsets "
             "within 0.5 mm). There all pose images are taken before any adjustment, and the adjustment printed is the rotation "
             "that undoes the estimate (Rz·Ry·Rx of its angles is the estimate's inverse): the paper's 'negated parameters' are "
             "that inverse only to first order, 0.16° off for 3° about two axes.")
    L.append("")
    L.append(f"![errors](figures/{stem}_errors.png)")
    L.append("")
    L.append("What was decided where the paper is garbled or approximate (each tested in `tests/test_gaze_*.py`):")
    L.append("")
    L.append("- **Order.** A camera's yaw on its pose module and its pan servo's zero are one rotation about the pan axis, and at "
             "zero pan its pitch and the tilt servo's zero are one too: nothing in an image tells them apart. The camera poses are "
             "therefore calibrated with the head at its ideal initial position (q = 0, brought there by other means, as the paper "
             "does before its Table 1), the zeros after (Sec. 4.2 finds p_c there).")
    L.append("- **Rotation (Eq. 4-6).** R from the homography of the normalised corners (Eq. 5, all corners, least squares) and "
             "the nearest rotation (SVD); then, with the views of the translation step, a joint least squares over every corner of "
             "every view (the residual rotation, the offset, the board's position): one view of a small board pins its tilt poorly.")
    L.append("- **Translation (Eq. 7-12).** Eq. 9 as printed loses the sign of M (sin α = √(M²/(M²+1))): with it the offset "
             "comes out right only where M > 0, and the distance L0 is wrong elsewhere (`tests/test_gaze_truths.py` measures "
             "T_c0^c1 with `cv2.solvePnP` in all four quadrants). Eq. 9-12 also solve one "
             "rotation about one axis for a camera already parallel to the base. Used instead: the exact linear relation "
             "R_board·C_k + p_board = F(q_k) + R_f(q_k)·o for every view k (camera centre C_k from the board, the frame F, R_f by "
             "forward kinematics), all pan and tilt views at once.")
    L.append("- **Zeros (Eq. 13).** γ = arctan|Δ/f| is exact only on the principal row or column for a camera turning about its "
             "optical centre; the zeros are solved exactly through the rig's kinematics, Eq. 13 is shown beside. The solve takes "
             "the rings seen from the servos' zero and at the initial position (Eq. 13's p_c, which the paper uses too), with the "
             "three zeros and each camera's optical centre across its axis as unknowns: a ring 0.25 m ahead cannot tell a pan's "
             "zero from an optical centre 0.1 mm beside its axis (0.023°), and what the pose adjustment left of the offsets is its "
             "own, unknown error. A ring's centre is the eigenvector of Q₁⁻¹Q₂ for the ellipses of its outer and inner edges (the image of "
             "the centre of two concentric circles): the centroid of its pixels, or an ellipse's centre, is off by about 2 px at 16°.")
    L.append("- **E_t (Eq. 17).** As printed, |(φ_i0 − φ_j0) − (φ_i1 − φ_j1)| with φ the angle to the optical axis is not zero for "
             "a camera turning about its optical centre; the invariant meant is the angle between the two corners' rays, used here.")
    L.append("- **Eq. 16** is a small-angle form: for this gimbal the exact increments are tilt = −arctan(Δy/f) and "
             "pan = −arctan(Δx/√(f²+Δy²)) (Eq. 16's tilt is exact, its pan is not); the controller here triangulates the point with "
             "the stereo pair and solves the three joint angles through the kinematics. Eq. 19 prints p_gr as 'in the left image': "
             "it is the right's.")
    L.append("")
    L.append("### Interest points and matching (Sec. 5.2, 6.2.3)")
    L.append("")
    L.append(f"Frequency-tuned saliency (Eq. 15) on the left image; Algorithm 1's band search by mean square error (its "
             f"'maximum S' is the minimum MSE), refined to sub-pixel by a paraboloid. HPatches cannot be fetched here, so pairs are "
             f"scikit-image's shipped images warped by known homographies of a camera orbiting the plane ({m['all_pairs']['pairs']} "
             f"pairs, template {m['template_px']} px, whole-image search): up to {_fmt(m['viewpoints_up_to_deg'])}° E_m mean "
             f"{_fmt(m['mean_E_m_px'], 3)} px, max {_fmt(m['max_E_m_px'], 3)} px; {m['all_pairs']['correct']} of "
             f"{m['all_pairs']['pairs']} pairs within the paper's 3 px. Where matching breaks down (first viewpoint over 3 px): "
             + ", ".join(f"{k} {_fmt(v) + '°' if v is not None else 'never in range'}" for k, v in m["breakdown_deg"].items()) + ".")
    L.append("")
    L.append("### Cooperative gaze (Sec. 5.3, 6.2.4)")
    L.append("")
    rows = [["Eq. 16, one move (the paper's)", _fmt(gz["eq16"]["mean_E_g_px"], 3), _fmt(gz["eq16"]["max_E_g_px"], 3)],
            ["exact, triangulated, one move", _fmt(gz["exact"]["mean_E_g_px"], 3), _fmt(gz["exact"]["max_E_g_px"], 3)],
            ["exact, closed loop", _fmt(gz["closed_loop"]["mean_E_g_px"], 3), _fmt(gz["closed_loop"]["max_E_g_px"], 3)],
            ["exact, closed loop, rig not calibrated", _fmt(gz["uncalibrated_closed_loop"]["mean_E_g_px"], 3),
             _fmt(gz["uncalibrated_closed_loop"]["max_E_g_px"], 3)],
            [f"{sc['scenes']} random scenes, one move", _fmt(sc["one_shot"]["mean_E_g_px"], 3), _fmt(sc["one_shot"]["max_E_g_px"], 3)],
            [f"{sc['scenes']} random scenes, closed loop (mean {_fmt(sc['closed_loop']['mean_iterations'], 3)} moves)",
             _fmt(sc["closed_loop"]["mean_E_g_px"], 3), _fmt(sc["closed_loop"]["max_E_g_px"], 3)]]
    L.append(_table([f"E_g (Eq. 19), {gz['trials']} trials", "mean (px)", "max (px)"], rows))
    L.append("")
    L.append(f"The paper's headline, a mean E_g under 3 px over its six trials (here {gz['trials']}, `gaze.trials`): **{'met' if res.meets_paper else 'NOT met'}** "
             f"({_fmt(gz['mean_E_g_px'], 3)} px with the exact angles). The closed loop re-detects the point in the left image by its first "
             "template, warped by the rotation since (K·R·K⁻¹), refined by ECC, and in the right image by Algorithm 1 from there; "
             "it corrects with the depth-free exact increments, and stops once the re-detected point is within 1 px of both "
             "principal points, or when the warped and the plain template disagree by over 1.5 px (a re-detection not to be "
             "trusted). On a calibrated rig the one move is already there and the loop rarely moves again: the re-detection's "
             "own error (a few tenths of a pixel) is what further moves would chase. Uncalibrated, the two cameras' different "
             "pitch errors cannot both be nulled by the one tilt: the vertical disparity stays. Scenes are single textured planes "
             "filling the view: on an occluding edge the template matches the nearer surface, whose depth is not the centre "
             "pixel's, and the truth E_g is measured against would not be the point the gaze can find.")
    L.append("")
    return ReportPiece("\n".join(L), {f"{stem}_views.png": plot_views(res), f"{stem}_errors.png": plot_errors(res)})


def load_studies(studies_dir: str | Path) -> list:
    """Load and validate every study file in ``studies_dir`` (``*.toml``); at least one."""
    files = sorted(Path(studies_dir).glob("*.toml"))
    if not files:
        raise StudyError(None, "--studies", f"{studies_dir}: no study files (*.toml) in this folder")
    return [load_study(f) for f in files]


def run_loaded_studies(studies, progress=None) -> list:
    """Run loaded studies in order; returns a list of (study, result)."""
    results = []
    for s in studies:
        if progress:
            progress(f"running {s.path}")
        results.append((s, run_study(s, progress)))
    return results


def run_studies(studies_dir: str | Path = "studies", progress=None):
    """Load every study in ``studies_dir`` (all validated first), then run them.

    Returns:
        list of (study, result).
    """
    return run_loaded_studies(load_studies(studies_dir), progress)


def write_report(results, design_files, out_dir: str | Path = "report") -> Path:
    """Write ``out_dir/README.md`` and its figures from computed results (all or nothing)."""
    outputs = Outputs()
    readme = stage_report(results, design_files, out_dir, outputs)
    outputs.commit()
    return readme


def stage_report(results, design_files, out_dir: str | Path, outputs: Outputs) -> Path:
    """Render the report (``out_dir/README.md``, its figures and data) into ``outputs``;
    returns the README's path. Nothing is written until ``outputs`` is committed."""
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    pieces = [design_section(design_files)]
    pids = [r for s, r in results if isinstance(s, PidStudy)]
    explained = False
    for s, r in results:
        if isinstance(s, Fig12Study):
            pieces.insert(0, fig12_section(r, s.figure))
        elif isinstance(s, PidStudy):
            others = [o for o in pids if o is not r and o.principle != r.principle]
            pieces.append(pid_section(r, s.figure, others[0] if others else None))
        elif isinstance(s, IdentifyStudy):
            pieces.append(identify_section(r, s.figure))
        elif isinstance(s, EnvelopeStudy):
            pieces.append(envelope_section(r, explain=not explained))
            explained = True
        elif isinstance(s, SweepStudy):
            pieces.append(sweep_section(r, s))
        elif isinstance(s, GazeStudy):
            pieces.append(gaze_section(r))
        elif isinstance(s, ImageManifest):
            pieces.append(image_calibration_section(r))
        elif isinstance(s, OptimalGazeStudy):
            pieces.append(optimal_gaze_section(r))
        else:
            pieces.append(torque_section(r, s.figure))
    head = [
        "# headdesign design-study report",
        "",
        f"Generated by `headdesign run` (headdesign {__version__}) from `studies/`; do not edit by hand. "
        "Every number below is computed in that run or names its source. SI units inside; the paper's "
        "N·mm and degrees are converted at the edges and labelled.",
        "",
        "Contents: " + ", ".join(p.markdown.splitlines()[0].lstrip("# ") for p in pieces) + ".",
        "",
    ]
    text = "\n".join(head) + "\n" + "\n".join(p.markdown for p in pieces) + "\n"
    for p in pieces:
        for name, fig in p.figures.items():
            outputs.add_figure(out_dir / "figures" / name, fig)
            plt.close(fig)
        for name, body in (p.files or {}).items():
            outputs.add_text(out_dir / name, body)
    return outputs.add_text(out_dir / "README.md", text)
