"""SIM, CC, KLD, NSS and the centre-bias map on analytic cases."""

import math

import numpy as np
import pytest

from drivex.metrics.saliency import (
    KLD_EPS,
    KLD_MINIMUM,
    cc,
    center_bias_map,
    kld,
    nss,
    resize_map,
    saliency_scores,
    sim,
    to_density,
)

PEAK = np.array([[1.0, 0.0], [0.0, 0.0]])
OTHER_PEAK = np.array([[0.0, 0.0], [0.0, 1.0]])
FLAT = np.full((2, 2), 3.0)


def test_identical_maps():
    m = np.array([[0.2, 0.8], [0.5, 0.1]])
    assert sim(m, m) == pytest.approx(1.0)
    assert cc(m, m) == pytest.approx(1.0)
    assert kld(m, m) == pytest.approx(0.0, abs=1e-12)


def test_disjoint_and_inverted_maps():
    assert sim(PEAK, OTHER_PEAK) == 0.0
    assert cc(PEAK, 1 - PEAK) == pytest.approx(-1.0)


def test_constant_maps():
    assert cc(FLAT, PEAK) == 0.0 and cc(PEAK, FLAT) == 0.0 and cc(FLAT, FLAT) == 0.0
    assert sim(FLAT, PEAK) == pytest.approx(0.25)  # uniform density vs. a point mass
    assert to_density(np.zeros((2, 2))).tolist() == [[0.25, 0.25], [0.25, 0.25]]


def test_negative_values_are_shifted_to_zero():
    assert to_density(np.array([[-1.0, 1.0]])).tolist() == [[0.0, 1.0]]


def test_kld_uses_the_ground_truth_as_reference():
    # gt is a point mass (plus 1e-6 everywhere), the prediction uniform.
    q = (PEAK + KLD_MINIMUM) / (1 + 4 * KLD_MINIMUM)
    p = np.full((2, 2), 0.25)
    expected = float(np.sum(q * np.log(KLD_EPS + q / (p + KLD_EPS))))
    assert kld(FLAT, PEAK) == pytest.approx(expected, rel=1e-12)
    assert kld(FLAT, PEAK) == pytest.approx(math.log(4), rel=1e-4)
    assert kld(PEAK, FLAT) > kld(FLAT, PEAK)  # not symmetric


def test_nss_z_scores_at_fixations():
    z_peak = 0.75 / math.sqrt(0.1875)
    assert nss(PEAK, np.array([[0, 0]])) == pytest.approx(z_peak)
    # (x, y) = (1, 0) is a zero pixel; padding rows with a negative value are ignored.
    assert nss(PEAK, np.array([[0, 0], [1, 0], [-1, -1]])) == pytest.approx((z_peak - 0.25 / math.sqrt(0.1875)) / 2)
    assert nss(FLAT, np.array([[1, 1]])) == 0.0
    assert math.isnan(nss(PEAK, np.array([[-1, -1]])))
    with pytest.raises(ValueError, match="outside"):
        nss(PEAK, np.array([[2, 0]]))


def test_center_bias_map():
    m = center_bias_map(5, 7)
    assert m.shape == (5, 7) and m[2, 3] == 1.0 and m.argmax() == 2 * 7 + 3
    assert np.allclose(m, m[::-1, ::-1])


def test_batched_means_resize_predictions_to_gt_size():
    gts = np.stack([np.kron(PEAK, np.ones((4, 4))), np.kron(OTHER_PEAK, np.ones((4, 4)))])
    preds = np.stack([PEAK, OTHER_PEAK])  # 2x2 predictions for 8x8 ground truth
    scores = saliency_scores(preds, gts)
    assert scores.n == 2 and scores.nss is None
    resized = [resize_map(p, (8, 8)) for p in preds]
    assert resized[0].shape == (8, 8)
    assert scores.sim == pytest.approx(np.mean([sim(r, g) for r, g in zip(resized, gts, strict=True)]))
    assert scores.cc == pytest.approx(np.mean([cc(r, g) for r, g in zip(resized, gts, strict=True)]))
    assert scores.cc > 0.85
    fix = np.array([[[1, 1], [-1, -1]], [[6, 6], [7, 7]]])
    with_fix = saliency_scores(preds, gts, fix)
    assert with_fix.nss > 1.0 and with_fix.to_dict()["n"] == 2
