"""Saliency models G: frame (B, 3, H, W) -> (map S (B, 1, H/8, W/8), features V (B, 64, H/8, W/8)).

Models are chosen by name through :data:`SALIENCY_MODELS`; every model class has ``name``,
``input_shape`` (its default is the constructor default) and ``output_shape``.
"""

from __future__ import annotations

import inspect

from torch import nn

from drivex.attention.saliency.lite import LiteConfig, LiteSaliency
from drivex.attention.saliency.mlnet import MLNet
from drivex.attention.saliency.weights import load_saliency_weights, save_saliency_weights, weights_fingerprint
from drivex.errors import DrivexError

SALIENCY_MODELS: dict[str, type[nn.Module]] = {"mlnet": MLNet, "lite": LiteSaliency}


def default_input_shape(name: str) -> tuple[int, int]:
    """The input (H, W) a model is built for when none is given (mlnet 480x640, lite 240x320)."""
    cls = _model_class(name)
    return tuple(inspect.signature(cls.__init__).parameters["input_shape"].default)


def _model_class(name: str) -> type[nn.Module]:
    if name not in SALIENCY_MODELS:
        raise DrivexError(f"unknown saliency model {name!r} (choose from {', '.join(sorted(SALIENCY_MODELS))})")
    return SALIENCY_MODELS[name]


def build_saliency_model(name: str, input_shape: tuple[int, int] | None = None) -> nn.Module:
    """A fresh model by registry name, for ``input_shape`` (H, W; divisible by 8) or its default."""
    cls = _model_class(name)
    shape = tuple(input_shape) if input_shape is not None else default_input_shape(name)
    if len(shape) != 2 or any(int(s) != s or s <= 0 or s % 8 for s in shape):
        raise DrivexError(f"saliency input shape must be two positive multiples of 8, got {shape}")
    return cls(input_shape=(int(shape[0]), int(shape[1])))


__all__ = [
    "SALIENCY_MODELS",
    "LiteConfig",
    "LiteSaliency",
    "MLNet",
    "build_saliency_model",
    "default_input_shape",
    "load_saliency_weights",
    "save_saliency_weights",
    "weights_fingerprint",
]
