"""A CPU-practical saliency model with MLNet's outputs: S (B, 1, H/8, W/8) and V (B, 64, H/8, W/8).

Like MLNet it reads features at several depths and fuses them at 1/8 resolution: a shallow 1/4
level (average-pooled to 1/8), a 1/8 level, and a deeper 1/16 level for wide context, brought back
to 1/8 bilinearly. The backbone is built from depthwise-separable blocks, which is where the FLOP
saving over VGG-16 comes from. The deep level is strided rather than dilated because PyTorch's CPU
kernels for dilated depthwise convolutions are many times slower than plain ones, and the whole
network runs channels-last, where oneDNN's depthwise kernels are fast. The centre prior starts as a
Gaussian because driver attention is centre-biased and the model is trained from scratch.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from drivex.attention.saliency.prior import gaussian_prior, output_shape_for, upsample_prior


@dataclass(frozen=True)
class LiteConfig:
    """Widths of the lite backbone."""

    stem: int = 24
    """Channels of the stride-2 stem convolution (1/2 resolution)."""
    shallow: int = 48
    """Channels of the 1/4-resolution level (tapped, pooled to 1/8)."""
    middle: int = 96
    """Channels of the 1/8-resolution level (tapped)."""
    deep: int = 160
    """Channels of the 1/16-resolution level (tapped, upsampled to 1/8)."""
    volume: int = 64
    """Channels of the feature volume V (64 to match MLNet and the 128-d state)."""
    dropout: float = 0.2
    """Dropout2d on the concatenated taps while training (MLNet uses 0.5 on VGG features)."""


def conv_bn_relu(in_ch: int, out_ch: int, stride: int = 1) -> nn.Sequential:
    """3x3 convolution, batch norm, ReLU."""
    return nn.Sequential(nn.Conv2d(in_ch, out_ch, 3, stride=stride, padding=1, bias=False),
                         nn.BatchNorm2d(out_ch), nn.ReLU(inplace=True))


class SeparableBlock(nn.Module):
    """Depthwise 3x3 (optionally strided) then pointwise 1x1, each with BN + ReLU.

    A residual connection is added when the block keeps shape, so the deeper stacks train easily.
    """

    def __init__(self, in_ch: int, out_ch: int, stride: int = 1):
        super().__init__()
        self.depthwise = nn.Sequential(
            nn.Conv2d(in_ch, in_ch, 3, stride=stride, padding=1, groups=in_ch, bias=False),
            nn.BatchNorm2d(in_ch), nn.ReLU(inplace=True))
        self.pointwise = nn.Sequential(nn.Conv2d(in_ch, out_ch, 1, bias=False), nn.BatchNorm2d(out_ch))
        self.residual = stride == 1 and in_ch == out_ch

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.pointwise(self.depthwise(x))
        return F.relu(y + x if self.residual else y)


class LiteSaliency(nn.Module):
    """Multi-level depthwise-separable saliency network, ``forward(x (B, 3, H, W)) -> (S, V)``."""

    name = "lite"
    stride = 8

    def __init__(self, input_shape: tuple[int, int] = (240, 320), config: LiteConfig | None = None):
        super().__init__()
        cfg = config or LiteConfig()
        self.config = cfg
        self.input_shape = (int(input_shape[0]), int(input_shape[1]))
        self.output_shape = output_shape_for(self.input_shape, self.stride)
        self.stem = conv_bn_relu(3, cfg.stem, stride=2)                        # 1/2
        self.shallow = nn.Sequential(SeparableBlock(cfg.stem, cfg.shallow, stride=2),
                                     SeparableBlock(cfg.shallow, cfg.shallow))  # 1/4
        self.middle = nn.Sequential(SeparableBlock(cfg.shallow, cfg.middle, stride=2),
                                    SeparableBlock(cfg.middle, cfg.middle),
                                    SeparableBlock(cfg.middle, cfg.middle))     # 1/8
        self.deep = nn.Sequential(SeparableBlock(cfg.middle, cfg.deep, stride=2),
                                  SeparableBlock(cfg.deep, cfg.deep),
                                  SeparableBlock(cfg.deep, cfg.deep))           # 1/16, wide context
        self.dropout = nn.Dropout2d(p=cfg.dropout)
        self.int_conv = nn.Conv2d(cfg.shallow + cfg.middle + cfg.deep, cfg.volume, 3, padding=1)
        self.pre_final_conv = nn.Conv2d(cfg.volume, 1, 1)
        self.prior = nn.Parameter(gaussian_prior(self.output_shape))
        for conv in (self.int_conv, self.pre_final_conv):
            nn.init.kaiming_normal_(conv.weight, mode="fan_out", nonlinearity="relu")
            nn.init.zeros_(conv.bias)
        self.to(memory_format=torch.channels_last)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``x`` (B, 3, H, W) -> ``(S (B, 1, H/8, W/8), V (B, 64, H/8, W/8))``; S is positive (softplus)."""
        assert x.dim() == 4 and x.shape[1] == 3, f"expected (B, 3, H, W), got {tuple(x.shape)}"
        quarter = self.shallow(self.stem(x.contiguous(memory_format=torch.channels_last)))
        eighth = self.middle(quarter)
        deep = F.interpolate(self.deep(eighth), size=eighth.shape[2:], mode="bilinear", align_corners=False)
        taps = torch.cat([F.avg_pool2d(quarter, 2), eighth, deep], dim=1)
        volume = self.int_conv(self.dropout(taps))
        logits = self.pre_final_conv(volume)
        # softplus rather than ReLU: a rectified output can die at zero on sparse gaze maps (the trivial
        # minimum of the MLNet loss), after which no gradient reaches the network again.
        saliency = F.softplus(logits * upsample_prior(self.prior, logits.shape[2:]))
        # Callers get the default layout whatever the network computed in.
        return saliency.contiguous(), volume.contiguous()
