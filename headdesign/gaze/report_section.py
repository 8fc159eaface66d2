"""The report's sections of the gaze stage: the virtual rig's study and a head calibrated from its images."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .._markdown import ReportPiece, display_path, fmt, table


def image_calibration_section(res) -> ReportPiece:
    """A head calibrated from its images (``kind = "calibration_images"``)."""
    from .images import plot_image_calibration

    d = res.to_dict()
    man, cal = res.manifest, d["calibration"]
    L = [f"## Calibration from images: {man.title}", ""]
    L.append(f"`{display_path(man.path)}`: design `{d['design']}`, {len(man.pose)} pose images and {len(man.zero)} ring images "
             f"({cal['zero_images']['used']} with the camera's own ring found), through the same Sec. 4 estimates as the virtual "
             "rig. The adjustment is what to turn and move each pose module by (the ZYX angles of the estimate's inverse, the "
             "negated offset, in the modules' 0.01° and 0.01 mm steps).")
    L.append("")
    rows = [[s, " / ".join(f"{x:.3f}" for x in cal[s]["rotation_deg"]), " / ".join(f"{x:.2f}" for x in cal[s]["offset_mm"]),
             " / ".join(f"{x:.2f}" for x in cal[s]["adjustment"]["rotation_deg"]),
             " / ".join(f"{x:.2f}" for x in cal[s]["adjustment"]["offset_mm"]), f"{cal[s]['reprojection_rms_px']:.2f}"] for s in ("left", "right")]
    L.append(table(["camera", "θx/θy/θz (°)", "l_x/l_y/l_z (mm)", "adjust by (°)", "move by (mm)", "reprojection RMS (px)"], rows))
    L.append("")
    L.append("Servo zeros: " + ", ".join(f"{j} {v['estimated']:.3f}°" for j, v in cal["servo_zero_deg"].items()) + ".")
    name = f"{man.path.stem}_images.png"
    L += ["", f"![images](figures/{name})", ""]
    return ReportPiece("\n".join(L), {name: plot_image_calibration(res)})


def gaze_section(res) -> ReportPiece:
    """The virtual rig: calibration, matching, gaze (``kind = "gaze"``)."""
    from .study import plot_errors, plot_views

    d = res.to_dict()
    st = res.study
    cal, m, gz, sc = d["calibration"], d["matching"], d["gaze"], d["scenes"]
    stem = Path(st.figure).stem
    L = [f"## {st.title}", ""]
    L.append(f"`{display_path(st.path)}`: design `{d['design']}` built with the `[errors]` of the study file (the paper's Table 1 "
             "camera errors and its Sec. 6.2.2 servo zeros), its cameras placed by Pinocchio at the URDF's optical frames, the "
             f"paper's pinhole ({st.intrinsics.width_px} x {st.intrinsics.height_px}, f = {fmt(st.intrinsics.fx_px)} px, "
             f"principal point ({fmt(st.intrinsics.cx_px)}, {fmt(st.intrinsics.cy_px)})), sensor noise σ = {fmt(st.noise_std)} grey "
             "levels. Every image is rendered by homography (`cv2.warpPerspective`, composited by depth); the joints reach what the "
             f"servo simulation with the shipped gains (`{display_path(st.gains)}`) leaves them at, so the servos' static error is in "
             "every view. The right camera hangs upside down on the BBCPD: its images are delivered turned by 180°.")
    L.append("")
    L.append(f"![views](figures/{stem}_views.png)")
    L.append("")
    L.append("### Calibration (Sec. 4)")
    L.append("")
    rows = []
    for s in ("left", "right"):
        c = cal[s]
        rows.append([s, " / ".join(fmt(x, 3) for x in c["injected_rotation_deg"]), " / ".join(fmt(x, 3) for x in c["rotation_deg"]),
                     " / ".join(fmt(x, 2) for x in c["residual_rotation_deg"]), " / ".join(fmt(x, 3) for x in c["injected_offset_mm"]),
                     " / ".join(fmt(x, 3) for x in c["offset_mm"]), " / ".join(fmt(x, 2) for x in c["residual_offset_mm"])])
    L.append(table(["camera", "injected θx/θy/θz (°)", "calibrated (°)", "left after adjustment (°)", "injected l_x/l_y/l_z (mm)",
                     "calibrated (mm)", "left after adjustment (mm)"], rows))
    L.append("")
    rows = [[j, fmt(v["injected"], 4), fmt(v["estimated"], 4), fmt(v["estimated"] - v["injected"], 2), fmt(v["eq13"], 4)]
            for j, v in cal["servo_zero_deg"].items()]
    L.append(table(["servo", "injected zero (°)", "calibrated, exact (°)", "error (°)", "Eq. 13 (°)"], rows))
    L.append("")
    L.append(f"E_t (Eq. 17) over the six rotation groups: max {fmt(max(max(v) for v in cal['E_t_deg'].values()), 3)}° after "
             f"adjustment, {fmt(max(max(v) for v in cal['E_t_before_adjustment_deg'].values()), 3)}° before (the paper: under "
             f"0.05°). Rotating-zeroing (Table 2's analogue): E_l mean {fmt(np.mean(cal['E_l_px']), 2)} px "
             f"(max {fmt(max(cal['E_l_px']), 2)}), E_r mean {fmt(np.mean(cal['E_r_px']), 2)} px (max {fmt(max(cal['E_r_px']), 2)}) "
             "— the paper: both under 1 px on average.")
    L.append("")
    L.append(f"The zeros are solved through the design's kinematics with the cameras as adjusted, and with the rings seen at "
             f"the ideal initial position (Eq. 13's p_c) in the same solve, each camera's optical centre across its axis an "
             f"unknown beside them: a ring {fmt(cal['ring_distance_m'], 2)} m ahead cannot tell a pan's zero from an optical centre "
             f"beside its axis (0.1 mm there is {fmt(math.degrees(math.atan(1e-4 / cal['ring_distance_m'])), 3)}°), so through the "
             "design alone the zeros would inherit what the adjustment left of the offsets (the table above); with p_c they rest "
             "on the difference of the two views, as Eq. 13's Δ does. Across the axes the solve puts the optical centres at "
             + ", ".join(f"{s} {' / '.join(fmt(v, 2) for v in cal['zero_centre_offset_mm'][s])} mm" for s in ("left", "right"))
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
             f"pairs, template {m['template_px']} px, whole-image search): up to {fmt(m['viewpoints_up_to_deg'])}° E_m mean "
             f"{fmt(m['mean_E_m_px'], 3)} px, max {fmt(m['max_E_m_px'], 3)} px; {m['all_pairs']['correct']} of "
             f"{m['all_pairs']['pairs']} pairs within the paper's 3 px. Where matching breaks down (first viewpoint over 3 px): "
             + ", ".join(f"{k} {fmt(v) + '°' if v is not None else 'never in range'}" for k, v in m["breakdown_deg"].items()) + ".")
    L.append("")
    L.append("### Cooperative gaze (Sec. 5.3, 6.2.4)")
    L.append("")
    rows = [["Eq. 16, one move (the paper's)", fmt(gz["eq16"]["mean_E_g_px"], 3), fmt(gz["eq16"]["max_E_g_px"], 3)],
            ["exact, triangulated, one move", fmt(gz["exact"]["mean_E_g_px"], 3), fmt(gz["exact"]["max_E_g_px"], 3)],
            ["exact, closed loop", fmt(gz["closed_loop"]["mean_E_g_px"], 3), fmt(gz["closed_loop"]["max_E_g_px"], 3)],
            ["exact, closed loop, rig not calibrated", fmt(gz["uncalibrated_closed_loop"]["mean_E_g_px"], 3),
             fmt(gz["uncalibrated_closed_loop"]["max_E_g_px"], 3)],
            [f"{sc['scenes']} random scenes, one move", _mean_ci(sc["one_shot"]), fmt(sc["one_shot"]["max_E_g_px"], 3)],
            [f"{sc['scenes']} random scenes, closed loop (mean {fmt(sc['closed_loop']['mean_iterations'], 3)} moves)",
             _mean_ci(sc["closed_loop"]), fmt(sc["closed_loop"]["max_E_g_px"], 3)]]
    L.append(table([f"E_g (Eq. 19), {gz['trials']} trials", "mean (px)", "max (px)"], rows))
    L.append("")
    conf = f"{sc['confidence'] * 100:.0f} %"
    L.append(f"The random scenes' means carry their {conf} t interval (±); their max is at or above the E_g of at "
             f"least {sc['max_bounds_fraction_of_scenes']:.1%} of all such scenes with {conf} confidence (the largest "
             f"of {sc['scenes']} independent draws, whatever their distribution).")
    L.append("")
    L.append(f"The paper's headline, a mean E_g under 3 px over its six trials (here {gz['trials']}, `gaze.trials`): **{'met' if res.meets_paper else 'NOT met'}** "
             f"({fmt(gz['mean_E_g_px'], 3)} px with the exact angles). The closed loop re-detects the point in the left image by its first "
             "template, warped by the rotation since (K·R·K⁻¹), refined by ECC, and in the right image by Algorithm 1 from there; "
             "it corrects with the depth-free exact increments, and stops once the re-detected point is within 1 px of both "
             "principal points, or when the warped and the plain template disagree by over 1.5 px (a re-detection not to be "
             "trusted). On a calibrated rig the one move is already there and the loop rarely moves again: the re-detection's "
             "own error (a few tenths of a pixel) is what further moves would chase. Uncalibrated, the two cameras' different "
             "pitch errors cannot both be nulled by the one tilt: the vertical disparity stays. Scenes are single textured planes "
             "filling the view: on an occluding edge the template matches the nearer surface, whose depth is not the centre "
             "pixel's, and the truth E_g is measured against would not be the point the gaze can find.")
    L.append("")
    L += shift_tracking_lines(d["shift_tracking"])
    return ReportPiece("\n".join(L), {f"{stem}_views.png": plot_views(res), f"{stem}_errors.png": plot_errors(res)})


def shift_tracking_lines(tr: dict) -> list:
    """The report's lines on seed 002's shift tracked by the servos (:mod:`.shift_tracking`)."""
    a, b = tr["paths"]
    J = ("tilt", "left_pan", "right_pan")
    L = ["", "### Tracking an optimal gaze shift (seed 002 on the servos)", ""]
    L.append(f"Seed 002's minimum-energy shift from {tr['from']} to {tr['to']} eye separations (its Fig. 2 frame put on the head: "
             "one eye separation is the distance between the optical centres; the common elevation is the tilt, each gaze's angle "
             "in the plane of both gazes its pan), taken from a lookup table (one cube, Eq. 38's linear torque replayed; gaze "
             f"error at the target {fmt(tr['lut_gaze_error_deg'], 3)}°), from joints "
             f"{' / '.join(fmt(v, 3) for v in tr['start_deg'])}° to {' / '.join(fmt(v, 3) for v in tr['end_deg'])}° "
             f"(tilt / left / right) in {fmt(tr['duration_s'])} s, commanded at {fmt(tr['rate_hz'])} Hz through the servo simulation "
             "with the shipped gains (the firmware loop the emulator runs; on the bus: `headdesign gaze --track-shift`). Beside it, "
             "the minimum-jerk straight line in joint space between the same postures. Errors are the joints' against the "
             "reference at each firmware sample, and the reference's fixation point seen from the joints reached (Eq. 19's sum "
             "over both cameras).")
    L.append("")
    rows = [[f"max error {j} (°)", fmt(a["max_error_deg"][j], 3), fmt(b["max_error_deg"][j], 3)] for j in J]
    rows += [["RMS error, all joints (°)", fmt(a["rms_error_deg"], 3), fmt(b["rms_error_deg"], 3)],
             ["max fixation error (px)", fmt(a["max_error_px"], 3), fmt(b["max_error_px"], 3)],
             ["RMS fixation error (px)", fmt(a["rms_error_px"], 3), fmt(b["rms_error_px"], 3)],
             ["at rest 0.3 s after (px)", fmt(a["final_error_px"], 3), fmt(b["final_error_px"], 3)]]
    L.append(table(["", "optimal (lookup table)", "straight line (minimum jerk)"], rows))
    L.append("")
    L.append("Over this shift the optimal path is within a fraction of a degree of a joint-space line: the two differ in their "
             "timing (the optimal torque is about linear in time, so the profile is about 3s² − 2s³, a peak speed 1.5 times "
             "the mean against minimum jerk's 1.875), and the servos follow the gentler one more closely.")
    L.append("")
    ft = tr["false_torsion"]
    L.append("**False torsion.** The BBCPD's gimbal (common tilt outer, pans inner: the Helmholtz order) does not turn a camera "
             "as Listing's law turns an eye; at the shift's end each camera is rolled about its line of sight by "
             + " and ".join(f"{fmt(ft[s]['false_torsion_deg'], 3)}° ({s})" for s in ("left", "right"))
             + ". The two cameras share the tilt, so between them there is no roll and Algorithm 1's row band holds at any "
             "posture; the roll is of each image against the view before the shift: the fixation point's patch turns by "
             + " and ".join(f"{fmt(ft[s]['patch_roll_deg'], 3)}° ({s})" for s in ("left", "right"))
             + ". The gaze loop's template warp (K·R₁ᵀR₀·K⁻¹) contains it: tracked with it, the point is "
             + " and ".join(f"{_px_or_lost(ft[s]['warped_error_px'])} ({s})" for s in ("left", "right"))
             + " from its true projection; ignoring it (the plain template) costs "
             + " and ".join(f"{_px_or_lost(ft[s]['plain_error_px'])} ({s})" for s in ("left", "right")) + ".")
    L.append("")
    return L


def _px_or_lost(v) -> str:
    return "lost" if v is None else f"{fmt(v, 3)} px"


def _mean_ci(d: dict) -> str:
    return f"{fmt(d['mean_E_g_px'], 3)} ± {fmt(d['mean_E_g_px_half_width'], 2)}"
