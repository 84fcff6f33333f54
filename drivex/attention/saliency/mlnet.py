"""MLNet on VGG-16 (Cornia et al. 2016), the saliency model of DRIVE.

The layout and parameter names follow DRIVE's ``src/saliency/mlnet.py`` so that its released
``mlnet_25.pth`` loads unchanged: ``prior``, ``features.N.*`` (VGG-16 ``features`` without its last
max-pool), ``int_conv.*`` and ``pre_final_conv.*``.
"""

from __future__ import annotations

import torch
from torch import nn

from drivex.attention.saliency.prior import output_shape_for, prior_shape, upsample_prior

#: VGG-16 ``features`` configuration: conv output channels, "M" for a 2x2 max-pool.
_VGG16 = (64, 64, "M", 128, 128, "M", 256, 256, 256, "M", 512, 512, 512, "M", 512, 512, 512)

#: Indices in ``features`` whose outputs are concatenated: pool3 (1/8, 256 ch), the modified pool4
#: (still 1/8, 512 ch) and relu5_3 (1/8, 512 ch).
_TAPS = (16, 23, 29)

#: pool4 becomes a 5x5 stride-1 pool so that conv4 and conv5 stay at 1/8 resolution.
_POOL4 = 23


def vgg16_features() -> nn.ModuleList:
    """VGG-16 ``features`` (indices as torchvision numbers them) without the final max-pool."""
    layers: list[nn.Module] = []
    in_ch = 3
    for item in _VGG16:
        if item == "M":
            layers.append(nn.MaxPool2d(kernel_size=2, stride=2))
        else:
            layers += [nn.Conv2d(in_ch, item, kernel_size=3, padding=1), nn.ReLU(inplace=True)]
            in_ch = item
    layers[_POOL4] = nn.MaxPool2d(kernel_size=5, stride=1, padding=2)
    return nn.ModuleList(layers)


class MLNet(nn.Module):
    """Multi-level saliency network on VGG-16, DRIVE's observation model G.

    ``forward(x)`` maps a normalised frame ``x`` (B, 3, H, W) to the saliency map
    ``S`` (B, 1, H/8, W/8) and the feature volume ``V`` (B, 64, H/8, W/8).
    """

    name = "mlnet"
    stride = 8
    #: A torchvision VGG-16 state dict can fill these parameters alone (see ``load_saliency_weights``).
    backbone_prefix = "features."

    def __init__(self, input_shape: tuple[int, int] = (480, 640)):
        super().__init__()
        self.input_shape = (int(input_shape[0]), int(input_shape[1]))
        self.output_shape = output_shape_for(self.input_shape, self.stride)
        self.features = vgg16_features()
        self.fddropout = nn.Dropout2d(p=0.5)
        self.int_conv = nn.Conv2d(256 + 512 + 512, 64, kernel_size=3, padding=1)
        self.pre_final_conv = nn.Conv2d(64, 1, kernel_size=1)
        # DRIVE starts its prior at ones; a trained checkpoint replaces it.
        self.prior = nn.Parameter(torch.ones(prior_shape(self.output_shape)))
        self._init_head()

    def _init_head(self) -> None:
        for conv in (self.int_conv, self.pre_final_conv):
            nn.init.kaiming_normal_(conv.weight, mode="fan_out", nonlinearity="relu")
            nn.init.zeros_(conv.bias)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``x`` (B, 3, H, W) -> ``(S (B, 1, H/8, W/8), V (B, 64, H/8, W/8))``; S is rectified (>= 0)."""
        assert x.dim() == 4 and x.shape[1] == 3, f"expected (B, 3, H, W), got {tuple(x.shape)}"
        taps = []
        for i, layer in enumerate(self.features):
            x = layer(x)
            if i in _TAPS:
                taps.append(x)
        volume = self.int_conv(self.fddropout(torch.cat(taps, dim=1)))
        logits = self.pre_final_conv(volume)
        saliency = torch.relu(logits * upsample_prior(self.prior, logits.shape[2:]))
        return saliency, volume
