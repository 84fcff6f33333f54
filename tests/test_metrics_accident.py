"""The drive, classic and strict protocols of SPEC §7 on hand-computed cases."""

import math

import numpy as np
import pytest

from drivex.metrics.accident import (
    AP_THRESHOLDS,
    average_precision,
    classic_protocol,
    count_at,
    drive_protocol,
    frames_of_accident,
    strict_protocol,
    sweep_thresholds,
)

FPS = 1.0


def two_clips(accident_scores, negative_scores, toa=2.0):
    """One accident clip (toa seconds) and one non-accident clip (toa = -1/fps) at 1 step/s."""
    scores = np.array([accident_scores, negative_scores], dtype=np.float32)
    return scores, np.array([1, 0]), np.array([toa, -1.0 / FPS])


def test_thresholds_are_drives_arange_with_nudged_ends():
    assert AP_THRESHOLDS.shape == (11,)
    assert AP_THRESHOLDS[0] == 1e-6 and AP_THRESHOLDS[-1] == 1.0 - 1e-6
    assert AP_THRESHOLDS[3] == 0.30000000000000004  # np.arange's value, not 0.3


def test_frames_of_accident_truncates_the_float64_product():
    assert frames_of_accident(np.array([-1 / 6, 0.5, 0.99, -0.5]), 6.0).tolist() == [-1, 3, 5, -3]


def test_perfect_predictions():
    scores, labels, toa = two_clips([0, 1, 1, 1], [0, 0, 0, 0])
    d = drive_protocol(scores, labels, toa, FPS)
    assert d.ap == 1.0 and d.precision_at_05 == 1.0 and d.recall_at_05 == 1.0
    assert d.mtta_at_05 == 1.0  # first step >= 0.5 is 1, toa 2 s
    assert d.v_auc == 1.0 and d.f_auc == 1.0
    c = classic_protocol(scores, labels, toa, FPS)
    # Before the accident only step 1 of [0, 1] is positive: P 1, R 0.5 at every threshold.
    assert c.ap == 0.5 and c.precision_at_05 == 1.0 and c.recall_at_05 == 0.5
    assert c.mtta == 1.0 and c.tta_r80 == 1.0 and c.tta_at_05 == 1.0


def test_inverted_predictions():
    scores, labels, toa = two_clips([1, 1, 0, 0], [1, 1, 1, 1])
    d = drive_protocol(scores, labels, toa, FPS)
    assert d.ap == 0.0 and d.precision_at_05 == 0.0 and d.recall_at_05 == 0.0
    assert d.v_auc == 0.0 and d.f_auc == 0.0
    assert d.mtta_at_05 == 2.0  # earliness looks at all steps of the clip
    c = classic_protocol(scores, labels, toa, FPS)
    assert c.ap == pytest.approx(1 / 3) and c.recall_at_05 == 1.0 and c.mtta == 2.0


def test_all_tied_scores_drop_the_smallest_recall_group():
    scores, labels, toa = two_clips([0.5] * 4, [0.5] * 4)
    d = drive_protocol(scores, labels, toa, FPS)
    # Thresholds <= 0.5 give (P 1/3, R 1), the others (0, 0); the R=0 group is dropped, so AP = 1/3
    # (keeping it would give the trapezoid 1/6).
    assert d.ap == pytest.approx(1 / 3)
    assert d.curve.recall.tolist() == [1.0]
    assert d.precision_at_05 == pytest.approx(1 / 3) and d.recall_at_05 == 1.0
    assert d.v_auc == 0.5 and d.f_auc == 0.5
    c = classic_protocol(scores, labels, toa, FPS)
    assert c.ap == pytest.approx(1 / 3) and c.mtta == 2.0 and c.tta_r80 == 2.0


def test_last_group_takes_its_first_value_in_stable_order():
    # Recall is 1 at every threshold while precision grows from 1/3 to 1: one group, whose P' is the
    # value at its first (stable-sorted, i.e. lowest) threshold, not the max.
    scores, labels, toa = two_clips([0, 0, 1, 1], [0.05, 0.15, 0.95, 0.95])
    d = drive_protocol(scores, labels, toa, FPS)
    assert [c.precision for c in d.curve.sweep] == pytest.approx([1 / 3, 0.4] + [0.5] * 8 + [1.0])
    assert d.ap == pytest.approx(1 / 3)


def test_no_positive_prediction_keeps_precision_and_recall_zero():
    scores, labels, toa = two_clips([0, 0, 0, 0], [0, 0, 0, 0])
    d = drive_protocol(scores, labels, toa, FPS)
    assert (d.ap, d.precision_at_05, d.recall_at_05, d.mtta_at_05) == (0.0, 0.0, 0.0, 0.0)
    assert d.v_auc == 0.5
    c = classic_protocol(scores, labels, toa, FPS)
    assert (c.ap, c.mtta, c.tta_r80, c.tta_at_05) == (0.0, 0.0, 0.0, 0.0)


def test_single_clip_has_no_auc():
    scores = np.array([[0, 0, 1, 1]], dtype=np.float32)
    d = drive_protocol(scores, np.array([1]), np.array([2.0]), FPS)
    assert d.ap == 1.0
    assert math.isnan(d.v_auc) and math.isnan(d.f_auc)
    assert d.to_dict()["v_auc"] is None


def test_negative_clip_video_score_is_its_last_step():
    # foa = int(-1/fps * fps) = -1, so pred[-1:] is the negative's last step (0), not its max (1).
    scores, labels, toa = two_clips([0, 0, 0.5, 0.5], [1, 1, 1, 0])
    assert drive_protocol(scores, labels, toa, FPS).v_auc == 1.0


def test_float32_scores_meet_float64_thresholds():
    # float32(0.7) = 0.69999998... < 0.7000000000000001 (the 8th threshold); float32(0.3) > 0.30000000000000004.
    acc = np.array([True])
    assert count_at([np.array([0.7], dtype=np.float32)], acc, AP_THRESHOLDS[7]).tp == 0
    assert count_at([np.array([0.3], dtype=np.float32)], acc, AP_THRESHOLDS[3]).tp == 1
    # The protocols see the same: a clip scoring float32(0.7) is negative at the 0.7 threshold.
    scores, labels, toa = two_clips([0.7] * 3, [0] * 3, toa=0.0)
    sweep = drive_protocol(scores, labels, toa, FPS).curve.sweep
    assert [c.tp for c in sweep] == [3] * 7 + [0] * 4


def test_classic_lead_time_is_per_threshold():
    # Accident at step 4; the score crosses 0.2 at step 1 and 0.6 at step 3.
    scores, labels, toa = two_clips([0, 0.25, 0.25, 0.65, 1, 1], [0] * 6, toa=4.0)
    sweep = sweep_thresholds([scores[0, :4].astype(np.float64), scores[1].astype(np.float64)],
                             np.array([True, False]), foa=np.array([4, -1]))
    assert [c.lead_steps for c in sweep] == [3, 3, 3, 1, 1, 1, 1, 0, 0, 0, 0]
    c = classic_protocol(scores, labels, toa, FPS)
    assert c.tta_at_05 == 1.0


def test_average_precision_trapezoids():
    from drivex.metrics.accident import ThresholdCounts

    # (P, R) = (0.5, 1) and (1, 0.5): two groups, the smaller recall's is dropped -> AP = 0.5 * 1.
    counts = [ThresholdCounts(0.1, 2, 2, 0, 0, 0.0), ThresholdCounts(0.9, 1, 0, 0, 1, 0.0)]
    curve = average_precision(counts)
    assert curve.recall.tolist() == [1.0] and curve.ap == 0.5
    # Three groups R 0.25, 0.5, 1 -> keep 0.5 (P 1) and 1 (P 0.5): 1*0.5 + (1 + 0.5) * 0.5 / 2.
    counts.append(ThresholdCounts(0.95, 1, 0, 0, 3, 0.0))
    curve = average_precision(counts)
    assert curve.recall.tolist() == [0.5, 1.0] and curve.ap == pytest.approx(0.5 + 0.375)


def test_fixation_distance_averages_clips_with_a_fixation():
    pred = np.zeros((3, 2, 2), dtype=np.float32)
    gt = np.array([[[3, 4], [0, 0]], [[6, 8], [6, 8]], [[0, 0], [0, 0]]], dtype=np.float32)
    scores = np.zeros((3, 2), dtype=np.float32)
    d = drive_protocol(scores, np.array([1, 0, 0]), np.array([0.0, -1.0, -1.0]), FPS, pred, gt)
    assert d.fixation_distance == pytest.approx((5 + 10) / 2)


def test_fixation_distance_at_drives_input_scales_each_axis():
    pred = np.zeros((1, 1, 2), dtype=np.float32)
    gt = np.array([[[3, 4]]], dtype=np.float32)
    d = drive_protocol(np.zeros((1, 1), np.float32), np.array([1]), np.array([0.0]), FPS, pred, gt,
                       input_hw=(240, 320))
    assert d.fixation_distance == pytest.approx(5.0) and d.fixation_distance_480x640 == pytest.approx(10.0)
    wide = drive_protocol(np.zeros((1, 1), np.float32), np.array([1]), np.array([0.0]), FPS, pred, gt,
                          input_hw=(480, 320))  # x doubled, y kept
    assert wide.fixation_distance_480x640 == pytest.approx(math.hypot(6, 4))


def strict_case():
    """4 accident clips (toa 3 s at 1 step/s: segment = steps 0-2) and 10 negatives."""
    acc = [[0.1, 0.9, 0.2, 1.0, 1.0],  # peak 0.9 before contact, first >= 0.9 at step 1
           [0.6, 0.7, 0.8, 1.0, 1.0],  # peak 0.8
           [0.0, 0.0, 0.3, 1.0, 1.0],  # peak 0.3
           [0.0, 0.0, 0.0, 0.0, 0.0]]  # never
    neg = [[0.0] * 5 for _ in range(8)] + [[0.0, 0.85, 0, 0, 0], [0.0, 0.5, 0, 0, 0]]
    scores = np.array(acc + neg, np.float32)
    labels = np.array([1] * 4 + [0] * 10)
    toa = np.array([3.0] * 4 + [-1.0] * 10)
    return scores, labels, toa


def test_strict_threshold_is_the_lowest_that_bounds_false_alarms():
    scores, labels, toa = strict_case()
    s = strict_protocol(scores, labels, toa, FPS)
    # candidate peaks: 0, 0.3, 0.5, 0.8, 0.85, 0.9, inf; at 0.5 two of ten negatives alarm (20 %),
    # at float32(0.8) only the 0.85 one does (10 % <= 10 %)
    assert s.threshold == pytest.approx(0.8) and s.far == pytest.approx(0.1) and s.far_bound == 0.1
    assert s.recall == pytest.approx(2 / 4)  # the 0.9 and 0.8 clips
    assert s.mtta == pytest.approx(((3 - 1) + (3 - 2)) / 2)
    # the contact steps (1.0 from step 3 on) never count: they are after toa
    assert strict_protocol(scores, labels, toa, FPS, far_bound=0.0).threshold == pytest.approx(0.9)


def test_strict_edge_cases():
    scores, labels, toa = strict_case()
    # every negative alarms at every finite candidate: the threshold is +inf, nothing is recalled
    loud = scores.copy()
    loud[4:] = 1.0
    s = strict_protocol(loud, labels, toa, FPS)
    assert s.threshold == math.inf and s.recall == 0.0 and s.mtta == 0.0 and s.far == 0.0
    assert s.to_dict()["threshold"] is None  # +inf is null in JSON
    # no negative clip: the smallest candidate, every accident clip with a segment is recalled
    only = strict_protocol(scores[:4], labels[:4], toa[:4], FPS)
    assert only.threshold == 0.0 and only.recall == 1.0 and only.far == 0.0


def test_accident_loss_is_the_training_loss_over_every_real_step():
    import torch

    from drivex.agents.common import accident_exp_loss
    from drivex.metrics.accident import accident_loss

    rng = np.random.default_rng(0)
    scores = rng.uniform(0.01, 0.99, (4, 7))
    labels, toa, fps = np.array([1, 0, 1, 0]), np.array([0.6, -0.2, 0.9, -0.2]), 6.0
    t = np.tile(np.arange(7) / fps, 4)
    expected = accident_exp_loss(torch.tensor(2 * scores.reshape(-1) - 1), torch.tensor(t),
                                 torch.tensor(np.repeat(toa, 7)), torch.tensor(np.repeat(labels, 7)))
    assert accident_loss(scores, labels, toa, fps) == pytest.approx(float(expected))
    # padding past a clip's last step does not count; a confident false alarm costs a lot
    padded = np.concatenate([scores, np.full((4, 3), 0.999)], axis=1)
    assert accident_loss(padded, labels, toa, fps, num_steps=np.full(4, 7)) == pytest.approx(float(expected))
    alarm = scores.copy()
    alarm[1, 3] = 0.999
    assert accident_loss(alarm, labels, toa, fps) > accident_loss(scores, labels, toa, fps) + 0.1


def test_negative_alarms_count_each_kind_of_harmless_clip_apart():
    from drivex.metrics.accident import negative_alarms

    scores = np.array([[0.1, 0.9], [0.2, 0.3], [0.5, 0.1], [0.7, 0.2], [0.0, 0.49]])
    kinds = [None, "plain", "plain", "near_miss", "near_miss"]  # clip 0 (an accident) is left out
    got = negative_alarms(scores, kinds)
    assert got == {"threshold": 0.5, "plain_clips": 2, "plain_alarms": 1, "plain_share": 0.5, "plain_max": 0.5,
                   "near_miss_clips": 2, "near_miss_alarms": 1, "near_miss_share": 0.5, "near_miss_max": 0.7}
    assert negative_alarms(scores, [None, "plain", None, None, None], threshold=0.25) == {
        "threshold": 0.25, "plain_clips": 1, "plain_alarms": 1, "plain_share": 1.0, "plain_max": 0.3}
    with pytest.raises(ValueError, match="kinds"):
        negative_alarms(scores, kinds[:3])


def test_a_plain_drive_that_brakes_is_its_own_kind_of_harmless_clip():
    """A model that reads the ego car's halt after a crash as the crash alarms on these, not on plain drives."""
    from types import SimpleNamespace

    from drivex.run_eval import clip_kind, synthetic_figures

    def clip(label, onset=None, **ann):  # two steps, frames 0 and 5; a hazard from frame 0, distinct at step 1
        return SimpleNamespace(label=label, num_steps=2, frame_indices=[0, 5], distinct_step=1, toa_step=1,
                               annotation_path="ann.json", video=None,
                               annotation={"near_miss": False, "hazard_onset_frame": onset, "distinct_frame":
                                           None if onset is None else 5, **ann})

    clips = [clip(1, 0), clip(0), clip(0, ego_stop={"start_s": 1.0, "decel_m_s2": 4.0}), clip(0, 0, near_miss=True)]
    assert [clip_kind(c) for c in clips] == ["accident", "plain", "stop", "near_miss"]
    scores = np.array([[0.2, 0.9], [0.1, 0.2], [0.3, 0.8], [0.1, 0.4]])
    figures = synthetic_figures(scores, clips)
    negatives = figures["negatives"]
    assert (negatives["plain_alarms"], negatives["stop_clips"], negatives["stop_alarms"], negatives["stop_max"],
            negatives["near_miss_alarms"]) == (0, 1, 1, 0.8, 0)
    assert (figures["phases"]["plain_quiet"], figures["phases"]["stop_quiet"]) == (0.2, 0.8)  # apart, too
    assert figures["phases"]["accident_contact"] == 0.9


def test_compare_shows_the_false_alarms_by_kind(tmp_path):
    from drivex.report.compare import comparison_table

    metrics = {"strict": {"recall": 0.5}, "negatives": {"threshold": 0.5, "plain_share": 0.25, "plain_max": 0.6}}
    table = comparison_table({"a": metrics})
    assert ("negatives", "plain_share") in table.rows and "plain drives that alarm (%)" in table.to_markdown()
    assert ("negatives", "stop_share") not in table.rows  # no benchmark held a plain drive that brakes
