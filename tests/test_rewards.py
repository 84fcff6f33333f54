"""Rewards (SPEC §5) on hand-computed cases."""

import math

import pytest
import torch

from drivex.rewards import (
    RewardConfig,
    anticipation_reward,
    earliness_weight,
    fixation_reward,
    has_fixation,
    step_reward,
    xnor,
)

DRIVE = RewardConfig(lambda_fn=0.0, lambda_fp=0.0)


def t(*values):
    return torch.tensor(values, dtype=torch.float32)


def test_earliness_weight_is_one_at_start_and_zero_at_accident():
    w = earliness_weight(t(0.0, 3.0, 5.0), t(3.0, 3.0, 3.0))
    assert w.tolist() == pytest.approx([1.0, 0.0, 0.0])


def test_earliness_weight_midway_matches_formula():
    w = earliness_weight(t(1.0), t(3.0))
    assert w.item() == pytest.approx((math.exp(2.0) - 1) / (math.exp(3.0) - 1), rel=1e-6)


def test_earliness_weight_zero_when_toa_is_zero_or_negative():
    # t_a = 0 would be 0/0: defined as 0 (nothing left to anticipate); t_a < 0: non-accident clip
    w = earliness_weight(t(0.0, 1.0, 0.0), t(0.0, 0.0, -1 / 30))
    assert torch.isfinite(w).all()
    assert w.tolist() == [0.0, 0.0, 0.0]


def test_xnor_truth_table():
    pred = torch.tensor([0, 0, 1, 1])
    label = torch.tensor([0, 1, 0, 1])
    assert xnor(pred, label).tolist() == [1.0, 0.0, 0.0, 1.0]


def test_anticipation_reward_drive_mode():
    # accident clips at t=0 (w=1): correct earns 1, wrong 0; negative clips earn 0 in drive mode
    score = t(0.9, 0.2, 0.9, 0.2)
    y = t(1, 1, 0, 0)
    toa = t(3.0, 3.0, -1 / 30, -1 / 30)
    r = anticipation_reward(score, t(0, 0, 0, 0), toa, y, DRIVE)
    assert r.tolist() == pytest.approx([1.0, 0.0, 0.0, 0.0])


def test_threshold_is_strict():
    r = anticipation_reward(t(0.5), t(0.0), t(3.0), t(1), DRIVE)
    assert r.item() == 0.0


def test_negative_weight_one():
    cfg = RewardConfig(negative_weight="one", lambda_fn=0.0)
    r = anticipation_reward(t(0.2, 0.9), t(1.0, 1.0), t(-0.2, -0.2), t(0, 0), cfg)
    assert r.tolist() == pytest.approx([1.0, 0.0])


def test_false_negative_penalty_only_on_false_negatives():
    cfg = RewardConfig(lambda_fn=2.0, lambda_fp=0.0)
    score = t(0.2, 0.9, 0.9, 0.2)  # FN, TP, FP, TN
    y = t(1, 1, 0, 0)
    toa = t(3.0, 3.0, -1.0, -1.0)
    time = t(3.0, 3.0, 0.0, 0.0)  # at the accident: w = 0, so only the penalty remains
    r = anticipation_reward(score, time, toa, y, cfg)
    assert r.tolist() == pytest.approx([-2.0 * 0.8, 0.0, 0.0, 0.0])


def test_false_positive_penalty():
    cfg = RewardConfig(lambda_fn=0.0, lambda_fp=0.5)
    r = anticipation_reward(t(0.9, 0.2, 0.2), t(0, 0, 0), t(-1.0, -1.0, 3.0), t(0, 0, 1), cfg)
    assert r.tolist() == pytest.approx([-0.45, 0.0, 0.0])


def test_fixation_reward_masked_without_ground_truth():
    pred = torch.tensor([[0.5, 0.5], [0.5, 0.5], [0.5, 0.5], [0.5, 0.5]])
    true = torch.tensor([[0.5, 0.5], [0.6, 0.5], [0.0, 0.0], [0.3, 0.0]])
    r = fixation_reward(pred, true, eta=10.0)
    assert r.tolist() == pytest.approx([1.0, math.exp(-10 * 0.01), 0.0, 0.0], rel=1e-6)
    assert has_fixation(true).tolist() == [True, True, False, False]


def test_step_reward_total_is_sum():
    reward = step_reward(t(0.9), torch.tensor([[0.5, 0.5]]), t(0.0), t(3.0), t(1),
                         torch.tensor([[0.5, 0.5]]), DRIVE)
    assert reward.anticipation.item() == pytest.approx(1.0)
    assert reward.fixation.item() == pytest.approx(1.0)
    assert reward.total.item() == pytest.approx(2.0)
    off = step_reward(t(0.9), torch.tensor([[0.5, 0.5]]), t(0.0), t(3.0), t(1),
                      torch.tensor([[0.5, 0.5]]), RewardConfig(lambda_fn=0.0, use_fixation_reward=False))
    assert off.total.item() == pytest.approx(1.0)


def test_unknown_negative_weight_rejected():
    with pytest.raises(ValueError):
        RewardConfig(negative_weight="ones")
