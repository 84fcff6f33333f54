"""Checks `drivex train` makes before it writes anything: the data, the given weights, the run folder.

Each problem found here is a one-line error and leaves no run folder behind; found later (inside the
training loop) it would leave a folder holding a recipe and nothing else.
"""

from __future__ import annotations

from pathlib import Path

from drivex.io.writable import require_writable
from drivex.training.recipe import Recipe


def check_training_inputs(recipe: Recipe, data: Path, out: Path) -> None:
    """Raise a :class:`~drivex.errors.DrivexError` naming the file if the run cannot start."""
    from drivex.attention.saliency import build_saliency_model, load_saliency_weights
    from drivex.training.agent import training_and_validation

    training_and_validation(data, recipe, recipe.env.interval)  # every phase line and video of both splits
    if recipe.saliency.weights:
        s = recipe.saliency
        load_saliency_weights(build_saliency_model(s.model, s.input_shape), s.weights)
    require_writable(out)
