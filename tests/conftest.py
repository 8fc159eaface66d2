"""Shared fixtures: the shipped designs, their models, and the Fig. 12 study (run once)."""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass
from pathlib import Path

import matplotlib
import pytest

matplotlib.use("Agg")

ROOT = Path(__file__).resolve().parents[1]
STUDIES = ROOT / "studies"
DESIGNS = STUDIES / "designs"


def write_random_gaze_study(path: Path, rng_seed: int, seed: int, extra: str = "") -> tuple:
    """A ``kind = "gaze"`` study of the BBCPD at ``path`` with camera and servo-zero errors
    drawn at random (the size of the paper's Table 1: ±3 deg, ±20 mm, ±25 deg), ``seed`` its
    own, ``extra`` appended tables. Returns the errors in file units: (rotations (2, 3) deg,
    offsets (2, 3) mm, zeros (3,) deg)."""
    import numpy as np

    rng = np.random.default_rng(rng_seed)
    rot = rng.uniform(-3, 3, (2, 3)).round(2).tolist()
    off = rng.uniform(-20, 20, (2, 3)).round(2).tolist()
    zero = rng.uniform(-25, 25, 3).round(1).tolist()
    path.write_text(f'''schema_version = 1
kind = "gaze"
design = "{(DESIGNS / "bbcpd.toml").as_posix()}"
gains = "{(STUDIES / "gains" / "bbcpd_tuning.json").as_posix()}"
[errors]
left_camera_rotation_deg = {rot[0]}
left_camera_offset_mm = {off[0]}
right_camera_rotation_deg = {rot[1]}
right_camera_offset_mm = {off[1]}
servo_zero_deg = {{ tilt = {zero[0]}, left_pan = {zero[1]}, right_pan = {zero[2]} }}
seed = {seed}
''' + extra)
    return rot, off, zero


@pytest.fixture(scope="session")
def root() -> Path:
    return ROOT


@pytest.fixture(scope="session")
def bbcpd():
    from headdesign.design import load_design

    return load_design(DESIGNS / "bbcpd.toml")


@pytest.fixture(scope="session")
def low_cog():
    from headdesign.design import load_design

    return load_design(DESIGNS / "low_cog.toml")


@pytest.fixture(scope="session", params=["bbcpd", "low_cog"])
def design(request, bbcpd, low_cog):
    return {"bbcpd": bbcpd, "low_cog": low_cog}[request.param]


@pytest.fixture(scope="session")
def fig12_result():
    from headdesign.checks import run_fig12
    from headdesign.checks import load_study

    return run_fig12(load_study(STUDIES / "fig12.toml"))


@pytest.fixture
def design_dir(tmp_path) -> Path:
    """A writable copy of studies/designs for bad-input cases."""
    d = tmp_path / "designs"
    shutil.copytree(DESIGNS, d)
    return d


@pytest.fixture(autouse=True)
def _state_dir(tmp_path_factory, monkeypatch):
    """Bus journals (headdesign.servo.journal) go to a folder of the test run, not ~/.local/state."""
    monkeypatch.setenv("HEADDESIGN_STATE_DIR", str(tmp_path_factory.getbasetemp() / "state"))


@dataclass(frozen=True)
class MainJob:
    """One ``headdesign run`` of a copy of ``studies/`` (its report, URDFs, exit code and output)."""

    folder: Path
    rc: int
    stdout: str
    stderr: str

    @property
    def report(self) -> Path:
        return self.folder / "report"

    @property
    def urdf(self) -> Path:
        return self.folder / "urdf"


def _shared_folder(tmp_path_factory) -> Path:
    """A folder every xdist worker of this session sees (the session's base temp's parent under
    xdist, as pytest-xdist documents; the base temp itself otherwise)."""
    base = tmp_path_factory.getbasetemp()
    return base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base


@pytest.fixture(scope="session")
def main_job(tmp_path_factory) -> MainJob:
    """The main job, run once per test session as a user runs it — the installed ``headdesign
    run`` in a folder outside the checkout holding a copy of ``studies/`` — for every test that
    reads its outputs. Under pytest-xdist the first worker to ask runs it while holding a lock;
    the others wait for the lock and read what it wrote."""
    import fcntl
    import json
    import subprocess
    import sys

    shared = _shared_folder(tmp_path_factory)
    folder = shared / "main_job"
    with open(shared / "main_job.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        done = shared / "main_job.json"
        if not done.exists():
            shutil.copytree(STUDIES, folder / "studies")
            env = {**os.environ, "MPLBACKEND": "Agg"}
            r = subprocess.run([str(Path(sys.executable).with_name("headdesign")), "run"], cwd=folder / "studies", env=env,
                               capture_output=True, text=True, timeout=3600)
            done.write_text(json.dumps({"rc": r.returncode, "stdout": r.stdout, "stderr": r.stderr}))
        out = json.loads(done.read_text())
    return MainJob(folder, out["rc"], out["stdout"], out["stderr"])
