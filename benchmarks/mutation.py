"""How much of the physics the tests hold: mutation testing with mutmut, and three semantic
mutations a review made by hand. Not part of CI (it runs the tests once per mutant).

Usage::

    pip install mutmut           # 3.x
    python benchmarks/mutation.py [--rev REV] [--groups design dynamics servo geometry bench] [--modules design/inertia.py ...] [--max-children N]
    python benchmarks/mutation.py --semantic [--rev REV]

The checkout at ``REV`` (default: the working tree's HEAD commit) is copied to a temporary
folder outside the checkout, mutmut mutates the physics and servo modules there and runs the
tests that cover each mutant (the ``slow`` ones left out: fault injection and the closed loop
through a process add nothing on these modules but hours). Prints, per module, the mutants
killed, survived, timed out and the mutation score ``killed / (killed + survived + timeout +
not covered)``; ``--survivors`` lists the surviving mutants.

``--semantic`` applies, one at a time, the three mutations of the review (the drive torque cut
by 30 %, both cameras 5 mm up on their pose modules, Coulomb friction halved) and prints which
tests fail for each (the target: at least three, saying what is wrong).
"""

from __future__ import annotations

import argparse
import json
import os
import random
import re
import shutil
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

GROUPS = {
    "design": (["headdesign/design/inertia.py", "headdesign/design/assembly.py", "headdesign/design/components.py"],
               ["tests/test_inertia.py", "tests/test_design.py", "tests/test_urdf.py", "tests/test_geometry_independent.py",
                "tests/test_torque.py", "tests/test_fig12.py", "tests/test_frozen.py"]),
    "dynamics": (["headdesign/dynamics/model.py", "headdesign/dynamics/torque.py", "headdesign/dynamics/load_properties.py",
                  "headdesign/dynamics/inertial_basis.py", "headdesign/dynamics/regressor.py"],
                 ["tests/test_model.py", "tests/test_torque.py", "tests/test_batch.py", "tests/test_trajectory.py",
                  "tests/test_fig12.py", "tests/test_geometry_independent.py", "tests/test_urdf.py"]),
    "servo": (["headdesign/servo/parameters.py", "headdesign/servo/servo_load.py", "headdesign/servo/_loop.py",
               "headdesign/servo/simulate.py", "headdesign/servo/linear.py", "headdesign/servo/step_metrics.py",
               "headdesign/servo/tune.py", "headdesign/servo/identify.py"],
              ["tests/test_servo_model.py", "tests/test_servo_independent.py", "tests/test_servo_move_bound.py",
               "tests/test_servo_identify.py", "tests/test_servo_identify_units.py", "tests/test_servo_tune_units.py",
               "tests/test_frozen.py"]),
    "geometry": (["headdesign/design/mesh.py", "headdesign/collision/model.py", "headdesign/collision/clearance.py",
                  "headdesign/checks/clearance.py"],
                 ["tests/test_mesh.py", "tests/test_collision.py", "tests/test_clearance_checks.py", "tests/test_cad_design.py"]),
    "bench": (["headdesign/gaze/shift_tracking.py", "headdesign/gaze/sources.py"],
              ["tests/test_shift_tracking.py", "tests/test_camera_sources.py"]),
    "view": (["headdesign/viewer/motions.py", "headdesign/viewer/app.py", "headdesign/collision/scene.py",
              "headdesign/drawing/views.py", "headdesign/design/scene3d.py"],
             ["tests/test_viewer.py", "tests/test_drawing.py", "tests/test_clearance_checks.py", "tests/test_scene3d.py"]),
}
"""The review's physics and servo modules (model, torque, batch, inertia, assembly, servo model,
tune, identify) in the package's layout by stage, each group with the tests of its stage that
run in seconds. The CLI, report, envelope, sweep and tuning-study tests take minutes and are left
out (and, for the design modules, the servo tests, which only load the shipped designs), so the
score is a floor: a mutant only they would kill counts as alive."""

MODULES = [m for mods, _ in GROUPS.values() for m in mods]

SEMANTIC = {
    "drive torque cut by 30 %": ("headdesign/servo/_loop.py",
                                 '    w_drive = np.where(limited, p["gear_efficiency"] * N * Kt * p["current_limit_A"] * np.sign(i0), c.kv * u_eff)',
                                 '    w_drive = 0.7 * np.where(limited, p["gear_efficiency"] * N * Kt * p["current_limit_A"] * np.sign(i0), c.kv * u_eff)'),
    "both cameras 5 mm up on their pose modules": ("headdesign/design/assembly.py",
                                                   'parts.append(_place(f"{side}_camera", cam, link, pin.SE3(I3, oc_in_link - oc)))',
                                                   'parts.append(_place(f"{side}_camera", cam, link, pin.SE3(I3, oc_in_link - oc + np.array([0.0, 0.0, 0.005]))))'),
    "Coulomb friction halved": ("headdesign/servo/_loop.py",
                                '    fric = np.where(moving, p["coulomb_friction_Nm"] * np.sign(omega), p["coulomb_friction_Nm"] * np.sign(net_at_rest))',
                                '    fric = 0.5 * np.where(moving, p["coulomb_friction_Nm"] * np.sign(omega), p["coulomb_friction_Nm"] * np.sign(net_at_rest))'),
}


def checkout(rev: str, where: Path) -> Path:
    """``git archive`` of ``rev`` unpacked in ``where``."""
    where.mkdir(parents=True)
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev], check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(where)], input=archive, check=True)
    return where


def all_mutants(src: Path, env: dict) -> list[str]:
    """Every mutant's name: mutmut generates them, then refuses a filter that matches none."""
    subprocess.run([sys.executable, "-m", "mutmut", "run", "__no_such_mutant__"], cwd=src, env=env, capture_output=True, text=True)
    return sorted(k for f in (src / "mutants").rglob("*.meta") for k in json.loads(f.read_text())["exit_code_by_key"])


def sample_mutants(names: list[str], per_module: int, seed: int = 0) -> list[str]:
    """``per_module`` mutants drawn at random (seeded) from each module's."""
    by_mod: dict[str, list[str]] = {}
    for n in names:
        by_mod.setdefault(n.split(".x_")[0].split(".xǁ")[0], []).append(n)
    rng = random.Random(seed)
    return sorted(x for ns in by_mod.values() for x in rng.sample(ns, min(per_module, len(ns))))


def run_mutmut(src: Path, modules: list[str], tests: list[str], children: int, sample: int = 0) -> tuple[dict[str, Counter], list[str]]:
    tests = [t for t in tests if (src / t).is_file()]
    config = "\n[tool.mutmut]\n" + f"source_paths = {modules!r}\n".replace("'", '"') + (
        f"pytest_add_cli_args_test_selection = {tests!r}\n".replace("'", '"') +
        'pytest_add_cli_args = ["-p", "no:cacheprovider", "-q", "-m", "not slow", "-n", "0"]\n'
        'also_copy = ["headdesign/", "studies/", "urdf/", "report/", "README.md", ".ci/", "benchmarks/"]\n')
    with open(src / "pyproject.toml", "a", encoding="utf-8") as f:
        f.write(config)
    env = {**os.environ, "MPLBACKEND": "Agg"}
    chosen = sample_mutants(all_mutants(src, env), sample) if sample else []
    run = subprocess.run([sys.executable, "-m", "mutmut", "run", "--max-children", str(children), *chosen], cwd=src, env=env,
                         capture_output=True, text=True)
    if run.returncode:
        tail = "\n".join((run.stdout + run.stderr).replace("\r", "\n").splitlines()[-15:])
        raise SystemExit(f"mutmut failed (exit {run.returncode}):\n{tail}")
    out = subprocess.run([sys.executable, "-m", "mutmut", "results", "--all", "true"], cwd=src, env=env, check=True,
                         capture_output=True, text=True).stdout
    per: dict[str, Counter] = {}
    survivors = []
    keep = set(chosen)
    for line in out.splitlines():
        m = re.match(r"\s*(headdesign\.[\w.]+?)\.(x_|xǁ)\S*__mutmut_\d+: (.+)$", line)
        if m and (not keep or line.split(":")[0].strip() in keep):
            per.setdefault(m.group(1), Counter())[m.group(3).strip()] += 1
            if m.group(3).strip() != "killed":
                survivors.append(line.strip())
    return per, survivors


def score(c: Counter) -> float:
    total = sum(c.values())
    return c["killed"] / total if total else float("nan")


def semantic(src: Path) -> None:
    for name, (rel, old, new) in SEMANTIC.items():
        f = src / rel
        text = f.read_text(encoding="utf-8")
        assert text.count(old) == 1, f"{rel}: the line of '{name}' is not there once"
        f.write_text(text.replace(old, new), encoding="utf-8")
        try:
            r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-m", "not slow", "tests/"], cwd=src, capture_output=True, text=True, env={**os.environ, "MPLBACKEND": "Agg"})
        finally:
            f.write_text(text, encoding="utf-8")
        failed = [ln.split(" - ")[0].removeprefix("FAILED ") for ln in r.stdout.splitlines() if ln.startswith("FAILED")]
        print(f"{name}: {len(failed)} tests fail" + ("" if len(failed) >= 3 else "  (target: at least 3)"))
        for t in failed:
            print(f"    {t}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rev", default="HEAD", help="the commit whose code and tests are mutated (default HEAD)")
    ap.add_argument("--groups", nargs="*", choices=list(GROUPS), help="module groups to mutate (default: all)")
    ap.add_argument("--modules", nargs="*", help="only these module paths below the checkout")
    ap.add_argument("--tests", nargs="*", help="test files to run the mutants against (default: the group's)")
    ap.add_argument("--max-children", type=int, default=2)
    ap.add_argument("--sample", type=int, default=0, metavar="N", help="run N mutants drawn at random from each module (default: all)")
    ap.add_argument("--semantic", action="store_true", help="run the three semantic mutations instead")
    ap.add_argument("--survivors", action="store_true", help="list the surviving mutants")
    args = ap.parse_args()
    rev = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", args.rev], capture_output=True, text=True).stdout.strip()
    with tempfile.TemporaryDirectory(prefix="headdesign-mutation-") as tmp:
        if args.semantic:
            semantic(checkout(args.rev, Path(tmp) / "src"))
            return 0
        wanted = {m if m.startswith("headdesign/") else f"headdesign/{m}" for m in args.modules} if args.modules else None
        per: dict[str, Counter] = {}
        survivors: list[str] = []
        t0 = time.perf_counter()
        for name in args.groups or list(GROUPS):
            modules, tests = GROUPS[name]
            modules = [m for m in modules if wanted is None or m in wanted]
            if not modules:
                continue
            src = checkout(args.rev, Path(tmp) / name)
            modules = [m for m in modules if (src / m).is_file()]
            t1 = time.perf_counter()
            p, s = run_mutmut(src, modules, args.tests or tests, args.max_children, args.sample)
            print(f"[{name}: {sum(sum(c.values()) for c in p.values())} mutants in {(time.perf_counter() - t1) / 60:.1f} min]",
                  file=sys.stderr, flush=True)
            per.update(p)
            survivors += s
            shutil.rmtree(src, ignore_errors=True)
        wall = time.perf_counter() - t0
    what = f"{args.sample} mutants drawn per module" if args.sample else "every mutant"
    print(f"mutation score at {rev} (mutmut, {what}, each group against its stage's fast tests, not the slow ones), "
          f"{wall / 60:.1f} min on {args.max_children} workers")
    print(f"{'module':<42} {'mutants':>8} {'killed':>7} {'survived':>9} {'timeout':>8} {'other':>6} {'score':>7}")
    total = Counter()
    for mod in sorted(per):
        c = per[mod]
        total += c
        other = sum(v for k, v in c.items() if k not in ("killed", "survived", "timeout"))
        print(f"{mod:<42} {sum(c.values()):>8} {c['killed']:>7} {c['survived']:>9} {c['timeout']:>8} {other:>6} {score(c):>7.1%}")
    print(f"{'all':<42} {sum(total.values()):>8} {total['killed']:>7} {total['survived']:>9} {total['timeout']:>8} "
          f"{sum(v for k, v in total.items() if k not in ('killed', 'survived', 'timeout')):>6} {score(total):>7.1%}")
    if args.survivors:
        print("\n".join(survivors))
    return 0


if __name__ == "__main__":
    sys.exit(main())
