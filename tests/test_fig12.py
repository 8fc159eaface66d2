"""Fig. 12 reproduction: the fit, the shipped designs, the paper's claims."""

from __future__ import annotations

import math

import pytest

from headdesign.design import load_design
from headdesign.checks import run_fig12
from headdesign.dynamics import build_head_model
from headdesign.checks import load_study
from headdesign.dynamics import compute_readouts
from headdesign.dynamics import build_ramp_cruise

PAPER_NMM = {"bbcpd": {"0": 46.9, "90": 49.5}, "low_cog": {"0": 129.8, "90": 3565.8}}


def test_fit_reproduces_the_four_numbers_within_2pct(fig12_result):
    assert fig12_result.within_tolerance
    for name, pts in PAPER_NMM.items():
        for a, v in pts.items():
            got = fig12_result.studies[name].readouts["tilt"][a] * 1e3
            assert got == pytest.approx(v, rel=0.02)


def test_fit_does_not_sit_on_its_bounds(fig12_result):
    assert fig12_result.fit["active_bounds"] == []
    for p in fig12_result.fit["parameters"]:
        assert p["start"] != pytest.approx(p["value"], rel=1e-3), "the fit must move from its start"


def test_shipped_designs_carry_the_fit(fig12_result):
    for p in fig12_result.fit["parameters"]:
        assert p["shipped"] == pytest.approx(p["value"], rel=0.01), p["label"]


def test_shipped_designs_reproduce_fig12_without_fitting(root):
    for name, pts in PAPER_NMM.items():
        d = load_design(root / "studies" / "designs" / f"{name}.toml")
        head = build_head_model(d)
        tr = build_ramp_cruise("tilt", math.pi / 3, 0.5, math.radians(90), joints=head.joint_names)
        got = compute_readouts(head, tr, "tilt", [0, 90])
        for a, v in pts.items():
            assert got[a] * 1e3 == pytest.approx(v, rel=0.02)


def test_reductions(fig12_result):
    assert fig12_result.reduction("0", "paper") == pytest.approx(0.63867, abs=1e-5)
    assert fig12_result.reduction("90", "paper") == pytest.approx(0.98612, abs=1e-5)
    assert fig12_result.reduction("90") == pytest.approx(0.986, abs=0.001)


def test_paper_claims_checked(fig12_result):
    f = fig12_result.findings
    assert f["units"]["decided"] == "N·mm"
    assert f["reduction_more_than_97pct_at_any_angle"]["holds"] is False
    assert f["reduction_more_than_97pct_at_any_angle"]["model_min_at_deg"] == pytest.approx(0.0, abs=0.1)
    mx = f["maximum_at_90_deg"]
    assert mx["holds_for_bbcpd"] is False and mx["holds_for_low_cog"] is True
    # The BBCPD's peak is at the end of the ramp (15 deg), 46.9 + 49.5 sin 15 deg N·mm.
    assert mx["bbcpd_model_peak_at_deg"] == pytest.approx(15.0, abs=0.01)
    assert mx["bbcpd_model_peak_Nm"] * 1e3 == pytest.approx(46.9 + 49.5 * math.sin(math.radians(15)), rel=0.02)
    ip = f["implied_by_paper"]
    assert ip["low_cog_min_load_mass_kg"] == pytest.approx((3.5658 / 9.81) ** 2 / (0.1298 / (math.pi / 3 / 0.5)), rel=1e-9)
    # The fitted load respects the model-independent bound J >= m D^2.
    L = fig12_result.studies["low_cog"].load["tilt"]
    assert L.mass_kg >= ip["low_cog_min_load_mass_kg"]


def test_json_schema(fig12_result):
    d = fig12_result.to_dict()
    assert set(d["designs"]) == {"bbcpd", "low_cog"}
    for v in d["designs"].values():
        for k in ("assembly", "mass_kg", "D_m", "J_tilt_kgm2", "Jc_kgm2", "m_up_kg", "m_down_kg"):
            assert isinstance(v[k], (float, str))
        assert set(v["tilt"]) == {"torque_at_deg", "peak_Nm", "rms_Nm", "energy_J"}
        assert set(v["tilt"]["torque_at_deg"]) == {"0", "90"}
    assert set(d["reduction"]) == {"0", "90"}


def test_bad_fit_bounds_are_bad_input(root, tmp_path):
    from headdesign.errors import StudyError

    text = (root / "studies" / "fig12.toml").read_text().replace("start = 0.8, lower = 0.05, upper = 0.97", "start = 0.8, lower = 0.9, upper = 0.97")
    p = tmp_path / "fig12.toml"
    p.write_text(text.replace('"designs/', f'"{root}/studies/designs/'))
    with pytest.raises(StudyError, match="outside"):
        load_study(p)


def test_unreachable_paper_numbers_fail_the_requirement(root, tmp_path):
    """With the pose-module mass pinned low the fit cannot reach the paper: within_tolerance
    is False (the CLI exits 1)."""
    text = (root / "studies" / "fig12.toml").read_text()
    text = text.replace("start = 0.4, lower = 0.05, upper = 1.16", "start = 0.1, lower = 0.05, upper = 0.11")
    text = text.replace("start = 0.8, lower = 0.05, upper = 0.97", "start = 0.1, lower = 0.05, upper = 0.11")
    text = text.replace("start = 0.22, lower = 0.18, upper = 0.36", "start = 0.22, lower = 0.18, upper = 0.28")
    p = tmp_path / "fig12.toml"
    p.write_text(text.replace('"designs/', f'"{root}/studies/designs/'))
    res = run_fig12(load_study(p))
    assert not res.within_tolerance
    assert res.fit["active_bounds"]


def test_fit_into_an_impossible_design_is_bad_input(root, tmp_path):
    """Bounds that let the low-CoG frame swing into the base stop with the reason."""
    from headdesign.errors import StudyError

    text = (root / "studies" / "fig12.toml").read_text()
    text = text.replace("start = 0.4, lower = 0.05, upper = 1.16", "start = 0.1, lower = 0.05, upper = 0.11")
    text = text.replace("start = 0.8, lower = 0.05, upper = 0.97", "start = 0.1, lower = 0.05, upper = 0.11")
    p = tmp_path / "fig12.toml"
    p.write_text(text.replace('"designs/', f'"{root}/studies/designs/'))
    with pytest.raises(StudyError, match="hits the base"):
        run_fig12(load_study(p))


def _study_copy(root, tmp_path, old, new):
    text = (root / "studies" / "fig12.toml").read_text()
    assert old in text
    p = tmp_path / "fig12.toml"
    p.write_text(text.replace(old, new).replace('"designs/', f'"{root}/studies/designs/'))
    return p


def test_paper_keys_are_normalised(root, tmp_path):
    s = load_study(_study_copy(root, tmp_path, '"90" = 49.5', '"90.0" = 49.5'))
    assert set(s.paper["bbcpd"]) == {"0", "90"}


@pytest.mark.parametrize("old, new, field", [
    ('"90" = 49.5', '"ninety" = 49.5', "paper.bbcpd.ninety"),
    ('"90" = 49.5', '"45" = 49.5', "paper.bbcpd.45"),
])
def test_bad_paper_keys(root, tmp_path, old, new, field):
    from headdesign.errors import StudyError

    with pytest.raises(StudyError) as info:
        load_study(_study_copy(root, tmp_path, old, new))
    assert info.value.field == field


def test_unreached_readout_is_bad_input(root, tmp_path):
    from headdesign.errors import StudyError

    with pytest.raises(StudyError, match="never reaches 90 deg"):
        run_fig12(load_study(_study_copy(root, tmp_path, "end_deg = 90.0", "end_deg = 60.0")))


def test_fit_path_must_be_numeric(root, tmp_path):
    from headdesign.errors import StudyError

    with pytest.raises(StudyError, match="not a numeric field"):
        run_fig12(load_study(_study_copy(root, tmp_path, 'path = "catalogue.pose_module.mass_kg"', 'path = "catalogue.servo.model"')))


def test_fig12_run_respects_joint_limits(root, tmp_path):
    from headdesign.errors import StudyError

    designs = tmp_path / "designs"
    import shutil

    shutil.copytree(root / "studies" / "designs", designs)
    bb = designs / "bbcpd.toml"
    bb.write_text(bb.read_text().replace("range_deg = [-100.0, 100.0]", "range_deg = [-100.0, 60.0]"))
    p = tmp_path / "fig12.toml"
    p.write_text((root / "studies" / "fig12.toml").read_text())
    with pytest.raises(StudyError, match="outside its range"):
        run_fig12(load_study(p))
