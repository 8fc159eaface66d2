"""The report's section on the designs: masses, link inertias and joints, from the design files."""

from __future__ import annotations

import math

import numpy as np

from .._markdown import ReportPiece, display_path, fmt, table
from .assembly import LINKS, build_assembly
from .design_file import load_design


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
        lines.append(f"{d.description}. Source: `{display_path(p)}`; URDF: `urdf/{d.name}.urdf`; "
                     f"total mass {fmt(asm.total_mass_kg)} kg.")
        lines.append("")
        rows = []
        for link in LINKS:
            Y = asm.link_inertia(link)
            ev = np.linalg.eigvalsh(Y.inertia)
            parts = ", ".join(pp.name for pp in asm.link_parts(link))
            rows.append([f"`{link}`", fmt(Y.mass), " ".join(fmt(c, 3) for c in Y.lever), " ".join(fmt(e, 3) for e in ev), parts])
        lines.append(table(["link", "mass (kg)", "CoM (m)", "principal moments (kg·m²)", "parts"], rows))
        lines.append("")
        rows = [[f"`{j.name}`", f"{fmt(math.degrees(j.lower_rad))} … {fmt(math.degrees(j.upper_rad))}", fmt(j.effort_Nm),
                 fmt(j.velocity_rad_s), " ".join(fmt(a) for a in j.axis), f"{j.drive_direction:+d}"] for j in asm.joints]
        lines.append(table(["joint", "range (deg)", "effort (N·m)", "velocity (rad/s)", "axis (joint frame)", "servo drive direction"], rows))
        lines.append("")
    return ReportPiece("\n".join(lines), {})
