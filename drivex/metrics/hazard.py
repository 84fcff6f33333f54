"""Attention on the hazard: how much of the fused attention falls on the object that causes the accident.

Only the synthetic benchmark knows the hazard's box. Per step, the ratio is
``(attention mass inside the box / total mass) / (box area / frame area)``: 1 is chance (attention
spread uniformly), above 1 the agent looks at the hazard more than chance.

Maps are at the saliency model's resolution (e.g. 60x80) and boxes in video pixels (e.g. 792x330), so
the box is scaled into map coordinates and each map cell counts with the fraction of its area the box
covers; small boxes on coarse maps are then measured exactly instead of vanishing.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

Box = tuple[float, float, float, float]
"""(x1, y1, x2, y2) video pixels, as in :class:`drivex.explain.records.ExplanationRecord`."""


@dataclass(frozen=True)
class HazardAttention:
    """Per-step ratios (T,) (NaN where the step has no box or an all-zero map) and their mean."""

    per_step: np.ndarray
    mean: float
    """Mean over the scored steps; NaN when none was scored."""
    n_scored: int


def _axis_coverage(lo: float, hi: float, n_cells: int) -> np.ndarray:
    """(n_cells,) fraction of each unit cell [k, k+1) covered by the interval [lo, hi]."""
    edges = np.arange(n_cells, dtype=np.float64)
    return np.clip(np.minimum(edges + 1, hi) - np.maximum(edges, lo), 0.0, 1.0)


def box_coverage(box: Box, map_hw: tuple[int, int], frame_wh: tuple[float, float]) -> np.ndarray:
    """(h, w) fraction of each map cell inside ``box`` after scaling it from the frame to the map."""
    h, w = map_hw
    sx, sy = w / frame_wh[0], h / frame_wh[1]
    x1, y1, x2, y2 = box
    cover_x = _axis_coverage(min(x1, x2) * sx, max(x1, x2) * sx, w)
    cover_y = _axis_coverage(min(y1, y2) * sy, max(y1, y2) * sy, h)
    return cover_y[:, None] * cover_x[None, :]


def hazard_ratio(attention: np.ndarray, box: Box, frame_wh: tuple[float, float]) -> float:
    """One step's ratio for an (h, w) non-negative map; NaN for an all-zero map or an empty box."""
    attention = np.asarray(attention, dtype=np.float64)
    coverage = box_coverage(box, attention.shape, frame_wh)
    total, box_share = attention.sum(), coverage.mean()
    if total <= 0 or box_share <= 0:
        return math.nan
    return float((attention * coverage).sum() / total / box_share)


def hazard_attention(maps: np.ndarray, boxes: Sequence[Box | None],
                     frame_wh: tuple[float, float]) -> HazardAttention:
    """Ratios for maps (T, h, w) and one box (or None: skipped) per step; ``frame_wh`` is the video size."""
    if len(maps) != len(boxes):
        raise ValueError(f"got {len(maps)} maps for {len(boxes)} boxes")
    per_step = np.array([math.nan if box is None else hazard_ratio(m, box, frame_wh)
                         for m, box in zip(maps, boxes, strict=True)], dtype=np.float64)
    scored = per_step[np.isfinite(per_step)]
    return HazardAttention(per_step, float(scored.mean()) if scored.size else math.nan, int(scored.size))
