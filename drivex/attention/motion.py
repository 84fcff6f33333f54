"""Motion cues from consecutive steps: dense optical flow at low resolution (drivex's ``state: drivex``).

What an accident looks like before it happens is mostly *how* things move: a closing object grows in
the image (it looms), and the rate at which it grows is what time-to-contact is read from. Optical
flow carries that without depending on what the object looks like, which is also why it transfers
from synthetic scenes to real footage better than appearance features do.

Flow is computed with OpenCV's Farneback method on grey frames resized to :data:`FLOW_WIDTH` pixels
wide, whatever the model input, then resampled to the saliency map's grid. Flow values are in
fractions of the input width per step, so they do not depend on the input size either.

By default flow is computed on the whole letterboxed frame (``picture=False``, recipe ``flow: frame``).
Farneback run over the letterbox bars' hard edge diverges: a quarter of synthetic steps have flow
vectors beyond 24 px at 96 px wide (up to about 200 px), real highway clips up to 640 px. With
``picture=True`` (``flow: picture``) the black bars are trimmed first and get zero flow, and the picture
alone gives at most 55 px (synthetic) and 26 px (real). Agents trained on the clean flow score lower on
synthetic clips (the divergence carries signal there) and alarm on real highway clips as often (the
docs/experiments.md), so the whole-frame flow stays the default.
"""

from __future__ import annotations

import cv2
import numpy as np
import torch

from drivex.data.preprocess import DRIVE_MEAN, DRIVE_STD

#: What optical flow may track (recipe ``flow``): the whole letterboxed frame, or the picture inside the bars.
FLOW_MODES = ("frame", "picture")
#: Width (pixels) of the grey frames the flow is computed on; the height keeps the input's aspect.
FLOW_WIDTH = 96

# Farneback parameters for small frames: 3 pyramid levels reach displacements of about 8 px at 96 px
# wide (a tenth of the frame per step), a 9 px window keeps small objects apart.
_FARNEBACK = dict(pyr_scale=0.5, levels=3, winsize=9, iterations=2, poly_n=5, poly_sigma=1.1, flags=0)


def input_to_uint8(x: torch.Tensor) -> np.ndarray:
    """Standardised model input (B, 3, H, W) -> (B, H, W, 3) uint8 frames (exact for unmodified frames)."""
    mean = torch.tensor(DRIVE_MEAN, device=x.device, dtype=x.dtype).view(1, 3, 1, 1)
    std = torch.tensor(DRIVE_STD, device=x.device, dtype=x.dtype).view(1, 3, 1, 1)
    rgb = ((x * std + mean).clamp(0, 1) * 255.0).round()
    return rgb.permute(0, 2, 3, 1).to(torch.uint8).cpu().numpy()


def grey_small(frames: np.ndarray) -> np.ndarray:
    """Letterboxed RGB frames (B, H, W, 3) uint8 -> (B, h, FLOW_WIDTH) uint8 grey frames."""
    frames = np.asarray(frames)
    assert frames.ndim == 4 and frames.shape[-1] == 3 and frames.dtype == np.uint8, (
        f"frames {frames.shape} {frames.dtype}")
    h, w = frames.shape[1:3]
    size = (FLOW_WIDTH, max(8, int(round(h * FLOW_WIDTH / w))))
    return np.stack([cv2.resize(cv2.cvtColor(f, cv2.COLOR_RGB2GRAY), size, interpolation=cv2.INTER_AREA)
                     for f in frames])


#: A grey row or column at or below this in both frames is letterbox (the bars are 0; resizing blends
#: the picture's first row with the bar, so that row is kept).
_BAR_LEVEL = 2
# Below this many pixels (at FLOW_WIDTH) a picture has no flow worth computing.
_MIN_PICTURE = 8


def picture_span(prev_grey: np.ndarray, grey: np.ndarray) -> tuple[int, int, int, int] | None:
    """(y0, y1, x0, x1) of the picture inside two letterboxed grey frames: the span between the black rows
    and columns at their edges (black in both frames). None when too little of either is left."""
    peak = np.maximum(prev_grey, grey) > _BAR_LEVEL
    rows, cols = np.flatnonzero(peak.any(axis=1)), np.flatnonzero(peak.any(axis=0))
    if len(rows) == 0 or len(cols) == 0:
        return None
    y0, y1, x0, x1 = int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1
    if min(y1 - y0, x1 - x0) < _MIN_PICTURE:
        return None
    return y0, y1, x0, x1


def optical_flow(prev_grey: np.ndarray, grey: np.ndarray, out_hw: tuple[int, int],
                 picture: bool = False) -> np.ndarray:
    """Farneback flow prev -> current, (h, w) uint8 each -> (2, out_h, out_w) float32 in widths per step.

    With ``picture`` only the span inside the letterbox bars is tracked (:func:`picture_span`) and the bars
    get zero flow; otherwise the whole frame is."""
    if picture:
        span = picture_span(prev_grey, grey)
        flow = np.zeros((*grey.shape, 2), np.float32)
        if span is not None:
            y0, y1, x0, x1 = span
            flow[y0:y1, x0:x1] = cv2.calcOpticalFlowFarneback(
                np.ascontiguousarray(prev_grey[y0:y1, x0:x1]), np.ascontiguousarray(grey[y0:y1, x0:x1]), None,
                **_FARNEBACK)
    else:
        flow = cv2.calcOpticalFlowFarneback(prev_grey, grey, None, **_FARNEBACK)
    flow = cv2.resize(flow, (out_hw[1], out_hw[0]), interpolation=cv2.INTER_AREA) / float(grey.shape[1])
    return np.ascontiguousarray(flow.transpose(2, 0, 1), dtype=np.float32)


def flow_maps(prev_frames: np.ndarray | None, frames: np.ndarray, out_hw: tuple[int, int],
              picture: bool = False) -> torch.Tensor:
    """Flow from ``prev_frames`` to ``frames`` (B, H, W, 3) uint8 -> (B, 2, out_h, out_w); zeros without prev.
    ``picture``: see :func:`optical_flow`."""
    if prev_frames is None:
        return torch.zeros((len(frames), 2, *out_hw))
    assert np.shape(prev_frames) == np.shape(frames), f"prev {np.shape(prev_frames)} vs {np.shape(frames)}"
    flows = [optical_flow(p, c, out_hw, picture)
             for p, c in zip(grey_small(prev_frames), grey_small(frames), strict=True)]
    return torch.from_numpy(np.stack(flows))


def sequence_flow(frames: np.ndarray, out_hw: tuple[int, int], picture: bool = False) -> torch.Tensor:
    """Flow into every step of a clip, (T, H, W, 3) uint8 letterboxed frames -> (T, 2, out_h, out_w);
    step 0 has none (zeros). Equal to :func:`flow_maps` step by step."""
    grey = grey_small(frames)
    out = np.zeros((len(grey), 2, *out_hw), np.float32)
    for t in range(1, len(grey)):
        out[t] = optical_flow(grey[t - 1], grey[t], out_hw, picture)
    return torch.from_numpy(out)


def divergence(flow: torch.Tensor) -> torch.Tensor:
    """Expansion rate du/dx + dv/dy of (B, 2, h, w) flow in widths per step -> (B, 1, h, w) per step.

    Both derivatives are taken with x and y in widths, so an object that grows by 10 % per step has a
    divergence of about 0.2 inside it (1.1^2 - 1 for its area), whatever the grid.
    """
    w = flow.shape[-1]
    du_dx = torch.gradient(flow[:, 0], dim=2)[0] * w
    dv_dy = torch.gradient(flow[:, 1], dim=1)[0] * w
    return (du_dx + dv_dy).unsqueeze(1)
