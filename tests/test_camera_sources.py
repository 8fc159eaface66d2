"""Camera sources (headdesign/gaze/sources.py): folders of images and videos through the same
code path as a USB or IP camera, checked against the camera's size.

Truths: the frames the test writes (exact for PNG; within the codec's loss for a Motion-JPEG
video, told apart by their distinct levels), and the sizes it chooses."""

from __future__ import annotations

import numpy as np
import pytest

from headdesign.gaze.camera import Intrinsics
from headdesign.gaze.sources import SourceError, open_source

CAM = Intrinsics()  # the paper's 640 x 480 camera


def _frames(n, w=640, h=480, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        img = np.full((h, w, 3), 30 + 40 * k, np.uint8)
        img[100:200, 100:300] = rng.integers(0, 255, (100, 200, 3), dtype=np.uint8)  # texture
        out.append(img)
    return out


def _write_folder(folder, frames):
    import cv2

    folder.mkdir()
    for k, f in enumerate(frames):
        cv2.imwrite(str(folder / f"shot_{k:03d}.png"), cv2.cvtColor(f, cv2.COLOR_RGB2BGR))


def test_a_folder_gives_its_images_in_name_order_then_stops(tmp_path):
    frames = _frames(3)
    _write_folder(tmp_path / "left", frames)
    (tmp_path / "left" / "notes.txt").write_text("not an image")
    with open_source(tmp_path / "left", CAM, "--left") as src:
        assert src.kind == "folder"
        for f in frames:
            np.testing.assert_array_equal(src.grab(), f)
        with pytest.raises(SourceError) as e:
            src.grab()
    assert e.value.field == "--left" and "no more images" in e.value.reason and "3" in e.value.reason


def test_a_video_file_gives_its_frames_in_order_through_videocapture(tmp_path):
    import cv2

    frames = _frames(5)
    path = tmp_path / "left.avi"
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, CAM.size)
    assert w.isOpened()
    for f in frames:
        w.write(cv2.cvtColor(f, cv2.COLOR_RGB2BGR))
    w.release()
    with open_source(path, CAM, "--left") as src:
        assert src.kind == "video"
        for f in frames:
            got = src.grab()
            assert got.shape == (480, 640, 3) and got.dtype == np.uint8
            # Motion-JPEG is lossy: the flat level within a few grey levels, the texture close.
            assert abs(float(got[400:, 400:].mean()) - float(f[400:, 400:].mean())) < 3
            assert np.mean(np.abs(got.astype(int) - f.astype(int))) < 12
        with pytest.raises(SourceError) as e:
            src.grab()
    assert "no more frames" in e.value.reason and "5 frame" in e.value.reason


def test_frames_of_another_size_are_one_line(tmp_path):
    _write_folder(tmp_path / "small", _frames(2, w=320, h=240))
    with pytest.raises(SourceError) as e:
        open_source(tmp_path / "small", CAM, "--right")
    assert "320 x 240" in e.value.reason and "640 x 480" in e.value.reason and e.value.field == "--right"
    assert e.value.file.endswith("shot_000.png") and "\n" not in str(e.value)


@pytest.mark.parametrize("make, words", [
    (lambda p: p / "nowhere", "not found"),
    (lambda p: (p / "empty").mkdir() or p / "empty", "no images"),
    (lambda p: (p / "x.txt").write_text("hi") and p / "x.txt", "not a video"),
    (lambda p: (p / "broken.avi").write_bytes(b"\x00" * 1000) and p / "broken.avi", "video"),
    (lambda p: "57", "no camera at this device"),
])
def test_a_source_that_gives_nothing_is_one_line(tmp_path, make, words):
    spec = make(tmp_path)
    with pytest.raises(SourceError) as e:
        open_source(spec, CAM, "--left", timeout_s=0.5)
    assert words in e.value.reason and "\n" not in str(e.value) and e.value.field == "--left"


def test_a_principal_point_outside_the_frame_is_refused(tmp_path):
    _write_folder(tmp_path / "left", _frames(1))
    with pytest.raises(SourceError) as e:
        open_source(tmp_path / "left", Intrinsics(cx_px=700.0), "--left")
    assert "principal point" in e.value.reason and "camera.cx_px" in e.value.reason


def test_a_virtual_camera_stream_opens_as_an_ip_camera_and_shows_what_is_true_when_sent():
    """FrameStream serves MJPEG over HTTP on loopback; open_source reads it by URL through
    cv2.VideoCapture as it reads an IP camera. Frames are made when sent: after the state the
    renderer reads changes, the frames show the new state (within the stream's few-frame lag)."""
    from headdesign.gaze.stream import FrameStream

    state = {"level": 60}

    def render():
        img = np.full((480, 640, 3), state["level"], np.uint8)
        img[200:280, 280:360] = 255 - state["level"]
        return img

    with FrameStream({"left": render}, fps=60.0) as stream:
        url = stream.urls["left"]
        assert url.startswith("http://127.0.0.1:") and url.endswith("/left.mjpg")
        with open_source(url, CAM, "--left", timeout_s=5.0) as src:
            assert src.kind == "stream"
            first = src.grab()
            assert abs(float(first[:100, :100].mean()) - 60) < 3 and abs(float(first[220:260, 300:340].mean()) - 195) < 4
            state["level"] = 180
            levels = [float(src.grab()[:100, :100].mean()) for _ in range(40)]
            assert abs(levels[-1] - 180) < 3, levels
        assert stream.sent["left"] >= 41


def test_a_stream_that_stops_mid_session_is_one_line():
    from headdesign.gaze.stream import FrameStream

    stream = FrameStream({"left": lambda: np.full((480, 640, 3), 90, np.uint8)}, fps=60.0).start()
    src = open_source(stream.urls["left"], CAM, "--left", timeout_s=1.0)
    src.grab()
    stream.stop()
    with pytest.raises(SourceError) as e:
        for _ in range(200):  # frames already buffered come first
            src.grab()
    src.close()
    assert e.value.field == "--left" and ("no frame within" in e.value.reason or "no more frames" in e.value.reason)
    assert "\n" not in str(e.value)


def test_an_unknown_camera_on_the_stream_is_one_line():
    from headdesign.gaze.stream import FrameStream

    with FrameStream({"left": lambda: np.zeros((480, 640, 3), np.uint8)}) as stream:
        with pytest.raises(SourceError) as e:
            open_source(stream.urls["left"].replace("left", "middle"), CAM, "--right", timeout_s=1.0)
    assert "stream" in e.value.reason and e.value.field == "--right"


def test_a_settled_frame_was_taken_after_the_call_even_from_a_reader_that_fell_behind():
    """Each frame carries its number in its pixels (the server's count of frames made). The
    reader is held back for a while (a busy host): frames pile up in the network's buffers. A
    settled grab must still give a frame made after it was called, not one from the pile."""
    import threading
    import time

    from headdesign.gaze.camera import Intrinsics
    from headdesign.gaze.sources import open_source
    from headdesign.gaze.stream import FrameStream

    made = {"n": 0}
    lock = threading.Lock()

    def camera():
        with lock:
            made["n"] += 1
            n = made["n"]
        return np.full((480, 640, 3), n % 200 + 20, np.uint8)  # JPEG keeps a flat grey level to ±1

    with FrameStream({"cam": camera}, fps=60.0) as stream:
        src = open_source(stream.urls["cam"], Intrinsics(), "--left")
        try:
            real = src._read_timed
            slow = {"on": True}

            def lagging():
                if slow["on"]:
                    time.sleep(0.05)  # slower than the stream: frames pile up
                return real()

            src._read_timed = lagging
            time.sleep(1.5)
            slow["on"] = False
            with lock:
                at_call = made["n"]
            got = int(np.median(src.grab(settled=True))) - 20
            assert got >= at_call % 200, (got, at_call)
        finally:
            src.close()

