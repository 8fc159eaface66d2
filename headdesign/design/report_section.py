"""The report's section on the designs: masses, link inertias and joints, from the design files."""

from __future__ import annotations

import math

import numpy as np

from .._markdown import ReportPiece, display_path, fmt, table
from .assembly import LINKS, build_assembly
from .design_file import load_design
from .urdf_design import UrdfDesign


def design_section(design_paths, drawings: dict | None = None) -> ReportPiece:
    """Per-design masses and per-link inertias from the parameters (Pinocchio merges links);
    ``drawings``: {design path: (figure name, its caption)} shown at the top of its section."""
    drawings = drawings or {}
    lines = ["## The designs", ""]
    lines.append(
        "The designs built from parts name a component catalogue (the shipped ones `studies/designs/catalogue.toml`, "
        "so that two assemblies of the same parts differ by their arrangement alone; a design may override parts of it, "
        "with CAD solids for instance, as its description says). "
        "Link inertias below are composed from the components' parameters with `pin.Inertia` algebra, "
        "about each link's centre of mass, in the link frame (m, kg, kg·m²). "
        "Frames: x forward, y left, z up; the tilt link's origin is on the tilt axis."
    )
    lines.append("")
    for p in design_paths:
        d = load_design(p)
        if isinstance(d, UrdfDesign):
            lines.extend(_urdf_design_lines(d, p))
            continue
        asm = build_assembly(d)
        lines.append(f"### `{d.name}` — {d.principle}")
        lines.append("")
        if p in drawings:
            name, caption = drawings[p]
            lines += [f"![{d.name}: front, side and top views](figures/{name})", "", caption, ""]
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


def _urdf_design_lines(d, path) -> list:
    """A URDF design: its file, the role map, its links with mass (from the URDF)."""
    total = sum(link.mass_kg for link in d.links.values())
    L = [f"### `{d.name}` — a URDF head", "",
         f"{d.description or 'A head given as a URDF'}. Source: `{display_path(path)}`; URDF: `{display_path(d.urdf_file)}`"
         + (f", SRDF `{display_path(d.srdf_file)}`" if d.srdf_file else "") + f"; {len(d.links)} links with mass, "
         f"{fmt(total)} kg in all. Roles: " + ", ".join(f"{r} = `{j}`" for r, j in d.joint_map.items())
         + ("; cameras: " + ", ".join(f"{s} = `{f}`" for s, f in d.cameras.items()) if d.cameras else "; no cameras (no gaze)")
         + ". Every other joint of the URDF is locked at 0.", ""]
    rows = [[r, f"`{d.joint_map[r]}`", f"{fmt(math.degrees(lim.lower_rad))} … {fmt(math.degrees(lim.upper_rad))}",
             f"{d.drive_direction(r):+d}"] for r, lim in d.joints.items()]
    L.append(table(["role", "URDF joint", "range (deg)", "servo drive direction"], rows))
    L.append("")
    return L
