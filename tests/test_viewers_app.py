"""The viser app: layout and callbacks headless, then a real click in headless Chromium."""

from __future__ import annotations

import os
import socket
import time
from pathlib import Path

import numpy as np
import pytest

os.environ["RERUN_ANALYTICS"] = "0"

import viser  # noqa: E402
from test_viewers_synth import FakeSession, make_records  # noqa: E402

from viewers.app import (  # noqa: E402
    LAYERS,
    Session,
    WhatIfResult,
    build_app,
    compose_frame,
    ray_to_pixel,
    score_plot_data,
)

CHROMIUM = "/usr/bin/chromium"
DOCS = Path(__file__).resolve().parents[1] / "docs"
#: ``DRIVEX_UPDATE_DOCS=1 pytest -k browser`` refreshes the README's app screenshots in docs/; a plain test
#: run writes them to its temporary directory and leaves the checkout as it was.
UPDATE_DOCS = os.environ.get("DRIVEX_UPDATE_DOCS") == "1"
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
                 "--disable-sync", "--no-first-run", "--enable-unsafe-swiftshader", "--use-angle=swiftshader"]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for(cond, timeout: float = 10.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.1)
    return cond()


@pytest.fixture
def app():
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    session = FakeSession(make_records(40, gt=True, hazard=True), toa_s=1.0)
    handles = build_app(server, session)
    yield handles, session
    handles.close()
    server.stop()


def test_hazard_detector_layer_offered_when_the_records_have_its_map():
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    session = FakeSession(make_records(6, video=False, detector=True))
    h = build_app(server, session)
    try:
        assert "hazard detector" in h.gui_layer.options
        rec = session.records[-1]
        shown = compose_frame(rec, LAYERS["hazard detector"], 0.6, False, False)
        assert not np.array_equal(shown, compose_frame(rec, None, 0.6, False, False))
        assert not np.array_equal(shown, compose_frame(rec, "fused", 0.6, False, False))
    finally:
        h.close()
        server.stop()


def test_ray_to_pixel_centre_corners_and_misses():
    render, size = (4.0, 2.0), (100, 200)  # frame 200 wide, 100 high
    assert ray_to_pixel((0, 0, -5), (0, 0, 1), render, size) == (100.0, 50.0)
    u, v = ray_to_pixel((1.0, 0.5, -5), (0, 0, 1), render, size)  # +x right, +y down (OpenCV axes)
    assert (u, v) == (150.0, 75.0)
    assert ray_to_pixel((0, 0, -5), (1, 0, 0), render, size) is None  # parallel
    assert ray_to_pixel((0, 0, -5), (0, 0, -1), render, size) is None  # away from the plane
    assert ray_to_pixel((3, 0, -5), (0, 0, 1), render, size) is None  # beside the image


def test_score_plot_data_vertical_lines():
    x, s, thr, toa, cur = score_plot_data(np.arange(5.0), np.linspace(0, 1, 5), 0.5, 2.5, 1.0)
    assert len(x) == 9 and np.all(np.diff(x) >= 0)
    assert np.nanmin(toa) == 0 and np.nanmax(toa) == 1 and np.all(x[~np.isnan(toa)] == 2.5)
    assert np.all(x[~np.isnan(cur)] == 1.0) and np.all(thr == 0.5)
    assert s[np.flatnonzero(x == 2.5)[0]] == pytest.approx(0.625)


def test_compose_frame_layers_differ():
    rec = make_records(3, gt=True, video=False)[2]
    imgs = {k: compose_frame(rec, v, 0.6, True, True) for k, v in LAYERS.items()}
    assert imgs["none"].shape == rec.frame.shape and imgs["none"].dtype == np.uint8
    assert not np.array_equal(imgs["bottom-up"], imgs["top-down"])
    assert not np.array_equal(imgs["fused"], imgs["none"])


def test_build_app_handles_and_callbacks(app):
    h, session = app
    assert isinstance(session, Session)
    assert h.gui_frame.max == len(session.records) - 1 and h.gui_layer.value == "fused"
    assert set(h.gui_layer.options) == set(LAYERS) - {"hazard detector"}  # these records have no detector map
    assert h.gui_whatif_fused is not None and h.last_image.shape == session.records[0].frame.shape
    first = h.last_image.copy()
    h.gui_frame.value = 20  # fires on_update
    assert wait_for(lambda: "| 20 / 20 |" in h.gui_numbers.content)
    assert not np.array_equal(first, h.last_image)
    h.gui_layer.value = "none"
    assert wait_for(lambda: np.array_equal(h.last_image, compose_frame(session.records[20], None, 0.5, True, True)))
    cursor = h.gui_plot.data[4]
    assert set(h.gui_plot.data[0][~np.isnan(cursor)]) == {session.records[20].time_s}
    # A click ray through the frame's centre asks the session about the centre pixel.
    uv = h.click_to_pixel((0.0, 0.0, -6.0), (0.0, 0.0, 1.0))
    assert uv == (480.0, 270.0)
    h.on_pixel_click(uv)
    assert session.calls == [(20, uv)] and isinstance(h.whatif_result, WhatIfResult)
    assert "what if" in h.gui_whatif_text.content and f"{h.whatif_result.score:.3f}" in h.gui_whatif_text.content
    assert h.gui_whatif_top_down.image.shape[1] == 320


def test_playback_advances(app):
    h, _ = app
    h.playing = True
    assert wait_for(lambda: int(h.gui_frame.value) >= 2, timeout=5.0)
    h.playing = False


def _image_bbox(png: bytes, x_max: int) -> tuple[int, int, int, int]:
    """Bounding box (x0, y0, x1, y1) of the non-white pixels left of ``x_max`` in a screenshot."""
    import cv2

    img = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)[:, :x_max]
    mask = img.min(axis=2) < 200
    mask[:200, :340] = False  # the notification toast and the axes gizmo in the corners
    mask[-80:, :80] = False
    ys, xs = np.nonzero(mask)
    return int(xs.min()), int(ys.min()), int(xs.max()), int(ys.max())


@pytest.mark.browser
@pytest.mark.slow
def test_browser_slider_dropdown_and_whatif_click(app, tmp_path):
    if not os.path.exists(CHROMIUM):
        pytest.skip("no /usr/bin/chromium")
    sync_api = pytest.importorskip("playwright.sync_api")
    h, session = app
    shots = DOCS if UPDATE_DOCS else tmp_path
    shots.mkdir(exist_ok=True)
    with sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        try:
            page = browser.new_page(viewport={"width": 1400, "height": 1250})
            page.goto(f"http://127.0.0.1:{h.server.get_port()}")
            page.wait_for_selector("canvas", timeout=30_000)
            time.sleep(5)
            close = page.locator(".mantine-Notification-closeButton")
            if close.count():
                close.first.click()
            page.screenshot(path=str(shots / "app.png"))

            # The frame slider's number box: type a frame, the server follows.
            box = page.get_by_role("textbox").first
            box.fill("25")
            box.press("Enter")
            assert wait_for(lambda: int(h.gui_frame.value) == 25)
            assert wait_for(lambda: "| 25 / 25 |" in h.gui_numbers.content)

            page.get_by_role("combobox").first.click()
            page.get_by_role("option", name="bottom-up").click()
            assert wait_for(lambda: h.gui_layer.value == "bottom-up")
            time.sleep(2)
            shot = page.screenshot(path=str(shots / "app_bottom_up.png"))

            # Click at 75% across, 40% down the frame as drawn: the pixel must land there too.
            panel_x = int(page.locator("canvas").first.bounding_box()["width"] - 360)
            x0, y0, x1, y1 = _image_bbox(shot, panel_x)
            fx, fy = 0.75, 0.40
            page.mouse.click(x0 + fx * (x1 - x0), y0 + fy * (y1 - y0))
            assert wait_for(lambda: h.whatif_result is not None, timeout=15)
            step, (u, v) = session.calls[-1]
            fh, fw = h.frame_size
            assert step == 25
            assert abs(u / fw - fx) < 0.05 and abs(v / fh - fy) < 0.05, (u, v, (x0, y0, x1, y1))
            time.sleep(2)
            page.screenshot(path=str(shots / "app_whatif.png"))
        finally:
            browser.close()
