"""The agent's networks (SPEC §6): RAE encoder/decoder, accident and fixation policies, twin critic.

Parameter names follow DRIVE's ``RLlib/SAC/agents.py`` so that DRIVE's released policy checkpoints
(``policy_acc_model``, ``policy_fix_model``) load unchanged:

    state_encoder.encoder.{0,2,4}.*  state_encoder.ln.*  linear1.*  linear2.*  [lstm_cell.*]
    mean_linear.*  [log_std_linear.*  (Gaussian heads only)]

Forward of a policy: z = tanh(LN(encoder(s))) → ReLU(linear1) → ReLU(linear2) → [LSTMCell, take h]
→ mean_linear (and log_std_linear). A deterministic (TD3) head acts with tanh(mean); a Gaussian (SAC)
head samples u ~ N(mean, exp(log_std)) and acts with tanh(u), and evaluates with tanh(mean).

Shapes: B = batch of clips (or of transitions), S = 128 state, Z = 64 latent, H = 64 hidden.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from drivex.agents.config import NetworkConfig

LOG_STD_MIN = -20.0
LOG_STD_MAX = 2.0
TANH_EPS = 1e-6  # keeps log(1 - tanh(u)^2) finite at the action bounds (DRIVE's epsilon)


class LSTMState(NamedTuple):
    """The accident policy's LSTMCell state, each (B, H)."""

    h: Tensor
    c: Tensor


def zero_lstm_state(batch: int, hidden: int = 64, device: torch.device | str = "cpu") -> LSTMState:
    """A fresh (B, H) zero state, as at the start of an episode."""
    return LSTMState(torch.zeros(batch, hidden, device=device), torch.zeros(batch, hidden, device=device))


def reset_lstm_rows(state: LSTMState, done: Tensor) -> LSTMState:
    """Zero the rows of ``state`` whose episode has ended (``done`` (B,) bool or 0/1), keep the others."""
    keep = (~done.bool()).to(state.h.dtype).unsqueeze(-1)
    return LSTMState(state.h * keep, state.c * keep)


def accident_score(accident_action: Tensor) -> Tensor:
    """The accident action a in [-1, 1] → score (a + 1) / 2 in [0, 1]; same shape."""
    return 0.5 * (accident_action + 1.0)


def _init_weights(module: nn.Module) -> None:
    # DRIVE's init: Xavier-uniform linear weights with zero bias, orthogonal LSTM matrices, N(0,1) LSTM biases
    if isinstance(module, nn.Linear):
        nn.init.xavier_uniform_(module.weight, gain=1.0)
        nn.init.zeros_(module.bias)
    elif isinstance(module, nn.LSTMCell):
        for param in module.parameters():
            if param.dim() >= 2:
                nn.init.orthogonal_(param)
            else:
                nn.init.normal_(param)


def make_encoder_layers(dim_state: int, dim_latent: int, batch_norm: bool = False) -> nn.Sequential:
    """The encoder's linear stack S → Z → Z → Z with ReLU between (optionally BatchNorm before each ReLU).

    Without batch norm the indices are DRIVE's: ``0``, ``2``, ``4`` are the linear layers.
    """
    layers: list[nn.Module] = []
    width = dim_state
    for i in range(3):
        layers.append(nn.Linear(width, dim_latent))
        width = dim_latent
        if i < 2:
            if batch_norm:
                layers.append(nn.BatchNorm1d(dim_latent))
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


class StateEncoder(nn.Module):
    """RAE encoder E: s (B, S) → z = tanh(LayerNorm(encoder(s))) (B, Z).

    ``encoder`` may be shared with other StateEncoders (see :meth:`share_layers_of`); ``ln`` is
    always this module's own.
    """

    def __init__(self, dim_state: int = 128, dim_latent: int = 64, batch_norm: bool = False):
        super().__init__()
        self.encoder = make_encoder_layers(dim_state, dim_latent, batch_norm)
        self.ln = nn.LayerNorm(dim_latent)
        self.apply(_init_weights)

    def forward(self, state: Tensor, detach: bool = False) -> Tensor:
        h = self.encoder(state)
        if detach:  # the policies see a detached latent: their losses do not train the shared layers
            h = h.detach()
        return torch.tanh(self.ln(h))

    def share_layers_of(self, source: StateEncoder) -> None:
        """Use ``source``'s linear (and batch-norm) layers from now on; keep this module's LayerNorm."""
        self.encoder = source.encoder


class StateDecoder(nn.Module):
    """RAE decoder: z (B, Z) → reconstructed state (B, S), Z → Z → Z → S with ReLU between."""

    def __init__(self, dim_latent: int = 64, dim_state: int = 128):
        super().__init__()
        self.decoder = nn.Sequential(nn.Linear(dim_latent, dim_latent), nn.ReLU(),
                                     nn.Linear(dim_latent, dim_latent), nn.ReLU(),
                                     nn.Linear(dim_latent, dim_state))
        self.apply(_init_weights)

    def forward(self, latent: Tensor) -> Tensor:
        return self.decoder(latent)


class HeadOutput(NamedTuple):
    """Pre-squash outputs of a policy head, each (B, A); ``log_std`` is None for deterministic heads."""

    mean: Tensor
    log_std: Tensor | None


class _PolicyBase(nn.Module):
    """Shared parts of both policies: encoder, two ReLU layers, mean (and log-std) heads."""

    def __init__(self, config: NetworkConfig, gaussian: bool):
        super().__init__()
        self.gaussian = gaussian
        self.state_encoder = StateEncoder(config.dim_state, config.dim_latent, config.encoder_batch_norm)
        self.linear1 = nn.Linear(config.dim_latent, config.hidden)
        self.linear2 = nn.Linear(config.hidden, config.hidden)

    def _heads(self, config: NetworkConfig, dim_action: int) -> None:
        self.mean_linear = nn.Linear(config.hidden, dim_action)
        if self.gaussian:
            self.log_std_linear = nn.Linear(config.hidden, dim_action)

    def _trunk(self, state: Tensor, detach_encoder: bool) -> Tensor:
        x = self.state_encoder(state, detach=detach_encoder)
        return F.relu(self.linear2(F.relu(self.linear1(x))))

    def _head(self, x: Tensor) -> HeadOutput:
        mean = self.mean_linear(x)
        if not self.gaussian:
            return HeadOutput(mean, None)
        log_std = torch.clamp(self.log_std_linear(x), LOG_STD_MIN, LOG_STD_MAX)
        return HeadOutput(mean, log_std)

    def head_parameters(self) -> list[nn.Parameter]:
        """This policy's own parameters: everything but the (possibly shared) encoder linear layers."""
        shared = {id(p) for p in self.state_encoder.encoder.parameters()}
        return [p for p in self.parameters() if id(p) not in shared]


class AccidentPolicy(_PolicyBase):
    """phi_A: s (B, S), LSTM state (B, H) → head (B, 1) and the new LSTM state."""

    def __init__(self, config: NetworkConfig | None = None, gaussian: bool = False):
        config = NetworkConfig() if config is None else config
        super().__init__(config, gaussian)
        self.lstm_cell = nn.LSTMCell(config.hidden, config.hidden)
        self._heads(config, 1)
        self.apply(_init_weights)

    def forward(self, state: Tensor, lstm_state: LSTMState,
                detach_encoder: bool = False) -> tuple[HeadOutput, LSTMState]:
        x = self._trunk(state, detach_encoder)
        h, c = self.lstm_cell(x, (lstm_state.h, lstm_state.c))
        return self._head(h), LSTMState(h, c)


class FixationPolicy(_PolicyBase):
    """phi_F: s (B, S) → head (B, 2) (fixation scales, x right and y up, before tanh)."""

    def __init__(self, config: NetworkConfig | None = None, gaussian: bool = False):
        config = NetworkConfig() if config is None else config
        super().__init__(config, gaussian)
        self._heads(config, 2)
        self.apply(_init_weights)

    def forward(self, state: Tensor, detach_encoder: bool = False) -> HeadOutput:
        return self._head(self._trunk(state, detach_encoder))


class TwinCritic(nn.Module):
    """Q1, Q2: (E(s) ⊕ a) (B, Z + 3) → Z → H → 1 each, with the critic's own StateEncoder."""

    def __init__(self, config: NetworkConfig | None = None):
        super().__init__()
        config = NetworkConfig() if config is None else config
        self.state_encoder = StateEncoder(config.dim_state, config.dim_latent, config.encoder_batch_norm)
        width = config.dim_latent + config.dim_action
        self.q1 = nn.Sequential(nn.Linear(width, config.hidden), nn.ReLU(),
                                nn.Linear(config.hidden, config.hidden), nn.ReLU(), nn.Linear(config.hidden, 1))
        self.q2 = nn.Sequential(nn.Linear(width, config.hidden), nn.ReLU(),
                                nn.Linear(config.hidden, config.hidden), nn.ReLU(), nn.Linear(config.hidden, 1))
        self.apply(_init_weights)

    def forward(self, state: Tensor, action: Tensor, detach_encoder: bool = False) -> tuple[Tensor, Tensor]:
        """(B, S), (B, 3) → Q1 (B,), Q2 (B,)."""
        x = torch.cat([self.state_encoder(state, detach=detach_encoder), action], dim=-1)
        return self.q1(x).squeeze(-1), self.q2(x).squeeze(-1)

    def q1_pair(self, state: Tensor, action_a: Tensor, action_b: Tensor,
                detach_encoder: bool = True) -> tuple[Tensor, Tensor]:
        """Q1(s, a) and Q1(s, b), (B,) each: the state encoded once and one Q1 pass over both (2B) rows.

        What TD3's two policy heads each maximise; it costs one encoder and one Q1 pass instead of two
        full twin-critic calls.
        """
        z = self.state_encoder(state, detach=detach_encoder)
        q = self.q1(torch.cat([torch.cat([z, action_a], dim=-1), torch.cat([z, action_b], dim=-1)])).squeeze(-1)
        return q[: state.shape[0]], q[state.shape[0]:]


class SquashedSample(NamedTuple):
    """A tanh-squashed Gaussian sample: ``action`` (B, A) in (-1, 1), ``log_prob`` (B,)."""

    action: Tensor
    log_prob: Tensor


def deterministic_action(head: HeadOutput) -> Tensor:
    """The evaluation / TD3 action tanh(mean), (B, A)."""
    return torch.tanh(head.mean)


def sample_squashed_gaussian(head: HeadOutput, generator: torch.Generator | None = None) -> SquashedSample:
    """u = mean + std * eps, a = tanh(u); log pi(a) = sum_i [log N(u_i) - log(1 - a_i^2 + eps)]."""
    assert head.log_std is not None, "a deterministic head has no distribution"
    std = head.log_std.exp()
    noise = torch.randn(head.mean.shape, generator=generator, device=head.mean.device, dtype=head.mean.dtype)
    u = head.mean + std * noise
    action = torch.tanh(u)
    log_normal = -0.5 * noise.pow(2) - head.log_std - 0.5 * math.log(2 * math.pi)
    log_prob = (log_normal - torch.log(1 - action.pow(2) + TANH_EPS)).sum(dim=-1)
    return SquashedSample(action, log_prob)


class ActorCritic(nn.Module):
    """The accident policy, the fixation policy and the twin critic, with DRIVE's tied encoder.

    With ``config.tie_encoder`` the policies use the critic's encoder linear layers (one set of
    weights); each keeps its own LayerNorm. The critic loss and the reconstruction loss train the
    shared layers; the policies call them with ``detach_encoder=True``.
    """

    def __init__(self, config: NetworkConfig | None = None, gaussian: bool = False):
        super().__init__()
        config = NetworkConfig() if config is None else config
        self.config = config
        self.critic = TwinCritic(config)
        self.accident = AccidentPolicy(config, gaussian)
        self.fixation = FixationPolicy(config, gaussian)
        if config.tie_encoder:
            self.accident.state_encoder.share_layers_of(self.critic.state_encoder)
            self.fixation.state_encoder.share_layers_of(self.critic.state_encoder)

    def heads(self, state: Tensor, lstm_state: LSTMState,
              detach_encoder: bool = True) -> tuple[HeadOutput, HeadOutput, LSTMState]:
        """Both policies' head outputs for (B, S) states: accident (B, 1), fixation (B, 2), new LSTM state."""
        accident, new_lstm = self.accident(state, lstm_state, detach_encoder)
        return accident, self.fixation(state, detach_encoder), new_lstm

    def deterministic(self, state: Tensor, lstm_state: LSTMState,
                      detach_encoder: bool = True) -> tuple[Tensor, LSTMState]:
        """Joint deterministic action [accident, fx, fy] = tanh(mean) (B, 3) and the new LSTM state."""
        accident, fixation, new_lstm = self.heads(state, lstm_state, detach_encoder)
        return torch.cat([deterministic_action(accident), deterministic_action(fixation)], dim=-1), new_lstm
