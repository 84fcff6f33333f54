"""Colour a [0, 1] attention map and composite it on a frame (NumPy + OpenCV, no viewer imports).

Shared by the Rerun logger (which colours the low-resolution maps and lets the viewer stretch them)
and the viser app (which composites the whole picture itself, since it shows one image).
"""

from __future__ import annotations

import cv2
import numpy as np

RGB = tuple[int, int, int]

PREDICTED_COLOR: RGB = (255, 64, 64)
"""Agent's fixation: red."""
GROUND_TRUTH_COLOR: RGB = (64, 255, 64)
"""Human fixation: green."""
HAZARD_COLOR: RGB = (255, 200, 0)
"""Box of the object that causes the accident."""
WHATIF_COLOR: RGB = (64, 160, 255)
"""A fixation chosen by the user in the what-if app."""


def colorize(attention: np.ndarray, colormap: int = cv2.COLORMAP_TURBO) -> np.ndarray:
    """Map (h, w) values in [0, 1] to (h, w, 3) uint8 RGB with an OpenCV colour map (Turbo by default).

    Values outside [0, 1] and NaN are clipped (NaN counts as 0), so a bad map never raises mid-stream.
    """
    a = np.asarray(attention, dtype=np.float32)
    if a.ndim != 2:
        raise ValueError(f"attention map must be (h, w), got shape {a.shape}")
    u8 = (np.clip(np.nan_to_num(a, nan=0.0), 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)
    return cv2.cvtColor(cv2.applyColorMap(u8, colormap), cv2.COLOR_BGR2RGB)


def overlay(frame: np.ndarray, attention: np.ndarray | None, opacity: float = 0.5) -> np.ndarray:
    """Blend the coloured ``attention`` (h, w), stretched bilinearly, over ``frame`` (H, W, 3) uint8 RGB.

    ``attention`` None or ``opacity`` 0 returns a copy of the frame.
    """
    out = np.ascontiguousarray(frame, dtype=np.uint8).copy()
    if attention is None or opacity <= 0.0:
        return out
    h, w = out.shape[:2]
    heat = cv2.resize(colorize(attention), (w, h), interpolation=cv2.INTER_LINEAR)
    a = float(min(max(opacity, 0.0), 1.0))
    return cv2.addWeighted(heat, a, out, 1.0 - a, 0.0)


def draw_marker(img: np.ndarray, xy: tuple[float, float], color: RGB, label: str | None = None) -> None:
    """Draw a ring with a centre dot at pixel ``xy`` (x, y) on ``img`` (H, W, 3) uint8 RGB, in place.

    The size follows the image so the marker reads the same at 330 and 1080 rows.
    """
    h, w = img.shape[:2]
    r = max(6, round(min(h, w) / 40))
    t = max(2, r // 4)
    c = (round(float(xy[0])), round(float(xy[1])))
    cv2.circle(img, c, r + t, (0, 0, 0), t + 2, cv2.LINE_AA)
    cv2.circle(img, c, r, color, t, cv2.LINE_AA)
    cv2.circle(img, c, max(2, t), color, -1, cv2.LINE_AA)
    if label:
        scale = r / 16.0
        org = (c[0] + r + 2 * t, c[1] + r // 2)
        cv2.putText(img, label, org, cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), t + 2, cv2.LINE_AA)
        cv2.putText(img, label, org, cv2.FONT_HERSHEY_SIMPLEX, scale, color, max(1, t - 1), cv2.LINE_AA)


def draw_box(img: np.ndarray, box: tuple[float, float, float, float], color: RGB = HAZARD_COLOR) -> None:
    """Draw an (x1, y1, x2, y2) rectangle on ``img`` in place."""
    x1, y1, x2, y2 = (round(float(v)) for v in box)
    t = max(2, round(min(img.shape[:2]) / 200))
    cv2.rectangle(img, (x1, y1), (x2, y2), color, t, cv2.LINE_AA)


def encode_jpeg(rgb: np.ndarray, quality: int = 80) -> bytes:
    """JPEG bytes of an (H, W, 3) uint8 RGB image."""
    ok, buf = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise ValueError("JPEG encoding failed")
    return buf.tobytes()
