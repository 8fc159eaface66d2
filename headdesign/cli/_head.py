"""The head on the bench for a command: its cameras opened and its servos on the bus, checked."""

from __future__ import annotations

from contextlib import contextmanager

from ..errors import InputError


@contextmanager
def open_head(args, design, model, rmap, ids, intrinsics=None):
    """``(BusHead, {side: CameraSource})`` for ``--port`` (every ID answering once) and, with
    ``intrinsics``, ``--left`` and ``--right`` (opened first: a camera that gives no frame is
    refused before the bus is touched); everything closed after."""
    from ..design import JOINTS
    from ..gaze.bus_head import BusHead
    from ..gaze.sources import open_source
    from .servo_commands import _bus, check_census

    cams = {}
    try:
        if intrinsics is not None:
            for side in ("left", "right"):
                cams[side] = open_source(getattr(args, side), intrinsics, f"--{side}")
        with _bus(args.port, rmap, args.baud) as bus:
            check_census(bus, list(ids.values()), args.port)
            yield BusHead(bus, ids, {j: model.parameters for j in JOINTS}, {j: design.drive_direction(j) for j in JOINTS}), cams
    finally:
        for c in cams.values():
            c.close()


def bench_get(url: str, path: str, query: str = "") -> None:
    """A GET of the emulated bench's control ``path`` (``--bench``: ``servo emulate --cameras``
    prints it): ``show/rings``, ``place/initial``, ``adjust/left?...``; an unreachable or refusing
    bench is one line naming ``--bench``."""
    from urllib.error import URLError
    from urllib.request import urlopen

    where = f"{url.rstrip('/')}/{path}"
    try:
        with urlopen(where + query, timeout=10) as r:
            r.read()
    except (URLError, OSError) as e:
        raise InputError(None, "--bench", f"{where}: {getattr(e, 'reason', e)}") from None
