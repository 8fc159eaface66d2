"""Putting the report together: each study's section, written by its own stage, in the order
of the studies, under one head; figures and data files beside it. Nothing is written until the
caller commits the staged outputs."""

from __future__ import annotations

from pathlib import Path

from .. import __version__
from .._io import Outputs
from .._markdown import ReportPiece
from ..checks import EnvelopeStudy, Fig12Study, SweepStudy
from ..checks.report_section import envelope_section, fig12_section, sweep_section
from ..design.report_section import design_section
from ..dynamics.report_section import torque_section
from ..gaze import GazeStudy, ImageManifest
from ..gaze.report_section import gaze_section, image_calibration_section
from ..optimal_gaze import OptimalGazeStudy
from ..optimal_gaze.report_section import optimal_gaze_section
from ..servo import IdentifyStudy, PidStudy
from ..servo.report_section import identify_section, pid_section


def study_outcome(study, result) -> str:
    """One line: what a study found (the run's closing table)."""
    if isinstance(study, Fig12Study):
        return (f"the four paper numbers within ±{result.tolerance:.0%}: {'yes' if result.within_tolerance else 'NO'} "
                f"(largest error {result.to_dict()['fit']['max_abs_relative_error']:.1e})")
    if isinstance(study, PidStudy):
        missing = [j for j, s in result.servos.items() if not s.selected.meets_spec]
        return "every servo meets the spec" if not missing else f"{', '.join(missing)} cannot meet the spec"
    if isinstance(study, IdentifyStudy):
        return f"hidden model recovered: {'yes' if result.recovered else 'NO'}"
    if isinstance(study, EnvelopeStudy):
        evaluated = [r for r in result.results if r.status != "skipped"]
        failed = sorted({f"{r.design}.{r.requirement}" for r in evaluated if r.status == "fail"})
        return f"{len(evaluated) - sum(r.status == 'fail' for r in evaluated)}/{len(evaluated)} pass" + (
            f"; fail: {', '.join(failed)}" if failed else "")
    if isinstance(study, SweepStudy):
        return f"{result.rows} rows, {result.n_skipped} points skipped"
    if isinstance(study, GazeStudy):
        g = result.gaze
        return f"mean E_g {g['mean_E_g_px']:.2f} px over {len(result.trials)} gazes (paper: under 3 px)"
    if isinstance(study, ImageManifest):
        rms = ", ".join(f"{s} {c['reprojection_rms_px']:.2f} px" for s, c in result.calibration.items() if isinstance(c, dict)
                        and "reprojection_rms_px" in c)
        return f"corner reprojection RMS {rms}"
    if isinstance(study, OptimalGazeStudy):
        return (f"{len(result.shifts)} shifts solved; lookup table of {result.lut['corners']} corners, gaze error up to "
                f"{result.lut['max_gaze_error_deg']:.3g}°")
    peak = max(result.peak_Nm.values()) if result.peak_Nm else 0.0
    return f"peak joint torque {peak:.3g} N·m"


def render_section(study, result, explain: bool = True, others=()) -> ReportPiece:
    """A study's section, written by its stage. ``explain``: an envelope's section carries the
    paragraph on how its values are computed (the report's first envelope does); ``others``:
    the other PID results, for the section that compares assemblies' gains."""
    if isinstance(study, Fig12Study):
        return fig12_section(result, study.figure)
    if isinstance(study, PidStudy):
        # The BBCPD's gains beside the low-CoG device's (Sec. 6): the two assembly principles.
        pair = {"center_symmetric": "low_cog", "low_cog": "center_symmetric"}.get(result.principle)
        mine = [o for o in others if o is not result and o.principle == pair]
        return pid_section(result, study.figure, mine[0] if mine else None)
    if isinstance(study, IdentifyStudy):
        return identify_section(result, study.figure)
    if isinstance(study, EnvelopeStudy):
        return envelope_section(result, explain=explain)
    if isinstance(study, SweepStudy):
        return sweep_section(result, study)
    if isinstance(study, GazeStudy):
        return gaze_section(result)
    if isinstance(study, ImageManifest):
        return image_calibration_section(result)
    if isinstance(study, OptimalGazeStudy):
        return optimal_gaze_section(result)
    return torque_section(result, study.figure)


def needs_others(study) -> bool:
    """Whether a study's section needs other studies' results (so it is written once all are in)."""
    return isinstance(study, PidStudy)


def explains(studies) -> list[bool]:
    """Which studies' sections carry the envelope's explanation: the first envelope's."""
    first = next((k for k, s in enumerate(studies) if isinstance(s, EnvelopeStudy)), None)
    return [k == first for k in range(len(studies))]


def design_drawings(design_files) -> tuple[dict, dict]:
    """Each design's drawing (:mod:`headdesign.drawing`): ({path: (figure name, caption)},
    {figure name: figure}). A design without a tilt (a URDF neck of another layout) has none."""
    from ..design import load_design
    from ..design.urdf_design import UrdfDesign
    from ..drawing import draw_design

    captions, figures = {}, {}
    for p in design_files:
        d = load_design(p)
        if isinstance(d, UrdfDesign):
            continue
        dr = draw_design(d)
        name = f"drawing_{d.name}.png"
        figures[name] = dr.figure
        worst = min(dr.postures.values(), key=lambda q: q.clearance_m)
        captions[p] = (name, f"Drawn from `urdf/{d.name}.urdf`'s own geometry: the tilt load's centre of mass (red) is "
                       f"{dr.D_m * 1e3:.2f} mm from the tilt axis (D, Pinocchio's subtree CoM; the torque study's D is the same "
                       f"quantity by the composite inertia), the pan axes {dr.pan_offset_m * 1e3:.1f} mm each side of the centre, "
                       f"the tilt shaft {dr.tilt_height_m * 1e3:.1f} mm above the transmission frame's inner bottom; the smallest clearance over the three postures drawn is "
                       f"{worst.clearance_m * 1e3:.1f} mm ({worst.clearance_pair[0]} – {worst.clearance_pair[1]}"
                       f"{', an interference' if worst.clearance_m <= 0 else ''}).")
    return captions, figures


def stage_report(results, design_files, out_dir: str | Path, outputs: Outputs, pieces: dict | None = None) -> Path:
    """Render the report (``out_dir/README.md``, its figures and data) into ``outputs`` from
    ``results`` (a list of (study, result)); returns the README's path. ``pieces``: sections
    already written (index in ``results`` -> :class:`ReportPiece`, e.g. by the pipeline's
    workers). Nothing is written until ``outputs`` is committed."""
    out_dir = Path(out_dir)
    pieces = dict(pieces or {})
    studies = [s for s, _ in results]
    pids = [r for s, r in results if isinstance(s, PidStudy)]
    flags = explains(studies)
    drawings, drawn = design_drawings(design_files)
    ordered = [design_section(design_files, drawings)]
    ordered[0].figures.update(drawn)
    for k, (s, r) in enumerate(results):
        piece = pieces.get(k) or render_section(s, r, flags[k], pids)
        if isinstance(s, Fig12Study):
            ordered.insert(0, piece)
        else:
            ordered.append(piece)
    head = [
        "# headdesign design-study report",
        "",
        f"Generated by `headdesign run` (headdesign {__version__}) from `studies/`; do not edit by hand. "
        "Every number below is computed in that run or names its source. SI units inside; the paper's "
        "N·mm and degrees are converted at the edges and labelled.",
        "",
        "Contents: " + ", ".join(p.markdown.splitlines()[0].lstrip("# ") for p in ordered) + ".",
        "",
    ]
    text = "\n".join(head) + "\n" + "\n".join(p.markdown for p in ordered) + "\n"
    for p in ordered:
        for name, png in p.rendered().figures.items():
            outputs.add_bytes(out_dir / "figures" / name, png)
        for name, body in (p.files or {}).items():
            outputs.add_bytes(out_dir / name, body if isinstance(body, bytes) else body.encode("utf-8"))
    return outputs.add_text(out_dir / "README.md", text)


def write_report(results, design_files, out_dir: str | Path = "report") -> Path:
    """Write ``out_dir/README.md`` and its figures from computed results (all or nothing)."""
    outputs = Outputs()
    readme = stage_report(results, design_files, out_dir, outputs)
    outputs.commit()
    return readme
