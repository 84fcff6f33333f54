"""``drivex domain-fit``: give a run its domain model, so `drivex explain` can say how unlike training a video is."""

from __future__ import annotations

import json
from pathlib import Path

import click

from drivex.cli.types import FiniteFloat
from drivex.errors import DrivexError


@click.command("domain-fit")
@click.argument("run", type=click.Path(exists=True, file_okay=False, path_type=Path))
@click.option("--data", type=click.Path(exists=True, file_okay=False, path_type=Path), required=True,
              help="The data the run was trained on (its training split is fitted, its validation split, or a "
                   "held-out tenth of the training clips without one, calibrates).")
@click.option("--json", "as_json", is_flag=True, help="Print the calibration as one JSON object.")
def domain_fit(run: Path, data: Path, as_json: bool) -> None:
    """Fit RUN/domain.npz: the mean and covariance of the frames' texture statistics (local binary patterns of
    the picture at three scales) on the training clips, calibrated so that 99 % of the held-out clips' frames
    score a domain shift below 1.

    `drivex train` writes it at the end of training; this command is for runs made before it did (or with
    G's features, as earlier versions did), or imported from DRIVE. The file is replaced atomically.
    """
    from drivex.explain.domain import DOMAIN, clip_features, fit_domain
    from drivex.explain.runner import refuse_bundled
    from drivex.runs import load_run
    from drivex.training.agent import make_env, training_and_validation

    agent = load_run(run, domain=False)  # the file it has, if any, is the one being replaced
    refuse_bundled(agent.path, f"writing a new {DOMAIN}",
                   f"copy it first (cp -r {agent.path} my_run) and fit that copy")
    _warn_if_other_data(run, agent.meta, data, "the domain model then describes this data, and domain_shift "
                        "measures the distance from it")
    train, held, _ = training_and_validation(data, agent.recipe, agent.recipe.env.interval)
    if not train or not held:
        raise DrivexError(f"{data}: needs training and held-out clips to fit and calibrate a domain model")
    env = make_env(agent.recipe, train, agent.observer, None, False)
    model = fit_domain(clip_features(env, train), clip_features(env, held))
    model.save(agent.path / DOMAIN)
    q50, q95, q99 = (float(q) for q in model.held_out_quantiles)
    if as_json:
        click.echo(json.dumps({"domain": str(agent.path / DOMAIN), "n_train": model.n_train,
                               "n_held_out": model.n_held_out, "held_out_quantiles": [q50, q95, q99]}))
    else:
        click.echo(f"wrote {agent.path / DOMAIN}: fitted on {model.n_train} frames of {len(train)} clips, "
                   f"calibrated on {model.n_held_out} frames of {len(held)} held-out clips (held-out median "
                   f"{q50:.2f}, 95th percentile {q95:.2f}, 99th 1.00)")


@click.command("state-bounds")
@click.argument("run", type=click.Path(exists=True, file_okay=False, path_type=Path))
@click.option("--data", type=click.Path(exists=True, file_okay=False, path_type=Path), default=None,
              help="The data the run was trained on (the states of its training clips are fitted); needed "
                   "unless --remove.")
@click.option("--percentile", type=FiniteFloat(0.0, 50.0, max_open=True), default=5.0, show_default=True,
              help="Clip each state dimension to this percentile and 100 less it (0: the training minimum and "
                   "maximum).")
@click.option("--remove", is_flag=True, help="Delete RUN/state_bounds.npz instead: the run acts on its inputs as "
                                             "they are.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
@click.option("--json", "as_json", is_flag=True, help="Print what was written as one JSON object.")
def state_bounds(run: Path, data: Path | None, percentile: float, remove: bool, quiet: bool, as_json: bool) -> None:
    """Fit RUN/state_bounds.npz: each dimension of the agent's state clipped, at inference, to the range it
    took on the training clips (its PERCENTILE-th to (100 - PERCENTILE)-th percentile over every step of the
    run's own rollouts).

    A network extrapolates on inputs beyond anything training showed; bounded, such an input counts as the
    most extreme one training had. `eval`, `explain`, the app and `faithfulness` apply the file when the run
    has it; the networks are not changed, and without the file a run acts exactly as before. The file is
    replaced atomically. On the agents measured so far it lowers the peaks on benign real footage but
    quiets few clips (docs/experiments.md, "Transfer to real footage"); on the bundled model, whose real
    clips are quiet without it, it makes two of the six alarm.
    """
    from drivex.agents.bounds import STATE_BOUNDS, fit_state_bounds
    from drivex.explain.runner import refuse_bundled
    from drivex.runs import load_run
    from drivex.training.agent import make_env, training_and_validation
    from drivex.training.rollout import observed_states

    agent = load_run(run, bounds=False)  # the file it has, if any, is the one being replaced
    target = agent.path / STATE_BOUNDS
    refuse_bundled(agent.path, f"{'removing' if remove else 'writing'} {STATE_BOUNDS}",
                   f"copy it first (cp -r {agent.path} my_run) and {'change' if remove else 'fit'} that copy")
    if remove:
        if data is not None:
            raise click.UsageError("--remove deletes the bounds the run has and fits none: give it no --data")
        had = target.exists()
        target.unlink(missing_ok=True)
        click.echo(json.dumps({"state_bounds": None}) if as_json
                   else f"removed {target}" if had else f"{target}: there was none to remove")
        return
    if data is None:
        raise click.UsageError("give --data ROOT, the data the run was trained on (or --remove)")
    _warn_if_other_data(run, agent.meta, data, "the bounds then come from this data's rollouts")
    train, _, _ = training_and_validation(data, agent.recipe, agent.recipe.env.interval)
    if not train:
        raise DrivexError(f"{data}: has no training clips to fit state bounds on")
    env = make_env(agent.recipe, train, agent.observer, None, False)
    states = observed_states(env, agent.learner, train, agent.recipe.env.batch_size, progress=not quiet)
    if states.shape[1] != agent.learner.config.network.dim_state:
        raise DrivexError(f"{run}: its environment gives {states.shape[1]}-long states, the agent takes "
                          f"{agent.learner.config.network.dim_state}")
    bounds = fit_state_bounds(states, percentile)
    bounds.save(target)
    if as_json:
        click.echo(json.dumps({"state_bounds": str(target), "percentile": percentile, "n_states": bounds.n_states,
                               "clips": len(train), "dim": bounds.dim}))
    else:
        click.echo(f"wrote {target}: {bounds.dim} dimensions clipped to their percentiles {percentile:g} to "
                   f"{100 - percentile:g} over {bounds.n_states} steps of {len(train)} training clips")


def _warn_if_other_data(run: Path, meta: dict, data: Path, consequence: str) -> None:
    """One stderr warning when ``data`` is not what the run was trained on (it still exists elsewhere); data that
    is no dataset is refused first, so that its error is the one line said."""
    from drivex.data.datasets import detect_kind

    detect_kind(data)
    from drivex.runs import trained_on_other_data

    trained_on = trained_on_other_data(meta, data)
    if trained_on is not None:
        click.echo(f"drivex: warning: {run} was trained on {trained_on}, not {data}: {consequence}", err=True)
