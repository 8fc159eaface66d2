"""Running chunks of vectorised work: in this process, on a local process pool, or on an
existing Dask cluster (``dask.distributed``). No scheduler of our own.

Every task is ``fn(shared, chunk)``: ``shared`` is sent to each worker once (a process pool's
initializer; Dask's ``scatter(broadcast=True)``), ``chunk`` is small, and so is what the task
returns. Results come back in chunk order whatever order the tasks finish in, so a run gives
the same numbers on any executor.
"""

from __future__ import annotations

import os
import sys
import time

from tqdm import tqdm

from .errors import InputError

_SHARED = None

_NESTED = None
"""In a worker of the report's pipeline: where the notes go (a callable taking a line), and a
sign that chunked work runs in-process (the pipeline already keeps every CPU busy)."""


def run_nested(sink) -> None:
    """Run this process's chunked work in-process and send its notes to ``sink`` (a callable
    taking a line of text): a worker of the report's pipeline (:mod:`headdesign.report.pipeline`)."""
    global _NESTED
    _NESTED = sink

START_METHOD = "forkserver"
"""How the local pool starts its workers (``multiprocessing`` start method): never ``fork``."""

WORKER_ENVIRON = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
"""The local pool's workers run one BLAS thread each, as Dask's workers do (its nanny's
``pre-spawn-environ``): the parallelism is the processes', and a BLAS pool per worker on the
same cores spins against the others (a sweep's blocks ran 1.6x slower with two each on 2 cores)."""


def _start_server() -> None:
    """Start the forkserver the pool's workers come from with :data:`WORKER_ENVIRON` (its
    children inherit it; this process's own environment is restored)."""
    from multiprocessing import forkserver

    saved = {k: os.environ.get(k) for k in WORKER_ENVIRON}
    os.environ.update(WORKER_ENVIRON)
    try:
        forkserver.ensure_running()
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _init(shared):
    global _SHARED
    _SHARED = shared


def _call(fn, chunk):
    return fn(_SHARED, chunk)


POOL_START_S = 2.0
"""What a local pool costs before its first result: starting its workers, each importing the
package and receiving the shared data (2.2 s measured on 2 cores: a 10,000-sample envelope
check in 5.3 s in-process, 7.6 s on a pool)."""


def worth_a_pool(seconds_in_process: float, workers: int | None = None) -> bool:
    """Whether work that takes ``seconds_in_process`` here finishes sooner on a local pool."""
    w = default_workers() if workers is None else workers
    return w > 1 and seconds_in_process * (1 - 1 / w) > POOL_START_S


def default_workers() -> int:
    """A worker per CPU this process may use; 1 inside a worker of the report's pipeline."""
    if _NESTED is not None:
        return 1
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1))


def map_chunks(fn, shared, chunks: list, scheduler: str | None = None, workers: int | None = None,
               label: str = "working", progress: bool = True) -> list:
    """``[fn(shared, c) for c in chunks]``, in order, on the chosen executor (see :func:`stream_chunks`)."""
    return list(stream_chunks(fn, shared, chunks, scheduler, workers, label, progress))


def stream_chunks(fn, shared, chunks: list, scheduler: str | None = None, workers: int | None = None,
                  label: str = "working", progress: bool = True, window: int | None = None):
    """Yield ``fn(shared, c)`` for each chunk, in chunk order, as soon as it and every chunk
    before it are done.

    At most ``window`` chunks (default: twice the workers, at least 4) are in flight or waiting
    for an earlier one, so what is held is bounded by the window, not by the number of chunks.
    A local worker process that dies takes its pool with it: a new pool runs every chunk not
    yet received, once (each chunk's result is taken exactly once, so none is lost or
    duplicated). On Dask a task of a worker that dies is rerun by the scheduler.

    Args:
        scheduler: ``tcp://HOST:PORT`` of a running Dask scheduler, or None for local.
        workers: Local processes (default: the CPUs this process may use); 1 runs in-process.
    """
    # A bar on a terminal once the work has taken a second; nothing when output is not a terminal.
    bar = tqdm(total=len(chunks), desc=label, delay=1.0, disable=None if progress and _NESTED is None else True, file=sys.stderr,
               leave=False)
    try:
        if scheduler:
            yield from _stream_dask(fn, shared, chunks, scheduler, bar, window)
            return
        workers = default_workers() if workers is None else workers
        if workers <= 1 or len(chunks) <= 1:
            last = time.monotonic()
            for k, c in enumerate(chunks, start=1):
                yield fn(shared, c)
                bar.update()
                if _NESTED is not None and len(chunks) > 1 and (time.monotonic() - last > 5.0 or k == len(chunks)):
                    _NESTED(f"{label}: {k}/{len(chunks)}")  # a pipeline worker's long step says how far it is
                    last = time.monotonic()
            return
        yield from _stream_pool(fn, shared, chunks, min(workers, len(chunks)), bar, window or max(4, 2 * workers))
    finally:
        bar.close()


def _stream_pool(fn, shared, chunks, workers, bar, window):
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    # Workers start from a fresh server process, not a fork of this one: a fork copies a
    # process that may hold threads (a Dask client, a pty server, BLAS) mid-operation, and
    # their locks with them.
    context = multiprocessing.get_context(START_METHOD)
    _start_server()
    done: dict = {}
    next_out = 0
    restarts = 0
    while next_out < len(chunks):
        pool = ProcessPoolExecutor(max_workers=workers, initializer=_init, initargs=(shared,), mp_context=context)
        running: dict = {}
        queued = iter(i for i in range(next_out, len(chunks)) if i not in done)
        try:
            while next_out < len(chunks):
                while len(running) + len(done) < window:
                    i = next(queued, None)
                    if i is None:
                        break
                    running[pool.submit(_call, fn, chunks[i])] = i
                if next_out in done:
                    yield done.pop(next_out)
                    next_out += 1
                    continue
                finished, _ = wait(running, return_when=FIRST_COMPLETED)
                for f in finished:
                    i = running.pop(f)
                    done[i] = f.result()
                    bar.update()
        except BrokenProcessPool:
            restarts += 1
            if restarts > 3:
                raise
            continue  # a worker died: a new pool runs what is not received yet
        finally:
            pool.shutdown(wait=False, cancel_futures=True)


def _stream_dask(fn, shared, chunks, scheduler, bar, window):
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise InputError(None, "--scheduler", "needs dask.distributed: pip install 'headdesign[dask]'") from None
    if not scheduler.startswith("tcp://"):
        raise InputError(None, "--scheduler", f"expected tcp://HOST:PORT, got {scheduler!r}")
    try:
        client = Client(scheduler, timeout="10s", set_as_default=False)
    except (OSError, TimeoutError) as e:
        raise InputError(None, "--scheduler", f"cannot reach the Dask scheduler at {scheduler}: {e}") from None
    try:
        window = window or max(4, 2 * max(1, len(client.scheduler_info().get("workers", {}))))
        handle = client.scatter(shared, broadcast=True)
        index, done, next_out, submitted = {}, {}, 0, 0
        pending = as_completed([], loop=client.loop)

        def submit():
            nonlocal submitted
            while submitted < len(chunks) and pending.count() + len(done) < window:
                f = client.submit(fn, handle, chunks[submitted], pure=False, retries=2)
                index[f.key] = submitted
                pending.add(f)
                submitted += 1

        submit()
        while next_out < len(chunks):
            if next_out in done:
                yield done.pop(next_out)
                next_out += 1
                submit()
                continue
            f = next(pending)
            done[index.pop(f.key)] = f.result()
            f.release()
            bar.update()
            submit()
    finally:
        client.close()


def available_memory_bytes() -> int:
    """Memory this process may still use: the kernel's ``MemAvailable``, capped by the cgroup's
    limit (``memory.max`` less ``memory.current``) in a container. ``HEADDESIGN_MEMORY_BYTES``
    overrides both (to hold a CI job to less than the machine has)."""
    env = os.environ.get("HEADDESIGN_MEMORY_BYTES")
    if env:
        try:
            return max(0, int(env))
        except ValueError:
            raise InputError(None, "HEADDESIGN_MEMORY_BYTES", f"must be a number of bytes, got {env!r}") from None
    avail = None
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    avail = int(line.split()[1]) * 1024
    except OSError:
        pass
    if avail is None and hasattr(os, "sysconf"):
        try:
            avail = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
        except (ValueError, OSError):
            avail = None
    try:
        with open("/sys/fs/cgroup/memory.max", encoding="ascii") as f:
            lim = f.read().strip()
        with open("/sys/fs/cgroup/memory.current", encoding="ascii") as f:
            cur = int(f.read().strip())
        if lim != "max":
            avail = min(avail if avail is not None else 2**62, int(lim) - cur)
    except (OSError, ValueError):
        pass
    return int(avail) if avail is not None else 2**62


def check_memory(estimate_bytes: float, file, field: str, what: str) -> None:
    """Refuse, before it starts, a run whose memory estimate exceeds what the machine has."""
    have = available_memory_bytes()
    if estimate_bytes > have:
        raise InputError(file, field, f"{what} needs about {_gib(estimate_bytes)} of memory (estimate), more than the "
                                      f"{_gib(have)} available; reduce it")


def _gib(n: float) -> str:
    return f"{n / 2**30:.3g} GiB" if n >= 2**28 else f"{n / 2**20:.3g} MiB"


def note(msg: str, progress: bool = True) -> None:
    """A progress line for a step that takes seconds, on a terminal only (stderr stays one line
    of error, or empty, when it is captured)."""
    if _NESTED is not None:
        _NESTED(msg)
    elif progress and sys.stderr.isatty():
        print(msg, file=sys.stderr, flush=True)
