"""Replay buffer: one preallocated tensor per field on the training device, seeded uniform sampling.

A :class:`Transition` is what the environment loop stores for each clip at each step, and what
:meth:`ReplayBuffer.sample` returns. Fields (N = transitions in the batch):

    state            (N, 128)  s_t
    action           (N, 3)    a_t = [accident, fx, fy] in [-1, 1], as executed (with exploration noise)
    reward           (N,)      r_t = r_A + r_F
    next_state       (N, 128)  s_{t+1} (the last step repeats s_t)
    done             (N,)      1. on the last step of the episode, else 0.
    lstm_h, lstm_c   (N, 64)   accident LSTM state fed to the policy at step t
    next_lstm_h/c    (N, 64)   the LSTM state the policy returned at step t (fed at t+1)
    time_s           (N,)      time of step t in seconds (t * frame interval / fps)
    toa_s            (N,)      time of accident in seconds (negative for non-accident clips)
    is_accident      (N,)      1. for accident clips, 0. otherwise
    next_fixation_xy (N, 2)    ground-truth fixation of step t+1 in the model input, normalised by the
                               input width and height to [0, 1]; (0, 0) means "no fixation" (the
                               fixation reward and loss are masked where x <= 0 or y <= 0)
    committed_s      (N,)      step time from which the clip's accident is committed (0: not known; see
                               ``aux.committed``)

Memory: ``torch.empty`` reserves the capacity without touching it, so only the filled part costs RAM.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import torch
from torch import Tensor


class Transition(NamedTuple):
    """A batch of transitions, every field with N rows (see the module docstring for the shapes)."""

    state: Tensor
    action: Tensor
    reward: Tensor
    next_state: Tensor
    done: Tensor
    lstm_h: Tensor
    lstm_c: Tensor
    next_lstm_h: Tensor
    next_lstm_c: Tensor
    time_s: Tensor
    toa_s: Tensor
    is_accident: Tensor
    next_fixation_xy: Tensor
    committed_s: Tensor


#: A sampled mini-batch has the same fields as the stored transitions.
ReplaySample = Transition

_STATE_FIELDS = ("state", "next_state")


def field_shapes(dim_state: int = 128, dim_action: int = 3, dim_lstm: int = 64) -> dict[str, tuple[int, ...]]:
    """Per-transition shape of each field."""
    vector = {"state": (dim_state,), "next_state": (dim_state,), "action": (dim_action,),
              "lstm_h": (dim_lstm,), "lstm_c": (dim_lstm,), "next_lstm_h": (dim_lstm,),
              "next_lstm_c": (dim_lstm,), "next_fixation_xy": (2,)}
    return {name: vector.get(name, ()) for name in Transition._fields}


class ReplayBuffer:
    """Circular buffer of :class:`Transition` rows, sampled uniformly with a seeded torch.Generator."""

    def __init__(self, capacity: int = 1_000_000, dim_state: int = 128, dim_action: int = 3, dim_lstm: int = 64,
                 device: torch.device | str = "cpu", states_fp16: bool = False, seed: int = 0):
        if capacity <= 0:
            raise ValueError(f"capacity must be positive, got {capacity}")
        self.capacity = capacity
        self.device = torch.device(device)
        self.shapes = field_shapes(dim_state, dim_action, dim_lstm)
        state_dtype = torch.float16 if states_fp16 else torch.float32
        self.storage: dict[str, Tensor] = {
            name: torch.empty((capacity, *shape), device=self.device,
                              dtype=state_dtype if name in _STATE_FIELDS else torch.float32)
            for name, shape in self.shapes.items()}
        self.position = 0  # next row to write
        self.size = 0
        self.generator = torch.Generator(device=self.device)
        self.generator.manual_seed(seed)

    def __len__(self) -> int:
        return self.size

    def add(self, batch: Transition) -> None:
        """Store B transitions (every field has B rows; bools are stored as 0./1.)."""
        n = batch.state.shape[0]
        for name, value in zip(Transition._fields, batch, strict=True):
            expected = (n, *self.shapes[name])
            if tuple(value.shape) != expected:
                raise ValueError(f"Transition.{name} has shape {tuple(value.shape)}, expected {expected}")
        rows = (self.position + torch.arange(n, device=self.device)) % self.capacity
        for name, value in zip(Transition._fields, batch, strict=True):
            store = self.storage[name]
            store[rows] = value.detach().to(device=self.device, dtype=store.dtype)
        self.position = (self.position + n) % self.capacity
        self.size = min(self.size + n, self.capacity)

    def sample(self, batch_size: int) -> ReplaySample:
        """N = ``batch_size`` transitions drawn uniformly with replacement; states come back as float32."""
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        rows = torch.randint(0, self.size, (batch_size,), generator=self.generator, device=self.device)
        return Transition(*(self.storage[name][rows].float() for name in Transition._fields))

    def state_dict(self) -> dict[str, Any]:
        """Only the filled rows, the write position and the sampler's RNG state (for exact resume)."""
        return {"capacity": self.capacity, "position": self.position, "size": self.size,
                "fields": {name: store[: self.size].clone() for name, store in self.storage.items()},
                "generator": self.generator.get_state()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if state["capacity"] != self.capacity:
            raise ValueError(f"buffer capacity {self.capacity} differs from the saved {state['capacity']}")
        size = int(state["size"])
        for name, store in self.storage.items():
            if name == "committed_s" and name not in state["fields"]:  # saved before drivex stored it
                store[:size] = 0.0
                continue
            store[:size] = state["fields"][name].to(device=self.device, dtype=store.dtype)
        self.size = size
        self.position = int(state["position"])
        self.generator.set_state(state["generator"])
