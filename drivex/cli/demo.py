"""``drivex demo``: the whole pipeline on an embedded default, on a fresh machine, in a few minutes."""

from __future__ import annotations

import os
import time
from pathlib import Path

import click

from drivex.cli.types import SEED
from drivex.errors import DrivexError


def _step(message: str) -> float:
    click.echo(f"==> {message}", err=True)
    return time.monotonic()


@click.command()
@click.argument("out", type=click.Path(path_type=Path), default=Path("drivex-demo"), required=False)
@click.option("--clips", type=click.IntRange(min=8), default=24, show_default=True,
              help="Clips in the generated benchmark (at least 8, so that its testing split holds an accident and a "
                   "harmless clip; 20 with --train, for a validation clip of each).")
@click.option("--seed", type=SEED, default=7, show_default=True, help="Seed of the generated benchmark.")
@click.option("--train", "train_fresh", is_flag=True,
              help="Also train a fresh TD3 agent on the benchmark (train/td3_lite.yaml, short budget) and use it "
                   "instead of the bundled model (about 10-20 more minutes on 2 cores).")
@click.option("--epochs", type=click.IntRange(min=1), default=8, show_default=True, help="Epochs for --train.")
@click.option("--force", is_flag=True, help="Write into an OUT that is not empty: the demo's own outputs (bench, "
              "eval, run, demo.json and the recording of the clip it explains) are replaced, other files stay.")
def demo(out: Path, clips: int, seed: int, train_fresh: bool, epochs: int, force: bool) -> None:
    """Generate a small synthetic benchmark, evaluate the bundled model on it, and explain an accident clip.

    Writes OUT/bench (the benchmark, DADA layout), OUT/eval (report.md with plots, metrics.json,
    results.npz) and OUT/explain_<clip>.rrd (Rerun recording with attention maps, fixations and the score
    timeline), then prints how to open them. The bundled model was trained on drivex's synthetic scenes,
    not on real footage.
    """
    from drivex.data.datasets import open_dataset
    from drivex.explain.runner import BUNDLED_RUN
    from drivex.run_eval import evaluate_run
    from drivex.synth import SynthConfig, generate

    os.environ.setdefault("RERUN_ANALYTICS", "0")
    if train_fresh and clips < 20:
        raise DrivexError(f"--train needs --clips 20 or more (got {clips}): its validation split must hold an "
                          "accident and a harmless clip")
    from drivex.io.writable import require_output_folder

    require_output_folder(out)
    if out.exists() and any(out.iterdir()) and not force:
        raise DrivexError(f"{out}: exists and is not empty; pass --force to write into it (the demo's own outputs "
                          "are replaced)")
    earlier = _earlier_recording(out)
    start = _step(f"generating a {clips}-clip synthetic benchmark in {out / 'bench'}")
    bench = out / "bench"
    generate(bench, SynthConfig(clips=clips, seed=seed), progress=True, force=True)
    run = BUNDLED_RUN
    if train_fresh:
        from drivex.training.agent import clear_run, train_agent
        from drivex.training.defaults import DEFAULT_RECIPE
        from drivex.training.recipe import load_recipe

        _step(f"training a TD3 agent for {epochs} epochs in {out / 'run'}")
        # the packaged td3_lite (train/td3_lite.yaml is the same file, not there in an installed package)
        recipe = load_recipe(DEFAULT_RECIPE, [f"train.epochs={epochs}"])
        if (out / "run").is_dir():  # an earlier demo's: its G (of another benchmark) would be taken as this one's
            clear_run(out / "run")
        train_agent(recipe, bench, out / "run", progress=True)
        run = out / "run"
    elif not (run / "agent_best.pt").exists():
        raise DrivexError("this installation has no bundled model; run `drivex demo --train`")
    _step("evaluating on the testing split (drive, classic and strict protocols)")
    done = evaluate_run(run, bench, "testing", out / "eval", progress=True)
    clip = next(c for c in open_dataset(bench, "testing") if c.label == 1)
    rrd = out / f"explain_{clip.clip_id.replace('/', '_')}.rrd"
    _step(f"explaining accident clip {clip.clip_id} into {rrd}")
    summary = _explain(clip.video.path, bench / "testing" / clip.clip_id, run, rrd)
    metrics = done.evaluation.metrics_dict()
    d, c = metrics["drive"], metrics["classic"]
    fmt = lambda v, spec: "n/a" if v is None else format(v, spec)  # noqa: E731
    click.echo(f"\ndrivex demo finished in {time.monotonic() - start:.0f} s "
               f"({'fresh TD3 run' if train_fresh else 'bundled model, trained on synthetic scenes'})")
    click.echo(f"  testing split: AP {fmt(d['ap'], '.3f')}, mTTA@0.5 {fmt(d['mtta_at_05'], '.2f')} s, "
               f"f-AUC {fmt(d['f_auc'], '.3f')} (drive); AP {fmt(c['ap'], '.3f')}, TTA@R80 "
               f"{fmt(c['tta_r80'], '.2f')} s (classic)")
    if done.hazard_attention is not None:
        click.echo(f"  attention on the hazard: {done.hazard_attention:.2f}x chance")
    click.echo(f"  explained clip {clip.clip_id}: first alarm {fmt(summary['first_alarm_s'], '.2f')} s, "
               f"accident at {fmt(summary['toa_s'], '.2f')} s")
    click.echo("\nWhere things are:")
    click.echo(f"  benchmark    {bench}   (drivex data info {bench})")
    click.echo(f"  report       {done.report.report}")
    click.echo(f"  recording    {rrd}   (open: rerun {rrd})")
    click.echo(f"  browser app  drivex app {clip.video.path} --annotations {bench / 'testing' / clip.clip_id}"
               + ("" if not train_fresh else f" --run {run}"))
    summary_file = {"metrics": metrics, "explain": summary, "report": str(done.report.report), "recording": str(rrd)}
    from drivex.io.atomic import write_json

    write_json(out / "demo.json", summary_file)
    if earlier is not None and earlier != rrd.resolve():  # of the benchmark this one replaced: not to be taken for its
        earlier.unlink(missing_ok=True)


def _earlier_recording(out: Path) -> Path | None:
    """The recording an earlier demo in ``out`` wrote (its demo.json says which), when it is one of the demo's."""
    import json
    import re

    try:
        named = Path(json.loads((out / "demo.json").read_text(encoding="utf-8"))["recording"])
    except (OSError, ValueError, KeyError, TypeError):
        return None
    path = (out / named.name).resolve()
    return path if re.fullmatch(r"explain_.+\.rrd", named.name) and path.parent == out.resolve() else None


def _explain(video: Path, annotations: Path, run: Path, rrd: Path) -> dict:
    from drivex.explain.runner import explain_video, load_ground_truth
    from viewers.rerun_log import ExplanationLogger

    gt = load_ground_truth(video, annotations)
    with ExplanationLogger(rrd, ground_truth=gt, recording_name=video.stem) as logger:
        for record in explain_video(video, run=run, annotations=annotations):
            logger.log_record(record)
    return logger.summary()
