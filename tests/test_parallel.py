"""The local process pool: results in chunk order, and workers that are not forks of the caller."""

from __future__ import annotations

import os

import headdesign.parallel as parallel


def _worker_view(shared, chunk):
    """What a worker sees: its pid, the shared object, and whether it inherited a marker that
    only the calling process set at run time (it does if it is a fork of the caller)."""
    return os.getpid(), shared, getattr(parallel, "_marker_set_by_the_test", None) is not None, chunk


def test_chunks_come_back_in_order_from_workers_that_are_not_forks():
    parallel._marker_set_by_the_test = object()
    try:
        out = parallel.map_chunks(_worker_view, {"a": 1}, list(range(6)), workers=2, progress=False)
    finally:
        del parallel._marker_set_by_the_test
    assert [c for *_, c in out] == list(range(6))
    assert all(s == {"a": 1} for _, s, _, _ in out)
    assert {pid for pid, *_ in out} - {os.getpid()}, "the chunks did not run in worker processes"
    assert not any(inherited for _, _, inherited, _ in out), "a worker inherited the caller's memory: it was forked"


def test_one_worker_runs_in_this_process():
    out = parallel.map_chunks(_worker_view, None, [1, 2], workers=1, progress=False)
    assert [pid for pid, *_ in out] == [os.getpid()] * 2
