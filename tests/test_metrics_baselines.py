"""DRIVE's baselines, and loading/validating the results.npz layout."""

import numpy as np
import pytest

from drivex.errors import DataError
from drivex.metrics.baselines import BASELINES, random_baseline
from drivex.metrics.evaluation import evaluate
from drivex.metrics.results import EvalResults, load_results, save_results, validate


def small_results():
    scores = np.array([[0.1, 0.2, 0.9, 0.9], [0.1, 0.1, 0.2, 0.1], [0.3, 0.6, 0.8, 0.9]], dtype=np.float32)
    gt_fix = np.full((3, 4, 2), 100.0, dtype=np.float32)
    return EvalResults(scores, np.array([1, 0, 1]), np.array([2 / 6, -1 / 6, 3 / 6]),
                       gt_fix + 5, gt_fix, np.arange(3))


def test_random_baseline_is_seeded_and_uniform():
    a, b = random_baseline(4, 5, seed=7), random_baseline(4, 5, seed=7)
    assert np.array_equal(a.scores, b.scores) and np.array_equal(a.clip_scores, b.clip_scores)
    assert a.scores.shape == (4, 5) and ((a.scores >= 0) & (a.scores < 1)).all()
    assert a.pred_fixations.shape == (4, 5, 2) and (a.pred_fixations < 480).all()
    assert not np.array_equal(random_baseline(4, 5, seed=8).scores, a.scores)


def test_random_fixations_are_drawn_below_the_results_input_height():
    import dataclasses

    from drivex.metrics.baselines import baseline_results

    big = dataclasses.replace(small_results(), gt_fixations=np.full((3, 200, 2), 100.0, np.float32),
                              pred_fixations=np.full((3, 200, 2), 100.0, np.float32),
                              scores=np.zeros((3, 200), np.float32))
    for input_hw, high in ((None, 480), ((240, 320), 240), ((96, 160), 96)):
        drawn, _ = baseline_results("random", dataclasses.replace(big, input_hw=input_hw))
        assert drawn.pred_fixations.max() < high and drawn.pred_fixations.max() >= 0.9 * high


def test_constant_baselines():
    ev = evaluate(small_results(), 6.0)
    assert set(ev.baselines) == set(BASELINES)
    pos, neg = ev.baselines["all_positive"], ev.baselines["all_negative"]
    assert pos["drive"].recall_at_05 == 1.0 and pos["classic"].recall_at_05 == 1.0
    assert neg["drive"].ap == 0.0 and neg["drive"].recall_at_05 == 0.0 and neg["classic"].mtta == 0.0
    assert neg["drive"].v_auc == 0.5
    assert ev.model["drive"].fixation_distance == pytest.approx(5 * np.sqrt(2), rel=1e-6)


def test_round_trip_of_the_drive_layout(tmp_path):
    path = tmp_path / "results.npz"
    save_results(path, small_results())
    loaded = load_results(path)
    assert loaded.scores.dtype == np.float32 and loaded.n_clips == 3 and loaded.has_fixations
    assert loaded.toa_s.dtype == np.float64


@pytest.mark.parametrize("change, message", [
    (dict(scores=np.array([[np.nan, 0, 0, 0]] * 3, dtype=np.float32)), "NaN"),
    (dict(labels=np.array([0, 0, 0])), "no accident clip"),
    (dict(labels=np.array([1, 0])), "gt_labels must have shape"),
    (dict(labels=np.array([2, 0, 1])), "0 or 1"),
    (dict(gt_fixations=np.zeros((3, 5, 2))), "gt_fixations must have shape"),
])
def test_validation_errors(change, message):
    fields = dict(small_results().__dict__)
    fields.update(change)
    with pytest.raises(DataError, match=message):
        validate(EvalResults(**fields), "x.npz")
