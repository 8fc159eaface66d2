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
    """The commands of every README block marked ``<!-- readme-example -->`` (continuations joined)."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    blocks = re.findall(r"<!-- readme-example -->\s*```sh\n(.*?)```", text, re.S)
    assert blocks, "README.md has no <!-- readme-example --> block"
    return [c.strip() for b in blocks for c in b.replace("\\\n", " ").splitlines() if c.strip() and not c.startswith("#")]


def _tree(d: Path) -> dict:
    return {str(p.relative_to(d)): hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(d.rglob("*")) if p.is_file()}


def chains(commands: list[str], project: Path) -> list[list[str]]:
    """The commands grouped so that a command runs after the earlier ones it reads from: a command
    joins the chain of an earlier one when it names a path that is not in the project and that
    the earlier one names too (``my_run.csv``), or one inside a folder the earlier one names
    (``logs/tilt_step_1deg.csv`` after ``-o logs``). Chains are independent of each other."""
    def paths(cmd):  # the tokens that look like paths: with a folder, an extension, or after -o
        tokens = [t.strip("'\"") for t in re.split(r"[\s>]+", cmd) if t]
        return {t for prev, t in zip(["", *tokens], tokens) if not t.startswith("-")
                and ("/" in t or re.search(r"\.[a-z]{2,4}$", t) or prev in ("-o", "--output"))}

    out: list[list[str]] = []
    owner: dict[str, int] = {}
    for cmd in commands:
        mine = paths(cmd)
        deps = {owner[t] for t in mine if t in owner and not (project / t).exists()}
        deps |= {owner[d] for t in mine for d in owner if "/" in t and t.startswith(d + "/") and not (project / t).exists()}
        if deps:
            k = min(deps)
            for j in sorted(deps - {k}, reverse=True):  # two chains joined by this command become one
                out[k].extend(out[j])
                out[j] = []
        else:
            k = len(out)
            out.append([])
        out[k].append(cmd)
        for t in mine:
            owner.setdefault(t, k)
    return [c for c in out if c]


def test_chains_keep_each_command_after_what_it_reads(tmp_path):
    (tmp_path / "studies").mkdir()
    got = chains(["printf 'x' > my_run.csv", "a --csv my_run.csv --json run.json", "b -o logs", "c studies",
                  "d logs/one.csv --json id.json"], tmp_path)
    assert got == [["printf 'x' > my_run.csv", "a --csv my_run.csv --json run.json"], ["b -o logs", "d logs/one.csv --json id.json"],
                   ["c studies"]]


def test_the_readme_examples_run_from_a_folder_outside_the_checkout(tmp_path):
    from concurrent.futures import ThreadPoolExecutor

    project = tmp_path / "myhead"
    shutil.copytree(STUDIES, project / "studies")
    checkout = {d: _tree(ROOT / d) for d in ("report", "urdf", "studies")}
    env = {**os.environ, "PATH": f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}", "MPLBACKEND": "Agg"}
    commands = readme_examples()
    assert len(commands) >= 8

    def run_chain(chain):
        for cmd in chain:
            r = subprocess.run(["bash", "-c", cmd], cwd=project, env=env, capture_output=True, text=True, timeout=600)
            if r.returncode != 0 or "Traceback" in r.stderr:
                return f"{cmd}\nexit {r.returncode}\n{r.stderr[-2000:]}"
        return None

    groups = chains(commands, project)
    assert sum(map(len, groups)) == len(commands)
    with ThreadPoolExecutor(max_workers=len(groups)) as pool:  # independent chains side by side, the OS sharing the cores
        failures = [f for f in pool.map(run_chain, groups) if f]
    assert not failures, "\n\n".join(failures)
    for out in ("urdf/bbcpd.urdf", "urdf/low_cog.urdf", "fig12.json", "fig12_tilt_torque.png", "romeo.json", "run.json",
                "logs/tilt_step_10deg.csv", "identified.json", "identified.toml", "firmware.json", "envelope.xml", "envelope.json",
                "sweep.parquet", "sweep_bbcpd.png", "my_head/urdf/bbcpd_cad.urdf", "my_head/urdf/meshes/bbcpd_cad/camera.stl",
                "byoh/studies/designs/my_head.toml", "byoh/studies/designs/my_head/urdf/bbcpd_cad.urdf", "byoh/tuning.json",
                "byoh/envelope.xml"):
        assert (project / out).is_file(), f"{out} was not written"
    assert not (project / "report").exists(), "an ad-hoc run wrote into report/"
    assert {d: _tree(ROOT / d) for d in ("report", "urdf", "studies")} == checkout, "a README example wrote into the checkout"
