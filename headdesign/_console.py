"""The ``headdesign`` console script and ``python -m headdesign``: Ctrl-C and SIGTERM are
taken over (:func:`headdesign._signals.run`) before the command line interface is imported, so
that a signal at any instant of the run — the import included — ends it with one line and exit
130."""

from __future__ import annotations

from ._signals import run


def main(argv=None) -> int:
    """The console script: the handlers first, then the (slow) import of the CLI."""

    def body():
        from .cli import _main

        return _main(argv)

    return run(body)
