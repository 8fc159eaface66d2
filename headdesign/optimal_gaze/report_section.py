"""The report's section of seed 002: minimum-energy binocular gaze shifts and the lookup table."""

from __future__ import annotations

from pathlib import Path

from .._markdown import ReportPiece, display_path, fmt, table, decade


def optimal_gaze_section(res) -> ReportPiece:
    """Minimum-energy binocular gaze shifts and the pyramid lookup table (``kind = "optimal_gaze"``)."""
    from .study import plot_error_map, plot_shifts, plot_torsion

    d = res.to_dict()
    st, lut = res.study, d["lut"]
    stem = Path(st.figure).stem
    L = [f"## {st.title}", ""]
    L.append(f"`{display_path(st.path)}`, after Ghosh & Athukorallage (seed 002). Lengths in eye separations in the paper's "
             "frame (Fig. 2: left eye at the origin, right eye at (0, 1, 0), x up, z forward), time in the unit interval, the "
             "torques T = (left x, y, z, right x, y, z) in that inertial frame for eyes of isotropic inertia 1/4 (the metric "
             "S³ x S³ induces: |ω|² = 4|q̇|², so Mᵀ M = 4 G, Eq. 19). Each shift minimises ∫ ½|T|² dt from rest to rest "
             "(Eq. 21), solved as the boundary-value problem of Pontryagin's principle with scipy's `solve_bvp` in place of "
             "COMSOL, and again by direct transcription (a Legendre polynomial in another chart of LBIN, the cost by Gauss "
             "quadrature, `least_squares`; no costates) as the independent check.")
    L.append("")
    rows = []
    for name, s in d["shifts"].items():
        lut_e = "outside" if s["lut_gaze_error_deg"] is None else fmt(s["lut_gaze_error_deg"], 3)
        rows.append([name, " → ".join("(" + ", ".join(fmt(v, 3) for v in p) + ")" for p in (s["C"], s["D"])), f"{s['cost']:.6f}",
                     f"< {decade(s['independent']['cost_difference'])} / < {decade(s['independent']['T0_difference'])}",
                     fmt(s["linearity_error"], 3), fmt(s["linear_gaze_error_deg"], 3), lut_e])
    L.append(table(["shift", "C → D", "cost ∫½|T|²", "independent method: |Δcost| / max |ΔT(0)|", "linearity error",
                     "gaze error of T(0)(1−2t) (°)", "lookup gaze error (°)"], rows))
    L.append("")
    for name, s in d["shifts"].items():
        if s["pyramid"] is not None:
            L.append(f"- `{name}`: D lies in the pyramid " + ", ".join("(" + ", ".join(fmt(v, 3) for v in c) + ")" for c in s["pyramid"])
                     + " with weights " + ", ".join(fmt(w, 3) for w in s["weights"]) + ".")
    L.append("")
    L.append(f"![shifts](figures/{stem}_shifts.png)")
    L.append("")
    L.append("Panels as Fig. 9-10: angles and rates (BVP solid, the lookup's replay dashed), the fixation point's path, "
             "the torques (BVP solid, Eq. 38 from the table dashed).")
    L.append("")
    conv = lut["convergence"]
    L.append(f"**Lookup table** from C = ({', '.join(fmt(v, 3) for v in lut['C'])}) over "
             f"({', '.join(fmt(v, 3) for v in lut['lower'])}) .. ({', '.join(fmt(v, 3) for v in lut['upper'])}): the gaze "
             f"error at the end of the replayed shift over {lut['error_map_points']} points of the volume, per tile size:")
    L.append("")
    L.append(table(["tile", "cubes", "max gaze error (°)", "mean (°)", "max |T_int(0) − T(0)| / |T(0)|"],
                    [[fmt(c["edge"]), str(c["cells"]), fmt(c["max_gaze_error_deg"], 3), fmt(c["mean_gaze_error_deg"], 3),
                      fmt(c["max_T0_error_rel"], 3)] for c in conv]))
    L.append("")
    L.append(f"The interpolated initial torque converges as the tile squared (Eq. 37 is linear interpolation); the gaze error "
             f"also carries the linear history's own, which no table removes: Eq. 38 with each point's exact T(0) misses by up to "
             f"{fmt(lut['linear_floor_max_gaze_error_deg'], 3)}°. Speed, one lookup (pyramid, weights, torque) against one BVP: "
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
             f"{fmt(worst, 3)}° off the LBIN gaze and leaves Listing's law by up to {fmt(tors, 2)}°. The same eye driven by the "
             f"whole torque the constrained motion needs, coplanarity's reactions included, follows to {fmt(follow, 2)}°. The "
             "gap is the reaction torque of binocular coplanarity, which couples the eyes. Listing's law alone (a great sphere "
             "of S³, totally geodesic) needs no reaction.")
    fx = g["false_torsion_max_deg"]
    L.append(f"- **False torsion.** A roll-free gimbal cannot follow Listing's law. Over gazes within ±{fmt(g['false_torsion_range_deg'])}° "
             f"its camera rolls against Listing's orientation by up to {fmt(fx['fick'], 3)}° (Fick order: vertical axis "
             f"outer) or {fmt(fx['helmholtz'], 3)}° (Helmholtz order, the BBCPD's). The image turns by this much where a human "
             "eye's would not.")
    L.append("")
    L.append(f"![torsion](figures/{stem}_torsion.png)")
    L.append("")
    return ReportPiece("\n".join(L), {f"{stem}_shifts.png": plot_shifts(res), f"{stem}_error_map.png": plot_error_map(res),
                                      f"{stem}_torsion.png": plot_torsion(res)})
