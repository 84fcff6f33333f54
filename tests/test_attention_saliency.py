"""Saliency models: shapes at the boundary, registry, FLOP budget of `lite`, the flop counter."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from drivex.attention.flops import count_flops, count_gflops
from drivex.attention.saliency import SALIENCY_MODELS, build_saliency_model, default_input_shape
from drivex.errors import DrivexError


@pytest.mark.parametrize("name,shape", [("lite", (240, 320)), ("lite", (96, 160)), ("mlnet", (80, 160))])
def test_outputs_at_one_eighth(name, shape):
    model = build_saliency_model(name, shape).eval()
    with torch.no_grad():
        s, v = model(torch.randn(2, 3, *shape))
    h, w = shape[0] // 8, shape[1] // 8
    assert s.shape == (2, 1, h, w) and v.shape == (2, 64, h, w)
    assert (s >= 0).all()
    assert model.output_shape == (h, w)


def test_default_inputs_and_prior_shapes():
    assert default_input_shape("mlnet") == (480, 640)
    assert default_input_shape("lite") == (240, 320)
    assert build_saliency_model("mlnet").prior.shape == (1, 1, 6, 8)
    assert build_saliency_model("lite").prior.shape == (1, 1, 3, 4)
    # an input too small for a 10x coarser prior still gets a 1x1 prior
    assert build_saliency_model("lite", (40, 64)).prior.shape == (1, 1, 1, 1)


def test_lite_prior_starts_as_centred_gaussian():
    prior = build_saliency_model("lite", (480, 640)).prior[0, 0]
    assert prior.requires_grad
    peak = divmod(int(prior.argmax()), prior.shape[1])
    assert peak in {(2, 3), (2, 4), (3, 3), (3, 4)}
    assert prior[0, 0] < prior.max()


def test_registry_rejects_unknown_names_and_bad_shapes():
    assert set(SALIENCY_MODELS) == {"mlnet", "lite"}
    with pytest.raises(DrivexError, match="unknown saliency model 'vgg'"):
        build_saliency_model("vgg")
    with pytest.raises(DrivexError, match="multiples of 8"):
        build_saliency_model("lite", (100, 160))


def test_lite_needs_at_most_an_eighth_of_mlnet_flops():
    shape = (160, 240)
    lite = count_gflops(build_saliency_model("lite", shape), shape)
    mlnet = count_gflops(build_saliency_model("mlnet", shape), shape)
    assert lite * 8 <= mlnet
    assert lite > 0


def test_flop_counter_on_known_layers():
    net = nn.Sequential(nn.Conv2d(3, 8, 3, padding=1), nn.Conv2d(8, 8, 3, padding=1, groups=8),
                        nn.Flatten(), nn.Linear(8 * 4 * 4, 10))
    flops = count_flops(net, torch.zeros(2, 3, 4, 4))
    conv = 2 * (2 * 8 * 16) * 3 * 9
    depthwise = 2 * (2 * 8 * 16) * 1 * 9
    linear = 2 * (2 * 10) * 128
    assert flops == conv + depthwise + linear
    net.train()
    count_flops(net, torch.zeros(1, 3, 4, 4))
    assert net.training
