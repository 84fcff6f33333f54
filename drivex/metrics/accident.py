"""Accident-anticipation metrics: step counting, AP, and the ``drive`` and ``classic`` protocols (SPEC §7).

Both protocols count *steps*, not clips, at the thresholds ``0, 0.1, ..., 1.0`` and follow DRIVE's
published test code literally, including its quirks, so that numbers are comparable with the paper:

- ``foa = int(toa * fps)`` is a float64 product truncated toward zero, and segments are cut with Python
  slicing, negative starts included: a non-accident clip has ``toa = -1/fps``, hence ``foa = -1`` and
  ``pred[i, foa:]`` is its *last* step (this is what DRIVE's v-AUC scores for negatives).
- Scores stay as stored (float32 in DRIVE's ``results.npz``) and are compared with float64 thresholds.
- AP sorts the thresholds by recall with a *stable* sort and groups equal recalls (see
  :func:`average_precision`).

Shapes: N clips, T steps; ``scores`` (N, T), ``labels`` (N,), ``toa_s`` (N,) seconds.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, fields

import numpy as np

from drivex.errors import DataError


def _ap_thresholds() -> np.ndarray:
    # np.arange, not a literal list: 0.30000000000000004 etc. are the float64 values DRIVE compares with.
    th = np.arange(0, 1.1, 0.1)
    th[0] += 1e-6  # a score of exactly 0 is never "positive"
    th[-1] -= 1e-6  # a score of exactly 1 is
    return th


AP_THRESHOLDS = _ap_thresholds()
"""(11,) float64 thresholds of the AP sweep."""
OPERATING_THRESHOLD = 0.5
"""Threshold of mTTA@0.5, P@0.5, R@0.5 and TTA@0.5."""
RECALL_TARGET = 0.8
#: DRIVE's model input (H, W), in which DRIVE and the thesis report fixation distances.
DRIVE_INPUT_HW = (480, 640)
#: The strict protocol's bound on the share of non-accident clips that may ever alarm.
FAR_BOUND = 0.1
"""Recall at which the classic protocol reports TTA@R80."""


@dataclass(frozen=True)
class ThresholdCounts:
    """Step counts at one threshold, and the classic protocol's mean lead time."""

    threshold: float
    tp: int
    fp: int
    tn: int
    fn: int
    lead_steps: float
    """Mean over accident clips with a positive step of max(foa - first positive index, 0); 0 if none."""

    @property
    def precision(self) -> float:
        """TP / (TP + FP); 0 when nothing is predicted positive."""
        return self.tp / (self.tp + self.fp) if self.tp + self.fp > 0 else 0.0

    @property
    def recall(self) -> float:
        """TP / (TP + FN); stays 0 when nothing is predicted positive or there is no accident step."""
        if self.tp + self.fp == 0 or self.tp + self.fn == 0:
            return 0.0
        return self.tp / (self.tp + self.fn)


@dataclass(frozen=True)
class PRCurve:
    """The grouped precision-recall curve AP integrates, and the AP.

    Shapes: ``recall`` (G,) distinct values ascending; ``precision`` (G,); ``lead_steps`` (G,) the
    classic protocol's Time' (zeros for ``drive``). ``sweep`` keeps the raw per-threshold counts.
    """

    recall: np.ndarray
    precision: np.ndarray
    lead_steps: np.ndarray
    ap: float
    sweep: tuple[ThresholdCounts, ...] = field(repr=False)


def frames_of_accident(toa_s: np.ndarray, fps: float) -> np.ndarray:
    """(N,) int64 ``int(toa * fps)``: float64 product truncated toward zero (``-1/fps`` gives -1)."""
    return np.trunc(np.asarray(toa_s, dtype=np.float64) * float(fps)).astype(np.int64)


def count_at(segments: Sequence[np.ndarray], is_accident: np.ndarray, threshold: float,
             foa: np.ndarray | None = None) -> ThresholdCounts:
    """Count steps with ``score >= threshold`` over per-clip 1-D score segments.

    Accident clips add their positive steps to TP and the others to FN; other clips add to FP / TN.
    ``foa`` (N,) enables the classic protocol's lead time (in steps, from the segment start).
    """
    tp = fp = tn = fn = 0
    lead_total, n_lead = 0, 0
    for i, segment in enumerate(segments):
        positive = np.flatnonzero(segment >= threshold)
        if is_accident[i]:
            tp += positive.size
            fn += segment.size - positive.size
            if foa is not None and positive.size:
                lead_total += max(int(foa[i]) - int(positive[0]), 0)
                n_lead += 1
        else:
            fp += positive.size
            tn += segment.size - positive.size
    lead = lead_total / n_lead if n_lead else 0.0
    return ThresholdCounts(float(threshold), tp, fp, tn, fn, lead)


def average_precision(sweep: Sequence[ThresholdCounts]) -> PRCurve:
    """AP of SPEC §7 over a threshold sweep.

    Sort (P, R, Time) by R with a stable sort; each distinct R starts a group at its first index; the
    first group (smallest R) is dropped when there is more than one. A kept group's P' (and Time') is
    the max from its first index up to the next kept group's, the last group's is the value at its first
    index. AP = P'_0 R'_0 (if R'_0 != 0) + sum_i (P'_{i-1} + P'_i)(R'_i - R'_{i-1}) / 2.
    """
    recall = np.array([c.recall for c in sweep], dtype=np.float64)
    order = np.argsort(recall, kind="stable")
    recall = recall[order]
    precision = np.array([c.precision for c in sweep], dtype=np.float64)[order]
    lead = np.array([c.lead_steps for c in sweep], dtype=np.float64)[order]

    starts = np.flatnonzero(np.r_[True, recall[1:] != recall[:-1]])
    if starts.size > 1:
        starts = starts[1:]
    p_kept = _group_values(precision, starts)
    t_kept = _group_values(lead, starts)
    r_kept = recall[starts]

    # Accumulated left to right, as DRIVE does, so the float result is the same to the last bit.
    first = p_kept[0] * r_kept[0] if r_kept[0] != 0 else 0.0
    trapezoids = ((p_kept[i - 1] + p_kept[i]) * (r_kept[i] - r_kept[i - 1]) / 2 for i in range(1, len(r_kept)))
    ap = float(sum(trapezoids, start=first))
    return PRCurve(r_kept, p_kept, t_kept, ap, tuple(sweep))


def _group_values(values: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """Max of ``values`` over each group [start_i, start_{i+1}); the last group takes its first value only
    (DRIVE's rule, not the max over its members)."""
    ends = [*starts[1:], None]
    return np.array([values[s:e].max() if e is not None else values[s] for s, e in zip(starts, ends, strict=True)])


def sweep_thresholds(segments: Sequence[np.ndarray], is_accident: np.ndarray,
                     foa: np.ndarray | None = None) -> tuple[ThresholdCounts, ...]:
    """:func:`count_at` at each of :data:`AP_THRESHOLDS`."""
    return tuple(count_at(segments, is_accident, th, foa) for th in AP_THRESHOLDS)


def _as_rows(scores: np.ndarray) -> np.ndarray:
    # float32 -> float64 is exact, so comparing the float64 copy with float64 thresholds compares the
    # scores as stored (numpy 2 would otherwise round a Python-float threshold to float32).
    return np.asarray(scores, dtype=np.float64)


def _json_value(value: float) -> float | None:
    return None if value is None or not math.isfinite(value) else float(value)


class _MetricsDict:
    """Mixin: the JSON form of a metrics dataclass, every field but the curve (NaN -> null)."""

    def to_dict(self) -> dict[str, float | None]:
        return {f.name: _json_value(getattr(self, f.name)) for f in fields(self) if f.name != "curve"}


# ------------------------------------------------------------------------------------------ drive ---


@dataclass(frozen=True)
class DriveMetrics(_MetricsDict):
    """DRIVE's final test printout (earliness, correctness, attentiveness); the thesis' Table 5.1."""

    mtta_at_05: float
    """Mean over accident clips with any score >= 0.5 of max(toa - first_index / fps, 0), seconds."""
    ap: float
    """AP over the steps from the accident on (accident clips) and all steps (others)."""
    precision_at_05: float
    recall_at_05: float
    v_auc: float
    """ROC-AUC of max(pred[i, foa:]) per clip; NaN when only one class is present."""
    f_auc: float
    """ROC-AUC over steps from max(toa, 0) on; NaN when only one class is present."""
    fixation_distance: float
    """Mean over clips of the mean Euclidean error on steps with a true fixation (px); NaN if none."""
    fixation_distance_480x640: float
    """The same distance with the error scaled to DRIVE's 480x640 input (as DRIVE and the thesis report it)."""
    curve: PRCurve = field(repr=False)


def earliness(scores: np.ndarray, labels: np.ndarray, toa_s: np.ndarray, fps: float,
              threshold: float = OPERATING_THRESHOLD) -> float:
    """mTTA in seconds over all steps of the accident clips that ever reach ``threshold`` (0 if none)."""
    rows = _as_rows(scores)
    leads = []
    for row, label, toa in zip(rows, labels, np.asarray(toa_s, dtype=np.float64), strict=True):
        positive = np.flatnonzero(row >= threshold)
        if label > 0 and positive.size:
            leads.append(max(toa - positive[0] / fps, 0.0))
    return float(sum(leads) / len(leads)) if leads else 0.0


def fixation_distance(pred_fixations: np.ndarray, gt_fixations: np.ndarray,
                      scale_xy: tuple[float, float] | None = None) -> float:
    """Mean over clips of the mean Euclidean distance on steps whose true x > 0; NaN if no clip has one.

    Shapes: (N, T, 2) both. Distances are computed in the stored dtype and averaged in float32, as
    DRIVE's script does, so printed values agree to its last digit. ``scale_xy`` multiplies the x and
    y errors first (to express them at another input size).
    """
    per_clip = []
    for pred, gt in zip(pred_fixations, gt_fixations, strict=True):
        has_fixation = gt[:, 0] > 0
        if has_fixation.any():
            error = pred[has_fixation] - gt[has_fixation]
            if scale_xy is not None:
                error = error * np.asarray(scale_xy, dtype=error.dtype)
            step_error = np.sqrt(np.sum(np.square(error), axis=1))
            per_clip.append(np.mean(step_error, axis=0))
    return float(np.mean(np.asarray(per_clip, dtype=np.float32))) if per_clip else math.nan


def roc_auc(labels: np.ndarray, scores: np.ndarray) -> float:
    """scikit-learn's ROC-AUC; NaN when ``labels`` hold a single class (AUC is undefined there)."""
    from sklearn.metrics import roc_auc_score

    labels = np.asarray(labels)
    if np.unique(labels).size < 2:
        return math.nan
    return float(roc_auc_score(labels, np.asarray(scores, dtype=np.float64)))


def video_scores(scores: np.ndarray, toa_s: np.ndarray, fps: float) -> np.ndarray:
    """(N,) ``max(pred[i, foa_i:])`` for every clip, the v-AUC score (a negative's is its last step)."""
    foa = frames_of_accident(toa_s, fps)
    rows = _as_rows(scores)
    out = np.empty(len(rows))
    for i, (row, start) in enumerate(zip(rows, foa, strict=True)):
        tail = row[int(start):]
        if tail.size == 0:
            raise DataError(f"clip {i}: toa {toa_s[i]:.3f} s is at or after its last step "
                            f"({row.size} steps at {fps:g} fps), so max(pred[foa:]) of v-AUC is undefined")
        out[i] = tail.max()
    return out


def frame_auc(scores: np.ndarray, labels: np.ndarray, toa_s: np.ndarray, fps: float) -> float:
    """ROC-AUC over ``pred[i, int(max(toa, 0) * fps):]`` (accident clips) and all steps (others)."""
    rows = _as_rows(scores)
    starts = frames_of_accident(np.maximum(np.asarray(toa_s, dtype=np.float64), 0.0), fps)
    segments = [row[int(s):] if label > 0 else row for row, label, s in zip(rows, labels, starts, strict=True)]
    step_labels = np.concatenate([np.full(seg.size, label) for seg, label in zip(segments, labels, strict=True)])
    step_scores = np.concatenate(segments)
    return roc_auc(step_labels, step_scores) if step_scores.size else math.nan


def drive_protocol(scores: np.ndarray, labels: np.ndarray, toa_s: np.ndarray, fps: float,
                   pred_fixations: np.ndarray | None = None, gt_fixations: np.ndarray | None = None,
                   clip_scores: np.ndarray | None = None, input_hw: tuple[int, int] | None = None) -> DriveMetrics:
    """DRIVE's final-test metrics.

    Shapes: ``scores`` (N, T), ``labels`` (N,), ``toa_s`` (N,), fixations (N, T, 2) or None.
    ``clip_scores`` (N,) replaces the per-clip v-AUC scores (DRIVE's random baseline draws them).
    ``input_hw`` is the input (H, W) the fixations are in (default DRIVE's 480x640).
    """
    rows = _as_rows(scores)
    is_accident = np.asarray(labels) > 0
    foa = frames_of_accident(toa_s, fps)
    segments = [row[int(f):] if acc else row for row, acc, f in zip(rows, is_accident, foa, strict=True)]
    at_05 = count_at(segments, is_accident, OPERATING_THRESHOLD)
    per_clip = video_scores(scores, toa_s, fps) if clip_scores is None else clip_scores
    has_fixations = pred_fixations is not None and gt_fixations is not None
    curve = average_precision(sweep_thresholds(segments, is_accident))
    return DriveMetrics(
        mtta_at_05=earliness(rows, labels, toa_s, fps),
        ap=curve.ap,
        precision_at_05=at_05.precision,
        recall_at_05=at_05.recall,
        v_auc=roc_auc(labels, per_clip),
        f_auc=frame_auc(rows, labels, toa_s, fps),
        fixation_distance=fixation_distance(pred_fixations, gt_fixations) if has_fixations else math.nan,
        fixation_distance_480x640=(fixation_distance(pred_fixations, gt_fixations, drive_input_scale(input_hw))
                                   if has_fixations else math.nan),
        curve=curve,
    )


def drive_input_scale(input_hw: tuple[int, int] | None) -> tuple[float, float]:
    """(x, y) factors from an input of ``input_hw`` (H, W) to DRIVE's 480x640 (1, 1 when None)."""
    if input_hw is None:
        return 1.0, 1.0
    h, w = input_hw
    return DRIVE_INPUT_HW[1] / w, DRIVE_INPUT_HW[0] / h


# ---------------------------------------------------------------------------------------- classic ---


@dataclass(frozen=True)
class ClassicMetrics(_MetricsDict):
    """DSA / UString / DRIVE ``evaluation_accident``: counting on the steps *before* the accident."""

    ap: float
    mtta: float
    """mean(Time') / fps, seconds."""
    tta_r80: float
    """Time' / fps at the R' nearest 0.8 (first one on ties), seconds."""
    precision_at_05: float
    recall_at_05: float
    tta_at_05: float
    """Mean lead time at threshold 0.5, seconds."""
    curve: PRCurve = field(repr=False)


def classic_protocol(scores: np.ndarray, labels: np.ndarray, toa_s: np.ndarray, fps: float) -> ClassicMetrics:
    """Counting on ``pred[i, :foa_i]`` for accident clips and all steps for the others.

    Shapes: ``scores`` (N, T), ``labels`` (N,), ``toa_s`` (N,) seconds.
    """
    rows = _as_rows(scores)
    is_accident = np.asarray(labels) > 0
    foa = frames_of_accident(toa_s, fps)
    segments = [row[: int(f)] if acc else row for row, acc, f in zip(rows, is_accident, foa, strict=True)]
    curve = average_precision(sweep_thresholds(segments, is_accident, foa))
    at_05 = count_at(segments, is_accident, OPERATING_THRESHOLD, foa)
    nearest_r80 = int(np.argmin(np.abs(curve.recall - RECALL_TARGET)))
    return ClassicMetrics(
        ap=curve.ap,
        mtta=float(np.mean(curve.lead_steps) / fps),
        tta_r80=float(curve.lead_steps[nearest_r80] / fps),
        precision_at_05=at_05.precision,
        recall_at_05=at_05.recall,
        tta_at_05=at_05.lead_steps / fps,
        curve=curve,
    )


# ----------------------------------------------------------------------------------------- strict ---


@dataclass(frozen=True)
class StrictMetrics(_MetricsDict):
    """drivex's strict protocol: anticipation counted only at a threshold where false alarms are bounded.

    Early alarms that also ring on harmless clips inflate TTA; here the threshold is the lowest at which
    at most ``far_bound`` of the non-accident clips ever alarm, and recall and TTA are read there.
    """

    far_bound: float
    threshold: float
    """The lowest clip-maximum (or +inf) at which the false-alarm share is at most ``far_bound``."""
    far: float
    """Share of non-accident clips whose maximum score reaches ``threshold``."""
    recall: float
    """Share of accident clips that alarm (score >= threshold) before contact."""
    mtta: float
    """Mean over the recalled clips of toa - first alarm time, seconds (0 when none is recalled)."""


def strict_protocol(scores: np.ndarray, labels: np.ndarray, toa_s: np.ndarray, fps: float,
                    far_bound: float = FAR_BOUND) -> StrictMetrics:
    """SPEC §7 ``strict``: segments ``pred[i, :foa_i]`` (accident clips) and all steps (others).

    Shapes: ``scores`` (N, T), ``labels`` (N,), ``toa_s`` (N,) seconds.
    """
    rows = _as_rows(scores)
    is_accident = np.asarray(labels) > 0
    toa = np.asarray(toa_s, dtype=np.float64)
    foa = frames_of_accident(toa, fps)
    segments = [row[: int(f)] if acc else row for row, acc, f in zip(rows, is_accident, foa, strict=True)]
    peaks = np.array([seg.max() if seg.size else -np.inf for seg in segments])
    negatives = peaks[~is_accident]
    candidates = [*np.unique(peaks[np.isfinite(peaks)]), math.inf]
    threshold = candidates[0]
    if negatives.size:
        threshold = next(th for th in candidates if np.mean(negatives >= th) <= far_bound)
    far = float(np.mean(negatives >= threshold)) if negatives.size else 0.0
    recalled = [i for i in np.flatnonzero(is_accident) if peaks[i] >= threshold]
    leads = [toa[i] - np.flatnonzero(segments[i] >= threshold)[0] / fps for i in recalled]
    return StrictMetrics(
        far_bound=float(far_bound), threshold=float(threshold), far=far,
        recall=len(recalled) / max(1, int(is_accident.sum())),
        mtta=float(np.mean(leads)) if leads else 0.0,
    )


NEGATIVE_KINDS = ("plain", "stop", "near_miss")
"""Kinds of non-accident clip in drivex's synthetic benchmark: a drive with no hazard, one in which the ego
car brakes hard with the traffic ahead (``drivex synth --stops``: a stop that is not a crash), and a near
miss (a hazard that starts the dangerous manoeuvre and aborts it)."""

KIND_NAMES = {"accident": "accidents", "plain": "plain drives", "stop": "plain drives that brake hard",
              "near_miss": "near misses"}
"""How printouts and reports name each kind of clip."""


def negative_alarms(scores: np.ndarray, kinds: Sequence[str | None],
                    threshold: float = OPERATING_THRESHOLD) -> dict[str, float | int]:
    """How many non-accident clips of each kind ever reach ``threshold``: ``{"threshold": t,
    "<kind>_clips", "<kind>_alarms", "<kind>_share", "<kind>_max"}`` for each kind of
    :data:`NEGATIVE_KINDS` that has clips (``_max``: the highest score over that kind's clips).

    ``kinds`` (N,) names each clip's kind; None (accident clips, clips of unknown kind) leaves it out.
    Plain drives that alarm are false alarms no hazard explains (those that stop: a model that reads the
    ego car's halt after a crash as the crash); near misses that alarm during their manoeuvre are the
    harder, partly legitimate ones.
    """
    rows = _as_rows(scores)
    if len(kinds) != rows.shape[0]:
        raise ValueError(f"{len(kinds)} kinds for {rows.shape[0]} clips")
    peaks = rows.max(axis=1)
    out: dict[str, float | int] = {"threshold": float(threshold)}
    for kind in NEGATIVE_KINDS:
        mine = peaks[np.array([k == kind for k in kinds], dtype=bool)]
        if mine.size:
            alarms = int((mine >= threshold).sum())
            out |= {f"{kind}_clips": int(mine.size), f"{kind}_alarms": alarms, f"{kind}_share": alarms / mine.size,
                    f"{kind}_max": float(mine.max())}
    return out


def accident_loss(scores: np.ndarray, labels: np.ndarray, toa_s: np.ndarray, fps: float,
                  num_steps: np.ndarray | None = None) -> float:
    """DRIVE's exp_loss on predictions: the time-weighted cross-entropy every learner's accident head is
    trained with (:func:`drivex.agents.common.accident_exp_loss`), averaged over all steps of all clips.

    Step t (time t / fps) of an accident clip counts ``-exp(-max(0, toa - t/fps - 1)) * log(score)``, of a
    normal clip ``-log(1 - score)``. ``num_steps`` (N,) masks the padding of shorter clips. Lower is better.
    Unlike AP it scores every step's calibration, so a confident false alarm on one normal clip costs as
    much as it hurts a user, and it is averaged over hundreds of steps rather than ranked over a few clips.
    """
    s = _as_rows(scores).astype(np.float64)
    n, t_max = s.shape
    y = np.asarray(labels, dtype=np.float64).reshape(n, 1)
    toa = np.asarray(toa_s, dtype=np.float64).reshape(n, 1)
    t = np.arange(t_max, dtype=np.float64)[None] / float(fps)
    weight = np.where(toa > 0, np.exp(-np.clip(toa - t - 1.0, 0.0, None)), 1.0)
    loss = y * -weight * np.log(s + 1e-6) + (1.0 - y) * -np.log(1.0 - s + 1e-6)
    steps = np.full(n, t_max) if num_steps is None else np.asarray(num_steps).reshape(n)
    mask = np.arange(t_max)[None] < steps[:, None]
    return float(loss[mask].mean()) if mask.any() else math.nan
