"""The report's figures, each drawn from arrays into one PNG (atomically written).

``matplotlib.figure.Figure`` objects with the Agg canvas are used instead of ``pyplot`` so that no
global backend state is touched and nothing tries to open a window.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from drivex.io.atomic import atomic_path
from drivex.metrics.accident import PRCurve
from drivex.report.tables import BASELINE_TITLES

DPI = 110
_trapezoid = getattr(np, "trapezoid", None) or np.trapz  # numpy < 2 only has trapz
MODEL_STYLE = {"color": "C0", "linewidth": 2.2, "marker": "o", "markersize": 4}
BASELINE_STYLES = {
    "random": {"color": "0.45", "linestyle": "--", "marker": "x"},
    "all_positive": {"color": "C3", "linestyle": ":", "marker": "^"},
    "all_negative": {"color": "C2", "linestyle": "-.", "marker": "v"},
}


@dataclass(frozen=True)
class FaithfulnessCurves:
    """Deletion / insertion curves: model score versus the fraction of pixels removed / restored.

    Shapes: ``fractions`` (K,) in [0, 1]; ``deletion`` and ``insertion`` (K,) scores. ``label`` names
    the attention being tested (e.g. "fused attention"); ``reference`` optional curves (e.g. random
    order) drawn dashed for comparison, name -> (deletion (K,), insertion (K,)).
    """

    fractions: np.ndarray
    deletion: np.ndarray
    insertion: np.ndarray
    label: str = "attention"
    reference: Mapping[str, tuple[np.ndarray, np.ndarray]] | None = None


def _new_figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: str | Path) -> Path:
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    return path


def _style(name: str) -> dict:
    return MODEL_STYLE if name not in BASELINE_STYLES else BASELINE_STYLES[name]


def plot_pr_curves(curves: Mapping[str, PRCurve], path: str | Path, title: str) -> Path:
    """Precision versus recall of the AP curve for each named curve (model first, then baselines)."""
    fig = _new_figure(6.0, 4.6)
    ax = fig.add_subplot()
    for name, curve in curves.items():
        label = f"{BASELINE_TITLES.get(name, name)} (AP {100 * curve.ap:.1f}%)"
        ax.plot(curve.recall, curve.precision, label=label, **_style(name))
    # Limits a little below 0 so the all-negative baseline's point at (0, 0) stays visible.
    ax.set(xlim=(-0.02, 1.02), ylim=(-0.02, 1.02), xlabel="recall", ylabel="precision", title=title)
    ax.axvline(0.8, color="k", linewidth=0.8, linestyle="--")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower left", fontsize=8)
    return _save(fig, path)


def plot_tta_recall(curves: Mapping[str, PRCurve], fps: float, path: str | Path, title: str) -> Path:
    """Time-to-accident (classic protocol's Time', seconds) versus recall."""
    fig = _new_figure(6.0, 4.6)
    ax = fig.add_subplot()
    for name, curve in curves.items():
        ax.plot(curve.recall, curve.lead_steps / fps, label=BASELINE_TITLES.get(name, name), **_style(name))
    ax.set(xlim=(-0.02, 1.02), xlabel="recall", ylabel="time to accident (s)", title=title)
    ax.set_ylim(bottom=-0.05)
    ax.axvline(0.8, color="k", linewidth=0.8, linestyle="--")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", fontsize=8)
    return _save(fig, path)


def plot_score_timelines(scores: np.ndarray, labels: np.ndarray, toa_s: np.ndarray, fps: float,
                         path: str | Path, threshold: float = 0.5, names: Sequence[str] | None = None,
                         max_clips: int = 12, columns: int = 3) -> Path:
    """A grid of per-clip score timelines with the threshold and the accident time.

    Shapes: ``scores`` (N, T), ``labels`` (N,), ``toa_s`` (N,). Shows up to ``max_clips`` clips, accident
    clips first, so both kinds appear when the test set is large.
    """
    order = _timeline_order(labels, max_clips)
    rows = max(1, math.ceil(len(order) / columns))
    fig = _new_figure(4.2 * columns, 2.3 * rows)
    time_s = np.arange(scores.shape[1]) / fps
    for k, i in enumerate(order):
        ax = fig.add_subplot(rows, columns, k + 1)
        accident = labels[i] > 0
        ax.plot(time_s, scores[i], color="C3" if accident else "C0", linewidth=1.6)
        ax.axhline(threshold, color="k", linewidth=0.8, linestyle="--")
        if accident:
            ax.axvline(toa_s[i], color="C3", linewidth=1.2)
            ax.axvspan(toa_s[i], time_s[-1] if time_s.size else toa_s[i], color="C3", alpha=0.12)
        name = names[i] if names is not None else f"clip {i}"
        ax.set_title(f"{name}  ({'accident' if accident else 'no accident'})", fontsize=9)
        ax.set_ylim(-0.03, 1.03)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
        if k % columns == 0:
            ax.set_ylabel("score", fontsize=8)
        if k >= len(order) - columns:
            ax.set_xlabel("time (s)", fontsize=8)
    fig.suptitle("Accident score per step (dashed: threshold; red line: accident time)", fontsize=10)
    return _save(fig, path)


def _timeline_order(labels: np.ndarray, max_clips: int) -> list[int]:
    positives = [int(i) for i in np.flatnonzero(labels > 0)]
    negatives = [int(i) for i in np.flatnonzero(labels <= 0)]
    # Accident clips first, but keep at least half the grid for the others when there are enough.
    share = max(max_clips // 2, max_clips - len(negatives))
    chosen = positives[:share]
    return chosen + negatives[: max_clips - len(chosen)]


def plot_fixation_errors(pred_fixations: np.ndarray, gt_fixations: np.ndarray, path: str | Path) -> Path:
    """Histogram of per-step Euclidean fixation errors (px) on steps with a true fixation (x > 0)."""
    has = gt_fixations[..., 0] > 0
    errors = np.linalg.norm((pred_fixations[has] - gt_fixations[has]).astype(np.float64), axis=-1)
    fig = _new_figure(6.0, 4.0)
    ax = fig.add_subplot()
    if errors.size:
        ax.hist(errors, bins=min(40, max(5, errors.size // 5)), color="C0", alpha=0.85)
        ax.axvline(errors.mean(), color="C3", linewidth=1.5, label=f"mean {errors.mean():.1f} px")
        ax.legend(fontsize=8)
    else:
        ax.text(0.5, 0.5, "no step has a ground-truth fixation", ha="center", transform=ax.transAxes)
    ax.set(xlabel="fixation error (px, model input)", ylabel="steps",
           title=f"Fixation error on {errors.size} steps with a human fixation")
    ax.grid(alpha=0.3)
    return _save(fig, path)


def plot_faithfulness(curves: FaithfulnessCurves, path: str | Path) -> Path:
    """Deletion (lower area is better) and insertion (higher is better) curves side by side."""
    fig = _new_figure(9.0, 3.8)
    for k, (kind, values) in enumerate((("deletion", curves.deletion), ("insertion", curves.insertion))):
        ax = fig.add_subplot(1, 2, k + 1)
        area = float(_trapezoid(values, curves.fractions))
        ax.plot(curves.fractions, values, color="C0", linewidth=2, label=f"{curves.label} (area {area:.3f})")
        for j, (name, pair) in enumerate((curves.reference or {}).items()):
            ref_area = float(_trapezoid(pair[k], curves.fractions))
            ax.plot(curves.fractions, pair[k], color=f"C{j + 1}", linestyle="--",
                    label=f"{name} (area {ref_area:.3f})")
        verb = "removed" if kind == "deletion" else "restored"
        ax.set(xlabel=f"fraction of pixels {verb}", ylabel="accident score", title=kind, ylim=(-0.03, 1.03))
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    return _save(fig, path)
