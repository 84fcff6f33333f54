"""The batched dashcam environment (SPEC §4), with the Gymnasium calling convention.

One episode is one clip; B clips run side by side. At step t the agent sees ``s_t`` and acts
``a_t = [accident, fx, fy]`` in [-1, 1]; the environment rewards step t and builds ``s_{t+1}`` from
frame t+1 foveated at the chosen fixation, fused with weight ``min(m, score_t)``. A clip's last step
returns its current state again with zero reward and ``terminated``; shorter clips of a batch stay
terminated (and inactive) until the longest one ends.

The saliency model (inside the :class:`~drivex.env.observer.AttentionObserver`) and the reward
function are injected. Bottom-up passes do not depend on actions, so they run for the whole batch at
``reset`` (in chunks, through the :class:`~drivex.env.cache.BottomUpCache` when given).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
import torch

from drivex.data.clip import Clip
from drivex.data.preprocess import Letterbox
from drivex.env.cache import BottomUpCache, FrameCache, LRUStore, video_key
from drivex.env.observer import AttentionObserver, BottomUp, Observation, model_input
from drivex.rewards import Reward, RewardConfig, step_reward

RewardFn = Callable[..., Reward]


@dataclass(frozen=True)
class EnvConfig:
    """How the environment batches clips and spends memory."""

    batch_size: int = 5
    """Clips per batch (DRIVE: 5)."""
    bottom_up_chunk: int = 32
    """Frames per bottom-up forward pass at reset."""


class EpisodeData(NamedTuple):
    """Everything a batch of episodes needs, padded to the longest clip (T steps)."""

    frames: torch.Tensor
    """(B, T, H, W, 3) uint8 letterboxed frames."""
    bottom_up: BottomUp
    """saliency (B, T, 1, h, w), volume (B, T, C, h, w)."""
    lengths: torch.Tensor
    """(B,) steps of each clip."""
    is_accident: torch.Tensor
    """(B,) bool."""
    toa_s: torch.Tensor
    """(B,) accident time in seconds (DRIVE's -1/step_fps for non-accident clips)."""
    committed_s: torch.Tensor
    """(B,) step time from which each accident is committed (:attr:`drivex.data.clip.Clip.committed_s`; 0: not
    known)."""
    step_fps: torch.Tensor
    """(B,) steps per second."""
    fixations: torch.Tensor
    """(B, T, 2) ground-truth fixations in input space normalised by (W, H); (0, 0) = none."""
    flow: torch.Tensor | None = None
    """(B, T, 2, h, w) optical flow into each step (zeros at step 0), when the state uses motion; (B, T, 3, h, w)
    with the hazard detector's map as the third channel when the state reads it."""


class StepInfo(dict):
    """``info`` of reset/step: plain dict with documented keys (see :meth:`DashcamEnv.step`)."""


#: Memory budget of the per-clip optical flow when the environment has no bottom-up cache to share it with.
FLOW_CACHE_BYTES = 1 << 30


@dataclass
class DashcamEnv:
    """B clips at a time; ``reset(seed, options={"clips": [...]})`` and ``step(actions (B, 3))``."""

    clips: Sequence[Clip]
    observer: AttentionObserver
    config: EnvConfig = field(default_factory=EnvConfig)
    reward_fn: RewardFn = step_reward
    reward_config: RewardConfig = field(default_factory=RewardConfig)
    bottom_up_cache: BottomUpCache | None = None
    frame_cache: FrameCache | None = None
    device: str | torch.device = "cpu"
    aspect_hw: tuple[int, int] | None = None
    """Footage of another aspect ratio than this (H, W) is cut, centred, to it before it is letterboxed
    (``drivex eval --fit crop``: the training footage's shape); None fits every frame whole. The caches
    must not be shared with an environment that fits otherwise."""

    def __post_init__(self) -> None:
        self.input_shape = self.observer.input_shape
        # (W, H) of the model input: fixations are normalised by it for rewards and the learner.
        h, w = self.input_shape
        self.input_wh = torch.tensor([w, h], dtype=torch.float32, device=self.device)
        self._rng = np.random.default_rng()
        self._letterboxes: dict[tuple[int, int], Letterbox] = {}  # by video (width, height)
        self.episode: EpisodeData | None = None
        self.batch_clips: list[Clip] = []
        # Flow depends on the frames only: computed once per clip (fp16, about 0.15 MB per 30-step clip at
        # 240x320), kept under the bottom-up cache's budget (least recently used clips go first).
        budget = self.bottom_up_cache.memory.max_bytes if self.bottom_up_cache is not None else FLOW_CACHE_BYTES
        self._flows = LRUStore(budget)

    # -- data --------------------------------------------------------------------------------------
    def letterbox(self, clip: Clip) -> Letterbox:
        if clip.video_size not in self._letterboxes:
            self._letterboxes[clip.video_size] = clip.letterbox(self.input_shape, self.aspect_hw)
        return self._letterboxes[clip.video_size]

    def _load_frames(self, clip: Clip) -> np.ndarray:
        """(T, H, W, 3) uint8 letterboxed frames of a clip, through the frame cache."""
        lb = self.letterbox(clip)

        def load(indices: list[int]) -> list[np.ndarray]:
            return [lb.pad_image(f.rgb) for f in clip.read(indices)]

        indices = list(clip.frame_indices)
        if self.frame_cache is None:
            return np.stack(load(indices))
        return np.stack(self.frame_cache.get_many(clip.video.path, indices, self.input_shape, load,
                                                  variant=clip.mirrored))

    def normalise(self, frames_uint8: torch.Tensor) -> torch.Tensor:
        """(N, H, W, 3) uint8 -> (N, 3, H, W) float32 standardised with DRIVE's statistics."""
        return model_input(frames_uint8, self.device)

    def _bottom_up(self, clip: Clip, frames: torch.Tensor) -> BottomUp:
        """S_bu and V for every step of a clip (T, ...), from the cache where possible."""
        cache, n = self.bottom_up_cache, frames.shape[0]
        indices = list(clip.frame_indices)
        stored: list[np.ndarray | None] = [None] * n
        if cache is not None:
            vkey = video_key(clip.video.path) + ("-mirror" if clip.mirrored else "")
            stored = [cache.get(vkey, i) for i in indices]
        missing = [k for k, v in enumerate(stored) if v is None]
        for lo in range(0, len(missing), self.config.bottom_up_chunk):
            chunk = missing[lo:lo + self.config.bottom_up_chunk]
            bu = self.observer.bottom_up(self.normalise(frames[chunk]))
            values = torch.cat([bu.saliency, bu.volume], dim=1)
            if cache is not None:
                values = values.to(cache.dtype)
                for k, v in zip(chunk, values.cpu().numpy(), strict=True):
                    cache.put(vkey, indices[k], v)
            for k, v in zip(chunk, values, strict=True):
                stored[k] = v
        stacked = torch.stack([torch.from_numpy(np.array(v)) if isinstance(v, np.ndarray) else v
                               for v in stored]).to(self.device, torch.float32)
        return BottomUp(stacked[:, :1], stacked[:, 1:])

    def frames_of(self, clip: Clip) -> np.ndarray:
        """(T, H, W, 3) uint8 letterboxed frames of every step of one clip, through the frame cache."""
        return self._load_frames(clip)

    def bottom_up_of(self, clip: Clip) -> BottomUp:
        """S_bu (T, 1, h, w) and V (T, C, h, w) of every step of one clip, through the caches."""
        self._bind_cache()
        return self._bottom_up(clip, torch.from_numpy(self._load_frames(clip)))

    def _bind_cache(self) -> None:
        if self.bottom_up_cache is not None:
            from drivex.attention.saliency import weights_fingerprint

            # reduced precision gives other values: its entries are kept apart (fp32 keys stay as they were)
            precision = getattr(self.observer, "precision", "fp32")
            key = weights_fingerprint(self.observer.model) + ("" if precision == "fp32" else f"_{precision}")
            self.bottom_up_cache.bind(key, self.input_shape)

    def _episode(self, clips: list[Clip]) -> EpisodeData:
        self._bind_cache()
        lengths = [c.num_steps for c in clips]
        t_max, (h, w) = max(lengths), self.input_shape
        frames = torch.zeros((len(clips), t_max, h, w, 3), dtype=torch.uint8)
        sal, vol, fix = None, None, torch.zeros((len(clips), t_max, 2))
        flow = (torch.zeros((len(clips), t_max, self.observer.motion_channels, *self.observer.map_hw()))
                if self.observer.needs_motion else None)
        for b, clip in enumerate(clips):
            f = torch.from_numpy(self._load_frames(clip))
            frames[b, : len(f)] = f
            if flow is not None:
                flow[b, : len(f)] = self._flow(clip, f.numpy())
            bu = self._bottom_up(clip, f)
            if sal is None:
                sal = torch.zeros((len(clips), t_max) + tuple(bu.saliency.shape[1:]), device=self.device)
                vol = torch.zeros((len(clips), t_max) + tuple(bu.volume.shape[1:]), device=self.device)
            sal[b, : len(f)], vol[b, : len(f)] = bu.saliency, bu.volume
            gt = clip.fixations_input(self.letterbox(clip))
            if gt is not None:
                fix[b, : len(f)] = torch.from_numpy(gt).float() / self.input_wh.cpu()
        return EpisodeData(
            # on a GPU the episode's uint8 frames go over once here, not once per step
            frames=frames.to(self.device), bottom_up=BottomUp(sal, vol),
            lengths=torch.tensor(lengths, device=self.device),
            is_accident=torch.tensor([c.label == 1 for c in clips], device=self.device),
            toa_s=torch.tensor([c.toa_s for c in clips], dtype=torch.float32, device=self.device),
            committed_s=torch.tensor([c.committed_s for c in clips], dtype=torch.float32, device=self.device),
            step_fps=torch.tensor([c.step_fps for c in clips], dtype=torch.float32, device=self.device),
            fixations=fix.to(self.device), flow=None if flow is None else flow.to(self.device),
        )

    def _flow(self, clip: Clip, frames: np.ndarray) -> torch.Tensor:
        key = (str(clip.video.path), tuple(clip.frame_indices), clip.mirrored)
        flow = self._flows.get(key)
        if flow is None:
            flow = self.observer.sequence_motion(frames).half()
            self._flows.put(key, flow, flow.numel() * flow.element_size())
        return flow.float()

    def _flow_at(self, t: int, rows: torch.Tensor | None = None) -> torch.Tensor | None:
        flow = self.episode.flow
        if flow is None:
            return None
        return flow[:, t] if rows is None else flow[rows, t]

    # -- Gymnasium-style API -------------------------------------------------------------------------
    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[torch.Tensor, StepInfo]:
        """Start a batch of episodes: ``options["clips"]`` or B clips drawn at random.

        Returns the first state (B, D) and the info of step 0 (S = S_bu: no fixation yet).
        """
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        clips = list((options or {}).get("clips") or [])
        if not clips:
            picks = self._rng.choice(len(self.clips), size=min(self.config.batch_size, len(self.clips)),
                                     replace=False)
            clips = [self.clips[i] for i in picks]
        self.batch_clips = clips
        self.episode = self._episode(clips)
        self.t = 0
        bu = self._bottom_up_at(0)
        self.obs = self.observer.observe(bu, None, None, flow=self._flow_at(0))
        return self.obs.state, self._info(self.obs, active=self.episode.lengths > 0)

    def _bottom_up_at(self, t: int, rows: torch.Tensor | None = None) -> BottomUp:
        bu = self.episode.bottom_up
        sal, vol = bu.saliency[:, t], bu.volume[:, t]
        return BottomUp(sal, vol) if rows is None else BottomUp(sal[rows], vol[rows])

    def step(self, actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, StepInfo]:
        """Apply ``actions`` (B, 3) in [-1, 1] at step t.

        Returns ``(state_{t+1} (B, D), reward (B,), terminated (B,), truncated (B,), info)``; ``info`` has
        the decoded action (``score`` (B,), ``fixation_xy`` (B, 2) input pixels, ``fixation_norm``), the
        reward terms, what the learner stores (``time_s``, ``toa_s``, ``committed_s``, ``is_accident``,
        ``next_fixation_norm`` (B, 2)), ``active`` (B,) (the clip had step t), and the maps of the
        returned observation (``bottom_up``, ``top_down``, ``fused`` (B, 1, h, w), ``fusion_weight``).
        """
        ep, t = self.episode, self.t
        assert ep is not None, "call reset() first"
        actions = actions.detach().to(self.device, torch.float32)
        assert actions.shape == (ep.lengths.shape[0], 3), f"actions {tuple(actions.shape)}"
        score = ((actions[:, 0] + 1.0) / 2.0).clamp(0.0, 1.0)
        fix_xy = self._actions_to_points(actions[:, 1:])
        fix_norm = fix_xy / self.input_wh
        active = t < ep.lengths
        last = t >= ep.lengths - 1
        t_next = min(t + 1, ep.frames.shape[1] - 1)
        next_gt = ep.fixations[:, t_next] if t + 1 < ep.frames.shape[1] else torch.zeros_like(fix_norm)
        time_s = t / ep.step_fps
        reward = self.reward_fn(score, fix_norm, time_s, ep.toa_s, ep.is_accident, next_gt, self.reward_config,
                                committed_s=ep.committed_s)
        keep = (~last & active).float()
        reward = Reward(*(r * keep for r in reward))

        obs = self.obs
        go_on = torch.nonzero(~last & active).flatten()
        if len(go_on):
            obs = self._next_observation(go_on, t + 1, fix_xy, score)
        self.obs, self.t = obs, t + 1
        info = self._info(obs, active=active)
        info.update(score=score, fixation_xy=fix_xy, fixation_norm=fix_norm, reward_anticipation=reward.anticipation,
                    reward_fixation=reward.fixation, time_s=time_s, toa_s=ep.toa_s, committed_s=ep.committed_s,
                    is_accident=ep.is_accident,
                    next_fixation_norm=next_gt)
        terminated = last | ~active
        return obs.state, reward.total, terminated, torch.zeros_like(terminated), info

    def _actions_to_points(self, scales: torch.Tensor) -> torch.Tensor:
        """Fixation actions (B, 2) -> input pixels (B, 2), each clip with its own letterbox."""
        points = [self.letterbox(c).action_to_point(s.cpu().numpy()) for c, s in zip(self.batch_clips, scales,
                                                                                       strict=True)]
        return torch.as_tensor(np.stack(points), dtype=torch.float32, device=self.device)

    def _next_observation(self, rows: torch.Tensor, t: int, fix_xy: torch.Tensor, score: torch.Tensor) -> Observation:
        """s_{t+1} for the clips in ``rows``; the others keep their current observation."""
        frames = self.normalise(self.episode.frames[rows.to(self.episode.frames.device), t])
        top_down = self.observer.top_down(frames, fix_xy[rows])
        new = self.observer.observe(self._bottom_up_at(t, rows), top_down, score[rows], fixation_xy=fix_xy[rows],
                                    flow=self._flow_at(t, rows), history=self.obs.history[rows])
        merged = []
        for old_field, new_field in zip(self.obs, new, strict=True):
            out = old_field.clone()
            out[rows] = new_field
            merged.append(out)
        return Observation(*merged)

    @staticmethod
    def _info(obs: Observation, active: torch.Tensor) -> StepInfo:
        return StepInfo(bottom_up=obs.bottom_up, top_down=obs.top_down, fused=obs.fused,
                        fusion_weight=obs.fusion_weight, active=active)
