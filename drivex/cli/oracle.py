"""``drivex oracle``: how far any scoring can go on a synthetic benchmark, before training anything."""

from __future__ import annotations

import json
from pathlib import Path

import click

from drivex.cli.types import FiniteFloat
from drivex.errors import DrivexError

DEFAULT_FIXATION_TARGET_PX = 60.0
"""The default fixation target (a distance the thesis' agents come near on DADA), pixels at DRIVE's 480x640 input."""


@click.command("oracle")
@click.argument("data", type=click.Path(path_type=Path))
@click.option("--split", default="testing", show_default=True, help="Split to score.")
@click.option("--interval", type=click.IntRange(min=1), default=None,
              help="Frames per agent step (default: the dataset's, 5 for DADA layout).")
@click.option("--target", "targets", multiple=True, metavar="PROTOCOL.METRIC=VALUE",
              help="A target to test, e.g. drive.ap=0.85 (repeatable; default: the five score targets of the "
                   "README's targets table, drive.ap=0.85, drive.f_auc=0.9, drive.recall_at_05=0.8, "
                   "drive.mtta_at_05=0.5, strict.recall=0.6).")
@click.option("--input-shape", nargs=2, type=click.IntRange(min=8), default=(480, 640), show_default=True,
              metavar="H W", help="Model input the fixation distances are measured in (DRIVE's is 480 640).")
@click.option("--fixation-target", type=FiniteFloat(min=0), default=None,
              help="Fixation distance to compare with, in pixels at --input-shape (0: none; default: "
                   "60 px at 480x640, scaled to the --input-shape width).")
@click.option("--json", "as_json", is_flag=True, help="Print the report as one JSON object.")
@click.option("--out", type=click.Path(path_type=Path), default=None, help="Also write the Markdown report here.")
@click.option("--progress/--no-progress", default=True, show_default=True, help="Progress bar on stderr.")
def oracle(data: Path, split: str, interval: int | None, targets: tuple[str, ...], input_shape: tuple[int, int],
           fixation_target: float | None, as_json: bool, out: Path | None, progress: bool) -> None:
    """Phase oracle: the best any agent's scores could reach on a `drivex synth` benchmark.

    Each step of a clip is in one phase (quiet, ambiguous, committed, contact, aborted) read from the
    benchmark's annotations. Steps of a phase look alike to an agent, e.g. the start of a near miss
    and of an accident, so the oracle scores each phase with one constant. It searches every such
    scoring with the real drive, classic and strict protocols and reports, per target, the best value alone
    and with all the other targets met, and which pairs of targets no scoring meets together.

    It also scores informed fixation predictors the way the drive protocol scores an agent: the
    training split's median fixation, the hazard's box from its onset, and the driver's previous
    fixation, in pixels of --input-shape.

    \b
    drivex oracle BENCH                      # the README's targets, testing split
    drivex oracle BENCH --target drive.ap=0.85 --target drive.mtta_at_05=1.5 --json
    """
    from drivex.data.clip import check_hazard_boxes
    from drivex.data.datasets import open_dataset
    from drivex.io.atomic import atomic_open
    from drivex.io.writable import require_output_file
    from drivex.metrics.fixation_bounds import fixation_bounds, format_bounds
    from drivex.metrics.oracle import DEFAULT_TARGETS, clip_search, format_report, parse_target
    from drivex.training.progress import Progress

    if out is not None:  # an earlier oracle report is replaced, any other file kept
        require_output_file(out, inputs=(data,), magic=b"# Phase oracle: ")

    try:
        chosen = tuple(parse_target(t) for t in targets) or DEFAULT_TARGETS
    except ValueError as e:
        raise DrivexError(str(e)) from None
    clips = list(open_dataset(data, split, interval=interval))
    if not clips:
        raise DrivexError(f"{data}/{split}: no clips")
    check_hazard_boxes(clips)  # an annotation whose boxes do not cover its clip fails before the search
    if not any(c.label == 1 for c in clips):
        raise DrivexError(f"{data}/{split}: no accident clip, so AP, recall and TTA are undefined and no target can "
                          "be met")
    report = clip_search(clips, chosen, wrap=lambda items: Progress(items, "oracle scorings", enabled=progress))
    text = format_report(report, f"{data} ({split}, {len(clips)} clips)")
    if fixation_target is None:
        fixation_target = DEFAULT_FIXATION_TARGET_PX * input_shape[1] / 640
    if any(c.fixations is not None for c in clips):
        bounds = fixation_bounds(clips, tuple(input_shape), reference=_training_clips(data, split, interval),
                                 target_px=fixation_target or None)
        text += "\n" + format_bounds(bounds)
    else:
        bounds = None
        text += "\nNo clip has a ground-truth fixation: no fixation distances.\n"
    if out is not None:
        with atomic_open(out, "w", encoding="utf-8") as f:
            f.write(text)
    result = {**report.to_dict(), "fixation": None if bounds is None else bounds.to_dict()}
    click.echo(json.dumps(result, indent=2, allow_nan=False) if as_json else text.rstrip())


def _training_clips(data: Path, split: str, interval: int | None) -> list | None:
    """The training split (the constant predictor's reference), or None where there is none."""
    from drivex.data.datasets import open_dataset

    if split == "training" or not (data / "training").is_dir():
        return None
    return list(open_dataset(data, "training", interval=interval))
