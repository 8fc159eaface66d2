"""The web viewer in a real browser: headless Chromium (Debian's ``chromium``, driven by
Playwright over the DevTools protocol, WebGL by SwiftShader, no GPU) loads the page, the tilt
slider is moved through the page with the keyboard, as a user would, and the screenshots show
the head drawn and moved.

The truths: the server's own slider (the page's input reached it), and the pixels: the head
(its parts' colours) covers part of the 3-D canvas, and the camera frusta (drawn in one green)
rise when the tilt goes to its upper limit (a positive tilt raises the gaze: the cameras' own
kinematics, :func:`headdesign.dynamics.gaze_shift.joint_signs`). The screenshots are kept in
``tests/artifacts/`` (``HEADDESIGN_ARTIFACTS`` to move them); the README shows one.

Skipped, with the reason, only where no Chromium is installed (``.ci/run`` installs Debian's
package when it can)."""

from __future__ import annotations

import contextlib
import os
import shutil
import time
from pathlib import Path

import numpy as np
import pytest

from headdesign.dynamics import build_head_model
from headdesign.dynamics.gaze_shift import joint_signs
from headdesign.viewer import HeadViewer, default_motions
from headdesign.viewer.app import FRUSTUM_RGB

from conftest import ROOT

CHROMIUM = os.environ.get("HEADDESIGN_CHROMIUM") or shutil.which("chromium") or shutil.which("chromium-browser")
ARTIFACTS = Path(os.environ.get("HEADDESIGN_ARTIFACTS", ROOT / "tests" / "artifacts"))
VIEWPORT = {"width": 1280, "height": 800}
CANVAS = (slice(170, 800), slice(0, 920))
"""The screenshot's 3-D view: below the toasts, left of the GUI panel (rows, columns)."""

pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="no Chromium on this machine: install Debian's chromium package "
                                                          "(apt-get install chromium; .ci/run does it when it can)")


def _pixels(png: bytes) -> np.ndarray:
    import cv2

    img = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)[:, :, ::-1].astype(int)
    return img[CANVAS]


def _frustum_mask(rgb) -> np.ndarray:
    r, g, b = (rgb[..., k] for k in range(3))
    return (np.abs(r - FRUSTUM_RGB[0]) < 60) & (np.abs(g - FRUSTUM_RGB[1]) < 60) & (np.abs(b - FRUSTUM_RGB[2]) < 60) & (g - r > 60) & (g - b > 50)


def _head_mask(rgb) -> np.ndarray:
    """The parts: coloured (saturated) or dark pixels, not the frusta's green; the white
    background and the grey grid are neither."""
    sat = rgb.max(axis=2) - rgb.min(axis=2)
    return ((sat > 40) | (rgb.max(axis=2) < 110)) & ~_frustum_mask(rgb)


def _wait_for(page, test, timeout_s=120.0):
    """Screenshots until ``test(pixels)`` holds; the last one."""
    deadline = time.monotonic() + timeout_s
    while True:
        png = page.screenshot()
        if test(_pixels(png)) or time.monotonic() > deadline:
            return png
        page.wait_for_timeout(500)


@pytest.fixture(scope="module")
def viewer(bbcpd):
    v = HeadViewer(bbcpd, default_motions(build_head_model(bbcpd))[0], port=0)
    yield v
    v.close()


def test_the_page_draws_the_head_and_the_slider_moves_it(viewer):
    assert joint_signs(viewer.head)["tilt"] > 0  # a positive tilt raises the gaze (else the check below flips)
    with _page(viewer) as page:
        before = _wait_for(page, lambda px: _frustum_mask(px).sum() > 500 and _head_mask(px).mean() > 0.01)
        (ARTIFACTS / "viewer_before.png").write_bytes(before)
        px0 = _pixels(before)
        assert _head_mask(px0).mean() > 0.01, "the head is not drawn (see tests/artifacts/viewer_before.png)"
        assert _frustum_mask(px0).sum() > 500, "the frusta are not drawn"

        slider = page.get_by_role("slider").first  # the Joints folder's first: tilt
        slider.focus()
        page.keyboard.press("End")
        top = viewer._sliders["tilt"].max
        deadline = time.monotonic() + 60
        while viewer._sliders["tilt"].value != top and time.monotonic() < deadline:
            time.sleep(0.1)
        assert viewer._sliders["tilt"].value == top, "the page's slider did not reach the server"

        y0 = np.nonzero(_frustum_mask(px0))[0].mean()
        after = _wait_for(page, lambda px: _frustum_mask(px).sum() > 500 and np.nonzero(_frustum_mask(px))[0].mean() < y0 - 40)
        (ARTIFACTS / "viewer_after.png").write_bytes(after)
        px1 = _pixels(after)
        y1 = np.nonzero(_frustum_mask(px1))[0].mean()
        assert y1 < y0 - 40, f"the frusta did not rise: mean row {y0:.0f} -> {y1:.0f} px (tests/artifacts/viewer_*.png)"
        changed = (np.abs(px1 - px0).sum(axis=2) > 60).mean()
        assert changed > 0.01, f"{changed:.1%} of the view changed"
        assert _head_mask(px1).mean() > 0.01


def test_play_from_the_page_runs_the_motion_and_the_page_reads_its_torque(viewer):
    """The Play button clicked in the page: the server plays the selected motion (the Fig. 12
    run) to its end, and the page's torque field for the tilt shows the torque the server read
    out at that instant (RNEA at the motion's end, N·m, to the field's digits)."""
    name = next(n for n in viewer.motions if n.startswith("Fig. 12"))
    viewer._motion_dd.value = name
    with _page(viewer) as page:
        page.get_by_role("button", name="Play").click(timeout=120_000)
        deadline = time.monotonic() + 60
        while not viewer.playing and time.monotonic() < deadline:
            time.sleep(0.02)
        while viewer.playing and time.monotonic() < deadline:
            time.sleep(0.05)
        end = round(viewer.motions[name].duration_s, 3)
        assert viewer._time.value == pytest.approx(end), "the page's Play did not run the motion to its end"
        want = viewer._torque_fields["tilt"].value
        _, tau = viewer.motions[name].state(end)
        assert want == pytest.approx(tau["tilt"], abs=1e-6)
        field = page.locator("input[disabled]").first  # the Torque folder's first field: tilt
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and not _same_number(field.input_value(), want):
            page.wait_for_timeout(200)
        assert _same_number(field.input_value(), want), (field.input_value(), want)
        (ARTIFACTS / "viewer_played.png").write_bytes(page.screenshot())


@contextlib.contextmanager
def _page(viewer):
    """A page of headless Chromium on the viewer, its toasts closed (the artefacts' folder made)."""
    from playwright.sync_api import sync_playwright

    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM,
                                     args=["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"])
        try:
            page = browser.new_page(viewport=VIEWPORT)
            page.goto(viewer.url)
            _dismiss_toasts(page)
            yield page
        finally:
            browser.close()


def _dismiss_toasts(page) -> None:
    """Close the toast the page shows when WebGL runs in software (it covers a corner of the
    view; the pixel checks leave that corner out either way)."""
    from playwright.sync_api import TimeoutError as NoToast

    close = page.locator(".mantine-Notification-closeButton")
    try:
        close.first.wait_for(timeout=15_000)
    except NoToast:  # none to close (WebGL on a GPU)
        return
    for k in range(close.count()):
        close.nth(k).click()


def _same_number(text: str, value: float) -> bool:
    try:
        return abs(float(text) - value) <= 1e-6
    except ValueError:
        return False
