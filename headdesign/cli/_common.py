"""What every command shares: exit codes, output lines, flag parsing (private to the CLI)."""

from __future__ import annotations

import argparse
import math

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
    """An argparse ``type=`` for ``NAME=VALUE,NAME=VALUE``: a dict, each value through ``cast``."""
    def parse(text: str) -> dict:
        out = {}
        for item in text.split(","):
            k, sep, v = item.partition("=")
            try:
                if not sep or not k.strip():
                    raise ValueError
                out[k.strip()] = cast(v)
            except ValueError:
                raise argparse.ArgumentTypeError(f"expected {what} pairs, got {item!r}") from None
        return out

    parse.__name__ = f"{what} pairs"
    return parse
