"""Virtual cameras served as an IP camera serves them: Motion-JPEG over HTTP on loopback.

``cv2.VideoCapture("http://127.0.0.1:PORT/left.mjpg")`` opens such a stream as it opens a real
IP camera's (OpenCV's FFmpeg backend reads ``multipart/x-mixed-replace``), so a command reads the
emulator's cameras on the code path it reads real ones (:mod:`headdesign.gaze.sources`). Each
frame is made when it is sent, by a callable per camera: a renderer of the scene at the servos'
true angles at that instant gives frames of what the head really does, not of what it was told.

The server listens on 127.0.0.1 only (a virtual camera is a test fixture, not a service).
"""

from __future__ import annotations

import threading
import time
from typing import Callable

import numpy as np

BOUNDARY = "headdesignframe"
LOOPBACK = "127.0.0.1"


class FrameStream:
    """An MJPEG-over-HTTP server for named cameras (``/<name>.mjpg``), in background threads.

    Args:
        cameras: ``{name: callable}``, each returning the camera's next frame, RGB ``uint8``.
        controls: ``{path: callable}``: a GET of ``/<path>?k=v&...`` calls it with the query's
            ``k=v`` as keyword strings (the bench's ``show/rings``, ``adjust/left?rotation_deg=...``).
        port: 0 picks a free port (see :attr:`urls`).
        fps: The most frames per second sent on each connection.
        quality: JPEG quality (OpenCV's 0..100).
    """

    def __init__(self, cameras: dict[str, Callable[[], np.ndarray]], port: int = 0, fps: float = 30.0, quality: int = 95,
                 controls: dict[str, Callable[[], None]] | None = None):
        from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

        import cv2

        stream = self
        self.cameras = dict(cameras)
        self.controls = dict(controls or {})
        self.fps = float(fps)
        self.sent = {name: 0 for name in self.cameras}
        self._stop = threading.Event()

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args):  # no access log on stderr
                pass

            def do_GET(self):
                from urllib.parse import parse_qsl

                path, _, query = self.path.partition("?")
                if path.strip("/") in stream.controls:
                    try:
                        stream.controls[path.strip("/")](**dict(parse_qsl(query)))
                    except (TypeError, ValueError) as e:  # a control's parameters wrong: said, not a traceback
                        self.send_error(400, " ".join(str(e).split())[:200])
                        return
                    body = b"ok\n"
                    self.send_response(200)
                    self.send_header("Content-Type", "text/plain")
                    self.send_header("Content-Length", str(len(body)))
                    self.end_headers()
                    self.wfile.write(body)
                    return
                name = self.path.strip("/").removesuffix(".mjpg")
                if name not in stream.cameras:
                    self.send_error(404, f"no camera {name!r}; this server has {', '.join(stream.cameras)}")
                    return
                self.send_response(200)
                self.send_header("Content-Type", f"multipart/x-mixed-replace; boundary={BOUNDARY}")
                self.send_header("Cache-Control", "no-cache")
                self.end_headers()
                period = 1.0 / stream.fps
                last = None  # (the frame, its JPEG) last sent on this connection
                try:
                    while not stream._stop.is_set():
                        t = time.monotonic()
                        rgb = stream.cameras[name]()
                        if last is not None and last[0] is rgb:  # the camera gave its last frame again: sent as coded
                            data = last[1]
                        else:
                            ok, buf = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, quality])
                            if not ok:
                                return
                            data = buf.tobytes()
                            last = (rgb, data)
                        self.wfile.write(f"--{BOUNDARY}\r\nContent-Type: image/jpeg\r\nContent-Length: {len(data)}\r\n\r\n".encode()
                                         + data + b"\r\n")
                        self.wfile.flush()
                        stream.sent[name] += 1
                        time.sleep(max(0.0, period - (time.monotonic() - t)))
                except (BrokenPipeError, ConnectionResetError):  # the reader went away
                    return

        self._server = ThreadingHTTPServer((LOOPBACK, port), Handler)
        self._server.daemon_threads = True
        self.port = self._server.server_address[1]
        self._thread = threading.Thread(target=self._server.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True)

    @property
    def urls(self) -> dict[str, str]:
        """``{name: URL}`` of every camera, for ``cv2.VideoCapture`` or ``--left``/``--right``."""
        return {name: f"http://{LOOPBACK}:{self.port}/{name}.mjpg" for name in self.cameras}

    def start(self) -> "FrameStream":
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop serving (an open connection ends after its current frame)."""
        self._stop.set()
        self._server.shutdown()
        self._server.server_close()

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()
