"""The sentences of the Fig. 12 findings: each turns the numbers of one claim's check
(:mod:`headdesign.checks.fig12_findings`) into the verdict the report and the JSON print.
Torques in N·m in, N·mm in the words (the paper's unit)."""

from __future__ import annotations

import math


def verdict_reduction_97(holds: bool, tau0_bbcpd_Nm: float, tau0_low_cog_Nm: float, reduction_0: float, reduction_90: float) -> str:
    """'Reduced by more than 97 % at any angle'."""
    if holds:
        return "Holds."
    return (f"False by the paper's own numbers: at 0 deg 1 - {tau0_bbcpd_Nm * 1e3:g}/{tau0_low_cog_Nm * 1e3:g} = {reduction_0:.1%}. "
            f"The reduction reaches {reduction_90:.1%} only where gravity dominates; while the head accelerates, inertia "
            "dominates and the reduction is about 1 - J_BBCPD/J_lowCoG.")


def verdict_maximum_at_90(label: str, implied_max_Nm: float, tau0_Nm: float, tau90_Nm: float, ramp_end_rad: float) -> str:
    """'Maximum at 90 deg', for one design: true where gravity dominates, else what Eq. 3 gives
    just before the speed ramp ends."""
    if implied_max_Nm <= tau90_Nm:
        return f"True for the {label}, where gravity dominates."
    ramp_deg = math.degrees(ramp_end_rad)
    return (f"False for the {label}: by Eq. 3 the torque just before the speed ramp ends at {ramp_deg:.0f} deg is "
            f"J·alpha + m·g·D·sin({ramp_deg:.0f} deg) = {tau0_Nm * 1e3:.1f} + {tau90_Nm * 1e3:.1f}·{math.sin(ramp_end_rad):.3f} "
            f"= {implied_max_Nm * 1e3:.1f} N·mm > {tau90_Nm * 1e3:.1f} N·mm at 90 deg; it then drops "
            "by J·alpha when the acceleration stops, so the curve does not rise monotonically either.")


def verdict_inertia(holds: bool, inertia_term_error: float, paper_torque_ratio_0: float, model_inertia_ratio: float) -> str:
    """'The smaller the torque at 0 deg, the smaller the rotational inertia'."""
    return (f"{'Correct' if holds else 'Not so'} on this profile: at 0 deg the model's torque is J·alpha to "
            f"{inertia_term_error:.1e} (sin 0 = 0); J_BBCPD/J_lowCoG = {paper_torque_ratio_0:.3f} "
            f"from the paper's torques, {model_inertia_ratio:.3f} in the fitted model.")


def verdict_energy(work_bbcpd_J: float, work_low_cog_J: float) -> str:
    """'The BBCPD greatly reduces energy consumption'."""
    return (f"Mechanical work over the 0-90 deg run: {work_bbcpd_J:.4f} J vs {work_low_cog_J:.3f} J. Most of the low-CoG work is "
            "potential energy (m·g·D), returned when the head tilts back; what a servo really spends is "
            "holding current (I^2 R) against that gravity torque, which the BBCPD avoids almost entirely.")
