"""The training recipe: one frozen dataclass per section, loaded strictly from ``train/*.yaml``.

    learner: td3            # td3 | sac | sl
    seed: 0
    state: drivex           # drive (SPEC §3, 128-d) | drivex (position, motion) | parts a+b (drivex+change)
    saliency: {model: lite, weights: null, pretrain_epochs: 6}
    hazard: {weights: null, epochs: 2}  # the image hazard detector, for a state with the hazard part
    env: {batch_size: 5, interval: 5, fusion: dynamic}
    reward: {lambda_fn: 1.0}
    replay: {batch_size: 64, updates_per_step: 4}
    train: {epochs: 20}
    td3: {actor_lr: 3.0e-5}  # the chosen learner's hyperparameters (sac: / sl: likewise)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from drivex.agents.config import ReplayConfig, SACConfig, SLConfig, TD3Config
from drivex.attention.motion import FLOW_MODES
from drivex.attention.saliency.lite import TAP_STRIDES
from drivex.attention.state import StateSpec
from drivex.config_io import ConfigError, apply_overrides, from_dict, load_yaml, to_dict
from drivex.errors import some_of
from drivex.rewards import RewardConfig

LEARNER_SECTIONS = ("td3", "sac", "sl")


@dataclass(frozen=True)
class SaliencySection:
    """The saliency model G that the agent looks through (frozen during RL)."""

    model: str = "lite"
    """``lite`` (CPU) or ``mlnet`` (DRIVE's MLNet on VGG-16)."""
    input_shape: tuple[int, int] | None = None
    """Model input (H, W); the model's default (lite 240x320, mlnet 480x640) when null."""
    weights: str | None = None
    """Weights of G (a drivex saliency checkpoint or DRIVE's mlnet_25.pth). When null, G is first
    trained on the dataset's attention maps for ``pretrain_epochs`` epochs."""
    pretrain_epochs: int = 6
    """Epochs of supervised saliency training when no weights are given."""
    pretrain_batch_size: int = 8
    """Batch size of that training."""
    pretrain_lr: float = 1e-3
    """Learning rate of that training."""
    pretrain_loss: str = "kld+cc"
    """Loss of that training (``kld+cc``, ``kld``, ``cc`` or DRIVE's ``mlnet``)."""
    pretrain_interval: int = 10
    """Train G on every K-th frame of each training clip (neighbouring frames are near duplicates)."""
    pretrain_augment: bool = False
    """Randomise the appearance of G's training frames (exposure, white balance, contrast, saturation,
    tone, blur, noise, JPEG), for a G meant to transfer to real cameras."""


@dataclass(frozen=True)
class HazardSection:
    """The image hazard detector (:mod:`drivex.attention.hazard`) whose map the ``hazard`` state part reads;
    unused by the states without it."""

    weights: str | None = None
    """A detector's weights (``train/hazard_detector.py``'s file, or a run's ``hazard.pt``) for the same G input.
    When null, the detector is trained after G on the dataset's hazard boxes (a ``drivex synth`` benchmark's;
    real datasets have none, so give a detector trained on one)."""
    epochs: int = 2
    """Epochs of that training (each a pass over every step that shows the hazard, at every phase)."""
    stride: int = 8
    """The detector's grid: 8 (G's) or 4 (twice as fine; max-pooled to G's grid for the state)."""
    negatives: float = 0.25
    """Share of each training batch drawn from steps without a seen hazard, nothing marked."""

    def __post_init__(self) -> None:
        if self.epochs < 1:
            raise ValueError(f"hazard.epochs must be >= 1, got {self.epochs}")
        if self.stride not in TAP_STRIDES:
            raise ValueError(f"hazard.stride must be {' or '.join(map(str, TAP_STRIDES))}, got {self.stride}")
        if not 0.0 <= self.negatives < 1.0:
            raise ValueError(f"hazard.negatives is a share of the batch in [0, 1), got {self.negatives}")


@dataclass(frozen=True)
class EnvSection:
    """How clips are sampled and observed."""

    batch_size: int = 5
    """Clips per batch of episodes (DRIVE: 5)."""
    interval: int | None = None
    """Frame interval between steps; the dataset's default (DADA 5, DAD 1) when null."""
    fusion: str = "dynamic"
    """``dynamic`` (DAF: weight min(margin, previous score)) or ``static`` (weight rho)."""
    rho: float = 0.97
    """Top-down weight of static fusion."""
    margin: float = 0.5
    """Cap of the dynamic fusion weight."""
    cache: str = "memory"
    """Bottom-up cache: ``none``, ``memory`` or ``disk`` (memory-mapped fp16 files in RUN/cache)."""
    cache_gb: float = 4.0
    """Memory budget of the bottom-up cache (and the same again for cached frames), GiB."""

    def __post_init__(self) -> None:
        if self.cache not in ("none", "memory", "disk"):
            raise ValueError(f"env.cache must be none, memory or disk, got {self.cache!r}")
        if self.batch_size < 1:
            raise ValueError("env.batch_size must be >= 1")


#: train.select's rules that pick an epoch: the validation row's key, and whether higher is better.
SELECT_RULES = {"ap": ("val/ap", True), "accident_loss": ("val/accident_loss", False)}
#: Every train.select: the rules above, or ``average`` (no pick: the mean of the epochs' weights).
SELECT_CHOICES = (*SELECT_RULES, "average")


@dataclass(frozen=True)
class TrainSection:
    """The outer loop."""

    epochs: int = 20
    """Passes over the training clips."""
    val_split: str = "validation"
    """Split used to pick the best checkpoint (by ``select``)."""
    select: str = "ap"
    """What picks ``agent_best.pt`` on the validation split: ``ap`` (the drive protocol's AP, highest wins:
    DRIVE's rule) or ``accident_loss`` (the accident head's own time-weighted cross-entropy averaged over
    every validation step, lowest wins: it scores calibration, so confident false alarms count, and it is
    an average over hundreds of steps rather than a ranking of a dozen clips) pick an epoch; ``average``
    picks none: ``agent_best.pt`` is the mean of the weights of every epoch from ``average_from`` on."""
    average_from: int | None = None
    """From this epoch on, also keep the running mean of the agent's weights at the end of each epoch
    (stochastic weight averaging) as ``agent_average.pt``, validated every epoch as ``val_average/*``;
    null keeps none. ``select: average`` makes it the run's ``agent_best.pt``."""
    keep_epochs: bool = False
    """Also keep every epoch's agent as ``agent_epoch<N>.pt`` (to compare selection rules afterwards)."""
    phase_jitter: bool = False
    """Each epoch, play every training clip from a random phase of the frame interval (its first frame
    0 to ``env.interval - 1`` frames later): the same event seen through other frames, up to ``interval``
    times as many distinct episodes for no extra annotation. Validation and testing keep phase 0."""
    mirror: bool = False
    """Each epoch, play a random half of the training clips flipped left-right (frames, fixations and
    attention alike; :meth:`drivex.data.clip.Clip.mirror`): the same events with the traffic on the other
    side. Validation and testing are never mirrored."""
    val_every: int = 1
    """Validate every this many epochs (and always after the last)."""
    max_train_clips: int | None = None
    """Use at most this many training clips (quick runs)."""
    max_val_clips: int | None = None
    """Use at most this many validation clips."""
    threads: int | None = None
    """torch CPU threads; null keeps torch's default."""
    device: str = "cpu"
    """Training device (``cpu`` or ``cuda``)."""
    precision: str = "fp32"
    """What G's forward passes run in: ``fp32``, ``bf16``, ``fp16`` (GPU) or ``auto`` (bf16 where the
    hardware has it, see drivex.precision). The agent's networks and every master weight stay fp32.
    Also the default of `drivex eval` and `drivex faithfulness` on the run."""
    log_rerun: bool = True
    """Write training curves to RUN/train.rrd (needs the viewers package)."""

    def __post_init__(self) -> None:
        from drivex.precision import PRECISIONS

        if self.select not in SELECT_CHOICES:
            raise ValueError(f"train.select must be one of {', '.join(SELECT_CHOICES)}, got {self.select!r}")
        if self.average_from is not None and self.average_from < 1:
            raise ValueError(f"train.average_from must be an epoch >= 1 (or null), got {self.average_from}")
        if self.average_from is not None and self.average_from > self.epochs:
            raise ValueError(f"train.average_from is {self.average_from}, after the last epoch ({self.epochs}): "
                             "lower it or raise train.epochs")
        if self.select == "average" and self.average_from is None:
            raise ValueError("train.select: average needs train.average_from, the first epoch to average")
        if self.precision not in PRECISIONS:
            raise ValueError(f"train.precision must be one of {', '.join(PRECISIONS)}, got {self.precision!r}")



@dataclass(frozen=True)
class Recipe:
    """Everything `drivex train` needs besides the data and the output folder."""

    learner: str = "td3"
    """``td3`` (default), ``sac`` (DRIVE) or ``sl`` (supervised-only baseline)."""
    seed: int = 0
    """Seed of the environment, replay and learner: the same seed gives the same run on CPU."""
    state: str = "drive"
    """The agent's observation: ``drive`` (DRIVE's 128-d pooled state, SPEC §3, for reproducing DRIVE and
    the thesis), ``drivex`` (DRIVE's plus where the saliency is, optical-flow motion and looming, and the
    gaze; see :mod:`drivex.attention.state`) or parts joined by ``+`` (``pooled+where+motion+gaze``, or
    ``drivex+glance`` for drivex's state and the motion round the fixation, ``drivex+change`` for it and
    what changed since the clip began, ``drivex+hazard`` for it and the image hazard detector's peak and the
    motion there, see the ``hazard`` section)."""
    flow: str = "frame"
    """What optical flow tracks, for the states that read motion: ``frame`` (the whole letterboxed frame, as
    drivex always has; Farneback diverges at the bars' edge on about a quarter of synthetic steps, and the
    agents trained on it score higher on synthetic clips than with the clean flow) or ``picture`` (inside
    the letterbox bars only, which get zero flow; see :mod:`drivex.attention.motion`)."""
    saliency: SaliencySection = field(default_factory=SaliencySection)
    hazard: HazardSection = field(default_factory=HazardSection)
    env: EnvSection = field(default_factory=EnvSection)
    reward: RewardConfig = field(default_factory=RewardConfig)
    replay: ReplayConfig = field(default_factory=ReplayConfig)
    train: TrainSection = field(default_factory=TrainSection)
    td3: TD3Config = field(default_factory=TD3Config)
    sac: SACConfig = field(default_factory=SACConfig)
    sl: SLConfig = field(default_factory=SLConfig)

    def __post_init__(self) -> None:
        if self.learner not in LEARNER_SECTIONS:
            raise ValueError(f"learner must be one of {', '.join(LEARNER_SECTIONS)}, got {self.learner!r}")
        spec = StateSpec(self.state)  # an unknown state name is an error here, naming it
        if spec.needs_hazard and self.saliency.model != "lite":
            raise ValueError(f"state {self.state!r} reads the hazard detector, which is built on the lite G: "
                             f"saliency.model must be lite, not {self.saliency.model!r}")
        if self.flow not in FLOW_MODES:
            raise ValueError(f"flow must be one of {', '.join(FLOW_MODES)}, got {self.flow!r}")

    @property
    def learner_config(self) -> TD3Config | SACConfig | SLConfig:
        """The hyperparameters of the chosen learner."""
        return getattr(self, self.learner)


def load_recipe(path: str | Path | None, overrides: list[str] | None = None) -> Recipe:
    """A recipe from YAML (or the defaults when ``path`` is None) with ``key=value`` overrides."""
    data: dict[str, Any] = load_yaml(path) if path is not None else {}
    data = apply_overrides(data, list(overrides or []))
    where = f"{path or 'recipe'}{' with --set ' + ' '.join(overrides) if overrides else ''}"
    try:
        return from_dict(Recipe, data)
    except ConfigError as e:
        raise ConfigError(f"{where}: {e}") from None


#: Fields that count something: at least 1 when given (null, where allowed, keeps the default behaviour).
_COUNTS = ("epochs", "batch_size", "pretrain_batch_size", "pretrain_interval", "interval", "capacity",
           "updates_per_step", "val_every", "max_train_clips", "max_val_clips", "threads", "dim_state",
           "dim_latent", "hidden", "policy_delay", "actor_update_interval", "target_update_interval")


#: Weights, penalties, noise scales and budgets: 0 switches one off, below 0 it would turn the other way.
_NON_NEGATIVE = ("lambda_fn", "lambda_fp", "fixation_eta", "beta_accident", "beta_fixation", "decoder_weight_decay",
                 "latent_lambda", "policy_weight_decay", "actor_q_weight", "explore_noise_std",
                 "explore_noise_std_final", "explore_noise_clip", "target_noise_std", "target_noise_clip",
                 "alpha_min", "cache_gb")
#: Shares and discounts, in [0, 1].
_FRACTIONS = ("rho", "margin", "gamma", "tau")


def check_values(recipe: Recipe) -> None:
    """Refuse values that the schema's types let through but training cannot use, before anything is
    written: counts below 1, learning rates that are not positive, numbers that are not finite, negative
    weights, penalties and noise scales, shares outside [0, 1], an unknown device, fusion or saliency loss.
    Raises :class:`ConfigError` naming the field. `drivex train` calls it on the recipe it is to train;
    loading a run's recipe does not (an old run loads as it was written)."""
    from drivex.attention.fusion import FUSION_WEIGHTS
    from drivex.precision import DEVICE_PATTERN

    for key, value in flat_fields(to_dict(recipe)).items():
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            continue
        name = key.rsplit(".", 1)[-1]
        if not math.isfinite(value):
            raise ConfigError(f"{key}: must be a finite number, got {value}")
        if name in _COUNTS and value < 1:
            raise ConfigError(f"{key}: must be at least 1, got {value}")
        if name == "pretrain_epochs" and value < 0:
            raise ConfigError(f"{key}: must be 0 or more, got {value}")
        if (name == "lr" or name.endswith("_lr") or name.startswith("lr_")) and value <= 0:
            raise ConfigError(f"{key}: a learning rate must be positive, got {value}")
        if name == "seed" and not 0 <= value < 2**32:
            raise ConfigError(f"{key}: a seed must be 0 to 2**32 - 1, got {value}")
        if name in _NON_NEGATIVE and value < 0:
            raise ConfigError(f"{key}: must be 0 or more, got {value}")
        if name in _FRACTIONS and not 0 <= value <= 1:
            raise ConfigError(f"{key}: must lie in [0, 1], got {value}")
    if not 0 < recipe.reward.score_threshold < 1:
        raise ConfigError(f"reward.score_threshold: a score in [0, 1] is compared with it, so it must lie strictly "
                          f"between 0 and 1, got {recipe.reward.score_threshold}")
    from drivex.training.saliency import LOSSES

    if recipe.saliency.pretrain_loss not in LOSSES:
        raise ConfigError(f"saliency.pretrain_loss: must be one of {', '.join(LOSSES)}, got "
                          f"{recipe.saliency.pretrain_loss!r}")
    if not DEVICE_PATTERN.fullmatch(recipe.train.device):
        raise ConfigError(f"train.device: must be cpu, cuda, cuda:N or mps, got {recipe.train.device!r}")
    if recipe.env.fusion not in FUSION_WEIGHTS:
        raise ConfigError(f"env.fusion: must be {' or '.join(sorted(FUSION_WEIGHTS))}, got {recipe.env.fusion!r}")


#: Fields a resumed run may change (how long and where it trains, not what it learns or from what).
RESUMABLE = ("train.epochs", "train.threads", "train.val_every", "train.log_rerun", "train.keep_epochs",
             "train.device", "train.precision", "env.cache", "env.cache_gb")


def flat_fields(value: Any, prefix: str = "") -> dict[str, Any]:
    """A recipe's nested dict (:func:`~drivex.config_io.to_dict`) -> {dotted field name: value}."""
    if isinstance(value, dict):
        return {k: v for key, sub in value.items() for k, v in flat_fields(sub, f"{prefix}{key}.").items()}
    return {prefix[:-1]: value}


def recipe_changes(old: Recipe, new: Recipe) -> list[tuple[str, Any, Any]]:
    """(field, old value, new value) of every field that differs, in the recipe's order (dotted names)."""
    a, b = flat_fields(to_dict(old)), flat_fields(to_dict(new))
    return [(k, a.get(k), b.get(k)) for k in dict.fromkeys([*a, *b]) if a.get(k) != b.get(k)]


def resumed_recipe(stored: Path, overrides: list[str], config: str | Path | None = None) -> Recipe:
    """The recipe a run continues with: its own ``stored`` recipe.yaml with ``overrides`` applied.

    Only :data:`RESUMABLE` fields may change; ``config`` (a recipe given again) must resolve to the same
    recipe. Anything else is a :class:`ConfigError` that names the fields."""
    own = load_recipe(stored)
    recipe = load_recipe(stored, overrides)
    changes = [c for c in recipe_changes(own, recipe) if c[0] not in RESUMABLE]
    if config is not None:
        changes += [c for c in recipe_changes(recipe, load_recipe(config, overrides)) if c[0] not in RESUMABLE]
    if changes:
        said = some_of([f"{k} {old!r} (now {new!r})" for k, old, new in changes], 4)
        raise ConfigError(f"{stored.parent}: --resume continues the run's own recipe ({stored.name}), which differs "
                          f"in {said}; drop --config and those --set, or start afresh with --force")
    return recipe

