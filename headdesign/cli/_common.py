"""What every command shares: exit codes, output lines, flag parsing (private to the CLI)."""

from __future__ import annotations

from ..errors import StudyError

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2


def say(msg: str, quiet: bool = False) -> None:
    if not quiet:
        print(msg, flush=True)


def one_line(e: Exception) -> str:
    return " ".join(str(e).split())


def parse_pairs(text: str | None, flag: str, cast=float) -> dict:
    """``NAME=VALUE,NAME=VALUE`` of a flag as a dict, each value through ``cast``."""
    out = {}
    for item in (text.split(",") if text else []):
        k, _, v = item.partition("=")
        try:
            out[k.strip()] = cast(v)
        except ValueError:
            raise StudyError("command line", flag, f"expected NAME=VALUE pairs, got {item!r}") from None
    return out
