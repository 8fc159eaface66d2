"""What every command shares: exit codes, output lines, flag parsing (private to the CLI)."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2


def say(msg: str, quiet: bool = False) -> None:
    if not quiet:
        print(msg, flush=True)


def one_line(e: Exception) -> str:
    return " ".join(str(e).split())


class FlagError(Exception):
    """A flag argparse refused (its message names the flag)."""


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (and where the usage is), not the usage."""

    def error(self, message):
        raise FlagError(f"{message.removeprefix('argument ')} (see '{self.prog} --help')")


def names(text: str) -> tuple[str, ...]:
    """``a,b,c`` (argparse ``type=``): non-empty names."""
    out = tuple(x.strip() for x in text.split(","))
    if not all(out):
        raise argparse.ArgumentTypeError(f"expected comma-separated names, got {text!r}")
    return out


def numbers(text: str) -> tuple[float, ...]:
    """``1,2.5,3`` (argparse ``type=``): finite numbers."""
    try:
        out = tuple(float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None
    if not all(math.isfinite(x) for x in out):
        raise argparse.ArgumentTypeError(f"expected finite numbers, got {text!r}")
    return out


def pairs(cast=float, what: str = "NAME=VALUE"):
    """An argparse ``type=`` for ``NAME=VALUE,NAME=VALUE``: a dict, each value through ``cast``;
    a name given twice is refused (which one was meant cannot be told)."""
    def parse(text: str) -> dict:
        out = {}
        for item in text.split(","):
            k, sep, v = item.partition("=")
            if sep and k.strip() in out:
                raise argparse.ArgumentTypeError(f"{k.strip()} given twice, in {text!r}: give each name once")
            try:
                if not sep or not k.strip():
                    raise ValueError
                out[k.strip()] = cast(v)
            except ValueError:
                raise argparse.ArgumentTypeError(f"expected {what} pairs, got {item!r}") from None
        return out

    parse.__name__ = f"{what} pairs"
    return parse


COMMAND_LINE = "<command line>"
"""The file name of a document built from flags (its errors are renamed to the flags)."""


def as_flags(e, flags: dict[str, str]):
    """An :class:`~headdesign.errors.InputError` raised on a document built from flags, with
    its field renamed to the flag that gave it (the longest matching field prefix): one line
    that names what the user typed. Errors of real files pass through unchanged."""
    from ..errors import InputError

    if Path(e.file).name != COMMAND_LINE:
        return e
    for field in sorted(flags, key=len, reverse=True):
        if e.field == field or e.field.startswith(field + ".") or e.field.startswith(field + "["):
            rest = e.field[len(field):].lstrip(".")
            return InputError(None, flags[field], f"{rest}: {e.reason}" if rest else e.reason)
    return InputError(None, e.field, e.reason)


def write_result(json_path, doc: dict, figures, result, quiet: bool = False) -> None:
    """Stage ``doc`` at ``json_path`` (when given) and each figure ``(path, plot)`` whose path
    is given — ``plot(result)`` drawn only then, and closed — and move them all into place
    together (:class:`~headdesign._io.Outputs`); says what was written."""
    import matplotlib.pyplot as plt

    from .._io import Outputs

    outputs = Outputs()
    if json_path:
        outputs.add_json(json_path, doc)
    for path, plot in figures:
        if path:
            fig = plot(result)
            outputs.add_figure(path, fig)
            plt.close(fig)
    for p in outputs.commit():
        say(f"wrote {p}", quiet)


def figure_path(figure: str | None, json_path: str | None, name: str, figure_dir: str | None = None) -> Path | None:
    """Where an ad-hoc run's figure goes: ``--figure``, else FIGURE_DIR/<name>, else beside
    ``--json``; None when none is given (ad-hoc runs never write into the report)."""
    if figure:
        return Path(figure)
    if figure_dir:
        return Path(figure_dir) / name
    if json_path:
        return Path(json_path).parent / name
    return None


STUDY_COMMANDS = {"fig12": "torque", "torque": "torque", "pid": "tune", "envelope": "envelope", "sweep": "sweep",
                  "identify": "report (it runs every study)", "gaze": "gaze",
                  "calibration_images": "gaze", "optimal_gaze": "optimal-gaze"}
"""Every study kind and the command that runs it."""


def study_of_kind(path, kinds: tuple[str, ...], command: str):
    """Load a study file, refusing (before any work, and before the stages are imported) one of
    another kind, naming the command that runs it."""
    from .._toml import read_study_head
    from ..errors import StudyError

    path = Path(path)
    kind, _ = read_study_head(path, tuple(STUDY_COMMANDS), StudyError)
    if kind not in kinds:
        raise StudyError(path, "kind", f"a {kind!r} study; headdesign {command} runs {' or '.join(repr(k) for k in kinds)} studies "
                                       f"(run this one with headdesign {STUDY_COMMANDS[kind]})")
    from ..checks import load_study

    return load_study(path)


def _int_at_least(lowest: int):
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer >= {lowest}, got {text!r}") from None
        if v < lowest:
            raise argparse.ArgumentTypeError(f"expected an integer >= {lowest}, got {v}")
        return v

    parse.__name__ = f"integer >= {lowest}"
    return parse


def int_in(lowest: int, highest: int):
    """An integer in ``lowest..highest`` (argparse ``type=``): a flag has the range of the file
    field it overrides."""
    at_least = _int_at_least(lowest)

    def parse(text: str) -> int:
        v = at_least(text)
        if v > highest:
            raise argparse.ArgumentTypeError(f"expected an integer in {lowest}..{highest}, got {v}")
        return v

    parse.__name__ = f"integer in {lowest}..{highest}"
    return parse


positive_int = _int_at_least(1)
"""An integer >= 1 (argparse ``type=``)."""

non_negative_int = _int_at_least(0)
"""An integer >= 0 (argparse ``type=``)."""


def scheduler_address(text: str) -> str:
    """A Dask scheduler address ``tcp://HOST:PORT`` (argparse ``type=``): checked before a
    connection is tried, so a typo is one line, not a 20 s timeout."""
    from urllib.parse import urlsplit

    u = urlsplit(text)
    try:
        port = u.port
    except ValueError:
        port = None
    if u.scheme not in ("tcp", "tls") or not u.hostname:
        raise argparse.ArgumentTypeError(f"expected tcp://HOST:PORT (the address the Dask scheduler prints), got {text!r}")
    if port is None:
        raise argparse.ArgumentTypeError(f"no port in {text!r}: expected tcp://HOST:PORT (the address the Dask scheduler prints)")
    return text




_INPUT_FLAGS = {"study": "STUDY", "designs": "DESIGN", "tuning": "TUNING", "logs": "LOG", "holdout": "--holdout",
                "sweep": "SWEEP", "envelope": "ENVELOPE", "design": "--design", "urdf": "--urdf", "csv": "--csv",
                "nominal": "--nominal", "model": "--model", "register_map": "--register-map"}
"""Every parsed argument that names a file the command reads."""

_FILE_OUTPUT_FLAGS = {"output": "-o", "json": "--json", "figure": "--figure", "junit": "--junit"}
"""Every parsed argument that names a file the command writes (``-o`` of ``urdf`` and ``servo
logs`` is a folder: the files in it are guarded by :func:`headdesign._io.guard_inputs`)."""

_FOLDER_OUTPUTS = {("urdf", None), ("servo", "logs")}


def refuse_outputs_onto_inputs(args) -> None:
    """Bad input (before any work) when an output flag names a file the command reads: ``export
    T.json -o T.json`` would replace its own input. Every input path is also registered with
    :func:`headdesign._io.guard_inputs`, so that no output written inside a folder flag
    (``--figure-dir``, ``urdf -o``) replaces one either."""
    from .._io import guard_inputs
    from ..errors import InputError

    inputs: dict[Path, str] = {}
    for dest in _INPUT_FLAGS:
        v = getattr(args, dest, None)
        for p in (v if isinstance(v, (list, tuple)) else [v]):
            if isinstance(p, str) and p:
                inputs[Path(p).resolve()] = p
    guard_inputs(inputs)
    folder_o = (getattr(args, "command", None), getattr(args, "servo_command", None)) in _FOLDER_OUTPUTS
    for dest, flag in _FILE_OUTPUT_FLAGS.items():
        if dest == "output" and folder_o:
            continue
        v = getattr(args, dest, None)
        if isinstance(v, str) and v and Path(v).resolve() in inputs:
            raise InputError(None, flag, f"{v} is an input of this command (it would be replaced); write elsewhere")


def camera_intrinsics(path):
    """The cameras' intrinsics: ``--camera``'s ``[camera]`` table (a gaze study's or a
    manifest's), else Sec. 6.1's."""
    from .._toml import read_toml
    from ..errors import StudyError
    from ..gaze.camera import Intrinsics, read_camera

    if not path:
        return Intrinsics()
    p = Path(path)
    table = read_toml(p, StudyError).get("camera", {})
    if not isinstance(table, dict):
        raise StudyError(p, "camera", f"a table ([camera]), got {type(table).__name__}")
    return read_camera(p, table, rendering=True)[0]
