"""DRIVE's SAC: tanh-squashed Gaussian heads, twin critics, automatic entropy tuning, RAE, aux losses.

One :meth:`SAC.update` per sampled batch:
  1. critic:   a' ~ pi(s'),  y = r + gamma (1 - d) (min(Q1'(s', a'), Q2'(s', a')) - alpha log pi(a'|s'))
               L_Q = MSE(Q1(s, a), y) + MSE(Q2(s, a), y)
  2. every ``actor_update_interval`` updates, each head with its own optimiser:
               L_A = alpha log pi_A - min Q(s, [a_A, sg(a_F)]) + beta_A * exp_loss(tanh(mean_A))
               L_F = alpha log pi_F - min Q(s, [sg(a_A), a_F]) + beta_F * fixation_loss(tanh(mean_F))
               L_alpha = -log_alpha * (log pi_A + log pi_F + target_entropy),  alpha = max(e^log_alpha, 1e-4)
  3. every ``target_update_interval`` updates: Polyak on the critic target.
  4. RAE reconstruction on s.
DRIVE's own code adds the RL actor loss *detached* to both heads (so only the aux losses train them);
drivex follows SPEC §6 and lets each head's RL loss reach it, with the other head's action detached.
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
    adam,
    aux_accident_loss,
    fixation_loss,
    optimiser_step,
    polyak_update,
)
from drivex.agents.config import SACConfig
from drivex.agents.networks import LSTMState, deterministic_action, sample_squashed_gaussian


class SAC(LearnerBase):
    """Soft actor-critic over the joint action [accident, fx, fy] (DRIVE's learner)."""

    def __init__(self, config: SACConfig | None = None, device: torch.device | str = "cpu"):
        config = SACConfig() if config is None else config
        super().__init__(config, device, gaussian=True, policy_lr=config.lr)
        self.critic_target = copy.deepcopy(self.networks.critic).requires_grad_(False).eval()
        self.critic_optimiser = adam(self.networks.critic.parameters(), config.lr)
        self.log_alpha = torch.full((1,), config.initial_log_alpha, device=self.device, requires_grad=True)
        self.alpha_optimiser = adam([self.log_alpha], config.lr_alpha)

    def persistent(self) -> dict[str, Any]:
        return {**super().persistent(), "critic_target": self.critic_target,
                "critic_optimiser": self.critic_optimiser, "alpha_optimiser": self.alpha_optimiser}

    @property
    def alpha(self) -> Tensor:
        """alpha = max(exp(log_alpha), alpha_min), detached (a constant in the critic and actor losses)."""
        return self.log_alpha.detach().exp().clamp_min(self.config.alpha_min)

    @torch.no_grad()
    def act(self, state: Tensor, lstm_state: LSTMState, explore: bool) -> tuple[Tensor, LSTMState]:
        """(B, S) → actions (B, 3): a sample of the squashed Gaussians, or tanh(mean) when not exploring."""
        self.networks.eval()
        accident, fixation, new_lstm = self.networks.heads(state, lstm_state)
        self.networks.train()
        if explore:
            parts = [sample_squashed_gaussian(head, self.generator).action for head in (accident, fixation)]
        else:
            parts = [deterministic_action(accident), deterministic_action(fixation)]
        return torch.cat(parts, dim=-1), new_lstm

    @torch.no_grad()
    def critic_target_value(self, batch: Transition) -> Tensor:
        """y = r + gamma (1 - d) (min Q'(s', a') - alpha log pi(a'|s')), a' ~ pi(s'), (B,)."""
        accident, fixation, _ = self.networks.heads(batch.next_state, LSTMState(batch.next_lstm_h, batch.next_lstm_c))
        next_acc = sample_squashed_gaussian(accident, self.generator)
        next_fix = sample_squashed_gaussian(fixation, self.generator)
        next_action = torch.cat([next_acc.action, next_fix.action], dim=-1)
        q1_next, q2_next = self.critic_target(batch.next_state, next_action)
        soft_value = torch.min(q1_next, q2_next) - self.alpha * (next_acc.log_prob + next_fix.log_prob)
        return batch.reward + self.config.gamma * (1.0 - batch.done) * soft_value

    def _update_critic(self, batch: Transition) -> dict[str, float]:
        y = self.critic_target_value(batch)
        q1, q2 = self.networks.critic(batch.state, batch.action)
        critic_loss = F.mse_loss(q1, y) + F.mse_loss(q2, y)
        optimiser_step(self.critic_optimiser, critic_loss)
        return {"losses/critic": critic_loss.item(), "losses/q1_values": q1.mean().item(),
                "losses/q2_values": q2.mean().item()}

    def _update_actors_and_alpha(self, batch: Transition) -> dict[str, float]:
        cfg = self.config
        accident, fixation, _ = self.networks.heads(batch.state, LSTMState(batch.lstm_h, batch.lstm_c),
                                                    detach_encoder=self.detach_latent)
        acc = sample_squashed_gaussian(accident, self.generator)
        fix = sample_squashed_gaussian(fixation, self.generator)
        critic = self.networks.critic
        q_acc = torch.min(*critic(batch.state, torch.cat([acc.action, fix.action.detach()], -1), detach_encoder=True))
        q_fix = torch.min(*critic(batch.state, torch.cat([acc.action.detach(), fix.action], -1), detach_encoder=True))
        alpha = self.alpha
        aux_acc = aux_accident_loss(deterministic_action(accident), batch, cfg.aux)
        aux_fix = fixation_loss(deterministic_action(fixation), batch.next_fixation_xy, cfg.aux)
        loss_acc = (alpha * acc.log_prob - q_acc).mean() + cfg.aux.beta_accident * aux_acc
        loss_fix = (alpha * fix.log_prob - q_fix).mean() + cfg.aux.beta_fixation * aux_fix
        self.step_heads(loss_acc, loss_fix)

        log_pi = (acc.log_prob + fix.log_prob).detach()
        alpha_loss = -(self.log_alpha * (log_pi + cfg.target_entropy)).mean()
        optimiser_step(self.alpha_optimiser, alpha_loss)
        actor_loss = (alpha * log_pi - q_acc.detach()).mean()
        return {"losses/actor": actor_loss.item(), "losses/policy_accident": loss_acc.item(),
                "losses/policy_fixation": loss_fix.item(), "losses/accident_aux": aux_acc.item(),
                "losses/fixation_aux": aux_fix.item(), "losses/alpha": alpha_loss.item(),
                "charts/entropy": -log_pi.mean().item()}

    def update(self, batch: Transition) -> dict[str, float]:
        """One SAC update on a sampled batch; returns the logged scalars."""
        cfg = self.config
        self.num_updates += 1
        logs = self._update_critic(batch)
        if self.num_updates % cfg.actor_update_interval == 0:
            logs.update(self._update_actors_and_alpha(batch))
        if self.num_updates % cfg.target_update_interval == 0:
            polyak_update(self.critic_target, self.networks.critic, cfg.tau)
        logs["losses/autoencoder"] = self.autoencoder.update(batch.state)
        logs["charts/alpha"] = self.alpha.item()
        return logs

    def state_dict(self) -> dict[str, Any]:
        """The base learner's resume state plus log alpha."""
        return {**super().state_dict(), "log_alpha": self.log_alpha.detach().clone()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        with torch.no_grad():
            self.log_alpha.copy_(state["log_alpha"])
