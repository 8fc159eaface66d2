"""The README's examples, run as written with the installed ``headdesign``, from a folder outside
the checkout that holds a copy of ``studies/`` (as a user's own project would): every command
exits 0, writes what it says, and nothing is written into the checkout (its ``report/`` and
``urdf/`` included)."""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

from conftest import ROOT, STUDIES

BIN = Path(sys.executable).parent


def readme_examples() -> list[str]:
    """The commands of the README block marked ``<!-- readme-example -->`` (continuations joined)."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    m = re.search(r"<!-- readme-example -->\s*```sh\n(.*?)```", text, re.S)
    assert m, "README.md has no <!-- readme-example --> block"
    return [c.strip() for c in m.group(1).replace("\\\n", " ").splitlines() if c.strip() and not c.startswith("#")]


def _tree(d: Path) -> dict:
    return {str(p.relative_to(d)): hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(d.rglob("*")) if p.is_file()}


def test_the_readme_examples_run_from_a_folder_outside_the_checkout(tmp_path):
    project = tmp_path / "myhead"
    shutil.copytree(STUDIES, project / "studies")
    checkout = {d: _tree(ROOT / d) for d in ("report", "urdf", "studies")}
    env = {**os.environ, "PATH": f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}", "MPLBACKEND": "Agg"}
    commands = readme_examples()
    assert len(commands) >= 8
    for cmd in commands:
        r = subprocess.run(["bash", "-c", cmd], cwd=project, env=env, capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, f"{cmd}\nexit {r.returncode}\n{r.stderr[-2000:]}"
        assert "Traceback" not in r.stderr, cmd
    for out in ("urdf/bbcpd.urdf", "urdf/low_cog.urdf", "fig12.json", "fig12_tilt_torque.png", "romeo.json", "run.json",
                "logs/tilt_step_10deg.csv", "identified.json", "identified.toml", "firmware.json", "envelope.xml", "envelope.json",
                "sweep.csv", "sweep_bbcpd.png"):
        assert (project / out).is_file(), f"{out} was not written"
    assert not (project / "report").exists(), "an ad-hoc run wrote into report/"
    assert {d: _tree(ROOT / d) for d in ("report", "urdf", "studies")} == checkout, "a README example wrote into the checkout"
