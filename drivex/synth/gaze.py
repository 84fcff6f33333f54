"""Human-like gaze ground truth: a scanpath model and the attention maps drawn from it.

The simulated driver makes fixations of 150-400 ms, each on the vanishing point, the lead vehicle or
another salient road user (the hazard included, before it is dangerous, so looking at it gives nothing
away), with a one-frame saccade between fixations. After the hazard's onset plus a reaction delay of
0.2-0.5 s the current fixation is cut short and the driver pursues the hazard (every fixation inside
its box) until the crash, or until a near miss is over.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drivex.synth.world import ClipWorld


@dataclass(frozen=True)
class GazeConfig:
    """Parameters of the scanpath model."""

    fixation_s: tuple[float, float] = (0.15, 0.40)
    """Range of fixation durations (s)."""
    reaction_s: tuple[float, float] = (0.2, 0.5)
    """Range of the delay between the hazard onset and the first fixation on it (s)."""
    vanishing_weight: float = 0.4
    """Relative chance to look at the vanishing point."""
    lead_weight: float = 0.35
    """Relative chance to look at the lead vehicle (when there is one)."""
    other_weight: float = 0.25
    """Relative chance to look at any other visible road user (split by apparent size)."""
    spread: float = 0.22
    """Fixations land this fraction of the box size around an object's centre (< 0.5 keeps them inside)."""
    sigma_frac: float = 0.025
    """Attention-map Gaussian sigma as a fraction of the frame width."""


@dataclass(frozen=True)
class Scanpath:
    """Simulated gaze of one clip."""

    xy: np.ndarray
    """(T, 2) gaze point per frame in video pixels (always inside the frame, never (0, 0))."""
    notice: int | None
    """First frame of the pursuit of the hazard (onset + reaction delay), None without hazard."""
    recorded: np.ndarray
    """(T,) bool, frames whose fixation is written to the coordinate file in DADA's sparse mode."""


def _centre(box: np.ndarray, offset: np.ndarray) -> np.ndarray:
    return np.array([box[0] + (0.5 + offset[0]) * (box[2] - box[0]), box[1] + (0.5 + offset[1]) * (box[3] - box[1])])


def _lead(world: ClipWorld, boxes: np.ndarray, t: int) -> int | None:
    """Index of the nearest visible actor ahead in the ego lane."""
    ahead = [(a.z[t], i) for i, a in enumerate(world.actors)
             if abs(a.x[t]) < 1.6 and a.z[t] > 3 and not np.isnan(boxes[i, t, 0])]
    return min(ahead)[1] if ahead else None


def _pick_target(world: ClipWorld, boxes: np.ndarray, t: int, cfg: GazeConfig, rng: np.random.Generator):
    """Choose the next fixation target at frame t: None = vanishing point, else an actor index."""
    lead = _lead(world, boxes, t)
    visible = [i for i in range(len(world.actors)) if not np.isnan(boxes[i, t, 0]) and i != lead]
    area = [np.sqrt((boxes[i, t, 2] - boxes[i, t, 0]) * (boxes[i, t, 3] - boxes[i, t, 1])) for i in visible]
    options: list[int | None] = [None] + ([lead] if lead is not None else []) + visible
    weights = [cfg.vanishing_weight] + ([cfg.lead_weight] if lead is not None else [])
    weights += [cfg.other_weight * a / sum(area) for a in area] if area else []
    return options[rng.choice(len(options), p=np.asarray(weights) / sum(weights))]


def simulate_scanpath(world: ClipWorld, boxes: np.ndarray, vanishing: np.ndarray, size: tuple[int, int],
                      rng: np.random.Generator, cfg: GazeConfig = GazeConfig()) -> Scanpath:
    """Simulate the gaze. ``boxes`` (N, T, 4) actor boxes (NaN = hidden), ``vanishing`` (T, 2) point."""
    T, fps, (W, H) = world.frames, world.fps, size
    notice = None if world.onset is None else world.onset + int(round(rng.uniform(*cfg.reaction_s) * fps))
    pursue_end = T if world.label == 1 else (world.closest or 0) + int(round(rng.uniform(0.5, 1.0) * fps))
    xy = np.zeros((T, 2))
    t, last = 0, vanishing[0]
    while t < T:
        pursuing = notice is not None and notice <= t < pursue_end
        dur = max(1, int(round(rng.uniform(*cfg.fixation_s) * fps)))
        if notice is not None and t < notice < t + dur:
            dur = notice - t  # the hazard interrupts the current fixation
        target = world.hazard if pursuing else _pick_target(world, boxes, t, cfg, rng)
        offset = rng.uniform(-cfg.spread, cfg.spread, 2)
        jitter = rng.normal(0, 0.02 * W, 2)
        for k in range(t, min(t + dur, T)):
            box = boxes[target, k] if target is not None else None
            if box is None or np.isnan(box[0]):
                point = vanishing[k] + jitter if target is None else last
            else:
                point = _centre(box, offset)
            same_object = pursuing and k > notice
            xy[k] = (point + last) / 2 if k == t and not same_object else point  # one-frame saccade
            last = point
        t += dur
    xy = np.clip(np.round(xy), [1, 1], [W - 1, H - 1])
    return Scanpath(xy, notice, recorded_window(world, rng))


def recorded_window(world: ClipWorld, rng: np.random.Generator) -> np.ndarray:
    """(T,) DADA-like sparsity: from 1 s before the onset to 1 s after contact (near miss: 0.5 s after the
    closest approach); clips without hazard get a window of comparable length (2-3 s) at random."""
    T, fps = world.frames, world.fps
    if world.onset is None:
        length = int(round(rng.uniform(2.0, 3.0) * fps))
        start = int(rng.integers(0, max(T - length, 0) + 1))
        end = start + length - 1
    else:
        start = world.onset - fps
        end = world.toa + fps if world.label == 1 else (world.closest or world.onset) + fps // 2
    t = np.arange(T)
    return (t >= max(start, 0)) & (t <= min(end, T - 1))


class AttentionPainter:
    """Draws (H, W) uint8 attention maps: a Gaussian blob of peak 255 at the gaze point."""

    def __init__(self, size: tuple[int, int], sigma_frac: float = GazeConfig.sigma_frac):
        self.W, self.H = size
        sigma = sigma_frac * self.W
        self.r = int(np.ceil(3 * sigma))
        g = np.exp(-(np.arange(-self.r, self.r + 1) ** 2) / (2 * sigma**2))
        self.patch = np.round(255 * np.outer(g, g)).astype(np.uint8)

    def paint(self, xy: np.ndarray) -> np.ndarray:
        """(2,) gaze point -> (H, W) uint8 map."""
        out = np.zeros((self.H, self.W), np.uint8)
        x, y, r = int(xy[0]), int(xy[1]), self.r
        x0, x1, y0, y1 = max(x - r, 0), min(x + r + 1, self.W), max(y - r, 0), min(y + r + 1, self.H)
        if x0 < x1 and y0 < y1:
            out[y0:y1, x0:x1] = self.patch[y0 - y + r:y1 - y + r, x0 - x + r:x1 - x + r]
        return out
