"""``drivex data``: check that a dataset is read right."""

from __future__ import annotations

import json
import sys
from collections import Counter
from pathlib import Path

import click
import numpy as np

from drivex.data.clip import Clip, check_hazard_boxes
from drivex.data.datasets import available_splits, detect_kind, open_dataset
from drivex.errors import DataError, VideoError, some_of


@click.group()
def data() -> None:
    """Inspect datasets (DADA-2000, its synthetic twin from `drivex synth`, DAD)."""


def clip_record(clip: Clip) -> dict:
    """The JSON record of one clip printed by `drivex data info --json`."""
    fixations = clip.fixations if clip.fixations is not None else np.zeros((clip.num_steps, 2))
    return {
        "id": clip.clip_id,
        "split": clip.split,
        "label": clip.label,
        "start": clip.start,
        "end": clip.end,
        "toa_frame": clip.toa_frame,
        "toa_step": clip.toa_step,
        "num_steps": clip.num_steps,
        "step_fps": clip.step_fps,
        "video_size": list(clip.video_size),
        "fixations": [[_num(x), _num(y)] for x, y in fixations],
    }


def _undecodable(split: str, clips: list[Clip]) -> list[tuple[str, str]]:
    """Decode each clip's last frame and its attention map's (a seek for intra-coded video, else a pass over the
    frames before it); returns (clip id, what went wrong) for every clip whose video or map does not get there."""
    from drivex.io.video import read_frames
    from drivex.training.progress import Progress

    bad = []
    # on a terminal only: a log gets what went wrong, not progress lines
    for clip in Progress(clips, f"{split}: decoding each clip's last frame", enabled=sys.stderr.isatty()):
        for path in (clip.video.path, clip.salmap_path):
            if path is None:
                continue
            try:
                next(read_frames(path, [clip.frame_indices[-1]]))
            except VideoError as e:
                bad.append((f"{split}/{clip.clip_id}", str(e)))
                break
    return bad


def _refuse_undecodable(bad: list[tuple[str, str]], total: int) -> None:
    """One line for every clip that did not decode: the clip's own error, or with several the count, their ids
    and the first's error (a dataset copied with a few damaged files is mended in one go, not one by one)."""
    if len(bad) == 1:
        raise VideoError(bad[0][1])
    if bad:
        shown = some_of([cid for cid, _ in bad], UNDECODABLE_SHOWN)
        raise VideoError(f"{len(bad)} of {total} clips do not decode to their last frame: {shown} "
                         f"(the first: {bad[0][1]})")


UNDECODABLE_SHOWN = 20


def _num(v: float) -> int | float:
    return int(v) if float(v).is_integer() else float(v)


def _summary(split: str, clips: list[Clip]) -> list[str]:
    labels = Counter(c.label for c in clips)
    steps = [c.num_steps for c in clips]
    sizes = Counter(f"{w}x{h}" for w, h in (c.video_size for c in clips))
    rates = sorted({round(c.step_fps, 3) for c in clips})
    toas = [c.toa_step for c in clips if c.label == 1]
    lines = [
        f"{split}: {len(clips)} clips ({labels[1]} accident, {labels[0]} without)",
        f"  steps per clip {min(steps)}..{max(steps)} (mean {np.mean(steps):.1f}) at {', '.join(map(str, rates))} "
        f"steps/s; video {', '.join(f'{k} ({n})' for k, n in sizes.items())}",
    ]
    if toas:
        lines.append(f"  accident step {min(toas)}..{max(toas)} (mean {np.mean(toas):.1f})")
    with_fix = [c for c in clips if c.fixations is not None]
    if with_fix:
        share = np.mean(np.concatenate([c.has_fixation for c in with_fix]))
        lines.append(f"  fixations on {100 * share:.1f}% of steps; attention maps for "
                     f"{sum(c.salmap_path is not None for c in clips)}/{len(clips)} clips")
    else:
        lines.append("  no fixations (fixation rewards and metrics are off)")
    annotated = sum(c.annotation is not None for c in clips)  # reads each one: a corrupt file fails here
    check_hazard_boxes(clips)  # and a box list that does not cover the clip's frames
    if annotated:
        lines.append(f"  synthetic annotations (scenario, hazard boxes) for {annotated}/{len(clips)} clips")
    return lines


@data.command("info")
@click.argument("root", type=click.Path(path_type=Path))
@click.option("--split", "splits", multiple=True, help="Split to read (repeatable); default: every split present.")
@click.option("--interval", type=click.IntRange(min=1), default=None,
              help="Step every K frames (default: 5 for DADA, 1 for DAD).")
@click.option("--all-lines", is_flag=True,
              help="Keep every line of the phase file (default: DRIVE's rule, first line per video and label).")
@click.option("--json", "as_json", is_flag=True, help="Print a JSON list with one record per clip.")
@click.option("--decode", is_flag=True,
              help="Also decode each clip's last frame and its attention map's, so that a video whose end is "
                   "damaged fails here and not in training; every clip that does not decode is named (slow for "
                   "long inter-coded videos: each is read up to that frame). Without it only headers, lines and "
                   "annotations are read.")
def info(root: Path, splits: tuple[str, ...], interval: int | None, all_lines: bool, as_json: bool,
         decode: bool) -> None:
    """Read the dataset at ROOT and summarise it (or list every clip with --json).

    The JSON record of a clip has: id ("acc/vid"), split, label, start, end, toa_frame (-1 if none),
    toa_step, num_steps, step_fps, video_size [w, h] and fixations (per step, [x, y] in source-video
    pixels, [0, 0] = none).
    """
    kind = detect_kind(root)
    splits = tuple(dict.fromkeys(splits)) or tuple(available_splits(root))  # a split named twice is read once
    if not splits:
        raise DataError("no split folders found", root)
    records, text, bad, total = [], [f"{root} ({kind} layout)"], [], 0
    for split in splits:
        clips = list(open_dataset(root, split, interval=interval, kind=kind, deduplicate_lines=not all_lines))
        if not clips:
            text.append(f"{split}: no clips")
            continue
        if decode:
            bad.extend(_undecodable(split, clips))
            total += len(clips)
        text.extend(_summary(split, clips))
        records.extend(clip_record(c) for c in clips)
    _refuse_undecodable(bad, total)
    click.echo(json.dumps(records) if as_json else "\n".join(text))
