"""Running a report's studies: every study validated first, then run in parallel processes.

Studies do not depend on each other's results, so each runs in its own task on a local process
pool (a worker per CPU; started from a fresh server process, never forked), the costliest kinds
first so that the last to finish is a short one. Inside a worker a study's own chunked work runs
in-process (two levels of pools on two cores would only oversubscribe them), and an artefact
two studies need (the tuned gains an envelope names, a gaze shift's BVP) is computed once for
the run (:mod:`headdesign._shared`). Each study's steps are reported as they happen; the
results come back in the studies' order, the same numbers on any number of workers.
"""

from __future__ import annotations

import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from .. import _shared, parallel
from ..checks import EnvelopeStudy, SweepStudy, load_study, run_study
from ..errors import StudyError
from ..gaze import GazeStudy
from ..optimal_gaze import OptimalGazeStudy
from ..servo import PidStudy
from .._markdown import ReportPiece
from .document import explains, needs_others, render_section

COST = {EnvelopeStudy: 5, GazeStudy: 4, OptimalGazeStudy: 3, SweepStudy: 2, PidStudy: 2}
"""Which kinds of study take longest (the order the pool starts them in); others count 1."""


@dataclass
class StudyRun:
    """A study, its result and the seconds it took (wall time in its worker); its report
    section (figures drawn to PNG) when the worker could write it alone."""

    study: object
    result: object
    seconds: float
    piece: ReportPiece | None = None


def load_studies(studies_dir: str | Path) -> list:
    """Load and validate every study file in ``studies_dir`` (``*.toml``); at least one."""
    files = sorted(Path(studies_dir).glob("*.toml"))
    if not files:
        raise StudyError(None, "--studies", f"{studies_dir}: no study files (*.toml) in this folder")
    return [load_study(f) for f in files]


def run_studies(studies_dir: str | Path = "studies", workers: int | None = None, progress=None) -> list[StudyRun]:
    """Load every study in ``studies_dir`` (all validated first), then run them."""
    return run_loaded_studies(load_studies(studies_dir), workers, progress)


def run_loaded_studies(studies, workers: int | None = None, progress=None) -> list[StudyRun]:
    """Run loaded studies (see the module docstring); returns a :class:`StudyRun` per study, in
    the studies' order.

    Args:
        workers: Processes (default: a worker per CPU); 1 runs every study in this process.
        progress: A callable taking a line of text (each study's steps as they start), or None.
    """
    workers = parallel.default_workers() if workers is None else max(1, int(workers))
    order = sorted(range(len(studies)), key=lambda i: -COST.get(type(studies[i]), 1))
    flags = explains(studies)
    if workers == 1 or len(studies) == 1:
        runs = {}
        for i in order:
            say = _say(progress, studies[i])
            runs[i] = _timed(studies[i], say, flags[i])
            if say:
                say(f"done in {runs[i].seconds:.1f} s")
        return [runs[i] for i in range(len(studies))]
    return _run_pool(studies, order, flags, min(workers, len(studies)), progress)


def _say(progress, study):
    name = Path(study.path).name
    return (lambda msg: progress(f"{name}: {msg}")) if progress else None


def _timed(study, say, explain: bool) -> StudyRun:
    """Run a study, then write its section unless it needs other studies' results."""
    if say:
        say("started")
    t = time.perf_counter()
    result = run_study(study, say)
    seconds = time.perf_counter() - t
    piece = None if needs_others(study) else render_section(study, result, explain).rendered()
    return StudyRun(study, result, seconds, piece)


_QUEUE = None


def _init_worker(queue, folder) -> None:
    import signal

    global _QUEUE
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C and stops the pool
    _QUEUE = queue
    _shared.use_run_folder(folder)
    # tqdm makes a multiprocessing lock (a named semaphore) for its bars the first time one is
    # made, disabled or not; a worker the parent terminates on Ctrl-C would leave it for the
    # resource tracker to report as leaked. A worker shows no bar: a thread lock does.
    from tqdm import tqdm

    tqdm.set_lock(threading.RLock())


def _worker(i: int, study, explain: bool) -> StudyRun:
    def say(msg):
        _QUEUE.put((i, msg))

    parallel.run_nested(say)  # the study's own pools run in-process; its notes go to the parent
    return _timed(study, say, explain)


def _run_pool(studies, order, flags, workers, progress) -> list[StudyRun]:
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    context = multiprocessing.get_context(parallel.START_METHOD)
    queue = context.Queue()
    stop = threading.Event()

    def relay():  # the workers' progress lines, printed by this process as they arrive
        while not stop.is_set():
            try:
                i, msg = queue.get(timeout=0.1)
            except Exception:  # queue.Empty, or the queue closed under us at the end
                continue
            if progress:
                progress(f"{Path(studies[i].path).name}: {msg}")

    thread = threading.Thread(target=relay, daemon=True)
    thread.start()
    with tempfile.TemporaryDirectory(prefix="headdesign-run-") as folder:
        pool = ProcessPoolExecutor(max_workers=workers, mp_context=context, initializer=_init_worker, initargs=(queue, folder))
        try:
            futures = {pool.submit(_worker, i, studies[i], flags[i]): i for i in order}
            runs = {}
            for f in as_completed(futures):
                i = futures[f]
                runs[i] = r = f.result()
                r.study = studies[i]  # this process's own study object, not the worker's copy
                if progress:
                    progress(f"{Path(studies[i].path).name}: done in {r.seconds:.1f} s")
        except BaseException:
            for p in list((pool._processes or {}).values()):  # a failing study or Ctrl-C: stop the others now
                p.terminate()
            pool.shutdown(wait=True, cancel_futures=True)
            raise
        finally:
            stop.set()
            thread.join()
        pool.shutdown(wait=True)
        while progress and not queue.empty():  # lines that arrived after the last poll
            i, msg = queue.get()
            progress(f"{Path(studies[i].path).name}: {msg}")
    return [runs[i] for i in range(len(studies))]
