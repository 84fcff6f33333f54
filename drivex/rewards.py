"""Rewards of the accident-anticipation environment (SPEC §5), as pure batched torch functions.

Every function works on B clips at once (one environment step of a batch of episodes). Times are in
seconds; fixation points are normalised by the model-input width and height, so both coordinates are
in [0, 1] and ``(0, 0)`` means "no ground-truth fixation at this step".

    r_A = w_t * XNOR(1[score_t > a0], y)                       dense anticipation reward
          - lambda_fn * (1 - score_t)   if y = 1 and XNOR = 0  thesis false-negative penalty
          - lambda_fp * score_t         if y = 0 and XNOR = 0  optional false-positive penalty
    w_t = (exp(max(0, t_a - t)) - 1) / (exp(t_a) - 1)          earliness weight, 1 at t = 0, 0 at t >= t_a
    r_F = exp(-eta * ||p_hat - p||^2)  where p exists           sparse fixation reward
    r   = r_A + r_F

drivex's anticipation horizon H (``horizon_s``, off by default, which is DRIVE's and the thesis' reward) labels
an accident clip's steps more than H seconds before the accident as non-accident steps (y_t = 0, scored as a
normal clip's step) and spreads the earliness weight over the last H seconds only:
    y_t = y * 1[t_a - t <= H],   w_t = (exp(min(H, max(0, t_a - t))) - 1) / (exp(min(H, t_a)) - 1)
Without it the weight is largest at t = 0, so the reward pays most for alarming at the start of every
accident clip, long before anything can be seen, where those steps look like normal clips.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import torch
from torch import Tensor

#: How the earliness weight treats non-accident clips (y = 0), whose t_a is negative.
#: ``drive``: the formula itself, which gives 0 (DRIVE's behaviour: true negatives earn nothing);
#: ``one``: weight 1, so a correct negative prediction earns 1 at every step.
NEGATIVE_WEIGHTS: dict[str, float | None] = {"drive": None, "one": 1.0}


def check_horizon(horizon_s: float | None) -> None:
    """ValueError unless the anticipation horizon is None or a positive number of seconds."""
    if horizon_s is not None and not horizon_s > 0:
        raise ValueError(f"horizon_s must be a positive number of seconds or null, got {horizon_s}")


@dataclass(frozen=True)
class RewardConfig:
    """Hyperparameters of the reward (SPEC §5)."""

    score_threshold: float = 0.5
    """a0: a step is predicted positive when its accident score is strictly above this."""
    negative_weight: str = "drive"
    """Earliness weight of non-accident clips: ``drive`` (0, as DRIVE) or ``one`` (1)."""
    lambda_fn: float = 1.0
    """Thesis false-negative penalty: subtract lambda_fn * (1 - score) on accident clips predicted negative.
    0 reproduces DRIVE."""
    lambda_fp: float = 0.0
    """Optional false-positive penalty: subtract lambda_fp * score on normal clips predicted positive."""
    fixation_eta: float = 10.0
    """eta in r_F = exp(-eta * ||p_hat - p||^2), with points normalised to [0, 1]."""
    use_fixation_reward: bool = True
    """Add the sparse fixation reward (off for datasets without fixations, e.g. DAD)."""
    horizon_s: float | None = None
    """drivex's anticipation horizon H in seconds: an accident clip's steps more than H before the accident
    are scored as a normal clip's steps, and the earliness weight spans the last H seconds. None (DRIVE and
    the thesis): every step of an accident clip is an accident step, weighted from t = 0."""
    committed: bool = False
    """drivex's committed labels (as ``aux.committed``): an accident clip's steps before the accident is
    committed (``committed_s`` of :func:`anticipation_reward`, the synthetic annotation's
    ``distinct_frame``) are scored as a normal clip's steps, as its near-miss twin's are."""

    def __post_init__(self) -> None:
        check_horizon(self.horizon_s)
        if self.negative_weight not in NEGATIVE_WEIGHTS:
            raise ValueError(f"negative_weight must be one of {sorted(NEGATIVE_WEIGHTS)}, "
                             f"got {self.negative_weight!r}")


class Reward(NamedTuple):
    """The reward of one step for B clips, with its two terms (for logging). Each is (B,)."""

    total: Tensor
    anticipation: Tensor
    fixation: Tensor


def earliness_weight(time_s: Tensor, toa_s: Tensor, horizon_s: float | None = None) -> Tensor:
    """w_t = (exp(max(0, t_a - t)) - 1) / (exp(t_a) - 1), shape (B,).

    It is 1 at t = 0, decays to 0 at the accident and stays 0 after it. When t_a <= 0 there is no time
    left to anticipate (t_a = 0: the accident is already under way at the first frame; t_a < 0: a
    non-accident clip) and the weight is defined as 0, which also avoids the 0/0 at t_a = 0.
    With a horizon H both lead times are capped at H: the weight is 1 from H seconds before the accident
    back to t = 0 (those steps are scored as normal ones, see :func:`step_labels`).
    """
    lead = torch.clamp(toa_s - time_s, min=0.0)
    span = toa_s
    if horizon_s is not None:
        lead, span = lead.clamp(max=horizon_s), span.clamp(max=horizon_s)
    numerator = torch.expm1(lead)
    denominator = torch.expm1(span)
    has_time = toa_s > 0
    return torch.where(has_time, numerator / torch.where(has_time, denominator, torch.ones_like(denominator)),
                       torch.zeros_like(numerator))


def step_labels(time_s: Tensor, toa_s: Tensor, is_accident: Tensor, horizon_s: float | None = None,
                committed_s: Tensor | None = None) -> Tensor:
    """y_t, (B,): the clip label, or with a horizon H only where the accident is at most H seconds ahead.

    With ``committed_s`` ((B,), the step time from which each accident can no longer turn out a near miss; 0
    where not known) an accident's steps before it are negatives too, as a near miss's same steps are.
    """
    y = is_accident.to(torch.get_default_dtype())
    if committed_s is not None:  # within float error of the step times (steps are >= 1/60 s apart)
        y = y * (time_s >= committed_s - 1e-3).to(y.dtype)
    if horizon_s is None:
        return y
    return y * (toa_s - time_s <= horizon_s).to(y.dtype)


def xnor(predicted_positive: Tensor, is_accident: Tensor) -> Tensor:
    """XNOR(prediction, label) as 0./1. floats: 1 where the binary prediction equals the label, (B,)."""
    return (predicted_positive.bool() == is_accident.bool()).to(torch.get_default_dtype())


def has_fixation(fixation_xy: Tensor) -> Tensor:
    """(B, 2) normalised points → (B,) bool: a ground-truth fixation exists where x > 0 and y > 0."""
    return (fixation_xy[..., 0] > 0) & (fixation_xy[..., 1] > 0)


def anticipation_reward(score: Tensor, time_s: Tensor, toa_s: Tensor, is_accident: Tensor,
                        config: RewardConfig = RewardConfig(), committed_s: Tensor | None = None) -> Tensor:
    """Dense anticipation reward with the thesis' false-negative (and optional false-positive) penalty.

    Args:
        score: (B,) accident scores in [0, 1] (the accident action a mapped by (a + 1) / 2).
        time_s: (B,) time of the step in seconds.
        toa_s: (B,) time of accident in seconds (negative for non-accident clips).
        is_accident: (B,) clip labels y (bool or 0/1).
        committed_s: (B,) step time from which each accident is committed (0: not known); read only with
            ``config.committed``, which needs it.
    Returns:
        (B,) r_A.
    """
    time_s, toa_s = time_s.to(score.dtype), toa_s.to(score.dtype)
    if config.committed and committed_s is None:
        raise ValueError("reward.committed needs each clip's committed_s")
    y = step_labels(time_s, toa_s, is_accident, config.horizon_s,
                    committed_s.to(score.dtype) if config.committed else None).to(score.dtype)
    correct = xnor(score > config.score_threshold, y).to(score.dtype)
    weight = earliness_weight(time_s, toa_s, config.horizon_s)
    # normal steps: DRIVE's formula gives 0 on normal clips ("drive"), or a constant; the same value
    # serves an accident clip's steps before the horizon
    negative_weight = NEGATIVE_WEIGHTS[config.negative_weight]
    weight = torch.where(y > 0, weight, torch.full_like(weight, negative_weight or 0.0))
    wrong = 1.0 - correct
    # false negative: accident clip predicted negative → - lambda_fn * (1 - score)
    # false positive: normal clip predicted positive   → - lambda_fp * score
    penalty = config.lambda_fn * y * wrong * (1.0 - score) + config.lambda_fp * (1.0 - y) * wrong * score
    return weight * correct - penalty


def fixation_reward(predicted_xy: Tensor, true_xy: Tensor, eta: float = 10.0) -> Tensor:
    """Sparse fixation reward r_F = exp(-eta * ||p_hat - p||^2), 0 where no ground-truth fixation exists.

    Args:
        predicted_xy: (B, 2) the agent's fixation, normalised by the input width and height.
        true_xy: (B, 2) the ground-truth fixation of step t+1, normalised the same way; (0, 0) = none.
    Returns:
        (B,) r_F.
    """
    squared_distance = (predicted_xy - true_xy).pow(2).sum(dim=-1)
    reward = torch.exp(-eta * squared_distance)
    return torch.where(has_fixation(true_xy), reward, torch.zeros_like(reward))


def step_reward(score: Tensor, predicted_xy: Tensor, time_s: Tensor, toa_s: Tensor, is_accident: Tensor,
                next_fixation_xy: Tensor, config: RewardConfig = RewardConfig(),
                committed_s: Tensor | None = None) -> Reward:
    """Total reward r = r_A + r_F of one step for B clips (shapes as in the two functions above)."""
    r_a = anticipation_reward(score, time_s, toa_s, is_accident, config, committed_s)
    if config.use_fixation_reward:
        r_f = fixation_reward(predicted_xy.to(r_a.dtype), next_fixation_xy.to(r_a.dtype), config.fixation_eta)
    else:
        r_f = torch.zeros_like(r_a)
    return Reward(total=r_a + r_f, anticipation=r_a, fixation=r_f)
