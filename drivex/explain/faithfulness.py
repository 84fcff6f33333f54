"""Deletion / insertion faithfulness of the agent's fused attention (tracker issue 6).

Does the fused map S_t (SPEC §3) point at the pixels the accident score depends on? For each clip:

1. Run the agent normally (deterministic actions, the loop of :class:`drivex.explain.runner.VideoExplainer`:
   top-down map at the previous fixation, fusion, state, action) and keep S_t of every step, and the
   clip's *unmasked score*: its mean accident score over steps.
2. Rank the *image* pixels of each frame (the letterbox padding is never masked and never counted) by
   S_t, upsampled bilinearly from the map's 1/8 resolution to the input's, highest first; ties are broken
   in a seeded random order. The reference ranking does the same with a uniform random map drawn per
   step at the map's resolution, so both masks have the same granularity (blobs of about 8 pixels, not
   salt-and-pepper noise that a CNN reacts to differently).
3. For each fraction f, let top_f be the ``round(f * n_image_pixels)`` best-ranked pixels of each frame.
   *Deletion* replaces top_f by the mean colour (0 in the standardised input); *insertion* starts from a
   fully masked frame (every image pixel at the mean colour) and restores only top_f. The agent is then
   run again over the whole masked clip: it picks its own fixations on the masked frames (top-down map,
   fusion weight and LSTM all follow), while the ranking stays the one from the unmasked run.
   The recorded value is again the clip's mean accident score over steps.

Curves are the mean over clips of that score versus f; their areas are trapezoids over the given
fractions. Faithful attention gives a deletion area *below* the random ranking's (removing what it
looks at hurts the score sooner) and an insertion area *above* it (restoring it brings the score back
sooner). By construction deletion at f = 0 and insertion at f = 1 are the unmasked run, and deletion at
f = 1 equals insertion at f = 0 (both frames fully masked); those runs are made once and shared.

**Which clips.** The headline curves average *accident* clips only. The score is the agent's evidence
for an accident; a non-accident clip ideally scores near 0 from the start, so it has nothing for
deletion to remove and no evidence for insertion to restore, and averaging such clips in would only
flatten both curves towards the floor. When the selection has to include non-accident clips (the split
has fewer accident clips than requested), they are run as well and reported separately (``negatives``),
where a falling deletion curve means the attention also explains the agent's false alarms.

**Attention on the hazard** (drivex's synthetic benchmark, which knows the hazard's box) is measured on
the unmasked run's fused maps cropped to the image, with :func:`drivex.metrics.hazard.hazard_attention`.

Cost: one pass of the observer and learner per masked variant; all variants of a clip (both kinds, both
rankings, every fraction) run as one batch of "clips" step by step.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import torch
import torch.nn.functional as F

from drivex.agents import zero_lstm_state
from drivex.attention.motion import input_to_uint8
from drivex.data.clip import Clip
from drivex.data.preprocess import Letterbox
from drivex.env.observer import model_input
from drivex.errors import DrivexError
from drivex.metrics.hazard import hazard_attention
from drivex.report.plots import FaithfulnessCurves
from drivex.runs import LoadedRun
from drivex.training.progress import Progress

DEFAULT_FRACTIONS = (0.0, 0.1, 0.25, 0.5, 0.75, 1.0)
KINDS = ("deletion", "insertion")
RANKINGS = ("attention", "random")
MAX_BATCH = 32
"""Masked variants run together at most; more fractions run in several passes (bounded memory)."""

_trapezoid = getattr(np, "trapezoid", None) or np.trapz  # numpy < 2 only has trapz


# ----------------------------------------------------------------------------------------- results ---


@dataclass(frozen=True)
class ClipFaithfulness:
    """One clip's mean accident scores, per kind and ranking: ``scores[kind][ranking]`` (K,)."""

    clip_id: str
    label: int
    n_steps: int
    score: float
    """Mean score of the unmasked run."""
    scores: dict[str, dict[str, np.ndarray]]
    hazard_attention: float | None = None
    """Mean fused attention on the hazard over chance (None: no hazard box)."""

    def to_json(self) -> dict[str, Any]:
        return {"clip_id": self.clip_id, "label": self.label, "n_steps": self.n_steps, "score": self.score,
                **{kind: {r: _floats(v) for r, v in per.items()} for kind, per in self.scores.items()},
                "hazard_attention": self.hazard_attention}


@dataclass(frozen=True)
class FaithfulnessResult:
    """Per-clip scores under deletion / insertion, and their curves over the accident clips."""

    fractions: np.ndarray
    """(K,) ascending, in [0, 1]."""
    clips: list[ClipFaithfulness]
    seed: int

    def _group(self, accident: bool) -> list[ClipFaithfulness]:
        return [c for c in self.clips if (c.label == 1) == accident]

    def curve(self, kind: str, ranking: str, accident: bool = True) -> np.ndarray:
        """(K,) mean over the (accident or other) clips of the mean score; NaN when there is none."""
        group = self._group(accident)
        if not group:
            return np.full(len(self.fractions), math.nan)
        return np.mean([c.scores[kind][ranking] for c in group], axis=0)

    def area(self, kind: str, ranking: str, accident: bool = True) -> float:
        """Trapezoid area under :meth:`curve` over the fractions."""
        return float(_trapezoid(self.curve(kind, ranking, accident), self.fractions))

    @property
    def hazard_attention(self) -> float | None:
        """Mean over clips with a hazard box of their mean attention on it over chance (1 = chance)."""
        values = [c.hazard_attention for c in self.clips if c.hazard_attention is not None]
        return float(np.mean(values)) if values else None

    def _summary(self, accident: bool) -> dict[str, Any]:
        return {
            **{kind: {r: _floats(self.curve(kind, r, accident)) for r in RANKINGS} for kind in KINDS},
            "area": {f"{kind}_{r}": _float(self.area(kind, r, accident)) for kind in KINDS for r in RANKINGS},
            "n_clips": len(self._group(accident)),
        }

    def to_json(self) -> dict[str, Any]:
        """The ``faithfulness.json`` object; headline curves over accident clips, others in ``negatives``."""
        return {"fractions": _floats(self.fractions), **self._summary(True),
                "negatives": self._summary(False) if self._group(False) else None,
                "hazard_attention": self.hazard_attention, "seed": self.seed,
                "clips": [c.to_json() for c in self.clips]}

    def curves(self) -> FaithfulnessCurves:
        """The accident clips' curves for :func:`drivex.report.plots.plot_faithfulness`."""
        return FaithfulnessCurves(
            self.fractions, self.curve("deletion", "attention"), self.curve("insertion", "attention"),
            label="fused attention",
            reference={"random order": (self.curve("deletion", "random"), self.curve("insertion", "random"))})


def _float(x: float) -> float | None:
    """JSON has no NaN: undefined values become null."""
    return float(x) if math.isfinite(x) else None


def _floats(values: Iterable[float]) -> list[float | None]:
    return [_float(float(v)) for v in values]


# ----------------------------------------------------------------------------------------- rollout ---


class Rollout(NamedTuple):
    scores: torch.Tensor
    """(B, T) accident score of each variant at each step."""
    fused: torch.Tensor | None
    """(T, h, w) fused maps of variant 0 when recorded, else None."""


KeepFn = Callable[[int], torch.Tensor]
"""Step t -> (B, 1, new_h, new_w) float: 1 keeps an image pixel, 0 sets it to the mean colour."""


@torch.no_grad()
def rollout(agent: LoadedRun, letterbox: Letterbox, frames: torch.Tensor, keep: KeepFn | None = None,
            batch: int = 1, record_maps: bool = False) -> Rollout:
    """Run the agent deterministically over ``frames`` (T, 3, H, W) standardised, as ``batch`` variants.

    Variant b sees at step t the frame with its image pixels multiplied by ``keep(t)[b]`` (0 is the mean
    colour in the standardised input); the padding is left as it is. The step loop follows
    :class:`drivex.explain.runner.VideoExplainer`: S = S_bu at the first step, then the top-down map at
    the previous step's fixation, fused with the previous score's weight.
    """
    observer, learner = agent.observer, agent.learner
    device = frames.device
    y0, x0 = letterbox.offset_y, letterbox.offset_x
    y1, x1 = y0 + letterbox.new_h, x0 + letterbox.new_w
    lstm = zero_lstm_state(batch, learner.config.network.hidden, device)
    prev_fix = prev_score = prev_frame = history = None
    scores, fused = [], []
    for t in range(frames.shape[0]):
        x = frames[t:t + 1].expand(batch, -1, -1, -1)
        if keep is not None:
            mask = keep(t).to(device=device, dtype=frames.dtype)
            assert mask.shape == (batch, 1, y1 - y0, x1 - x0), f"keep mask {tuple(mask.shape)}"
            x = x.clone()
            x[:, :, y0:y1, x0:x1] *= mask
        bu = observer.bottom_up(x)
        td = None if prev_fix is None else observer.top_down(x, prev_fix)
        # motion is read from the masked frames too: what is deleted cannot move either
        frame = input_to_uint8(x) if observer.needs_motion else None
        obs = observer.observe(bu, td, prev_score, fixation_xy=prev_fix, flow=observer.motion(prev_frame, frame),
                               history=history)
        prev_frame, history = frame, obs.history
        action, lstm = learner.act(obs.state, lstm, explore=False)
        score = ((action[:, 0] + 1) / 2).clamp(0, 1)
        points = letterbox.action_to_point(action[:, 1:].double().cpu().numpy())
        prev_fix = torch.as_tensor(points, dtype=torch.float32, device=device)
        prev_score = score
        scores.append(score)
        if record_maps:
            fused.append(obs.fused[0, 0])
    return Rollout(torch.stack(scores, dim=1), torch.stack(fused) if record_maps else None)


# ----------------------------------------------------------------------------------------- ranking ---


def pixel_ranks(maps: torch.Tensor, letterbox: Letterbox, generator: torch.Generator) -> torch.Tensor:
    """Rank of every image pixel under each map, 0 = most attended: (T, h, w) -> (T, new_h * new_w) int64.

    Maps cover the whole input at the saliency resolution; they are upsampled bilinearly to the input,
    cropped to the image, and sorted in descending order with ties in a random (seeded) order.
    """
    y0, x0 = letterbox.offset_y, letterbox.offset_x
    up = F.interpolate(maps[:, None].float().cpu(), size=(letterbox.in_h, letterbox.in_w), mode="bilinear",
                       align_corners=False)
    values = up[:, 0, y0:y0 + letterbox.new_h, x0:x0 + letterbox.new_w].reshape(maps.shape[0], -1)
    n = values.shape[1]
    ranks = torch.empty(values.shape, dtype=torch.long)
    positions = torch.arange(n)
    for t, v in enumerate(values):
        shuffle = torch.randperm(n, generator=generator)
        order = shuffle[torch.argsort(v[shuffle], descending=True, stable=True)]
        ranks[t, order] = positions
    return ranks


def pixel_counts(fractions: np.ndarray, n_pixels: int) -> np.ndarray:
    """Pixels masked at each fraction, ``round(f * n)`` (K,)."""
    return np.rint(np.asarray(fractions, dtype=np.float64) * n_pixels).astype(np.int64)


class Variant(NamedTuple):
    """A masked re-run: keep image pixels ranked below ``count`` (insertion) or from ``count`` on (deletion)."""

    ranking: int
    """Index into :data:`RANKINGS`."""
    count: int
    insertion: bool


def _keep_fn(variants: Sequence[Variant], ranks: torch.Tensor, letterbox: Letterbox) -> KeepFn:
    """keep(t) (B, 1, new_h, new_w) for ``variants`` under ``ranks`` (T, n_rankings, n) on the CPU."""
    which = torch.tensor([v.ranking for v in variants])
    counts = torch.tensor([v.count for v in variants])[:, None]
    insertion = torch.tensor([v.insertion for v in variants])[:, None]

    def keep(t: int) -> torch.Tensor:
        top = ranks[t, which] < counts  # (B, n): the best-ranked `count` pixels
        return (top == insertion).float().view(len(variants), 1, letterbox.new_h, letterbox.new_w)

    return keep


# ------------------------------------------------------------------------------------------- clips ---


def select_clips(clips: Iterable[Clip], n: int) -> list[Clip]:
    """Up to ``n`` clips, accident clips first, each group in dataset order."""
    clips = list(clips)
    return ([c for c in clips if c.label == 1] + [c for c in clips if c.label != 1])[:n]


def check_fractions(fractions: Sequence[float]) -> np.ndarray:
    """(K,) float64; at least two strictly increasing values in [0, 1], else a DrivexError."""
    values = np.asarray(list(fractions), dtype=np.float64)
    given = ", ".join(f"{v:g}" for v in values.ravel())
    if values.ndim != 1 or len(values) < 2:
        raise DrivexError(f"need at least two fractions for a curve, got {given}")
    if not np.isfinite(values).all() or values.min() < 0 or values.max() > 1:
        raise DrivexError(f"fractions must lie in [0, 1], got {given}")
    if np.any(np.diff(values) <= 0):
        raise DrivexError(f"fractions must be strictly increasing, got {given}")
    return values


def _clip_frames(clip: Clip, letterbox: Letterbox, device: torch.device) -> torch.Tensor:
    return model_input(clip.letterboxed_frames(letterbox), device)


def _clip_hazard(clip: Clip, letterbox: Letterbox, fused: torch.Tensor) -> float | None:
    boxes = clip.hazard_boxes()
    if boxes is None or not any(b is not None for b in boxes):
        return None
    t = fused.shape[0]
    boxes = (list(boxes) + [None] * t)[:t]
    y0, y1, x0, x1 = letterbox.image_region(tuple(fused.shape[-2:]))
    ha = hazard_attention(fused[:, y0:y1, x0:x1].cpu().numpy(), boxes, clip.video_size)
    return ha.mean if ha.n_scored else None


def clip_faithfulness(agent: LoadedRun, clip: Clip, fractions: np.ndarray, generator: torch.Generator,
                      max_batch: int = MAX_BATCH) -> ClipFaithfulness:
    """Deletion and insertion scores of one clip under the attention and the random ranking."""
    device = next(agent.observer.model.parameters()).device
    width, height = clip.video_size
    letterbox = Letterbox(height, width, *agent.input_shape)
    frames = _clip_frames(clip, letterbox, device)
    base = rollout(agent, letterbox, frames, record_maps=True)
    base_score = float(base.scores.mean())
    random_maps = torch.rand(base.fused.shape, generator=generator)
    ranks = torch.stack([pixel_ranks(base.fused, letterbox, generator),
                         pixel_ranks(random_maps, letterbox, generator)], dim=1)  # (T, 2, n)
    n = ranks.shape[-1]
    counts = pixel_counts(fractions, n)

    # Nothing masked (deletion of 0, insertion of all) is the base run; everything masked (deletion of
    # all, insertion of none) does not depend on the ranking: one shared run. The rest are variants.
    full_mask = Variant(0, 0, True)
    variants: list[Variant] = [full_mask]
    slots: dict[tuple[str, str, int], Variant | None] = {}
    for kind in KINDS:
        for r, ranking in enumerate(RANKINGS):
            for k, count in enumerate(counts):
                insertion = kind == "insertion"
                if count == (n if insertion else 0):
                    slots[kind, ranking, k] = None
                elif count == (0 if insertion else n):
                    slots[kind, ranking, k] = full_mask
                else:
                    slots[kind, ranking, k] = Variant(r, int(count), insertion)
                    variants.append(slots[kind, ranking, k])
    variants = list(dict.fromkeys(variants))  # fractions that round to the same count run once
    mean_score: dict[Variant, float] = {}
    for start in range(0, len(variants), max_batch):
        group = variants[start:start + max_batch]
        run = rollout(agent, letterbox, frames, _keep_fn(group, ranks, letterbox), batch=len(group))
        mean_score.update(zip(group, run.scores.mean(dim=1).tolist(), strict=True))
    scores = {kind: {ranking: np.array([base_score if slots[kind, ranking, k] is None
                                        else mean_score[slots[kind, ranking, k]] for k in range(len(counts))])
                     for ranking in RANKINGS} for kind in KINDS}
    return ClipFaithfulness(clip.clip_id, int(clip.label), int(frames.shape[0]), base_score, scores,
                            _clip_hazard(clip, letterbox, base.fused))


def faithfulness_curves(agent: LoadedRun, clips: Sequence[Clip], fractions: Sequence[float] = DEFAULT_FRACTIONS,
                        seed: int = 0, progress: bool = False) -> FaithfulnessResult:
    """Deletion / insertion curves of ``agent``'s accident score over ``clips`` (see the module docstring).

    ``clips`` must hold at least one accident clip (the headline curves average those); others are
    reported separately. The random ranking and the tie-breaking are seeded per clip by (seed, index).
    """
    fractions = check_fractions(fractions)
    if seed < 0:
        raise DrivexError(f"seed must be >= 0, got {seed}")
    clips = list(clips)
    if not clips:
        raise DrivexError("no clips to measure faithfulness on")
    if not any(c.label == 1 for c in clips):
        raise DrivexError("no accident clip among the clips: deletion/insertion of the accident score needs one")
    bar = Progress(clips, "faithfulness", enabled=progress)
    results = []
    for index, clip in enumerate(bar):
        generator = torch.Generator().manual_seed(int(np.random.SeedSequence([seed, index]).generate_state(1)[0]))
        results.append(clip_faithfulness(agent, clip, fractions, generator))
        bar.set(score=results[-1].score)
    return FaithfulnessResult(fractions, results, seed)
