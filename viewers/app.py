"""Interactive browser app (viser): play an explained video and ask "what if it had looked here?".

:func:`build_app` lays out the GUI on a :class:`viser.ViserServer` and returns its handles, so tests
drive it without a browser; :func:`serve` runs it until Ctrl-C. The frame, with the chosen attention
layer and the fixation markers composited in NumPy/OpenCV, is an image in the 3D scene: a click on it
gives a ray, intersected here with the image plane to get the pixel. That pixel becomes the agent's
fixation for the next step in :meth:`Session.whatif`, whose maps and score are shown beside the agent's.

GUI state is shared by every connected browser (viser's model): one session, one cursor.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import cv2
import numpy as np
import viser
import viser.uplot as uplot

from drivex.explain.records import DOMAIN_SHIFT_WARN, ExplanationRecord
from viewers.colormap import (
    GROUND_TRUTH_COLOR,
    PREDICTED_COLOR,
    WHATIF_COLOR,
    draw_box,
    draw_marker,
    overlay,
)

LAYERS = {"fused": "fused", "bottom-up": "bottom_up", "top-down": "top_down", "none": None,
          "hazard detector": "detector"}
"""Dropdown label -> ExplanationRecord field (the hazard detector is offered only when the records have it)."""
SCENE_HEIGHT = 3.0
"""Height of the frame in scene units; the width follows the aspect ratio."""
CAMERA_DISTANCE = 0.8
"""Initial camera distance from the frame, in frame widths."""
CAMERA_SHIFT = 0.15
"""Initial sideways camera offset, in frame widths."""
PANEL_WIDTH = 320
"""Width of each what-if comparison image in the GUI panel, pixels."""


@dataclass(frozen=True)
class WhatIfResult:
    """The next step had the agent fixated a chosen point instead. Maps (h, w) float in [0, 1]."""

    top_down: np.ndarray
    fused: np.ndarray
    score: float
    fusion_weight: float


@runtime_checkable
class Session(Protocol):
    """What the app shows. ``records`` may be lazy (any sequence); ``threshold`` is the alarm level.

    Optional attributes, read with ``getattr``: ``whatif(step, fixation_video_xy) -> WhatIfResult``
    (no what-if panel without it), ``toa_s`` (ground-truth time of accident, seconds), ``title``.
    """

    records: Sequence[ExplanationRecord]
    threshold: float


@dataclass
class AppHandles:
    """GUI and scene handles of one app, plus the callbacks tests call directly."""

    server: viser.ViserServer
    session: Any
    gui_play: viser.GuiButtonHandle
    gui_frame: viser.GuiSliderHandle
    gui_layer: viser.GuiDropdownHandle
    gui_opacity: viser.GuiSliderHandle
    gui_show_predicted: viser.GuiCheckboxHandle
    gui_show_true: viser.GuiCheckboxHandle
    gui_plot: viser.GuiUplotHandle
    gui_numbers: viser.GuiMarkdownHandle
    gui_whatif_text: viser.GuiMarkdownHandle | None
    gui_whatif_top_down: viser.GuiImageHandle | None
    gui_whatif_fused: viser.GuiImageHandle | None
    scene_frame: Any
    frame_size: tuple[int, int]
    """(H, W) of the video frames."""
    render_size: tuple[float, float]
    """(width, height) of the frame in scene units."""
    playing: bool = False
    whatif_step: int | None = None
    whatif_xy: tuple[float, float] | None = None
    whatif_result: WhatIfResult | None = None
    last_image: np.ndarray | None = None
    """The composite last sent to the scene (H, W, 3) uint8 RGB."""
    _stop: threading.Event = field(default_factory=threading.Event)
    _thread: threading.Thread | None = None
    click_to_pixel: Callable[[tuple, tuple], tuple[float, float] | None] | None = None
    on_pixel_click: Callable[[tuple[float, float]], None] | None = None

    def close(self) -> None:
        """Stop the playback thread (the server is the caller's)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)


# -- pure helpers (no server) -------------------------------------------------------------------------

def ray_to_pixel(origin, direction, render_size: tuple[float, float],
                 frame_size: tuple[int, int]) -> tuple[float, float] | None:
    """Intersect a click ray with the frame's plane (z = 0, centred at the origin, OpenCV axes).

    ``render_size`` (width, height) in scene units, ``frame_size`` (H, W) pixels. Returns (u, v) pixels, or
    None when the ray is parallel to the plane, points away from it or hits outside the image.
    """
    o = np.asarray(origin, dtype=np.float64)
    d = np.asarray(direction, dtype=np.float64)
    if abs(d[2]) < 1e-12:
        return None
    t = -o[2] / d[2]
    if t <= 0:
        return None
    p = o + t * d
    rw, rh = render_size
    h, w = frame_size
    u, v = (p[0] / rw + 0.5) * w, (p[1] / rh + 0.5) * h
    if not (0.0 <= u <= w and 0.0 <= v <= h):
        return None
    return (float(min(u, w - 1.0)), float(min(v, h - 1.0)))


def score_plot_data(times_s: np.ndarray, scores: np.ndarray, threshold: float, toa_s: float | None,
                    cursor_s: float) -> tuple[np.ndarray, ...]:
    """uPlot arrays ``(x, score, threshold, accident time, cursor)`` on one sorted x axis (seconds).

    uPlot has no vertical-line primitive: each vertical line is two extra samples at the same x, NaN in
    every other series' gaps, spanning y 0 to 1.
    """
    t = np.asarray(times_s, dtype=np.float64)
    s = np.asarray(scores, dtype=np.float64)
    xs = [t]
    cols = {"score": [s], "thr": [np.full_like(t, threshold)], "toa": [np.full_like(t, np.nan)],
            "cur": [np.full_like(t, np.nan)]}
    for key, x in (("toa", toa_s), ("cur", cursor_s)):
        if x is None or not np.isfinite(x):
            continue
        y_here = float(np.interp(x, t, s)) if t.size else np.nan
        xs.append(np.array([x, x]))
        cols["score"].append(np.array([y_here, y_here]))
        cols["thr"].append(np.array([threshold, threshold]))
        for other in ("toa", "cur"):
            cols[other].append(np.array([0.0, 1.0]) if other == key else np.array([np.nan, np.nan]))
    x = np.concatenate(xs)
    order = np.argsort(x, kind="stable")
    return (x[order],) + tuple(np.concatenate(cols[k])[order] for k in ("score", "thr", "toa", "cur"))


def compose_frame(rec: ExplanationRecord, layer: str | None, opacity: float, show_predicted: bool,
                  show_true: bool, whatif_xy: tuple[float, float] | None = None) -> np.ndarray:
    """The frame with one attention layer (a record field name, or None) and the markers, (H, W, 3) uint8."""
    img = overlay(rec.frame, None if layer is None else getattr(rec, layer), opacity)
    if rec.hazard_box is not None:
        draw_box(img, rec.hazard_box)
    if show_true and rec.gt_fixation_video_xy is not None:
        draw_marker(img, rec.gt_fixation_video_xy, GROUND_TRUTH_COLOR, "human")
    if show_predicted:
        draw_marker(img, rec.fixation_video_xy, PREDICTED_COLOR, "agent")
    if whatif_xy is not None:
        draw_marker(img, whatif_xy, WHATIF_COLOR, "what if")
    return img


def side_by_side(frame: np.ndarray, left: np.ndarray | None, right: np.ndarray, titles: tuple[str, str],
                 width: int = PANEL_WIDTH) -> np.ndarray:
    """Two maps overlaid on ``frame``, next to each other with titles, for the GUI panel."""
    h = max(1, round(frame.shape[0] * (width / 2) / frame.shape[1]))
    tiles = []
    for m, title in zip((left, right), titles, strict=True):
        tile = cv2.resize(overlay(frame, m, 0.6) if m is not None else frame // 3, (width // 2, h),
                          interpolation=cv2.INTER_AREA)
        cv2.putText(tile, title, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (0, 0, 0), 3, cv2.LINE_AA)
        cv2.putText(tile, title, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (255, 255, 255), 1, cv2.LINE_AA)
        tiles.append(tile)
    return np.concatenate(tiles, axis=1)


def frame_index(value: Any, n: int) -> int:
    """The widget's frame as an index in ``0..n-1``, whatever it holds (any browser can send any value)."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        return 0
    return 0 if not np.isfinite(v) else int(min(max(round(v), 0), n - 1))


def layer_field(value: Any) -> str | None:
    """The record field of a dropdown label; an unknown label shows the fused map."""
    return LAYERS.get(value, LAYERS["fused"]) if isinstance(value, str) else LAYERS["fused"]


def opacity_of(value: Any, default: float = 0.5) -> float:
    """The widget's opacity in [0, 1]; a value that is not a number gives ``default``."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        return default
    return default if not np.isfinite(v) else min(max(v, 0.0), 1.0)


def pixel_inside(uv: Any, frame_size: tuple[int, int]) -> tuple[float, float] | None:
    """(u, v) as floats when it is a finite point on the (H, W) frame, else None."""
    try:
        u, v = (float(c) for c in uv)
    except (TypeError, ValueError):
        return None
    h, w = frame_size
    return (u, v) if np.isfinite(u) and np.isfinite(v) and 0.0 <= u <= w and 0.0 <= v <= h else None


def _fmt_xy(xy) -> str:
    return "—" if xy is None else f"({xy[0]:.0f}, {xy[1]:.0f})"


def _domain_row(rec: ExplanationRecord) -> list[tuple[str, str]]:
    """The domain-shift row (1 = the held-out 99th percentile), flagged when far outside training."""
    if rec.domain_shift is None:
        return []
    flag = " **unlike training**" if rec.domain_shift > DOMAIN_SHIFT_WARN else ""
    return [("domain shift", f"{rec.domain_shift:.2f}{flag}")]


def _members_row(rec: ExplanationRecord) -> list[tuple[str, str]]:
    """An ensemble's members' own scores (the accident score is their mean); nothing for one agent."""
    if not rec.member_scores:
        return []
    return [(f"members ({len(rec.member_scores)})", " / ".join(f"{v:.2f}" for v in rec.member_scores))]


def numbers_markdown(rec: ExplanationRecord, threshold: float) -> str:
    """Per-frame numbers as a small Markdown table."""
    alarm = " **ALARM**" if rec.score >= threshold else ""
    rows = [("step / frame", f"{rec.step} / {rec.frame_index}"), ("time", f"{rec.time_s:.2f} s"),
            ("accident score", f"{rec.score:.3f}{alarm}"), *_members_row(rec), *_domain_row(rec),
            ("fusion weight", f"{rec.fusion_weight:.3f}"),
            ("agent fixation", _fmt_xy(rec.fixation_video_xy)),
            ("human fixation", _fmt_xy(rec.gt_fixation_video_xy))]
    rows += [(k, f"{v:.3g}") for k, v in rec.extra.items()]
    return "| | |\n|---|---|\n" + "\n".join(f"| {k} | {v} |" for k, v in rows)


# -- the app ------------------------------------------------------------------------------------------

def build_app(server: viser.ViserServer, session: Any, *, fps: float | None = None) -> AppHandles:
    """Lay out the app for ``session`` on ``server`` and wire its callbacks; returns the handles.

    ``fps`` is the playback rate (default: the records' own step rate). Starts one daemon thread that
    advances the frame while playing; :meth:`AppHandles.close` stops it.
    """
    records = session.records
    n = len(records)
    if n == 0:
        raise ValueError("session has no records")
    threshold = float(getattr(session, "threshold", 0.5))
    toa_s = getattr(session, "toa_s", None)
    whatif = getattr(session, "whatif", None)
    first = records[0]
    times = np.array([r.time_s for r in records], dtype=np.float64)
    scores = np.array([r.score for r in records], dtype=np.float64)
    if fps is None:
        fps = float(1.0 / np.median(np.diff(times))) if n > 1 and np.all(np.diff(times) > 0) else 10.0
    fh, fw = first.frame.shape[:2]
    render = (SCENE_HEIGHT * fw / fh, SCENE_HEIGHT)

    server.scene.set_up_direction("-y")
    # Camera on -z looking at the frame, nudged right so the frame clears the GUI panel on the right.
    x_off = CAMERA_SHIFT * render[0]
    server.initial_camera.position = (x_off, 0.0, -CAMERA_DISTANCE * render[0])
    server.initial_camera.look_at = (x_off, 0.0, 0.0)
    server.initial_camera.up = (0.0, -1.0, 0.0)
    scene_frame = server.scene.add_image("/frame", first.frame, render_width=render[0], render_height=render[1],
                                         format="jpeg", jpeg_quality=85)

    gui = server.gui
    gui.add_markdown(f"**{getattr(session, 'title', 'drivex explanation')}** — {n} steps. "
                     "Click the frame: *what if it looked there?*")
    with gui.add_folder("Playback"):
        gui_play = gui.add_button("Play", icon=viser.Icon.PLAYER_PLAY)
        gui_frame = gui.add_slider("Frame", min=0, max=n - 1, step=1, initial_value=0)
    with gui.add_folder("Layers"):
        layers = tuple(k for k, v in LAYERS.items() if v != "detector" or first.detector is not None)
        gui_layer = gui.add_dropdown("Attention", layers, initial_value="fused")
        gui_opacity = gui.add_slider("Opacity", min=0.0, max=1.0, step=0.05, initial_value=0.5)
        gui_show_predicted = gui.add_checkbox("Agent fixation", True)
        has_human = any(r.gt_fixation_video_xy is not None for r in (records[0], records[n // 2], records[n - 1]))
        gui_show_true = gui.add_checkbox("Human fixation", has_human, disabled=not has_human)
    with gui.add_folder("Accident score"):
        gui_plot = gui.add_uplot(
            data=score_plot_data(times, scores, threshold, toa_s, times[0]),
            series=(uplot.Series(label="time (s)"),
                    uplot.Series(label="score", stroke="#e63c3c", width=2, points={"show": False}),
                    uplot.Series(label=f"threshold {threshold:g}", stroke="#969696", width=1, dash=[4, 4],
                                 points={"show": False}),
                    uplot.Series(label="accident", stroke="#ffaa00", width=2, points={"show": False}),
                    uplot.Series(label="now", stroke="#3c78ff", width=1.5, points={"show": False})),
            scales={"x": {"time": False}, "y": {"auto": False, "range": (0.0, 1.0)}},
            aspect=1.6,
        )
        gui_numbers = gui.add_markdown(numbers_markdown(first, threshold))
    gui_whatif_text = gui_whatif_top_down = gui_whatif_fused = None
    if whatif is not None:
        with gui.add_folder("What if it looked here?"):
            gui_whatif_text = gui.add_markdown("Click a point on the frame to make it the fixation for the "
                                               "next step.")
            blank = np.zeros((round(PANEL_WIDTH / 2 * fh / fw), PANEL_WIDTH, 3), np.uint8)
            gui_whatif_top_down = gui.add_image(blank, label="top-down, next step", format="jpeg")
            gui_whatif_fused = gui.add_image(blank, label="fused, next step", format="jpeg")

    h = AppHandles(server, session, gui_play, gui_frame, gui_layer, gui_opacity, gui_show_predicted,
                   gui_show_true, gui_plot, gui_numbers, gui_whatif_text, gui_whatif_top_down, gui_whatif_fused,
                   scene_frame, (fh, fw), render)
    lock = threading.Lock()

    def redraw() -> None:
        i = frame_index(gui_frame.value, n)
        rec = records[i]
        xy = h.whatif_xy if h.whatif_step == i else None
        img = compose_frame(rec, layer_field(gui_layer.value), opacity_of(gui_opacity.value),
                            bool(gui_show_predicted.value), bool(gui_show_true.value), xy)
        with lock, server.atomic():
            scene_frame.image = img
            gui_numbers.content = numbers_markdown(rec, threshold)
            gui_plot.data = score_plot_data(times, scores, threshold, toa_s, times[i])
            h.last_image = img

    for handle in (gui_frame, gui_layer, gui_opacity, gui_show_predicted, gui_show_true):
        handle.on_update(lambda _e: redraw())

    @gui_play.on_click
    def _(_e) -> None:
        h.playing = not h.playing
        gui_play.label = "Pause" if h.playing else "Play"
        gui_play.icon = viser.Icon.PLAYER_PAUSE if h.playing else viser.Icon.PLAYER_PLAY

    def pixel_clicked(uv: tuple[float, float]) -> None:
        uv = pixel_inside(uv, (fh, fw))
        if whatif is None or uv is None:  # a click beside the frame asks nothing
            return
        i = frame_index(gui_frame.value, n)
        result = whatif(i, uv)
        if result is None:  # the last step: there is no next frame to look at
            gui_whatif_text.content = f"Step {i} is the last one: there is no next step to ask about."
            return
        h.whatif_step, h.whatif_xy, h.whatif_result = i, uv, result
        show_whatif(i, uv, result)
        redraw()

    def show_whatif(i: int, uv: tuple[float, float], res: WhatIfResult) -> None:
        nxt = records[i + 1] if i + 1 < n else None
        frame = (nxt or records[i]).frame
        own = "agent" if nxt is not None else "agent (no next step)"
        gui_whatif_top_down.image = side_by_side(frame, None if nxt is None else nxt.top_down, res.top_down,
                                                 (own, "what if"))
        gui_whatif_fused.image = side_by_side(frame, None if nxt is None else nxt.fused, res.fused,
                                              (own, "what if"))
        agent_score = "—" if nxt is None else f"{nxt.score:.3f}"
        agent_w = "—" if nxt is None else f"{nxt.fusion_weight:.3f}"
        delta = "" if nxt is None else f" ({res.score - nxt.score:+.3f})"
        gui_whatif_text.content = (
            f"Fixation at step {i} moved from {_fmt_xy(records[i].fixation_video_xy)} to {_fmt_xy(uv)}.\n\n"
            f"| step {i + 1} | agent | what if |\n|---|---|---|\n"
            f"| accident score | {agent_score} | **{res.score:.3f}**{delta} |\n"
            f"| fusion weight | {agent_w} | {res.fusion_weight:.3f} |")

    @scene_frame.on_click
    def _(event) -> None:
        uv = ray_to_pixel(event.ray_origin, event.ray_direction, render, (fh, fw))
        if uv is not None:
            pixel_clicked(uv)

    h.click_to_pixel = lambda o, d: ray_to_pixel(o, d, render, (fh, fw))
    h.on_pixel_click = pixel_clicked

    def player() -> None:
        while not h._stop.wait(1.0 / fps):
            if h.playing:
                gui_frame.value = (frame_index(gui_frame.value, n) + 1) % n

    h._thread = threading.Thread(target=player, name="drivex-app-player", daemon=True)
    h._thread.start()
    redraw()
    return h


def serve(session: Any, host: str = "127.0.0.1", port: int = 8080) -> None:
    """Serve the app on ``host:port`` until Ctrl-C."""
    server = viser.ViserServer(host=host, port=port, verbose=False)
    handles = build_app(server, session)
    print(f"drivex app: http://{host}:{server.get_port()}  (Ctrl-C to stop)", flush=True)
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt as stop:  # Ctrl-C is how the app is stopped (exit 0); SIGTERM still ends as one (143)
        from drivex.cli.main import Terminated

        if isinstance(stop, Terminated):
            raise
    finally:
        handles.close()
        server.stop()
