"""A trained agent for acting only: what `eval`, `explain`, `app` and `faithfulness` load.

A learner also builds Adam optimisers (whose first construction imports ``torch._dynamo``, about
1.5 s), target networks, a noise generator and the RAE decoder, none of which acting needs.
:class:`Policy` holds the networks alone, in eval mode without gradients, and acts deterministically,
exactly as the learner does with ``explore=False``.
"""

from __future__ import annotations

from typing import Any

import torch
from torch import Tensor

from drivex.agents.bounds import StateBounds
from drivex.agents.networks import ActorCritic, LSTMState
from drivex.errors import DrivexError

GAUSSIAN_HEADS: dict[str, bool] = {"td3": False, "sac": True, "sl": False}
"""Whether a learner's heads are Gaussian (SAC) or deterministic; both act by tanh(mean)."""


class Policy:
    """Deterministic acting of a trained learner, ``act(state (B, S), lstm) -> (action (B, 3), lstm)``."""

    def __init__(self, learner: str, config: Any, device: torch.device | str = "cpu"):
        if learner not in GAUSSIAN_HEADS:
            raise DrivexError(f"unknown learner {learner!r}; choose one of {', '.join(sorted(GAUSSIAN_HEADS))}")
        self.config = config
        self.device = torch.device(device)
        self.networks = ActorCritic(config.network, gaussian=GAUSSIAN_HEADS[learner]).to(self.device)
        self.networks.eval().requires_grad_(False)
        self.bounds: StateBounds | None = None
        """Inputs are clipped to these before the networks see them (RUN/state_bounds.npz); None: as they are."""

    @torch.no_grad()
    def act(self, state: Tensor, lstm_state: LSTMState, explore: bool = False) -> tuple[Tensor, LSTMState]:
        """tanh(mean) of both heads (B, 3) and the new LSTM state; exploring needs the learner."""
        if explore:
            raise DrivexError("an inference-only policy does not explore; training builds the full learner")
        if self.bounds is not None:
            state = self.bounds.clamp(state)
        return self.networks.deterministic(state, lstm_state)

    def load_learner_state(self, state: dict[str, Any]) -> None:
        """Take the networks out of a learner's ``state_dict()`` (the rest is for training)."""
        self.networks.load_state_dict(state["networks"])
