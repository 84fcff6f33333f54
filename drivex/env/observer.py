"""What the agent sees: bottom-up and top-down saliency, their fusion, and the 128-d state (SPEC §3).

:class:`AttentionObserver` composes the saliency model G, the fovea F and the fusion rule; it holds no
episode state. The feature volume V always comes from the bottom-up pass, so a bottom-up result can be
cached and each step then costs one foveation and one forward pass of G.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch
from torch import nn

from drivex.attention.fovea import Fovea, FoveaConfig
from drivex.attention.fusion import FusionConfig, fuse, fusion_weight, minmax_normalise
from drivex.attention.state import attention_state
from drivex.data.preprocess import DRIVE_MEAN, DRIVE_STD
from drivex.precision import prepare_model, run_model


def model_input(frames_uint8: torch.Tensor | np.ndarray, device: str | torch.device = "cpu") -> torch.Tensor:
    """Letterboxed frames (N, H, W, 3) uint8 -> the model's (N, 3, H, W) float32, standardised as DRIVE."""
    x = torch.as_tensor(np.ascontiguousarray(frames_uint8) if isinstance(frames_uint8, np.ndarray) else frames_uint8)
    x = x.to(device).permute(0, 3, 1, 2).float().div_(255.0)
    mean = torch.tensor(DRIVE_MEAN, device=x.device).view(1, 3, 1, 1)
    std = torch.tensor(DRIVE_STD, device=x.device).view(1, 3, 1, 1)
    return (x - mean) / std


class BottomUp(NamedTuple):
    """G on the raw frames: ``saliency`` (B, 1, h, w) min-max normalised, ``volume`` (B, C, h, w)."""

    saliency: torch.Tensor
    volume: torch.Tensor


class Observation(NamedTuple):
    """One observation of B clips."""

    state: torch.Tensor
    """(B, 2C) = cat(L2norm(GMP(S * V)), L2norm(GAP(S * V)))."""
    bottom_up: torch.Tensor
    """(B, 1, h, w) S_bu, normalised."""
    top_down: torch.Tensor
    """(B, 1, h, w) S_td, normalised (equal to S_bu where there is no fixation yet)."""
    fused: torch.Tensor
    """(B, 1, h, w) S."""
    fusion_weight: torch.Tensor
    """(B,) weight of S_td in S."""


class AttentionObserver(nn.Module):
    """``G`` (a saliency model returning (S, V)), its fovea, and the fusion rule.

    The model is frozen here (eval mode, no gradients): the agent never trains it. ``precision`` (a
    resolved name, see :mod:`drivex.precision`) is what G's two passes run in; outputs are float32.
    """

    def __init__(self, saliency_model: nn.Module, input_shape: tuple[int, int],
                 fusion: FusionConfig | None = None, fovea: FoveaConfig | None = None, precision: str = "fp32"):
        super().__init__()
        self.precision = precision
        self.model = prepare_model(saliency_model.eval().requires_grad_(False), precision)
        self.input_shape = (int(input_shape[0]), int(input_shape[1]))
        self.fovea = Fovea(self.input_shape, fovea)
        self.fusion = fusion or FusionConfig()

    def train(self, mode: bool = True) -> AttentionObserver:
        # G stays in eval mode (dropout off, batch-norm statistics fixed) whatever the agent does.
        super().train(mode)
        self.model.eval()
        return self

    @torch.no_grad()
    def bottom_up(self, frames: torch.Tensor) -> BottomUp:
        """``frames`` (B, 3, H, W) normalised input -> :class:`BottomUp`."""
        saliency, volume = run_model(self.model, frames, self.precision)
        return BottomUp(minmax_normalise(saliency), volume)

    @torch.no_grad()
    def top_down(self, frames: torch.Tensor, fixation_xy: torch.Tensor) -> torch.Tensor:
        """S_td (B, 1, h, w), normalised: G on the frames foveated at ``fixation_xy`` (B, 2) input pixels."""
        saliency, _ = run_model(self.model, self.fovea(frames, fixation_xy), self.precision)
        return minmax_normalise(saliency)

    @torch.no_grad()
    def observe(self, bottom_up: BottomUp, top_down: torch.Tensor | None, prev_score: torch.Tensor | None,
                ) -> Observation:
        """Fuse and summarise. ``top_down=None`` (first step: no fixation yet) means S = S_bu."""
        s_bu = bottom_up.saliency
        if top_down is None or prev_score is None:
            weight = torch.zeros(s_bu.shape[0], device=s_bu.device)
            top_down = s_bu
        else:
            weight = fusion_weight(self.fusion, prev_score.to(s_bu.device))
        fused = fuse(s_bu, top_down, weight)
        return Observation(attention_state(fused, bottom_up.volume), s_bu, top_down, fused, weight)
