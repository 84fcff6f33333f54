"""Domain shift: how unlike the training inputs a frame looks to the model, said out loud.

A run remembers what its inputs looked like on its training clips: the features' mean, standard
deviation and the shrunk (Ledoit-Wolf) covariance of the standardised features, in ``RUN/domain.npz``.
Every explained step is then scored by its Mahalanobis distance from them, divided by the distance that
99 % of the steps of *held-out* clips of the training data stay under (the calibration):

    domain_shift = mahalanobis(features) / q99(held-out distances)

So about 1 % of held-out training-like steps score above 1; a clip whose steps score well above 1 on
average is outside what the model was trained on, and its scores deserve little trust.

The features (``texture``, the default) describe the frame's micro-texture: histograms of rotation-invariant
uniform local binary patterns (Ojala, Pietikainen and Maenpaa, 2002; 8 neighbours at radius 1) of the grey
picture at three scales, 3 x 10 numbers (:func:`texture_statistics`). A pattern records only which
neighbours are at least as bright as the centre, so the histograms do not change with exposure, contrast
or any other monotonic change of brightness (what the synthetic world's night, rain and fog mostly are),
while rendered flat shading and the fine clutter of real scenes (foliage, asphalt, signs) differ in them
strongly.

Earlier feature sets are still read and scored as fitted: ``g``, the spatial mean and maximum of each channel
of G's feature volume (2 x 64 numbers), and ``g+image``, those and 17 colour, contrast and texture statistics
(:func:`image_statistics`). G's features told real from synthetic footage mostly by the frame's shape (bars
of a 16:9 frame letterboxed into a 2.4:1 input); once footage is cut to the training aspect they put the real
clips of ``../shared/data/real`` among the held-out synthetic ones (AUROC 0.75 to 0.86). The 17 statistics
measured what the synthetic world itself varies (two held-out synthetic clips at 6.7 and 13).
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
#: What a domain model is fitted on: the frame's :func:`texture_statistics` (``texture``, the default), G's
#: channel means and maxima (``g``) or those and the 17 :func:`image_statistics` (``g+image``); the last two
#: are domain models fitted by earlier versions.
FEATURE_SETS = ("texture", "g", "g+image")
DEFAULT_FEATURES = "texture"
#: How many numbers :func:`image_statistics` gives a frame.
IMAGE_STATISTICS = 17
#: The scales (downsampling factors of the grey picture) :func:`texture_statistics` reads patterns at.
TEXTURE_SCALES = (1, 2, 4)
#: Labels of a rotation-invariant uniform pattern of 8 neighbours: 0-8 (how many neighbours are at least as
#: bright as the centre, for the patterns with at most two 0/1 transitions around the circle) and 9 (the rest).
PATTERN_LABELS = 10
TEXTURE_STATISTICS = PATTERN_LABELS * len(TEXTURE_SCALES)
#: Held-out quantile the distances are divided by.
CALIBRATION_QUANTILE = 0.99


def domain_features(volume: torch.Tensor | None, frames: np.ndarray, region: tuple[int, int, int, int],
                    features: str = DEFAULT_FEATURES) -> np.ndarray:
    """What a frame looks like, float64 rows, one per frame of the letterboxed frames (B, H, W, 3) uint8
    (``region``, (y0, y1, x0, x1), is the unpadded picture in them) and G's feature volume (B, C, h, w)
    (not read for ``texture``: it may be None there):

    - ``texture`` (B, 30): the :func:`texture_statistics` of the picture;
    - ``g`` (B, 2C): each channel of the volume summarised by its spatial mean and max;
    - ``g+image`` (B, 2C + 17): those and the :func:`image_statistics` of the picture.
    """
    if features not in FEATURE_SETS:
        raise ValueError(f"domain features must be one of {', '.join(FEATURE_SETS)}, got {features!r}")
    y0, y1, x0, x1 = region
    if features == "texture":
        return texture_statistics(np.asarray(frames)[:, y0:y1, x0:x1])
    v = volume.float()
    g = torch.cat([v.mean(dim=(2, 3)), v.amax(dim=(2, 3))], dim=1).cpu().double().numpy()
    if features == "g":
        return g
    return np.concatenate([g, image_statistics(np.asarray(frames)[:, y0:y1, x0:x1])], axis=1)


def texture_statistics(frames: np.ndarray) -> np.ndarray:
    """(B, H, W, 3) uint8 RGB -> (B, 30): the share of each rotation-invariant uniform local binary pattern
    (:data:`PATTERN_LABELS` labels, 8 neighbours at radius 1, a neighbour as bright as the centre counts as
    brighter) in the grey picture at full, half and quarter resolution (area-averaged). Each scale's 10
    numbers sum to 1. Any monotonic change of brightness (exposure, contrast, gamma) leaves them as they are."""
    frames = np.asarray(frames)
    out = np.zeros((len(frames), TEXTURE_STATISTICS))
    for i, f in enumerate(frames):
        grey = cv2.cvtColor(np.ascontiguousarray(f), cv2.COLOR_RGB2GRAY)
        h, w = grey.shape
        for j, k in enumerate(TEXTURE_SCALES):
            g = grey if k == 1 else cv2.resize(grey, (max(3, w // k), max(3, h // k)), interpolation=cv2.INTER_AREA)
            out[i, j * PATTERN_LABELS:(j + 1) * PATTERN_LABELS] = _pattern_shares(g)
    return out


def _pattern_shares(grey: np.ndarray) -> np.ndarray:
    """(H, W) uint8 -> (10,) shares of the uniform pattern labels over the pixels with 8 neighbours (a picture
    thinner than 3 pixels, e.g. a letterboxed strip of a very wide video, is extended by repeating its edge)."""
    g = grey.astype(np.int16)
    if min(g.shape) < 3:
        g = np.pad(g, ((0, max(0, 3 - g.shape[0])), (0, max(0, 3 - g.shape[1]))), mode="edge")
    centre = g[1:-1, 1:-1]
    h, w = g.shape
    # the 8 neighbours in circular order, starting top-left and going clockwise
    offsets = ((0, 0), (0, 1), (0, 2), (1, 2), (2, 2), (2, 1), (2, 0), (1, 0))
    bits = np.stack([g[dy:h - 2 + dy, dx:w - 2 + dx] >= centre for dy, dx in offsets])
    transitions = (bits != np.roll(bits, 1, axis=0)).sum(axis=0)
    labels = np.where(transitions <= 2, bits.sum(axis=0), PATTERN_LABELS - 1)
    return np.bincount(labels.ravel(), minlength=PATTERN_LABELS) / labels.size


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
    features: str = DEFAULT_FEATURES
    """Which :data:`FEATURE_SETS` entry the model was fitted on (what :func:`domain_features` must compute)."""

    def expected_size(self, channels: int) -> int:
        """How many numbers :func:`domain_features` gives a frame for the model's feature set and a G with
        ``channels`` feature channels (the texture statistics do not depend on G)."""
        return {"texture": TEXTURE_STATISTICS, "g": 2 * channels, "g+image": 2 * channels + IMAGE_STATISTICS}[
            self.features]

    def fits(self, channels: int) -> bool:
        """Whether the model was fitted on features as long as :meth:`expected_size`."""
        return self.mean.shape[0] == self.expected_size(channels)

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


def fit_domain(train: np.ndarray, held_out: np.ndarray, features: str = DEFAULT_FEATURES) -> DomainModel:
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


def clip_features(env, clips: Iterable, features: str = DEFAULT_FEATURES) -> np.ndarray:
    """Domain features of every step of ``clips``, through ``env``'s frame and bottom-up caches."""
    rows = []
    for clip in clips:
        frames = env.frames_of(clip)
        region = env.letterbox(clip).image_region(frames.shape[1:3])
        volume = None if features == "texture" else env.bottom_up_of(clip).volume  # no G pass where none is read
        rows.append(domain_features(volume, frames, region, features))
    return np.concatenate(rows) if rows else np.zeros((0, 0))
