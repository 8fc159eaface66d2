"""Atomic file output: write to a temporary file in the target folder, then rename.

Nothing half-written is ever left behind: on any failure the temporary file is removed and
the previous content (if any) stays in place.
"""

from __future__ import annotations

import json
import math
import os
import secrets
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

from .errors import OutputError


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` if the block succeeds.

    The temporary file is created with mode 0666 less the process umask, as a plain ``open()``
    would (the kernel applies the umask; the process umask is never changed, which would race
    other threads). Any ``OSError`` becomes an :class:`OutputError` naming ``path``.
    """
    path = Path(path)
    tmp_path = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        for _ in range(100):
            tmp_path = path.parent / f".{path.name}.{secrets.token_hex(6)}.tmp"
            try:
                os.close(os.open(tmp_path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
                break
            except FileExistsError:
                tmp_path = None
        if tmp_path is None:
            raise FileExistsError(f"no free temporary name beside {path}")
        yield tmp_path
        os.replace(tmp_path, path)
    except OSError as e:
        _discard(tmp_path)
        raise OutputError(path, "", f"cannot write: {e.strerror or e}") from None
    except BaseException:
        _discard(tmp_path)
        raise


def _discard(tmp_path: Path | None) -> None:
    if tmp_path is not None:
        try:
            tmp_path.unlink(missing_ok=True)
        except OSError:
            pass


def write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def _finite(obj):
    """Strict JSON has no Infinity or NaN: write them as null."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    return obj


def write_json(path: str | Path, obj) -> Path:
    """Write ``obj`` as indented, strict JSON (non-finite numbers as null) atomically."""
    return write_text(path, json.dumps(_finite(obj), indent=2, sort_keys=False, allow_nan=False) + "\n")


def save_figure(fig, path: str | Path, dpi: int = 130) -> Path:
    """Save a matplotlib figure atomically as PNG."""
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png", bbox_inches="tight")
    return Path(path)
