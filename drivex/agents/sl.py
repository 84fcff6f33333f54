"""DRIVE's ``pure_sl`` baseline: the same networks, trained only by the auxiliary losses and the RAE.

    L_A = beta_A * exp_loss(pi_A(s)),   L_F = beta_F * fixation_loss(pi_F(s))   (own optimiser each)
    RAE reconstruction on s (the only signal the shared encoder layers get; the heads see them detached).
No critic is trained; the critic module exists only because it owns the shared encoder.
"""

from __future__ import annotations

import torch

from drivex.agents.buffer import Transition
from drivex.agents.common import LearnerBase, NoisyDeterministicActing, aux_accident_loss, fixation_loss
from drivex.agents.config import SLConfig
from drivex.agents.networks import LSTMState


class SL(NoisyDeterministicActing, LearnerBase):
    """Supervised-only learner with deterministic tanh heads."""

    def __init__(self, config: SLConfig | None = None, device: torch.device | str = "cpu"):
        config = SLConfig() if config is None else config
        super().__init__(config, device, gaussian=False, policy_lr=config.lr)

    def update(self, batch: Transition) -> dict[str, float]:
        """One supervised step of both heads and the RAE; returns the logged scalars."""
        cfg = self.config
        self.num_updates += 1
        action, _ = self.networks.deterministic(batch.state, LSTMState(batch.lstm_h, batch.lstm_c),
                                                detach_encoder=self.detach_latent)
        aux_acc = aux_accident_loss(action[:, :1], batch, cfg.aux)
        aux_fix = fixation_loss(action[:, 1:], batch.next_fixation_xy, cfg.aux)
        loss_acc = cfg.aux.beta_accident * aux_acc
        loss_fix = cfg.aux.beta_fixation * aux_fix
        self.step_heads(loss_acc, loss_fix)
        return {"losses/policy_accident": loss_acc.item(), "losses/policy_fixation": loss_fix.item(),
                "losses/accident_aux": aux_acc.item(), "losses/fixation_aux": aux_fix.item(),
                "losses/autoencoder": self.autoencoder.update(batch.state)}
