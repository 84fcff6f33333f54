"""What the agent sees: bottom-up and top-down saliency, their fusion, and the state (SPEC §3).

:class:`AttentionObserver` composes the saliency model G, the fovea F, the fusion rule and the state
(DRIVE's 128-d ``drive`` or drivex's ``drivex`` with position and motion, see
:mod:`drivex.attention.state`); it holds no episode state (what a state carries from step to step, its
``history``, goes out with each :class:`Observation` and comes back in with the next step). The feature
volume V always comes from the bottom-up pass, so a bottom-up result can be cached and each step then
costs one foveation and one forward pass of G. Optical flow, when the state uses it, depends on the
frames only, like the bottom-up pass; so does the hazard detector's map (the ``hazard`` part), which
travels with the flow as a third channel of the same maps (:meth:`AttentionObserver.motion`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from drivex.attention.fovea import Fovea, FoveaConfig
from drivex.attention.fusion import FusionConfig, fuse, fusion_weight, minmax_normalise
from drivex.attention.hazard import HazardNet, detector_input, previous_steps
from drivex.attention.motion import FLOW_MODES, flow_maps, sequence_flow
from drivex.attention.state import StateInputs, StateSpec
from drivex.data.preprocess import DRIVE_MEAN, DRIVE_STD
from drivex.precision import prepare_model, run_model


def model_input(frames_uint8: torch.Tensor | np.ndarray, device: str | torch.device = "cpu") -> torch.Tensor:
    """Letterboxed frames (N, H, W, 3) uint8 -> the model's (N, 3, H, W) float32, standardised as DRIVE."""
    x = torch.as_tensor(np.ascontiguousarray(frames_uint8) if isinstance(frames_uint8, np.ndarray) else frames_uint8)
    x = x.to(device).permute(0, 3, 1, 2).float().div_(255.0)
    mean = torch.tensor(DRIVE_MEAN, device=x.device).view(1, 3, 1, 1)
    std = torch.tensor(DRIVE_STD, device=x.device).view(1, 3, 1, 1)
    return (x - mean) / std


class BottomUp(NamedTuple):
    """G on the raw frames: ``saliency`` (B, 1, h, w) min-max normalised, ``volume`` (B, C, h, w)."""

    saliency: torch.Tensor
    volume: torch.Tensor


def split_motion(motion: torch.Tensor | None) -> tuple[torch.Tensor | None, torch.Tensor | None]:
    """:meth:`AttentionObserver.motion`'s maps (B, 2 or 3, h, w) -> the flow (B, 2, h, w) and the hazard detector's
    map (B, 1, h, w), None where there is none."""
    if motion is None or motion.shape[1] <= 2:
        return motion, None
    return motion[:, :2], motion[:, 2:3]


class Observation(NamedTuple):
    """One observation of B clips."""

    state: torch.Tensor
    """(B, D): DRIVE's cat(L2norm(GMP(S * V)), L2norm(GAP(S * V))) (D = 2C), or the observer's state."""
    bottom_up: torch.Tensor
    """(B, 1, h, w) S_bu, normalised."""
    top_down: torch.Tensor
    """(B, 1, h, w) S_td, normalised (equal to S_bu where there is no fixation yet)."""
    fused: torch.Tensor
    """(B, 1, h, w) S."""
    fusion_weight: torch.Tensor
    """(B,) weight of S_td in S."""
    history: torch.Tensor
    """(B, H) what the state carries to the clip's next step (pass it to the next :meth:`observe`); (B, 0)
    for a state that carries nothing (every state but one with ``change``)."""


class AttentionObserver(nn.Module):
    """``G`` (a saliency model returning (S, V)), its fovea, and the fusion rule.

    The model is frozen here (eval mode, no gradients): the agent never trains it. ``precision`` (a
    resolved name, see :mod:`drivex.precision`) is what G's two passes run in; outputs are float32.
    """

    def __init__(self, saliency_model: nn.Module, input_shape: tuple[int, int],
                 fusion: FusionConfig | None = None, fovea: FoveaConfig | None = None, precision: str = "fp32",
                 state: StateSpec | str = "drive", flow: str = "frame", hazard_net: HazardNet | None = None):
        super().__init__()
        self.precision = precision
        self.model = prepare_model(saliency_model.eval().requires_grad_(False), precision)
        self.input_shape = (int(input_shape[0]), int(input_shape[1]))
        self.fovea = Fovea(self.input_shape, fovea)
        self.fusion = fusion or FusionConfig()
        self.state_spec = state if isinstance(state, StateSpec) else StateSpec(state)
        if flow not in FLOW_MODES:
            raise ValueError(f"flow must be one of {', '.join(FLOW_MODES)}, got {flow!r}")
        self.flow = flow
        """What optical flow tracks: the whole letterboxed ``frame``, or the ``picture`` inside the bars
        (:mod:`drivex.attention.motion`)."""
        if self.state_spec.needs_hazard and hazard_net is None:
            raise ValueError(f"state {self.state_spec.name!r} reads the hazard detector's map: give its weights "
                             "(hazard.weights, or a run's hazard.pt)")
        if hazard_net is not None and tuple(hazard_net.input_shape) != self.input_shape:
            raise ValueError(f"the hazard detector takes {hazard_net.input_shape[0]}x{hazard_net.input_shape[1]} "
                             f"frames and G {self.input_shape[0]}x{self.input_shape[1]}: they must see the same input")
        self.hazard_net = (hazard_net.eval().requires_grad_(False)
                           if hazard_net is not None and self.state_spec.needs_hazard else None)
        """The image hazard detector whose map the ``hazard`` part reads (None for the states without it)."""

    @property
    def needs_motion(self) -> bool:
        """Whether the state reads optical flow (callers then pass ``flow`` to :meth:`observe`)."""
        return self.state_spec.needs_motion

    @property
    def motion_channels(self) -> int:
        """Channels of :meth:`motion`'s maps: the flow's two, and the hazard detector's probability third when
        the state reads it."""
        return 3 if self.hazard_net is not None else 2

    def map_hw(self) -> tuple[int, int]:
        """(h, w) of G's maps for this input shape (1/8 of it)."""
        return self.input_shape[0] // 8, self.input_shape[1] // 8

    def train(self, mode: bool = True) -> AttentionObserver:
        # G stays in eval mode (dropout off, batch-norm statistics fixed) whatever the agent does.
        super().train(mode)
        self.model.eval()
        if self.hazard_net is not None:
            self.hazard_net.eval()
        return self

    @torch.no_grad()
    def bottom_up(self, frames: torch.Tensor) -> BottomUp:
        """``frames`` (B, 3, H, W) normalised input -> :class:`BottomUp`."""
        saliency, volume = run_model(self.model, frames, self.precision)
        return BottomUp(minmax_normalise(saliency), volume)

    @torch.no_grad()
    def top_down(self, frames: torch.Tensor, fixation_xy: torch.Tensor) -> torch.Tensor:
        """S_td (B, 1, h, w), normalised: G on the frames foveated at ``fixation_xy`` (B, 2) input pixels."""
        saliency, _ = run_model(self.model, self.fovea(frames, fixation_xy), self.precision)
        return minmax_normalise(saliency)

    def motion(self, prev_frames: np.ndarray | None, frames: np.ndarray) -> torch.Tensor | None:
        """Optical flow (B, 2, h, w) on G's map grid from ``prev_frames`` to ``frames``, letterboxed (B, H, W, 3)
        uint8; zeros when there is no previous frame, None when the state does not use motion. With a hazard
        detector (:attr:`motion_channels` 3) the detector's map of ``frames`` is the third channel."""
        if not self.needs_motion:
            return None
        flow = flow_maps(prev_frames, frames, self.map_hw(), self.flow == "picture").to(self.device)
        if self.hazard_net is None:
            return flow
        x = model_input(frames, self.device)
        prev = x if prev_frames is None else model_input(prev_frames, self.device)
        return torch.cat([flow, self._detect(x, prev)], dim=1)

    def sequence_motion(self, frames_uint8: np.ndarray, chunk: int = 32) -> torch.Tensor | None:
        """:meth:`motion` into every step of one clip's letterboxed frames (T, H, W, 3) uint8 -> (T, 2 or 3, h, w)
        on the CPU; None when the state does not use motion."""
        if not self.needs_motion:
            return None
        flow = sequence_flow(frames_uint8, self.map_hw(), self.flow == "picture")
        if self.hazard_net is None:
            return flow
        maps = []
        for lo in range(0, len(frames_uint8), chunk):  # each chunk with the step before it, for the difference
            x = model_input(frames_uint8[max(lo - 1, 0):lo + chunk], self.device)
            prev = previous_steps(x)
            maps.append(self._detect(x, prev)[1 if lo else 0:].cpu())
        return torch.cat([flow, torch.cat(maps)], dim=1)

    @torch.no_grad()
    def _detect(self, frames: torch.Tensor, previous: torch.Tensor) -> torch.Tensor:
        """The hazard detector's probabilities (B, 1, h, w) on G's grid (its own grid max-pooled to it) for
        standardised ``frames`` and the ``previous`` step's (B, 3, H, W)."""
        prob = torch.sigmoid(self.hazard_net(detector_input(frames, previous)).float())
        return F.adaptive_max_pool2d(prob, self.map_hw()) if prob.shape[2:] != self.map_hw() else prob

    @property
    def device(self) -> torch.device:
        return next(self.model.parameters()).device

    @torch.no_grad()
    def observe(self, bottom_up: BottomUp, top_down: torch.Tensor | None, prev_score: torch.Tensor | None,
                fixation_xy: torch.Tensor | None = None, flow: torch.Tensor | None = None,
                history: torch.Tensor | None = None) -> Observation:
        """Fuse and summarise. ``top_down=None`` (first step: no fixation yet) means S = S_bu.

        ``fixation_xy`` (B, 2) input pixels is where the top-down pass looked, ``flow`` (B, 2, h, w) the
        motion into this step and ``history`` the previous step's :attr:`Observation.history` (None at a
        clip's first step); DRIVE's state reads none of them. With a hazard detector ``flow`` carries its map
        as a third channel (:meth:`motion`).
        """
        s_bu = bottom_up.saliency
        if top_down is None or prev_score is None:
            weight = torch.zeros(s_bu.shape[0], device=s_bu.device)
            top_down, prev_score, fixation_xy = s_bu, None, None
        else:
            weight = fusion_weight(self.fusion, prev_score.to(s_bu.device))
        fused = fuse(s_bu, top_down, weight)
        fixation = None
        if fixation_xy is not None:
            h, w = self.input_shape
            fixation = fixation_xy.to(s_bu.device).float() / torch.tensor([w, h], device=s_bu.device)
        if history is not None and history.shape[1] == 0:
            history = None
        flow, hazard = split_motion(flow)
        inputs = StateInputs(fused, bottom_up.volume, flow, fixation, prev_score, history, hazard)
        state, history = self.state_spec.step(inputs)
        return Observation(state, s_bu, top_down, fused, weight, history)
