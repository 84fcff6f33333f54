"""The overview of a bulk explanation: one timeline plot and one peak-frame thumbnail per clip, and
``index.html`` listing the clips by their highest accident score.

The page is static (no script, no network): open it from disk. Each entry shows the command that
opens the clip's Rerun recording.
"""

from __future__ import annotations

import html
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from drivex.explain.bulk import INDEX_HTML, ClipSummary, describe
from drivex.explain.records import ExplanationRecord
from drivex.io.atomic import atomic_open, atomic_path

THUMB_WIDTH = 320
TIMELINE_SIZE_IN = (6.0, 1.6)
DPI = 100


def timeline_png(path: Path, times_s: np.ndarray, scores: np.ndarray, threshold: float,
                 first_alarm_s: float | None) -> None:
    """Accident score over time, the alarm threshold dashed, the first alarm marked; one PNG, atomically.

    Shapes: ``times_s`` and ``scores`` (T,).
    """
    fig = Figure(figsize=TIMELINE_SIZE_IN, dpi=DPI)
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0.08, 0.25, 0.9, 0.68))
    ax.plot(times_s, scores, color="C3", linewidth=1.8)
    ax.axhline(threshold, color="0.55", linestyle="--", linewidth=1.0)
    if first_alarm_s is not None:
        k = int(np.searchsorted(times_s, first_alarm_s))
        ax.plot([first_alarm_s], [scores[min(k, len(scores) - 1)]], marker="^", color="C0", markersize=7)
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlim(0.0, max(float(times_s[-1]) if len(times_s) else 0.0, 1e-3))
    ax.set_xlabel("time (s)", fontsize=8)
    ax.set_ylabel("score", fontsize=8)
    ax.tick_params(labelsize=7)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")


def thumbnail_jpg(path: Path, record: ExplanationRecord, width: int = THUMB_WIDTH) -> None:
    """The record's frame scaled to ``width`` pixels wide, the agent's fixation ringed; one JPEG, atomically."""
    frame = record.frame
    h, w = frame.shape[:2]
    scale = width / w
    size = (width, max(1, round(h * scale)))
    small = cv2.resize(frame, size, interpolation=cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR)
    bgr = np.ascontiguousarray(small[..., ::-1])
    x, y = (round(c * scale) for c in record.fixation_video_xy)
    cv2.circle(bgr, (x, y), max(4, size[1] // 12), (40, 210, 255), 2, lineType=cv2.LINE_AA)
    ok, data = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, 85])
    if not ok:
        raise RuntimeError("JPEG encoding failed")
    with atomic_path(path) as tmp:
        tmp.write_bytes(data.tobytes())


def _fmt(v: float | None, unit: str = "", digits: int = 2) -> str:
    return "—" if v is None else f"{v:.{digits}f}{unit}"


def _entry(r: ClipSummary) -> str:
    e = html.escape
    if r.status != "ok":
        return (f'<tr class="failed"><td>{e(r.clip)}</td><td colspan="3">failed: {e(r.error or "unknown error")}'
                f'</td></tr>')
    extras = "".join(f"<br>{e(k)}: {e(_fmt(v, digits=3) if isinstance(v, float) else describe(v))}"
                     for k, v in r.extra.items())
    figures = "".join(f'<img src="{e(src)}" alt="{e(alt)}">' for src, alt in
                      ((r.thumbnail, "peak frame"), (r.timeline, "score timeline")) if src)
    return (f"<tr><td><b>{e(r.clip)}</b><br><small>{e(r.video)}</small></td>"
            f"<td>max score <b>{_fmt(r.max_score, digits=3)}</b> at {_fmt(r.max_score_s, ' s')}"
            f"<br>first alarm: {_fmt(r.first_alarm_s, ' s') if r.first_alarm_s is not None else 'none'}"
            f"<br>{r.steps} steps, {_fmt(r.duration_s, ' s', 1)}{extras}</td>"
            f"<td>{figures}</td><td><code>rerun {e(r.recording or '')}</code></td></tr>")


def write_index(out: Path, rows: Sequence[ClipSummary], title: str, threshold: float) -> Path:
    """``OUT/index.html``: the clips by highest accident score, failed ones last; written atomically."""
    ordered = sorted(rows, key=lambda r: r.sort_key)
    failed = sum(r.status != "ok" for r in rows)
    alarmed = sum(r.first_alarm_s is not None for r in rows)
    body = "\n".join(_entry(r) for r in ordered)
    page = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>
body {{ font-family: sans-serif; margin: 1.5em; }} table {{ border-collapse: collapse; }}
td {{ border-top: 1px solid #ccc; padding: 6px 10px; vertical-align: top; }}
img {{ height: 160px; margin-right: 6px; }} tr.failed td {{ color: #a00; }} code {{ white-space: nowrap; }}
</style></head><body>
<h1>{html.escape(title)}</h1>
<p>{len(rows)} clips, {alarmed} with an alarm (score &ge; {threshold:g}), {failed} failed. Sorted by the highest
accident score. Run the command beside a clip in this folder to open its recording. Numbers are in
<a href="summary.csv">summary.csv</a> and <a href="summary.json">summary.json</a>.</p>
<table>
{body}
</table></body></html>
"""
    path = out / INDEX_HTML
    with atomic_open(path, "w", encoding="utf-8") as f:
        f.write(page)
    return path
