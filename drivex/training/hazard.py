"""Training the hazard detector (:mod:`drivex.attention.hazard`) on a synthetic benchmark's hazard boxes.

A sample is one step of a clip from the hazard's onset on whose box is seen: the letterboxed frame, the
previous step's frame, and the cells of G's grid whose centre lies inside the box (or a Gaussian at its
centre, ``target: centre``). The loss is the
per-cell binary cross-entropy with the positives weighted up to balance the negatives; frames are
flipped left-right at random (with their targets). Each epoch is scored on the validation split by the
share of its samples whose detector peak lies inside the box, and the best epoch's weights are kept.
Only ``drivex synth`` benchmarks have the boxes; anything else is refused with the reason.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from drivex.attention.hazard import HazardNet, detector_input, hazard_cells, map_peaks, points_in_boxes, previous_steps
from drivex.attention.saliency import build_saliency_model, load_saliency_weights, save_saliency_weights
from drivex.data.clip import Clip
from drivex.data.datasets import open_dataset, phase_variants
from drivex.env.observer import model_input
from drivex.errors import DataError
from drivex.training.progress import Progress


@dataclass(frozen=True)
class HazardTrainConfig:
    epochs: int = 4
    batch_size: int = 16
    lr: float = 1e-3
    """Peak learning rate of the one-cycle schedule (AdamW)."""
    weight_decay: float = 1e-4
    phases: bool = True
    """Train on every phase of the frame interval (``phase_variants``): up to ``interval`` times the samples."""
    target: str = "box"
    """What the detector is taught to mark: ``box``, every cell whose centre lies inside the hazard's box;
    ``centre``, a Gaussian at the box's centre (a quarter of the box's size across, 1 at its highest cell),
    so that the peak of the map is drawn to the middle of the hazard rather than anywhere inside it."""
    seed: int = 0

    def __post_init__(self) -> None:
        if self.target not in HAZARD_TARGETS:
            raise ValueError(f"target must be one of {', '.join(HAZARD_TARGETS)}, got {self.target!r}")


#: What :attr:`HazardTrainConfig.target` may be.
HAZARD_TARGETS = ("box", "centre")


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
    sample its clip, step, target cells (h, w) and box (4,)."""

    def __init__(self, clips: Sequence[Clip], input_hw: tuple[int, int], map_hw: tuple[int, int],
                 label: str = "loading frames", progress: bool = True, target: str = "box"):
        self.frames: list[np.ndarray] = []
        where, masks, boxes = [], [], []
        for clip in Progress(list(clips), label, enabled=progress):
            ann = clip.annotation
            if ann is None or "hazard_boxes" not in ann:
                raise DataError(f"clip {clip.clip_id} has no hazard boxes: the detector trains on a benchmark "
                                "made by `drivex synth`", clip.video.path)
            b = normalised_boxes(clip, input_hw)
            seen, inside = hazard_cells(b, dangerous_steps(clip), map_hw)
            if not seen.any():
                continue
            self.frames.append(clip.letterboxed_frames(clip.letterbox(input_hw)))
            for t in np.flatnonzero(seen):
                where.append((len(self.frames) - 1, t))
                masks.append(inside[t] if target == "box" else centre_heat(b[t], map_hw))
                boxes.append(b[t])
        self.where = np.asarray(where, dtype=np.int64).reshape(-1, 2)
        self.masks = torch.from_numpy(np.asarray(masks, dtype=np.float32).reshape(-1, *map_hw))[:, None]
        self.boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)

    def __len__(self) -> int:
        return len(self.where)

    def inputs(self, index: np.ndarray) -> torch.Tensor:
        """The detector's input (N, 6, H, W) for the samples ``index``."""
        cur = np.stack([self.frames[c][t] for c, t in self.where[index]])
        prev = np.stack([self.frames[c][max(t - 1, 0)] for c, t in self.where[index]])
        return detector_input(model_input(cur), model_input(prev))


def detect_clip(net: HazardNet, frames: np.ndarray, chunk: int = 32) -> torch.Tensor:
    """(T, H, W, 3) uint8 letterboxed frames of a clip's steps -> the detector's logits (T, 1, h, w)."""
    x = model_input(frames)
    prev = previous_steps(x)
    with torch.no_grad():
        return torch.cat([net(detector_input(x[i:i + chunk], prev[i:i + chunk])) for i in range(0, len(x), chunk)])


def peak_share(net: HazardNet, samples: HazardSamples, batch: int = 32) -> float:
    """Share of ``samples`` whose detector peak lies inside the hazard's box (NaN without samples)."""
    if not len(samples):
        return float("nan")
    net.eval()
    hits = []
    with torch.no_grad():
        for lo in range(0, len(samples), batch):
            idx = np.arange(lo, min(lo + batch, len(samples)))
            hits.append(points_in_boxes(map_peaks(net(samples.inputs(idx))), samples.boxes[idx]))
    return float(np.concatenate(hits).mean())


def train_hazard(data: str | Path, saliency: str | Path, out: str | Path, config: HazardTrainConfig | None = None,
                 interval: int | None = None, progress: bool = True) -> list[dict]:
    """Train a detector from G (``saliency``, a lite G's weights) on ``data``'s training split; keep the epoch
    whose validation peaks lie inside the box most often at ``out``; return each epoch's row."""
    cfg = config or HazardTrainConfig()
    g = build_saliency_model("lite")
    load_saliency_weights(g, saliency)
    net = HazardNet.from_saliency(g, seed=cfg.seed)
    input_hw, map_hw = net.input_shape, net.output_shape
    train_clips = list(open_dataset(data, "training", interval=interval))
    if cfg.phases:
        train_clips = [c for group in phase_variants(data, "training", train_clips, interval) for c in group]
    train = HazardSamples(train_clips, input_hw, map_hw, "loading training frames", progress, cfg.target)
    val = HazardSamples(list(open_dataset(data, "validation", interval=interval)), input_hw, map_hw,
                        "loading validation frames", progress)
    if len(train) < cfg.batch_size:
        raise DataError(f"only {len(train)} training steps show a hazard from its onset on: too few to train "
                        "the detector", data)
    rng = np.random.default_rng(cfg.seed)
    opt = torch.optim.AdamW(net.parameters(), cfg.lr, weight_decay=cfg.weight_decay)
    batches = len(train) // cfg.batch_size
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
            idx = order[k * cfg.batch_size:(k + 1) * cfg.batch_size]
            x, y = train.inputs(idx), train.masks[idx]
            if rng.random() < 0.5:
                x, y = x.flip(3), y.flip(3)
            loss = loss_fn(net(x), y)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            sched.step()
            total += loss.item()
            bar.set(loss=total / (k + 1))
        share = peak_share(net, val)
        rows.append({"epoch": epoch + 1, "loss": total / batches, "val_peak_in_box": share})
        if not share <= best:  # NaN (no validation hazard) keeps the last epoch
            best = share
            save_saliency_weights(net, out, {"config": asdict(cfg), "epoch": epoch + 1, "val_peak_in_box": share,
                                             "trained_on": str(Path(data).resolve()), "saliency": str(saliency)})
    return rows
