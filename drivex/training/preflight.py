"""Checks `drivex train` makes before it writes anything: the data, the given weights, the run folder.

Each problem found here is a one-line error and leaves no run folder behind; found later (inside the
training loop) it would leave a folder holding a recipe and nothing else.
"""

from __future__ import annotations

import warnings
from pathlib import Path

from drivex.errors import DrivexError, some_of
from drivex.io.writable import require_writable
from drivex.training.recipe import Recipe


def check_training_inputs(recipe: Recipe, data: Path, out: Path, fresh: bool = False) -> None:
    """Raise a :class:`~drivex.errors.DrivexError` naming the file if the run cannot start. ``fresh``: ``out``'s
    G and hazard detector are to be removed first (``--force``), so they count as absent."""
    from drivex.attention.hazard import load_hazard_net
    from drivex.attention.saliency import build_saliency_model, load_saliency_weights
    from drivex.attention.state import StateSpec
    from drivex.runs import HAZARD, SALIENCY, make_observer
    from drivex.training.agent import g_training_clips, training_and_validation
    from drivex.training.rollout import require_one_step_rate

    train, held, _ = training_and_validation(data, recipe, recipe.env.interval)  # every phase line and video
    require_one_step_rate([*train, *held])  # validation scores them at one rate: fail now, not after epoch 1
    asked = [name for name, on in ((f"{recipe.learner}.aux.committed", recipe.learner_config.aux.committed),
                                   ("reward.committed", recipe.reward.committed)) if on]
    if asked and not any(c.committed_s > 0 for c in train):
        warnings.warn(f"{' and '.join(asked)}: no training clip of {data} says when its accident is committed "
                      "(drivex synth's distinct_frame): every clip trains with the horizon's labels", stacklevel=2)
    kinds = {c.label for c in held}
    if held and len(kinds) < 2 and recipe.train.select == "ap":
        lacking = "accident" if 1 not in kinds else "harmless"
        warnings.warn(f"{data}: the validation clips hold no {lacking} clip, so their AP cannot rank the epochs (the "
                      "first stays the best); give a validation split with both, or train.select: accident_loss "
                      "or average", stacklevel=2)
    s, h = recipe.saliency, recipe.hazard

    def kept(name: str) -> bool:  # what the run keeps of what is in out
        return not fresh and (out / name).exists()

    if not s.weights and not kept(SALIENCY):  # G is to be trained first (a resumed run has its G)
        g_training_clips(recipe, train, data)
    g = build_saliency_model(s.model, s.input_shape)
    if s.weights:
        load_saliency_weights(g, s.weights)
    # the detector's file is read only where the run will copy it (a resumed run keeps the one it has)
    if h.weights and StateSpec(recipe.state).needs_hazard and not kept(HAZARD):
        try:
            make_observer(recipe, g, hazard_net=load_hazard_net(h.weights)[0])
        except ValueError as e:  # the detector reads another input than G
            raise DrivexError(f"hazard.weights: {Path(h.weights).name}: {e}") from None
    if StateSpec(recipe.state).needs_hazard and not h.weights and not kept(HAZARD):
        _check_hazard_training(recipe, train)
    require_writable(out)


def unused_settings(recipe: Recipe) -> dict[str, list[str]]:
    """The sections the recipe sets away from their defaults that this run does not read: another learner's
    (``sac:`` in a recipe whose learner is td3) and ``hazard:`` when the state has no hazard part. Section ->
    the dotted names of its changed fields."""
    from drivex.attention.state import StateSpec
    from drivex.config_io import to_dict
    from drivex.training.recipe import LEARNER_SECTIONS, flat_fields

    unused = [s for s in LEARNER_SECTIONS if s != recipe.learner]
    if not StateSpec(recipe.state).needs_hazard:
        unused.append("hazard")
    given, default = flat_fields(to_dict(recipe)), flat_fields(to_dict(Recipe()))
    out = {s: [k for k in given if k.startswith(f"{s}.") and given[k] != default.get(k)] for s in unused}
    return {s: keys for s, keys in out.items() if keys}


def warn_unused_settings(recipe: Recipe) -> None:
    """One warning per section :func:`unused_settings` finds (`drivex train`, once the recipe is checked)."""
    for section, keys in unused_settings(recipe).items():
        why = (f"the learner is {recipe.learner}" if section != "hazard"
               else f"state {recipe.state!r} has no hazard part")
        warnings.warn(f"{some_of(keys, 3)}: set, but {why}, so the {section} section is not used", stacklevel=2)


def _check_hazard_training(recipe: Recipe, train: list) -> None:
    """A state with the hazard part and no hazard.weights trains its detector after G: from a lite G, with
    settings it can use, on clips with hazard boxes (a benchmark of `drivex synth`)."""
    from drivex.training.hazard import recipe_hazard_config, require_hazard_boxes

    recipe_hazard_config(recipe)
    for clip in train:
        require_hazard_boxes(clip, f"state {recipe.state} reads a hazard detector trained on a benchmark made by "
                                   "`drivex synth`; give one as hazard.weights")
