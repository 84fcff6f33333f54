"""The agent: networks, replay buffer and the three learners, resolved by name.

    learner = make_learner("td3")                      # or "sac", "sl"
    action, lstm = learner.act(state, lstm, explore=True)
    logs = learner.update(buffer.sample(64))
"""

from __future__ import annotations

from typing import Any, Protocol

import torch
from torch import Tensor

from drivex.agents.buffer import ReplayBuffer, ReplaySample, Transition
from drivex.agents.config import SACConfig, SLConfig, TD3Config
from drivex.agents.networks import LSTMState, accident_score, reset_lstm_rows, zero_lstm_state
from drivex.agents.sac import SAC
from drivex.agents.sl import SL
from drivex.agents.td3 import TD3
from drivex.errors import DrivexError


class Learner(Protocol):
    """What the trainer needs from a learner."""

    def act(self, state: Tensor, lstm_state: LSTMState, explore: bool) -> tuple[Tensor, LSTMState]: ...
    def update(self, batch: Transition) -> dict[str, float]: ...
    def set_progress(self, fraction: float) -> None: ...
    def state_dict(self) -> dict[str, Any]: ...
    def load_state_dict(self, state: dict[str, Any]) -> None: ...


LEARNERS: dict[str, type] = {"td3": TD3, "sac": SAC, "sl": SL}
CONFIGS: dict[str, type] = {"td3": TD3Config, "sac": SACConfig, "sl": SLConfig}


def make_learner(name: str, config: Any = None, device: torch.device | str = "cpu") -> Learner:
    """The learner called ``name`` with ``config`` (its own config class; default hyperparameters if None)."""
    if name not in LEARNERS:
        raise DrivexError(f"unknown learner {name!r}; choose one of {', '.join(sorted(LEARNERS))}")
    config = CONFIGS[name]() if config is None else config
    if not isinstance(config, CONFIGS[name]):
        raise DrivexError(f"learner {name!r} needs a {CONFIGS[name].__name__}, got {type(config).__name__}")
    return LEARNERS[name](config, device)


__all__ = ["CONFIGS", "LEARNERS", "LSTMState", "Learner", "ReplayBuffer", "ReplaySample", "SAC", "SL", "TD3",
           "Transition", "accident_score", "make_learner", "reset_lstm_rows", "zero_lstm_state"]
