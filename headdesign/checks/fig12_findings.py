"""The checks of the paper's claims (Sec. 6.1) on the Fig. 12 run: against the paper's own
printed numbers (by Eq. 3) and against the fitted model. The numbers are computed here; their
sentences are in ``_fig12_verdicts``."""

from __future__ import annotations

import math

import numpy as np

from ._fig12_verdicts import verdict_energy, verdict_inertia, verdict_maximum_at_90, verdict_reduction_97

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



def compute_findings(res, study) -> dict:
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
            "verdict": verdict_reduction_97(holds97, P[cs]["0"], P[lc]["0"], red0, red90),
        }
        s = res.studies[cs]
        tau = s.torque(j)
        k_peak = int(np.argmax(np.abs(tau)))
        holds_cs = bool(implied[cs]["max_torque_in_run_Nm"] <= P[cs]["90"])
        holds_lc = bool(implied[lc]["max_torque_in_run_Nm"] <= P[lc]["90"])

        def max_verdict(n, label):
            return verdict_maximum_at_90(label, implied[n]["max_torque_in_run_Nm"], P[n]["0"], P[n]["90"], ramp_end_rad)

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
            "verdict": verdict_inertia(holds_J, abs(t0_cs / (J_cs * alpha) - 1), P[cs]["0"] / P[lc]["0"], J_cs / J_lc),
        }
        e_cs, e_lc = s_cs.energy_J[j], s_lc.energy_J[j]
        findings["energy"] = {
            "paper_claim": "the BBCPD greatly reduces energy consumption",
            "bbcpd_work_J": e_cs,
            "low_cog_work_J": e_lc,
            "verdict": verdict_energy(e_cs, e_lc),
        }
    return findings
