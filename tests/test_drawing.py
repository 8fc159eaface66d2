"""The drawing of each design (headdesign.drawing): the numbers it prints against other
computations of them — D against the torque study's (Pinocchio's composite inertia; the drawing
takes the subtree CoM), the CoM against the design's own parts (masses and placements from
the assembly, no Pinocchio), the pan offset and tilt-shaft height read off the geometry against
the design file's fields — and the report shows one drawing per design."""

from __future__ import annotations

import json

import numpy as np
import pytest

from headdesign.cli import main

from conftest import DESIGNS, ROOT


@pytest.fixture(scope="module")
def drawings():
    import matplotlib.pyplot as plt

    from headdesign.design import load_design
    from headdesign.drawing import draw_design

    out = {}
    for name in ("bbcpd", "low_cog", "bbcpd_cad"):
        d = load_design(DESIGNS / f"{name}.toml")
        dr = draw_design(d)
        plt.close(dr.figure)
        out[name] = (d, dr)
    return out


@pytest.mark.parametrize("name", ["bbcpd", "low_cog", "bbcpd_cad"])
def test_d_is_the_torque_studys(drawings, tmp_path, name):
    d, dr = drawings[name]
    js = tmp_path / "t.json"
    assert main(["torque", "--design", str(DESIGNS / f"{name}.toml"), "--readout-deg", "0,90", "--json", str(js),
                 "--figure", str(tmp_path / "t.png"), "-q"]) == 0
    want = json.loads(js.read_text())["joints"]["tilt"]["load"]["D_m"]
    assert dr.D_m == pytest.approx(want, rel=1e-9, abs=1e-12)


def test_the_bbcpd_load_sits_on_the_axis_and_the_low_cog_load_hangs_d_below(drawings):
    """Sec. 3: the center-symmetric BBCPD puts the tilt load's CoM on the tilt axis (2 mm, the
    fitted design); the classical layout hangs it below, straight down at the initial position."""
    (_, bb), (_, lc) = drawings["bbcpd"], drawings["low_cog"]
    assert bb.D_m < 2.5e-3
    p, a = lc.tilt_axis
    rel = lc.com_m - p
    perp = rel - a * (rel @ a)
    assert perp[2] == pytest.approx(-lc.D_m, rel=1e-9) and abs(perp[0]) < 1e-9 and lc.D_m > 0.1


@pytest.mark.parametrize("name", ["bbcpd", "low_cog"])
def test_the_com_is_the_parts_mass_weighted_centre(drawings, name):
    """From the assembly's parts (each its catalogue solids composed, placed by the assembly's
    link placements; not through the URDF or the Pinocchio model the drawing uses): the tilt
    load is every part not on the base."""
    from headdesign.design import build_assembly

    d, dr = drawings[name]
    asm = build_assembly(d)
    loads = [pp for pp in asm.parts if pp.link != "base"]
    m = sum(pp.inertia.mass for pp in loads)
    com = sum(pp.inertia.mass * asm.link_placement(pp.link).act(pp.inertia.lever) for pp in loads) / m
    np.testing.assert_allclose(dr.com_m, com, atol=1e-9)


@pytest.mark.parametrize("name", ["bbcpd", "low_cog", "bbcpd_cad"])
def test_the_dimensions_are_the_design_files(drawings, name):
    d, dr = drawings[name]
    assert dr.pan_offset_m == pytest.approx(d.get("layout.pan_offset_m"), abs=1e-9)
    assert dr.tilt_height_m == pytest.approx(d.get("layout.tilt_axis_height_m"), abs=1e-6)  # a CAD frame's STL: float32


def test_the_design_section_carries_each_drawing():
    """The report's design section, put together as the report does: each design's drawing at
    the top of its section, with its numbers in the caption."""
    import matplotlib.pyplot as plt

    from headdesign.design.report_section import design_section
    from headdesign.report.document import design_drawings

    files = [DESIGNS / "low_cog.toml"]
    captions, figures = design_drawings(files)
    piece = design_section(files, captions)
    head = piece.markdown.split("### `low_cog`", 1)[1].split("\n", 1)[1]  # below the heading line
    assert head.lstrip().startswith("![low_cog: front, side and top views](figures/drawing_low_cog.png)")
    assert "145.21 mm from the tilt axis" in head and "an interference" in head
    for f in figures.values():
        plt.close(f)


def test_the_report_shows_a_drawing_per_design():
    text = (ROOT / "report" / "README.md").read_text(encoding="utf-8")
    for name in ("bbcpd", "low_cog", "bbcpd_cad"):
        assert f"(figures/drawing_{name}.png)" in text, name
        assert (ROOT / "report" / "figures" / f"drawing_{name}.png").is_file()
