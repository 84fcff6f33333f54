"""``drivex domain-fit``: give a run its domain model, so `drivex explain` can say how unlike training a video is."""

from __future__ import annotations

import json
from pathlib import Path

import click

from drivex.errors import DrivexError


@click.command("domain-fit")
@click.argument("run", type=click.Path(exists=True, file_okay=False, path_type=Path))
@click.option("--data", type=click.Path(exists=True, file_okay=False, path_type=Path), required=True,
              help="The data the run was trained on (its training split is fitted, its validation split, or a "
                   "held-out tenth of the training clips without one, calibrates).")
@click.option("--json", "as_json", is_flag=True, help="Print the calibration as one JSON object.")
def domain_fit(run: Path, data: Path, as_json: bool) -> None:
    """Fit RUN/domain.npz: the mean and covariance of G's features on the training clips, calibrated so that
    99 % of the held-out clips' frames score a domain shift below 1.

    `drivex train` writes it at the end of training; this command is for runs made before it did, or
    imported from DRIVE. The file is replaced atomically.
    """
    from drivex.explain.domain import DOMAIN, clip_features, fit_domain
    from drivex.runs import load_run
    from drivex.training.agent import make_env, training_and_validation

    agent = load_run(run, domain=False)  # the file it has, if any, is the one being replaced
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
