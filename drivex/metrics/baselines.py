"""The trivial baselines DRIVE reports beside a model: random, all-positive and all-negative scores.

DRIVE's test script (``--baseline random|all_pos|all_neg``) replaces the scores and, for every baseline,
draws random fixations ``randint(0, H_in)`` for x and for y (H_in the input height, 480 for DRIVE's 480x640,
for both coordinates: DRIVE's choice, kept; a results file that records another input, e.g. the lite
model's 240x320, draws in its height); the random baseline also draws fresh per-clip v-AUC scores. The
draws happen in that order from one seeded generator, so a run is reproducible.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from drivex.metrics.results import EvalResults

DEFAULT_SEED = 123
"""DRIVE's default ``--seed``."""
FIXATION_HIGH = 480
"""Exclusive upper bound of DRIVE's random fixation coordinates (its input height), where a results file
does not record its input."""


@dataclass(frozen=True)
class BaselinePredictions:
    """Replacement predictions for one baseline.

    Shapes: ``scores`` (N, T); ``pred_fixations`` (N, T, 2); ``clip_scores`` (N,) v-AUC scores or None
    (then v-AUC uses max(pred[i, foa:]) as for a model).
    """

    scores: np.ndarray
    pred_fixations: np.ndarray
    clip_scores: np.ndarray | None = None


def _random_fixations(rng: np.random.RandomState, n: int, t: int, high: int) -> np.ndarray:
    x = rng.randint(0, high, (n, t, 1))
    y = rng.randint(0, high, (n, t, 1))
    return np.concatenate((x, y), axis=-1)


def random_baseline(n: int, t: int, seed: int = DEFAULT_SEED, high: int = FIXATION_HIGH) -> BaselinePredictions:
    """Uniform [0, 1) float64 scores per step and per clip."""
    rng = np.random.RandomState(seed)
    fixations = _random_fixations(rng, n, t, high)
    scores = rng.random_sample((n, t))
    return BaselinePredictions(scores, fixations, clip_scores=rng.random_sample(n))


def all_positive_baseline(n: int, t: int, seed: int = DEFAULT_SEED,
                          high: int = FIXATION_HIGH) -> BaselinePredictions:
    """Score 1 everywhere (float32, as DRIVE)."""
    rng = np.random.RandomState(seed)
    return BaselinePredictions(np.ones((n, t), dtype=np.float32), _random_fixations(rng, n, t, high))


def all_negative_baseline(n: int, t: int, seed: int = DEFAULT_SEED,
                          high: int = FIXATION_HIGH) -> BaselinePredictions:
    """Score 0 everywhere (float32, as DRIVE)."""
    rng = np.random.RandomState(seed)
    return BaselinePredictions(np.zeros((n, t), dtype=np.float32), _random_fixations(rng, n, t, high))


BASELINES: dict[str, Callable[..., BaselinePredictions]] = {
    "random": random_baseline,
    "all_positive": all_positive_baseline,
    "all_negative": all_negative_baseline,
}
"""Baseline name -> generator ``(n_clips, n_steps, seed=, high=)``."""


def baseline_results(name: str, results: EvalResults, seed: int = DEFAULT_SEED,
                     high: int | None = None) -> tuple[EvalResults, np.ndarray | None]:
    """``results`` with baseline ``name``'s predictions, and its per-clip v-AUC scores (or None). Fixations
    are drawn below ``high``, by default the input height ``results`` records (else DRIVE's 480)."""
    if high is None:
        high = results.input_hw[0] if results.input_hw is not None else FIXATION_HIGH
    pred = BASELINES[name](results.n_clips, results.n_steps, seed=seed, high=high)
    fixations = pred.pred_fixations if results.gt_fixations is not None else None
    return results.with_predictions(pred.scores, fixations), pred.clip_scores
