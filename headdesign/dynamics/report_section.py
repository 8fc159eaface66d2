"""The report's section of a torque study (a design or any URDF)."""

from __future__ import annotations


from .._markdown import ReportPiece, fmt, table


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
        rows.append([f"`{jn}`", fmt(res.peak_Nm[jn]), fmt(res.rms_Nm[jn]), fmt(res.energy_J[jn]),
                     ", ".join(f"{fmt(v)} at {a}°" for a, v in ro.items()) or "–"])
    L.append(table(["joint", "peak (N·m)", "RMS (N·m)", "work (J)", "torque at"], rows))
    L.append("")
    for jn, lp in res.load.items():
        L.append(f"Load of `{jn}`: m = {fmt(lp.mass_kg)} kg, D = {fmt(lp.D_m * 1e3)} mm (CoM {fmt(lp.com_height_m * 1e3)} mm "
                 f"above the axis), J = {fmt(lp.J_kgm2)} kg·m², J_c = {fmt(lp.Jc_kgm2)} kg·m².")
        L.append("")
    return ReportPiece("\n".join(L), {figure_name: res.plot_all()})
