"""Pieces every learner shares: Polyak averaging, optimiser steps, noise, the auxiliary and RAE losses."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from drivex.agents.buffer import Transition
from drivex.agents.config import AutoencoderConfig, AuxLossConfig
from drivex.agents.networks import ActorCritic, StateDecoder, StateEncoder, accident_score
from drivex.distributed import average_gradients
from drivex.rewards import has_fixation, step_labels


@torch.no_grad()
def polyak_update(target: nn.Module, online: nn.Module, tau: float) -> None:
    """theta' <- tau * theta + (1 - tau) * theta' for every parameter; buffers (BN statistics) are copied."""
    target_params, params = list(target.parameters()), list(online.parameters())
    assert len(target_params) == len(params), f"{len(target_params)} target vs {len(params)} online parameters"
    torch._foreach_lerp_(target_params, params, tau)  # one fused call: the per-tensor loop cost more than the maths
    for target_buffer, buffer in zip(target.buffers(), online.buffers(), strict=True):
        target_buffer.copy_(buffer)


def adam(params: Iterable[nn.Parameter], lr: float, weight_decay: float = 0.0) -> torch.optim.Adam:
    """Adam over the given parameters (deduplicated, in order)."""
    unique = list({id(p): p for p in params}.values())
    return torch.optim.Adam(unique, lr=lr, weight_decay=weight_decay)


def optimiser_step(optimiser: torch.optim.Optimizer, loss: Tensor) -> None:
    """zero_grad → backward → (average over processes under torchrun) → step, for one optimiser and its loss."""
    optimiser.zero_grad(set_to_none=True)
    loss.backward()
    average_gradients(optimiser)
    optimiser.step()


def clipped_noise(shape: torch.Size | tuple[int, ...], std: float, clip: float, generator: torch.Generator,
                  device: torch.device | str = "cpu") -> Tensor:
    """epsilon ~ clip(N(0, std), -clip, clip)."""
    noise = torch.randn(shape, generator=generator, device=device) * std
    return noise.clamp(-clip, clip)


def annealed(start: float, end: float, progress: float) -> float:
    """Linear schedule from ``start`` (progress 0) to ``end`` (progress 1)."""
    progress = min(max(progress, 0.0), 1.0)
    return start + (end - start) * progress


def scales_to_normalised_point(scales: Tensor, image_hw: tuple[int, int], input_hw: tuple[int, int]) -> Tensor:
    """Fixation action (B, 2) in [-1, 1] (x right, y up) → point (B, 2) normalised by the input w, h (SPEC §2).

    The point lies in the unpadded part of the input; the clamps keep it differentiable inside the image.
    """
    image_h, image_w = image_hw
    input_h, input_w = input_hw
    sx, sy = scales[:, 0], scales[:, 1]
    if image_h / input_h > image_w / input_w:  # padding left/right
        new_cols = image_w * input_h // image_h
        x = torch.clamp_max(new_cols / 2.0 * (1 + sx), new_cols - 1) + (input_w - new_cols) // 2
        y = torch.clamp_max(input_h / 2.0 * (1 - sy), input_h - 1)
    else:  # padding above/below
        new_rows = image_h * input_w // image_w
        x = torch.clamp_max(input_w / 2.0 * (1 + sx), input_w - 1)
        y = torch.clamp_max(new_rows / 2.0 * (1 - sy), new_rows - 1) + (input_h - new_rows) // 2
    return torch.stack([x / input_w, y / input_h], dim=-1)


def accident_exp_loss(accident_action: Tensor, time_s: Tensor, toa_s: Tensor, is_accident: Tensor,
                      horizon_s: float | None = None, committed_s: Tensor | None = None) -> Tensor:
    """DRIVE's exp_loss: time-weighted binary cross-entropy of the score (a + 1) / 2, averaged over (B,).

        positives: -exp(-max(0, toa - t - 1)) * log(score + 1e-6)
        negatives: -log(1 - score + 1e-6)

    With drivex's horizon H, an accident clip's steps more than H seconds before the accident count as
    negatives (:func:`drivex.rewards.step_labels`), and with ``committed_s`` those before the accident is
    committed (``aux.committed``).
    """
    score = accident_score(accident_action.reshape(-1))
    y = step_labels(time_s, toa_s, is_accident, horizon_s, committed_s).to(score.dtype)
    weight = torch.exp(-torch.clamp(toa_s - time_s - 1.0, min=0.0))
    weight = torch.where(toa_s > 0, weight, torch.ones_like(weight))
    positive = -weight * torch.log(score + 1e-6)
    negative = -torch.log(1.0 - score + 1e-6)
    return (y * positive + (1.0 - y) * negative).mean()


def aux_accident_loss(accident_action: Tensor, batch: Transition, aux: AuxLossConfig) -> Tensor:
    """:func:`accident_exp_loss` of a replay batch with the labels ``aux`` asks for (horizon, committed)."""
    return accident_exp_loss(accident_action, batch.time_s, batch.toa_s, batch.is_accident, aux.horizon_s,
                             batch.committed_s if aux.committed else None)


def fixation_loss(fixation_action: Tensor, next_fixation_xy: Tensor, aux: AuxLossConfig) -> Tensor:
    """Mean over the steps that have a fixation of how far the predicted one is from the true one.

    ``aux.fixation_metric`` ``squared`` (DRIVE): the squared distance of the points normalised by the
    input (w, h); ``distance``: the Euclidean distance in input pixels over the input width.
    0 (still a graph-connected scalar) when no step of the batch has a fixation.
    """
    mask = has_fixation(next_fixation_xy)
    predicted = scales_to_normalised_point(fixation_action, aux.image_hw, aux.input_hw)
    if aux.fixation_metric == "distance":
        input_h, input_w = aux.input_hw
        aspect = torch.tensor([1.0, input_h / input_w], device=predicted.device, dtype=predicted.dtype)
        per_step = ((predicted - next_fixation_xy) * aspect).pow(2).sum(dim=-1).add(1e-8).sqrt()
    else:
        per_step = (predicted - next_fixation_xy).pow(2).sum(dim=-1)
    return (per_step * mask).sum() / mask.sum().clamp(min=1)


def autoencoder_loss(encoder: StateEncoder, decoder: StateDecoder, state: Tensor, latent_lambda: float) -> Tensor:
    """RAE loss MSE(s, dec(z)) + lambda * mean(0.5 * ||z||^2) with z = E(s) (trains encoder and decoder)."""
    latent = encoder(state)
    reconstruction = F.mse_loss(decoder(latent), state)
    return reconstruction + latent_lambda * (0.5 * latent.pow(2).sum(dim=-1)).mean()


class Autoencoder:
    """The RAE's reconstruction step: the critic's encoder and a decoder, each with its own Adam (as DRIVE)."""

    def __init__(self, encoder: StateEncoder, dim_latent: int, dim_state: int, config: AutoencoderConfig,
                 device: torch.device | str = "cpu"):
        self.config = config
        self.encoder = encoder
        self.decoder = StateDecoder(dim_latent, dim_state).to(device)
        self.encoder_optimiser = adam(encoder.parameters(), config.lr)
        self.decoder_optimiser = adam(self.decoder.parameters(), config.lr, config.decoder_weight_decay)

    def update(self, state: Tensor) -> float:
        """One step on MSE(s, dec(E(s))) + lambda * 0.5 ||E(s)||^2; returns the loss."""
        loss = autoencoder_loss(self.encoder, self.decoder, state, self.config.latent_lambda)
        self.encoder_optimiser.zero_grad(set_to_none=True)
        self.decoder_optimiser.zero_grad(set_to_none=True)
        loss.backward()
        average_gradients(self.encoder_optimiser)
        average_gradients(self.decoder_optimiser)
        self.encoder_optimiser.step()
        self.decoder_optimiser.step()
        return loss.item()

    def state_dict(self) -> dict[str, Any]:
        return {"decoder": self.decoder.state_dict(), "encoder_optimiser": self.encoder_optimiser.state_dict(),
                "decoder_optimiser": self.decoder_optimiser.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.decoder.load_state_dict(state["decoder"])
        self.encoder_optimiser.load_state_dict(state["encoder_optimiser"])
        self.decoder_optimiser.load_state_dict(state["decoder_optimiser"])


def seeded_generator(seed: int, device: torch.device | str = "cpu") -> torch.Generator:
    """A torch.Generator on ``device`` seeded with ``seed`` (the learner's own noise source)."""
    generator = torch.Generator(device=device)
    generator.manual_seed(seed)
    return generator


def policy_parameters(policy: nn.Module, tied: bool) -> list[nn.Parameter]:
    """What a policy's optimiser trains: its head only when the encoder is tied, else everything."""
    return policy.head_parameters() if tied else list(policy.parameters())


class NoisyDeterministicActing:
    """Acting shared by the deterministic learners (TD3, SL): tanh(mean) actions plus clipped Gaussian
    exploration noise whose std is annealed linearly from ``explore_noise_std`` to
    ``explore_noise_std_final`` over training.

    Needs ``self.networks`` (an ActorCritic), ``self.config`` (with the three ``explore_noise_*``
    fields), ``self.generator``, ``self.device`` and ``self.progress`` (set by
    :meth:`LearnerBase.set_progress`).
    """

    @property
    def explore_noise_std(self) -> float:
        """sigma_explore at the current training progress."""
        return annealed(self.config.explore_noise_std, self.config.explore_noise_std_final, self.progress)

    @torch.no_grad()
    def act(self, state: Tensor, lstm_state, explore: bool):
        """(B, S) states -> actions (B, 3) in [-1, 1] and the new LSTM state; explore adds clipped noise."""
        self.networks.eval()
        action, new_lstm = self.networks.deterministic(state, lstm_state)
        self.networks.train()
        if explore:
            noise = clipped_noise(action.shape, self.explore_noise_std, self.config.explore_noise_clip,
                                  self.generator, self.device)
            action = (action + noise).clamp(-1.0, 1.0)
        return action, new_lstm


class LearnerBase:
    """What every learner holds, and its exact-resume state.

    The shared networks (DRIVE's tied encoder), one optimiser per policy head ("gradient masking"), the
    RAE step, the learner's own noise generator and its counters. Subclasses add their critic parts
    and list them in :meth:`persistent`; :meth:`state_dict` then saves all of it.
    """

    def __init__(self, config: Any, device: torch.device | str, gaussian: bool, policy_lr: float):
        self.config = config
        self.device = torch.device(device)
        net = config.network
        self.networks = ActorCritic(net, gaussian=gaussian).to(self.device)
        self.detach_latent = net.tie_encoder
        self.accident_optimiser = adam(policy_parameters(self.networks.accident, net.tie_encoder),
                                       policy_lr, config.policy_weight_decay)
        self.fixation_optimiser = adam(policy_parameters(self.networks.fixation, net.tie_encoder),
                                       policy_lr, config.policy_weight_decay)
        self.autoencoder = Autoencoder(self.networks.critic.state_encoder, net.dim_latent, net.dim_state,
                                       config.autoencoder, self.device)
        self.generator = seeded_generator(config.seed, self.device)
        self.num_updates = 0
        self.progress = 0.0

    def persistent(self) -> dict[str, Any]:
        """Name -> part with ``state_dict``/``load_state_dict`` saved for a resume (subclasses extend it)."""
        return {"networks": self.networks, "accident_optimiser": self.accident_optimiser,
                "fixation_optimiser": self.fixation_optimiser, "autoencoder": self.autoencoder}

    def set_progress(self, fraction: float) -> None:
        """Tell the learner how far training is (0 -> 1): TD3 and SL anneal their exploration noise by it,
        SAC only records it (its exploration is the entropy term)."""
        self.progress = float(fraction)

    def step_heads(self, loss_accident: Tensor, loss_fixation: Tensor) -> None:
        """One step of each head's optimiser. The two losses reach disjoint parameters, so one backward
        of their sum gives each head only its own gradient."""
        self.accident_optimiser.zero_grad(set_to_none=True)
        self.fixation_optimiser.zero_grad(set_to_none=True)
        (loss_accident + loss_fixation).backward()
        average_gradients(self.accident_optimiser)
        average_gradients(self.fixation_optimiser)
        self.accident_optimiser.step()
        self.fixation_optimiser.step()

    def state_dict(self) -> dict[str, Any]:
        """Everything needed for an exact resume: the persistent parts, counters and RNG."""
        state = {name: part.state_dict() for name, part in self.persistent().items()}
        state.update(num_updates=self.num_updates, progress=self.progress, generator=self.generator.get_state())
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        for name, part in self.persistent().items():
            part.load_state_dict(state[name])
        self.num_updates = int(state["num_updates"])
        self.progress = float(state["progress"])
        self.generator.set_state(state["generator"])
