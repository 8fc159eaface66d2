"""Camera sources: where a real head's images come from, on one code path for every kind.

A source is what a user names on the command line (``--left SOURCE``):

- a device index (``0``, ``/dev/video2``): a USB camera, through ``cv2.VideoCapture``;
- a stream URL (``http://...``, ``https://...``, ``rtsp://...``): an IP camera, or the emulator's
  virtual cameras, through ``cv2.VideoCapture`` (OpenCV's FFmpeg backend reads MJPEG over HTTP);
- a video file (``.avi``, ``.mp4``, ``.mkv`` ...): through ``cv2.VideoCapture``;
- a folder of images (PNG, JPG), taken in the order of their names: a session recorded earlier.

Each gives RGB ``uint8`` frames of the camera's size (:class:`~headdesign.gaze.camera.Intrinsics`:
the study's ``[camera]``). A source is checked when it is opened: it must open, give a first
frame within ``timeout_s``, of the camera's size, and the camera's principal point must lie in it;
each failure is one line naming the source and the reason (:class:`SourceError`, bad input).
A frame that stops coming later (a stream that dies mid-session, a folder used up) is the same
error, at :meth:`CameraSource.grab`.

A live source (a device or a stream) is read all the time by a thread of its own, as a live
camera must be: a stream not read piles frames up in the network's buffers, and the next read
would give one from seconds ago. :meth:`CameraSource.grab` gives the next frame that arrives;
``grab(settled=True)`` the first whose capture began after the call (the one in flight when it
was called may show the head still moving): what a calibration takes after the servos stop.
"""

from __future__ import annotations

import os
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError
from .camera import Intrinsics

os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")
"""QUIET_FFMPEG: FFmpeg's AV_LOG_QUIET (read when OpenCV first opens a capture through it): a
stream that drops is said once, by :class:`SourceError`, not by FFmpeg on every read."""

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")
VIDEO_SUFFIXES = (".avi", ".mp4", ".mkv", ".mov", ".mjpg", ".mjpeg", ".webm")
URL_SCHEMES = ("http://", "https://", "rtsp://", "rtmp://", "udp://", "tcp://")
DEFAULT_TIMEOUT_S = 5.0
"""How long a source may take to give a frame: a USB camera starts in about a second, a stream
over a network in a few."""


class SourceError(InputError):
    """A camera source that cannot be opened or stops giving frames of the camera's size."""


@dataclass
class CameraSource:
    """Frames from one camera (see the module docstring for the kinds).

    Attributes:
        spec: What the user named (for messages).
        field: The flag or field that named it (``--left``), for messages.
        intrinsics: The camera the frames must fit.
        kind: ``device``, ``stream``, ``video`` or ``folder``.
        frames: How many frames :meth:`grab` has given.
    """

    spec: str
    field: str
    intrinsics: Intrinsics
    kind: str
    timeout_s: float = DEFAULT_TIMEOUT_S
    frames: int = 0
    _capture: object = field(default=None, repr=False)
    _files: list = field(default_factory=list, repr=False)
    _first: np.ndarray | None = field(default=None, repr=False)
    _live: "_LiveReader | None" = field(default=None, repr=False)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self) -> None:
        if self._live is not None:
            self._live.stop()
            self._live = None
        if self._capture is not None:
            self._capture.release()
            self._capture = None

    def grab(self, settled: bool = False) -> np.ndarray:
        """The next frame, RGB ``uint8`` (H, W, 3), of the camera's size. ``settled``: of a live
        source, the first frame whose capture began after this call (of a video or a folder,
        the next one: they are not live).

        Raises:
            SourceError: the source gave no frame within ``timeout_s`` (a stream that stopped, a
                video or folder at its end), or one of another size.
        """
        if self._live is not None:
            img = self._live.next(2 if settled else 1)
        elif self._first is not None:
            img, self._first = self._first, None
        elif self.kind == "folder":
            img = self._next_file()
        else:
            img = self._read()
        self.frames += 1
        return img

    # -- the kinds -----------------------------------------------------------------------------
    def _read(self) -> np.ndarray:
        return self._read_timed()[0]

    def _read_timed(self) -> tuple:
        """(the next frame, how long the grab waited for its bytes, s): ``cv2.VideoCapture.grab``
        demuxes a frame without decoding it, so its time is the wait for data, not the CPU."""
        import cv2

        deadline = time.monotonic() + self.timeout_s
        while True:
            # No fd-2 capture here: a live source is read on a thread of its own, and swapping
            # the process's stderr from two threads loses it. FFmpeg is quiet (QUIET_FFMPEG).
            t0 = time.monotonic()
            ok = self._capture.grab() if self._capture is not None else False
            waited = time.monotonic() - t0
            ok, bgr = self._capture.retrieve() if ok else (False, None)
            if ok and bgr is not None:
                break
            if self.kind in ("video",) or time.monotonic() > deadline:
                what = "the video has no more frames" if self.kind == "video" else f"no frame within {self.timeout_s:g} s"
                raise SourceError(self.spec, self.field, f"{what} (after {self.frames} frame(s))")
            time.sleep(0.01)
        return self._checked(cv2.cvtColor(bgr if bgr.ndim == 3 else cv2.cvtColor(bgr, cv2.COLOR_GRAY2BGR), cv2.COLOR_BGR2RGB)), waited

    def _next_file(self) -> np.ndarray:
        import cv2

        from .._io import captured_stderr

        if self.frames >= len(self._files):
            raise SourceError(self.spec, self.field, f"no more images: the folder's {len(self._files)} are used up")
        p = self._files[self.frames]
        with captured_stderr():  # libpng and libjpeg write their complaints straight to fd 2
            bgr = cv2.imread(str(p), cv2.IMREAD_COLOR)
        if bgr is None:
            raise SourceError(p, self.field, f"{p.name}: not an image OpenCV can read")
        return self._checked(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), p)

    def _checked(self, rgb: np.ndarray, where=None) -> np.ndarray:
        h, w = rgb.shape[:2]
        if (w, h) != self.intrinsics.size:
            raise SourceError(where or self.spec, self.field,
                              f"frames are {w} x {h} px; the camera's is {self.intrinsics.width_px} x {self.intrinsics.height_px} "
                              "(camera.width_px, camera.height_px)")
        return np.ascontiguousarray(rgb)


def grab_all(sources: dict, settled: bool = False) -> dict:
    """``{name: frame}`` of several sources at once: of live ones, frames whose capture began
    after the call when ``settled`` (each source's wait runs beside the others', not after
    them: two cameras at 30 frames/s give a settled pair in two frame periods, not four)."""
    marks = {k: s._live.mark(2 if settled else 1) for k, s in sources.items() if s._live is not None}
    out = {}
    for k, s in sources.items():
        if k in marks:
            out[k] = s._live.next(2 if settled else 1, marks[k])
            s.frames += 1
        else:
            out[k] = s.grab(settled)
    return out


def open_source(spec, intrinsics: Intrinsics, field: str = "--camera", timeout_s: float = DEFAULT_TIMEOUT_S) -> CameraSource:
    """Open a camera source and take its first frame (kept for the first :meth:`~CameraSource.grab`).

    Raises:
        SourceError: one line naming the source and why it gives no frames of this camera.
    """
    import cv2

    spec = str(spec)
    cx, cy = intrinsics.principal_point
    if not (0 <= cx < intrinsics.width_px and 0 <= cy < intrinsics.height_px):
        raise SourceError(spec, field, f"the camera's principal point ({cx:g}, {cy:g}) px lies outside its "
                                       f"{intrinsics.width_px} x {intrinsics.height_px} frame (camera.cx_px, camera.cy_px)")
    path = Path(spec)
    if spec.isdigit() or spec.startswith("/dev/video"):
        kind, target = "device", int(spec) if spec.isdigit() else spec
    elif spec.lower().startswith(URL_SCHEMES):
        kind, target = "stream", spec
    elif path.is_dir():
        files = sorted(p for p in path.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES)
        if not files:
            raise SourceError(spec, field, f"a folder with no images ({', '.join(IMAGE_SUFFIXES)})")
        src = CameraSource(spec, field, intrinsics, "folder", timeout_s, _files=files)
        src._first = src._next_file()
        src.frames = 0
        return src
    elif path.is_file():
        if path.suffix.lower() not in VIDEO_SUFFIXES:
            raise SourceError(spec, field, f"not a video ({', '.join(VIDEO_SUFFIXES)}), a folder of images, a device or a URL")
        kind, target = "video", spec
    else:
        raise SourceError(spec, field, "not found: give a device index (0), a stream URL (http://...), a video file or a folder of images")
    from .._io import captured_stderr

    with captured_stderr():  # the backends report a missing device or an unreachable host on fd 2
        params = [cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, int(timeout_s * 1000), cv2.CAP_PROP_READ_TIMEOUT_MSEC, int(timeout_s * 1000)]
        cap = cv2.VideoCapture(target, cv2.CAP_ANY, params) if kind != "device" else cv2.VideoCapture(target)
        if not cap.isOpened():
            cap.release()
            raise SourceError(spec, field, {"device": "no camera at this device", "stream": "cannot open the stream",
                                            "video": "not a video OpenCV can read"}[kind])
        src = CameraSource(spec, field, intrinsics, kind, timeout_s, _capture=cap)
        try:
            src._first = src._read()
        except SourceError as e:
            src.close()
            if kind == "video" and "no more frames" in e.reason:
                raise SourceError(spec, field, "opens but gives no frame") from None
            raise
    if kind in ("device", "stream"):
        src._live = _LiveReader(src)
    return src


class _LiveReader:
    """Reads a live source all the time in a thread; :meth:`next` hands out frames that arrive
    after it is called (see the module docstring).

    A frame that arrives after the call is not yet a frame *taken* after it: a reader that fell
    behind (the host busy) reads frames that waited in the network's and FFmpeg's buffers, each
    grab returning at once. A grab that had to wait for its bytes — longer than
    :data:`WAITED_FRACTION` of the frames' period, measured; the grab's time, not the decoding's,
    so a busy CPU does not pass for a wait — found the buffers empty. Two such grabs in a row
    (one could be a thread the scheduler held back), both begun after the call: the frame after
    them was taken after the call. ``settled`` hands out that one."""

    WAITED_FRACTION = 0.5
    """A reader that keeps up waits nearly a whole period at each grab; a piled-up frame comes at
    once, late only by the host's scheduling (Python's GIL switches every 5 ms): half a period
    (17 ms at 30 frames/s) tells them apart."""

    def __init__(self, src: CameraSource):
        self.src = src
        self.count = 0
        self.frame = src._first
        self.error: SourceError | None = None
        self.fresh: list = []
        """The latest reads that had to wait: (when each began, monotonic s; the count of its frame)."""
        self._gaps: list = []
        self._cond = threading.Condition()
        self._stop = threading.Event()
        src._first = None
        self._thread = threading.Thread(target=self._run, daemon=True, name=f"camera {src.spec}")
        self._thread.start()

    def _run(self) -> None:
        last = time.monotonic()
        streak = []  # the begin times of the latest grabs in a row that waited
        while not self._stop.is_set():
            begun = time.monotonic()
            try:
                img, waited = self.src._read_timed()
            except SourceError as e:
                with self._cond:
                    self.error = e
                    self._cond.notify_all()
                return
            now = time.monotonic()
            self._gaps = (self._gaps + [now - last])[-15:]
            last = now
            period = float(np.median(self._gaps))
            streak = (streak + [begun])[-2:] if waited > max(0.002, self.WAITED_FRACTION * period) else []
            with self._cond:
                self.frame, self.count = img, self.count + 1
                if len(streak) == 2:
                    self.fresh = (self.fresh + [(streak[0], self.count)])[-60:]
                self._cond.notify_all()

    def mark(self, frames: int) -> tuple:
        """What :meth:`next` waits for, from now: (the count ``frames`` on, now)."""
        with self._cond:
            return self.count + frames, time.monotonic()

    def next(self, frames: int, target: tuple | None = None) -> np.ndarray:
        """The ``frames``-th frame to arrive from now, or from the :meth:`mark` ``target`` (the
        first one already taken: handed out once). ``frames`` 2 (``settled``): the frame after
        the first read begun after the call that waited for its frame (see the class)."""
        with self._cond:
            if self.frame is not None and self.count == 0 and self.src.frames == 0:
                return self.frame  # the frame open_source checked: the first grab's
            target, since = (self.count + frames, time.monotonic()) if target is None else target
            deadline = time.monotonic() + self.src.timeout_s * frames

            def ready():
                if frames < 2:
                    return self.count >= target
                first = next((c for b, c in self.fresh if b >= since), None)
                return first is not None and self.count > first and self.count >= target

            while not ready() and self.error is None:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise SourceError(self.src.spec, self.src.field, f"no frame within {self.src.timeout_s:g} s "
                                                                     f"(after {self.src.frames} frame(s))")
                self._cond.wait(left)
            if not ready():
                raise self.error
            return self.frame

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=self.src.timeout_s + 1.0)
