"""Atomic outputs: the mode a plain open() gives, the process umask untouched, read and write
errors told apart."""

from __future__ import annotations

import json
import os
import stat
import threading

import pytest

from headdesign._io import write_json, write_text
from headdesign.cli import main
from headdesign.errors import OutputError

from conftest import DESIGNS


def test_atomic_write_leaves_the_umask_alone_and_applies_it(tmp_path, monkeypatch):
    calls = []
    real = os.umask
    monkeypatch.setattr(os, "umask", lambda m: calls.append(m) or real(m))
    old = real(0o027)
    try:
        p = write_text(tmp_path / "a.txt", "x")
    finally:
        real(old)
    assert calls == [], "the atomic write changed the process umask (a race with every other thread)"
    assert stat.S_IMODE(p.stat().st_mode) == 0o666 & ~0o027


def test_concurrent_writers_each_get_their_own_file(tmp_path):
    def job(k):
        for i in range(20):
            write_text(tmp_path / f"{k}.txt", f"{k}:{i}")

    threads = [threading.Thread(target=job, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["0.txt", "1.txt", "2.txt", "3.txt"]
    assert all((tmp_path / f"{k}.txt").read_text() == f"{k}:19" for k in range(4))


def test_non_finite_numbers_are_written_as_null(tmp_path):
    p = write_json(tmp_path / "a.json", {"a": float("nan"), "b": [float("inf"), 1.5], "c": -float("inf")})
    assert json.loads(p.read_text()) == {"a": None, "b": [None, 1.5], "c": None}


def test_an_output_that_cannot_be_written_says_so(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(OutputError) as info:
        write_text(blocker / "out.txt", "x")
    assert info.value.file == str(blocker / "out.txt") and "cannot write" in info.value.reason
    assert list(tmp_path.iterdir()) == [blocker]


def test_read_and_write_errors_are_told_apart(tmp_path, capsys):
    """An input that cannot be read is not 'cannot write'; an output that cannot be written is."""
    blocker = tmp_path / "file"
    blocker.write_text("")
    rc = main(["urdf", str(blocker / "bbcpd.toml"), "-o", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1
    assert "cannot read" in err and "cannot write" not in err and str(blocker / "bbcpd.toml") in err
    rc = main(["urdf", str(DESIGNS / "bbcpd.toml"), "-o", str(blocker / "out")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "cannot write" in err and str(blocker / "out") in err


def test_outputs_are_all_written_or_none(tmp_path):
    """Two outputs, the second one's folder blocked by a file: neither appears, and no folder
    the commit created is left behind; the first one's earlier content is kept."""
    import matplotlib.pyplot as plt

    from headdesign._io import Outputs
    from headdesign.errors import OutputError

    first = tmp_path / "a" / "new" / "one.json"
    (tmp_path / "blocker").write_text("a file, not a folder")
    out = Outputs()
    out.add_json(first, {"x": float("inf")})
    fig = plt.figure()
    out.add_figure(tmp_path / "f.png", fig)
    plt.close(fig)
    out._items[tmp_path / "blocker" / "two.txt"] = b"x"  # passes the early check only because it skips it
    with pytest.raises(OutputError, match="two.txt"):
        out.commit()
    assert not (tmp_path / "a").exists() and not (tmp_path / "f.png").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["blocker"]
    ok = Outputs()
    ok.add_json(first, {"x": float("inf")})
    assert ok.commit() == [first] and json.loads(first.read_text()) == {"x": None}


def test_an_unwritable_output_is_refused_before_any_work(tmp_path):
    from headdesign._io import Outputs, check_writable
    from headdesign.errors import OutputError

    (tmp_path / "file").write_text("x")
    with pytest.raises(OutputError, match="is a file, not a folder"):
        check_writable(tmp_path / "file" / "sub" / "out.json")
    with pytest.raises(OutputError, match="is a folder"):
        Outputs().add_text(tmp_path, "x")
    check_writable(tmp_path / "new" / "deeper" / "out.json")  # folders that do not exist yet are fine
    assert not (tmp_path / "new").exists()
