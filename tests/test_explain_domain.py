"""The domain-shift score: fitted on training features, calibrated on held-out ones, saved with the run."""

import numpy as np
import pytest
import torch

from drivex.errors import WeightsError
from drivex.explain.domain import domain_features, fit_domain, load_domain, texture_statistics


def gaussian(n, d=8, shift=0.0, seed=0):
    rng = np.random.default_rng(seed)
    scales = np.linspace(0.5, 3.0, d)
    return rng.normal(size=(n, d)) * scales + shift


def test_calibration_puts_the_held_out_99th_percentile_at_one():
    model = fit_domain(gaussian(4000), gaussian(2000, seed=1))
    q50, q95, q99 = model.held_out_quantiles
    assert q99 == pytest.approx(1.0) and q50 < q95 < q99
    fresh = model.score(gaussian(20000, seed=2))
    assert np.mean(fresh > 1.0) == pytest.approx(0.01, abs=0.005)  # the same distribution: 1 % above 1
    far = model.score(gaussian(500, shift=6.0, seed=3))
    assert np.median(far) > 2.0  # another distribution is far above
    # Mahalanobis: a step along a low-variance axis counts more than the same step along a wide one
    narrow, wide = np.zeros((1, 8)), np.zeros((1, 8))
    narrow[0, 0], wide[0, -1] = 2.0, 2.0
    assert model.score(narrow + model.mean)[0] > 3 * model.score(wide + model.mean)[0]


def test_save_load_round_trip_and_bad_files(tmp_path):
    model = fit_domain(gaussian(500), gaussian(200, seed=1), features="g")
    model.save(tmp_path / "domain.npz")
    loaded = load_domain(tmp_path / "domain.npz")
    x = gaussian(10, seed=4)
    np.testing.assert_allclose(loaded.score(x), model.score(x))
    assert loaded.features == "g" and loaded.fits(4) and not loaded.fits(3)
    texture = fit_domain(gaussian(500, d=30), gaussian(200, d=30, seed=1))  # the default: G's size does not matter
    texture.save(tmp_path / "texture.npz")
    loaded = load_domain(tmp_path / "texture.npz")
    assert loaded.features == "texture" and loaded.fits(64) and loaded.fits(3) and not model.fits(15)
    # a file from before the feature set was recorded holds G's features and the 17 image statistics
    legacy = {k: v for k, v in np.load(tmp_path / "domain.npz").items() if k != "features"}
    np.savez(tmp_path / "legacy.npz", **legacy)
    old = load_domain(tmp_path / "legacy.npz")
    assert old.features == "g+image" and not old.fits(4)
    np.savez(tmp_path / "future.npz", **legacy, features=np.str_("g+depth"))
    with pytest.raises(WeightsError, match="unknown domain features"):
        load_domain(tmp_path / "future.npz")
    assert load_domain(tmp_path / "missing.npz") is None
    np.savez(tmp_path / "bad.npz", mean=np.zeros(3))
    with pytest.raises(WeightsError, match="not a drivex domain model"):
        load_domain(tmp_path / "bad.npz")
    np.savez(tmp_path / "nan.npz", mean=np.zeros(2), std=np.ones(2), precision=np.full((2, 2), np.nan), scale=1.0,
             held_out_quantiles=np.ones(3), n_train=2, n_held_out=1)
    with pytest.raises(WeightsError, match="non-finite"):
        load_domain(tmp_path / "nan.npz")


def test_g_features_are_channel_means_and_maxima_and_legacy_ones_add_image_statistics():
    v = torch.zeros(2, 3, 4, 5)
    v[0, 1, 2, 3] = 10.0
    frames = np.zeros((2, 40, 64, 3), np.uint8)
    frames[0, 10:30, :] = 255  # white inside the region (rows 10-30), black padding around it
    frames[1, 10:30, ::2] = 255  # stripes: the same mean, much more texture
    g = domain_features(v, frames, (10, 30, 0, 64), "g")
    assert g.shape == (2, 6) and g[0].tolist() == [0, 0.5, 0, 0, 10, 0] and not g[1].any()
    f = domain_features(v, frames, (10, 30, 0, 64), "g+image")
    assert f.shape == (2, 6 + 17)
    assert f[0, :6].tolist() == [0, 0.5, 0, 0, 10, 0] and not f[1, :6].any()
    stats = f[:, 6:]
    assert stats[0, :3].tolist() == pytest.approx([1, 1, 1]) and stats[0, 13] == pytest.approx(0)  # flat white
    assert stats[1, :3].tolist() == pytest.approx([0.5, 0.5, 0.5], abs=0.02) and stats[1, 13] > 0.5


def test_texture_statistics_read_the_picture_s_patterns_whatever_its_brightness():
    rng = np.random.default_rng(0)
    flat = np.full((1, 40, 96, 3), 90, np.uint8)
    t = texture_statistics(flat)
    assert t.shape == (1, 30)
    np.testing.assert_allclose(t.reshape(3, 10).sum(axis=1), 1.0)  # each scale's shares sum to 1
    np.testing.assert_allclose(t.reshape(3, 10)[:, 8], 1.0)  # flat: every neighbour is as bright as the centre
    grey = rng.integers(0, 128, size=(1, 40, 96), dtype=np.uint8)
    noise = np.repeat(grey[..., None], 3, axis=-1)
    brighter = (2 * noise.astype(np.int16) + 1).astype(np.uint8)  # a strictly increasing change of brightness
    a, b = texture_statistics(noise), texture_statistics(brighter)
    np.testing.assert_allclose(a[:, :10], b[:, :10])  # full resolution: the very same patterns
    np.testing.assert_allclose(a, b, atol=0.05)  # the area-averaged scales round a little differently
    assert np.abs(a - t).sum() > 1.0 and a[0, 9] > 0.2  # noise is mostly non-uniform patterns, flat none
    # domain_features reads only the picture inside the region, not the letterbox bars around it
    padded = np.zeros((1, 60, 96, 3), np.uint8)
    padded[:, 10:50] = noise
    np.testing.assert_allclose(domain_features(None, padded, (10, 50, 0, 96)), a)
    thin = texture_statistics(np.zeros((1, 2, 20, 3), np.uint8))  # a strip: its edge repeated, still 30 shares
    assert np.isfinite(thin).all() and np.allclose(thin.reshape(3, 10).sum(axis=1), 1.0)
