"""Foveation: shapes, per-sample fixations, sharp at the fixation and blurred away from it, and the
fast matrix-product path equal to a slow, literal Laplacian pyramid (the reference below)."""

from __future__ import annotations

import math

import pytest
import torch
import torch.nn.functional as F

from drivex.attention.fovea import (
    AxisOperator,
    Fovea,
    FoveaConfig,
    binomial_blur,
    down_matrix,
    gaussian_weight,
    pyr_down,
    pyr_up,
    up_matrix,
)

SHAPE = (96, 128)


def reference_fovea(images: torch.Tensor, fixation_xy: torch.Tensor, config: FoveaConfig) -> torch.Tensor:
    """DRIVE's TorchFovea with kornia 0.9.2's PyrDown/PyrUp, written out literally, one sample at a time.

    5x5 binomial kernel as a conv2d on the reflect-padded image; bilinear resampling by 2 with
    align_corners=False; nearest fix-up of odd sizes; the Gaussian made at ``factor`` x the image
    and cropped around the fixation at every level.
    """
    def blur(x):
        k = torch.tensor([1.0, 4.0, 6.0, 4.0, 1.0], dtype=x.dtype)
        kernel = (torch.outer(k, k) / 256.0).expand(x.shape[1], 1, 5, 5)
        return F.conv2d(F.pad(x, (2, 2, 2, 2), mode="reflect"), kernel, groups=x.shape[1])

    def down(x):
        return F.interpolate(blur(x), size=(x.shape[-2] // 2, x.shape[-1] // 2), mode="bilinear",
                             align_corners=False)

    def up(x, size):
        y = blur(F.interpolate(x, size=(2 * x.shape[-2], 2 * x.shape[-1]), mode="bilinear", align_corners=False))
        return y if tuple(y.shape[-2:]) == size else F.interpolate(y, size=size, mode="nearest")

    height, width = images.shape[-2:]
    sigma = config.sigma if config.sigma is not None else min(height, width) / 6.0
    weight = gaussian_weight(int(math.floor(config.factor * height)), int(math.floor(config.factor * width)),
                             sigma)[None, None]
    weights = []
    for _ in range(config.levels):
        weights.append(weight[0, 0])
        weight = down(weight)
    out = []
    for image, (fx, fy) in zip(images, fixation_xy.tolist(), strict=True):
        fx, fy = min(max(fx, 0.0), width - 1.0), min(max(fy, 0.0), height - 1.0)
        levels, current = [], image[None]
        for _ in range(config.levels):
            levels.append(current)
            current = down(current)
        residual = up(current, tuple(levels[-1].shape[-2:]))
        fovea = None
        for level in range(config.levels - 1, -1, -1):
            g = levels[level]
            size = tuple(g.shape[-2:])
            below = levels[level + 1] if level + 1 < config.levels else current
            band = g - up(below, size)
            kh, kw = weights[level].shape
            x0 = min(max(int(kw / 2.0 - fx / 2.0**level), 0), kw - size[1])
            y0 = min(max(int(kh / 2.0 - fy / 2.0**level), 0), kh - size[0])
            crop = weights[level][y0:y0 + size[0], x0:x0 + size[1]]
            fovea = (residual if fovea is None else up(fovea, size)) + band * crop
        out.append(fovea[0])
    return torch.stack(out)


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


@pytest.mark.parametrize("shape, levels", [((240, 320), 5), ((97, 131), 5), ((64, 90), 4), ((50, 67), 3),
                                           ((33, 47), 1)])
def test_fast_path_equals_reference(shape, levels):
    torch.manual_seed(sum(shape))
    config = FoveaConfig(levels=levels)
    fovea = Fovea(shape, config)
    x = torch.randn(3, 3, *shape)
    # in the image, on its corners and outside it (clamped)
    fix = torch.tensor([[shape[1] * 0.3, shape[0] * 0.6], [0.0, shape[0] - 1.0], [-20.0, shape[0] * 2.0]])
    torch.testing.assert_close(fovea(x, fix), reference_fovea(x, fix, config), rtol=0, atol=1e-5)


def test_cached_pyramid_serves_many_fixations():
    torch.manual_seed(2)
    fovea = Fovea(SHAPE)
    x = torch.randn(2, 3, *SHAPE)
    pyramid = fovea.pyramid(x)
    for fix in (torch.tensor([[5.0, 9.0], [60.0, 40.0]]), torch.tensor([[120.0, 90.0], [30.0, 70.0]])):
        torch.testing.assert_close(fovea.recombine(pyramid, fix), fovea(x, fix), rtol=0, atol=0)
        torch.testing.assert_close(fovea.recombine(pyramid, fix), reference_fovea(x, fix, fovea.config),
                                   rtol=0, atol=1e-5)


def test_laplacian_pyramid_is_image_minus_up_projection():
    torch.manual_seed(3)
    fovea = Fovea((97, 131))
    x = torch.randn(2, 3, 97, 131)
    bands, residual = fovea.laplacian_pyramid(x)
    assert [tuple(b.shape[-2:]) for b in bands] == fovea.level_shapes[:-1]
    current = x
    for band in bands[:-1]:
        down = pyr_down(current)
        torch.testing.assert_close(band, current - F.interpolate(pyr_up(down), size=current.shape[-2:]),
                                   rtol=0, atol=1e-5)
        current = down
    torch.testing.assert_close(bands[-1] + residual, current, rtol=0, atol=1e-5)


@pytest.mark.parametrize("n", [240, 97, 64, 15])
def test_axis_matrices_are_the_pyramid_operators(n):
    torch.manual_seed(n)
    x = torch.randn(2, 3, n, n + 3)
    d_h, d_w = down_matrix(n), down_matrix(n + 3)
    torch.testing.assert_close(d_h @ x @ d_w.T, pyr_down(x), rtol=0, atol=1e-5)
    u_h, u_w = up_matrix(n // 2, n), up_matrix((n + 3) // 2, n + 3)
    small = torch.randn(2, 3, n // 2, (n + 3) // 2)
    expected = F.interpolate(pyr_up(small), size=(n, n + 3), mode="nearest")
    torch.testing.assert_close(u_h @ small @ u_w.T, expected, rtol=0, atol=1e-5)


@pytest.mark.parametrize("matrix, block", [(down_matrix(240), 16), (up_matrix(160, 320), 32),
                                           (down_matrix(97), 8), (up_matrix(7, 15), 4)])
def test_axis_operator_blocks_equal_the_dense_product(matrix, block):
    torch.manual_seed(0)
    op = AxisOperator(matrix, block)
    x = torch.randn(matrix.shape[1], 37)
    for view in (x, x.T.contiguous().T):  # row-major and column-major inputs
        torch.testing.assert_close(op.rows(view), matrix @ view, rtol=0, atol=1e-5)
        torch.testing.assert_close(op.cols(view.T), view.T @ matrix.T, rtol=0, atol=1e-5)
    if matrix.shape == (120, 240):
        assert op.banded  # the finest levels must take the block path


def test_gradients_flow_and_match_reference():
    torch.manual_seed(4)
    config = FoveaConfig(levels=3)
    fovea = Fovea((48, 64), config)
    fix = torch.tensor([[20.0, 10.0], [50.0, 40.0]])
    x = torch.randn(2, 3, 48, 64, requires_grad=True)
    (grad,) = torch.autograd.grad(fovea(x, fix).square().sum(), x)
    (expected,) = torch.autograd.grad(reference_fovea(x, fix, config).square().sum(), x)
    torch.testing.assert_close(grad, expected, rtol=0, atol=1e-5)
