"""The command line as a user meets it: exit codes, one-line errors, nothing half-written."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import pytest

from headdesign.cli import main
from headdesign.report import compare_reports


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


def _assert_same_report(new: str, committed: str) -> None:
    differences = compare_reports(new, committed)
    assert not differences, "report/README.md is stale (run `headdesign run`): " + "; ".join(differences[:5])


def test_report_comparison_ignores_round_off_and_catches_physics():
    _assert_same_report("error +8.60e-12, J = 0.02241 kg", "error -3.1e-13, J = 0.02241 kg")
    with pytest.raises(AssertionError, match="0.02241 is now 0.02252"):
        _assert_same_report("J = 0.02252 kg", "J = 0.02241 kg")
    with pytest.raises(AssertionError, match="text differs"):
        _assert_same_report("J = 0.02241 g", "J = 0.02241 kg")
    with pytest.raises(AssertionError, match="2 lines, now 1"):
        _assert_same_report("a", "a\nb")
    _assert_same_report("J = 0.02241 kg", "J = 0.022412 kg")  # within the printed digits


def test_the_main_job_rebuilds_the_report_from_a_folder_outside_the_checkout(root, main_job):
    assert main_job.rc == 0, main_job.stderr[-2000:]
    assert main_job.stderr == "", main_job.stderr[-2000:]
    text = (main_job.report / "README.md").read_text()
    assert "Fig. 12 reproduced" in text and "N·mm" in text
    # The committed report is what the code generates (like `urdf --check`): rerun `headdesign run`.
    _assert_same_report(text, (root / "report" / "README.md").read_text())
    committed = sorted(p.name for p in (root / "report" / "figures").iterdir())
    assert sorted(p.name for p in (main_job.report / "figures").iterdir()) == committed
    for name in ("bbcpd.urdf", "low_cog.urdf"):
        assert (main_job.urdf / name).read_text() == (root / "urdf" / name).read_text()


def test_the_main_job_says_what_each_study_found_and_took(root, main_job):
    """The closing table: a row per study with its seconds and its one-line result, the stages,
    the total."""
    lines = main_job.stdout.splitlines()
    head = next(k for k, line in enumerate(lines) if line.split()[:3] == ["study", "s", "result"])
    rows = {line.split()[0]: line for line in lines[head + 2:] if line.strip() and not line.startswith("-")}
    for study in sorted(p.name for p in (root / "studies").glob("*.toml")):
        assert study in rows, f"no row for {study} in:\n" + "\n".join(lines[head:])
        assert float(rows[study].split()[1]) >= 0
    assert "every servo meets the spec" in rows["pid.toml"] and "cannot meet" not in rows["pid.toml"]
    assert "fail: low_cog." in rows["envelope_low_cog.toml"] and "fail" not in rows["envelope.toml"]
    assert rows["fig12.toml"].split("within")[1].split(":")[1].split()[0] == "yes"
    wall = float(next(r for r in rows.values() if r.startswith("total (wall)")).split()[2])
    assert wall >= max(float(rows[s].split()[1]) for s in rows if s.endswith(".toml"))
    # each study said it started and was done, with the time since the run began
    for study in ("envelope.toml", "gaze.toml"):
        assert any(f"] {study}: started" in line for line in lines) and any(f"] {study}: done in" in line for line in lines)


QUICK = ("romeo_head.toml", "tiago_pro_head.toml")
"""Studies that take seconds: the pipeline's own tests run on these."""


@pytest.fixture
def quick_studies(root, tmp_path) -> Path:
    studies = tmp_path / "studies"
    shutil.copytree(root / "studies", studies, ignore=lambda d, names: [n for n in names if n.endswith(".toml") and n not in QUICK
                                                                       and Path(d).name == "studies"])
    return studies


def test_studies_give_the_same_report_on_one_worker_and_on_two(quick_studies, tmp_path):
    assert main(["report", "--studies", str(quick_studies), "--report", str(tmp_path / "one"), "--workers", "1", "-q"]) == 0
    assert main(["report", "--studies", str(quick_studies), "--report", str(tmp_path / "two"), "--workers", "2", "-q"]) == 0
    assert (tmp_path / "one" / "README.md").read_text() == (tmp_path / "two" / "README.md").read_text()


def test_report_check_compares_and_writes_nothing(quick_studies, tmp_path, capsys):
    report = tmp_path / "report"
    assert main(["report", "--studies", str(quick_studies), "--report", str(report), "-q"]) == 0
    before = {p: p.read_bytes() for p in report.rglob("*") if p.is_file()}
    assert main(["report", "--studies", str(quick_studies), "--report", str(report), "--check"]) == 0
    assert "is what the code generates" in capsys.readouterr().out
    readme = report / "README.md"
    text = readme.read_text()
    number = re.search(r"peak (\d+\.\d+)", text) or re.search(r"\| (\d+\.\d{3,}) \|", text)
    assert number, "no number to tamper with"
    tampered = text.replace(number.group(1), f"{float(number.group(1)) * 1.01:.6g}", 1)
    readme.write_text(tampered)
    assert main(["report", "--studies", str(quick_studies), "--report", str(report), "--check", "-q"]) == 1
    err = capsys.readouterr().err
    assert f"{readme}: line" in err and f"is now {number.group(1)}" in err
    assert readme.read_text() == tampered  # --check writes nothing
    assert {p: p.read_bytes() for p in report.rglob("*") if p.is_file() and p != readme} == {p: b for p, b in before.items() if p != readme}


def test_report_check_needs_a_committed_report(quick_studies, tmp_path, capsys):
    assert main(["report", "--studies", str(quick_studies), "--report", str(tmp_path / "none"), "--check"]) == 2
    assert "README.md: --check: no committed report" in capsys.readouterr().err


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
    # a shell's Ctrl-C reaches a command with the default handler; a pytest-xdist worker ignores
    # SIGINT (its controller takes it), and the command rightly leaves a handler it did not set alone
    from conftest import DESIGNS

    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        assert main(["urdf", str(DESIGNS / "bbcpd.toml"), "-o", "/tmp/never-written-by-this-test"]) == 130
        err = capsys.readouterr().err.strip()
        assert err == "headdesign: interrupted; no file is half-written (those reported as written are complete)"
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # put back
    finally:
        signal.signal(signal.SIGINT, previous)
