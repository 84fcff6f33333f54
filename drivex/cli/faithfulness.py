"""``drivex faithfulness``: deletion / insertion curves of a trained run's fused attention."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

import click

from drivex.cli.types import SEED
from drivex.errors import DrivexError
from drivex.precision import PRECISIONS

if TYPE_CHECKING:
    from drivex.explain.faithfulness import FaithfulnessResult

DEFAULT_FRACTIONS = "0,0.05,0.1,0.2,0.4,0.6,0.8,1"


def parse_fractions(text: str) -> list[float]:
    """``"0,0.1,1"`` -> [0.0, 0.1, 1.0]; anything else is a DrivexError."""
    try:
        return [float(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise DrivexError(f"--fractions must be comma-separated numbers, got {text!r}") from None


@click.command()
@click.argument("run", type=click.Path(path_type=Path))
@click.option("--data", type=click.Path(path_type=Path), required=True, help="Dataset root (DADA layout or DAD).")
@click.option("--split", default="testing", show_default=True, help="Split whose clips are used.")
@click.option("--clips", "n_clips", type=click.IntRange(min=1), default=4, show_default=True,
              help="Clips to use, accident clips first (others, if needed, are reported separately).")
@click.option("--fractions", default=DEFAULT_FRACTIONS, show_default=True,
              help="Increasing fractions of image pixels to remove / restore, in [0, 1].")
@click.option("--seed", type=SEED, default=0, show_default=True,
              help="Seed of the random reference ranking (and of tie-breaking).")
@click.option("--out", "out_dir", type=click.Path(path_type=Path), default=None,
              help="Folder for faithfulness.json and faithfulness.png (default RUN/faithfulness_<split>).")
@click.option("--json", "as_json", is_flag=True, help="Print faithfulness.json's object instead of the table.")
@click.option("--precision", type=click.Choice(PRECISIONS), default=None,
              help="What the saliency model runs in (auto, fp32, bf16, fp16); default: the run's train.precision.")
@click.option("--quiet", is_flag=True, help="No progress bar (it goes to stderr, also with --json).")
def faithfulness(run: Path, data: Path, split: str, n_clips: int, fractions: str, seed: int,
                 out_dir: Path | None, as_json: bool, precision: str | None, quiet: bool) -> None:
    """Is the fused attention faithful? Mask the pixels it ranks highest and watch the accident score.

    \b
    drivex faithfulness RUN --data ROOT [--split testing] [--clips 4] [--out DIR]

    Deletion replaces the top-f share of image pixels (by the unmasked run's fused map) with the mean
    colour; insertion restores only them on a fully masked frame. The agent re-runs on the masked clip
    with its own fixations. A random ranking is the reference: faithful attention has a lower deletion
    area and a higher insertion area than random. Curves average accident clips.
    """
    from drivex.data.datasets import open_dataset
    from drivex.explain.faithfulness import check_fractions, faithfulness_curves, select_clips
    from drivex.io.atomic import write_json
    from drivex.io.writable import require_output_folder
    from drivex.report.plots import plot_faithfulness
    from drivex.runs import load_run

    values = check_fractions(parse_fractions(fractions))
    if out_dir is not None:
        require_output_folder(out_dir)
    agent = load_run(run, precision=precision)
    if out_dir is None:
        from drivex.explain.runner import refuse_bundled

        refuse_bundled(agent.path, "writing the curves into it", "give --out DIR")
    clips = select_clips(open_dataset(data, split, interval=agent.recipe.env.interval), n_clips)
    if not clips:
        raise DrivexError(f"{data}/{split}: no clips")
    if not any(c.label == 1 for c in clips):
        raise DrivexError(f"{data}/{split}: no accident clip (the curves follow the accident score)")
    result = faithfulness_curves(agent, clips, values, seed=seed, progress=not quiet)
    out = Path(out_dir) if out_dir is not None else agent.path / f"faithfulness_{split}"
    obj = result.to_json()
    write_json(out / "faithfulness.json", obj)
    plot_faithfulness(result.curves(), out / "faithfulness.png")
    if as_json:
        click.echo(json.dumps(obj))
        return
    click.echo(text_summary(result))
    click.echo(f"\nwrote {out / 'faithfulness.json'} and {out / 'faithfulness.png'}")


def text_summary(result: FaithfulnessResult) -> str:
    """Mean score per fraction (accident clips), the areas, and attention on the hazard."""
    from drivex.report.tables import text_table

    def cell(x: float) -> str:
        return f"{x:.3f}"

    n_acc = sum(c.label == 1 for c in result.clips)
    header = ["fraction", "del. attention", "del. random", "ins. attention", "ins. random"]
    curves = [result.curve(kind, r) for kind in ("deletion", "insertion") for r in ("attention", "random")]
    rows = [[f"{f:g}", *(cell(c[k]) for c in curves)] for k, f in enumerate(result.fractions)]
    rows.append(["area", *(cell(result.area(kind, r)) for kind in ("deletion", "insertion")
                           for r in ("attention", "random"))])
    lines = [f"mean accident score over {n_acc} accident clip(s) as the most-attended pixels are deleted / "
             "inserted", text_table(header, rows)]
    d_att, d_rnd = result.area("deletion", "attention"), result.area("deletion", "random")
    i_att, i_rnd = result.area("insertion", "attention"), result.area("insertion", "random")
    lines.append(f"deletion: attention {'below' if d_att < d_rnd else 'not below'} random (lower is faithful); "
                 f"insertion: attention {'above' if i_att > i_rnd else 'not above'} random (higher is faithful)")
    n_neg = len(result.clips) - n_acc
    if n_neg:
        lines.append(f"{n_neg} non-accident clip(s): deletion area attention "
                     f"{result.area('deletion', 'attention', False):.3f} vs random "
                     f"{result.area('deletion', 'random', False):.3f} (in faithfulness.json, 'negatives')")
    hazard = result.hazard_attention
    if hazard is not None:
        lines.append(f"attention on the hazard: {hazard:.2f}x chance")
    return "\n".join(lines)
