"""Atomic file output: write to a temporary file in the target folder, then rename.

Nothing half-written is ever left behind: on any failure the temporary file is removed and
the previous content (if any) stays in place. A command with several outputs stages them all
in an :class:`Outputs` and moves them into place together, only when every one of them could
be written: either all appear, or none (and no folder is left created).
"""

from __future__ import annotations

import io
import json
import math
import os
import secrets
import sys
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

from .errors import InputError, OutputError


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` if the block succeeds.

    The temporary file is created with mode 0666 less the process umask, as a plain ``open()``
    would (the kernel applies the umask; the process umask is never changed, which would race
    other threads). Any ``OSError`` becomes an :class:`OutputError` naming ``path``.
    """
    path = Path(path)
    _check_not_input(path)
    tmp_path = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp_path = _fresh_temp(path)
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
    return write_text(path, _json_text(obj))


def save_figure(fig, path: str | Path, dpi: int = 130) -> Path:
    """Save a matplotlib figure atomically as PNG."""
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png", bbox_inches="tight")
    return Path(path)


def _json_text(obj) -> str:
    return json.dumps(_finite(obj), indent=2, sort_keys=False, allow_nan=False) + "\n"


def relative_to_file(target: str | Path, file: str | Path) -> str:
    """``target`` as a file written at ``file`` names it: relative to that file's folder
    (every path inside a file is relative to the file), with forward slashes."""
    return Path(os.path.relpath(Path(target).resolve(), Path(file).resolve().parent)).as_posix()


_INPUTS: dict[Path, str] = {}
"""The files this command reads (resolved: as given), registered by the CLI: no output replaces one."""


def guard_inputs(inputs: dict[Path, str]) -> None:
    """Register the files the running command reads (``{resolved path: path as given}``): every
    output (:func:`check_writable`, :class:`Outputs`, :func:`atomic_path`) refuses to replace one."""
    _INPUTS.clear()
    _INPUTS.update(inputs)


def _check_not_input(path: Path) -> None:
    if _INPUTS and path.resolve() in _INPUTS:
        raise OutputError(path, "", "is an input of this command (it would be replaced); write elsewhere")


def check_writable(*paths: str | Path | None) -> None:
    """Raise :class:`OutputError` if one of ``paths`` (None: not asked for) cannot be written,
    without creating anything: it must not be a folder, and its nearest existing ancestor must
    be a folder we can write."""
    for path in paths:
        if path:
            _check_writable(Path(path))


def _check_writable(path: Path) -> None:
    _check_not_input(path)
    if path.is_dir():
        raise OutputError(path, "", "cannot write: is a folder")
    parent = path.parent
    while not parent.exists():
        if parent == parent.parent:
            break
        parent = parent.parent
    if parent.exists() and not parent.is_dir():
        raise OutputError(path, "", f"cannot write: {parent} is a file, not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(path, "", f"cannot write: no permission to write in {parent}")


_PROCESS_COPIES: dict[str, Path] = {}


def process_copy(files: dict[str, bytes]) -> Path:
    """A folder of this process's own holding ``files`` (path relative to the folder -> bytes),
    made once per content and process and removed at exit: for readers that take files, not
    text (Pinocchio's and MuJoCo's mesh loaders). Returns the folder."""
    import atexit
    import hashlib
    import shutil

    digest = hashlib.sha256()
    for name, data in sorted(files.items()):
        digest.update(name.encode("utf-8") + b"\0" + hashlib.sha256(data).digest())
    key = digest.hexdigest()
    if key not in _PROCESS_COPIES:
        folder = Path(tempfile.mkdtemp(prefix="headdesign-"))
        atexit.register(shutil.rmtree, folder, True)
        for name, data in files.items():
            (folder / name).parent.mkdir(parents=True, exist_ok=True)
            (folder / name).write_bytes(data)
        _PROCESS_COPIES[key] = folder
    return _PROCESS_COPIES[key]


def make_folders(folder: Path) -> list[Path]:
    """Make ``folder`` and the folders above it that are missing; returns those made, outermost
    first (for the caller to remove again, innermost first, if what it writes fails)."""
    missing = []
    parent = Path(folder)
    while not parent.exists():
        missing.append(parent)
        parent = parent.parent
    made = []
    for d in reversed(missing):
        d.mkdir()
        made.append(d)
    return made


class Outputs:
    """Every output of one command, staged in memory and moved into place together.

    ``add_*`` render an output now (a figure to PNG bytes, an object to JSON) and keep it;
    :meth:`commit` writes each to a temporary file beside its target, and renames them all onto
    their targets only when every temporary file is written. On any failure the temporary files
    and the folders this commit created are removed, and :class:`OutputError` names the path.
    """

    def __init__(self):
        self._items: dict[Path, bytes] = {}
        self._streams: dict[Path, Path] = {}
        self._made: list[Path] = []

    def __len__(self) -> int:
        return len(self._items) + len(self._streams)

    def stream(self, path: str | Path) -> Path:
        """A hidden temporary file beside ``path`` to write into now (a table written while its
        run goes, too big to stage in memory); it takes ``path``'s name at :meth:`commit`, and is
        removed by :meth:`discard` or a failed commit."""
        path = Path(path)
        check_writable(path)
        try:
            self._made += make_folders(path.parent)
            tmp = _fresh_temp(path)
        except OSError as e:
            raise OutputError(path, "", f"cannot write: {e.strerror or e}") from None
        self._streams[path] = tmp
        return tmp

    def add_bytes(self, path: str | Path, data: bytes) -> Path:
        path = Path(path)
        check_writable(path)
        self._items[path] = bytes(data)
        return path

    def add_text(self, path: str | Path, text: str) -> Path:
        return self.add_bytes(path, text.encode("utf-8"))

    def add_json(self, path: str | Path, obj) -> Path:
        """Indented strict JSON (non-finite numbers as null)."""
        return self.add_text(path, _json_text(obj))

    def add_figure(self, path: str | Path, fig, dpi: int = 130) -> Path:
        buf = io.BytesIO()
        fig.savefig(buf, dpi=dpi, format="png", bbox_inches="tight")
        return self.add_bytes(path, buf.getvalue())

    def staged_text(self, path: str | Path) -> str:
        """What a staged text output holds (not yet written)."""
        return self._items[Path(path)].decode("utf-8")

    def discard(self) -> None:
        """Forget every staged output: nothing is written (a streamed file is removed)."""
        self._items.clear()
        self._undo([(tmp, p) for p, tmp in self._streams.items()], self._made)
        self._streams.clear()
        self._made = []

    def commit(self) -> list[Path]:
        """Write every staged output; all of them or none."""
        created: list[Path] = list(self._made)
        temps: list[tuple[Path, Path]] = [(tmp, p) for p, tmp in self._streams.items()]
        current = None
        try:
            for path, data in self._items.items():
                current = path
                created += make_folders(path.parent)
                tmp = _fresh_temp(path)
                temps.append((tmp, path))
                with open(tmp, "wb") as f:
                    f.write(data)
            for tmp, path in temps:
                current = path
                os.replace(tmp, path)
        except OSError as e:
            self._undo(temps, created)
            raise OutputError(current, "", f"cannot write: {e.strerror or e}") from None
        except BaseException:
            self._undo(temps, created)
            raise
        written = list(self._streams) + list(self._items)
        self._streams.clear()
        self._made = []
        return written

    @staticmethod
    def _undo(temps, created) -> None:
        for tmp, _ in temps:
            _discard(tmp)
        for d in reversed(created):
            try:
                d.rmdir()
            except OSError:
                pass


def _fresh_temp(path: Path) -> Path:
    """A new, empty file beside ``path`` (mode 0666 less the umask), named so it is hidden."""
    for _ in range(100):
        tmp = path.parent / f".{path.name}.{secrets.token_hex(6)}.tmp"
        try:
            os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
            return tmp
        except FileExistsError:
            continue
    raise FileExistsError(f"no free temporary name beside {path}")


def read_json(path: str | Path, cls: type[InputError] = InputError):
    """Read strict JSON (no NaN or Infinity); every error one line naming the file."""
    path = Path(path)

    def refuse(name):
        raise ValueError(f"{name} is not a JSON number")

    try:
        return json.loads(path.read_text(encoding="utf-8-sig"), parse_constant=refuse)  # a byte-order mark is no JSON
    except FileNotFoundError:
        raise cls(path, "", "file not found") from None
    except IsADirectoryError:
        raise cls(path, "", "is a folder, not a JSON file") from None
    except UnicodeDecodeError as e:
        raise cls(path, "", f"not UTF-8 text: {e}") from None
    except ValueError as e:  # json.JSONDecodeError is one
        raise cls(path, "", f"not JSON: {e}") from None
    except OSError as e:
        raise cls(path, "", f"cannot read: {e.strerror or e}") from None


@contextmanager
def captured_stderr():
    """Collect what C and C++ libraries (urdfdom, libpng under OpenCV) and Python write on file
    descriptor 2 while the block runs; yields a function returning it. Nothing reaches the
    terminal: a bad input is one line, the library's own words at most inside it."""
    sys.stderr.flush()
    saved, saved_py = os.dup(2), sys.stderr
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), 2)
        sys.stderr = open(os.dup(tmp.fileno()), "w", encoding="utf-8", errors="replace", closefd=True)  # noqa: SIM115
        text: list[str] = []
        try:
            yield lambda: "".join(text)
        finally:
            sys.stderr.flush()
            sys.stderr.close()
            sys.stderr = saved_py
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            text.append(tmp.read().decode("utf-8", "replace"))
