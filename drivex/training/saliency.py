"""Supervised training and evaluation of the saliency model G on a dataset's attention maps.

Frames and maps are letterboxed exactly like the agent's input (so the model learns in the geometry it
is used in), maps are brought to the model's 1/8 output resolution, and fixations to its pixels.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import numpy as np
import torch
from torch import nn

from drivex.attention.fusion import minmax_normalise
from drivex.attention.saliency import build_saliency_model, load_saliency_weights, save_saliency_weights
from drivex.data.clip import Clip
from drivex.distributed import DistContext
from drivex.env.observer import model_input
from drivex.errors import DataError, DrivexError
from drivex.io.atomic import atomic_path
from drivex.metrics.saliency import center_bias_map, saliency_scores
from drivex.training.augment import jitter_appearance
from drivex.training.progress import Progress


class SaliencySamples:
    """Frames (N, H, W, 3) uint8 in input space, maps (N, h, w) float32, fixations (N, 1, 2) in map pixels
    and ``boxes`` (N, 4): each frame's picture (y0, x0, h, w) inside its letterbox."""

    def __init__(self, clips: list[Clip], input_shape: tuple[int, int], output_shape: tuple[int, int],
                 progress: bool = True):
        frames, maps, fixations, boxes = [], [], [], []
        for clip in Progress(clips, "loading frames", enabled=progress):
            lb = clip.letterbox(input_shape)
            if clip.salmap_path is None:
                raise DataError("clip has no attention-map video (salmap_videos) to train on", clip.video.path)
            for frame in clip.frames():
                frames.append(lb.pad_image(frame.rgb))
                boxes.append((lb.offset_y, lb.offset_x, lb.new_h, lb.new_w))
            for m in clip.attention_maps():
                maps.append(cv2.resize(lb.pad_image(m), (output_shape[1], output_shape[0]),
                                       interpolation=cv2.INTER_AREA))
            fix = clip.fixations_input(lb)
            fix = np.zeros((clip.num_steps, 2)) if fix is None else fix
            scale = np.array([output_shape[1] / input_shape[1], output_shape[0] / input_shape[0]])
            # (0, 0) marks "none"; NSS ignores negative rows, so none -> (-1, -1).
            fixations.append(np.where(fix[:, :1] > 0, fix * scale, -1.0)[:, None, :])
        self.frames = np.stack(frames)
        self.maps = np.stack(maps).astype(np.float32)
        self.fixations = np.concatenate(fixations)
        self.boxes = np.asarray(boxes, dtype=np.int64).reshape(-1, 4)

    def __len__(self) -> int:
        return len(self.frames)


# -- losses (differentiable; the metrics module has the NumPy reference definitions) ---------------------
def mlnet_loss(pred: torch.Tensor, gt: torch.Tensor, prior: torch.Tensor) -> torch.Tensor:
    """DRIVE's MLNet loss: ``mean((P/max P - y)^2 / (1 - y + 0.1)) + sum((1 - prior)^2) / (h w)``.

    The weighting makes errors on attended pixels (y near 1) count about ten times more.
    """
    p = pred / (pred.flatten(1).amax(dim=1).view(-1, 1, 1, 1) + 1e-8)
    data = ((p - gt) ** 2 / (1.0 - gt + 0.1)).mean()
    return data + ((1.0 - prior) ** 2).sum() / gt[0, 0].numel()


def _density(x: torch.Tensor) -> torch.Tensor:
    flat = x.flatten(1)
    return flat / (flat.sum(dim=1, keepdim=True) + 1e-8)


def kld_loss(pred: torch.Tensor, gt: torch.Tensor, prior: torch.Tensor) -> torch.Tensor:
    """KL divergence of the predicted density from the ground-truth density (gt as reference)."""
    eps = 2.2204e-16
    p, q = _density(pred), _density(gt)
    return (q * torch.log(eps + q / (p + eps))).sum(dim=1).mean()


def cc_loss(pred: torch.Tensor, gt: torch.Tensor, prior: torch.Tensor) -> torch.Tensor:
    """``1 - CC`` (Pearson correlation of the maps)."""
    p, q = pred.flatten(1), gt.flatten(1)
    p, q = p - p.mean(dim=1, keepdim=True), q - q.mean(dim=1, keepdim=True)
    cc = (p * q).sum(dim=1) / (p.norm(dim=1) * q.norm(dim=1) + 1e-8)
    return (1.0 - cc).mean()


LOSSES: dict[str, Callable[[torch.Tensor, torch.Tensor, torch.Tensor], torch.Tensor]] = {
    "mlnet": mlnet_loss,
    "kld": kld_loss,
    "cc": cc_loss,
    "kld+cc": lambda p, g, pr: kld_loss(p, g, pr) + cc_loss(p, g, pr),
}


@dataclass(frozen=True)
class SaliencyTrainConfig:
    """Supervised training of G."""

    model: str = "lite"
    """Saliency model name (``lite`` or ``mlnet``)."""
    input_shape: tuple[int, int] | None = None
    """Model input (H, W); the model's default when None."""
    loss: str = "kld+cc"
    """``kld+cc`` (default), ``kld``, ``cc``, or ``mlnet`` (DRIVE's). On sparse gaze maps the MLNet loss,
    being invariant to the map's scale after division by its max, lets the output sink to zero; KLD+CC
    keeps it a distribution and trains reliably."""
    epochs: int = 6
    batch_size: int = 8
    lr: float = 1e-3
    weight_decay: float = 1e-5
    interval: int = 10
    """Every K-th frame of each clip is used (the clips are opened with this interval)."""
    flip: bool = True
    """Random horizontal flips (frame and map together)."""
    augment: bool = False
    """Appearance randomisation of every training frame (exposure, white balance, contrast, saturation,
    tone, blur, sensor noise, JPEG: :mod:`drivex.training.augment`), for a G that transfers to cameras
    other than the renderer's. Validation frames are left as they are."""
    seed: int = 0
    max_clips: int | None = None
    """Use at most this many clips per split (quick runs)."""
    init_weights: str | None = None
    """Start from these weights (a drivex checkpoint, DRIVE's mlnet_25.pth, or a VGG-16 state dict)."""

    def __post_init__(self) -> None:
        if self.loss not in LOSSES:
            raise DrivexError(f"unknown saliency loss {self.loss!r} (choose from {', '.join(LOSSES)})")


@torch.no_grad()
def predict_maps(model: nn.Module, frames: np.ndarray, batch_size: int = 16) -> np.ndarray:
    """(N, H, W, 3) uint8 input-space frames -> (N, h, w) min-max normalised predicted maps."""
    model.eval()
    out = []
    for lo in range(0, len(frames), batch_size):
        sal, _ = model(model_input(frames[lo:lo + batch_size]))
        out.append(minmax_normalise(sal)[:, 0].numpy())
    return np.concatenate(out)


def evaluate_maps(preds: np.ndarray, samples: SaliencySamples) -> dict[str, float | None]:
    return saliency_scores(preds, samples.maps, samples.fixations).to_dict()


def center_bias_scores(samples: SaliencySamples) -> dict[str, float | None]:
    """The centre-bias baseline on the same maps (a Gaussian at the centre of the map)."""
    h, w = samples.maps.shape[1:]
    cb = np.broadcast_to(center_bias_map(h, w), samples.maps.shape)
    return saliency_scores(cb, samples.maps, samples.fixations).to_dict()


def _save_state(path: Path, model: nn.Module, optimiser: torch.optim.Optimizer, epoch: int,
                rng: np.random.Generator, best_cc: float) -> None:
    with atomic_path(path) as tmp:
        torch.save({"model": model.state_dict(), "optimiser": optimiser.state_dict(), "epoch": epoch,
                    "rng": json.dumps(rng.bit_generator.state), "best_cc": best_cc,
                    "torch_rng": torch.get_rng_state()}, tmp)


def train_saliency(train_clips: list[Clip], val_clips: list[Clip], out: Path, config: SaliencyTrainConfig,
                   resume: bool = False, progress: bool = True, dist: DistContext | None = None) -> dict:
    """Train G; writes ``out/{last,best}.pt`` (weights), ``state.pt`` (resume), ``metrics.jsonl``, ``config.json``.

    Returns the best validation metrics, with the centre-bias baseline beside them. With ``dist`` of
    several processes (torchrun) the model is wrapped in DistributedDataParallel, each rank trains on
    its shard of the clips (the same number of batches on every rank), and rank 0 alone validates and
    writes; ranks > 0 draw their flips from their own seed (a resume restarts that stream).
    """
    dist = dist or DistContext()
    torch.manual_seed(config.seed)
    model = build_saliency_model(config.model, config.input_shape)
    if config.init_weights and not (resume and (out / "state.pt").is_file()):  # a resumed state replaces them
        load_saliency_weights(model, config.init_weights)
    input_shape, output_shape = tuple(model.input_shape), tuple(model.output_shape)
    train = SaliencySamples(dist.shard(train_clips), input_shape, output_shape, progress and dist.is_main)
    val = SaliencySamples(val_clips, input_shape, output_shape, progress and dist.is_main)
    progress = progress and dist.is_main
    net = model
    if dist.world_size > 1:
        net = nn.parallel.DistributedDataParallel(model)  # broadcasts rank 0's weights; all-reduces gradients
    optimiser = torch.optim.Adam(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    rng = np.random.default_rng(config.seed if dist.is_main else [config.seed, dist.rank])
    out.mkdir(parents=True, exist_ok=True)
    state_path, log_path = out / "state.pt", out / "metrics.jsonl"
    start_epoch, best_cc = 0, -math.inf
    if resume:
        if not state_path.exists():
            raise DrivexError(f"{state_path}: nothing to resume (no state file)")
        state = torch.load(state_path, weights_only=False)
        model.load_state_dict(state["model"])
        optimiser.load_state_dict(state["optimiser"])
        if dist.is_main:
            rng.bit_generator.state = json.loads(state["rng"])
        torch.set_rng_state(state["torch_rng"])
        start_epoch, best_cc = state["epoch"], state["best_cc"]
    elif dist.is_main:
        log_path.unlink(missing_ok=True)
    if dist.is_main:
        with atomic_path(out / "config.json") as tmp:
            tmp.write_text(json.dumps(asdict(config) | {"input_shape": list(input_shape), "world_size":
                                                        dist.world_size}, indent=2))
    baseline = center_bias_scores(val)
    loss_fn = LOSSES[config.loss]
    best = None
    for epoch in range(start_epoch, config.epochs):
        model.train()
        order = rng.permutation(len(train))
        batches = [order[i:i + config.batch_size] for i in range(0, len(order), config.batch_size)]
        batches = batches[:min(dist.gather(len(batches)))]  # DDP: every rank runs the same number of steps
        bar = Progress(batches, f"epoch {epoch + 1}/{config.epochs}", enabled=progress)
        losses = []
        for idx in bar:
            frames = train.frames[idx]
            if config.augment:
                frames = jitter_appearance(frames, train.boxes[idx], rng)
            x, y = model_input(frames), torch.from_numpy(train.maps[idx])[:, None]
            if config.flip and rng.random() < 0.5:
                x, y = x.flip(-1), y.flip(-1)
            pred, _ = net(x)
            loss = loss_fn(pred, y, model.prior)
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            losses.append(loss.item())
            bar.set(loss=float(np.mean(losses[-20:])))
        if dist.world_size > 1:
            losses = [float(np.mean(dist.gather(float(np.mean(losses)))))]
        if not dist.is_main:
            continue
        metrics = evaluate_maps(predict_maps(model, val.frames), val)
        row = {"epoch": epoch + 1, "loss": float(np.mean(losses)), "train_frames": len(train) * dist.world_size,
               **{f"val/{k}": v for k, v in metrics.items()}}
        with open(log_path, "a") as f:
            f.write(json.dumps(row) + "\n")
        meta = {"model": config.model, "input_shape": list(input_shape), "epoch": epoch + 1, "val": metrics}
        save_saliency_weights(model, out / "last.pt", meta=meta)
        cc = -math.inf if metrics["cc"] is None else metrics["cc"]
        if cc > best_cc or not (out / "best.pt").exists():
            best_cc, best = cc, metrics
            save_saliency_weights(model, out / "best.pt", meta=meta)
        _save_state(state_path, model, optimiser, epoch + 1, rng, best_cc)
    dist.barrier()
    if not dist.is_main:
        return {}
    if best is None:  # resumed a finished run: report what best.pt holds
        model_best = build_saliency_model(config.model, input_shape)
        load_saliency_weights(model_best, out / "best.pt")
        best = evaluate_maps(predict_maps(model_best, val.frames), val)
    return {"model": best, "center_bias": baseline}


def load_model(path: str | Path, name: str | None = None, input_shape: tuple[int, int] | None = None) -> nn.Module:
    """A saliency model with the weights at ``path``; name and input shape default from its metadata.

    DRIVE's ``mlnet_25.pth`` has no metadata: it is an ``mlnet`` at 480x640.
    """
    from drivex.attention.saliency.weights import read_saliency_meta

    meta = read_saliency_meta(path)
    model = build_saliency_model(name or meta.get("name") or "mlnet", input_shape or meta.get("input_shape") or None)
    load_saliency_weights(model, path)
    return model.eval()
