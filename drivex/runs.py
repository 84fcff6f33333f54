"""A run folder: what `drivex train` (or `drivex import-drive`) writes and what eval/explain load.

    RUN/recipe.yaml        the resolved recipe (every field, overrides applied)
    RUN/saliency.pt        the saliency model G the agent looks through
    RUN/hazard.pt          the image hazard detector, for a state with the ``hazard`` part
    RUN/agent_best.pt      the learner at its best validation AP ("best"), RUN/agent_last.pt the latest
    RUN/agent_average.pt   with train.average_from: the mean of the epochs' weights (train.select: average
                           makes it agent_best.pt)
    RUN/state_last.pt      everything needed to resume exactly (learner, replay, RNGs, epoch)
    RUN/metrics.jsonl      one JSON line per epoch
    RUN/train.rrd          training curves (Rerun)
    RUN/domain.npz         what the training frames looked like, for the domain-shift score

A checkpoint file ``agent_*.pt`` may be given instead of a folder: its run is the folder it is in.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import torch
import yaml

from drivex.agents import Learner, make_learner
from drivex.agents.bounds import STATE_BOUNDS, load_state_bounds
from drivex.agents.policy import Policy
from drivex.attention.fusion import FusionConfig
from drivex.attention.saliency import build_saliency_model, load_saliency_weights
from drivex.attention.state import StateSpec
from drivex.config_io import to_dict
from drivex.data.preprocess import FrameCrop, crop_to_aspect
from drivex.env.observer import AttentionObserver
from drivex.errors import DrivexError, WeightsError
from drivex.explain.domain import DOMAIN, DomainModel, load_domain
from drivex.io.atomic import atomic_path
from drivex.training.recipe import Recipe, load_recipe
from drivex.weights_check import require_finite

RECIPE, SALIENCY, BEST, LAST = "recipe.yaml", "saliency.pt", "agent_best.pt", "agent_last.pt"
HAZARD = "hazard.pt"
#: Channels of G's feature volume V (MLNet and lite alike).
VOLUME_CHANNELS = 64


#: The sections every recipe.yaml `drivex train` has written holds (later releases added more): every
#: learner's, where a recipe a user writes names its own learner's at most.
_RUN_RECIPE_SECTIONS = ("learner", "seed", "saliency", "env", "reward", "replay", "train", "td3", "sac", "sl")


def is_run_recipe(path: Path) -> bool:
    """Whether ``path`` is a recipe.yaml a run wrote (every field, so at least :data:`_RUN_RECIPE_SECTIONS`),
    rather than a user's file of that name (a recipe such as train/td3_lite.yaml, or anything else); one with
    every section that does not load raises its :class:`~drivex.config_io.ConfigError`."""
    try:
        data = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError):
        return False
    if not isinstance(data, dict) or not all(k in data for k in _RUN_RECIPE_SECTIONS):
        return False
    load_recipe(path)  # a run's recipe, hand-edited into one that does not load: that error names the key
    return True


def save_recipe(path: Path, recipe: Recipe) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(yaml.safe_dump(to_dict(recipe), sort_keys=False))


def learner_config_for(recipe: Recipe, image_hw: tuple[int, int], input_hw: tuple[int, int]):
    """The chosen learner's config with the data geometry, the state's size and the recipe's seed filled in."""
    cfg = recipe.learner_config
    aux = dataclasses.replace(cfg.aux, image_hw=tuple(image_hw), input_hw=tuple(input_hw))
    network = dataclasses.replace(cfg.network, dim_state=StateSpec(recipe.state).dim(VOLUME_CHANNELS))
    return dataclasses.replace(cfg, aux=aux, network=network, seed=recipe.seed)


def fusion_config(recipe: Recipe) -> FusionConfig:
    return FusionConfig(mode=recipe.env.fusion, rho=recipe.env.rho, margin=recipe.env.margin)


def make_observer(recipe: Recipe, model: torch.nn.Module, precision: str = "fp32",
                  hazard_net: torch.nn.Module | None = None) -> AttentionObserver:
    """G inside the observer the recipe asks for: its fusion rule and its state (``drive`` or ``drivex``),
    run at ``precision`` (a resolved one: fp32, bf16 or fp16), with the hazard detector its state reads if any."""
    return AttentionObserver(model, model.input_shape, fusion_config(recipe), precision=precision, state=recipe.state,
                             flow=recipe.flow, hazard_net=hazard_net)


def load_run_hazard(folder: Path, recipe: Recipe) -> torch.nn.Module | None:
    """The run's hazard detector (RUN/hazard.pt) when its state reads one, else None."""
    from drivex.attention.hazard import load_hazard_net

    if not StateSpec(recipe.state).needs_hazard:
        return None
    if not (folder / HAZARD).exists():
        raise DrivexError(f"{folder}: the run's state {recipe.state!r} reads the hazard detector, and it has no "
                          f"{HAZARD}")
    return load_hazard_net(folder / HAZARD)[0]


@dataclass
class LoadedRun:
    """A trained agent ready to act: the recipe, G inside an observer, and the learner (for eval, explain
    and the app an inference-only :class:`~drivex.agents.policy.Policy`, see :func:`load_run`)."""

    path: Path
    recipe: Recipe
    observer: AttentionObserver
    learner: Learner | Policy
    checkpoint: Path
    meta: dict
    domain: DomainModel | None = None
    """What the training frames looked like (RUN/domain.npz), for the domain-shift score; None if absent."""

    @property
    def step_fps(self) -> float:
        """Steps per second the agent was trained at (DRIVE: 30 fps / 5 = 6)."""
        return float(self.meta.get("step_fps", 6.0))

    @property
    def input_shape(self) -> tuple[int, int]:
        return self.observer.input_shape

    @property
    def image_hw(self) -> tuple[int, int]:
        """(H, W) of the footage the agent was trained on (every checkpoint says: :func:`load_run` needs it)."""
        h, w = self.meta["image_hw"]
        return int(h), int(w)


def epoch_checkpoint(epoch: int) -> str:
    """File name of epoch ``epoch``'s agent in a run trained with ``train.keep_epochs``."""
    return f"agent_epoch{epoch}.pt"


def resolve_checkpoint(run: str | Path, which: str = "best") -> tuple[Path, Path]:
    """(run folder, agent checkpoint) for a run folder or an agent checkpoint file."""
    run = Path(run)
    if run.is_file():
        if run.suffix not in (".pt", ".pth"):
            raise DrivexError(f"{run}: not a run folder or an agent checkpoint (agent_*.pt)")
        return run.parent, run
    if not run.is_dir():
        raise DrivexError(f"{run}: no such run folder or checkpoint")
    names = {"best": BEST, "last": LAST}
    for name in (names[which], LAST, BEST):
        if (run / name).exists():
            return run, run / name
    raise DrivexError(f"{run}: not a drivex run (no {BEST} or {LAST})")


def load_run(run: str | Path, which: str = "best", device: str = "cpu", precision: str | None = None,
             inference: bool = True, domain: bool = True, bounds: bool = True) -> LoadedRun:
    """Load a run (folder or ``agent_*.pt``) for evaluation or explanation.

    ``precision`` (``auto``, ``fp32``, ``bf16``, ``fp16``) is what G runs in (:mod:`drivex.precision`);
    None takes the run's ``train.precision`` (fp32 for runs from before that field).
    With ``inference`` (the default) the agent is a :class:`Policy`: its networks only, no optimisers,
    targets or noise state; ``inference=False`` builds the full learner. With ``bounds`` the policy clips
    its inputs to the run's state bounds (RUN/state_bounds.npz, :mod:`drivex.agents.bounds`) if it has them.
    """
    from drivex.precision import resolve_precision

    folder, ckpt = resolve_checkpoint(run, which)
    recipe_path = folder / RECIPE
    if not recipe_path.exists():
        beside = f" beside {ckpt.name}: an agent checkpoint is read with its run's files" if Path(run).is_file() else ""
        raise DrivexError(f"{folder}: not a drivex run (no {RECIPE}{beside})")
    recipe = load_recipe(recipe_path)
    resolved = resolve_precision(precision or recipe.train.precision, device)
    model = build_saliency_model(recipe.saliency.model, recipe.saliency.input_shape)
    if not (folder / SALIENCY).exists():
        raise DrivexError(f"{folder}: the run has no saliency model ({SALIENCY}); for an imported DRIVE run, "
                          "import it again with --mlnet mlnet_25.pth")
    load_saliency_weights(model, folder / SALIENCY)
    try:
        observer = make_observer(recipe, model, precision=resolved, hazard_net=load_run_hazard(folder, recipe))
    except ValueError as e:
        raise WeightsError(f"{folder / HAZARD}: {e}") from None
    observer = observer.to(device)
    try:
        state = torch.load(ckpt, map_location=device, weights_only=True)
    except Exception as e:
        raise WeightsError(f"{ckpt}: not a drivex agent checkpoint ({type(e).__name__})") from None
    if not isinstance(state, dict) or "learner" not in state or "meta" not in state:
        raise WeightsError(f"{ckpt}: not a drivex agent checkpoint (expected 'learner' and 'meta')")
    require_finite(state["learner"], ckpt, "agent weights")
    meta = state["meta"]
    config = learner_config_for(recipe, meta["image_hw"], model.input_shape)
    learner = Policy(recipe.learner, config, device) if inference else make_learner(recipe.learner, config, device)
    try:
        if inference:
            learner.load_learner_state(state["learner"])
        else:
            learner.load_state_dict(state["learner"])
    except (KeyError, RuntimeError) as e:
        raise WeightsError(f"{ckpt}: does not fit a {recipe.learner} learner ({str(e).splitlines()[0]})") from None
    if bounds and inference:
        learner.bounds = load_state_bounds(folder / STATE_BOUNDS)
        if learner.bounds is not None and learner.bounds.dim != config.network.dim_state:
            raise WeightsError(f"{folder / STATE_BOUNDS}: holds bounds for {learner.bounds.dim} state dimensions, "
                               f"the run's state has {config.network.dim_state}; refit them with: drivex "
                               f"state-bounds {folder} --data DATA")
    domain_model = load_domain(folder / DOMAIN) if domain else None
    if domain_model is not None and not domain_model.fits(VOLUME_CHANNELS):
        raise WeightsError(f"{folder / DOMAIN}: has {domain_model.mean.shape[0]} features, its "
                           f"{domain_model.features!r} features are {domain_model.expected_size(VOLUME_CHANNELS)} "
                           f"long here; refit it with: drivex domain-fit {folder} --data DATA")
    return LoadedRun(folder, recipe, observer, learner, ckpt, dict(meta), domain_model)


def shared_crop(agents: Sequence[LoadedRun], height: int, width: int, what: str | Path) -> FrameCrop | None:
    """The one cut (:func:`crop_to_aspect`) that fits a ``height`` x ``width`` video to every agent's training
    footage; :class:`DrivexError` when agents trained on footage of different shapes would cut it differently."""
    crops = {crop_to_aspect(height, width, a.image_hw) for a in agents}
    if len(crops) > 1:
        raise DrivexError(f"the runs were trained on footage of different aspect ratios, so they would cut {what} "
                          "differently; use --fit pad, or runs trained on one kind of footage")
    return crops.pop()


def load_ensemble(runs: Sequence[str | Path], device: str = "cpu", precision: str | None = None) -> list[LoadedRun]:
    """Load several runs (folders or ``agent_*.pt``) that play a clip as one ensemble, inference-only.

    Each member plays on its own; their steps must line up, so they must share the frame interval and the
    model input their fixations are in (a run's epochs, or runs of one recipe, do)."""
    if not runs:
        raise DrivexError("no run given")
    agents = [load_run(r, device=device, precision=precision) for r in runs]
    first = agents[0]
    for other in agents[1:]:
        if (other.recipe.env.interval != first.recipe.env.interval or other.input_shape != first.input_shape
                or abs(other.step_fps - first.step_fps) > 1e-6):
            raise DrivexError(f"{other.checkpoint} cannot join an ensemble with {first.checkpoint}: frame interval "
                              f"{other.recipe.env.interval}, {other.step_fps:g} steps/s and input {other.input_shape} "
                              f"against {first.recipe.env.interval}, {first.step_fps:g} steps/s and "
                              f"{first.input_shape} (the steps must line up)")
    return agents


def trained_on_other_data(meta: dict, data: str | Path) -> str | None:
    """The data folder a checkpoint's ``meta`` says its run was trained on, when that folder still exists and
    is not ``data``; None otherwise (the same data, or a run that does not say, or data since moved)."""
    trained_on = meta.get("data")
    if trained_on and Path(trained_on).exists() and Path(trained_on).resolve() != Path(data).resolve():
        return trained_on
    return None


def save_agent(path: Path, learner: Learner, meta: dict) -> None:
    """The learner's full state with ``meta`` (epoch, image size, validation metrics), atomically."""
    with atomic_path(path) as tmp:
        torch.save({"learner": learner.state_dict(), "meta": meta}, tmp)
