"""The browser app under abuse: its GUI callbacks fed wild values, clicks beside the frame, layers switched
from several threads at once; the server must keep serving and keep drawing the right frame. And
`drivex app` binds 127.0.0.1 unless told otherwise."""

from __future__ import annotations

import os
import random
import re
import subprocess
import sys
import threading
import time
import urllib.request

import numpy as np
import pytest

os.environ["RERUN_ANALYTICS"] = "0"

import viser  # noqa: E402
from test_viewers_app import free_port, wait_for  # noqa: E402
from test_viewers_synth import FakeSession, make_records  # noqa: E402

from viewers.app import LAYERS, build_app, compose_frame  # noqa: E402

# What a browser can make viser hand to the callbacks: viser casts a slider's value to the slider's type
# first (int(inf) is refused there, before any callback), so the frame slider gets any finite number and
# the opacity slider any float; a dropdown gets any string.
WILD_FRAMES = [-(10**9), -100, -1, -0.5, 0, 0.49, 1, 2.5, 7, 39, 40, 41, 10**9]
WILD_NUMBERS = [*WILD_FRAMES, float("nan"), float("inf"), -float("inf")]
WILD_LAYERS = [*LAYERS, "", "bogus", "FUSED", "fused "]


class LastStepSession(FakeSession):
    """Like :class:`drivex.explain.runner.ExplainSession`: no what-if at the last step (it returns None)."""

    def whatif(self, step, fixation_video_xy):
        if not 0 <= step < len(self.records) - 1:
            return None
        return super().whatif(step, fixation_video_xy)


@pytest.fixture
def served():
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    session = LastStepSession(make_records(40, gt=True, hazard=True), toa_s=1.0)
    handles = build_app(server, session)
    yield handles, session
    handles.close()
    server.stop()


def _get(port: int) -> int:
    with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=10) as r:
        return r.status


def test_callbacks_survive_wild_values_and_the_server_keeps_serving(served):
    h, session = served
    rng = random.Random(14)
    fh, fw = h.frame_size
    wild_xy = [-1e9, -1.0, 0.0, 0.5, fw / 2, fw - 1, fw, fw + 1, 1e9, float("nan"), float("inf")]
    for _ in range(400):
        op = rng.randrange(6)
        if op == 0:
            h.gui_frame.value = rng.choice(WILD_FRAMES)
        elif op == 1:
            h.gui_opacity.value = rng.choice([*WILD_NUMBERS, 0.25, 0.75])
        elif op == 2:
            h.gui_layer.value = rng.choice(WILD_LAYERS)
        elif op == 3:
            h.on_pixel_click((rng.choice(wild_xy), rng.choice(wild_xy)))
        elif op == 4:  # a click ray from anywhere, towards anywhere
            origin = [rng.uniform(-20, 20) for _ in range(3)]
            direction = [rng.uniform(-1, 1) for _ in range(3)]
            uv = h.click_to_pixel(origin, direction)
            if uv is not None:
                h.on_pixel_click(uv)
        else:
            h.gui_show_predicted.value = rng.random() < 0.5
            h.playing = not h.playing
        assert h.last_image is not None and h.last_image.shape == (fh, fw, 3)

    # Every what-if asked was on the frame and at a real step.
    assert all(0 <= s < len(session.records) - 1 and 0 <= u <= fw and 0 <= v <= fh for s, (u, v) in session.calls)
    # A click at the last step asks nothing and breaks nothing (playback paused: it would wrap to step 0).
    h.playing = False
    time.sleep(0.2)  # a player step already under way lands first
    h.gui_frame.value = len(session.records) - 1
    h.on_pixel_click((fw / 2, fh / 2))
    assert "last one" in h.gui_whatif_text.content

    # Rapid layer switching from four threads at once, with playback running.
    errors: list[BaseException] = []

    def switch(seed: int) -> None:
        r = random.Random(seed)
        try:
            for _ in range(60):
                h.gui_layer.value = r.choice(WILD_LAYERS)
                h.gui_opacity.value = r.choice(WILD_NUMBERS)
        except BaseException as e:  # noqa: BLE001 - collected and reported below
            errors.append(e)

    h.playing = True
    threads = [threading.Thread(target=switch, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=60)
    h.playing = False
    assert not errors, errors
    assert h._thread is not None and h._thread.is_alive()  # the playback thread survived

    # The app still answers and still draws exactly what the widgets say.
    assert _get(h.server.get_port()) == 200
    time.sleep(0.2)  # let the last playback tick land
    h.gui_frame.value, h.gui_layer.value, h.gui_opacity.value = 7, "bottom-up", 0.3
    want = compose_frame(session.records[7], "bottom_up", 0.3, bool(h.gui_show_predicted.value), True)
    assert wait_for(lambda: np.array_equal(h.last_image, want))
    assert "| 7 / 7 |" in h.gui_numbers.content


def test_out_of_range_values_are_drawn_clamped(served):
    h, session = served
    h.gui_frame.value = 10**9
    assert "| 39 / 39 |" in h.gui_numbers.content
    h.gui_frame.value = -5  # not Python's from-the-end indexing
    assert "| 0 / 0 |" in h.gui_numbers.content
    h.gui_opacity.value = 7.0
    h.gui_layer.value = "bogus"
    assert np.array_equal(h.last_image, compose_frame(session.records[0], "fused", 1.0, True, True))


def test_app_binds_loopback_by_default(tmp_path):
    from bad_inputs import write_avi

    video = write_avi(tmp_path / "v.avi", n=4)
    port = free_port()
    env = dict(os.environ, RERUN_ANALYTICS="0")
    proc = subprocess.Popen([sys.executable, "-m", "drivex.cli.main", "app", str(video), "--port", str(port)],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = ""
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline and "drivex app:" not in line:
            line = proc.stdout.readline()
            if not line and proc.poll() is not None:
                pytest.fail(f"app exited {proc.returncode}: {proc.stderr.read()[-2000:]}")
        assert re.search(rf"http://127\.0\.0\.1:{port}\b", line), line
        assert _get(port) == 200
        # /proc/net/tcp lists listening sockets (state 0A) as hex address:port; loopback is 0100007F.
        listening = [ln.split()[1] for ln in open("/proc/net/tcp").read().splitlines()[1:] if ln.split()[3] == "0A"]
        ours = [a for a in listening if int(a.split(":")[1], 16) == port]
        assert ours and all(a.split(":")[0] == "0100007F" for a in ours), ours
        six = [ln.split()[1] for ln in open("/proc/net/tcp6").read().splitlines()[1:] if ln.split()[3] == "0A"]
        assert not [a for a in six if int(a.split(":")[1], 16) == port and set(a.split(":")[0]) == {"0"}]
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
