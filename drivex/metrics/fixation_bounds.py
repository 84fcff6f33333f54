"""How close *informed* fixation predictors get to the human gaze: a yardstick for the fixation distance.

The ``drive`` protocol's fixation distance compares the fixation an agent predicts at step t with the
human fixation of step t+1. An agent's state (SPEC §3) pools the attention volume over space, so what it
can reach lies between two kinds of predictor scored here exactly as the protocol scores an agent:

``constant``          one point for every step: the median human fixation of a reference split (the
                      best a predictor without any spatial information does, in practice);
``hazard``            the centre of the hazard's box in the current frame from the hazard's onset until
                      the driver would stop pursuing it (to the end for accidents, until half a second
                      after the closest approach for near misses), the constant otherwise: an agent that
                      perceives the hazard perfectly and looks at nothing else;
``previous gaze``     the human fixation of step t itself (the constant where there is none): an agent
                      that knew where the driver looked a step earlier.

``hazard`` needs the synthetic benchmark's annotations; the others work on any data with fixations.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from drivex.data.clip import Clip
from drivex.data.preprocess import Letterbox
from drivex.errors import DataError
from drivex.metrics.accident import fixation_distance

PREDICTORS = ("constant", "hazard", "previous gaze")
NEAR_MISS_PURSUIT_S = 0.5
"""After a near miss's closest approach the simulated driver keeps the hazard in view 0.5-1 s."""


@dataclass(frozen=True)
class FixationBounds:
    """Fixation distance (model-input pixels) of each predictor on one split."""

    input_hw: tuple[int, int]
    constant_xy: tuple[float, float]
    """The constant predictor's point, in input pixels."""
    constant_from: str
    """The split the constant is the median of."""
    distances: dict[str, float]
    """Predictor name -> fixation distance; NaN where it does not apply (no annotations)."""
    target_px: float | None = None
    """A fixation distance to compare with (same pixels), if any."""

    def meets_target(self, name: str) -> bool | None:
        d = self.distances[name]
        return None if self.target_px is None or not np.isfinite(d) else bool(d <= self.target_px)

    def to_dict(self) -> dict:
        """JSON-ready: non-finite distances become None."""
        return {"input_hw": list(self.input_hw), "constant_xy": list(self.constant_xy),
                "constant_from": self.constant_from, "target_px": self.target_px,
                "distance_px": {k: float(v) if np.isfinite(v) else None for k, v in self.distances.items()},
                "meets_target": {k: self.meets_target(k) for k in self.distances}}


def median_fixation(clips: Sequence[Clip], input_hw: tuple[int, int]) -> np.ndarray | None:
    """(2,) median human fixation over all steps that have one, in input pixels; None if no step has one."""
    points = [f[(f > 0).all(axis=1)] for c in clips
              if (f := c.fixations_input(c.letterbox(input_hw))) is not None]
    points = [p for p in points if len(p)]
    return np.median(np.concatenate(points), axis=0) if points else None


def _pursuit_end(ann: dict, clip_frames: int) -> int:
    """First video frame the simulated driver no longer pursues the hazard."""
    if ann["label"] == 1:
        return clip_frames
    return (ann.get("closest_frame") or ann["hazard_onset_frame"]) + int(round(NEAR_MISS_PURSUIT_S * ann["fps"]))


def _hazard_track(clip: Clip, letterbox: Letterbox, fallback: np.ndarray) -> np.ndarray:
    """(T, 2) prediction of the ``hazard`` predictor for each step (for the frame of step t+1)."""
    ann = clip.annotation
    pred = np.broadcast_to(fallback, (clip.num_steps, 2)).copy()
    onset = ann.get("hazard_onset_frame")
    if onset is None:
        return pred
    frames, boxes = list(clip.frame_indices), clip.hazard_boxes()
    end = _pursuit_end(ann, len(ann["hazard_boxes"]))
    for t in range(clip.num_steps - 1):
        box = boxes[t] if t < len(boxes) else None
        if box is not None and onset <= frames[t + 1] < end:
            pred[t] = letterbox.to_input(np.array([(box[0] + box[2]) / 2, (box[1] + box[3]) / 2]))
    return pred


def fixation_bounds(clips: Sequence[Clip], input_hw: tuple[int, int] = (480, 640),
                    reference: Sequence[Clip] | None = None, reference_name: str = "training",
                    target_px: float | None = None) -> FixationBounds:
    """Score the :data:`PREDICTORS` on ``clips`` by the ``drive`` protocol's fixation distance.

    The constant is the median fixation of ``reference`` (the training split, so it is learnable),
    or of ``clips`` themselves when the reference is missing or has no fixations. ``hazard`` is NaN
    unless every clip has a synthetic annotation (real datasets have no hazard boxes).
    """
    clips = list(clips)
    with_hazard = all(c.annotation is not None and "hazard_boxes" in c.annotation for c in clips)
    constant = median_fixation(reference, input_hw) if reference else None
    source = reference_name
    if constant is None:
        constant, source = median_fixation(clips, input_hw), "the scored split itself"
    if constant is None:
        raise DataError("no clip has a ground-truth fixation: fixation distances are undefined")
    steps = max(c.num_steps for c in clips)
    truth = np.zeros((len(clips), steps, 2))
    preds = {name: np.broadcast_to(constant, truth.shape).copy() for name in PREDICTORS}
    for i, clip in enumerate(clips):
        letterbox = clip.letterbox(input_hw)
        fix = clip.fixations_input(letterbox)
        if fix is None:
            continue
        n = clip.num_steps
        truth[i, : n - 1] = fix[1:]  # step t is scored against the fixation of step t+1
        seen = (fix[: n - 1] > 0).all(axis=1)
        preds["previous gaze"][i, : n - 1][seen] = fix[: n - 1][seen]
        if with_hazard:
            preds["hazard"][i, :n] = _hazard_track(clip, letterbox, constant)
    distances = {name: fixation_distance(p, truth) for name, p in preds.items()}
    if not with_hazard:
        distances["hazard"] = float("nan")
    return FixationBounds(tuple(input_hw), (float(constant[0]), float(constant[1])), source, distances, target_px)


def format_bounds(bounds: FixationBounds) -> str:
    """Markdown table of the predictors' distances (and whether each meets the target, if there is one)."""
    h, w = bounds.input_hw
    target_px = bounds.target_px
    head = f"| predictor | fixation distance (px at {h}x{w}) |" + (" meets the target? |" if target_px else "")
    target = f", target <= {target_px:g} px" if target_px else ""
    lines = [f"## Fixation distance of informed predictors ({h}x{w} input{target})",
             "", f"Constant: ({bounds.constant_xy[0]:.0f}, {bounds.constant_xy[1]:.0f}), the median fixation of "
             f"{bounds.constant_from}.", "", head, "|---|---|" + ("---|" if target_px else "")]
    for name in PREDICTORS:
        d = bounds.distances[name]
        cell = "n/a" if np.isnan(d) else f"{d:.1f}"
        meets = bounds.meets_target(name)
        met = "" if not target_px else f" {'n/a' if meets is None else 'yes' if meets else 'no'} |"
        lines.append(f"| {name} | {cell} |{met}")
    return "\n".join(lines) + "\n"
