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


def lite_backbone(cfg: LiteConfig, in_ch: int = 3) -> dict[str, nn.Module]:
    """The lite backbone's levels by name (``stem`` 1/2, ``shallow`` 1/4, ``middle`` 1/8, ``deep`` 1/16), for a
    network that reads ``in_ch`` input channels; :func:`lite_taps` runs them."""
    return {"stem": conv_bn_relu(in_ch, cfg.stem, stride=2),
            "shallow": nn.Sequential(SeparableBlock(cfg.stem, cfg.shallow, stride=2),
                                     SeparableBlock(cfg.shallow, cfg.shallow)),
            "middle": nn.Sequential(SeparableBlock(cfg.shallow, cfg.middle, stride=2),
                                    SeparableBlock(cfg.middle, cfg.middle), SeparableBlock(cfg.middle, cfg.middle)),
            "deep": nn.Sequential(SeparableBlock(cfg.middle, cfg.deep, stride=2),
                                  SeparableBlock(cfg.deep, cfg.deep), SeparableBlock(cfg.deep, cfg.deep))}


def taps_channels(cfg: LiteConfig) -> int:
    """Channels of :func:`lite_taps`' output."""
    return cfg.shallow + cfg.middle + cfg.deep


def lite_taps(net: nn.Module, x: torch.Tensor, stride: int = 8) -> torch.Tensor:
    """The levels of :func:`lite_backbone` held by ``net`` on ``x`` (B, C, H, W), concatenated at 1/``stride``
    (B, shallow + middle + deep, H/stride, W/stride). At 1/8 (G's grid): the 1/4 level pooled, the 1/8 level and
    the 1/16 level brought back to 1/8; at 1/4: the 1/4 level and the coarser two brought up to it."""
    if stride not in TAP_STRIDES:
        raise ValueError(f"taps are at a stride of {' or '.join(map(str, TAP_STRIDES))}, not {stride}")
    quarter = net.shallow(net.stem(x.contiguous(memory_format=torch.channels_last)))
    eighth = net.middle(quarter)
    if stride == 8:
        deep = F.interpolate(net.deep(eighth), size=eighth.shape[2:], mode="bilinear", align_corners=False)
        return torch.cat([F.avg_pool2d(quarter, 2), eighth, deep], dim=1)
    size = quarter.shape[2:]
    up = [F.interpolate(level, size=size, mode="bilinear", align_corners=False) for level in (eighth, net.deep(eighth))]
    return torch.cat([quarter, *up], dim=1)


#: The resolutions :func:`lite_taps` can gather the levels at.
TAP_STRIDES = (4, 8)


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
        for name, level in lite_backbone(cfg).items():  # stem, shallow, middle, deep (wide context)
            setattr(self, name, level)
        self.dropout = nn.Dropout2d(p=cfg.dropout)
        self.int_conv = nn.Conv2d(taps_channels(cfg), cfg.volume, 3, padding=1)
        self.pre_final_conv = nn.Conv2d(cfg.volume, 1, 1)
        self.prior = nn.Parameter(gaussian_prior(self.output_shape))
        for conv in (self.int_conv, self.pre_final_conv):
            nn.init.kaiming_normal_(conv.weight, mode="fan_out", nonlinearity="relu")
            nn.init.zeros_(conv.bias)
        self.to(memory_format=torch.channels_last)
        # the prior's two numbers are no image: channels_last gives them strides (2, 1, 2, 1) that their gradient
        # (contiguous) does not share, which DistributedDataParallel warns about at every torchrun start
        self.prior.data = self.prior.data.clone(memory_format=torch.contiguous_format)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``x`` (B, 3, H, W) -> ``(S (B, 1, H/8, W/8), V (B, 64, H/8, W/8))``; S is positive (softplus)."""
        assert x.dim() == 4 and x.shape[1] == 3, f"expected (B, 3, H, W), got {tuple(x.shape)}"
        volume = self.int_conv(self.dropout(lite_taps(self, x)))
        logits = self.pre_final_conv(volume)
        # softplus rather than ReLU: a rectified output can die at zero on sparse gaze maps (the trivial
        # minimum of the MLNet loss), after which no gradient reaches the network again.
        saliency = F.softplus(logits * upsample_prior(self.prior, logits.shape[2:]))
        # Callers get the default layout whatever the network computed in.
        return saliency.contiguous(), volume.contiguous()
