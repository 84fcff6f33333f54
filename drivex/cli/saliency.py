"""``drivex train-saliency`` and ``drivex saliency-eval``: the saliency model G on its own."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import click

from drivex.cli.types import SEED, FiniteFloat
from drivex.errors import DrivexError


def _clips(data: Path, split: str, interval: int, max_clips: int | None):
    from drivex.data.datasets import open_dataset

    clips = list(open_dataset(data, split, interval=interval))
    if not clips:
        raise DrivexError(f"{data}/{split}: no clips")
    with_maps = [c for c in clips if c.salmap_path is not None]
    if not with_maps:
        raise DrivexError(f"{data}/{split}: no clip has an attention-map video (salmap_videos/)")
    if len(with_maps) < len(clips):  # scored on the others; the table alone would not say so
        warnings.warn(f"{data}/{split}: {len(clips) - len(with_maps)} of {len(clips)} clips have no attention-map "
                      "video (salmap_videos/) and are left out", stacklevel=2)
    return with_maps[:max_clips] if max_clips else with_maps


def _table(rows: dict[str, dict]) -> str:
    keys = ("sim", "cc", "kld", "nss")
    lines = [f"{'':14}" + "".join(f"{k.upper():>9}" for k in keys)]
    for name, m in rows.items():
        lines.append(f"{name:14}" + "".join(f"{m[k]:9.4f}" if m.get(k) is not None else f"{'-':>9}" for k in keys))
    return "\n".join(lines)


@click.command("train-saliency")
@click.argument("data", type=click.Path(path_type=Path))
@click.option("--model", type=click.Choice(["lite", "mlnet"]), default="lite", show_default=True,
              help="Saliency model to train.")
@click.option("--out", "out", type=click.Path(path_type=Path), required=True, help="Run folder to write.")
@click.option("--input-shape", nargs=2, type=int, default=None, metavar="H W",
              help="Model input size, two multiples of 8 (default: lite 240 320, mlnet 480 640).")
@click.option("--loss", type=click.Choice(["kld+cc", "kld", "cc", "mlnet"]), default="kld+cc", show_default=True,
              help="KLD + (1 - CC) (default), either alone, or DRIVE's MLNet loss (max-normalised squared error "
                   "weighted by 1/(1 - y + 0.1), plus the prior regulariser).")
@click.option("--epochs", type=click.IntRange(min=1), default=6, show_default=True)
@click.option("--batch-size", type=click.IntRange(min=1), default=8, show_default=True)
@click.option("--lr", type=FiniteFloat(min=0, min_open=True), default=1e-3, show_default=True)
@click.option("--interval", type=click.IntRange(min=1), default=10, show_default=True,
              help="Train on every K-th frame of each clip (neighbouring frames are near duplicates).")
@click.option("--max-clips", type=click.IntRange(min=1), default=None, help="Use at most N clips per split.")
@click.option("--init", "init_weights", type=click.Path(path_type=Path), default=None,
              help="Start from a weight file (drivex checkpoint, DRIVE's mlnet_25.pth, or a VGG-16 state dict).")
@click.option("--augment", is_flag=True,
              help="Randomise each training frame's appearance (exposure, white balance, contrast, saturation, "
                   "tone, blur, sensor noise, JPEG) so that G transfers to other cameras than the renderer's.")
@click.option("--seed", type=SEED, default=0, show_default=True)
@click.option("--resume", is_flag=True, help="Continue the run in --out from its last epoch, with its own settings "
              "(only --epochs may change; another given setting is refused).")
@click.option("--force", is_flag=True, help="Start afresh even if --out already holds a run.")
def train_saliency(data: Path, model: str, out: Path, input_shape, loss: str, epochs: int, batch_size: int, lr: float,
                   interval: int, max_clips: int | None, init_weights: Path | None, augment: bool, seed: int,
                   resume: bool, force: bool) -> None:
    """Train the saliency model G on the attention maps (salmap_videos) of the dataset at DATA.

    Trains on the `training` split and validates on `validation` (SIM, CC, KLD, NSS every epoch) with
    the centre-bias baseline beside it. Writes OUT/best.pt and OUT/last.pt (weights for --weights of
    other commands), OUT/metrics.jsonl, OUT/config.json and OUT/state.pt for --resume.
    """
    from drivex.distributed import setup, teardown
    from drivex.explain.runner import refuse_bundled
    from drivex.io.writable import require_output_folder, require_own_folder
    from drivex.training.saliency import SaliencyTrainConfig
    from drivex.training.saliency import train_saliency as run

    refuse_bundled(out, "training G into it", "give another --out")
    require_output_folder(out)
    require_own_folder(out, "config.json", "drivex saliency run", allowed=force)  # --resume only of a run
    if (out / "state.pt").exists() and not (resume or force):
        raise DrivexError(f"{out}: already holds a saliency run; pass --resume to continue or --force to restart")
    values = dict(model=model, input_shape=tuple(input_shape) if input_shape else None, loss=loss, epochs=epochs,
                  batch_size=batch_size, lr=lr, interval=interval, seed=seed, max_clips=max_clips,
                  init_weights=str(init_weights) if init_weights else None, augment=augment)
    if resume and (out / "config.json").is_file():
        ctx = click.get_current_context()
        given = {k for k in values if ctx.get_parameter_source(k) is not click.core.ParameterSource.DEFAULT}
        values = _resumed_values(out / "config.json", values, given)
    config = SaliencyTrainConfig(**values)
    dist = setup("cpu")  # under torchrun: DDP over gloo (G trains on CPU here)
    try:
        train = _clips(data, "training", config.interval, config.max_clips)  # the run's own settings on --resume
        result = run(train, _clips(data, "validation", config.interval, config.max_clips), out, config,
                     resume=resume, dist=dist)
    finally:
        teardown()
    if not dist.is_main:
        return
    click.echo(_table({"model (best)": result["model"], "centre bias": result["center_bias"]}))
    click.echo(f"weights: {out / 'best.pt'}")


#: What a resumed G may change: how long it trains, and the weights it started from (read at the start only:
#: the resumed state replaces them, so a file since moved, or named another way, changes nothing).
_RESUMABLE = ("epochs", "init_weights")


def _resumed_values(stored: Path, values: dict, given: set[str]) -> dict:
    """The settings a resumed G trains on: the run's own (``stored``, its config.json) for every one not
    ``given`` on the command line; a given one that differs from the run's is refused, but for :data:`_RESUMABLE`."""
    try:
        own = json.loads(stored.read_text(encoding="utf-8"))
    except (OSError, ValueError) as e:
        raise DrivexError(f"{stored}: cannot be read ({e}); start afresh with --force") from None
    if not isinstance(own, dict):
        raise DrivexError(f"{stored}: is not a saliency run's config; start afresh with --force")
    if own.get("input_shape") is not None:
        own["input_shape"] = tuple(own["input_shape"])
    changed = [(k, own[k], values[k]) for k in values
               if k in given and k not in _RESUMABLE and k in own and own[k] != values[k]]
    if changed:
        said = ", ".join(f"--{k.replace('_', '-')} {new!r} (the run's: {old!r})" for k, old, new in changed)
        raise DrivexError(f"{stored.parent}: --resume continues the run as it was set up, and {said} would change "
                          "what it learns; drop those options, or start afresh with --force")
    return {k: (values[k] if k in given or k not in own else own[k]) for k in values}


@click.command("saliency-eval")
@click.argument("data", type=click.Path(path_type=Path))
@click.option("--weights", type=click.Path(path_type=Path), required=True,
              help="A drivex saliency checkpoint (best.pt) or DRIVE's mlnet_25.pth.")
@click.option("--model", type=click.Choice(["lite", "mlnet"]), default=None,
              help="Model of the weights (default: read from the checkpoint; mlnet for DRIVE's file).")
@click.option("--input-shape", nargs=2, type=int, default=None, metavar="H W",
              help="Model input size, two multiples of 8 (default: the checkpoint's, else the model's default; "
                   "another size loads only where the saliency prior keeps its shape).")
@click.option("--split", default="testing", show_default=True, help="Split whose attention maps score G.")
@click.option("--interval", type=click.IntRange(min=1), default=5, show_default=True,
              help="Score every K-th frame of each clip (DRIVE's agents step every 5).")
@click.option("--max-clips", type=click.IntRange(min=1), default=None,
              help="Score only the first N clips that have an attention-map video (default: all of them).")
@click.option("--json", "as_json", is_flag=True,
              help='Print {"model": {...}, "center_bias": {...}, "clips": N, "frames": M}.')
def saliency_eval(data: Path, weights: Path, model: str | None, input_shape, split: str, interval: int,
                  max_clips: int | None, as_json: bool) -> None:
    """SIM, CC, KLD and NSS of a saliency model against the attention maps and fixations at DATA.

    The centre-bias baseline (a Gaussian at the frame centre) is scored on the same maps beside it.
    """
    from drivex.training.saliency import SaliencySamples, center_bias_scores, evaluate_maps, load_model, predict_maps

    net = load_model(weights, model, tuple(input_shape) if input_shape else None)
    clips = _clips(data, split, interval, max_clips)
    samples = SaliencySamples(clips, tuple(net.input_shape), tuple(net.output_shape))
    result = {"model": evaluate_maps(predict_maps(net, samples.frames), samples),
              "center_bias": center_bias_scores(samples)}
    result["clips"], result["frames"] = len(clips), len(samples.frames)
    click.echo(json.dumps(result) if as_json else _table({"model": result["model"],
                                                          "centre bias": result["center_bias"]})
               + f"\n({result['clips']} clip{'s' * (result['clips'] != 1)}, {result['frames']} frames)")
