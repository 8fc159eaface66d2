"""The report's sections of the checks stage: the Fig. 12 reproduction, the design envelope and the sweep."""

from __future__ import annotations

import math


import numpy as np

from .._markdown import ReportPiece, display_path, fmt, table
from .._stats import coverage_of_max, mean_interval, proportion_interval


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
            rows.append([name, f"{a}°", fmt(paper * 1e3 if paper is not None else None), fmt(tau * 1e3), f"{err:+.2e}" if err is not None else "–"])
    L.append(table(["design", "angle", "paper (N·mm)", "model (N·mm)", "relative error"], rows))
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
    rows = [[p["label"], f"`{p['path']}`", p["design"], fmt(p["start"]), f"[{fmt(p['lower'])}, {fmt(p['upper'])}]", fmt(p["value"], 5), fmt(p["shipped"], 5)]
            for p in d["fit"]["parameters"]]
    L.append(table(["parameter", "field", "design", "start", "bounds", "fitted", "in the shipped design files"], rows))
    L.append("")
    L.append("### The tilt load (Fig. 4, Eq. 1)")
    L.append("")
    rows = []
    for name, v in d["designs"].items():
        rows.append([name, v["assembly"], fmt(v["mass_kg"]), fmt(v["D_m"] * 1e3), fmt(v["com_height_m"] * 1e3), fmt(v[f"J_{j}_kgm2"]), fmt(v["Jc_kgm2"]),
                     fmt(v["m_up_kg"]), fmt(v["m_down_kg"]), fmt(v["r_up_m"] * 1e3), fmt(v["r_down_m"] * 1e3),
                     fmt(v[j]["peak_Nm"] * 1e3), fmt(v[j]["rms_Nm"] * 1e3), fmt(v[j]["energy_J"])])
    L.append(table(["design", "assembly", "m (kg)", "D (mm)", "CoM height (mm)", "J (kg·m²)", "J_c (kg·m²)", "m_u (kg)", "m_d (kg)",
                     "r_u (mm)", "r_d (mm)", "peak (N·mm)", "RMS (N·mm)", "work (J)"], rows))
    L.append("")
    L.append(f"J is the CRBA mass-matrix entry of `{j}`; m, D and J_c (about the parallel axis through the CoM) from "
             "Pinocchio's subtree inertia, so Eq. 1, J = J_c + m·D², is a check (tests); m_u, m_d, r_u, r_d by cutting the "
             "design's solids with the horizontal plane through the axis, and m_u·r_u − m_d·r_d = m·(CoM height).")
    L.append("")
    L.append("Component mass properties the fitted designs assume (the shared catalogue):")
    L.append("")
    L.append(table(["component", "mass (kg)", "size (m)", "inertia from", "source"],
                    [[f"`{k}`", fmt(c["mass_kg"]), " × ".join(fmt(x, 3) for x in c["size_m"]),
                      f"uniform solid, ρ ≤ {fmt(c['density_kg_m3'])} kg/m³" if c["density_kg_m3"] else "explicit tensor", c["source"]]
                     for k, c in d["assumed_components"].items()]))
    L.append("")
    L.append("### Reduction")
    L.append("")
    rows = [[f"{a}°", f"{d['paper_reduction'][a]:.1%}" if a in d["paper_reduction"] else "–", f"{d['reduction'][a]:.1%}"] for a in d["reduction"]]
    L.append(table(["angle", "paper's numbers", "model"], rows))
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
    L.extend(_compared_lines(res))
    return ReportPiece("\n".join(L), {figure_name: res.plot()})


def _compared_lines(res) -> list:
    """The designs run beside the fitted ones (Fig. 12's ``compare``): their torques against the
    fitted design of their principle, the difference split by Eq. 3."""
    L = []
    for name, c in res.compared.items():
        a = c["against"]
        la, lb = c["loads"][name], c["loads"][a]
        D = {n: l["gravity_amplitude_Nm"] / (l["mass_kg"] * 9.81) for n, l in c["loads"].items()}
        L.append(f"**{name} beside {a}** (the same run, {a}'s fitted values, parts' shapes from CAD): the tilt load is "
                 f"{fmt(la['mass_kg'], 4)} kg in both; its CoM sits {fmt(D[name] * 1e3, 4)} mm from the tilt axis at "
                 f"{fmt(math.degrees(la['gravity_phase_rad']), 4)}° (against {fmt(D[a] * 1e3, 4)} mm at "
                 f"{fmt(math.degrees(lb['gravity_phase_rad']), 4)}°) and its inertia about the axis is "
                 f"{fmt(la['inertia_kgm2'], 4)} kg·m² (against {fmt(lb['inertia_kgm2'], 4)}). With the pans at rest the tilt torque is "
                 "exactly τ = J·α + A·sin(θ + φ) (Eq. 3 with the load's own A and φ), so the readouts' difference is the "
                 "inertia part ΔJ·α plus the gravity part; the two explain it to "
                 f"{c['eq3_residual_Nm'] * 1e3:.1e} N·mm.")
        L.append("")
        rows = []
        for key, both in c["readouts_Nm"].items():
            d = both[name] - both[a]
            rows.append([f"{key}°", f"{fmt(both[a] * 1e3, 4)}", f"{fmt(both[name] * 1e3, 4)}", f"{fmt(d * 1e3, 4)}",
                         f"{fmt(c['inertia_part_Nm'][key] * 1e3, 4)}", f"{fmt(c['gravity_part_Nm'][key] * 1e3, 4)}"])
        L.append(table(["tilt angle", f"{a} (N·mm)", f"{name} (N·mm)", "difference (N·mm)", "of it ΔJ·α (N·mm)",
                        "of it gravity (N·mm)"], rows))
        L.append("")
        cl = c.get("clearance", {})
        if cl:
            L.append("Clearance along this run (the collision stage, on each design's own shapes: the CAD parts as meshes): "
                     + "; ".join(f"{n} {fmt(v['min_m'] * 1e3, 4)} mm ({_pair(v['pair'])})" for n, v in cl.items())
                     + f". Usable ranges of {name}, each joint alone from the neutral posture until two parts touch: "
                     + "; ".join(f"{j} {_range_end(u['lower'])} to {_range_end(u['upper'])}" for j, u in cl[name]["usable_ranges"].items())
                     + ".")
            L.append("")
    return L



def envelope_section(res, explain: bool = True) -> ReportPiece:
    """Each design of an envelope check: every requirement's worst case against its limit."""
    L = [f"## {res.title}", ""]
    figures = {}
    L.append(f"`headdesign envelope {display_path(res.path)}`: {res.samples} Monte Carlo samples (seed {res.seed}, uniform within "
             "each ± tolerance, every placed part, or a URDF head's every link with mass, drawn independently) and the nominal design, over the motion set "
             + ", ".join(f"`{n}` ({m['kind']}, {fmt(m['duration_s'], 3)} s{', a gaze shift' if m['gaze_shift'] else ''})"
                         for n, m in res.motions.items()) + ". A requirement passes when its worst case does. What the counts "
             "support, at 95 % confidence: the fraction of builds passing lies in the exact (Clopper-Pearson) interval "
             "shown; and the worst of n samples is at or above the value of at least 0.05^(1/n) of all builds, whatever their "
             "distribution (the largest of n independent draws exceeds the p-quantile with probability 1 − pⁿ): the "
             "'builds the worst bounds' column.")
    L.append("")
    for d in res.design_names():
        rows = [r for r in res.results if r.design == d]
        ok = all(r.status != "fail" for r in rows)
        L.append(f"**{d}: {'all requirements pass' if ok else 'FAILS ' + ', '.join(f'`{r.id}`' for r in rows if r.status == 'fail')}.**")
        L.append("")
        cells = []
        for r in rows:
            if r.status == "skipped":
                cells.append([f"`{r.id}`", "–", "–", f"{fmt(r.limit * r.scale)} {r.unit}", "–", "–", "–",
                              f"not evaluated ({r.reason.split(': ', 1)[-1]})"])
                continue
            lo, hi = proportion_interval(round(r.pass_fraction * r.samples), r.samples)
            cells.append([f"`{r.id}`", f"{fmt(r.nominal * r.scale)} {r.unit}", f"{fmt(r.worst * r.scale)} {r.unit}",
                          f"{fmt(r.limit * r.scale)} {r.unit}", "–" if math.isnan(r.margin) else f"{r.margin:.1%}",
                          f"{r.pass_fraction:.1%} ({lo:.1%}–{hi:.1%})",
                          f"{coverage_of_max(r.samples - 1):.1%}" if r.samples > 1 else "–", r.status])
        L.append(table(["requirement", "nominal", "worst", "limit", "margin", "samples passing (95 % interval)",
                        "builds the worst bounds (95 % conf.)", "result"], cells))
        L.append("")
        if d in res.gains_from:
            where, _, how = res.gains_from[d].partition(" (")
            L.append(f"Settling time and steady-state error of the gains in `{where}` ({how}.")
            L.append("")
        wp = res.worst_postures.get(d)
        if wp:
            L.append("Worst holding posture (nominal): " + ", ".join(f"{j} {fmt(v, 3)}°" for j, v in wp.items()) + ".")
            L.append("")
        mt = res.motion_tables.get(d)
        if mt and any("optimal_gaze" == res.motions.get(n, {}).get("kind") for n in res.motions):
            L.extend(_motion_table_lines(d, mt, res.motions))
        cl = res.clearances.get(d)
        if cl:
            L.extend(_clearance_lines(d, cl))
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
             "`step_samples` samples. Self-collision and clearance (decided here; the paper checks none): every two collision "
             "objects on different bodies are checked except the mating faces of a joint — objects on adjacent bodies that "
             "touch as assembled (the pan servo's body and the pose module on its shaft, the tilt servo and the frame's bar "
             "it drives), which touch by construction; adjacent objects that do not touch are checked (a camera stack can "
             "swing into the frame's side bar), and so are non-adjacent ones that touch at neutral (an interference, not a "
             "mating face). A Monte Carlo sample moves each part on its link by its `assembly_offset_m` draw; a sample's "
             "clearance is computed at the motion samples that a 1-Lipschitz bound (a distance changes by at most the parts' "
             "displacement) cannot rule out — at most 48 spread along a pair whose whole motion stays near the minimum (a gap "
             "the motion does not change) — and refined between samples; on the shipped BBCPD this agrees with coal on every "
             "pair, sample and placement to 2e-5 m (`tests/test_clearance_checks.py`).")
    L.append("")
    return ReportPiece("\n".join(L), figures)


_SOURCE_NAMES = {"camera_rotation": "camera rotation on its pose module", "camera_offset": "optical centre off its frame",
                 "servo_zero": "servo zeros", "servo_static": "servos' static error (simulated, shipped gains)",
                 "matching": "matching and sensor noise only (an ideal rig)"}


def _pair(p) -> str:
    return f"`{p[0]}` / `{p[1]}`"


def _range_end(e) -> str:
    if e["kind"] == "limit":
        return f"{fmt(e['angle_deg'], 4)}° (the joint limit)"
    return f"**{fmt(e['angle_deg'], 4)}°**: {_pair(e['pair'])} touch"


def _clearance_lines(d, cl) -> list:
    """The clearance of a design along the motions, its worst over the placements, and the
    joint ranges usable before two parts touch."""
    ex = cl["pairs_excluded"]
    L = [f"Clearance of {d} (the collision stage: Pinocchio's geometry model of the URDF, coal's signed distances; each motion "
         "sampled so that no joint moves more than 0.1° between samples, the minimum refined between them): "
         f"{cl['pairs_checked']} pairs of parts checked; not checked: "
         + ", ".join(f"{n} ({why})" for why, n in ex.items())
         + ". Nominal closest approach: "
         + (f"{fmt(cl['nominal_min_m'] * 1e3, 4)} mm, {_pair(cl['nominal_pair'])} in `{cl['nominal_motion']}` at "
            f"{fmt(cl['nominal_time_s'], 3)} s" if cl["nominal_min_m"] is not None else "none (no pair)")
         + f"; over the nominal and {cl['monte_carlo_samples']} Monte Carlo placements the worst is "
         f"{fmt(cl['worst_m'] * 1e3, 4)} mm ({_pair(cl['worst_pair'])}). A negative distance is a penetration depth.", ""]
    L.append(table(["motion", "closest approach (nominal)", "pair", "at"],
                   [[f"`{n}`", f"{fmt(m['min_m'] * 1e3, 4)} mm", _pair(m["pair"]), f"{fmt(m['time_s'], 3)} s"]
                    for n, m in cl["per_motion"].items()]))
    L.append("")
    L.append(f"Usable joint ranges of {d}: each joint alone from the neutral posture toward its limits until two parts touch "
             "(the first contact, found without missing a thin part between steps and refined to 1e-6 rad).")
    L.append("")
    L.append(table(["joint", "design range", "usable from", "usable to"],
                   [[j, f"{fmt(math.degrees(u['lower_limit_rad']), 4)}° … {fmt(math.degrees(u['upper_limit_rad']), 4)}°",
                     _range_end(u["lower"]), _range_end(u["upper"])] for j, u in cl["usable_ranges"].items()]))
    L.append("")
    return L


def _motion_table_lines(d, mt, motions) -> list:
    """Each motion's peak torque and energy on the nominal design: the optimal gaze shifts
    (seed 002) beside the straight-line joint-space saccades."""
    joints = list(next(iter(mt.values()))["peak_torque_Nm"])
    rows = []
    for name, m in mt.items():
        kind = motions.get(name, {}).get("kind", "optimal_gaze (not in the motion set)")
        rows.append([f"`{name}`", kind, fmt(m["duration_s"], 3)] + [fmt(m["peak_torque_Nm"][j], 3) for j in joints]
                    + [fmt(m["energy_J"], 3)])
    L = [f"Motions of the nominal {d} (inverse dynamics, Pinocchio): peak |torque| per joint and the mechanical energy the servos "
         "put in, ∫ Σ|τ·q̇| dt. The optimal gaze shift is seed 002's minimum-energy binocular shift, its fixation-point path aimed "
         "at by both cameras exactly through the model's kinematics, at the file's duration and at the human main sequence "
         "(2.2 ms/deg + 21 ms, Carpenter 1988).", ""]
    L.append(table(["motion", "kind", "duration (s)"] + [f"peak {j} (N·m)" for j in joints] + ["energy (J)"], rows))
    L.append("")
    return L


def _gaze_budget_lines(d, gb) -> list:
    t = gb["tolerances"]
    v = np.degrees(gb["gaze_error_rad"])
    px = [e for row in gb["E_g_px"] for e in row]
    mean, half = mean_interval(px)
    L = [f"Gaze-error budget of {d} (`gaze_error`): the nominal rig and {len(v) - 1} Monte Carlo samples of ±"
         f"{fmt(t['camera_rotation_deg'])}° camera rotation, ±{fmt(t['camera_offset_mm'])} mm optical-centre offset and "
         f"±{fmt(t['servo_zero_deg'])}° servo zeros, {'calibrated (Sec. 4) before' if gb['calibrated'] else 'as assembled (no calibration)'}"
         f", each with {'1 gaze at a random scene' if len(gb['E_g_px'][0]) == 1 else str(len(gb['E_g_px'][0])) + ' gazes at random scenes'}"
         " through the servo simulation: worst "
         f"{fmt(float(np.max(v)), 3)}° (E_g up to {fmt(max(max(e) for e in gb['E_g_px'] if e), 3)} px), median "
         f"{fmt(float(np.median(v)), 3)}°; mean E_g {fmt(mean, 3)} ± {fmt(half, 2)} px over the {len(px)} gazes "
         f"(95 % t interval). The worst is at or above the gaze error of at least {coverage_of_max(len(v) - 1):.1%} of all builds "
         f"to these tolerances, with 95 % confidence (the largest of {len(v) - 1} independent builds).", ""]
    if gb.get("ablation"):
        rows = []
        for src, by in gb["ablation"].items():
            px = gb["ablation_E_g_px"][src]
            rows.append([_SOURCE_NAMES.get(src, src),
                         f"{fmt(float(np.degrees(np.max(by['false']))), 3)}° / {fmt(float(np.mean(px['false'])), 3)} px",
                         f"{fmt(float(np.degrees(np.max(by['true']))), 3)}° / {fmt(float(np.mean(px['true'])), 3)} px"])
        worst = max(gb["ablation"], key=lambda k: max(gb["ablation"][k]["false"]))
        worst_cal = max(gb["ablation"], key=lambda k: max(gb["ablation"][k]["true"]))
        L.append(table(["error source alone (at its full tolerance)", "not calibrated: worst angle / mean E_g",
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
    """The budget as the distribution it is: the requirement's quantity over the builds (its
    empirical CDF against the limit) and E_g over every gaze (log axis: a tail stays legible)."""
    import matplotlib.pyplot as plt

    from .._plots import plain_log_x

    v = np.sort(np.degrees(gb["gaze_error_rad"]))
    px = np.array([e for row in gb["E_g_px"] for e in row], dtype=float)
    state = "calibrated (Sec. 4)" if gb["calibrated"] else "as assembled"
    fig, ax = plt.subplots(1, 2, figsize=(11, 3.6))
    ax[0].step(v, np.arange(1, len(v) + 1) / len(v), where="post", color="C0", label=f"{len(v)} builds (nominal + {len(v) - 1} samples)")
    if gb.get("limit_rad") is not None:
        ax[0].axvline(np.degrees(gb["limit_rad"]), color="C3", ls="--", label=f"limit {np.degrees(gb['limit_rad']):.3g}°")
    ax[0].set_xlabel("worse camera's angle to the point after the gaze (deg)")
    ax[0].set_ylabel("fraction of builds ≤ angle")
    ax[0].set_ylim(0, 1.02)
    ax[0].set_title(f"{d}: gaze_error over {len(v)} builds, {state}", fontsize=10)
    ax[0].legend(fontsize=8, loc="lower right")
    pos = px[px > 0]
    lo, hi = (pos.min() / 1.5, pos.max() * 1.5) if len(pos) else (0.01, 10.0)
    ax[1].hist(np.clip(px, lo, None), bins=np.geomspace(lo, max(hi, 3.5), 25), color="C0")
    ax[1].axvline(3.0, color="k", ls=":", label="paper: E_g < 3 px")
    plain_log_x(ax[1], lo, max(hi, 3.5))
    ax[1].set_xlabel("E_g (px, log scale), both cameras' sum")
    ax[1].set_ylabel("gazes")
    ax[1].yaxis.get_major_locator().set_params(integer=True)
    ax[1].set_title(f"{d}: E_g of the {len(px)} gazes", fontsize=10)
    ax[1].legend(fontsize=8)
    fig.tight_layout()
    return fig


def sweep_section(res, study) -> ReportPiece:
    """A design-space sweep: feasible fractions, the frontier, what was skipped."""
    c = res.table(["servo", "status", "feasible", "com_distance_m.tilt", "load_mass_kg.tilt"])
    L = [f"## {res.title}", ""]
    axes = ", ".join(f"`{a.path}` ({len(a.values)} values, {fmt(min(a.values))} to {fmt(max(a.values))}"
                     f"{', inertial: batched' if a.inertial else ', kinematic: a variant each'})" for a in study.axes)
    L.append(f"`headdesign sweep {display_path(res.path)}`: {res.n_points} design points over {axes}; "
             f"{res.variants} kinematic variants, each one regressor of {res.regressor_shape[0]} rows × {res.regressor_shape[1]} "
             f"non-zero parameter columns (rank {res.regressor_shape[2]}: the base parameters this motion can see); a sample's torque is "
             f"then affine in a design's base parameters, and the points are reduced in blocks: the RMS and the energy as quadratic "
             f"forms of them, the peaks over the samples the block's bounds cannot rule out (`headdesign/checks/reduce.py`; "
             f"equal to a loop of `pin.rnea` on each design to 1e-9, `tests/test_reduce.py`). Each variant builds its own motions "
             f"(an optimal gaze shift aims its own cameras). Each point is held "
             f"to the requirements {', '.join(f'`{r.name}`' for r in study.requirements)} under each servo choice. "
             f"Table: [`data/{study.table}`](data/{study.table}) ({res.rows:,} rows, one per point and servo; "
             f"{'Parquet: `pandas.read_parquet`' if study.table.endswith('.parquet') else 'CSV'}).")
    L.append("")
    L.append(f"![{res.title}](figures/{study.figure})")
    L.append("")
    ok = np.asarray(c["status"] == "ok")
    feasible = np.asarray(c["feasible"]).astype(bool)
    D = np.asarray(c["com_distance_m.tilt"])
    m = np.asarray(c["load_mass_kg.tilt"])
    rows = []
    for s in res.servos:
        sel = ok & np.asarray(c["servo"] == s)
        feas = sel & feasible
        small_D = feas & (D <= 0.01)
        rows.append([f"`{s}`", f"{np.mean(feasible[sel]):.1%}", f"{fmt(D[feas].max() * 1e3) if feas.any() else '–'} mm",
                     f"{fmt(m[small_D].max()) if small_D.any() else '–'} kg",
                     f"{fmt(m[feas & (D >= 0.1)].max()) + ' kg' if (feas & (D >= 0.1)).any() else 'none'}"])
    L.append(table(["servo", "feasible points", "largest feasible D", "heaviest feasible load at D ≤ 10 mm",
                     "heaviest feasible load at D ≥ 100 mm"], rows))
    L.append("")
    sk = res.skipped_by_field()
    if sk:
        L.append(f"{res.n_skipped} points are not physical and were skipped (listed in the table's `status` column): "
                 + "; ".join(f"{n} for `{f}` (e.g. {why.split(': ', 1)[-1]})" for f, (n, why) in sk.items()) + ".")
        L.append("")
    return ReportPiece("\n".join(L), {study.figure: res.plot()}, {f"data/{study.table}": res.table_source})
