"""Synthetic explanation records for the viewer tests (real dashcam frames, Gaussian-blob maps).

Imported by the other ``test_viewers*`` modules; its own tests check the helper itself.
"""

from __future__ import annotations

import os
from functools import lru_cache
from pathlib import Path

import cv2
import numpy as np

from drivex.explain.records import ExplanationRecord

os.environ.setdefault("RERUN_ANALYTICS", "0")

VIDEO = Path(__file__).parent / "data" / "solidWhiteRight.mp4"
MAP_HW = (45, 80)


@lru_cache(maxsize=4)
def video_frames(limit: int = 300) -> tuple[np.ndarray, ...]:
    """Up to ``limit`` RGB frames of the bundled 960x540 clip."""
    cap = cv2.VideoCapture(str(VIDEO))
    frames = []
    while len(frames) < limit:
        ok, bgr = cap.read()
        if not ok:
            break
        frames.append(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
    cap.release()
    assert frames, f"could not read {VIDEO}"
    return tuple(frames)


def blob(hw: tuple[int, int], cx: float, cy: float, sigma: float) -> np.ndarray:
    """(h, w) float32 Gaussian at (cx, cy) in [0, 1] map coordinates, min-max normalised."""
    h, w = hw
    y, x = np.mgrid[0:h, 0:w].astype(np.float32)
    g = np.exp(-(((x / w - cx) ** 2) + ((y / h - cy) ** 2)) / (2 * sigma**2))
    return ((g - g.min()) / (g.max() - g.min() + 1e-6)).astype(np.float32)


def make_records(n: int = 30, *, fps: float = 30.0, gt: bool = False, hazard: bool = False,
                 video: bool = True, detector: bool = False) -> list[ExplanationRecord]:
    """``n`` records: frames of the bundled clip (looped) or drawn frames, a score rising through 0.5.

    Bottom-up looks at the road ahead, top-down follows the fixation, which drifts left to right; with
    ``detector`` a hazard detector's map peaks at the right of the road.
    """
    frames = video_frames() if video else None
    out = []
    for i in range(n):
        if frames is not None:
            frame = frames[i % len(frames)]
        else:
            frame = np.full((330, 792, 3), 40, np.uint8)
            cv2.circle(frame, (100 + 6 * i, 165), 30, (200, 200, 0), -1)
        fh, fw = frame.shape[:2]
        u = i / max(n - 1, 1)
        fx, fy = 0.2 + 0.6 * u, 0.6
        bu = blob(MAP_HW, 0.5, 0.55, 0.15)
        td = blob(MAP_HW, fx, fy, 0.08)
        wgt = 0.0 if i == 0 else min(0.5, float(out[-1].score))
        fused = ((1 - wgt) * bu + wgt * td).astype(np.float32)
        score = float(1 / (1 + np.exp(-10 * (u - 0.5))))
        out.append(ExplanationRecord(
            step=i, frame_index=i, time_s=i / fps, frame=frame, bottom_up=bu, top_down=td if i else bu,
            fused=fused, fusion_weight=wgt, fixation_input_xy=(fx * 640, fy * 480),
            fixation_video_xy=(fx * fw, fy * fh), score=score,
            gt_fixation_video_xy=((fx + 0.05) * fw, 0.55 * fh) if gt else None,
            hazard_box=(0.6 * fw, 0.5 * fh, 0.75 * fw, 0.7 * fh) if hazard and i >= n // 3 else None,
            extra={"critic_q": float(u)}, detector=blob(MAP_HW, 0.7, 0.6, 0.05) * u if detector else None,
        ))
    return out


def test_make_records_shapes():
    recs = make_records(5, gt=True, hazard=True)
    assert len(recs) == 5 and recs[0].frame.shape == (540, 960, 3)
    assert recs[0].fused.shape == MAP_HW and recs[0].fused.max() <= 1.0
    assert recs[0].fusion_weight == 0.0 and recs[-1].score > 0.5 > recs[0].score


class FakeSession:
    """A session over :func:`make_records` whose what-if puts a top-down blob at the clicked point.

    The what-if score rises the closer the fixation is to the right third of the frame (where the
    synthetic hazard is), so a test can tell two clicks apart.
    """

    def __init__(self, records, threshold: float = 0.5, toa_s: float | None = None):
        self.records = records
        self.threshold = threshold
        self.toa_s = toa_s
        self.title = "synthetic session"
        self.calls: list[tuple[int, tuple[float, float]]] = []

    def whatif(self, step: int, fixation_video_xy: tuple[float, float]):
        from viewers.app import WhatIfResult

        self.calls.append((step, fixation_video_xy))
        rec = self.records[min(step + 1, len(self.records) - 1)]
        fh, fw = rec.frame.shape[:2]
        cx, cy = fixation_video_xy[0] / fw, fixation_video_xy[1] / fh
        td = blob(rec.fused.shape, cx, cy, 0.08)
        w = min(0.5, float(self.records[step].score))
        fused = ((1 - w) * rec.bottom_up + w * td).astype(np.float32)
        score = float(np.clip(0.2 + 0.7 * cx, 0.0, 1.0))
        return WhatIfResult(top_down=td, fused=fused, score=score, fusion_weight=w)
