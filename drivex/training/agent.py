"""`drivex train`: DRIVE's training loop for the TD3 / SAC / SL learners.

Per epoch the training clips are shuffled into batches of B episodes; at each environment step the
learner acts (with exploration), the transition of every active clip is stored, and once the replay
holds a batch the learner runs ``updates_per_step`` updates. After each epoch the agent is validated
with the ``drive`` protocol; ``agent_last.pt`` and ``state_last.pt`` are written atomically, and
``agent_best.pt`` when the validation figure ``train.select`` names improves (AP by default). With
``train.average_from`` the mean of the epochs' weights is kept and validated too (``agent_average.pt``,
:mod:`drivex.training.average`), and ``train.select: average`` makes it ``agent_best.pt``.
``--resume`` restarts from the last finished epoch and reproduces an uninterrupted run exactly on CPU.

Under ``torchrun`` (see :mod:`drivex.distributed`) each process trains on its shard of the clips with
its own environment, cache and replay, gradients are averaged at every optimiser step, and rank 0
alone validates and writes the run (checkpoints, metrics.jsonl, train.rrd). Each rank keeps its own
resume file (``state_last.pt`` for rank 0, ``state_last.rank{k}.pt`` for the others).
"""

from __future__ import annotations

import json
import math
import re
import shutil
import sys
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Protocol

import numpy as np
import torch

from drivex.agents import ReplayBuffer, make_learner
from drivex.attention.saliency import build_saliency_model, load_saliency_weights, save_saliency_weights
from drivex.data.clip import Clip
from drivex.data.datasets import detect_kind, open_dataset, phase_variants
from drivex.distributed import DistContext, parameter_checksum
from drivex.distributed import setup as setup_distributed
from drivex.env.cache import BottomUpCache, FrameCache
from drivex.env.dashcam import DashcamEnv, EnvConfig
from drivex.env.observer import AttentionObserver
from drivex.errors import DrivexError
from drivex.io.atomic import atomic_path
from drivex.metrics.accident import accident_loss
from drivex.metrics.evaluation import score
from drivex.precision import resolve_precision
from drivex.runs import (
    BEST,
    HAZARD,
    LAST,
    SALIENCY,
    epoch_checkpoint,
    learner_config_for,
    load_run_hazard,
    make_observer,
    save_agent,
    save_recipe,
)
from drivex.training.average import WeightAverage
from drivex.training.progress import Progress
from drivex.training.recipe import SELECT_RULES, Recipe
from drivex.training.rollout import Predictions, predict, train_episode
from drivex.weights_check import require_finite

STATE = "state_last.pt"
AVERAGE = "agent_average.pt"


def rank_state(rank: int) -> str:
    """The resume file of a rank (rank 0's is the run's ``state_last.pt``)."""
    return STATE if rank == 0 else f"state_last.rank{rank}.pt"

METRICS = "metrics.jsonl"


class MetricsSink(Protocol):
    """Where per-epoch numbers go besides metrics.jsonl (e.g. the Rerun curve logger of ``viewers``)."""

    def log_scalars(self, step: int, values: dict[str, float]) -> None: ...
    def close(self) -> None: ...


def load_split(root: Path, split: str, interval: int | None) -> list[Clip]:
    clips = list(open_dataset(root, split, interval=interval))
    if not clips:
        raise DrivexError(f"{root}/{split}: no clips")
    return clips


HELD_OUT_SHARE = 0.1
"""Share of the training clips held out for validation when the dataset has no validation split."""

HELD_OUT = "validation_held_out.txt"
"""Run file listing the training clips held out for validation (one ``clip_id label start end`` per line)."""


def hold_out(clips: Sequence[Clip], share: float, seed: int) -> tuple[list[Clip], list[Clip]]:
    """(kept, held out): about ``share`` of the clips of each label, at least one per label, drawn with ``seed``.

    Kept clips stay in dataset order; held-out ones come in a seeded random order, so that cutting them
    to ``max_val_clips`` still leaves both labels. The draw depends only on the clips' order and labels,
    so the same lines are held out whatever the frame interval they are read at (G's pretraining and
    the agent read the split at different ones).
    """
    rng = np.random.default_rng(seed)
    held: list[int] = []
    for label in (0, 1):
        members = [i for i, c in enumerate(clips) if c.label == label]
        if len(members) < 2:
            raise DrivexError(f"the data has no validation split and only {len(members)} training clip(s) with "
                              f"label {label}, too few to hold one out: add a validation split")
        held += rng.choice(members, size=max(1, round(share * len(members))), replace=False).tolist()
    chosen = set(held)
    return [c for i, c in enumerate(clips) if i not in chosen], [clips[i] for i in rng.permutation(held)]


def training_and_validation(root: Path, recipe: Recipe, interval: int | None) -> tuple[list[Clip], list[Clip], bool]:
    """(training clips, validation clips, held out?), the recipe's clip limits applied.

    The validation clips are ``train.val_split``. A dataset without a validation folder (DAD has none)
    gets a validation set held out of its training split instead, a stratified tenth drawn with the
    recipe's seed (the third value is then True).
    """
    limits = recipe.train
    train = load_split(root, "training", interval)
    held = limits.val_split == "validation" and not (Path(root) / "validation").is_dir()
    if held:
        train, val = hold_out(train, HELD_OUT_SHARE, recipe.seed)
    else:
        val = load_split(root, limits.val_split, interval)
    return (train[:limits.max_train_clips] if limits.max_train_clips else train,
            val[:limits.max_val_clips] if limits.max_val_clips else val, held)


def _record_held_out(out: Path, val: Sequence[Clip], resume: bool) -> None:
    """Write RUN/validation_held_out.txt; on resume, refuse a held-out set that differs from the run's."""
    text = "".join(f"{c.clip_id} {c.label} {c.start} {c.end}\n" for c in val)
    path = out / HELD_OUT
    if resume and path.exists() and path.read_text() != text:
        raise DrivexError(f"{path}: this run validated on other held-out clips (was the seed or the data "
                          "changed?); resume with the run's recipe, or start afresh with --force")
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def g_training_clips(recipe: Recipe, train: Sequence[Clip], data: Path) -> list[Clip]:
    """The training clips G is pretrained on when the recipe gives no weights (those with attention maps);
    :class:`DrivexError` when G would be untrained. The preflight calls it before anything is written."""
    if recipe.saliency.pretrain_epochs == 0:
        raise DrivexError("saliency.weights is not set and saliency.pretrain_epochs is 0: G would be untrained")
    with_maps = [c for c in train if c.salmap_path is not None]
    if not with_maps:
        raise DrivexError(f"{data}: saliency.weights is not set and the data has no attention maps to train G on "
                          "(DAD has none): give --set saliency.weights=G.pt, e.g. a RUN/saliency.pt trained on DADA")
    return with_maps


def _saliency_model(recipe: Recipe, data: Path, out: Path, progress: bool):
    """G from the recipe's weights, or trained on the dataset's attention maps (stored as RUN/saliency.pt)."""
    s = recipe.saliency
    model = build_saliency_model(s.model, s.input_shape)
    if s.weights:
        load_saliency_weights(model, s.weights)
    elif (out / SALIENCY).exists():  # resumed run: G was trained before
        load_saliency_weights(model, out / SALIENCY)
        return model
    else:
        from drivex.training.saliency import SaliencyTrainConfig, train_saliency

        train, val, _ = training_and_validation(data, recipe, s.pretrain_interval)
        with_maps = g_training_clips(recipe, train, data)
        config = SaliencyTrainConfig(model=s.model, input_shape=s.input_shape, epochs=s.pretrain_epochs,
                                     batch_size=s.pretrain_batch_size, lr=s.pretrain_lr, seed=recipe.seed,
                                     loss=s.pretrain_loss, interval=s.pretrain_interval,
                                     augment=s.pretrain_augment)
        train_saliency(with_maps, [c for c in val if c.salmap_path is not None] or with_maps[:2],
                       out / "saliency", config, progress=progress)
        load_saliency_weights(model, out / "saliency" / "best.pt")
    save_saliency_weights(model, out / SALIENCY, meta={"source": s.weights or "pretrained on the training split"})
    return model


def _hazard_detector(recipe: Recipe, data: Path, out: Path, progress: bool) -> None:
    """RUN/hazard.pt, for a state with the ``hazard`` part: the recipe's detector weights, or a detector trained
    from G (RUN/saliency.pt) on the dataset's hazard boxes (in RUN/hazard/, each epoch's validation in its
    metrics.jsonl, then copied); a resumed run keeps the one it has."""
    from drivex.attention.hazard import load_hazard_net
    from drivex.attention.state import StateSpec

    h = recipe.hazard
    if not StateSpec(recipe.state).needs_hazard or (out / HAZARD).exists():
        return
    if h.weights:
        load_hazard_net(h.weights)  # refuses anything but a detector's weights, with the reason
        _copy_atomic(Path(h.weights), out / HAZARD)
        return
    from drivex.training.hazard import recipe_hazard_config, train_hazard

    config = recipe_hazard_config(recipe)
    (out / "hazard").mkdir(exist_ok=True)
    rows = train_hazard(data, out / SALIENCY, out / "hazard" / "best.pt", config, recipe.env.interval, progress)
    with atomic_path(out / "hazard" / "metrics.jsonl") as tmp:  # each epoch's loss and validation
        tmp.write_text("".join(json.dumps({k: None if isinstance(v, float) and math.isnan(v) else v
                                           for k, v in row.items()}) + "\n" for row in rows))
    _copy_atomic(out / "hazard" / "best.pt", out / HAZARD)


def make_env(recipe: Recipe, clips: Sequence[Clip], observer: AttentionObserver, out: Path | None,
             has_fixations: bool, device: str | None = None, aspect_hw: tuple[int, int] | None = None) -> DashcamEnv:
    budget = int(recipe.env.cache_gb * (1 << 30))
    cache = None
    if recipe.env.cache != "none":
        disk = out / "cache" if recipe.env.cache == "disk" and out is not None else None
        cache = BottomUpCache(max_bytes=budget, disk_dir=disk)
    reward = replace(recipe.reward, use_fixation_reward=recipe.reward.use_fixation_reward and has_fixations)
    return DashcamEnv(list(clips), observer, EnvConfig(batch_size=recipe.env.batch_size), reward_config=reward,
                      bottom_up_cache=cache, frame_cache=FrameCache(budget) if cache is not None else None,
                      device=device or recipe.train.device, aspect_hw=aspect_hw)


def validation_row(pred: Predictions) -> dict[str, float | None]:
    """The numbers logged for a validation pass: the drive protocol (+ classic AP, hazard attention)."""
    metrics = score(pred.results, pred.step_fps, ("drive", "classic"))
    row = {f"val/{k}": v for k, v in metrics["drive"].to_dict().items()}
    row["val/classic_ap"] = metrics["classic"].to_dict()["ap"]
    row["val/hazard_attention"] = pred.hazard_ratio
    r = pred.results
    row["val/accident_loss"] = accident_loss(r.scores, r.labels, r.toa_s, pred.step_fps, pred.num_steps)
    return row


def better(value: float | None, best: float, higher_is_better: bool) -> bool:
    """Whether a validation ``value`` (None or NaN: not measured) beats ``best`` (-inf or +inf: none yet)."""
    if value is None or math.isnan(value):
        return False
    return value > best if higher_is_better else value < best


def _copy_atomic(src: Path, dst: Path) -> None:
    """Copy ``src`` to ``dst`` through a temporary beside it, so ``dst`` is never half written."""
    tmp = dst.with_name(f".{dst.name}.tmp")
    shutil.copyfile(src, tmp)
    tmp.replace(dst)


def _rng_state(rng: np.random.Generator) -> str:
    return json.dumps(rng.bit_generator.state)


def train_agent(recipe: Recipe, data: Path, out: Path, resume: bool = False, progress: bool = True,
                sinks: Sequence[MetricsSink] = ()) -> dict:
    """Train per ``recipe`` on ``data``'s training split into ``out``; returns the best validation row."""
    if recipe.train.threads:
        torch.set_num_threads(recipe.train.threads)
    ctx = setup_distributed(recipe.train.device)
    device = ctx.device
    torch.manual_seed(recipe.seed)
    kind = detect_kind(data)
    interval = recipe.env.interval
    train, val, held = training_and_validation(data, recipe, interval)
    out.mkdir(parents=True, exist_ok=True)
    if ctx.is_main:
        remove_stale_temporaries(out)
    if held and ctx.is_main:
        _record_held_out(out, val, resume)
        print(f"note: {data} has no validation split; validating on {len(val)} training clips held out (seed "
              f"{recipe.seed}, listed in {out / HELD_OUT}), training on {len(train)}", file=sys.stderr)
    if ctx.is_main:
        save_recipe(out / "recipe.yaml", recipe)
        model = _saliency_model(recipe, data, out, progress)
        _hazard_detector(recipe, data, out, progress)
    ctx.barrier()  # G (and the hazard detector) are trained or loaded once, by rank 0; the others read them
    if not ctx.is_main:
        model = build_saliency_model(recipe.saliency.model, recipe.saliency.input_shape)
        load_saliency_weights(model, out / SALIENCY)
    hazard_net = load_run_hazard(out, recipe)
    # Reseed after G: pretraining it draws from torch's generator and loading it (a run resumed before its
    # first finished epoch) does not, and the agent's initialisation must not depend on which happened.
    torch.manual_seed(recipe.seed)
    image_hw = (train[0].video_size[1], train[0].video_size[0])
    step_fps = train[0].step_fps
    train = ctx.shard(train)
    # each clip's sampling phases (itself first); None plays every clip at phase 0 as DRIVE does
    phases = phase_variants(data, "training", train, interval) if recipe.train.phase_jitter else None
    progress = progress and ctx.is_main
    precision = resolve_precision(recipe.train.precision, device)
    try:
        observer = make_observer(recipe, model, precision, hazard_net).to(device)
    except ValueError as e:  # the detector reads another input than G (the recipe's values are checked before)
        raise DrivexError(f"hazard detector: {e}" if hazard_net is not None else str(e)) from None
    has_fix = kind == "dada" and any(c.fixations is not None for c in train)
    env = make_env(recipe, train, observer, out, has_fix, device)
    val_env = make_env(recipe, val, observer, out, has_fix, device)
    val_env.bottom_up_cache, val_env.frame_cache = env.bottom_up_cache, env.frame_cache
    # Same initial networks on every rank (seeded, then rank 0's broadcast); exploration noise,
    # replay sampling and clip order differ by rank.
    config = replace(learner_config_for(recipe, image_hw, model.input_shape), seed=recipe.seed + ctx.rank)
    learner = make_learner(recipe.learner, config, device)
    ctx.broadcast_modules(_modules(learner))
    r = recipe.replay
    net = learner.config.network
    buffer = ReplayBuffer(r.capacity, dim_state=net.dim_state, dim_lstm=net.hidden, device=device,
                          states_fp16=r.states_fp16, seed=recipe.seed + ctx.rank)
    rng = np.random.default_rng(recipe.seed + ctx.rank)
    averaged = recipe.train.select == "average"
    select_key, higher_is_better = SELECT_RULES.get(recipe.train.select, SELECT_RULES["ap"])  # average: no pick
    average_from = recipe.train.average_from
    average = WeightAverage() if average_from is not None else None
    start_epoch, best_value, best_row = 0, -math.inf if higher_is_better else math.inf, {}
    history: list[dict] = []  # metrics.jsonl's rows, kept in the resume state too

    state_file = out / rank_state(ctx.rank)
    if resume and not ctx.all_true((out / STATE).exists()):
        # Killed before its first epoch ended: nothing to continue, so start (G is kept if it was trained).
        if ctx.is_main:
            print(f"note: {out} has no finished epoch yet; starting training from the beginning", file=sys.stderr)
        resume = False
    if resume and not ctx.all_true(state_file.exists()):
        missing = [rank_state(r) for r, there in enumerate(ctx.gather(state_file.exists())) if not there]
        raise DrivexError(f"{out}: the run was trained on another number of processes (no {', '.join(missing)} for "
                          f"{'that rank' if len(missing) == 1 else 'those ranks'}); resume with the same torchrun "
                          "--nproc-per-node and --nnodes")
    if resume:
        state = torch.load(state_file, map_location=device, weights_only=False)
        if state.get("world_size", 1) != ctx.world_size:
            raise DrivexError(f"{out}: the run was trained on {state.get('world_size', 1)} process(es), not "
                              f"{ctx.world_size}; resume with the same number")
        require_finite(state["learner"], state_file, "the saved learner's weights")
        learner.load_state_dict(state["learner"])
        buffer.load_state_dict(state["buffer"])
        if average is not None and state.get("average") is not None:
            average.load_state_dict(state["average"])
        rng.bit_generator.state = json.loads(state["rng"])
        torch.set_rng_state(state["torch_rng"])
        # resume files from before train.select kept the best AP as "best_ap"
        start_epoch, best_row = state["epoch"], state["best_row"]
        best_value = state["best_value"] if "best_value" in state else state["best_ap"]
        if len(set(ctx.gather(start_epoch))) > 1:  # killed between two ranks' saves of one epoch
            raise DrivexError(f"{out}: the ranks' resume files are from different epochs; start afresh with --force")
        if ctx.is_main:
            if "rows" in state:  # the log as of the state: a kill after the state but before the log loses no row
                history = list(state["rows"])
                _write_log(out / METRICS, history)
            else:  # a state written before the rows were kept in it
                _truncate_log(out / METRICS, start_epoch)
            for old in history:  # a fresh train.rrd shows the whole run, not only the resumed epochs
                for sink in sinks:
                    sink.log_scalars(old["epoch"], _scalars(old))
    elif ctx.is_main:
        (out / METRICS).unlink(missing_ok=True)

    epochs = recipe.train.epochs
    n_batches = math.ceil(len(train) / recipe.env.batch_size)
    for epoch in range(start_epoch, epochs):
        t0 = time.monotonic()
        order = rng.permutation(len(train))
        played = train if phases is None else [group[rng.integers(len(group))] for group in phases]
        if recipe.train.mirror:  # half of the episodes, drawn afresh each epoch, seen in a mirror
            played = [c.mirror() if flip else c for c, flip in zip(played, rng.random(len(played)) < 0.5,
                                                                    strict=True)]
        batches = [[played[i] for i in order[k:k + recipe.env.batch_size]]
                   for k in range(0, len(order), recipe.env.batch_size)]
        bar = Progress(batches, f"epoch {epoch + 1}/{epochs}", enabled=progress)
        losses: dict[str, list[float]] = {}
        rewards = []
        for k, batch in enumerate(bar):
            learner.set_progress((epoch * n_batches + k) / (epochs * n_batches))
            log = train_episode(env, learner, batch, buffer, recipe.replay, ctx)
            rewards.append(log.reward)
            for name, v in log.means().items():
                losses.setdefault(name, []).append(v)
            bar.set(reward=float(np.mean(rewards[-10:])),
                    **{n.split("/")[-1]: float(np.mean(v[-10:])) for n, v in losses.items() if n.startswith("losses/")
                       and n.split("/")[-1] in ("critic", "actor", "policy_accident", "policy_fixation")})
        row: dict[str, float | None] = {"epoch": epoch + 1, "train/reward": float(np.mean(rewards)),
                                        **{n: float(np.mean(v)) for n, v in losses.items()},
                                        "time/epoch_s": time.monotonic() - t0}
        row = _across_ranks(ctx, row, learner)
        averaging = average is not None and epoch + 1 >= average_from
        if averaging:
            average.update(learner.networks)
        validating = ctx.is_main and ((epoch + 1) % recipe.train.val_every == 0 or epoch + 1 == epochs)
        if validating:
            row.update(validation_row(predict(val_env, learner, val, recipe.env.batch_size)))
        meta = {"epoch": epoch + 1, "image_hw": list(image_hw), "learner": recipe.learner,
                "step_fps": step_fps, "data": str(Path(data).resolve()),
                "val": {k: v for k, v in row.items() if k.startswith("val/")}}
        if ctx.is_main:
            save_agent(out / LAST, learner, meta)
            if recipe.train.keep_epochs:
                _copy_atomic(out / LAST, out / epoch_checkpoint(epoch + 1))
        if ctx.is_main and averaging:  # the mean is validated and saved under its own names
            averaged_epochs = [average_from, epoch + 1]
            with average.swapped_into(learner.networks):
                average_val = {} if not validating else validation_row(
                    predict(val_env, learner, val, recipe.env.batch_size))
                save_agent(out / AVERAGE, learner, dict(meta, averaged_epochs=averaged_epochs, val=average_val))
            row.update({"val_average/" + k.removeprefix("val/"): v for k, v in average_val.items()})
            if averaged:  # the mean so far is the run's agent, whatever it scores
                best_row = {"epoch": epoch + 1, "averaged_epochs": averaged_epochs, **average_val}
                _copy_atomic(out / AVERAGE, out / BEST)
        if ctx.is_main and not averaged and better(row.get(select_key), best_value, higher_is_better):
            best_value, best_row = row[select_key], row
            _copy_atomic(out / LAST, out / BEST)
        # The resume state goes first and holds the log's rows: a logged epoch always has its checkpoint, and
        # a kill between the two leaves a log that --resume rewrites from the state.
        history.append(row)
        with atomic_path(state_file) as tmp:
            torch.save({"learner": learner.state_dict(), "buffer": buffer.state_dict(), "rng": _rng_state(rng),
                        "torch_rng": torch.get_rng_state(), "epoch": epoch + 1, "best_value": best_value,
                        "best_row": best_row, "world_size": ctx.world_size, "rows": history,
                        "average": None if average is None else average.state_dict()}, tmp)
        ctx.barrier()  # every rank's resume file of this epoch exists before the epoch is logged
        if not ctx.is_main:
            continue
        _write_log(out / METRICS, history)
        for sink in sinks:
            sink.log_scalars(epoch + 1, _scalars(row))
    if ctx.is_main and not (out / BEST).exists():
        shutil.copyfile(out / LAST, out / BEST)
    if ctx.is_main:
        write_domain_model(out, env, train, val_env, val)
    return best_row


def _modules(learner) -> list[torch.nn.Module]:
    """The learner's networks and targets (what must agree across ranks)."""
    return [part for part in learner.persistent().values() if isinstance(part, torch.nn.Module)] + \
        [learner.autoencoder.decoder]


def _across_ranks(ctx: DistContext, row: dict, learner) -> dict:
    """The epoch's training numbers averaged over ranks, with ``dist/world_size`` (and, with several
    ranks, ``dist/replicas_differ``: 0 when every rank holds bit-identical networks)."""
    row = dict(row, **{"dist/world_size": ctx.world_size})
    if ctx.world_size == 1:
        return row
    rows = ctx.gather(row)
    for key in list(row):
        values = [r.get(key) for r in rows]
        if key.startswith(("train/", "losses/", "charts/")) and all(isinstance(v, float) for v in values):
            row[key] = float(np.mean(values))
    sums = ctx.gather(parameter_checksum(_modules(learner)))
    row["dist/replicas_differ"] = float(max(sums) - min(sums))
    return row


def write_domain_model(out: Path, env: DashcamEnv, train: Sequence[Clip], held_env: DashcamEnv,
                       held: Sequence[Clip]) -> None:
    """RUN/domain.npz: what the training frames looked like (their texture statistics), calibrated on the
    held-out clips, so `drivex explain` can say how far a video is from them (:mod:`drivex.explain.domain`)."""
    from drivex.explain.domain import DOMAIN, clip_features, fit_domain

    fit_domain(clip_features(env, train), clip_features(held_env, held)).save(out / DOMAIN)


#: Files of a run folder (and of its G pretraining in RUN/saliency) that are written through a temporary file.
RUN_FILES = (STATE, METRICS, LAST, BEST, AVERAGE, SALIENCY, HAZARD, "recipe.yaml", HELD_OUT)
SALIENCY_RUN_FILES = ("best.pt", "last.pt", "state.pt", "metrics.jsonl", "config.json")


def clear_run(out: Path) -> list[Path]:
    """What ``drivex train --force`` (and ``import-drive --force``) removes before starting afresh in ``out``:
    the run's agents (best, last, average and every kept epoch's), its resume files (every rank's), its G, its
    hazard detector and the files fitted to them (the domain model, the state bounds), so that nothing of the
    old run is taken for the new one's. Its evaluations, recordings and anything else in the folder stay.
    Returns what was removed."""
    from drivex.agents.bounds import STATE_BOUNDS
    from drivex.explain.domain import DOMAIN

    names = (STATE, BEST, LAST, AVERAGE, SALIENCY, HAZARD, DOMAIN, STATE_BOUNDS)
    gone = [p for p in (*(out / n for n in names), *out.glob("state_last.rank*.pt"), *out.glob("agent_epoch*.pt"))
            if p.is_file()]
    for path in gone:
        path.unlink()
    return gone


_RANK_TEMPORARY = re.compile(r"\.state_last\.rank\d+\.pt\.")  # another rank's resume file, half-written


def remove_stale_temporaries(out: Path, also: Sequence[str] = ()) -> list[Path]:
    """Delete the temporary files a killed run left beside its outputs (``.NAME.xxxx``); returns them.

    A write goes to ``.NAME.<random>`` and is renamed to NAME when complete (:mod:`drivex.io.atomic`);
    SIGKILL between the two leaves the temporary behind. Only such names of the run's own files go
    (:data:`RUN_FILES`, every rank's resume file and ``also``; ``train.rrd`` is the CLI's to clean before
    it opens its logger).
    """
    removed = []
    for folder, names in ((out, (*RUN_FILES, *also)), (out / "saliency", SALIENCY_RUN_FILES)):
        if not folder.is_dir():
            continue
        for p in folder.iterdir():
            if p.is_file() and (any(p.name.startswith(f".{name}.") for name in names)
                                or (folder == out and _RANK_TEMPORARY.match(p.name))):
                p.unlink(missing_ok=True)
                removed.append(p)
    return removed


def _scalars(row: dict) -> dict[str, float]:
    return {k: v for k, v in row.items() if isinstance(v, int | float) and k != "epoch"}


def _write_log(path: Path, rows: Sequence[dict]) -> None:
    """metrics.jsonl, one JSON line per epoch, replaced atomically (a kill never leaves half a line)."""
    with atomic_path(path) as tmp:
        tmp.write_text("".join(json.dumps(r) + "\n" for r in rows))


def _truncate_log(path: Path, epochs_done: int) -> None:
    """Drop log lines of epochs after the checkpoint (a run killed mid-epoch may have logged them)."""
    if not path.exists():
        return
    keep = [ln for ln in path.read_text().splitlines() if ln.strip() and json.loads(ln)["epoch"] <= epochs_done]
    with atomic_path(path) as tmp:
        tmp.write_text("".join(ln + "\n" for ln in keep))
