"""Saliency-map metrics SIM, CC, KLD and NSS (SPEC §7), following pysaliency's definitions.

All maps are (H, W) arrays of any real dtype, computed in float64. ``pred`` is the model's map, ``gt``
the human attention map; KLD takes the ground truth as the reference distribution, KL(gt || pred).

- A map becomes a density by shifting it to a zero minimum when it has negative values, adding a
  minimum value (0 for SIM, 1e-6 for KLD as in the MIT benchmark) and dividing by its sum; an all-zero
  map becomes uniform.
- CC of a constant map (either side) is 0: a map without variance carries no information.
- NSS with no valid fixation is NaN, and batched means skip NaN maps.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

KLD_MINIMUM = 1e-6
"""Added to every pixel before normalising in KLD (MIT benchmark constant)."""
KLD_EPS = 2.2204e-16
"""Log and quotient regularisation of KLD (MIT benchmark: MATLAB's eps)."""


def to_density(saliency_map: np.ndarray, minimum_value: float = 0.0) -> np.ndarray:
    """(H, W) float64 map summing to 1 (see the module docstring)."""
    smap = np.asarray(saliency_map, dtype=np.float64)
    low = smap.min()
    if low < 0:
        smap = smap - low
    smap = smap + minimum_value
    total = smap.sum()
    if total > 0:
        return smap / total
    return np.full(smap.shape, 1.0 / smap.size)


def sim(pred: np.ndarray, gt: np.ndarray) -> float:
    """Similarity: sum over pixels of min(density_pred, density_gt), in [0, 1] (1 = identical)."""
    _check_pair(pred, gt)
    return float(np.minimum(to_density(pred), to_density(gt)).sum())


def cc(pred: np.ndarray, gt: np.ndarray) -> float:
    """Pearson correlation of the two maps, in [-1, 1]; 0 when either map is constant."""
    _check_pair(pred, gt)
    a = np.asarray(pred, dtype=np.float64).ravel()
    b = np.asarray(gt, dtype=np.float64).ravel()
    a = a - a.mean()
    b = b - b.mean()
    std_a, std_b = a.std(), b.std()
    if std_a == 0 or std_b == 0:
        return 0.0
    return float(np.mean((a / std_a) * (b / std_b)))


def kld(pred: np.ndarray, gt: np.ndarray) -> float:
    """KL(gt || pred) = sum gt * log(eps + gt / (pred + eps)) over the two densities (0 = identical)."""
    _check_pair(pred, gt)
    p = to_density(pred, KLD_MINIMUM)
    q = to_density(gt, KLD_MINIMUM)
    return float(np.sum(q * np.log(KLD_EPS + q / (p + KLD_EPS))))


def valid_fixations(fixations_xy: np.ndarray) -> np.ndarray:
    """(K', 2) int rows of ``fixations_xy`` (K, 2) without a negative value (padding rows)."""
    fix = np.asarray(fixations_xy, dtype=np.float64).reshape(-1, 2)
    keep = (fix >= 0).all(axis=1) & np.isfinite(fix).all(axis=1)
    return fix[keep].astype(np.int64)


def nss(pred: np.ndarray, fixations_xy: np.ndarray) -> float:
    """Mean over fixations of the z-scored map ((S - mean) / std; std 0 leaves S - mean); NaN if none.

    ``fixations_xy`` (K, 2) (x, y) pixels of ``pred``; rows with a negative value are ignored, others
    are truncated to int and must lie inside the map.
    """
    smap = np.asarray(pred, dtype=np.float64)
    if smap.ndim != 2:
        raise ValueError(f"a saliency map must be (H, W), got shape {smap.shape}")
    fix = valid_fixations(fixations_xy)
    if fix.size == 0:
        return math.nan
    h, w = smap.shape
    outside = (fix[:, 0] >= w) | (fix[:, 1] >= h)
    if outside.any():
        x, y = (float(v) for v in fix[outside][0])
        raise ValueError(f"fixation ({x:g}, {y:g}) lies outside the {w}x{h} map")
    z = smap - smap.mean()
    std = smap.std()
    if std > 0:
        z = z / std
    return float(z[fix[:, 1], fix[:, 0]].mean())


def center_bias_map(h: int, w: int, sigma_fraction: float = 0.25) -> np.ndarray:
    """(h, w) float64 Gaussian centre prior with peak 1; sigma = ``sigma_fraction`` * each side.

    The classic "where drivers look anyway" baseline a saliency model must beat.
    """
    ys = (np.arange(h) - (h - 1) / 2) / (sigma_fraction * h)
    xs = (np.arange(w) - (w - 1) / 2) / (sigma_fraction * w)
    return np.exp(-0.5 * (ys[:, None] ** 2 + xs[None, :] ** 2))


def resize_map(saliency_map: np.ndarray, shape_hw: tuple[int, int]) -> np.ndarray:
    """Bilinear resize of an (H, W) map to ``shape_hw`` (used to bring predictions to the gt size)."""
    import cv2

    smap = np.asarray(saliency_map, dtype=np.float32)
    if smap.shape == tuple(shape_hw):
        return smap
    return cv2.resize(smap, (int(shape_hw[1]), int(shape_hw[0])), interpolation=cv2.INTER_LINEAR)


@dataclass(frozen=True)
class SaliencyScores:
    """Means over ``n`` maps; ``nss`` is None without fixations (NaN maps skipped)."""

    sim: float
    cc: float
    kld: float
    nss: float | None
    n: int

    def to_dict(self) -> dict[str, float | int | None]:
        def clean(v: float | None) -> float | None:
            return None if v is None or not math.isfinite(v) else float(v)

        return {"sim": clean(self.sim), "cc": clean(self.cc), "kld": clean(self.kld),
                "nss": clean(self.nss), "n": self.n}


def saliency_scores(preds: np.ndarray, gts: np.ndarray,
                    fixations: np.ndarray | Sequence[np.ndarray] | None = None) -> SaliencyScores:
    """Mean SIM, CC, KLD (and NSS when ``fixations`` (N, K, 2) are given) over N map pairs.

    Shapes: ``preds`` (N, h, w), ``gts`` (N, H, W); a prediction of another size is resized to its gt's
    size first, and fixations are pixels of the gt map.
    """
    if len(preds) != len(gts) or len(preds) == 0:
        raise ValueError(f"need as many predicted as ground-truth maps (and at least one), got "
                         f"{len(preds)} and {len(gts)}")
    if fixations is not None and len(fixations) != len(gts):
        raise ValueError(f"fixations are given for {len(fixations)} maps, expected {len(gts)}")
    rows = []
    for i, (pred, gt) in enumerate(zip(preds, gts, strict=True)):
        pred = resize_map(pred, gt.shape)
        fix_nss = nss(pred, fixations[i]) if fixations is not None else math.nan
        rows.append((sim(pred, gt), cc(pred, gt), kld(pred, gt), fix_nss))
    table = np.array(rows)
    nss_values = table[:, 3][np.isfinite(table[:, 3])]
    mean_nss = float(nss_values.mean()) if nss_values.size else (None if fixations is None else math.nan)
    return SaliencyScores(float(table[:, 0].mean()), float(table[:, 1].mean()), float(table[:, 2].mean()),
                          mean_nss, len(rows))


def _check_pair(pred: np.ndarray, gt: np.ndarray) -> None:
    if np.shape(pred) != np.shape(gt) or np.ndim(pred) != 2:
        raise ValueError(f"maps must be (H, W) of the same shape, got {np.shape(pred)} and {np.shape(gt)}")
