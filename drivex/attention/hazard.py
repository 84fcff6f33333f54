"""A hazard detector on the image (drivex, beyond DRIVE): where the road user about to cause an accident is.

G is trained to predict where drivers look, and before a hazard's onset the simulated driver looks at the
hazard no more than at any other road user, so G's maps do not single it out (its peak lies inside the
hazard's box on 54-58 % of the steps from its onset on, and heads learnt on its features or on the state's
motion maps reach 59-63 %: the perception-ceiling table in docs/experiments.md). :class:`HazardNet` sees the image
itself and how it changed since the previous step, and is trained on the synthetic benchmark's hazard
boxes to mark the cells inside the hazard's box from its onset on.

It is G's lite backbone (:mod:`drivex.attention.saliency.lite`) with a six-channel stem, the standardised
frame and its difference from the previous step's frame (motion, which tells a cutting-in car from a
parked one), and a small head on the backbone's multi-level taps: ``forward(x (B, 6, H, W)) -> logits
(B, 1, H/s, W/s)``, on G's grid (``stride`` 8) or on one twice as fine (``stride`` 4: the taps gathered at the
1/4 level, for the small, far hazards a cell of G's grid is wider than). :meth:`HazardNet.from_saliency`
starts it from a trained G.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch import nn

from drivex.attention.saliency.lite import (
    TAP_STRIDES,
    LiteConfig,
    LiteSaliency,
    lite_backbone,
    lite_taps,
    taps_channels,
)
from drivex.attention.saliency.prior import output_shape_for
from drivex.errors import WeightsError

#: What ``save_saliency_weights`` records as the model's name in a detector's weight file.
HAZARD_NAME = "hazard"


class HazardNet(nn.Module):
    """Lite backbone on (frame, frame difference), ``forward(x (B, 6, H, W)) -> logits (B, 1, H/s, W/s)``
    with ``s`` the ``stride``, 8 or 4."""

    name = HAZARD_NAME

    def __init__(self, input_shape: tuple[int, int] = (240, 320), config: LiteConfig | None = None,
                 hidden: int = 64, stride: int = 8):
        super().__init__()
        if stride not in TAP_STRIDES:
            raise ValueError(f"the detector's stride is {' or '.join(map(str, TAP_STRIDES))}, not {stride}")
        cfg = config or LiteConfig()
        self.config = cfg
        self.stride = int(stride)
        self.input_shape = (int(input_shape[0]), int(input_shape[1]))
        self.output_shape = output_shape_for(self.input_shape, self.stride)
        for name, level in lite_backbone(cfg, in_ch=6).items():
            setattr(self, name, level)
        taps = taps_channels(cfg)
        if stride == 8:
            self.head = nn.Sequential(nn.Conv2d(taps, hidden, 3, padding=1), nn.ReLU(inplace=True),
                                      nn.Conv2d(hidden, 1, 1))
        else:  # four times the cells: the taps are narrowed first, so the head costs about what stride 8's does
            self.head = nn.Sequential(nn.Conv2d(taps, hidden, 1), nn.ReLU(inplace=True),
                                      nn.Conv2d(hidden, hidden, 3, padding=1), nn.ReLU(inplace=True),
                                      nn.Conv2d(hidden, 1, 1))
        self.to(memory_format=torch.channels_last)

    @classmethod
    def from_saliency(cls, g: LiteSaliency, seed: int = 0, stride: int = 8) -> HazardNet:
        """A detector whose backbone starts as ``g``'s: the stem's frame channels copy G's, its difference
        channels start small and random (seeded), the head fresh."""
        if not isinstance(g, LiteSaliency):
            raise WeightsError(f"the hazard detector starts from a lite G, not {getattr(g, 'name', type(g).__name__)}")
        with torch.random.fork_rng(devices=[]):  # the head's seeded start leaves the caller's generator alone
            torch.manual_seed(seed)
            net = cls(g.input_shape, g.config, stride=stride)
        own = net.state_dict()
        for key, value in g.state_dict().items():
            if key.startswith(("stem.", "shallow.", "middle.", "deep.")) and key != "stem.0.weight":
                own[key] = value.clone()
        stem = g.stem[0].weight.detach()
        gen = torch.Generator().manual_seed(seed)
        own["stem.0.weight"] = torch.cat([stem, torch.randn(stem.shape, generator=gen) * float(stem.std())], dim=1)
        net.load_state_dict(own)
        return net

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        assert x.dim() == 4 and x.shape[1] == 6, f"expected (B, 6, H, W), got {tuple(x.shape)}"
        return self.head(lite_taps(self, x, self.stride)).contiguous()


def detector_input(frames: torch.Tensor, previous: torch.Tensor) -> torch.Tensor:
    """Standardised frames (N, 3, H, W) and the previous step's (same shape) -> the detector's (N, 6, H, W)."""
    return torch.cat([frames, frames - previous], dim=1)


def previous_steps(frames: torch.Tensor) -> torch.Tensor:
    """(T, ...) a clip's frames step by step -> each step's previous frame (the first step's is itself)."""
    return torch.cat([frames[:1], frames[:-1]])


def hazard_cells(boxes: np.ndarray, dangerous: np.ndarray, map_hw: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """The detector's targets: ``boxes`` (T, 4) hazard boxes x0, y0, x1, y1 normalised by the input (nan where
    unseen), ``dangerous`` (T,) from the hazard's onset on -> (T,) the steps whose box is seen from the onset
    on, and (T, h, w) whether each cell centre lies inside that step's box, or the cell holds the box's
    centre (so a far hazard smaller than a cell still has one; False on the other steps)."""
    h, w = map_hw
    seen = np.asarray(dangerous, bool) & np.isfinite(boxes).all(axis=1)
    xs, ys = (np.arange(w) + 0.5) / w, (np.arange(h) + 0.5) / h
    b = np.nan_to_num(boxes)
    inside = ((xs[None, None, :] >= b[:, 0, None, None]) & (xs[None, None, :] <= b[:, 2, None, None])
              & (ys[None, :, None] >= b[:, 1, None, None]) & (ys[None, :, None] <= b[:, 3, None, None]))
    cx = np.clip(((b[:, 0] + b[:, 2]) / 2 * w).astype(int), 0, w - 1)
    cy = np.clip(((b[:, 1] + b[:, 3]) / 2 * h).astype(int), 0, h - 1)
    inside[np.arange(len(b)), cy, cx] = True
    return seen, inside & seen[:, None, None]


def map_peaks(maps: torch.Tensor) -> np.ndarray:
    """(T, 1, h, w) maps -> (T, 2) the (x, y) of their maxima in [0, 1] (cell centres)."""
    t, _, h, w = maps.shape
    k = maps.reshape(t, -1).argmax(1).cpu().numpy()
    return np.stack([(k % w + 0.5) / w, (k // w + 0.5) / h], 1)


def points_in_boxes(points: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """(N,) whether each point (N, 2) lies inside its box (N, 4), all normalised alike."""
    return ((boxes[:, 0] <= points[:, 0]) & (points[:, 0] <= boxes[:, 2])
            & (boxes[:, 1] <= points[:, 1]) & (points[:, 1] <= boxes[:, 3]))


def load_hazard_net(path: str | Path) -> tuple[HazardNet, dict]:
    """A detector and its weight file's meta, from a file :func:`drivex.training.hazard.train_hazard` wrote."""
    from drivex.attention.saliency.weights import load_saliency_weights, read_saliency_meta

    path = Path(path)
    meta = read_saliency_meta(path)
    if meta.get("name") != HAZARD_NAME or "input_shape" not in meta:
        raise WeightsError(f"{path}: not a hazard detector's weights (a file written by train_hazard)")
    net = HazardNet(tuple(meta["input_shape"]), stride=int(meta.get("stride", 8)))  # files before strides: 8
    load_saliency_weights(net, path)
    net.eval()
    return net, meta
