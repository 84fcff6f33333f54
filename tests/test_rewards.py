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
    step_labels,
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


# ---------------------------------------------------------------- drivex's anticipation horizon
THESIS = RewardConfig(negative_weight="one", lambda_fn=1.0, lambda_fp=0.0)


def horizon(h, **kw):
    return RewardConfig(**{"negative_weight": "one", "lambda_fn": 1.0, "lambda_fp": 0.0, **kw, "horizon_s": h})


def test_horizon_scores_early_accident_steps_as_normal_ones():
    # accident at 4 s, horizon 1.5 s: at t = 0 and t = 2 the accident is more than 1.5 s ahead
    toa, y = t(4.0, 4.0, 4.0, 4.0), t(1, 1, 1, 1)
    score, time = t(0.2, 0.9, 0.2, 0.9), t(0.0, 0.0, 2.0, 2.0)
    r = anticipation_reward(score, time, toa, y, horizon(1.5))
    # quiet earns the normal clips' weight (1 with "one"); an alarm earns nothing and no FN penalty
    assert r.tolist() == pytest.approx([1.0, 0.0, 1.0, 0.0])
    # without a horizon the same steps reward the alarm (weight largest at t = 0) and punish quiet
    r0 = anticipation_reward(score, time, toa, y, THESIS)
    assert r0[1].item() == pytest.approx(1.0) and r0[0].item() == pytest.approx(-0.8)
    # with DRIVE's zero weight for normal clips, the early steps earn 0 when quiet too
    r_drive = anticipation_reward(score, time, toa, y, horizon(1.5, negative_weight="drive"))
    assert r_drive.tolist() == pytest.approx([0.0, 0.0, 0.0, 0.0])
    # a false-positive penalty applies to them as to a normal clip's alarm
    r_fp = anticipation_reward(t(0.9), t(0.0), t(4.0), t(1), horizon(1.5, lambda_fp=1.0))
    assert r_fp.item() == pytest.approx(-0.9)


def test_horizon_spreads_the_earliness_weight_over_its_last_seconds():
    h, toa = 1.5, 4.0
    times = t(toa - h, toa - 0.5, toa, toa + 1.0)
    w = earliness_weight(times, t(*[toa] * 4), h)
    assert w.tolist() == pytest.approx([1.0, math.expm1(0.5) / math.expm1(h), 0.0, 0.0], rel=1e-6)
    # inside the window an alarm earns w_t, a miss costs the FN penalty; after contact y stays 1
    r = anticipation_reward(t(0.9, 0.2, 0.2), t(toa - 0.5, toa - 0.5, toa + 1.0), t(toa, toa, toa), t(1, 1, 1),
                            horizon(h))
    assert r.tolist() == pytest.approx([math.expm1(0.5) / math.expm1(h), -0.8, -0.8], rel=1e-6)


def test_horizon_longer_than_the_lead_changes_nothing():
    time, toa, y = t(0.0, 0.5, 1.0), t(1.2, 1.2, 1.2), t(1, 1, 1)
    score = t(0.9, 0.3, 0.7)
    assert anticipation_reward(score, time, toa, y, horizon(2.0)).tolist() == pytest.approx(
        anticipation_reward(score, time, toa, y, THESIS).tolist())
    # normal clips are untouched by it
    neg = (t(0.9, 0.1), t(0.0, 3.0), t(-1 / 30, -1 / 30), t(0, 0))
    assert anticipation_reward(*neg, horizon(1.0)).tolist() == anticipation_reward(*neg, THESIS).tolist()


@pytest.mark.parametrize("bad", [0.0, -1.0])
def test_horizon_must_be_positive(bad):
    with pytest.raises(ValueError, match="horizon_s"):
        RewardConfig(horizon_s=bad)


def test_recipes_carry_the_horizon_and_old_ones_go_without():
    from drivex.training.recipe import load_recipe
    assert load_recipe(None).reward.horizon_s is None  # a recipe (or an old run's) that does not say: DRIVE's
    assert load_recipe(None, ["reward.horizon_s=1.5"]).reward.horizon_s == 1.5


def test_committed_labels_make_the_steps_before_commitment_normal_ones():
    time = t(0.0, 1.0, 2.0, 3.0, 1.0)
    toa = t(3.0, 3.0, 3.0, 3.0, -0.2)
    y = t(1, 1, 1, 1, 0)
    committed = t(2.0, 2.0, 2.0, 2.0, 0.0)
    assert step_labels(time, toa, y, None, committed).tolist() == [0, 0, 1, 1, 0]
    assert step_labels(time, toa, y, 2.5, committed).tolist() == [0, 0, 1, 1, 0]
    # 0 (not known) keeps every label; a step time a float error short of the commitment counts as committed
    assert step_labels(time, toa, y, None, torch.zeros(5)).tolist() == step_labels(time, toa, y).tolist()
    assert step_labels(t(2.0 - 1e-6), t(3.0), t(1), None, t(2.0)).tolist() == [1]


def test_committed_reward_scores_the_shared_manoeuvre_as_normal_steps():
    score, time, toa, y = t(0.2, 0.2), t(1.0, 2.5), t(3.0, 3.0), t(1, 1)
    committed = t(2.0, 2.0)
    cfg = horizon(2.5, committed=True)
    r = anticipation_reward(score, time, toa, y, cfg, committed)
    # t = 1: before commitment, a quiet score is a correct negative (weight 1); t = 2.5: a missed accident
    assert r[0].item() == pytest.approx(1.0)
    assert r[1].item() == pytest.approx(-(1 - 0.2))
    plain = anticipation_reward(score, time, toa, y, horizon(2.5))
    assert plain[0].item() < 0 and plain[1].item() == pytest.approx(r[1].item())
    assert step_reward(score, t([0.5, 0.5], [0.5, 0.5]), time, toa, y, t([0, 0], [0, 0]), cfg,
                       committed).anticipation.tolist() == pytest.approx(r.tolist())
    with pytest.raises(ValueError, match="committed_s"):
        anticipation_reward(score, time, toa, y, cfg)
