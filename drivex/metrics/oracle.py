"""What the best possible scores could reach on a benchmark: a *phase oracle* over the synthetic annotations.

A learned agent can only tell frames apart by what it sees. On the synthetic benchmark the annotations
say exactly what there is to see at each step, so each step falls in one phase:

``quiet``      no manoeuvre yet (before the hazard onset, and harmless clips throughout);
``ambiguous``  a manoeuvre is under way that accidents and near misses share (onset to the distinct frame);
``committed``  an accident clip whose hazard can no longer be a near miss, before contact;
``contact``    an accident clip from the accident step on;
``aborted``    a near miss after it left the accident's path.

A phase-oracle scoring gives every step of a phase one constant score. Steps of one phase look alike
by construction (``quiet`` steps of accident and other clips, ``ambiguous`` steps of accidents and near
misses), so no agent can score them apart in general, while the oracle is told each step's phase
exactly, which no agent is. The search runs all scorings over a grid of levels under the sensible order
``quiet, aborted <= ambiguous <= committed, contact`` and scores each with the real protocols
(:mod:`drivex.metrics.accident`). It answers which of a set of targets *any* such scoring can meet, alone
and together: when no phase-oracle scoring meets two targets at once, an agent meeting both would have
to tell apart steps that look the same.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from drivex.data.clip import Clip
from drivex.errors import DataError
from drivex.metrics.accident import classic_protocol, drive_protocol, strict_protocol

PHASES = ("quiet", "ambiguous", "committed", "contact", "aborted")
QUIET, AMBIGUOUS, COMMITTED, CONTACT, ABORTED = range(len(PHASES))

LEVELS = (0.0, 0.05, 0.3, 0.45, 0.55, 0.7, 0.85, 0.95)
"""Score levels searched: exact zero, then one value inside each band the protocols tell apart
(the AP thresholds are 1e-6, 0.1, ..., 0.9, 1 - 1e-6 and the operating point is 0.5)."""


@dataclass(frozen=True)
class Target:
    """A metric that should reach at least ``at_least``: ``protocol.metric``, e.g. ``drive.ap``."""

    protocol: str
    metric: str
    at_least: float

    @property
    def name(self) -> str:
        return f"{self.protocol}.{self.metric}"

    def __str__(self) -> str:
        return f"{self.name} >= {self.at_least:g}"


DEFAULT_TARGETS = (
    Target("drive", "ap", 0.85),
    Target("drive", "f_auc", 0.90),
    Target("drive", "recall_at_05", 0.80),
    Target("drive", "mtta_at_05", 0.5),
    Target("strict", "recall", 0.6),
)
"""The score targets of drivex's anticipation issue (fixation and attention targets do not depend on scores)."""

METRICS = {"drive": ("ap", "f_auc", "v_auc", "mtta_at_05", "precision_at_05", "recall_at_05"),
           "classic": ("ap", "mtta", "tta_r80", "precision_at_05", "recall_at_05", "tta_at_05"),
           "strict": ("recall", "mtta")}
"""The metrics a target may name: each is better the higher it is (the strict protocol's ``far`` is its bound,
at most 0.1 by construction, so it is no target)."""


def parse_target(text: str) -> Target:
    """``"drive.ap=0.85"`` -> :class:`Target`; a clear error for anything else."""
    name, sep, value = text.partition("=")
    protocol, dot, metric = name.strip().partition(".")
    if not sep or not dot or protocol not in METRICS or metric not in METRICS[protocol]:
        known = ", ".join(f"{p}.{m}" for p, ms in METRICS.items() for m in ms)
        raise ValueError(f"target {text!r} is not PROTOCOL.METRIC=VALUE with one of: {known}")
    try:
        number = float(value)
    except ValueError:
        raise ValueError(f"target {text!r}: {value!r} is not a number") from None
    if not math.isfinite(number):
        raise ValueError(f"target {text!r}: {value.strip()!r} is not a finite number")
    if not (metric.startswith("mtta") or metric.startswith("tta")) and not 0 <= number <= 1:
        raise ValueError(f"target {text!r}: {protocol}.{metric} is a share in [0, 1]")
    if number < 0:
        raise ValueError(f"target {text!r}: a time to accident target is 0 s or more")
    return Target(protocol, metric, number)


# -------------------------------------------------------------------------------------------- phases ---

def clip_phases(clip: Clip) -> np.ndarray:
    """(T,) phase index of each step of a synthetic clip, from its annotation."""
    ann = clip.annotation
    where = clip.annotation_path or clip.video.path
    if ann is None:
        raise DataError("no synthetic annotation: the phase oracle needs a benchmark made by `drivex synth`", where)
    phases = np.full(clip.num_steps, QUIET, dtype=np.int8)
    onset = ann.get("hazard_onset_frame")
    if onset is None:
        return phases
    if ann.get("distinct_frame") is None:
        raise DataError("annotation has no distinct_frame: regenerate the benchmark with this drivex's "
                        "`drivex synth`", where)
    phases[np.asarray(clip.frame_indices) >= onset] = AMBIGUOUS
    later = np.arange(clip.num_steps) >= clip.distinct_step
    if clip.label == 1:
        phases[later] = COMMITTED
        phases[np.arange(clip.num_steps) >= clip.toa_step] = CONTACT  # the protocols' accident step
    else:
        phases[later] = ABORTED
    return phases


def phase_peaks(scores: np.ndarray, phases: Sequence[np.ndarray], kinds: Sequence[str]) -> dict[str, float]:
    """Where a model's scores peak, phase by phase: ``{"<kind>_<phase>": mean over the clips of that kind
    with steps in that phase of their highest score there}``.

    ``scores`` (N, T) as saved (padded past each clip's end), ``phases`` (T_i,) phase indices per clip
    (:func:`clip_phases`), ``kinds`` "accident", "near_miss", "plain" or "stop" per clip. An agent that anticipates
    peaks in ``accident_committed`` above ``near_miss_aborted``; one that reacts to what is close peaks
    at contact and on near misses as they pass (the aborted phase).
    """
    peaks: dict[str, list[float]] = {}
    for row, phase, kind in zip(np.asarray(scores, dtype=np.float64), phases, kinds, strict=True):
        for p in np.unique(phase):
            peaks.setdefault(f"{kind}_{PHASES[p]}", []).append(float(row[: phase.size][phase == p].max()))
    return {key: float(np.mean(v)) for key, v in sorted(peaks.items())}


def phase_scorings(levels: Sequence[float] = LEVELS) -> Iterator[tuple[float, ...]]:
    """Per-phase scores (in :data:`PHASES` order) with quiet, aborted <= ambiguous <= committed, contact."""
    for amb in levels:
        low = [v for v in levels if v <= amb]
        high = [v for v in levels if v >= amb]
        for quiet, aborted, committed, contact in itertools.product(low, low, high, high):
            yield quiet, amb, committed, contact, aborted


# -------------------------------------------------------------------------------------------- search ---

@dataclass(frozen=True)
class Scored:
    """One phase-oracle scoring and the targets' values it reaches."""

    scoring: tuple[float, ...]
    values: tuple[float, ...]

    def met(self, targets: Sequence[Target]) -> tuple[bool, ...]:
        return tuple(bool(v >= t.at_least) for v, t in zip(self.values, targets, strict=True))

    def scoring_dict(self) -> dict[str, float]:
        return dict(zip(PHASES, self.scoring, strict=True))


@dataclass(frozen=True)
class OracleReport:
    """What phase-oracle scorings reach on one split, against a set of targets."""

    targets: tuple[Target, ...]
    phase_steps: dict[str, int]
    """Steps of each phase over the split."""
    searched: int
    best_alone: tuple[Scored, ...]
    """Per target, the scoring that maximises it."""
    best_with_others: tuple[Scored | None, ...]
    """Per target, the scoring that maximises it while every other target is met (None: never)."""
    most_met: Scored
    """A scoring meeting the most targets at once (ties: the larger summed margin)."""
    pairs: dict[tuple[int, int], Scored | None]
    """(i, j) -> a scoring meeting targets i and j together, or None when none does."""

    def to_dict(self) -> dict:
        def scored(s: Scored | None) -> dict | None:
            if s is None:
                return None
            values = (None if v is None or not math.isfinite(v) else float(v) for v in s.values)  # JSON null
            return {"scoring": s.scoring_dict(), "values": dict(zip((t.name for t in self.targets), values,
                                                                   strict=True))}
        return {
            "targets": {t.name: t.at_least for t in self.targets},
            "phase_steps": self.phase_steps,
            "scorings_searched": self.searched,
            "best_alone": {t.name: scored(s) for t, s in zip(self.targets, self.best_alone, strict=True)},
            "best_with_all_others_met": {t.name: scored(s)
                                         for t, s in zip(self.targets, self.best_with_others, strict=True)},
            "most_met": {"count": sum(self.most_met.met(self.targets)), **(scored(self.most_met) or {})},
            "conflicting_pairs": [[self.targets[i].name, self.targets[j].name]
                                  for (i, j), s in self.pairs.items() if s is None],
        }


def _pad(rows: Sequence[np.ndarray]) -> np.ndarray:
    """Rows of different length -> (N, T), each repeating its last value (as drivex's predictions do)."""
    out = np.zeros((len(rows), max(len(r) for r in rows)), dtype=rows[0].dtype)
    for i, r in enumerate(rows):
        out[i, : len(r)] = r
        out[i, len(r):] = r[-1]
    return out


def target_values(scores: np.ndarray, labels: np.ndarray, toa_s: np.ndarray, fps: float,
                  targets: Sequence[Target]) -> tuple[float, ...]:
    """The targets' metrics for (N, T) scores, by the real protocols."""
    metrics = {}
    if any(t.protocol == "drive" for t in targets):
        metrics["drive"] = drive_protocol(scores, labels, toa_s, fps).to_dict()
    if any(t.protocol == "classic" for t in targets):
        metrics["classic"] = classic_protocol(scores, labels, toa_s, fps).to_dict()
    if any(t.protocol == "strict" for t in targets):
        metrics["strict"] = strict_protocol(scores, labels, toa_s, fps).to_dict()
    return tuple(float("nan") if metrics[t.protocol][t.metric] is None else float(metrics[t.protocol][t.metric])
                 for t in targets)


def search(phases: Sequence[np.ndarray], labels: np.ndarray, toa_s: np.ndarray, fps: float,
           targets: Sequence[Target] = DEFAULT_TARGETS, levels: Sequence[float] = LEVELS,
           wrap: Callable[[list], Iterable] = iter) -> OracleReport:
    """Score every phase-oracle scoring of the clips' ``phases`` (one (T_i,) array per clip).

    ``wrap`` wraps the list of scorings for iteration (a progress bar).
    """
    targets = tuple(targets)
    padded = _pad(phases)
    labels, toa_s = np.asarray(labels), np.asarray(toa_s, dtype=np.float64)
    scorings = list(phase_scorings(levels))
    results = []
    for scoring in wrap(scorings):
        scores = np.asarray(scoring, dtype=np.float32)[padded]
        results.append(Scored(scoring, target_values(scores, labels, toa_s, fps, targets)))
    values = np.array([r.values for r in results])
    met = values >= np.array([t.at_least for t in targets])
    margin = np.nan_to_num(values - np.array([t.at_least for t in targets]), nan=-1.0).sum(axis=1)

    def best(mask: np.ndarray, column: int) -> Scored | None:
        if not mask.any():
            return None
        col = np.where(mask, np.nan_to_num(values[:, column], nan=-math.inf), -math.inf)
        return results[int(np.argmax(col))]

    everything = np.ones(len(results), dtype=bool)
    others = [np.all(np.delete(met, i, axis=1), axis=1) for i in range(len(targets))]
    count = met.sum(axis=1)
    most = int(np.lexsort((-margin, -count))[0])
    pairs = {}
    for i, j in itertools.combinations(range(len(targets)), 2):
        both = met[:, i] & met[:, j]
        pairs[(i, j)] = results[int(np.argmax(np.where(both, margin, -math.inf)))] if both.any() else None
    counts = np.bincount(np.concatenate(phases), minlength=len(PHASES))
    return OracleReport(
        targets=targets, phase_steps={name: int(n) for name, n in zip(PHASES, counts, strict=True)},
        searched=len(results), best_alone=tuple(best(everything, i) for i in range(len(targets))),
        best_with_others=tuple(best(others[i], i) for i in range(len(targets))), most_met=results[most],
        pairs=pairs)


def clip_search(clips: Sequence[Clip], targets: Sequence[Target] = DEFAULT_TARGETS,
                levels: Sequence[float] = LEVELS, wrap: Callable[[list], Iterable] = iter) -> OracleReport:
    """:func:`search` over synthetic clips (their phases, labels and accident times)."""
    clips = list(clips)
    rates = {c.step_fps for c in clips}
    if len(rates) != 1:
        raise DataError(f"clips have different step rates {sorted(rates)}: the protocols need one")
    return search([clip_phases(c) for c in clips], np.array([c.label for c in clips]),
                  np.array([c.toa_s for c in clips]), rates.pop(), targets, levels, wrap)


# -------------------------------------------------------------------------------------------- report ---

def _fmt(value: float) -> str:
    return "n/a" if value is None or math.isnan(value) else f"{value:.3f}"


def format_report(report: OracleReport, title: str) -> str:
    """Markdown: per target, the best value alone and with all others met; conflicts; the best compromise."""
    t = report.targets
    lines = [f"# Phase oracle: {title}", "",
             "Steps per phase: " + ", ".join(f"{k} {v}" for k, v in report.phase_steps.items())
             + f"; {report.searched} scorings searched.", "",
             "| target | best alone | best with every other target met |", "|---|---|---|"]
    for i, target in enumerate(t):
        others = report.best_with_others[i]
        lines.append(f"| {target} | {_fmt(report.best_alone[i].values[i])} | "
                     f"{'no scoring meets the others' if others is None else _fmt(others.values[i])} |")
    met = report.most_met.met(t)
    lines += ["", f"Most targets met at once: {sum(met)} of {len(t)}, by "
              + ", ".join(f"{k} {v:g}" for k, v in report.most_met.scoring_dict().items()) + ":"]
    lines += [f"- {target}: {_fmt(v)}{'' if ok else '  (missed)'}"
              for target, v, ok in zip(t, report.most_met.values, met, strict=True)]
    conflicts = [(t[i], t[j]) for (i, j), s in report.pairs.items() if s is None]
    lines += ["", "Pairs of targets that no phase-oracle scoring meets together:"]
    lines += [f"- {a} and {b}" for a, b in conflicts] or ["- none"]
    return "\n".join(lines) + "\n"
