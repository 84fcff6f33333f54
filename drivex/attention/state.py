"""The agent's observation vector built from a saliency map and a feature volume (SPEC §3).

``s = cat(L2norm(GMP(S * V)), L2norm(GAP(S * V)))``: the saliency map gates the features, then each
channel is summarised by its spatial maximum and mean; each half is L2-normalised on its own so the
peak and the average count equally.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F


def state_dim(channels: int = 64) -> int:
    """Length of the state vector for a ``channels``-deep feature volume (128 for DRIVE)."""
    return 2 * channels


def attention_state(saliency: torch.Tensor, volume: torch.Tensor) -> torch.Tensor:
    """``saliency`` (B, 1, H, W) normalised map, ``volume`` (B, C, H, W) -> state (B, 2C)."""
    assert saliency.dim() == 4 and saliency.shape[1] == 1, f"saliency {tuple(saliency.shape)}"
    assert volume.shape[0] == saliency.shape[0] and volume.shape[2:] == saliency.shape[2:], (
        f"volume {tuple(volume.shape)} does not match saliency {tuple(saliency.shape)}")
    gated = saliency * volume
    peak = F.normalize(gated.amax(dim=(2, 3)), p=2, dim=1)
    mean = F.normalize(gated.mean(dim=(2, 3)), p=2, dim=1)
    return torch.cat([peak, mean], dim=1)
