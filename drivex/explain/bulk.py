"""Explaining footage in bulk: find the videos, keep one summary row per clip, write the summaries.

The viewer side (``viewers/bulk.py``) runs the agent over each clip into its own recording; this
module is headless and holds what does not need a viewer: which files are videos, the row kept per
clip, the peak-frame tracker, and ``summary.csv`` / ``summary.json``. The overview page is
:mod:`drivex.report.footage`.

A row has fixed columns (:data:`COLUMNS`) and an open ``extra`` mapping for values that only some
runs have (e.g. a domain-shift score): they become further columns when any row has them, and are
absent otherwise, so adding one needs no change here.
"""

from __future__ import annotations

import csv
import io
import json
import math
import re
import unicodedata
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from drivex.errors import DrivexError
from drivex.explain.records import ExplanationRecord
from drivex.io.atomic import atomic_open
from drivex.io.video import VIDEO_SUFFIXES

SUMMARY_CSV, SUMMARY_JSON, INDEX_HTML, CLIPS = "summary.csv", "summary.json", "index.html", "clips"

#: The columns every row has, in order; ``extra`` values follow them.
COLUMNS = ("clip", "status", "duration_s", "steps", "first_alarm_s", "max_score", "max_score_s", "recording",
           "timeline", "thumbnail", "video", "error")


def find_videos(inputs: Sequence[Path]) -> list[Path]:
    """The videos among ``inputs``: files as given, folders searched recursively (hidden ones skipped).

    Files named on the command line are taken whatever their suffix (the decoder judges them);
    folders contribute files with a :data:`VIDEO_SUFFIXES` ending, sorted. Duplicates are dropped.
    """
    found: list[Path] = []
    for item in inputs:
        if item.is_dir():
            inside = sorted(p for p in item.rglob("*") if p.is_file() and p.suffix.lower() in VIDEO_SUFFIXES
                            and not any(part.startswith(".") for part in p.relative_to(item).parts))
            if not inside:
                raise DrivexError(f"{item}: no videos in this folder (looked for {', '.join(VIDEO_SUFFIXES)})")
            found += inside
        elif item.exists():
            found.append(item)
        else:
            raise DrivexError(f"{item}: no such video file or folder")
    seen: set[Path] = set()
    unique = []
    for p in found:
        key = p.resolve()
        if key not in seen:
            seen.add(key)
            unique.append(p)
    return unique


def clip_names(videos: Sequence[Path]) -> list[str]:
    """A distinct, file-name-safe name per video: its stem, with the parent folder or a number if needed. Letters
    and digits of any script stay (a DADA-2000 user's 第2天.mp4 is 第2天), the rest becomes ``_``."""
    def safe(text: str) -> str:
        return re.sub(r"[^\w.-]+", "_", unicodedata.normalize("NFC", text)).strip("._") or "clip"  # macOS: NFD

    from drivex.report.compare import unique_names

    stems = [safe(v.stem) for v in videos]
    names = [safe(f"{v.parent.name}_{v.stem}") if stems.count(s) > 1 else s for v, s in zip(videos, stems, strict=True)]
    return unique_names(names)


@dataclass
class ClipSummary:
    """One clip of a bulk explanation: its numbers, where its files are, or why it failed.

    Paths are relative to the output folder so that the folder can be moved.
    """

    clip: str
    video: str
    status: str = "ok"
    """"ok" or "failed"."""
    duration_s: float | None = None
    steps: int = 0
    first_alarm_s: float | None = None
    max_score: float | None = None
    max_score_s: float | None = None
    recording: str | None = None
    timeline: str | None = None
    thumbnail: str | None = None
    error: str | None = None
    extra: dict[str, Any] = field(default_factory=dict)
    """Further values (e.g. ``domain_shift``); each becomes a column when any row has it."""

    def row(self) -> dict[str, Any]:
        """The row as a flat dict: :data:`COLUMNS`, then ``extra``."""
        base = {name: getattr(self, name) for name in COLUMNS}
        return {**base, **{k: v for k, v in self.extra.items() if k not in base}}

    @classmethod
    def from_row(cls, row: dict[str, Any]) -> ClipSummary:
        """The summary a :meth:`row` came from (as ``summary.json`` keeps it)."""
        return cls(**{name: row[name] for name in COLUMNS if name in row},
                   extra={k: v for k, v in row.items() if k not in COLUMNS})

    @property
    def sort_key(self) -> tuple[int, float, str]:
        """Highest max score first; failed clips last."""
        ok = self.status == "ok" and self.max_score is not None
        return (0 if ok else 1, -(self.max_score or 0.0), self.clip)


def fill_scores(row: ClipSummary, summary: dict) -> None:
    """Copy a score summary (``summarize_scores``' dict) into ``row``."""
    row.steps = int(summary["steps"])
    row.first_alarm_s = summary["first_alarm_s"]
    row.max_score = summary["max_score"]
    row.max_score_s = summary["max_score_s"]
    if summary.get("domain_shift") is not None:  # runs with a domain model (RUN/domain.npz)
        row.extra["domain_shift"] = summary["domain_shift"]


def columns_of(rows: Iterable[ClipSummary]) -> list[str]:
    extra: list[str] = []
    for r in rows:
        extra += [k for k in r.extra if k not in extra and k not in COLUMNS]
    return [*COLUMNS, *extra]


def describe(v: Any) -> str:
    """A further value as one line of text: a mapping (e.g. a crop) as ``key=value`` pairs, anything else as is."""
    if isinstance(v, dict):
        return " ".join(f"{k}={describe(x)}" for k, x in v.items())
    return str(v)


def _csv_value(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return "" if not math.isfinite(v) else f"{v:.6g}"
    return describe(v)


def _summary(out: Path) -> dict[str, Any]:
    try:
        doc = json.loads((out / SUMMARY_JSON).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return doc if isinstance(doc, dict) else {}


def made_alike(out: Path, meta: dict[str, Any]) -> bool:
    """Whether the earlier explanation into ``out`` was made with the same ``meta`` (run, threshold, frame
    interval, fit and mirror), so that its rows may stand beside this one's: rows of two models in one table
    would read as one model's."""
    doc = {"mirror": False, **_summary(out)}  # summaries from before --mirror were of frames as they are
    return all(doc.get(k) == v for k, v in meta.items())


def earlier_rows(out: Path) -> list[ClipSummary]:
    """The rows an earlier explanation into ``out`` left (its ``summary.json``; none when there is none or it
    cannot be read): those whose recording is still there, failed ones too. :func:`names_beside` says which
    this one replaces, :func:`made_alike` whether the others stay in the summaries."""
    doc = _summary(out)
    kept = []
    for item in doc.get("rows", []) if isinstance(doc.get("rows"), list) else []:
        try:
            row = ClipSummary.from_row(item)
        except TypeError:  # not a row of ours (clip or video missing)
            continue
        if row.status != "ok" or (row.recording and (out / row.recording).is_file()):
            kept.append(row)
    return kept


def _same_video(a: str | Path, b: str | Path) -> bool:
    try:
        return Path(a) == Path(b) or Path(a).resolve() == Path(b).resolve()
    except OSError:
        return False


def names_beside(videos: Sequence[Path], names: Sequence[str], earlier: Sequence[ClipSummary],
                 recordings: Iterable[str] = ()) -> tuple[list[str], list[ClipSummary]]:
    """This explanation's clip names and the ``earlier`` rows it does not replace, matched by video: a video
    explained before keeps its name (its recording and row are replaced), and a new video whose name an earlier
    row of another video, or a recording in the folder (``recordings``: their names), holds gets a ``-2``
    (``-3``, ...) ending, so that no recording of one video replaces another's."""
    reused: dict[int, str] = {}
    for i, video in enumerate(videos):
        match = next((r.clip for r in earlier if r.clip not in reused.values() and _same_video(r.video, video)), None)
        if match is not None:
            reused[i] = match
    held = {r.clip for r in earlier} | set(recordings) | set(reused.values())
    final = []
    for i, name in enumerate(names):
        if i in reused:
            final.append(reused[i])
            continue
        k, candidate = 1, name
        while candidate in held:
            k += 1
            candidate = f"{name}-{k}"
        final.append(candidate)
        held.add(candidate)
    return final, [r for r in earlier if r.clip not in reused.values()]


def write_summaries(out: Path, rows: Sequence[ClipSummary], meta: dict[str, Any] | None = None) -> None:
    """``summary.csv`` (one line per clip, sorted by max score) and ``summary.json``, each atomically."""
    ordered = sorted(rows, key=lambda r: r.sort_key)
    names = columns_of(ordered)
    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(names)
    for r in ordered:
        row = r.row()
        writer.writerow([_csv_value(row.get(name)) for name in names])
    with atomic_open(out / SUMMARY_CSV, "w", encoding="utf-8", newline="") as f:
        f.write(text.getvalue())
    doc = {**(meta or {}), "clips": len(rows), "failed": sum(r.status != "ok" for r in rows),
           "columns": names, "rows": [r.row() for r in ordered]}
    with atomic_open(out / SUMMARY_JSON, "w", encoding="utf-8") as f:
        json.dump(doc, f, indent=2, allow_nan=False)
        f.write("\n")


@dataclass
class PeakTracker:
    """Keeps the times, scores and the frame of the highest score of a record stream."""

    times_s: list[float] = field(default_factory=list)
    scores: list[float] = field(default_factory=list)
    peak: ExplanationRecord | None = None

    def update(self, r: ExplanationRecord) -> None:
        self.times_s.append(float(r.time_s))
        self.scores.append(float(r.score))
        if self.peak is None or r.score > self.peak.score:
            self.peak = r

    @property
    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """(T,) times in seconds and (T,) scores."""
        return np.asarray(self.times_s, dtype=np.float64), np.asarray(self.scores, dtype=np.float64)
