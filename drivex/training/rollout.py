"""Running a learner through batches of episodes: collecting transitions, and predicting for evaluation."""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
import torch

from drivex.agents import Learner, ReplayBuffer, Transition, zero_lstm_state
from drivex.agents.config import ReplayConfig
from drivex.data.clip import Clip
from drivex.distributed import DistContext
from drivex.env.dashcam import DashcamEnv
from drivex.errors import DataError
from drivex.metrics.hazard import hazard_attention
from drivex.metrics.results import EvalResults
from drivex.training.progress import Progress


@dataclass
class EpisodeLog:
    """One batch of episodes: its return (mean over clips of the summed rewards) and the update losses."""

    reward: float = 0.0
    losses: dict[str, list[float]] = field(default_factory=dict)

    def add_losses(self, logs: dict[str, float]) -> None:
        for k, v in logs.items():
            self.losses.setdefault(k, []).append(float(v))

    def means(self) -> dict[str, float]:
        out = {k: float(np.mean(v)) for k, v in self.losses.items()}
        out["charts/episode_reward"] = self.reward
        return out


def _hidden(learner: Learner) -> int:
    return learner.config.network.hidden


def train_episode(env: DashcamEnv, learner: Learner, clips: Sequence[Clip], buffer: ReplayBuffer,
                  replay: ReplayConfig, dist: DistContext | None = None) -> EpisodeLog:
    """One batch of episodes with exploration; every active transition is stored, and once the buffer
    holds a batch, ``updates_per_step`` learner updates follow each environment step (DRIVE's loop).

    Under torchrun (``dist`` of several processes) every update all-reduces gradients, so all ranks
    must update in lockstep: a rank whose episodes ended keeps updating until every rank's have, and
    updates start once every rank's buffer holds a batch.
    """
    dist = dist or DistContext()
    log = EpisodeLog()
    state, info = env.reset(options={"clips": list(clips)})
    lstm = zero_lstm_state(state.shape[0], _hidden(learner), state.device)
    done = ~info["active"]
    while not dist.all_true(bool(done.all())):
        stepping = not bool(done.all())
        if stepping:
            action, next_lstm = learner.act(state, lstm, explore=True)
            next_state, reward, terminated, _, info = env.step(action)
            rows = info["active"]
            buffer.add(Transition(
                state=state[rows], action=action[rows], reward=reward[rows], next_state=next_state[rows],
                done=terminated[rows].float(), lstm_h=lstm.h[rows], lstm_c=lstm.c[rows],
                next_lstm_h=next_lstm.h[rows], next_lstm_c=next_lstm.c[rows],
                time_s=info["time_s"][rows], toa_s=info["toa_s"][rows],
                is_accident=info["is_accident"][rows].float(), next_fixation_xy=info["next_fixation_norm"][rows],
                committed_s=info["committed_s"][rows]))
            log.reward += float(reward[rows].sum()) / max(1, int(rows.sum()))
        if dist.all_true(len(buffer) >= replay.batch_size):
            for _ in range(replay.updates_per_step):
                log.add_losses(learner.update(buffer.sample(replay.batch_size)))
        if stepping:
            state, lstm, done = next_state, next_lstm, done | terminated
    return log


@dataclass
class Predictions:
    """What an agent did on a set of clips: DRIVE's results layout plus attention on the hazard."""

    results: EvalResults
    step_fps: float
    hazard_ratio: float | None = None
    """Mean share of fused attention inside the hazard box over its share of the frame (1 = chance)."""
    num_steps: np.ndarray | None = None
    """(N,) steps of each clip (the rest of a row of ``results.scores`` is padding)."""


def _hazard_maps(env: DashcamEnv, clip: Clip, fused: np.ndarray) -> np.ndarray:
    """Crop (T, h, w) fused maps in input space to the unpadded image, so boxes in video pixels fit them."""
    y0, y1, x0, x1 = env.letterbox(clip).image_region(fused.shape[1:])
    return fused[:, y0:y1, x0:x1]


def _play(env: DashcamEnv, learner: Learner, batch: list[Clip]) -> Iterator[tuple[int, torch.Tensor, dict]]:
    """Deterministic play of one batch of clips: first ``(-1, state, reset info)``, then for each step t
    ``(t, state the learner acted on, info of the step)`` until the batch's longest clip has ended."""
    state, info = env.reset(options={"clips": batch})
    yield -1, state, info
    lstm = zero_lstm_state(len(batch), _hidden(learner), state.device)
    for t in range(max(c.num_steps for c in batch)):
        action, lstm = learner.act(state, lstm, explore=False)
        next_state, _, _, _, info = env.step(action)
        yield t, state, info
        state = next_state


@torch.no_grad()
def observed_states(env: DashcamEnv, learner: Learner, clips: Sequence[Clip], batch_size: int,
                    progress: bool = False) -> np.ndarray:
    """The states (N, S) ``learner`` sees acting deterministically on every step of ``clips`` (no padding)."""
    clips = list(clips)
    rows: list[np.ndarray] = []
    for start in Progress(range(0, len(clips), batch_size), "observing", enabled=progress):
        batch = clips[start:start + batch_size]
        for t, state, _ in _play(env, learner, batch):
            if t >= 0:
                rows.append(state[[t < c.num_steps for c in batch]].float().cpu().numpy())
    return np.concatenate(rows)


def require_one_step_rate(clips: Sequence[Clip]) -> None:
    """:class:`DataError` unless every clip steps at one rate: the protocols score one rate (a
    ``results.npz`` holds one), and TTA read at another clip's rate would be wrong."""
    rates = Counter(round(c.step_fps, 6) for c in clips)
    if len(rates) > 1:
        said = ", ".join(f"{n} at {r:g} steps/s ({next(c for c in clips if round(c.step_fps, 6) == r).fps:g} fps)"
                         for r, n in rates.most_common())
        raise DataError(f"clips that step at different rates: {said}; the protocols score one rate, so give the "
                        "videos of each frame rate apart (or re-encode them to one)")


@torch.no_grad()
def predict(env: DashcamEnv, learner: Learner, clips: Sequence[Clip], batch_size: int, progress: bool = False,
            on_step: Callable[[int, dict], None] | None = None, label: str = "evaluating") -> Predictions:
    """Deterministic actions on every clip; scores (N, T) and fixations padded to the longest clip.

    Shorter clips repeat their last score (and have no ground-truth fixation) in the padding, so
    DRIVE's fixed-length layout holds. The predicted fixation of step t is compared with the human
    fixation of step t+1, the frame it is meant for.
    """
    clips = list(clips)
    require_one_step_rate(clips)
    t_max = max(c.num_steps for c in clips)
    n = len(clips)
    scores = np.zeros((n, t_max), np.float32)
    pred_fix = np.zeros((n, t_max, 2), np.float32)
    gt_fix = np.zeros((n, t_max, 2), np.float32)
    ratios: list[float] = []
    batches = [list(range(i, min(n, i + batch_size))) for i in range(0, n, batch_size)]
    for rows in Progress(batches, label, enabled=progress):
        batch = [clips[i] for i in rows]
        fused = []
        for t, _, info in _play(env, learner, batch):
            fused.append(info["fused"][:, 0].cpu().numpy())
            if t < 0:
                continue
            scores[rows, t] = info["score"].cpu().numpy()
            pred_fix[rows, t] = info["fixation_xy"].cpu().numpy()
            gt_fix[rows, t] = (info["next_fixation_norm"] * env.input_wh).cpu().numpy()
            if on_step is not None:
                on_step(t, info)
        fused_steps = np.stack(fused[:-1], axis=1)  # (b, T, h, w): the map the agent saw at step t
        for k, (i, clip) in enumerate(zip(rows, batch, strict=True)):
            T = clip.num_steps
            scores[i, T:] = scores[i, T - 1]
            pred_fix[i, T:] = pred_fix[i, T - 1]
            gt_fix[i, T - 1:] = 0.0
            boxes = clip.hazard_boxes()
            if boxes is not None and any(b is not None for b in boxes):
                lb = env.letterbox(clip)  # boxes in the video's pixels, maps over the part of it fitted
                ha = hazard_attention(_hazard_maps(env, clip, fused_steps[k, :T]), [lb.view_box(b) for b in boxes[:T]],
                                      lb.view_wh)
                if ha.n_scored:
                    ratios.append(ha.mean)
    toas = np.array([c.toa_s for c in clips], np.float64)
    results = EvalResults(scores=scores, labels=np.array([c.label for c in clips], np.int64), toa_s=toas,
                          pred_fixations=pred_fix, gt_fixations=gt_fix,
                          vids=np.array([c.clip_id for c in clips]), input_hw=tuple(env.input_shape))
    step_fps = float(np.median([c.step_fps for c in clips]))
    return Predictions(results, step_fps, float(np.mean(ratios)) if ratios else None,
                       np.array([c.num_steps for c in clips], np.int64))


def ensemble_predictions(members: Sequence[Predictions]) -> Predictions:
    """Several agents' predictions on the same clips -> an ensemble's: at each step the mean of their
    scores and of their fixations (each member played every clip on its own, with its own fixations and
    top-down maps), attention on the hazard the members' mean. The members must share the clips, the
    step rate and the model input the fixations are in."""
    first = members[0]
    for m in members[1:]:
        if m.results.scores.shape != first.results.scores.shape or not np.array_equal(m.results.vids,
                                                                                       first.results.vids):
            raise ValueError("the ensemble's members were played on different clips")
        if m.step_fps != first.step_fps or m.results.input_hw != first.results.input_hw:
            raise ValueError("the ensemble's members differ in step rate or model input")
    ratios = [m.hazard_ratio for m in members if m.hazard_ratio is not None]
    results = replace(first.results, scores=np.mean([m.results.scores for m in members], axis=0, dtype=np.float64)
                      .astype(np.float32),
                      pred_fixations=None if first.results.pred_fixations is None else
                      np.mean([m.results.pred_fixations for m in members], axis=0).astype(np.float32))
    return Predictions(results, first.step_fps, float(np.mean(ratios)) if ratios else None, first.num_steps)
