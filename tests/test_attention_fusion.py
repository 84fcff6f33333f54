"""Min-max normalisation, static/dynamic fusion, the state vector and the composed AttentionObserver."""

from __future__ import annotations

import pytest
import torch

from drivex.attention import (
    FusionConfig,
    attention_state,
    build_saliency_model,
    fuse,
    fusion_weight,
    minmax_normalise,
    state_dim,
)
from drivex.env.observer import AttentionObserver


def test_minmax_per_image():
    s = torch.tensor([[0.0, 2.0], [4.0, 1.0]]).view(1, 1, 2, 2)
    s = torch.cat([s, 10 * s + 3, torch.full_like(s, 7.0)])
    out = minmax_normalise(s)
    assert out[0].max() == pytest.approx(1.0, abs=1e-6) and out[0].min() == 0
    torch.testing.assert_close(out[1], out[0])
    assert torch.equal(out[2], torch.zeros_like(out[2]))  # a constant map is all zeros, not NaN


def test_static_and_dynamic_weights():
    prev = torch.tensor([0.1, 0.5, 0.9])
    torch.testing.assert_close(fusion_weight(FusionConfig(mode="static"), prev), torch.full((3,), 0.97))
    torch.testing.assert_close(fusion_weight(FusionConfig(), prev), torch.tensor([0.1, 0.5, 0.5]))
    torch.testing.assert_close(fusion_weight(FusionConfig(margin=0.3), prev), torch.tensor([0.1, 0.3, 0.3]))


def test_config_is_validated():
    with pytest.raises(ValueError, match="unknown fusion mode"):
        FusionConfig(mode="max")
    with pytest.raises(ValueError):
        FusionConfig(rho=1.5)


def test_fuse_per_sample():
    bu = torch.zeros(2, 1, 2, 2)
    td = torch.ones(2, 1, 2, 2)
    out = fuse(bu, td, torch.tensor([0.25, 1.0]))
    assert torch.allclose(out[0], torch.full((1, 2, 2), 0.25)) and torch.allclose(out[1], td[1])
    assert torch.allclose(fuse(bu, td, 0.5), torch.full_like(bu, 0.5))


def test_state_halves_are_unit_norm_max_and_mean():
    torch.manual_seed(0)
    s = torch.rand(3, 1, 4, 5)
    v = torch.randn(3, 64, 4, 5)
    state = attention_state(s, v)
    assert state.shape == (3, state_dim()) == (3, 128)
    torch.testing.assert_close(state[:, :64].norm(dim=1), torch.ones(3))
    torch.testing.assert_close(state[:, 64:].norm(dim=1), torch.ones(3))
    gated = (s * v)[0]
    expected_peak = gated.amax(dim=(1, 2)) / gated.amax(dim=(1, 2)).norm()
    torch.testing.assert_close(state[0, :64], expected_peak)


def test_state_rejects_mismatched_maps():
    with pytest.raises(AssertionError):
        attention_state(torch.rand(1, 1, 4, 5), torch.rand(1, 64, 5, 4))


def test_observer_with_and_without_fixation():
    torch.manual_seed(0)
    observer = AttentionObserver(build_saliency_model("lite", (96, 128)), (96, 128))
    frames = torch.randn(2, 3, 96, 128)
    bottom_up = observer.bottom_up(frames)
    first = observer.observe(bottom_up, None, None)
    assert torch.equal(first.top_down, first.bottom_up) and torch.equal(first.fused, first.bottom_up)
    assert first.state.shape == (2, 128) and first.fusion_weight.eq(0).all()
    top_down = observer.top_down(frames, torch.tensor([[10.0, 10.0], [64.0, 48.0]]))
    later = observer.observe(bottom_up, top_down, torch.tensor([0.0, 0.8]))
    torch.testing.assert_close(later.fusion_weight, torch.tensor([0.0, 0.5]))
    torch.testing.assert_close(later.fused[0], later.bottom_up[0])  # weight 0: bottom-up only
    torch.testing.assert_close(later.fused[1], 0.5 * later.bottom_up[1] + 0.5 * later.top_down[1])
    torch.testing.assert_close(later.state, attention_state(later.fused, bottom_up.volume))
    assert not observer.model.training and not any(p.requires_grad for p in observer.model.parameters())
