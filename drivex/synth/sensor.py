"""Lens and sensor of a dashcam: what a real camera adds to the scene it films.

Per clip a :class:`Sensor` is drawn: lens softness (a small blur, on some cameras), sensor noise (stronger
at night, where the gain is up), auto-exposure that drifts and over- or under-exposes, and the JPEG
quality the footage is compressed at. ``strength`` scales all of it (0 = an ideal camera, the old
look). Every per-frame effect is one OpenCV call on the whole frame, and the noise is cropped from one
tile drawn per clip at a random offset per frame, so the sensor costs about a millisecond a frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

NOISE_MARGIN = 24
"""The noise tile is this much larger than the frame on each axis (px): per-frame crops differ by up to it."""


@dataclass(frozen=True)
class Sensor:
    """What the camera of one clip does to every frame."""

    blur: int
    """Box-blur kernel of the lens softness in pixels (0 = sharp)."""
    noise: float
    """Standard deviation of the sensor noise in grey levels."""
    gain: np.ndarray
    """(T,) exposure multiplier per frame (auto-exposure drift around a per-clip bias)."""
    jpeg_quality: int
    """JPEG quality the video is compressed at (real dashcams compress hard)."""


def make_sensor(light: str, frames: int, fps: int, strength: float, rng: np.random.Generator) -> Sensor:
    """Draw the sensor of one clip; ``strength`` 0 gives a clean camera (no blur, noise or drift, quality 80)."""
    if strength <= 0:
        return Sensor(0, 0.0, np.ones(frames), 80)
    t = np.arange(frames) / fps
    blur = int(rng.choice([0, 0, 0, 3, 5] if strength >= 1 else [0, 0, 3]))
    noisy = rng.random() < (0.9 if light == "night" else 0.5)  # gain up in the dark; many day cameras look clean
    noise = noisy * strength * (rng.uniform(2.0, 5.0) if light == "night" else rng.uniform(0.8, 2.0))
    bias = rng.normal(0.0, 0.1 * strength)
    drift = 0.05 * strength * np.sin(2 * np.pi * rng.uniform(0.05, 0.25) * t + rng.uniform(0, 2 * np.pi))
    quality = int(np.clip(round(85 - strength * rng.uniform(0, 45)), 30, 90))
    return Sensor(blur, float(noise), np.exp(bias + drift), quality)


class SensorPipeline:
    """Applies a :class:`Sensor` to the frames of one clip (BGR uint8, in place where OpenCV allows)."""

    def __init__(self, sensor: Sensor, size: tuple[int, int], rng: np.random.Generator):
        self.sensor = sensor
        W, H = size
        self.size = size
        self.noise: tuple[np.ndarray, np.ndarray] | None = None
        if sensor.noise > 0:
            # Signed noise as two unsigned tiles (added, then subtracted): saturating uint8 arithmetic.
            # Luma noise (the same in all channels), as after a camera's chroma denoising.
            n = np.repeat(rng.normal(0.0, sensor.noise, (H + NOISE_MARGIN, W + NOISE_MARGIN, 1)), 3, axis=2)
            self.noise = (np.clip(n, 0, 255).astype(np.uint8), np.clip(-n, 0, 255).astype(np.uint8))
        self.offsets = rng.integers(0, NOISE_MARGIN + 1, (len(sensor.gain), 2))

    def apply(self, img: np.ndarray, t: int) -> np.ndarray:
        """Frame t as the camera records it."""
        s = self.sensor
        if s.blur > 1:
            img = cv2.blur(img, (s.blur, s.blur))
        gain = float(s.gain[t])
        if abs(gain - 1.0) > 0.01:
            img = cv2.convertScaleAbs(img, alpha=gain)
        if self.noise is not None:
            W, H = self.size
            dx, dy = self.offsets[t]
            cv2.add(img, self.noise[0][dy:dy + H, dx:dx + W], dst=img)
            cv2.subtract(img, self.noise[1][dy:dy + H, dx:dx + W], dst=img)
        return img
