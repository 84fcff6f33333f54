"""DRIVE's ``pure_sl`` baseline: the same networks, trained only by the auxiliary losses and the RAE.

    L_A = beta_A * exp_loss(pi_A(s)),   L_F = beta_F * fixation_loss(pi_F(s))   (own optimiser each)
    RAE reconstruction on s (the only signal the shared encoder layers get; the heads see them detached).
No critic is trained; the critic module exists only because it owns the shared encoder.
"""

from __future__ import annotations

from typing import Any

import torch

from drivex.agents.buffer import Transition
from drivex.agents.common import (
    Autoencoder,
    NoisyDeterministicActing,
    accident_exp_loss,
    adam,
    fixation_loss,
    policy_parameters,
    seeded_generator,
)
from drivex.agents.config import SLConfig
from drivex.agents.networks import ActorCritic, LSTMState


class SL(NoisyDeterministicActing):
    """Supervised-only learner with deterministic tanh heads."""

    def __init__(self, config: SLConfig | None = None, device: torch.device | str = "cpu"):
        config = SLConfig() if config is None else config
        self.config = config
        self.device = torch.device(device)
        net = config.network
        self.networks = ActorCritic(net, gaussian=False).to(self.device)
        self.detach_latent = net.tie_encoder
        self.accident_optimiser = adam(policy_parameters(self.networks.accident, net.tie_encoder),
                                       config.lr, config.policy_weight_decay)
        self.fixation_optimiser = adam(policy_parameters(self.networks.fixation, net.tie_encoder),
                                       config.lr, config.policy_weight_decay)
        self.autoencoder = Autoencoder(self.networks.critic.state_encoder, net.dim_latent, net.dim_state,
                                       config.autoencoder, self.device)
        self.generator = seeded_generator(config.seed, self.device)
        self.num_updates = 0
        self.progress = 0.0

    def update(self, batch: Transition) -> dict[str, float]:
        """One supervised step of both heads and the RAE; returns the logged scalars."""
        cfg = self.config
        self.num_updates += 1
        action, _ = self.networks.deterministic(batch.state, LSTMState(batch.lstm_h, batch.lstm_c),
                                                detach_encoder=self.detach_latent)
        aux_acc = accident_exp_loss(action[:, :1], batch.time_s, batch.toa_s, batch.is_accident)
        aux_fix = fixation_loss(action[:, 1:], batch.next_fixation_xy, cfg.aux)
        loss_acc = cfg.aux.beta_accident * aux_acc
        loss_fix = cfg.aux.beta_fixation * aux_fix
        self.accident_optimiser.zero_grad(set_to_none=True)
        self.fixation_optimiser.zero_grad(set_to_none=True)
        (loss_acc + loss_fix).backward()  # disjoint parameters: each head gets only its own gradient
        self.accident_optimiser.step()
        self.fixation_optimiser.step()
        return {"losses/policy_accident": loss_acc.item(), "losses/policy_fixation": loss_fix.item(),
                "losses/accident_aux": aux_acc.item(), "losses/fixation_aux": aux_fix.item(),
                "losses/autoencoder": self.autoencoder.update(batch.state)}

    def state_dict(self) -> dict[str, Any]:
        """Networks, optimisers, counters and RNG, for an exact resume."""
        return {"networks": self.networks.state_dict(),
                "accident_optimiser": self.accident_optimiser.state_dict(),
                "fixation_optimiser": self.fixation_optimiser.state_dict(),
                "autoencoder": self.autoencoder.state_dict(), "num_updates": self.num_updates,
                "progress": self.progress, "generator": self.generator.get_state()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.networks.load_state_dict(state["networks"])
        self.accident_optimiser.load_state_dict(state["accident_optimiser"])
        self.fixation_optimiser.load_state_dict(state["fixation_optimiser"])
        self.autoencoder.load_state_dict(state["autoencoder"])
        self.num_updates = int(state["num_updates"])
        self.progress = float(state["progress"])
        self.generator.set_state(state["generator"])
