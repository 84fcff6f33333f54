"""Appearance randomisation of training frames: what a different camera, exposure or codec would record.

Synthetic frames all come from one renderer; real dashcams differ in exposure, white balance, contrast,
saturation, focus, sensor noise and compression. :func:`jitter_appearance` draws each of these per frame
and applies it to the picture inside the letterbox only (the padding stays black, as it is for real
footage), so a model trained on the result cannot lean on the renderer's exact colours and edges. It is
photometric: nothing moves, so attention maps and fixations stay valid targets unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class AppearanceRanges:
    """The ranges each frame's jitter is drawn from (uniformly; probabilities for the optional effects)."""

    gain: tuple[float, float] = (0.6, 1.4)
    """Exposure: every pixel times this."""
    contrast: tuple[float, float] = (0.7, 1.3)
    """Contrast about the frame's mean grey."""
    saturation: tuple[float, float] = (0.4, 1.5)
    """Blend with the frame's grey (0 = grey, 1 = unchanged)."""
    gamma: tuple[float, float] = (0.7, 1.5)
    """Tone curve ``x ** gamma`` on [0, 1]."""
    white_balance: float = 0.12
    """Each channel times ``1 + U(-w, w)``."""
    blur_p: float = 0.3
    blur_sigma: tuple[float, float] = (0.4, 1.6)
    """Gaussian defocus / motion softness, in input pixels."""
    noise_p: float = 0.5
    noise_sigma: tuple[float, float] = (1.0, 8.0)
    """Gaussian sensor noise, in 0-255 levels."""
    jpeg_p: float = 0.3
    jpeg_quality: tuple[int, int] = (20, 75)
    """Re-encoding at this JPEG quality (blocking, ringing)."""


def jitter_appearance(frames: np.ndarray, boxes: np.ndarray, rng: np.random.Generator,
                      ranges: AppearanceRanges | None = None) -> np.ndarray:
    """Frames (N, H, W, 3) uint8 RGB with a fresh appearance each; ``boxes`` (N, 4) is each one's picture
    (y0, x0, h, w) inside the letterbox. Returns a new array; the input is not changed."""
    r = ranges or AppearanceRanges()
    if frames.ndim != 4 or frames.shape[-1] != 3 or frames.dtype != np.uint8:
        raise ValueError(f"expected (N, H, W, 3) uint8 frames, got {frames.shape} {frames.dtype}")
    if len(boxes) != len(frames):
        raise ValueError(f"{len(boxes)} boxes for {len(frames)} frames")
    out = frames.copy()
    for i, (y0, x0, h, w) in enumerate(np.asarray(boxes, dtype=int)):
        pic = out[i, y0:y0 + h, x0:x0 + w].astype(np.float32) / 255.0
        grey = (pic @ np.array([0.299, 0.587, 0.114], np.float32))[..., None]
        pic = grey + rng.uniform(*r.saturation) * (pic - grey)
        mean = grey.mean()
        pic = mean + rng.uniform(*r.contrast) * (pic - mean)
        pic = pic * rng.uniform(*r.gain) * (1.0 + rng.uniform(-r.white_balance, r.white_balance, 3)).astype(np.float32)
        pic = np.clip(pic, 0.0, 1.0) ** rng.uniform(*r.gamma)
        if rng.random() < r.blur_p:
            pic = cv2.GaussianBlur(pic, (0, 0), rng.uniform(*r.blur_sigma))
        pic = pic * 255.0
        if rng.random() < r.noise_p:
            pic = pic + rng.normal(0.0, rng.uniform(*r.noise_sigma), pic.shape).astype(np.float32)
        pic = np.clip(pic + 0.5, 0, 255).astype(np.uint8)
        if rng.random() < r.jpeg_p:
            quality = int(rng.integers(r.jpeg_quality[0], r.jpeg_quality[1] + 1))
            ok, buf = cv2.imencode(".jpg", pic, [cv2.IMWRITE_JPEG_QUALITY, quality])
            if ok:  # the channel order does not matter to a round trip
                pic = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
        out[i, y0:y0 + h, x0:x0 + w] = pic
    return out
