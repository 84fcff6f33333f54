"""Foveation: shapes, per-sample fixations, sharp at the fixation and blurred away from it."""

from __future__ import annotations

import pytest
import torch

from drivex.attention.fovea import Fovea, FoveaConfig, binomial_blur, pyr_down, pyr_up

SHAPE = (96, 128)


def test_pyramid_operators_match_kornia_shapes_and_constants():
    x = torch.full((1, 2, 15, 20), 3.0)
    assert pyr_down(x).shape == (1, 2, 7, 10)
    assert pyr_up(x).shape == (1, 2, 30, 40)
    torch.testing.assert_close(binomial_blur(x), x)  # the kernel sums to one
    # reflect border: a ramp is kept exactly in the interior
    ramp = torch.arange(10.0).repeat(1, 1, 10, 1)
    torch.testing.assert_close(binomial_blur(ramp)[..., 2:-2], ramp[..., 2:-2])


def test_default_sigma_is_a_sixth_of_the_short_side():
    assert Fovea((480, 640)).sigma == 80.0
    assert Fovea(SHAPE, FoveaConfig(sigma=10.0)).sigma == 10.0


def test_constant_image_is_unchanged():
    fovea = Fovea(SHAPE)
    x = torch.full((2, 3, *SHAPE), 0.25)
    torch.testing.assert_close(fovea(x, torch.tensor([[10.0, 20.0], [100.0, 50.0]])), x)


def test_batched_fixations_equal_one_by_one():
    torch.manual_seed(0)
    fovea = Fovea(SHAPE)
    x = torch.randn(3, 3, *SHAPE)
    fix = torch.tensor([[5.0, 90.0], [64.0, 48.0], [127.0, 0.0]])
    batched = fovea(x, fix)
    for i in range(3):
        torch.testing.assert_close(batched[i:i + 1], fovea(x[i:i + 1], fix[i:i + 1]))


def test_sharp_at_fixation_blurred_far_away():
    torch.manual_seed(1)
    fovea = Fovea(SHAPE)
    x = torch.randn(1, 3, *SHAPE)
    y = fovea(x, torch.tensor([[32.0, 48.0]]))
    err = (y - x).abs().mean(dim=1)[0]
    near = err[40:56, 24:40].mean()
    far = err[:, 100:].mean()
    assert near < 0.1 * far
    assert y.shape == x.shape


def test_fixation_outside_image_is_clamped():
    fovea = Fovea(SHAPE)
    x = torch.randn(2, 3, *SHAPE)
    out = fovea(x, torch.tensor([[-50.0, 500.0], [127.0, 95.0]]))
    torch.testing.assert_close(out[:1], fovea(x[:1], torch.tensor([[0.0, 95.0]])))


def test_weights_are_non_persistent_buffers():
    fovea = Fovea(SHAPE)
    assert fovea.state_dict() == {}
    names = {n for n, _ in fovea.named_buffers()}
    assert names == {f"weight_{i}" for i in range(5)}


def test_too_small_image_is_rejected():
    with pytest.raises(ValueError, match="too small"):
        Fovea((16, 16))
