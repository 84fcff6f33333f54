"""TD3 with DRIVE's two policy heads, RAE and auxiliary losses (thesis §4.6; drivex's default learner).

One :meth:`TD3.update` per sampled batch:
  1. critic:   a' = clip(pi'(s') + clip(N(0, sigma_target), -c, c), -1, 1)
               y  = r + gamma (1 - d) min(Q1'(s', a'), Q2'(s', a'))
               L_Q = MSE(Q1(s, a), y) + MSE(Q2(s, a), y)
  2. every K-th update, each head with its own optimiser ("gradient masking"):
               L_A = -lambda Q1(s, [pi_A(s), sg(pi_F(s))]) + beta_A * exp_loss
               L_F = -lambda Q1(s, [sg(pi_A(s)), pi_F(s)]) + beta_F * fixation_loss
               (lambda = 1 in the thesis; drivex's recipes may normalise it by mean |Q1|, as TD3+BC)
               then Polyak: theta' <- tau theta + (1 - tau) theta' (critic and both policies)
  3. RAE reconstruction on s.
sg = stop-gradient. The policies see a detached latent, so the shared encoder layers learn from L_Q
and the reconstruction only.
"""

from __future__ import annotations

import copy
from typing import Any

import torch
import torch.nn.functional as F
from torch import Tensor

from drivex.agents.buffer import Transition
from drivex.agents.common import (
    LearnerBase,
    NoisyDeterministicActing,
    adam,
    aux_accident_loss,
    clipped_noise,
    fixation_loss,
    optimiser_step,
    polyak_update,
)
from drivex.agents.config import TD3Config
from drivex.agents.networks import LSTMState


class TD3(NoisyDeterministicActing, LearnerBase):
    """Twin-delayed deterministic policy gradient over the joint action [accident, fx, fy]."""

    def __init__(self, config: TD3Config | None = None, device: torch.device | str = "cpu"):
        config = TD3Config() if config is None else config
        super().__init__(config, device, gaussian=False, policy_lr=config.actor_lr)
        self.target = copy.deepcopy(self.networks).requires_grad_(False).eval()  # BN: running stats
        self.critic_optimiser = adam(self.networks.critic.parameters(), config.critic_lr)

    def persistent(self) -> dict[str, Any]:
        return {**super().persistent(), "target": self.target, "critic_optimiser": self.critic_optimiser}

    # --------------------------------------------------------------------------------------- learning
    @torch.no_grad()
    def smoothed_target_action(self, next_state: Tensor, next_lstm: LSTMState) -> Tensor:
        """a' = clip(pi'(s') + clip(N(0, sigma_target), -c, c), -1, 1), (B, 3)."""
        action, _ = self.target.deterministic(next_state, next_lstm)
        noise = clipped_noise(action.shape, self.config.target_noise_std, self.config.target_noise_clip,
                              self.generator, self.device)
        return (action + noise).clamp(-1.0, 1.0)

    @torch.no_grad()
    def critic_target(self, batch: Transition) -> Tensor:
        """y = r + gamma (1 - d) min(Q1'(s', a'), Q2'(s', a')), (B,)."""
        next_action = self.smoothed_target_action(batch.next_state, LSTMState(batch.next_lstm_h, batch.next_lstm_c))
        q1_next, q2_next = self.target.critic(batch.next_state, next_action)
        return batch.reward + self.config.gamma * (1.0 - batch.done) * torch.min(q1_next, q2_next)

    def _update_critic(self, batch: Transition) -> dict[str, float]:
        y = self.critic_target(batch)
        q1, q2 = self.networks.critic(batch.state, batch.action)
        critic_loss = F.mse_loss(q1, y) + F.mse_loss(q2, y)
        optimiser_step(self.critic_optimiser, critic_loss)
        return {"losses/critic": critic_loss.item(), "losses/q1_values": q1.mean().item(),
                "losses/q2_values": q2.mean().item()}

    def _update_actors(self, batch: Transition) -> dict[str, float]:
        cfg = self.config
        lstm = LSTMState(batch.lstm_h, batch.lstm_c)
        action, _ = self.networks.deterministic(batch.state, lstm, detach_encoder=self.detach_latent)
        a_acc, a_fix = action[:, :1], action[:, 1:]
        critic = self.networks.critic
        # each head maximises Q1 with the other head's action held fixed (stop-gradient)
        q1_acc, q1_fix = critic.q1_pair(batch.state, torch.cat([a_acc, a_fix.detach()], dim=-1),
                                        torch.cat([a_acc.detach(), a_fix], dim=-1), detach_encoder=True)
        aux_acc = aux_accident_loss(a_acc, batch, cfg.aux)
        aux_fix = fixation_loss(a_fix, batch.next_fixation_xy, cfg.aux)
        q_weight = self.actor_q_scale(q1_acc)
        loss_acc = -q_weight * q1_acc.mean() + cfg.aux.beta_accident * aux_acc
        loss_fix = -q_weight * q1_fix.mean() + cfg.aux.beta_fixation * aux_fix
        self.step_heads(loss_acc, loss_fix)
        return {"losses/actor": -q1_acc.mean().item(), "losses/policy_accident": loss_acc.item(),
                "losses/policy_fixation": loss_fix.item(), "losses/accident_aux": aux_acc.item(),
                "losses/fixation_aux": aux_fix.item(), "charts/actor_q_weight": float(q_weight)}

    def actor_q_scale(self, q: Tensor) -> Tensor | float:
        """lambda in the policies' -lambda Q1: ``actor_q_weight``, over mean |Q1| (detached) when normalised."""
        cfg = self.config
        if not cfg.actor_q_normalise:
            return cfg.actor_q_weight
        return cfg.actor_q_weight / q.detach().abs().mean().clamp(min=1e-6)

    def update(self, batch: Transition) -> dict[str, float]:
        """One TD3 update on a sampled batch; returns the logged scalars."""
        self.num_updates += 1
        logs = self._update_critic(batch)
        if self.num_updates % self.config.policy_delay == 0:
            logs.update(self._update_actors(batch))
            polyak_update(self.target, self.networks, self.config.tau)
        logs["losses/autoencoder"] = self.autoencoder.update(batch.state)
        logs["charts/explore_noise_std"] = self.explore_noise_std
        return logs
