"""``drivex train``: train an accident-anticipation agent from a recipe."""

from __future__ import annotations

import os
from pathlib import Path

import click

from drivex.errors import DrivexError


def _curve_logger(path: Path):
    """The Rerun training-curve logger of ``viewers`` (the core itself never imports rerun)."""
    try:
        from viewers.train_log import TrainingCurveLogger
    except ImportError:
        click.echo("note: viewers/rerun not available, RUN/train.rrd is not written", err=True)
        return None
    return TrainingCurveLogger(path)


@click.command()
@click.option("--config", "config", type=click.Path(path_type=Path), default=None,
              help="Recipe YAML (see train/*.yaml). Default: td3_lite (TD3 on the lite saliency model, the CPU "
                   "default, shipped in the package).")
@click.option("--data", type=click.Path(path_type=Path), default=None,
              help="Dataset root (DADA layout, e.g. from `drivex synth`, or DAD). Default: ./drivex-bench, the "
                   "README's synthetic benchmark (120 clips, seed 0), generated there on first use.")
@click.option("--out", type=click.Path(path_type=Path), default=None,
              help="Run folder to write. Default: ./runs/<recipe name>, or the next free ./runs/<recipe name>-N "
                   "(with --resume: the latest of them).")
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE",
              help="Override a recipe field, e.g. --set train.epochs=5 --set td3.actor_lr=1e-4 (repeatable).")
@click.option("--resume", is_flag=True,
              help="Continue the run in --out from its last finished epoch, with the run's own recipe.yaml "
                   "(--set may change train.epochs, train.threads and where it trains, nothing it learns). A "
                   "folder with no run yet, or a run killed before its first epoch ended, starts from the "
                   "beginning; a folder of other files, or a run without state_last.pt (copied or imported), is "
                   "refused.")
@click.option("--force", is_flag=True, help="Start afresh even if --out already holds a run (without it a folder "
              "holding state_last.pt or any agent_*.pt is refused): its agents (kept epochs included), resume "
              "files and saliency.pt are removed; its evaluations and other files stay. The bundled model's "
              "folder is refused even so.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
def train(config: Path | None, data: Path | None, out: Path | None, overrides: tuple[str, ...], resume: bool,
          force: bool, quiet: bool) -> None:
    """Train an agent (TD3 by default; SAC and supervised-only SL by recipe) on DATA into OUT.

    With no arguments at all, `drivex train` trains the default recipe on the default synthetic
    benchmark (generated in ./drivex-bench on first use) into ./runs/td3_lite (or the next free
    ./runs/td3_lite-N), and prints the commands to evaluate and explain the run.

    If the recipe gives no saliency weights, G is first trained on the dataset's attention maps. Each
    epoch ends with validation by the `drive` protocol; OUT holds agent_best.pt (best validation AP; with
    train.select=accident_loss the lowest validation accident loss; with train.select=average the mean
    of the weights of the epochs from train.average_from on, also kept as agent_average.pt),
    agent_last.pt, state_last.pt (for --resume), metrics.jsonl, recipe.yaml,
    saliency.pt and train.rrd; a state with the hazard part (train/td3_hazard.yaml) also hazard.pt, the
    image hazard detector, trained after G (in hazard/) unless the recipe's hazard.weights gives one.
    """
    from drivex.distributed import env_rank, teardown
    from drivex.explain.runner import refuse_bundled
    from drivex.io.writable import require_output_folder, require_own_folder
    from drivex.precision import check_device
    from drivex.runs import is_run_recipe
    from drivex.training import defaults
    from drivex.training.agent import LAST, clear_run, remove_stale_temporaries, train_agent
    from drivex.training.preflight import check_training_inputs, warn_unused_settings
    from drivex.training.recipe import check_values, load_recipe, resumed_recipe

    main = env_rank() == 0  # under torchrun only rank 0 writes the run (and prints)
    defaulted = out is None or data is None
    if defaulted and int(os.environ.get("WORLD_SIZE", "1")) > 1:
        raise DrivexError("under torchrun give --data and --out (every process must train on the same folders)")
    if out is None:
        base = defaults.RUNS / defaults.run_name(config)
        out = (defaults.latest_run(base) or base) if resume else defaults.next_free_run(base)
    refuse_bundled(out, "training into it", "give another --out")
    require_output_folder(out)
    _require_trainable_folder(out, resume, force)
    stored = out / "recipe.yaml"
    if resume and stored.is_file():  # the run's own recipe, whatever the default or --config says now
        recipe = resumed_recipe(stored, list(overrides), config)
    else:
        recipe = load_recipe(config or defaults.DEFAULT_RECIPE, list(overrides))
    check_values(recipe)
    if main:
        warn_unused_settings(recipe)
    check_device(recipe.train.device)  # before anything is written (torch says so only at the first tensor move)
    if resume and (out / LAST).is_file() and main:
        _check_resumed(out / LAST, recipe, data if data is not None else defaults.DEFAULT_BENCH)
    if int(os.environ.get("WORLD_SIZE", "1")) <= 1:  # under torchrun rank 0 may already be writing it
        require_own_folder(out, "recipe.yaml", "drivex run", allowed=resume or force, owns=is_run_recipe)
    if defaulted:
        click.echo(f"run:  {out} (recipe {config or defaults.run_name(None) + ', the default'})", err=True)
    if data is None:
        data = defaults.DEFAULT_BENCH
        what = (f"the default synthetic benchmark, {defaults.DEFAULT_BENCH_CLIPS} clips, seed "
                f"{defaults.DEFAULT_BENCH_SEED}")
        if defaults.bench_present(data):  # whatever is there: it may be a benchmark the user made at that path
            found = defaults.listed_clips(data)
            click.echo(f"data: {data} (reused: the benchmark already there"
                       f"{'' if found is None else f', {found} clips'}; generated, it is {what})", err=True)
        else:
            click.echo(f"data: {data} (generating {what}: about a minute on 2 cores)", err=True)
        defaults.ensure_default_bench(data, progress=not quiet)
    check_training_inputs(recipe, data, out, fresh=force and not resume)
    if force and not resume and main:
        clear_run(out)
    if out.is_dir() and main:  # what a killed run left half-written; rank 0's alone: another rank cleaning
        # could delete the temporary rank 0's logger already has open (the rename of train.rrd then fails)
        remove_stale_temporaries(out, also=("train.rrd",))
    sinks = []
    if recipe.train.log_rerun and main:
        logger = _curve_logger(out / "train.rrd")
        if logger is not None:
            sinks.append(logger)
    try:
        best = train_agent(recipe, data, out, resume=resume, progress=not quiet, sinks=sinks)
    finally:
        for sink in sinks:
            sink.close()
        teardown()
    if not main:
        return
    shown = {k: v for k, v in best.items() if k.startswith("val/") and v is not None}
    which = (f"average of epochs {best['averaged_epochs'][0]}-{best['averaged_epochs'][1]}" if "averaged_epochs" in best
             else f"best epoch {best.get('epoch', '-')}")
    click.echo(f"{which}: " + ", ".join(f"{k[4:]}={v:.4g}" for k, v in shown.items()))
    click.echo(f"run: {out}  (evaluate: drivex eval {out} --data {data})")
    click.echo("next:\n" + "\n".join(f"  {line}" for line in defaults.next_steps(out, data)))


def _require_trainable_folder(out: Path, resume: bool, force: bool) -> None:
    """Refuse what would replace or mix with a run: without --resume or --force a folder that holds one (its
    resume state or any agent: a finished, copied or imported run has agents and no resume state); with --resume
    a run that has agents but nothing to resume from, and a folder of other files."""
    from drivex.training.agent import RUN_FILES, STATE

    if not out.is_dir():
        return
    held = [n for n in (STATE, *sorted(p.name for p in out.glob("agent_*.pt"))) if (out / n).is_file()]
    if held and not (resume or force):
        raise DrivexError(f"{out}: already holds a run ({', '.join(held[:3])}{', ...' if len(held) > 3 else ''}); "
                          "pass --resume to continue it or --force to start afresh")
    if not resume:
        return
    if held and STATE not in held and not _first_epoch_left(out, held):
        raise DrivexError(f"{out}: holds agents ({', '.join(held[:3])}) but no {STATE} to resume from (a copied "
                          "or imported run, or one trimmed after training); pass --force instead of --resume to "
                          "train afresh in it (its agents are removed), or give a new --out")
    from drivex.runs import is_run_recipe

    if (out / "recipe.yaml").is_file() and not is_run_recipe(out / "recipe.yaml"):
        raise DrivexError(f"{out}: its recipe.yaml is not a drivex run's (a run's holds every field); give the "
                          "run's folder, or leave out --resume to start one in a new folder")
    run_files = {*RUN_FILES, "train.rrd"}
    foreign = sorted(p.name for p in out.iterdir() if p.name not in run_files and not p.name.startswith("."))
    if foreign and not (out / "recipe.yaml").is_file():
        raise DrivexError(f"{out}: holds files ({', '.join(foreign[:3])}) but no drivex run to resume (no "
                          "recipe.yaml); give the run's folder, or leave out --resume to start one")


def _first_epoch_left(out: Path, agents: list[str]) -> bool:
    """Whether ``agents`` are what a run killed inside its first epoch left: its own recipe beside them, none of
    them imported (``source``) or from a later epoch. Each epoch writes its agents before its resume state, so
    such a run has agents and no state_last.pt, and --resume starts it from the beginning."""
    import torch

    if not (out / "recipe.yaml").is_file():
        return False
    for name in agents:
        try:
            meta = torch.load(out / name, map_location="cpu", weights_only=True).get("meta", {})
        except Exception:  # a file torch cannot read is nothing a first epoch wrote whole
            return False
        if not isinstance(meta, dict) or "source" in meta or int(meta.get("epoch", 0)) != 1:
            return False
    return bool(agents)


def _check_resumed(last: Path, recipe, data: Path) -> None:
    """--resume continues a run (its latest agent ``last``) on the data it was trained on, and not below the
    epochs it has finished."""
    import torch

    from drivex.runs import trained_on_other_data

    out = last.parent
    meta = torch.load(last, map_location="cpu", weights_only=True).get("meta", {})
    done = int(meta.get("epoch", 0))
    if recipe.train.epochs < done:
        raise DrivexError(f"{out}: has finished {done} epochs; --resume may raise train.epochs, not lower it to "
                          f"{recipe.train.epochs} (evaluate an epoch's agent instead, or start afresh with --force)")
    trained_on = trained_on_other_data(meta, data)
    if trained_on is not None:
        raise DrivexError(f"{out}: was trained on {trained_on}; --resume continues it on the same data "
                          f"(give --data {trained_on}), not on {Path(data).resolve()}")
    if done >= recipe.train.epochs:
        click.echo(f"{out}: has finished its {done} epoch{'s' * (done != 1)}: nothing left to train (--set "
                   "train.epochs=N to train more); its best so far:", err=True)
    elif done:
        click.echo(f"{out}: resuming after epoch {done} of {recipe.train.epochs}", err=True)
