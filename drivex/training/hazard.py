"""Training the hazard detector (:mod:`drivex.attention.hazard`) on a synthetic benchmark's hazard boxes.

A sample is one step of a clip from the hazard's onset on whose box is seen: the letterboxed frame, the
previous step's frame, and the cells of G's grid whose centre lies inside the box (or a Gaussian at its
centre, ``target: centre``). The loss is the
per-cell binary cross-entropy with the positives weighted up to balance the negatives; frames are
flipped left-right at random (with their targets). With ``negatives`` a share of each batch is drawn from
the steps that show no hazard (before its onset, with the hazard out of view, or in a clip without one),
with nothing marked, so that the detector's highest probability says *whether* there is a hazard as well
as where. Each epoch is scored on the validation split by the share of its samples whose detector peak lies
inside the box (and, with negatives, by how well its highest probability tells the two kinds of step apart),
and the best epoch's weights are kept.
Only ``drivex synth`` benchmarks have the boxes; anything else is refused with the reason.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch
from torch import nn

from drivex.attention.hazard import HazardNet, detector_input, hazard_cells, map_peaks, points_in_boxes, previous_steps
from drivex.attention.saliency import build_saliency_model, load_saliency_weights, save_saliency_weights
from drivex.data.clip import Clip
from drivex.data.datasets import open_dataset, phase_variants
from drivex.env.observer import model_input
from drivex.errors import DataError, DrivexError
from drivex.training.progress import Progress

if TYPE_CHECKING:
    from drivex.training.recipe import Recipe


@dataclass(frozen=True)
class HazardTrainConfig:
    epochs: int = 4
    batch_size: int = 16
    lr: float = 1e-3
    """Peak learning rate of the one-cycle schedule (AdamW)."""
    weight_decay: float = 1e-4
    phases: bool = True
    """Train on every phase of the frame interval (``phase_variants``): up to ``interval`` times the samples."""
    stride: int = 8
    """The detector's grid: 8 (G's) or 4 (twice as fine, for the small, far hazards)."""
    negatives: float = 0.0
    """Share of each batch drawn from the steps without a seen hazard (nothing marked); 0 trains on the
    hazard's steps alone. An epoch is one pass over the hazard's steps either way."""
    target: str = "box"
    """What the detector is taught to mark: ``box``, every cell whose centre lies inside the hazard's box;
    ``centre``, a Gaussian at the box's centre (a quarter of the box's size across, 1 at its highest cell),
    so that the peak of the map is drawn to the middle of the hazard rather than anywhere inside it."""
    seed: int = 0

    def __post_init__(self) -> None:
        if self.target not in HAZARD_TARGETS:
            raise ValueError(f"target must be one of {', '.join(HAZARD_TARGETS)}, got {self.target!r}")
        if not 0.0 <= self.negatives < 1.0:
            raise ValueError(f"negatives is a share of the batch in [0, 1), got {self.negatives}")
        if round(self.batch_size * self.negatives) >= self.batch_size:
            raise ValueError(f"negatives={self.negatives} leaves no hazard step in a batch of {self.batch_size}")


#: What :attr:`HazardTrainConfig.target` may be.
HAZARD_TARGETS = ("box", "centre")


def recipe_hazard_config(recipe: Recipe) -> HazardTrainConfig:
    """The detector training a recipe's ``hazard`` section asks for (after G, from a lite G); a one-line
    :class:`DrivexError` for what it cannot train (the section's own ranges are checked when it is loaded)."""
    h = recipe.hazard
    if recipe.saliency.model != "lite":
        raise DrivexError("the hazard detector starts from a lite G: set saliency.model: lite")
    try:
        return HazardTrainConfig(epochs=h.epochs, stride=h.stride, negatives=h.negatives, seed=recipe.seed)
    except ValueError as e:
        raise DrivexError(f"hazard.{e}") from None


def require_hazard_boxes(clip: Clip, why: str = "the detector trains on a benchmark made by `drivex synth`") -> None:
    """A :class:`DataError` naming ``clip`` unless its annotation has hazard boxes; ``why`` says what needs them."""
    ann = clip.annotation
    if ann is None or "hazard_boxes" not in ann:
        raise DataError(f"clip {clip.clip_id} has no hazard boxes: {why}", clip.video.path)


def centre_heat(box: np.ndarray, map_hw: tuple[int, int]) -> np.ndarray:
    """(h, w) a Gaussian at the centre of ``box`` (x0, y0, x1, y1 normalised), its sigma a quarter of the box's
    size (at least half a cell), scaled so that its highest cell is 1."""
    h, w = map_hw
    xs, ys = (np.arange(w) + 0.5) / w, (np.arange(h) + 0.5) / h
    sx, sy = max((box[2] - box[0]) / 4, 0.5 / w), max((box[3] - box[1]) / 4, 0.5 / h)
    cx, cy = (box[0] + box[2]) / 2, (box[1] + box[3]) / 2
    heat = np.exp(-((xs[None, :] - cx) ** 2 / (2 * sx ** 2) + (ys[:, None] - cy) ** 2 / (2 * sy ** 2)))
    return heat / heat.max()


def normalised_boxes(clip: Clip, input_hw: tuple[int, int]) -> np.ndarray:
    """(T, 4) the clip's hazard box per step in the letterboxed input, normalised to [0, 1]; nan where unseen."""
    lb = clip.letterbox(input_hw)
    boxes = np.full((clip.num_steps, 4), np.nan)
    for t, b in enumerate(clip.hazard_boxes() or []):
        if b is not None:
            corners = lb.to_input(np.array([[b[0], b[1]], [b[2], b[3]]], np.float64))
            boxes[t] = (corners / [input_hw[1], input_hw[0]]).reshape(-1)
    return boxes


def dangerous_steps(clip: Clip) -> np.ndarray:
    """(T,) the steps from the hazard's onset on (none for a clip without a manoeuvre)."""
    onset = (clip.annotation or {}).get("hazard_onset_frame")
    frames = np.asarray(clip.frame_indices)
    return frames >= onset if onset is not None else np.zeros(len(frames), bool)


class HazardSamples:
    """The seen-hazard steps of some clips: per clip its letterboxed frames (T, H, W, 3) uint8, and for every
    sample its clip, step, target cells (h, w) and box (4,); with ``negatives`` also every other step of
    every clip (:attr:`negative`, clip and step)."""

    def __init__(self, clips: Sequence[Clip], input_hw: tuple[int, int], map_hw: tuple[int, int],
                 label: str = "loading frames", progress: bool = True, target: str = "box",
                 negatives: bool = False):
        self.frames: list[np.ndarray] = []
        where, masks, boxes, others = [], [], [], []
        for clip in Progress(list(clips), label, enabled=progress):
            require_hazard_boxes(clip)
            b = normalised_boxes(clip, input_hw)
            seen, inside = hazard_cells(b, dangerous_steps(clip), map_hw)
            if not (seen.any() or negatives):
                continue
            self.frames.append(clip.letterboxed_frames(clip.letterbox(input_hw)))
            k = len(self.frames) - 1
            for t in np.flatnonzero(seen):
                where.append((k, t))
                masks.append(inside[t] if target == "box" else centre_heat(b[t], map_hw))
                boxes.append(b[t])
            if negatives:
                others.extend((k, t) for t in np.flatnonzero(~seen))
        self.where = np.asarray(where, dtype=np.int64).reshape(-1, 2)
        self.negative = np.asarray(others, dtype=np.int64).reshape(-1, 2)
        self.masks = torch.from_numpy(np.asarray(masks, dtype=np.float32).reshape(-1, *map_hw))[:, None]
        self.boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)

    def __len__(self) -> int:
        return len(self.where)

    def inputs(self, index: np.ndarray, negative: bool = False) -> torch.Tensor:
        """The detector's input (N, 6, H, W) for the samples ``index`` (of :attr:`negative` if ``negative``)."""
        steps = (self.negative if negative else self.where)[index]
        cur = np.stack([self.frames[c][t] for c, t in steps])
        prev = np.stack([self.frames[c][max(t - 1, 0)] for c, t in steps])
        return detector_input(model_input(cur), model_input(prev))


def detect_clip(net: HazardNet, frames: np.ndarray, chunk: int = 32) -> torch.Tensor:
    """(T, H, W, 3) uint8 letterboxed frames of a clip's steps -> the detector's logits (T, 1, h, w)."""
    x = model_input(frames)
    prev = previous_steps(x)
    with torch.no_grad():
        return torch.cat([net(detector_input(x[i:i + chunk], prev[i:i + chunk])) for i in range(0, len(x), chunk)])


def _batches(n: int, batch: int):
    return (np.arange(lo, min(lo + batch, n)) for lo in range(0, n, batch))


def validation_row(net: HazardNet, samples: HazardSamples, negatives: bool, batch: int = 32) -> dict:
    """An epoch's validation figures, from one pass over ``samples``: ``val_peak_in_box``, the share of its
    hazard steps whose detector peak lies inside the box, and with ``negatives`` ``val_confidence_auc``, the
    AUROC of the highest logit between those steps and the :attr:`~HazardSamples.negative` ones, i.e.
    whether the detector's confidence tells a step with a hazard from one without (NaN without steps)."""
    from sklearn.metrics import roc_auc_score

    net.eval()
    with torch.no_grad():
        hazard = [net(samples.inputs(idx)) for idx in _batches(len(samples), batch)]
        others = [net(samples.inputs(idx, negative=True)).flatten(1).amax(1)
                  for idx in _batches(len(samples.negative) if negatives else 0, batch)]
    maps = torch.cat(hazard) if hazard else None
    row = {"val_peak_in_box": float("nan") if maps is None else
           float(points_in_boxes(map_peaks(maps), samples.boxes).mean())}
    if negatives:
        row["val_confidence_auc"] = float("nan") if maps is None or not others else float(roc_auc_score(
            np.r_[np.ones(len(maps)), np.zeros(len(samples.negative))],
            torch.cat([maps.flatten(1).amax(1), *others]).numpy()))
    return row


def train_hazard(data: str | Path, saliency: str | Path, out: str | Path, config: HazardTrainConfig | None = None,
                 interval: int | None = None, progress: bool = True) -> list[dict]:
    """Train a detector from G (``saliency``, a lite G's weights) on ``data``'s training split; keep the epoch
    whose validation peaks lie inside the box most often at ``out``; return each epoch's row."""
    cfg = config or HazardTrainConfig()
    from drivex.attention.saliency.weights import read_saliency_meta

    shape = read_saliency_meta(saliency).get("input_shape")
    g = build_saliency_model("lite", tuple(shape) if shape else None)  # the detector sees what G sees
    load_saliency_weights(g, saliency)
    net = HazardNet.from_saliency(g, seed=cfg.seed, stride=cfg.stride)
    input_hw, map_hw = net.input_shape, net.output_shape
    train_clips = list(open_dataset(data, "training", interval=interval))
    if cfg.phases:
        train_clips = [c for group in phase_variants(data, "training", train_clips, interval) for c in group]
    with_negatives = cfg.negatives > 0
    train = HazardSamples(train_clips, input_hw, map_hw, "loading training frames", progress, cfg.target,
                          with_negatives)
    val = HazardSamples(list(open_dataset(data, "validation", interval=interval)), input_hw, map_hw,
                        "loading validation frames", progress, negatives=with_negatives)
    n_neg = round(cfg.batch_size * cfg.negatives)
    n_pos = cfg.batch_size - n_neg
    if with_negatives and not len(train.negative):
        raise DataError("the training split has no step without a seen hazard to draw negatives from", data)
    if len(train) < n_pos:
        raise DataError(f"only {len(train)} training steps show a hazard from its onset on: too few to train "
                        "the detector", data)
    rng = np.random.default_rng(cfg.seed)
    opt = torch.optim.AdamW(net.parameters(), cfg.lr, weight_decay=cfg.weight_decay)
    batches = len(train) // n_pos
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, cfg.lr, total_steps=cfg.epochs * batches)
    positive = float(train.masks.mean())
    loss_fn = nn.BCEWithLogitsLoss(pos_weight=torch.tensor((1.0 - positive) / positive))
    rows, best = [], -1.0
    for epoch in range(cfg.epochs):
        net.train()
        order = rng.permutation(len(train))
        bar = Progress(range(batches), f"hazard detector, epoch {epoch + 1}/{cfg.epochs}", enabled=progress)
        total = 0.0
        for k in bar:
            idx = order[k * n_pos:(k + 1) * n_pos]
            x, y = train.inputs(idx), train.masks[idx]
            if n_neg:  # steps without a hazard: nothing is marked
                x = torch.cat([x, train.inputs(rng.integers(0, len(train.negative), n_neg), negative=True)])
                y = torch.cat([y, y.new_zeros((n_neg, *y.shape[1:]))])
            if rng.random() < 0.5:
                x, y = x.flip(3), y.flip(3)
            loss = loss_fn(net(x), y)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            sched.step()
            total += loss.item()
            bar.set(loss=total / (k + 1))
        rows.append({"epoch": epoch + 1, "loss": total / batches, **validation_row(net, val, with_negatives)})
        share = rows[-1]["val_peak_in_box"]
        if not share <= best:  # NaN (no validation hazard) keeps the last epoch
            best = share
            save_saliency_weights(net, out, {"config": asdict(cfg), "stride": cfg.stride, **rows[-1],
                                             "trained_on": str(Path(data).resolve()), "saliency": str(saliency)})
    return rows
