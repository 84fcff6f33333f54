"""``drivex explain DIR_OR_FILES... --out DIR``: every clip into its own recording, with an overview.

Per clip: ``OUT/clips/<name>.rrd`` (the same recording as single-video ``explain``), a score
timeline PNG and a thumbnail of the frame where the score peaked. Over all clips: ``summary.csv``,
``summary.json`` and ``index.html`` (:mod:`drivex.explain.bulk`, :mod:`drivex.report.footage`),
rewritten after each clip so that an interrupted run still describes the clips it finished. A clip
that fails gets a row saying why; the others still run.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from drivex.errors import DrivexError, TruncatedVideoWarning
from drivex.explain.bulk import (
    CLIPS,
    INDEX_HTML,
    SUMMARY_CSV,
    SUMMARY_JSON,
    ClipSummary,
    PeakTracker,
    clip_names,
    earlier_rows,
    fill_scores,
    made_alike,
    names_beside,
    write_summaries,
)
from drivex.io.writable import require_no_foreign_files, require_output_folder
from drivex.training.progress import Progress


@dataclass(frozen=True)
class BulkOptions:
    """How each clip is explained."""

    runs: tuple[Path, ...] = ()
    """Run folders or agent checkpoints, several for an ensemble (none: the bundled model)."""
    interval: int | None = None
    """Explain every K-th frame (None: keep the run's step rate)."""
    threshold: float = 0.5
    """Alarm threshold for the first alarm and the timeline."""
    fit: str = "crop"
    """How a video of another aspect ratio than the training footage is fitted (drivex.explain.records.FITS)."""
    mirror: bool = False
    """Flip every frame left-right before the model sees it (footage from left-hand traffic)."""


def prepare_out(out: Path, force: bool) -> None:
    """Create OUT (and OUT/clips) before any work; refuse to mix with earlier files unless ``force``."""
    require_output_folder(out)
    require_no_foreign_files(out, (SUMMARY_CSV, INDEX_HTML), SUMMARY_JSON, "an explanation")  # even with --force
    if out.is_dir() and any(p.is_file() for p in out.rglob("*")) and not force:  # empty folders (a run
        # interrupted before its first clip) do not count
        raise DrivexError(f"{out}: exists and is not empty; pass --force to write into it (the clips explained "
                          "again are replaced; the others' recordings stay, and their rows too where the same "
                          "run, threshold, --interval, --fit and --mirror made them)")
    (out / CLIPS).mkdir(parents=True, exist_ok=True)


def explain_clip(agents, video: Path, name: str, out: Path, options: BulkOptions) -> ClipSummary:
    """Explain one video into ``OUT/clips/<name>.*``; raise on failure (nothing of it is left then)."""
    from drivex.explain.runner import EnsembleExplainer
    from drivex.report.footage import thumbnail_jpg, timeline_png
    from viewers.rerun_log import ExplanationLogger

    # probes the video: bad files fail here
    explainer = EnsembleExplainer(agents, video, options.interval, fit=options.fit, mirror=options.mirror)
    row = ClipSummary(clip=name, video=str(Path(video).absolute()), duration_s=float(explainer.info.duration_s))
    if explainer.frame_crop is not None:  # the window of each frame the model saw (--fit crop)
        row.extra["crop"] = explainer.frame_crop.as_dict()
    rrd = out / CLIPS / f"{name}.rrd"
    tracker = PeakTracker()
    with ExplanationLogger(rrd, threshold=options.threshold, recording_name=name,
                           detector=explainer.has_detector) as logger, warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for rec in explainer:
            logger.log_record(rec)
            tracker.update(rec)
        if not tracker.scores:
            raise DrivexError(f"{video}: no frames were explained")
    for w in caught:  # said as they would have been; a damaged end also shortens the clip's duration
        if isinstance(w.message, TruncatedVideoWarning) and w.message.decoded is not None:
            row.duration_s = min(row.duration_s, w.message.decoded / explainer.info.fps)
        warnings.showwarning(w.message, w.category, w.filename, w.lineno)
    fill_scores(row, logger.summary())
    times, scores = tracker.arrays
    timeline = out / CLIPS / f"{name}.timeline.png"
    timeline_png(timeline, times, scores, options.threshold, row.first_alarm_s)
    thumb = out / CLIPS / f"{name}.peak.jpg"
    thumbnail_jpg(thumb, tracker.peak)
    row.recording, row.timeline, row.thumbnail = (str(p.relative_to(out)) for p in (rrd, timeline, thumb))
    return row


def _failed(name: str, video: Path, error: BaseException) -> ClipSummary:
    text = " ".join(str(error).split())
    if not isinstance(error, DrivexError | OSError):
        text = f"internal error: {type(error).__name__}: {text}"
    return ClipSummary(clip=name, video=str(Path(video).absolute()), status="failed", error=text)


def explain_many(videos: Sequence[Path], out: Path, options: BulkOptions, progress: bool = True) -> list[ClipSummary]:
    """Explain every video into ``out``; returns one row per video (failed ones included), in input order. The
    summaries and index also list the clips an earlier explanation into ``out`` left (:func:`earlier_rows`)."""
    from drivex.explain.runner import resolve_runs
    from drivex.report.footage import write_index

    os.environ.setdefault("RERUN_ANALYTICS", "0")
    agents = resolve_runs(options.runs or None)  # once for all clips; a bad run fails here, before any clip
    rows: list[ClipSummary] = []
    meta = {"run": ", ".join(map(str, options.runs)) or "bundled model", "threshold": options.threshold,
            "interval": options.interval, "fit": options.fit, "mirror": options.mirror}
    # an earlier explanation into OUT (with --force) keeps its other clips (in the summaries where the same settings
    # made them); a video explained again keeps its name, and no other video takes one an earlier recording has
    names, kept = names_beside(videos, clip_names(videos), earlier_rows(out),
                               [p.stem for p in (out / CLIPS).glob("*.rrd")])
    if not made_alike(out, meta):
        kept = []
    bar = Progress(list(zip(videos, names, strict=True)), "explain", enabled=progress)
    for video, name in bar:
        try:
            row = explain_clip(agents, video, name, out, options)
        except (KeyboardInterrupt, SystemExit):
            raise
        except Exception as e:  # one bad clip must not stop the others; its row says why
            row = _failed(name, video, e)
        rows.append(row)
        bar.set(failed=sum(r.status != "ok" for r in rows))
        write_summaries(out, kept + rows, meta)
        write_index(out, kept + rows, f"drivex explain: {out.name}", options.threshold)
    return rows
