"""``headdesign init DIR``: the shipped ``studies/`` copied into a project, byte for byte; refused
(exit 2, one line, nothing written) where it would overwrite; nothing left by a failure or Ctrl-C.
And the package as ``pip install`` gives it: a wheel built from this checkout, in a fresh venv,
carries ``studies/`` and works from a folder outside the checkout."""

from __future__ import annotations

import errno
import os
import shlex
import shutil
import subprocess
import sys
import time
import tomllib
import zipfile
from pathlib import Path

import pytest

from conftest import ROOT, STUDIES
from headdesign.cli import main


def _skipped(rel: Path) -> bool:
    """What the wheel cannot carry: hidden files (setuptools' globs skip them) and bytecode."""
    return any(part.startswith(".") or part == "__pycache__" for part in rel.parts) or rel.suffix == ".pyc"


def _truth() -> dict[str, bytes]:
    """The repository's ``studies/``, file by file: what ``init`` must write."""
    out = {p.relative_to(STUDIES).as_posix(): p.read_bytes() for p in sorted(STUDIES.rglob("*"))
           if p.is_file() and not _skipped(p.relative_to(STUDIES))}
    assert {"fig12.toml", "designs/bbcpd.toml", "designs/catalogue.toml", "servos/ht_s_4315.toml", "gains/bbcpd_tuning.json"} <= set(out)
    return out


def _tree(d: Path) -> dict[str, bytes]:
    """Every file under ``d`` (nothing skipped: anything extra ``init`` writes shows)."""
    return {p.relative_to(d).as_posix(): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


def _snapshot(d: Path) -> dict[str, bytes | str]:
    """Every entry under ``d``: files by content, folders and links by kind."""
    out: dict[str, bytes | str] = {}
    for p in sorted(d.rglob("*")):
        rel = p.relative_to(d).as_posix()
        out[rel] = "link" if p.is_symlink() else ("folder" if p.is_dir() else p.read_bytes())
    return out


def _same_tree(got: dict, want: dict) -> None:
    assert set(got) == set(want), f"missing: {sorted(set(want) - set(got))}; extra: {sorted(set(got) - set(want))}"
    assert [k for k in want if got[k] != want[k]] == []


def test_init_writes_the_shipped_studies_byte_for_byte(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["init", "p"]) == 0
    _same_tree(_tree(tmp_path / "p" / "studies"), _truth())
    assert sorted(os.listdir(tmp_path)) == ["p"] and os.listdir(tmp_path / "p") == ["studies"]
    out = capsys.readouterr()
    assert out.err == ""
    lines = out.out.splitlines()
    assert lines[0].startswith(f"wrote {Path('p', 'studies')}{os.sep} ({len(_truth())} files: ")
    assert lines[-1] == "next: cd p && headdesign run"


def test_init_into_an_existing_folder_keeps_what_is_there(tmp_path, capsys):
    project = tmp_path / "my head"
    (project / "notes").mkdir(parents=True)
    (project / "notes" / "todo.txt").write_text("servo\n")
    assert main(["init", str(project)]) == 0
    assert (project / "notes" / "todo.txt").read_text() == "servo\n"
    _same_tree(_tree(project / "studies"), _truth())
    assert capsys.readouterr().out.splitlines()[-1] == f"next: cd {shlex.quote(str(project))} && headdesign run"


def test_init_here_says_run(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["init", "."]) == 0
    assert capsys.readouterr().out.splitlines()[-1] == "next: headdesign run"
    assert main(["init", "-q", str(tmp_path / "q")]) == 0
    assert capsys.readouterr().out == ""


def test_the_copy_is_ready_to_run_from_anywhere(tmp_path, monkeypatch):
    """Every path inside a shipped file is relative to that file: the copy loads with no file of
    the checkout, from another folder, as ``headdesign run`` loads it (every input before any work)."""
    import json

    from headdesign.cli.report_commands import studies_folder
    from headdesign.design import find_design_files, load_designs
    from headdesign.report import load_studies

    assert main(["init", "-q", str(tmp_path / "p")]) == 0
    copy = tmp_path / "p" / "studies"

    def strings(obj):
        if isinstance(obj, dict):
            for v in obj.values():
                yield from strings(v)
        elif isinstance(obj, list):
            for v in obj:
                yield from strings(v)
        elif isinstance(obj, str):
            yield obj

    for p in copy.rglob("*"):
        if p.suffix in (".toml", ".json"):
            doc = tomllib.loads(p.read_text(encoding="utf-8")) if p.suffix == ".toml" else json.loads(p.read_text(encoding="utf-8"))
            for s in strings(doc):
                assert not (os.path.isabs(s) or s.startswith("~") or str(ROOT) in s), f"{p}: {s!r} is not relative to the file"
    (tmp_path / "elsewhere").mkdir()
    monkeypatch.chdir(tmp_path / "elsewhere")
    assert len(load_designs(find_design_files(copy / "designs"))) >= 2
    assert len(load_studies(copy)) == len(list(STUDIES.glob("*.toml")))
    monkeypatch.chdir(tmp_path / "p")
    assert studies_folder(None).resolve() == copy.resolve()
    out = tmp_path / "urdf"
    assert main(["urdf", "-q", str(copy / "designs" / "bbcpd.toml"), "-o", str(out)]) == 0
    assert (out / "bbcpd.urdf").read_bytes() == (ROOT / "urdf" / "bbcpd.urdf").read_bytes()


def _refused(argv, tmp_path, capsys, *names):
    before = _snapshot(tmp_path)
    rc = main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert len(err) == 1 and "Traceback" not in err[0], err
    for name in names:
        assert name in err[0]
    assert _snapshot(tmp_path) == before, "written or changed"
    return err[0]


@pytest.mark.parametrize("kind", ["folder", "empty folder", "file", "dangling link"])
def test_init_refuses_an_existing_studies(tmp_path, capsys, kind):
    project = tmp_path / "p"
    project.mkdir()
    studies = project / "studies"
    if kind == "folder":
        studies.mkdir()
        (studies / "fig12.toml").write_text("# mine\n")
    elif kind == "empty folder":
        studies.mkdir()
    elif kind == "file":
        studies.write_text("mine\n")
    else:
        studies.symlink_to(tmp_path / "nowhere")
    line = _refused(["init", str(project)], tmp_path, capsys, str(studies))
    assert "already exists" in line


def test_init_refuses_a_file(tmp_path, capsys):
    (tmp_path / "p").write_text("a file\n")
    assert "is a file" in _refused(["init", str(tmp_path / "p")], tmp_path, capsys, str(tmp_path / "p"))
    _refused(["init", str(tmp_path / "p" / "q")], tmp_path, capsys, str(tmp_path / "p"))


def test_init_refuses_a_folder_it_cannot_write(tmp_path, capsys):
    if os.geteuid() == 0:
        pytest.skip("root writes into any folder")
    ro = tmp_path / "ro"
    ro.mkdir(mode=0o555)
    try:
        _refused(["init", str(ro / "p")], tmp_path, capsys, str(ro))
    finally:
        ro.chmod(0o755)


@pytest.mark.parametrize("existing", [False, True], ids=["new DIR", "existing DIR"])
def test_ctrl_c_during_the_copy_leaves_nothing(tmp_path, capsys, monkeypatch, existing):
    """Ctrl-C once every file is written in the staging folder, before it is moved into place:
    exit 130, and no ``studies/``, no staging folder, no DIR made."""
    from headdesign import _io

    project = tmp_path / "a" / "b"
    if existing:
        project.mkdir(parents=True)
    before = _snapshot(tmp_path)
    commit = _io.Outputs.commit

    def interrupted(self):
        commit(self)
        raise KeyboardInterrupt

    monkeypatch.setattr(_io.Outputs, "commit", interrupted)
    assert main(["init", str(project)]) == 130
    assert "interrupted" in capsys.readouterr().err
    assert _snapshot(tmp_path) == before


def test_a_write_failure_is_one_line_and_leaves_nothing(tmp_path, capsys, monkeypatch):
    """A disk that fills up half-way (the third file) names that file in the project."""
    calls = []
    replace = os.replace

    def full(src, dst):
        calls.append(dst)
        if len(calls) == 3:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return replace(src, dst)

    monkeypatch.setattr(os, "replace", full)
    line = _refused(["init", str(tmp_path / "p")], tmp_path, capsys, str(tmp_path / "p" / "studies"), os.strerror(errno.ENOSPC))
    assert ".tmp" not in line  # the staging folder is not what the user asked for
    assert not (tmp_path / "p").exists()


def test_a_failed_move_into_place_leaves_nothing(tmp_path, capsys, monkeypatch):
    def refuse(src, dst):
        raise OSError(errno.EXDEV, os.strerror(errno.EXDEV))

    monkeypatch.setattr(os, "rename", refuse)
    _refused(["init", str(tmp_path / "p")], tmp_path, capsys, str(tmp_path / "p" / "studies"))


def _pyproject() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))


def test_pyproject_lists_every_package_and_maps_the_studies():
    """The packages are listed (``packages.find`` cannot add the mapped one): a package of
    ``headdesign/`` missing from the list would be missing from the wheel."""
    from headdesign.cli.init_commands import SHIPPED

    st = _pyproject()["tool"]["setuptools"]
    on_disk = {".".join(p.parent.relative_to(ROOT).parts) for p in (ROOT / "headdesign").rglob("__init__.py")}
    assert on_disk <= set(st["packages"]), f"not in pyproject.toml's packages: {sorted(on_disk - set(st['packages']))}"
    assert st["package-dir"][SHIPPED] == "studies" and SHIPPED in st["packages"]
    assert st["package-data"][SHIPPED] == ["**/*"]


# -- the wheel, in a fresh venv ----------------------------------------------------------------

def _run(argv, cwd, env, timeout=900) -> subprocess.CompletedProcess:
    r = subprocess.run([str(a) for a in argv], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert r.returncode == 0, f"{' '.join(map(str, argv))} (in {cwd}): exit {r.returncode}\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}"
    return r


@pytest.mark.slow
def test_the_wheel_in_a_fresh_venv_ships_the_studies_and_runs_outside_the_checkout(tmp_path):
    """Build a wheel from (a copy of) this checkout, install it into a new venv with its
    dependencies (pip resolves them from the configured index: offline here), and in a folder
    outside the checkout: ``init``, ``urdf``, and the main job on a project trimmed to Fig. 12
    (the whole run takes minutes; this one seconds). Then the same venv with ``pip install -e``
    of the copy: ``init`` reads the checkout's ``studies/``. Step times are printed (-s)."""
    seconds = {}
    src = tmp_path / "src"  # built from a copy: setuptools writes build/ and *.egg-info beside the sources
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(".git", ".venv", "__pycache__", "*.pyc", "*.egg-info", "build", "dist",
                                                             ".pytest_cache", ".hypothesis", ".mutmut-cache", "mutants"))
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV", "PYTHONSTARTUP")}
    t = time.perf_counter()
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", tmp_path / "dist", src], tmp_path, env)
    seconds["wheel"] = time.perf_counter() - t
    (wheel,) = (tmp_path / "dist").glob("headdesign-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    shipped = {n.removeprefix("headdesign/project_studies/") for n in names if n.startswith("headdesign/project_studies/")}
    assert shipped == set(_truth()), f"missing: {sorted(set(_truth()) - shipped)}; extra: {sorted(shipped - set(_truth()))}"
    modules = {p.relative_to(src).as_posix() for p in (src / "headdesign").rglob("*.py")}
    assert modules <= set(names), f"not in the wheel: {sorted(modules - set(names))}"

    venv = tmp_path / "venv"
    try:
        t = time.perf_counter()
        _run([sys.executable, "-m", "venv", venv], tmp_path, env)
        seconds["venv"] = time.perf_counter() - t
        t = time.perf_counter()
        _run([venv / "bin" / "python", "-m", "pip", "install", "-q", wheel], tmp_path, env, timeout=1800)
        seconds["install with dependencies"] = time.perf_counter() - t
        env = {**env, "PATH": f"{venv / 'bin'}{os.pathsep}{env.get('PATH', '')}", "MPLBACKEND": "Agg"}
        work = tmp_path / "work"
        work.mkdir()
        assert not work.resolve().is_relative_to(ROOT.resolve())
        assert shutil.which("headdesign", path=env["PATH"]) == str(venv / "bin" / "headdesign")
        assert (venv / "bin" / "headdesign").read_text().splitlines()[0] == f"#!{venv / 'bin' / 'python'}"
        where = _run([venv / "bin" / "python", "-c", "import headdesign, importlib.resources as r, sysconfig; "
                      "print(headdesign.__file__); print(r.files('headdesign.project_studies').joinpath('fig12.toml')); "
                      "print(sysconfig.get_paths()['purelib'])"], work, env).stdout.splitlines()
        purelib = Path(where[2])
        assert purelib.is_relative_to(venv)
        for p in where[:2]:
            assert Path(p).is_relative_to(purelib) and not Path(p).is_relative_to(ROOT), where

        t = time.perf_counter()
        r = _run(["headdesign", "init", "proj"], work, env)
        seconds["init"] = time.perf_counter() - t
        assert r.stdout.splitlines()[-1] == "next: cd proj && headdesign run"
        _same_tree(_tree(work / "proj" / "studies"), _truth())
        t = time.perf_counter()
        _run(["headdesign", "urdf", "proj/studies/designs/bbcpd.toml", "-o", "out"], work, env)
        seconds["urdf"] = time.perf_counter() - t
        assert (work / "out" / "bbcpd.urdf").read_bytes() == (ROOT / "urdf" / "bbcpd.urdf").read_bytes()

        for p in (work / "proj" / "studies").glob("*.toml"):
            if p.name != "fig12.toml":
                p.unlink()
        t = time.perf_counter()
        r = _run(["headdesign", "run"], work / "proj", env)
        seconds["run (fig12 only)"] = time.perf_counter() - t
        assert "fig12.toml" in r.stdout and (work / "proj" / "report" / "README.md").is_file()
        assert (work / "proj" / "urdf" / "bbcpd.urdf").read_bytes() == (ROOT / "urdf" / "bbcpd.urdf").read_bytes()

        # the README's install, editable, of the same sources
        t = time.perf_counter()
        _run([venv / "bin" / "python", "-m", "pip", "install", "-q", "--no-deps", "-e", src], tmp_path, env)
        seconds["pip install -e (no deps)"] = time.perf_counter() - t
        (src / "studies" / "added_later.toml").write_text("# a file the editable install sees at once\n")
        _run(["headdesign", "init", "proj2"], work, env)
        want = {**_truth(), "added_later.toml": b"# a file the editable install sees at once\n"}
        _same_tree(_tree(work / "proj2" / "studies"), want)
        where = _run([venv / "bin" / "python", "-c", "import headdesign; print(headdesign.__file__)"], work, env).stdout.strip()
        assert Path(where).is_relative_to(src)
    finally:
        print("; ".join(f"{k} {v:.1f} s" for k, v in seconds.items()))
        shutil.rmtree(venv, ignore_errors=True)  # 1.5 GB of dependencies


def _renamed_package(tmp_path: Path) -> Path:
    """The CAD BBCPD's URDF as an exporter's ROS package: joints and optical frames renamed,
    meshes by package:// (the truth of the role map: the names given here)."""
    from headdesign.design import load_design
    from headdesign.design.urdf import write_urdf

    out = tmp_path / "gen"
    write_urdf(load_design(STUDIES / "designs" / "bbcpd_cad.toml"), out)
    pkg = tmp_path / "ws" / "eyes_description"
    (pkg / "urdf").mkdir(parents=True)
    shutil.copytree(out / "meshes" / "bbcpd_cad", pkg / "meshes")
    xml = (out / "bbcpd_cad.urdf").read_text(encoding="utf-8").replace('filename="meshes/bbcpd_cad/', 'filename="package://eyes_description/meshes/')
    for old, new in (("tilt", "neck_pitch"), ("left_pan", "eye_l_yaw"), ("right_pan", "eye_r_yaw"),
                     ("left_camera_optical", "cam_l_optical"), ("right_camera_optical", "cam_r_optical")):
        xml = xml.replace(f'"{old}"', f'"{new}"')
    (pkg / "urdf" / "head.urdf").write_text(xml, encoding="utf-8")
    return pkg


def test_init_urdf_maps_an_exported_package_and_its_studies_load(tmp_path, capsys, monkeypatch):
    from headdesign.checks import load_study
    from headdesign.design import load_design

    pkg = _renamed_package(tmp_path)
    monkeypatch.chdir(tmp_path)
    assert main(["init", "p", "--urdf", str(pkg), "--name", "eyes"]) == 0
    out = capsys.readouterr().out
    studies = tmp_path / "p" / "studies"
    d = load_design(studies / "designs" / "eyes.toml")
    assert set(d.roles) == {"tilt", "left_pan", "right_pan"}
    text = (studies / "designs" / "eyes.toml").read_text(encoding="utf-8")
    assert 'joints = { tilt = "neck_pitch", left_pan = "eye_l_yaw", right_pan = "eye_r_yaw" }' in text
    assert 'cameras = { left = "cam_l_optical", right = "cam_r_optical" }' in text
    assert "tilt = neck_pitch" in out and "check it" in out  # the map printed, with its reasons
    assert (studies / "designs" / "eyes_description" / "meshes" / "camera.stl").is_file()
    assert load_study(studies / "pid_eyes.toml") and load_study(studies / "envelope_eyes.toml")


def test_init_urdf_refusals_write_nothing(tmp_path, capsys, monkeypatch):
    pkg = _renamed_package(tmp_path)
    monkeypatch.chdir(tmp_path)
    shutil.copy(pkg / "urdf" / "head.urdf", pkg / "urdf" / "other.urdf")
    assert main(["init", "p", "--urdf", str(pkg), "--name", "eyes"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "eyes_description" in err[0] and "2 URDF files" in err[0]
    assert main(["init", "p", "--urdf", str(tmp_path / "nope")]) == 2
    assert "not found" in capsys.readouterr().err
    (pkg / "urdf" / "other.urdf").unlink()
    # a URDF with no joint about the lateral axis: no tilt to map
    xml = (pkg / "urdf" / "head.urdf").read_text(encoding="utf-8").replace('<axis xyz="0.0 -1.0 0.0"/>', '<axis xyz="1.0 0.0 0.0"/>')
    (pkg / "urdf" / "head.urdf").write_text(xml, encoding="utf-8")
    assert main(["init", "p", "--urdf", str(pkg), "--name", "eyes"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "lateral" in err[0] and "head.urdf" in err[0]
    assert not (tmp_path / "p").exists()


def test_init_urdf_keeps_package_uris_resolving_and_finds_the_srdf(tmp_path, capsys, monkeypatch):
    """Romeo from example-robot-data names its meshes package://example-robot-data/robots/...:
    the copy goes where those names still resolve, and its SRDF is named. A neck: its yaw above
    its pitch, a pan-tilt unit (no cameras: none is an optical frame)."""
    from headdesign.design import load_design
    from headdesign.dynamics.model import example_robot_urdf

    monkeypatch.chdir(tmp_path)
    assert main(["init", "r", "--urdf", str(example_robot_urdf("romeo_description/urdf/romeo.urdf"))]) == 0
    d = tmp_path / "r" / "studies" / "designs"
    text = (d / "romeo.toml").read_text(encoding="utf-8")
    assert 'urdf = "example-robot-data/robots/romeo_description/urdf/romeo.urdf"' in text
    assert 'srdf = "example-robot-data/robots/romeo_description/srdf/romeo.srdf"' in text
    assert 'joints = { tilt = "HeadPitch", left_pan = "NeckYaw" }' in text
    design = load_design(d / "romeo.toml")  # every collision mesh resolves in the copy
    assert set(design.roles) == {"tilt", "left_pan"}


def test_the_report_lists_a_projects_urdf_head(tmp_path, monkeypatch, capsys):
    """A project made with --urdf: the report's designs section names the URDF head, its roles
    (the names the exported URDF gave them) and its links' total mass (the URDF's own masses)."""
    import yourdfpy

    from headdesign.design import find_design_files
    from headdesign.design.design_file import find_urdf_design_files
    from headdesign.design.report_section import design_section

    pkg = _renamed_package(tmp_path)
    monkeypatch.chdir(tmp_path)
    assert main(["init", "p", "--urdf", str(pkg), "--name", "eyes", "-q"]) == 0
    d = tmp_path / "p" / "studies" / "designs"
    assert [p.name for p in find_urdf_design_files(d)] == ["eyes.toml"]
    assert "eyes.toml" not in [p.name for p in find_design_files(d)]  # its URDF is given, never generated
    md = design_section(find_design_files(d) + find_urdf_design_files(d)).markdown
    block = md[md.index("### `eyes` — a URDF head"):]
    urdf = yourdfpy.URDF.load(str(pkg / "urdf" / "head.urdf"), build_scene_graph=False, load_meshes=False)
    total = sum(link.inertial.mass for link in urdf.robot.links if link.inertial is not None and link.inertial.mass)
    assert f"{total:.4g} kg in all" in block
    assert "tilt = `neck_pitch`, left_pan = `eye_l_yaw`, right_pan = `eye_r_yaw`" in block
