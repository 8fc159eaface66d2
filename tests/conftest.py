"""Shared fixtures: the shipped designs, their models, and the Fig. 12 study (run once)."""

from __future__ import annotations

import shutil
from pathlib import Path

import matplotlib
import pytest

matplotlib.use("Agg")

ROOT = Path(__file__).resolve().parents[1]
STUDIES = ROOT / "studies"
DESIGNS = STUDIES / "designs"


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
