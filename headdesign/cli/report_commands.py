"""``headdesign report`` and ``headdesign run`` (the main job)."""

from __future__ import annotations

import sys
from pathlib import Path

from ..errors import InputError
from ..parallel import default_workers
from ._common import EXIT_FAILED, EXIT_OK, say
from .design_commands import stage_urdfs


def studies_folder(given: str | None) -> Path:
    """The studies folder: the one given, or the ``studies/`` of the current folder or the
    nearest folder above it that has one (as git finds its repository)."""
    if given is not None:
        p = Path(given)
        if not p.is_dir():
            raise InputError(None, "--studies", f"{given}: not a folder")
        return p
    here = Path.cwd()
    for d in (here, *here.parents):
        if (d / "studies").is_dir():
            return d / "studies"
    raise InputError(None, "--studies", f"no studies/ folder in {here} or any folder above it; give --studies FOLDER")


def _beside(studies: Path, given: str | None, name: str) -> Path:
    """An output folder: the one given, or ``name`` beside the studies folder."""
    return Path(given) if given is not None else studies.resolve().parent / name


def cmd_report(args, with_urdfs: bool = False) -> int:
    """Run every study, then write the report (and, for ``run``, the designs' URDFs), all
    staged and moved into place together; with ``--check``, compare instead of writing."""
    import tempfile
    import time

    from .._io import Outputs
    from ..checks import Fig12Study
    from ..design import find_design_files, load_design, load_designs
    from ..design.design_file import find_urdf_design_files
    from ..report import compare_reports, load_studies, run_loaded_studies, stage_report
    from ..servo import IdentifyStudy

    studies = studies_folder(args.studies)
    report = _beside(studies, args.report, "report")
    check = getattr(args, "check", False)
    committed = report / "README.md"
    if check and not committed.is_file():
        raise InputError(committed, "--check", "no committed report to compare with")
    design_files = find_design_files(studies / "designs")
    designs = load_designs(design_files)  # every input validated before anything runs
    urdf_design_files = find_urdf_design_files(studies / "designs")  # given as URDFs: none generated
    for p in urdf_design_files:
        load_design(p)
    loaded = load_studies(studies)
    outputs = Outputs()
    t0 = time.perf_counter()
    stages = []
    with _Progress(len(loaded), t0, args.quiet) as progress:
        if with_urdfs:
            progress("urdf: the designs' URDFs")
            stage_urdfs(designs, _beside(studies, args.urdf_dir, "urdf"), outputs)
            stages.append(("urdf/", time.perf_counter() - t0, f"{len(designs)} designs"))
        t = time.perf_counter()
        runs = run_loaded_studies(loaded, args.workers, progress)
        stages.append(("studies (wall)", time.perf_counter() - t, f"{len(runs)} studies, {args.workers or default_workers()} at once"))
        progress("report: the sections and their figures")
        t = time.perf_counter()
        results = [(r.study, r.result) for r in runs]
        pieces = {k: r.piece for k, r in enumerate(runs) if r.piece is not None}
        if check:
            with tempfile.TemporaryDirectory(prefix="headdesign-check-") as tmp:
                readme = stage_report(results, design_files + urdf_design_files, Path(tmp) / report.name, outputs, pieces)
                differences = compare_reports(outputs.staged_text(readme), committed.read_text(encoding="utf-8"))
            outputs.discard()
        else:
            readme = stage_report(results, design_files + urdf_design_files, report, outputs, pieces)
            outputs.commit()
        stages.append(("report/", time.perf_counter() - t, "compared" if check else f"{len(outputs)} files"))
    _closing_table(runs, stages, time.perf_counter() - t0, args.quiet)
    failed = [f"{s.path}: fit: does not reproduce the paper within tolerance" for s, r in results if isinstance(s, Fig12Study) and not r.within_tolerance]
    failed += [f"{s.path}: identification does not recover the hidden model within tolerance" for s, r in results
               if isinstance(s, IdentifyStudy) and not r.recovered]
    if check:
        for d in differences:
            print(f"{committed}: {d}", file=sys.stderr)
        if differences:
            failed.append(f"{committed}: differs from what the code generates in {len(differences)} place(s); run `headdesign run`")
        else:
            say(f"{committed} is what the code generates", args.quiet)
    else:
        say(f"wrote {readme} and {len(outputs) - 1} more file(s)", args.quiet)
    for f in failed:
        print(f, file=sys.stderr)
    # PID studies may legitimately report a servo that cannot meet the spec (the low-CoG tilt):
    # the report says so; `headdesign tune` exits 1 for it.
    return EXIT_FAILED if failed else EXIT_OK


class _Progress:
    """Each step as it starts, with the time since the run began; on a terminal a bar of the
    studies done (tqdm). Nothing with ``--quiet``."""

    def __init__(self, n: int, t0: float, quiet: bool):
        self.n, self.t0, self.quiet, self.bar = n, t0, quiet, None

    def __enter__(self):
        if not self.quiet:
            from tqdm import tqdm

            self.bar = tqdm(total=self.n, desc="studies", unit="study", file=sys.stdout, disable=None, leave=False,
                            bar_format="{desc} {n_fmt}/{total_fmt} |{bar:20}| {elapsed}")
        return self

    def __call__(self, line: str) -> None:
        if self.quiet:
            return
        import time

        from tqdm import tqdm

        tqdm.write(f"[{time.perf_counter() - self.t0:6.1f} s] {line}", file=sys.stdout)
        sys.stdout.flush()
        if ": done in " in line and self.bar is not None:
            self.bar.update()

    def __exit__(self, *exc):
        if self.bar is not None:
            self.bar.close()
        return False


def _closing_table(runs, stages, total_s: float, quiet: bool) -> None:
    """One table: each study's time (in its worker) and what it found; then the stages of the
    run (wall time) and the total."""
    if quiet:
        return
    from ..report import study_outcome

    rows = [(Path(r.study.path).name, f"{r.seconds:.1f}", study_outcome(r.study, r.result)) for r in runs]
    rows += [(name, f"{secs:.1f}", what) for name, secs, what in stages]
    rows.append(("total (wall)", f"{total_s:.1f}", ""))
    w0, w1 = max(len("study"), *(len(r[0]) for r in rows)), max(len("s"), *(len(r[1]) for r in rows))
    print(f"{'study':<{w0}}  {'s':>{w1}}  result")
    print(f"{'-' * w0}  {'-' * w1}  {'-' * 6}")
    for k, (name, secs, outcome) in enumerate(rows):
        if k == len(runs):
            print(f"{'-' * w0}  {'-' * w1}")
        print(f"{name:<{w0}}  {secs:>{w1}}  {outcome}".rstrip())


def cmd_run(args) -> int:
    return cmd_report(args, with_urdfs=True)
