"""The command line as a user meets it: exit codes, one-line errors, nothing half-written."""

from __future__ import annotations

import json
import math
import re
import shutil

import pytest

from headdesign.cli import main


def test_help(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    for cmd in ("urdf", "torque", "report", "run"):
        assert cmd in out


def test_urdf_check_on_committed_files(root, capsys):
    d = root / "studies" / "designs"
    assert main(["urdf", str(d / "bbcpd.toml"), str(d / "low_cog.toml"), "-o", str(root / "urdf"), "--check"]) == 0


def test_urdf_writes(root, tmp_path):
    assert main(["urdf", str(root / "studies/designs/bbcpd.toml"), "-o", str(tmp_path), "-q"]) == 0
    assert (tmp_path / "bbcpd.urdf").read_text() == (root / "urdf" / "bbcpd.urdf").read_text()


@pytest.mark.parametrize(
    "edit, field",
    [
        ((r"^mass_kg = 0.10$", "mass_kg = -0.1"), "camera.mass_kg"),
        ((r"^mass_kg = 0.065$", "mass_kg = nan"), "servo.mass_kg"),
        ((r"^\[camera\]$", "[camera"), "TOML syntax error"),
    ],
)
def test_bad_design_exit_2_one_line_nothing_written(design_dir, tmp_path, capsys, edit, field):
    cat = design_dir / "catalogue.toml"
    cat.write_text(re.sub(edit[0], edit[1], cat.read_text(), count=1, flags=re.M))
    out = tmp_path / "out"
    rc = main(["urdf", str(design_dir / "bbcpd.toml"), str(design_dir / "low_cog.toml"), "-o", str(out)])
    err = capsys.readouterr().err
    assert rc == 2
    assert len(err.strip().splitlines()) == 1
    assert "catalogue.toml" in err and field in err
    assert not out.exists() or not any(out.iterdir())


def test_one_bad_design_stops_all(design_dir, tmp_path, capsys):
    bad = design_dir / "low_cog.toml"
    bad.write_text(bad.read_text().replace('principle = "low_cog"', 'principle = "sideways"'))
    out = tmp_path / "out"
    assert main(["urdf", str(design_dir / "bbcpd.toml"), str(bad), "-o", str(out)]) == 2
    assert not out.exists() or not any(out.iterdir())  # the good one is not written either


def test_torque_fig12_json(root, tmp_path, capsys):
    out = tmp_path / "out.json"
    fig = tmp_path / "fig12.png"
    assert main(["torque", str(root / "studies/fig12.toml"), "--json", str(out), "--figure", str(fig)]) == 0
    d = json.loads(out.read_text())
    assert d["designs"]["bbcpd"]["tilt"]["torque_at_deg"]["90"] == pytest.approx(0.0495, rel=0.02)
    assert fig.stat().st_size > 10_000
    printed = capsys.readouterr().out
    assert "fitted parameters" in printed and "pose module mass" in printed


def test_torque_on_a_foreign_urdf(tmp_path, capsys):
    out = tmp_path / "romeo.json"
    rc = main(["torque", "--example-robot-data", "romeo_description/urdf/romeo.urdf", "--joints", "NeckYaw,NeckPitch",
               "--drive", "NeckPitch", "--profile", "trapezoid", "--start-deg", "-10", "--end-deg", "30",
               "--readout-deg", "0", "--json", str(out), "--figure", str(tmp_path / "r.png")])
    assert rc == 0
    d = json.loads(out.read_text())
    assert set(d["joints"]) == {"NeckYaw", "NeckPitch"}
    assert "0" in d["joints"]["NeckPitch"]["torque_at_deg"]


def test_torque_profile_outside_joint_range_is_bad_input(tmp_path, capsys):
    rc = main(["torque", "--example-robot-data", "romeo_description/urdf/romeo.urdf", "--joints", "NeckPitch",
               "--end-deg", "90", "--figure", str(tmp_path / "r.png")])
    assert rc == 2
    assert "outside its range" in capsys.readouterr().err
    assert not (tmp_path / "r.png").exists()


def test_torque_with_a_csv_profile(root, tmp_path):
    csv = tmp_path / "nod.csv"
    csv.write_text("t_s,tilt_deg,left_pan_deg\n" + "\n".join(f"{t / 10},{20 * (t / 10) ** 2},{5 * t / 10}" for t in range(11)) + "\n")
    out = tmp_path / "o.json"
    rc = main(["torque", "--design", str(root / "studies/designs/bbcpd.toml"), "--profile", "csv", "--csv", str(csv),
               "--drive", "tilt", "--json", str(out), "--figure", str(tmp_path / "c.png"), "-q"])
    assert rc == 0
    assert json.loads(out.read_text())["joints"]["left_pan"]["peak_Nm"] > 0


_NUMBER = re.compile(r"[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?")


def _assert_same_report(new: str, committed: str) -> None:
    """The committed report says what the code generates: the same words, and the same numbers
    to the printed digits (2e-3), where round-off (|x| < 1e-8: a fit residual of 1e-11, a
    torque of 1e-16 N·m) counts as zero rather than as a digit to pin."""
    assert _NUMBER.split(new) == _NUMBER.split(committed), "report/README.md is stale (its text): run `headdesign run`"
    for a, b in zip(_NUMBER.findall(new), _NUMBER.findall(committed), strict=True):
        x, y = float(a), float(b)
        if abs(x) < 1e-8 and abs(y) < 1e-8:
            continue
        assert math.isclose(x, y, rel_tol=2e-3), f"report/README.md is stale: {b} is now {a}; run `headdesign run`"


def test_report_comparison_ignores_round_off_and_catches_physics():
    _assert_same_report("error +8.60e-12, J = 0.02241 kg", "error -3.1e-13, J = 0.02241 kg")
    with pytest.raises(AssertionError, match="0.02241 is now 0.02252"):
        _assert_same_report("J = 0.02252 kg", "J = 0.02241 kg")
    with pytest.raises(AssertionError, match="its text"):
        _assert_same_report("J = 0.02241 g", "J = 0.02241 kg")


def test_run_rebuilds_report_in_a_copy(root, tmp_path):
    studies = tmp_path / "studies"
    shutil.copytree(root / "studies", studies)
    rc = main(["run", "--studies", str(studies), "--report", str(tmp_path / "report"), "--urdf-dir", str(tmp_path / "urdf"), "-q"])
    assert rc == 0
    text = (tmp_path / "report" / "README.md").read_text()
    assert "Fig. 12 reproduced" in text and "N·mm" in text
    # The committed report is what the code generates (like `urdf --check`): rerun `headdesign run`.
    _assert_same_report(text, (root / "report" / "README.md").read_text())
    for f in ("fig12_tilt_torque.png", "romeo_neck_pitch.png", "tiago_pro_head_tilt.png"):
        assert (tmp_path / "report" / "figures" / f).is_file()
    assert (tmp_path / "urdf" / "bbcpd.urdf").read_text() == (root / "urdf" / "bbcpd.urdf").read_text()


def test_bad_study_leaves_report_untouched(root, tmp_path, capsys):
    studies = tmp_path / "studies"
    shutil.copytree(root / "studies", studies)
    (studies / "broken.toml").write_text('schema_version = 1\nkind = "torque"\n[profile]\nkind = "wobble"\n')
    report = tmp_path / "report"
    report.mkdir()
    (report / "README.md").write_text("old")
    assert main(["report", "--studies", str(studies), "--report", str(report)]) == 2
    assert "broken.toml: profile.kind: unknown profile" in capsys.readouterr().err
    assert (report / "README.md").read_text() == "old"
    assert not (report / "figures").exists()


def test_ci_runs_exactly_the_readme_test_command(root):
    readme = (root / "README.md").read_text()
    ci = (root / ".ci" / "run").read_text()
    cmd = 'python3 -m venv .venv && .venv/bin/pip install -e ".[test]" && .venv/bin/python -m pytest'
    assert cmd in readme and cmd in ci


def test_run_with_a_broken_study_writes_nothing(root, tmp_path, capsys):
    studies = tmp_path / "studies"
    shutil.copytree(root / "studies", studies)
    (studies / "fig12.toml").write_text((studies / "fig12.toml").read_text().replace('"90" = 49.5', '"ninety" = 49.5'))
    rc = main(["run", "--studies", str(studies), "--report", str(tmp_path / "report"), "--urdf-dir", str(tmp_path / "urdf")])
    assert rc == 2
    assert "paper.bbcpd.ninety" in capsys.readouterr().err
    assert not (tmp_path / "urdf").exists() and not (tmp_path / "report").exists()


def test_outputs_are_world_readable(root, tmp_path):
    import os
    import stat

    old = os.umask(0o022)
    try:
        assert main(["urdf", str(root / "studies/designs/bbcpd.toml"), "-o", str(tmp_path), "-q"]) == 0
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "bbcpd.urdf").stat().st_mode) == 0o644


def test_unwritable_json_is_bad_input(tmp_path, capsys):
    rc = main(["torque", "--example-robot-data", "romeo_description/urdf/romeo.urdf", "--joints", "NeckPitch",
               "--end-deg", "30", "--json", str(tmp_path), "--figure", str(tmp_path / "r.png")])
    assert rc == 2
    assert "cannot write" in capsys.readouterr().err
    assert not (tmp_path / "r.png").exists()


def test_bad_readout_flag(capsys):
    rc = main(["torque", "--example-robot-data", "romeo_description/urdf/romeo.urdf", "--joints", "NeckPitch",
               "--end-deg", "30", "--readout-deg", "0,abc"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1, err
    assert err.startswith("headdesign: --readout-deg: expected comma-separated numbers") and "headdesign torque --help" in err


@pytest.mark.parametrize("argv, flag", [
    (["torque", "--design", "x.toml", "--lock", "tilt"], "--lock"),
    (["torque", "--design", "x.toml", "--joints", "tilt,,left_pan"], "--joints"),
    (["torque", "--design", "x.toml", "--readout-deg", "nan"], "--readout-deg"),
    (["servo", "logs", "--gains", "1,x,2"], "--gains"),
    (["servo", "emulate", "--faults", "drop"], "--faults"),
    (["export", "t.json", "--design", "d.toml", "--ids", "tilt=x"], "--ids"),
    (["torque", "--profile", "wobble"], "--profile"),
    (["nosuchcommand"], "COMMAND"),
])
def test_a_refused_flag_is_one_line(argv, flag, capsys):
    """argparse's refusals (type= functions for the comma lists, choices, commands) are one
    line naming the flag and where the usage is, not the usage itself."""
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and flag in err and "--help" in err, err


def test_readout_never_reached_is_bad_input(tmp_path, capsys):
    rc = main(["torque", "--example-robot-data", "romeo_description/urdf/romeo.urdf", "--joints", "NeckPitch",
               "--end-deg", "30", "--readout-deg", "35", "--figure", str(tmp_path / "r.png")])
    assert rc == 2
    assert "never reaches 35 deg" in capsys.readouterr().err


def test_rest_to_rest_end_angle_is_read(tmp_path):
    out = tmp_path / "o.json"
    rc = main(["torque", "--example-robot-data", "romeo_description/urdf/romeo.urdf", "--joints", "NeckPitch",
               "--profile", "trapezoid", "--start-deg", "-20", "--end-deg", "40", "--readout-deg", "40",
               "--json", str(out), "--figure", str(tmp_path / "r.png"), "-q"])
    assert rc == 0
    assert "40" in json.loads(out.read_text())["joints"]["NeckPitch"]["torque_at_deg"]


def test_ctrl_c_is_one_line(monkeypatch, capsys):
    import headdesign.cli.design_commands as dc

    def interrupted(args):
        raise KeyboardInterrupt

    monkeypatch.setattr(dc, "stage_urdfs", lambda *a, **k: interrupted(None))
    from conftest import DESIGNS

    assert main(["urdf", str(DESIGNS / "bbcpd.toml"), "-o", "/tmp/never-written-by-this-test"]) == 130
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "interrupted" in err


def test_every_study_kind_names_the_command_that_runs_it():
    from headdesign.checks import KINDS
    from headdesign.cli._common import STUDY_COMMANDS

    assert set(STUDY_COMMANDS) == set(KINDS)


@pytest.mark.parametrize("after", ["fails", "carries on"])
def test_ctrl_c_that_a_library_swallows_is_still_one_line(monkeypatch, capsys, after):
    """A Ctrl-C that lands inside a library which catches it (an import cut half-way: scipy
    then raises a NameError; or a broad except that carries on) still ends the command with
    the one line and exit 130, not a traceback or a silent success."""
    import os
    import signal

    import headdesign.cli.design_commands as dc

    def swallowing(*a, **k):
        try:
            os.kill(os.getpid(), signal.SIGINT)
        except KeyboardInterrupt:
            if after == "fails":
                raise NameError("name '_ndimage_api' is not defined") from None

    monkeypatch.setattr(dc, "stage_urdfs", swallowing)
    from conftest import DESIGNS

    assert main(["urdf", str(DESIGNS / "bbcpd.toml"), "-o", "/tmp/never-written-by-this-test"]) == 130
    err = capsys.readouterr().err.strip()
    assert err == "headdesign: interrupted; no file is half-written (those reported as written are complete)"
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # put back
