"""The learned centre prior that MLNet-style models multiply their saliency logits with.

The prior lives at a tenth of the output resolution and is upsampled bilinearly with
``align_corners=True``, which is what DRIVE's ``nn.UpsamplingBilinear2d(scale_factor=10)`` does.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

#: The prior is this many times coarser than the saliency map (DRIVE: 60x80 map, 6x8 prior).
PRIOR_SCALE = 10


def prior_shape(output_shape: tuple[int, int]) -> tuple[int, int, int, int]:
    """Shape ``(1, 1, h, w)`` of the prior for a saliency map of ``output_shape`` (at least 1x1)."""
    h, w = output_shape
    return (1, 1, max(1, h // PRIOR_SCALE), max(1, w // PRIOR_SCALE))


def gaussian_prior(output_shape: tuple[int, int], sigma_frac: float = 0.3) -> torch.Tensor:
    """A centred Gaussian in ``[0, 1]`` of shape ``(1, 1, h, w)``, sigma a fraction of each side.

    Used to initialise learnable priors: driver attention is centre-biased, so starting from a
    Gaussian rather than a constant gives an untrained model a sensible map.
    """
    _, _, h, w = prior_shape(output_shape)
    ys = (torch.arange(h, dtype=torch.float32) + 0.5) / h - 0.5
    xs = (torch.arange(w, dtype=torch.float32) + 0.5) / w - 0.5
    d2 = ys[:, None] ** 2 + xs[None, :] ** 2
    g = torch.exp(-d2 / (2 * sigma_frac**2))
    return (g / g.max()).reshape(1, 1, h, w)


def upsample_prior(prior: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """Upsample ``prior`` (1, 1, h, w) to ``size`` (1, 1, H, W), corners aligned as in DRIVE."""
    assert prior.dim() == 4 and prior.shape[:2] == (1, 1), prior.shape
    if tuple(prior.shape[2:]) == tuple(size):
        return prior
    return F.interpolate(prior, size=size, mode="bilinear", align_corners=True)


def output_shape_for(input_shape: tuple[int, int], stride: int = 8) -> tuple[int, int]:
    """Saliency-map size for ``input_shape`` (H, W): the input divided by the model's ``stride``."""
    h, w = input_shape
    if h % stride or w % stride:
        raise ValueError(f"input shape {h}x{w} must be divisible by {stride}")
    return (h // stride, w // stride)


__all__ = ["PRIOR_SCALE", "gaussian_prior", "output_shape_for", "prior_shape", "upsample_prior"]
