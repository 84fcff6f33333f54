"""Fusing the bottom-up and top-down saliency maps (SPEC §3).

Both maps are min-max normalised per image first. Static fusion uses a fixed weight ``rho``;
dynamic attention fusion (DAF, DRIVE's choice) trusts the top-down map as much as the agent's
previous accident score, capped at a margin: ``p = min(m, a_prev)``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch

#: Added to the range so a constant map normalises to zeros instead of NaNs (DRIVE's value).
MINMAX_EPS = 1e-6


def minmax_normalise(saliency: torch.Tensor) -> torch.Tensor:
    """Per-image ``(S - min) / (max - min + 1e-6)``: (B, 1, H, W) -> (B, 1, H, W) in [0, 1)."""
    assert saliency.dim() == 4 and saliency.shape[1] == 1, f"expected (B, 1, H, W), got {tuple(saliency.shape)}"
    flat = saliency.flatten(1)
    lo = flat.min(dim=1, keepdim=True).values
    hi = flat.max(dim=1, keepdim=True).values
    return ((flat - lo) / (hi - lo + MINMAX_EPS)).view_as(saliency)


@dataclass(frozen=True)
class FusionConfig:
    """How much the top-down (foveated) map counts against the bottom-up one."""

    mode: str = "dynamic"
    """``"dynamic"`` (DAF: weight ``min(margin, previous score)``) or ``"static"`` (weight ``rho``)."""
    rho: float = 0.97
    """Top-down weight of static fusion (DRIVE's default 0.97)."""
    margin: float = 0.5
    """Cap ``m`` of the dynamic weight (DRIVE's ``fusion_margin`` 0.5)."""

    def __post_init__(self) -> None:
        if self.mode not in FUSION_WEIGHTS:
            raise ValueError(f"unknown fusion mode {self.mode!r} (choose from {', '.join(sorted(FUSION_WEIGHTS))})")
        if not (0.0 <= self.rho <= 1.0 and 0.0 <= self.margin <= 1.0):
            raise ValueError(f"rho and margin must lie in [0, 1], got rho={self.rho}, margin={self.margin}")


def _static_weight(config: FusionConfig, prev_score: torch.Tensor) -> torch.Tensor:
    return torch.full_like(prev_score, config.rho)


def _dynamic_weight(config: FusionConfig, prev_score: torch.Tensor) -> torch.Tensor:
    return prev_score.clamp(max=config.margin)


FUSION_WEIGHTS: dict[str, Callable[[FusionConfig, torch.Tensor], torch.Tensor]] = {
    "static": _static_weight,
    "dynamic": _dynamic_weight,
}


def fusion_weight(config: FusionConfig, prev_score: torch.Tensor) -> torch.Tensor:
    """Top-down weight per sample from the previous accident scores: (B,) -> (B,)."""
    assert prev_score.dim() == 1, f"expected (B,), got {tuple(prev_score.shape)}"
    return FUSION_WEIGHTS[config.mode](config, prev_score.float())


def fuse(bottom_up: torch.Tensor, top_down: torch.Tensor, weight: torch.Tensor | float) -> torch.Tensor:
    """``(1 - w) S_bu + w S_td`` on normalised maps (B, 1, H, W); ``weight`` is a float or (B,)."""
    assert bottom_up.shape == top_down.shape, f"{tuple(bottom_up.shape)} vs {tuple(top_down.shape)}"
    w = torch.as_tensor(weight, dtype=bottom_up.dtype, device=bottom_up.device)
    if w.dim() == 1:
        assert w.shape[0] == bottom_up.shape[0], f"weight {tuple(w.shape)} for batch {bottom_up.shape[0]}"
        w = w.view(-1, 1, 1, 1)
    return (1.0 - w) * bottom_up + w * top_down
