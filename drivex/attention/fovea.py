"""Foveal vision F(I, p): sharp at the fixation p, increasingly blurred away from it (SPEC §3).

The frame is split into a Laplacian pyramid; each band is weighted by a Gaussian centred at the
fixation and the bands are summed back coarse to fine. This follows DRIVE's ``TorchFovea`` with
kornia's ``PyrDown``/``PyrUp`` (5x5 binomial blur with reflect border, bilinear resampling by 2),
batched: every sample has its own fixation and the weight crops are gathered in one indexing op.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn


@dataclass(frozen=True)
class FoveaConfig:
    """How strongly and how widely the image is blurred around the fixation."""

    levels: int = 5
    """Number of Laplacian bands (DRIVE: 5)."""
    sigma: float | None = None
    """Gaussian weight sigma in input pixels; ``None`` means ``min(H, W) / 6`` (DRIVE: 80 at 480x640)."""
    factor: float = 2.0
    """The weight kernel is made this many times the image size so that any crop around an
    in-image fixation stays inside it (DRIVE: 2)."""


def binomial_blur(x: torch.Tensor) -> torch.Tensor:
    """Blur every channel of ``x`` (B, C, H, W) with kornia's pyramid kernel, reflect border.

    The kernel ``outer([1, 4, 6, 4, 1], [1, 4, 6, 4, 1]) / 256`` is separable; applying it as two
    1-D passes of shifted slices is several times faster on CPU than a 5x5 single-channel conv2d
    and equal to it up to float rounding. The taps are integers, so no kernel buffer is needed.
    """
    p = F.pad(x, (2, 2, 2, 2), mode="reflect")
    p = p[..., :-4] + p[..., 4:] + 4.0 * (p[..., 1:-3] + p[..., 3:-1]) + 6.0 * p[..., 2:-2]
    p = p[..., :-4, :] + p[..., 4:, :] + 4.0 * (p[..., 1:-3, :] + p[..., 3:-1, :]) + 6.0 * p[..., 2:-2, :]
    return p * (1.0 / 256.0)


def pyr_down(x: torch.Tensor) -> torch.Tensor:
    """Blur then halve (B, C, H, W) -> (B, C, H // 2, W // 2), bilinear as kornia's ``pyrdown``."""
    h, w = x.shape[-2:]
    return F.interpolate(binomial_blur(x), size=(h // 2, w // 2), mode="bilinear", align_corners=False)


def pyr_up(x: torch.Tensor) -> torch.Tensor:
    """Double then blur (B, C, H, W) -> (B, C, 2H, 2W), bilinear as kornia's ``pyrup``."""
    h, w = x.shape[-2:]
    return binomial_blur(F.interpolate(x, size=(2 * h, 2 * w), mode="bilinear", align_corners=False))


def _fit(x: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """Nearest-resize to ``size`` when odd sizes made a pyramid level one pixel off (as DRIVE does)."""
    return x if tuple(x.shape[-2:]) == tuple(size) else F.interpolate(x, size=size, mode="nearest")


def gaussian_weight(height: int, width: int, sigma: float) -> torch.Tensor:
    """Gaussian of peak 1 centred at (round(width/2), round(height/2)), shape (height-1, width-1).

    The grid is one short of ``height`` x ``width`` on each side, as in DRIVE's ``createFilter``
    (``arange(-c, n - c - 1)``); keeping that keeps the crops aligned pixel for pixel with DRIVE.
    """
    xc, yc = int(round(width * 0.5)), int(round(height * 0.5))
    xs = torch.arange(-xc, width - xc - 1, dtype=torch.float32)
    ys = torch.arange(-yc, height - yc - 1, dtype=torch.float32)
    d2 = ys[:, None] ** 2 + xs[None, :] ** 2
    g = torch.exp(-d2 / (2.0 * sigma * sigma))
    return g / g.max()


class Fovea(nn.Module):
    """Foveate frames at per-sample fixations: ``forward(images (B, C, H, W), fixation_xy (B, 2))``.

    Fixations are ``(x, y)`` in input pixels. Points outside the image are clamped to its border
    (DRIVE would index outside its kernel there).
    """

    def __init__(self, image_shape: tuple[int, int], config: FoveaConfig | None = None):
        super().__init__()
        self.config = config or FoveaConfig()
        self.image_shape = (int(image_shape[0]), int(image_shape[1]))
        h, w = self.image_shape
        if min(h, w) >> self.config.levels == 0:
            raise ValueError(f"image {h}x{w} is too small for a {self.config.levels}-level pyramid")
        sigma = self.config.sigma if self.config.sigma is not None else min(h, w) / 6.0
        self.sigma = float(sigma)
        weight = gaussian_weight(int(math.floor(self.config.factor * h)),
                                 int(math.floor(self.config.factor * w)), self.sigma)[None, None]
        # Derived from the config, so kept out of state_dict (persistent=False) but moved by .to().
        for level in range(self.config.levels):
            self.register_buffer(f"weight_{level}", weight[0, 0].clone(), persistent=False)
            weight = pyr_down(weight)

    def weights(self) -> list[torch.Tensor]:
        """The Gaussian weight at each pyramid level, finest first: ``[(Hk_0, Wk_0), ...]``."""
        return [getattr(self, f"weight_{level}") for level in range(self.config.levels)]

    def laplacian_pyramid(self, images: torch.Tensor) -> tuple[list[torch.Tensor], torch.Tensor]:
        """Bands ``[(B, C, H, W), (B, C, H/2, W/2), ...]`` and the coarsest low-pass residual.

        The residual is the up-projected blur of the last level, (B, C, H/2^(L-1), W/2^(L-1)),
        so that ``band[L-1] + residual`` is exactly that level's image (DRIVE's convention).
        """
        bands = []
        current = images
        for _ in range(self.config.levels):
            down = pyr_down(current)
            up = _fit(pyr_up(down), tuple(current.shape[-2:]))
            bands.append(current - up)
            current = down
        return bands, up

    def _crop_weight(self, level: int, fixation_xy: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
        """Crop the level's weight around each fixation: (B, 2) -> (B, 1, h, w)."""
        weight = getattr(self, f"weight_{level}")
        h, w = size
        kh, kw = weight.shape
        fix = fixation_xy / (2.0**level)
        # DRIVE: the crop's top-left is (kernel size / 2 - fixation), truncated toward zero.
        x0 = (kw / 2.0 - fix[:, 0]).to(torch.int64).clamp(0, kw - w)
        y0 = (kh / 2.0 - fix[:, 1]).to(torch.int64).clamp(0, kh - h)
        rows = y0[:, None] + torch.arange(h, device=weight.device)
        cols = x0[:, None] + torch.arange(w, device=weight.device)
        return weight[rows[:, :, None], cols[:, None, :]].unsqueeze(1)

    def forward(self, images: torch.Tensor, fixation_xy: torch.Tensor) -> torch.Tensor:
        """Foveated ``images`` (B, C, H, W) at ``fixation_xy`` (B, 2) -> (B, C, H, W)."""
        assert images.dim() == 4 and tuple(images.shape[-2:]) == self.image_shape, (
            f"expected (B, C, {self.image_shape[0]}, {self.image_shape[1]}), got {tuple(images.shape)}")
        assert fixation_xy.shape == (images.shape[0], 2), f"fixation_xy {tuple(fixation_xy.shape)}"
        h, w = self.image_shape
        fix = fixation_xy.to(images.device, torch.float32)
        fix = torch.stack([fix[:, 0].clamp(0, w - 1), fix[:, 1].clamp(0, h - 1)], dim=1)
        bands, fovea = self.laplacian_pyramid(images)
        for level in range(self.config.levels - 1, -1, -1):
            band = bands[level]
            if level != self.config.levels - 1:
                fovea = _fit(pyr_up(fovea), tuple(band.shape[-2:]))
            fovea = fovea + band * self._crop_weight(level, fix, tuple(band.shape[-2:]))
        return fovea
