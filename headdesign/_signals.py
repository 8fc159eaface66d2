"""Signals as one line and exit 130: :func:`run` takes over SIGINT and SIGTERM around a body, so
that a signal at any instant of it ends the run with one line and exit 130, never a traceback
or a silent death. A foundation module that imports nothing of headdesign, so that the console
script can enter it before the (slow) import of the command line interface."""

from __future__ import annotations

INTERRUPTED = "headdesign: interrupted; no file is half-written (those reported as written are complete)"
EXIT_INTERRUPTED = 130


def run(body):
    """``body()``'s exit code, with SIGINT and SIGTERM raising KeyboardInterrupt in the main
    thread (and noted); a run a signal ended says so in one line and returns 130 — also when a
    library the command was in swallows the KeyboardInterrupt or fails on it (an import cut
    half-way: scipy then raises a NameError). A handler someone else installed is left alone
    (a test runner's, the export's deferral while a servo is written)."""
    import signal
    import sys
    import threading

    noted, done = [], []

    def on_signal(signum, frame):
        noted.append(signum)
        if not done:
            raise KeyboardInterrupt

    previous = {}
    if threading.current_thread() is threading.main_thread():
        for s, default in ((signal.SIGINT, signal.default_int_handler), (signal.SIGTERM, signal.SIG_DFL)):
            if signal.getsignal(s) is default:
                previous[s] = signal.signal(s, on_signal)
    rc = None
    try:
        rc = body()
    except KeyboardInterrupt:
        noted.append(signal.SIGINT)
    except Exception:
        if not noted:
            raise
    finally:
        done.append(True)
        for s, h in previous.items():
            signal.signal(s, h)
    if noted and rc != EXIT_INTERRUPTED:
        print(INTERRUPTED, file=sys.stderr)
        return EXIT_INTERRUPTED
    return rc
