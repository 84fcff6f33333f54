"""Counting the floating-point operations of a forward pass with forward hooks.

Only convolutions and linear layers are counted (they are >99% of the cost of the saliency
models); one multiply-add counts as 2 FLOPs, biases are ignored.
"""

from __future__ import annotations

import torch
from torch import nn


def _conv_flops(module: nn.Conv2d, output: torch.Tensor) -> int:
    kh, kw = module.kernel_size
    return 2 * output.numel() * (module.in_channels // module.groups) * kh * kw


def _linear_flops(module: nn.Linear, output: torch.Tensor) -> int:
    return 2 * output.numel() * module.in_features


_COUNTERS = {nn.Conv2d: _conv_flops, nn.Linear: _linear_flops}


@torch.no_grad()
def count_flops(model: nn.Module, inputs: torch.Tensor) -> int:
    """FLOPs of ``model(inputs)`` over the whole batch, counting conv and linear layers."""
    total = 0
    handles = []

    def hook(module: nn.Module, _args: tuple, output: torch.Tensor) -> None:
        nonlocal total
        total += _COUNTERS[type(module)](module, output)

    for module in model.modules():
        if type(module) in _COUNTERS:
            handles.append(module.register_forward_hook(hook))
    was_training = model.training
    try:
        model.eval()
        model(inputs)
    finally:
        model.train(was_training)
        for handle in handles:
            handle.remove()
    return total


def count_gflops(model: nn.Module, input_shape: tuple[int, int], batch: int = 1) -> float:
    """GFLOPs of one forward pass of ``batch`` frames of ``input_shape`` (H, W), on zeros."""
    device = next(model.parameters()).device
    return count_flops(model, torch.zeros(batch, 3, *input_shape, device=device)) / 1e9
