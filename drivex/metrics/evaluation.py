"""Score saved predictions with the chosen protocols, with DRIVE's baselines beside them.

The JSON form (:meth:`Evaluation.metrics_dict`) is the schema of ``drivex eval --json`` and of
``metrics.json``: ``{"drive": {...}, "classic": {...}, "strict": {...}}`` with only the protocols asked
for, and on drivex's synthetic benchmark ``"attention": {"hazard_ratio": ...}``, ``"negatives":
{"threshold": 0.5, "plain_share": ..., "near_miss_share": ..., ...}`` (false alarms by kind of harmless
clip) and ``"phases": {"accident_committed": ..., ...}`` (where the scores peak) (:attr:`Evaluation.extra`).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from drivex.errors import DrivexError
from drivex.metrics.accident import (
    ClassicMetrics,
    DriveMetrics,
    StrictMetrics,
    classic_protocol,
    drive_protocol,
    strict_protocol,
)
from drivex.metrics.baselines import BASELINES, DEFAULT_SEED, baseline_results
from drivex.metrics.results import EvalResults

ProtocolMetrics = DriveMetrics | ClassicMetrics | StrictMetrics


def _drive(results: EvalResults, fps: float, clip_scores: np.ndarray | None) -> DriveMetrics:
    return drive_protocol(results.scores, results.labels, results.toa_s, fps,
                          results.pred_fixations, results.gt_fixations, clip_scores=clip_scores,
                          input_hw=results.input_hw)


def _classic(results: EvalResults, fps: float, clip_scores: np.ndarray | None) -> ClassicMetrics:
    return classic_protocol(results.scores, results.labels, results.toa_s, fps)


def _strict(results: EvalResults, fps: float, clip_scores: np.ndarray | None) -> StrictMetrics:
    return strict_protocol(results.scores, results.labels, results.toa_s, fps)


PROTOCOLS: dict[str, Callable[[EvalResults, float, np.ndarray | None], ProtocolMetrics]] = {
    "drive": _drive,
    "classic": _classic,
    "strict": _strict,
}
"""Protocol name -> scorer ``(results, fps, clip_scores)``; the order is the order of reports."""


@dataclass(frozen=True)
class Evaluation:
    """A model's metrics per protocol, and each baseline's (baseline name -> protocol -> metrics)."""

    fps: float
    model: dict[str, ProtocolMetrics]
    baselines: dict[str, dict[str, ProtocolMetrics]]
    extra: Mapping[str, Mapping[str, float | int | None]] = field(default_factory=dict)
    """Figures beyond the protocols, by their ``metrics.json`` key, where measured: ``attention``
    (``{"hazard_ratio": 3.1}``), ``negatives`` (:func:`drivex.metrics.accident.negative_alarms`) and
    ``phases`` (:func:`drivex.metrics.oracle.phase_peaks`)."""

    @property
    def protocols(self) -> tuple[str, ...]:
        return tuple(self.model)

    def metrics_dict(self) -> dict[str, dict[str, float | None]]:
        """The model's metrics in the ``--json`` / ``metrics.json`` schema."""
        out = {name: m.to_dict() for name, m in self.model.items()}
        out |= {key: dict(values) for key, values in self.extra.items() if values}
        return out

    def baselines_dict(self) -> dict[str, dict[str, dict[str, float | None]]]:
        return {b: {name: m.to_dict() for name, m in per.items()} for b, per in self.baselines.items()}


def resolve_protocols(choice: str) -> tuple[str, ...]:
    """``"all"`` or one protocol name -> the protocol names to run."""
    if choice == "all":
        return tuple(PROTOCOLS)
    if choice not in PROTOCOLS:
        raise DrivexError(f"unknown protocol {choice!r}; choose from {', '.join([*PROTOCOLS, 'all'])}")
    return (choice,)


def score(results: EvalResults, fps: float, protocols: Sequence[str] = tuple(PROTOCOLS),
          clip_scores: np.ndarray | None = None) -> dict[str, ProtocolMetrics]:
    """Run each named protocol on ``results``."""
    if not fps > 0:
        raise DrivexError(f"--fps must be positive, got {fps}")
    return {name: PROTOCOLS[name](results, fps, clip_scores) for name in protocols}


def _warn_on_odd_negative_toas(results: EvalResults, fps: float) -> None:
    """SPEC §7's v-AUC reads a harmless clip from foa = int(toa * fps), its last step for DRIVE's toa of
    -1/fps; a file whose harmless clips carry other toas moves v-AUC, so say so."""
    negative = results.labels == 0
    odd = int((~np.isclose(results.toa_s[negative] * float(fps), -1.0)).sum())
    if odd:
        warnings.warn(f"{odd} harmless clip(s) have a toa other than -1/fps (DRIVE's convention): v-AUC reads "
                      "each from step int(toa * fps), not from its last step as for DRIVE's own files", stacklevel=3)


def evaluate(results: EvalResults, fps: float, protocols: Sequence[str] = tuple(PROTOCOLS),
             baselines: Sequence[str] = tuple(BASELINES), seed: int = DEFAULT_SEED) -> Evaluation:
    """The model's metrics and each baseline's, on the same clips and ground truth."""
    _warn_on_odd_negative_toas(results, fps)
    if "strict" in protocols and not (results.labels == 0).any():
        warnings.warn("no harmless clip: the strict protocol bounds the false alarms of none, so its threshold is "
                      "the lowest peak score and its recall says nothing", stacklevel=2)
    model = score(results, fps, protocols)
    per_baseline = {}
    for name in baselines:
        replaced, clip_scores = baseline_results(name, results, seed=seed)
        per_baseline[name] = score(replaced, fps, protocols, clip_scores)
    return Evaluation(float(fps), model, per_baseline)
