"""The per-step explanation record that the headless core produces and ``viewers/`` consumes.

The core never imports a viewer; a viewer only needs this module and NumPy. Maps are min-max
normalised to [0, 1] at the saliency model's output resolution (1/8 of the model input, e.g. 60x80);
``viewers`` stretch them over the frame. Points are (x, y) pixels.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from drivex.errors import DrivexError

#: A clip whose mean domain shift exceeds this is far outside what its model was trained on.
DOMAIN_SHIFT_WARN = 1.5
#: How a video whose aspect ratio is not the training footage's is fitted into the model input
#: (:class:`drivex.explain.runner.VideoExplainer`): ``crop`` (the default) cuts it, centred, to the training
#: aspect first, so the agent sees the geometry it was trained on (a 16:9 dashcam loses rows above and
#: below for a model trained on DADA's 2.4:1); ``pad`` letterboxes the whole frame as it is.
FITS = ("crop", "pad")


def require_fit(fit: str) -> None:
    """:class:`DrivexError` unless ``fit`` is one of :data:`FITS` (the CLI's choices check it before this)."""
    if fit not in FITS:
        raise DrivexError(f"fit must be one of {', '.join(FITS)}, not {fit!r}")


@dataclass(frozen=True)
class GroundTruth:
    """What is known about the clip, when it comes with annotations."""

    toa_s: float | None = None
    """Time of accident in seconds from the start of the explained stream (None: no accident / unknown)."""
    label: int | None = None
    """1 accident clip, 0 none, None unknown."""


@dataclass(frozen=True)
class ExplanationRecord:
    """One agent step on one video frame.

    Shapes: ``frame`` (H, W, 3) uint8 RGB at the video's own size; ``bottom_up``, ``top_down``,
    ``fused`` (h, w) float32 in [0, 1] (model output resolution).
    """

    step: int
    """Agent step index (0-based)."""
    frame_index: int
    """Index of the frame in the source video."""
    time_s: float
    """Time of the frame in the video, seconds."""
    frame: np.ndarray
    bottom_up: np.ndarray
    top_down: np.ndarray
    """S_td. At step 0 there is no fixation yet; it equals ``bottom_up`` there."""
    fused: np.ndarray
    fusion_weight: float
    """Weight of the top-down map in the fusion (DAF: min(m, previous score); 0 at step 0)."""
    fixation_input_xy: tuple[float, float]
    """Fixation the agent chose at this step (it shapes the *next* top-down map), model-input pixels."""
    fixation_video_xy: tuple[float, float]
    """The same point in source-video pixels."""
    score: float
    """Accident score in [0, 1]."""
    gt_fixation_video_xy: tuple[float, float] | None = None
    """Human fixation at this frame in video pixels, None when absent (not (0, 0))."""
    hazard_box: tuple[float, float, float, float] | None = None
    """(x1, y1, x2, y2) video pixels of the object that causes the accident, synthetic data only."""
    domain_shift: float | None = None
    """How unlike the run's training inputs this frame looks to G (1 = the 99th percentile of held-out
    training-like frames; see :mod:`drivex.explain.domain`); None when the run has no domain model."""
    member_scores: tuple[float, ...] = ()
    """An ensemble's record: each member's own accident score (``score`` is their mean); empty for one agent."""
    extra: dict[str, float] = field(default_factory=dict)
    """Further per-step numbers worth showing (e.g. critic value)."""
    detector: np.ndarray | None = None
    """(h, w) float32 in [0, 1]: the image hazard detector's probability per cell, on the maps' grid, for a
    run whose state has the ``hazard`` part (its peak is where that part reads motion); None otherwise."""
