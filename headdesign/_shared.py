"""Artefacts computed once per run: an expensive result one study needs and another repeats
(the tuned gains of a PID study an envelope also names, a gaze shift's BVP) is computed by the
first process that asks for it and read by the others.

In one process a dict holds them. When a run folder is set (:func:`use_run_folder`; the
report's pipeline sets one for its worker processes), each artefact is also a pickle in it,
written atomically under an advisory lock (``fcntl.flock``) on its own lock file: a second
process asking for the same key while the first computes it waits for the lock and then reads
the first one's result. The folder lives as long as the run; nothing outlives it.
"""

from __future__ import annotations

import hashlib
import os
import pickle
from pathlib import Path

_MEMO: dict = {}
_FOLDER: Path | None = None


def use_run_folder(folder: str | Path | None) -> None:
    """Share artefacts with the run's other processes through ``folder`` (None: this process only)."""
    global _FOLDER
    _FOLDER = Path(folder) if folder is not None else None


def once(namespace: str, key, compute):
    """``compute()``, computed once per process (and per run, across its processes, when a run
    folder is set) for each ``(namespace, key)``; ``key`` must pickle to the same bytes for the
    same inputs (tuples of numbers, strings and frozen dataclasses of them do)."""
    memo_key = (namespace, key)
    if memo_key in _MEMO:
        return _MEMO[memo_key]
    if _FOLDER is None:
        value = compute()
    else:
        value = _shared(namespace, key, compute)
    _MEMO[memo_key] = value
    return value


def _shared(namespace: str, key, compute):
    import fcntl

    digest = hashlib.sha256(pickle.dumps(key, protocol=5)).hexdigest()[:32]
    path = _FOLDER / f"{namespace}-{digest}.pkl"
    with open(_FOLDER / f"{namespace}-{digest}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes, also if this process dies
        if path.exists():
            with open(path, "rb") as f:
                return pickle.load(f)
        value = compute()
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        with open(tmp, "wb") as f:
            pickle.dump(value, f, protocol=5)
        os.replace(tmp, path)
        return value


def clear() -> None:
    """Forget this process's artefacts (tests)."""
    _MEMO.clear()
