"""The report's sections of the servo stage: PID tuning and identification."""

from __future__ import annotations

import math
from pathlib import Path

from .._markdown import ReportPiece, display_path, fmt, table
from .step_metrics import StepMetrics
from .tune import verify


def pid_section(res, figure_name: str, other=None) -> ReportPiece:
    """PID tuning of one design's servos; ``other`` is another design's PidResult to compare."""
    d = res.to_dict()
    stem = Path(figure_name).stem
    spec = next(iter(res.servos.values())).selected.spec
    amp, band = math.degrees(spec.amplitude_rad), math.degrees(spec.band_rad)
    models = sorted({f"`{display_path(s.model.path)}`" for s in res.servos.values()})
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
            rows.append([f"`{j}`", t + (" ✔" if v["tuner"] == t else ""), fmt(o["Kp"]), fmt(o["Ki"]), fmt(o["Kd"]),
                         "/".join(fmt(o["firmware"][k]) for k in ("Kp", "Ki", "Kd")), fmt(st["settling_time_s"]),
                         fmt(st["minimum_move_time_s"], 3), fmt(st["overshoot_deg"], 3), fmt(st["steady_state_error_deg"], 3),
                         fmt(st["fluctuation_deg"], 3), st["reversals_in_hold"], fmt(o["margins"]["phase_deg"], 3),
                         fmt(o["margins"]["gain_db"], 3), "yes" if o["meets_spec"] else "**no**"])
    L.append(table(["servo", "tuner (✔ selected)", "Kp", "Ki", "Kd", "firmware Kp/Ki/Kd", "settling (s)", "bang-bang bound (s)",
                     "overshoot (°)", "steady error (°)", "fluctuation (°)", "reversals", "PM (°)", "GM (dB)", "meets spec"], rows))
    L.append("")
    L.append("Worst posture of each servo's steps shown; the bang-bang bound is the fastest any controller could move the "
             "load with the current-limited torque left over after gravity. Load per servo: " + "; ".join(
                 f"`{j}` J = {fmt(v['load']['inertia_kgm2'])} kg·m² (+ armature {fmt(v['load']['armature_kgm2'])}), gravity "
                 f"amplitude {fmt(v['load']['gravity_amplitude_Nm'])} N·m" for j, v in d["servos"].items()) + ".")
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
        bounds = ", ".join(f"{fmt(st['minimum_move_time_s'], 3)} s from {fmt(st['start_deg'])}°" for st in v["steps"])
        L.append(f"**`{j}` does not meet the spec with its servo model**: the best gains ({v['tuner']}) miss it by "
                 + ", ".join(f"{k.replace('_', ' ')} {fmt(x)}" for k, x in sh.items() if x)
                 + f". No controller can move the load {amp:g}° faster than {bounds} (bang-bang bound) against "
                 f"{fmt(spec.settle_by_s, 3)} s allowed to settle.")
        L.append("")
    pg = {j: v["paper_gains_in_model"] for j, v in d["servos"].items() if "paper_gains_in_model" in v}
    if pg:
        first = next(iter(res.servos.values()))
        L.append(f"**The paper's printed gains** are in the real firmware's unknown units; under this model file's scale table "
                 f"({first.model.firmware.source}) they give: " + "; ".join(
                     f"`{j}` overshoot {fmt(v['step']['overshoot_deg'], 3)}°, fluctuation {fmt(v['step']['fluctuation_deg'], 3)}°, "
                     f"PM {fmt(v['margins']['phase_deg'], 3)}° — {'meets' if v['meets_spec'] else 'misses'} the spec"
                     + ("" if all(x is not None for x in v["firmware_registers"].values()) else
                        f" (and {', '.join(k for k, x in v['firmware_registers'].items() if x is None)} does not fit the assumed "
                        f"{first.model.firmware.register_bits}-bit register at ×{fmt(first.model.firmware.register_scale)})")
                     for j, v in pg.items()) + ". This says nothing about the paper's servos, only that their units are not "
                 "the ones assumed here. One ratio is unit-free if Kp and Ki share a unit and the firmware integrates over "
                 "seconds: Ki/Kp = " + ", ".join(f"{fmt(s.printed_gains.gains.ki / s.printed_gains.gains.kp)} 1/s (`{j}`)"
                                                for j, s in res.servos.items() if s.printed_gains is not None)
                 + ", against " + ", ".join(f"{fmt(s.selected.gains.ki / s.selected.gains.kp, 3)} 1/s" for s in res.servos.values())
                 + " for the selected gains: the paper's loops are integral-dominated.")
        L.append("")
    for j, v in d["servos"].items():
        pt = v["tuners"]["paper"]
        if pt["meets_spec"]:
            continue
        st = pt["step"]
        L.append(f"**The paper's procedure, automated, on `{j}`** (Kp up to the onset of overshoot: {fmt(pt['Kp'])}; then the "
                 f"largest Ki without a fluctuation beyond the band: {fmt(pt['Ki'])}; then the smallest Kd that suppresses what "
                 f"remains: {fmt(pt['Kd'])}) misses the spec: steady error {fmt(st['steady_state_error_deg'], 3)}°, "
                 f"{'never settles in the window' if st['settling_time_s'] is None or not math.isfinite(st['settling_time_s']) else 'settles in ' + fmt(st['settling_time_s']) + ' s'}. "
                 "With friction the P-only loop stalls where static friction balances Kp·e·k_v; the Ki it then allows removes "
                 "that error too slowly, and Kd cannot help. Tuning one gain at a time cannot trade them off.")
        L.append("")
    if other is not None and "tilt" in res.servos and "tilt" in other.servos:
        mine, theirs = res.servos["tilt"], other.servos["tilt"]
        cross = verify(mine.model, mine.load, theirs.selected.gains, mine.selected.spec, f"{other.design} gains")
        w = cross.worst_step
        L.append(f"**Different tilt gains for different assemblies.** The `{other.design}` tilt gains (Kp {fmt(theirs.selected.gains.kp)}, "
                 f"Ki {fmt(theirs.selected.gains.ki)}, Kd {fmt(theirs.selected.gains.kd)}) on the `{res.design}` tilt servo: "
                 f"worst step from {fmt(math.degrees(w.posture_rad))}° — overshoot {fmt(math.degrees(w.overshoot_rad), 3)}°, steady error "
                 f"{fmt(math.degrees(w.steady_state_error_rad), 3)}°, settling {fmt(w.settling_time_s)} s: "
                 f"{'meets' if cross.meets_spec else 'misses'} the spec. The load inertias differ by "
                 f"{fmt(mine.load.inertia_kgm2 / theirs.load.inertia_kgm2, 3)}x, the gravity torque by "
                 f"{fmt(mine.load.gravity_amplitude_Nm / max(theirs.load.gravity_amplitude_Nm, 1e-12), 3)}x; the selected tilt "
                 f"settles in {fmt(mine.selected.worst_step.settling_time_s, 3)} s here against "
                 f"{fmt(theirs.selected.worst_step.settling_time_s, 3)} s there.")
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
        rows.append([k, fmt(v), fmt(fit[k]["value"]), f"{d['relative_errors'][k]:+.2%}", f"{fit[k]['rel_std']:.2%}" if fit[k]["rel_std"] is not None else "–",
                     "checked ±{:.0%}".format(res.tolerance) if k in res.identifiable else ("checked ±½ sample" if k == "dead_time_s" else "weakly determined")])
    L.append(table(["lumped quantity (SI)", "truth", "identified", "error", "Jacobian rel. std", "test"], rows))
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
