"""Domain shift: how unlike the training inputs a frame looks to the model, said out loud.

A run remembers what its inputs looked like on its training clips: the features' mean, standard
deviation and the shrunk (Ledoit-Wolf) covariance of the standardised features, in ``RUN/domain.npz``.
Every explained step is then scored by its Mahalanobis distance from them, divided by the distance that
99 % of the steps of *held-out* clips of the training data stay under (the calibration):

    domain_shift = mahalanobis(features) / q99(held-out distances)

So about 1 % of held-out training-like steps score above 1; a clip whose steps score well above 1 on
average is outside what the model was trained on, and its scores deserve little trust. The features are
the spatial mean and maximum of each channel of G's feature volume V (2 x 64 numbers: what the scene
looks like to G, not where the agent looked).

Domain models fitted by earlier drivex versions also held 17 colour, contrast and texture statistics of the
frame (``features = "g+image"``); they are still read and scored as fitted. The statistics were dropped
because they measure what the synthetic world itself varies (night, rain, fog, exposure): on the bundled
model's benchmark they put two held-out *synthetic* clips at 6.7 and 13 while the real clips of
``../shared/data/real`` stayed below 1 on them, so the clip-level AUROC of real against held-out
synthetic clips was 0.92 with them and 1.0 with G's features alone (1.0 either way on the current world).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch

from drivex.errors import WeightsError
from drivex.explain.records import DOMAIN_SHIFT_WARN  # noqa: F401  (re-exported: the warning level)
from drivex.io.atomic import atomic_path

DOMAIN = "domain.npz"
#: What a domain model is fitted on: G's channel means and maxima (``g``, the default), or those and the
#: 17 :func:`image_statistics` (``g+image``, domain models fitted by earlier versions).
FEATURE_SETS = ("g", "g+image")
#: How many numbers :func:`image_statistics` gives a frame.
IMAGE_STATISTICS = 17
#: Held-out quantile the distances are divided by.
CALIBRATION_QUANTILE = 0.99


def domain_features(volume: torch.Tensor, frames: np.ndarray, region: tuple[int, int, int, int],
                    features: str = "g") -> np.ndarray:
    """What a frame looks like, (B, 2C) float64: G's feature volume (B, C, h, w) summarised by each
    channel's spatial mean and max. With ``features="g+image"`` (B, 2C + 17): also the
    :func:`image_statistics` of the letterboxed frames (B, H, W, 3) uint8 inside ``region``
    (y0, y1, x0, x1), the unpadded image."""
    if features not in FEATURE_SETS:
        raise ValueError(f"domain features must be one of {', '.join(FEATURE_SETS)}, got {features!r}")
    v = volume.float()
    g = torch.cat([v.mean(dim=(2, 3)), v.amax(dim=(2, 3))], dim=1).cpu().double().numpy()
    if features == "g":
        return g
    y0, y1, x0, x1 = region
    return np.concatenate([g, image_statistics(np.asarray(frames)[:, y0:y1, x0:x1])], axis=1)


def image_statistics(frames: np.ndarray) -> np.ndarray:
    """(B, H, W, 3) uint8 RGB -> (B, 17): colour, contrast and texture statistics a renderer rarely gets right.

    Colour mean and std per channel, saturation and brightness mean and std, colourfulness (Hasler and
    Suesstrunk), the shares of near-black and near-white pixels, and the mean gradient and Laplacian
    magnitude of the grey image at two scales (fine texture and noise versus flat shading).
    """
    out = []
    for f in frames:
        h, w = f.shape[:2]
        small = cv2.resize(f, (192, max(8, round(192 * h / w))), interpolation=cv2.INTER_AREA).astype(np.float32)
        rgb = small.reshape(-1, 3) / 255.0
        hsv = cv2.cvtColor(small / 255.0, cv2.COLOR_RGB2HSV).reshape(-1, 3)
        rg, yb = rgb[:, 0] - rgb[:, 1], 0.5 * (rgb[:, 0] + rgb[:, 1]) - rgb[:, 2]
        colourful = np.hypot(rg.std(), yb.std()) + 0.3 * np.hypot(rg.mean(), yb.mean())
        grey = cv2.cvtColor(small, cv2.COLOR_RGB2GRAY) / 255.0
        texture = []
        for g in (grey, cv2.resize(grey, (48, max(4, grey.shape[0] // 4)), interpolation=cv2.INTER_AREA)):
            gx, gy = cv2.Sobel(g, cv2.CV_32F, 1, 0), cv2.Sobel(g, cv2.CV_32F, 0, 1)
            texture += [float(np.hypot(gx, gy).mean()), float(np.abs(cv2.Laplacian(g, cv2.CV_32F)).mean())]
        out.append([*rgb.mean(0), *rgb.std(0), hsv[:, 1].mean(), hsv[:, 1].std(), hsv[:, 2].mean(),
                    hsv[:, 2].std(), colourful, float((grey < 16 / 255).mean()), float((grey > 240 / 255).mean()),
                    *texture])
    return np.asarray(out, dtype=np.float64).reshape(len(frames), IMAGE_STATISTICS)


@dataclass(frozen=True)
class DomainModel:
    """Mean and precision of the training features, and the held-out calibration."""

    mean: np.ndarray
    """(D,) mean feature of the training steps."""
    std: np.ndarray
    """(D,) their standard deviation: features are standardised first, so that the shrinkage (towards a
    multiple of the identity) treats G's activations and the image statistics alike."""
    precision: np.ndarray
    """(D, D) inverse of the shrunk covariance of the standardised features."""
    scale: float
    """Held-out distance at :data:`CALIBRATION_QUANTILE`: distances are divided by it."""
    held_out_quantiles: np.ndarray
    """(3,) domain shift of held-out steps at the 50th, 95th and 99th percentile (the last is 1)."""
    n_train: int
    n_held_out: int
    features: str = "g"
    """Which :data:`FEATURE_SETS` entry the model was fitted on (what :func:`domain_features` must compute)."""

    def fits(self, channels: int) -> bool:
        """Whether the model was fitted on the features of a G with ``channels`` feature channels."""
        return self.mean.shape[0] == 2 * channels + (IMAGE_STATISTICS if self.features == "g+image" else 0)

    def distance(self, features: np.ndarray) -> np.ndarray:
        """(N, D) -> (N,) Mahalanobis distances."""
        d = (np.asarray(features, dtype=np.float64) - self.mean) / self.std
        return np.sqrt(np.maximum(np.einsum("nd,de,ne->n", d, self.precision, d), 0.0))

    def score(self, features: np.ndarray) -> np.ndarray:
        """(N, D) -> (N,) domain shift (1 = the held-out 99th percentile)."""
        return self.distance(features) / self.scale

    def save(self, path: str | Path) -> None:
        with atomic_path(Path(path), suffix=".npz") as tmp:
            np.savez(tmp, mean=self.mean, std=self.std, precision=self.precision, scale=np.float64(self.scale),
                     held_out_quantiles=self.held_out_quantiles, n_train=self.n_train, n_held_out=self.n_held_out,
                     features=np.str_(self.features))


def fit_domain(train: np.ndarray, held_out: np.ndarray, features: str = "g") -> DomainModel:
    """Fit on training features (N, D) and calibrate on held-out ones (M, D), both from ``features``."""
    from sklearn.covariance import LedoitWolf

    train, held_out = np.asarray(train, np.float64), np.asarray(held_out, np.float64)
    if len(train) < 2 or len(held_out) < 1:
        raise ValueError(f"domain model needs >= 2 training and >= 1 held-out steps, got {len(train)}, "
                         f"{len(held_out)}")
    mean, std = train.mean(axis=0), train.std(axis=0)
    std = np.where(std > 1e-8, std, 1.0)  # a constant feature (e.g. a dead channel) counts as unit-scaled
    lw = LedoitWolf(assume_centered=True).fit((train - mean) / std)
    model = DomainModel(mean, std, lw.precision_, 1.0, np.ones(3), len(train), len(held_out), features)
    distances = model.distance(held_out)
    scale = float(np.quantile(distances, CALIBRATION_QUANTILE))
    scale = scale if scale > 0 else 1.0
    quantiles = np.quantile(distances, (0.5, 0.95, CALIBRATION_QUANTILE)) / scale
    return DomainModel(mean, std, lw.precision_, scale, quantiles, len(train), len(held_out), features)


def load_domain(path: str | Path) -> DomainModel | None:
    """The run's domain model, or None when it has none (runs from before drivex 0.2, imported DRIVE runs)."""
    path = Path(path)
    if not path.exists():
        return None
    try:
        with np.load(path, allow_pickle=False) as npz:
            # a file without "features" is from an earlier version: G's features and the image statistics
            features = str(npz["features"]) if "features" in npz.files else "g+image"
            model = DomainModel(npz["mean"], npz["std"], npz["precision"], float(npz["scale"]),
                                npz["held_out_quantiles"], int(npz["n_train"]), int(npz["n_held_out"]), features)
    except (KeyError, ValueError, OSError, EOFError) as e:
        raise WeightsError(f"{path}: not a drivex domain model ({type(e).__name__})") from None
    if model.features not in FEATURE_SETS:
        raise WeightsError(f"{path}: unknown domain features {model.features!r} (a newer drivex wrote it?)")
    d = model.mean.shape[0]
    finite = all(np.isfinite(a).all() for a in (model.mean, model.std, model.precision)) and np.isfinite(model.scale)
    if model.precision.shape != (d, d) or model.std.shape != (d,) or not finite or model.scale <= 0 or (
            model.std <= 0).any():
        raise WeightsError(f"{path}: domain model has wrong shapes or non-finite values")
    return model


def clip_features(env, clips: Iterable, features: str = "g") -> np.ndarray:
    """Domain features of every step of ``clips``, through ``env``'s frame and bottom-up caches."""
    rows = []
    for clip in clips:
        frames = env.frames_of(clip)
        region = env.letterbox(clip).image_region(frames.shape[1:3])
        rows.append(domain_features(env.bottom_up_of(clip).volume, frames, region, features))
    return np.concatenate(rows) if rows else np.zeros((0, 0))
