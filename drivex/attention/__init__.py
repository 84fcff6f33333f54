"""DRIVE's observation model: saliency models, foveal vision, map fusion and the state vector (SPEC §3)."""

from drivex.attention.fovea import Fovea, FoveaConfig
from drivex.attention.fusion import FusionConfig, fuse, fusion_weight, minmax_normalise
from drivex.attention.saliency import (
    SALIENCY_MODELS,
    build_saliency_model,
    load_saliency_weights,
    save_saliency_weights,
    weights_fingerprint,
)
from drivex.attention.state import StateSpec, attention_state, state_dim

__all__ = [
    "SALIENCY_MODELS",
    "StateSpec",
    "Fovea",
    "FoveaConfig",
    "FusionConfig",
    "attention_state",
    "build_saliency_model",
    "fuse",
    "fusion_weight",
    "load_saliency_weights",
    "minmax_normalise",
    "save_saliency_weights",
    "state_dim",
    "weights_fingerprint",
]
