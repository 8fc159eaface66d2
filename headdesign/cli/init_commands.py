"""``headdesign init DIR``: a project folder holding a copy of the shipped ``studies/``.

The studies, design files, servo models and gains of the repository's ``studies/`` folder ship
inside the package as ``headdesign.project_studies`` (pyproject.toml maps that name onto
``studies/``: one copy in git). ``init`` copies them, byte for byte, into ``DIR/studies/``, ready
for ``headdesign run`` in ``DIR``. Every path inside a shipped file is relative to that file, so
the copy works wherever it is put.
"""

from __future__ import annotations

import os
import secrets
import shlex
import shutil
from pathlib import Path, PurePosixPath

from ..errors import InputError, OutputError
from ._common import EXIT_OK, say

SHIPPED = "headdesign.project_studies"
"""The package the wheel carries ``studies/`` as (``[tool.setuptools.package-dir]``)."""


def shipped_studies():
    """The shipped ``studies/`` folder, as an :mod:`importlib.resources` Traversable.

    From a wheel, the package data of :data:`SHIPPED`. From an editable install (``pip install
    -e .``) that name does not import: setuptools' editable finder cannot map a package without
    ``__init__.py`` onto a folder outside its parent (pypa/setuptools#4248, #4943). There the
    checkout headdesign is imported from is read instead: its pyproject.toml names the folder.
    """
    import importlib.resources

    try:
        return importlib.resources.files(SHIPPED)
    except ModuleNotFoundError:
        pass
    import tomllib

    import headdesign

    root = Path(headdesign.__file__).resolve().parents[1]
    try:
        folder = root / tomllib.loads((root / "pyproject.toml").read_text(encoding="utf-8"))["tool"]["setuptools"]["package-dir"][SHIPPED]
    except (OSError, KeyError, TypeError, tomllib.TOMLDecodeError):
        folder = None
    if folder is None or not folder.is_dir():
        raise InputError(Path(headdesign.__file__).parent, "", "this installation of headdesign ships no studies "
                                                               "(reinstall it: pip install headdesign)")
    return folder


def shipped_files(folder=None) -> dict[PurePosixPath, bytes]:
    """Every data file under ``folder`` (default: :func:`shipped_studies`), by its path inside it.

    What the wheel carries: no hidden files (setuptools' globs skip them) and no bytecode (pip
    compiles a shipped ``.py`` into ``__pycache__`` at install).
    """
    out: dict[PurePosixPath, bytes] = {}

    def walk(node, rel: PurePosixPath) -> None:
        for child in sorted(node.iterdir(), key=lambda c: c.name):
            if child.name.startswith(".") or child.name == "__pycache__" or child.name.endswith(".pyc"):
                continue
            if child.is_dir():
                walk(child, rel / child.name)
            else:
                out[rel / child.name] = child.read_bytes()

    walk(shipped_studies() if folder is None else folder, PurePosixPath())
    return out


def project_files(args) -> dict[PurePosixPath, bytes]:
    """What ``init`` writes, by its path inside ``DIR/studies``."""
    files = shipped_files()
    if not files:
        raise InputError(shipped_studies(), "", "no shipped studies in this installation of headdesign (reinstall it)")
    # `--urdf PACKAGE` (to come) adds its design file here, beside the shipped ones:
    # files[PurePosixPath("designs", f"{name}.toml")] = ...
    return files


def cmd_init(args) -> int:
    from .._io import Outputs, check_writable

    project = Path(args.dir)
    target = project / "studies"
    if project.exists() and not project.is_dir():
        raise OutputError(project, "", "is a file, not a folder: give a new or existing folder for the project")
    if os.path.lexists(target):
        raise OutputError(target, "", "already exists (init never overwrites one): give another folder, or remove it first")
    files = project_files(args)
    check_writable(*(target / rel for rel in files))  # an unwritable place is refused before anything is made

    created: list[Path] = []  # the folders made for DIR: removed again unless the copy completes
    staging = None
    done = False
    try:
        missing = []
        parent = project
        while not parent.exists():
            missing.append(parent)
            parent = parent.parent
        for d in reversed(missing):
            d.mkdir()
            created.append(d)
        staging = _fresh_folder(target)
        outputs = Outputs()
        for rel, data in files.items():
            outputs.add_bytes(staging / rel, data)
        try:
            outputs.commit()
        except OutputError as e:  # named as the user will look for it, not by the staging folder
            inside = Path(e.file).is_relative_to(staging)
            raise OutputError(target / Path(e.file).relative_to(staging) if inside else e.file, e.field, e.reason) from None
        os.rename(staging, target)  # the whole folder appears at once, or not at all
        done = True
    except OSError as e:
        raise OutputError(target, "", f"cannot write: {e.strerror or e}") from None
    finally:
        if not done:  # any failure, Ctrl-C included
            if staging is not None:
                shutil.rmtree(staging, ignore_errors=True)
            for d in reversed(created):
                try:
                    d.rmdir()
                except OSError:
                    pass

    say(f"wrote {target}{os.sep} ({_summary(files)})", args.quiet)
    go = "headdesign run" if project.resolve() == Path.cwd().resolve() else f"cd {shlex.quote(str(project))} && headdesign run"
    say(f"next: {go}", args.quiet)
    return EXIT_OK


def _fresh_folder(target: Path) -> Path:
    """A new, empty, hidden folder beside ``target`` (mode 0777 less the umask, as ``mkdir`` makes
    one: ``tempfile.mkdtemp`` would leave the project's ``studies/`` private)."""
    for _ in range(100):
        d = target.parent / f".{target.name}.{secrets.token_hex(6)}.tmp"
        try:
            d.mkdir()
            return d
        except FileExistsError:
            continue
    raise FileExistsError(f"no free temporary name beside {target}")


def _summary(files) -> str:
    """``23 files: 12 study files, designs/ 10, gains/ 1, servos/ 3``."""
    top = [rel for rel in files if len(rel.parts) == 1]
    studies = sum(1 for rel in top if rel.suffix == ".toml")
    folders: dict[str, int] = {}
    for rel in files:
        if len(rel.parts) > 1:
            folders[rel.parts[0]] = folders.get(rel.parts[0], 0) + 1
    parts = [f"{studies} study files"] + ([f"{len(top) - studies} other"] if len(top) > studies else [])
    parts += [f"{name}/ {n}" for name, n in sorted(folders.items())]
    return f"{len(files)} files: " + ", ".join(parts)
