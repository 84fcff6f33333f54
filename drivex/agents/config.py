"""Frozen hyperparameter dataclasses of the networks, the auxiliary losses, the replay and each learner.

Defaults are DRIVE's (``sac_ae_mlnet.yml``) for the shared parts and SAC, and the thesis' for TD3.
Configs are never mutated; use :func:`dataclasses.replace` to derive a variant.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from drivex.rewards import check_horizon

#: What the fixation loss may average (:attr:`AuxLossConfig.fixation_metric`).
FIXATION_METRICS = ("squared", "distance")


@dataclass(frozen=True)
class NetworkConfig:
    """Sizes of the RAE, the two policies and the twin critic (SPEC §6)."""

    dim_state: int = 128
    """Size of the state s_t: 64 GMP + 64 GAP channels."""
    dim_latent: int = 64
    """Size of the RAE latent z_t."""
    hidden: int = 64
    """Width of the policies' and critics' hidden layers and of the accident LSTMCell."""
    encoder_batch_norm: bool = False
    """Thesis variant: BatchNorm1d after the encoder's first two linear layers."""
    tie_encoder: bool = True
    """Share the encoder's linear layers between the critic and both policies (as DRIVE)."""

    @property
    def dim_action(self) -> int:
        """Joint action [accident, fx, fy]."""
        return 3


@dataclass(frozen=True)
class AuxLossConfig:
    """DRIVE's supervised losses added to each policy's loss, and the geometry they need."""

    beta_accident: float = 1.0
    """Weight of the accident exp_loss in the accident policy's loss."""
    beta_fixation: float = 10.0
    """Weight of the fixation loss in the fixation policy's loss."""
    fixation_metric: str = "squared"
    """What the fixation loss averages: ``squared``, DRIVE's squared distance of the points normalised by
    the input's width and height; or drivex's ``distance``, the Euclidean distance in input pixels over the
    input width, the quantity the ``drive`` protocol's fixation distance averages. A squared loss is
    minimised by the mean of the gaze points a state is followed by, a distance by their (geometric)
    median, which is nearer to most of them when the gaze jumps between far-apart targets."""
    horizon_s: float | None = None
    """drivex's anticipation horizon H for the accident loss: an accident clip's steps more than H seconds
    before the accident are trained as a normal clip's (target 0, weight 1). None: DRIVE's exp_loss, which
    asks for a high score at every step of an accident clip, weighted exp(-max(0, toa - t - 1))."""
    committed: bool = False
    """drivex's committed labels: an accident clip's steps before the accident is committed (the synthetic
    annotation's ``distinct_frame``, where an accident and its near-miss twin stop moving alike) are
    trained as a normal clip's, as the near miss's same steps are. Clips without that annotation keep
    their labels. False: every step within the horizon is an accident step."""
    image_hw: tuple[int, int] = (330, 792)
    """Height, width of the source video frames (only their aspect ratio matters for the padding)."""
    input_hw: tuple[int, int] = (480, 640)
    """Height, width of the model input that fixation points are normalised by."""

    def __post_init__(self) -> None:
        check_horizon(self.horizon_s)
        if self.fixation_metric not in FIXATION_METRICS:
            raise ValueError(f"aux.fixation_metric must be one of {', '.join(FIXATION_METRICS)}, "
                             f"not {self.fixation_metric!r}")


@dataclass(frozen=True)
class AutoencoderConfig:
    """The RAE's reconstruction step (run at every update)."""

    lr: float = 3e-4
    """Learning rate of the encoder (reconstruction optimiser) and the decoder."""
    decoder_weight_decay: float = 1e-5
    """Adam weight decay of the decoder."""
    latent_lambda: float = 1e-4
    """lambda in MSE(s, dec(z)) + lambda * 0.5 * ||z||^2."""


@dataclass(frozen=True)
class ReplayConfig:
    """Replay buffer and update schedule (used by the trainer)."""

    capacity: int = 1_000_000
    """Transitions kept; the oldest are overwritten."""
    states_fp16: bool = False
    """Store state and next_state as float16 (halves the largest fields)."""
    batch_size: int = 64
    """Transitions per update."""
    updates_per_step: int = 4
    """Learner updates per environment step."""


@dataclass(frozen=True)
class TD3Config:
    """TD3 with DRIVE's multi-task heads (thesis §4.6)."""

    network: NetworkConfig = field(default_factory=NetworkConfig)
    """Network sizes."""
    aux: AuxLossConfig = field(default_factory=AuxLossConfig)
    """Auxiliary supervised losses."""
    autoencoder: AutoencoderConfig = field(default_factory=AutoencoderConfig)
    """RAE reconstruction step."""
    gamma: float = 0.99
    """Discount factor."""
    tau: float = 0.005
    """Polyak coefficient of the actor and critic targets."""
    critic_lr: float = 3e-4
    """Adam learning rate of the twin critic (and the encoder through it)."""
    actor_lr: float = 3e-5
    """Adam learning rate of each policy head."""
    policy_weight_decay: float = 0.0
    """Adam weight decay of each policy head."""
    policy_delay: int = 2
    """K: the actors and all targets are updated every K-th update."""
    actor_q_weight: float = 1.0
    """Weight of the RL term -Q1 in each policy's loss (1: the thesis)."""
    actor_q_normalise: bool = False
    """Divide the RL term by the batch's mean |Q1| (detached), as TD3+BC (Fujimoto & Gu, 2021) does, so
    the RL term and the auxiliary losses keep a fixed ratio whatever the scale of the returns (off: the
    thesis, where returns of ~10-20 let -Q1 drown the supervised losses)."""
    explore_noise_std: float = 0.1
    """sigma_explore at the start of training."""
    explore_noise_std_final: float = 0.0
    """sigma_explore at the end of training; linearly annealed by ``set_progress``."""
    explore_noise_clip: float = 0.3
    """c of the exploration noise clip(N(0, sigma_explore), -c, c)."""
    target_noise_std: float = 0.2
    """sigma_target of the target policy smoothing."""
    target_noise_clip: float = 0.5
    """c of the target policy smoothing clip(N(0, sigma_target), -c, c)."""
    seed: int = 0
    """Seed of the learner's noise generator."""


@dataclass(frozen=True)
class SACConfig:
    """DRIVE's SAC with automatic entropy tuning."""

    network: NetworkConfig = field(default_factory=NetworkConfig)
    """Network sizes."""
    aux: AuxLossConfig = field(default_factory=AuxLossConfig)
    """Auxiliary supervised losses."""
    autoencoder: AutoencoderConfig = field(default_factory=AutoencoderConfig)
    """RAE reconstruction step."""
    gamma: float = 0.99
    """Discount factor."""
    tau: float = 0.005
    """Polyak coefficient of the critic target."""
    lr: float = 3e-4
    """Adam learning rate of the critic and of each policy head."""
    lr_alpha: float = 5e-5
    """Adam learning rate of log(alpha)."""
    policy_weight_decay: float = 1e-5
    """Adam weight decay of each policy head."""
    actor_update_interval: int = 2
    """The policies and alpha are updated every this many updates."""
    target_update_interval: int = 1
    """The critic target is Polyak-updated every this many updates."""
    target_entropy: float = -3.0
    """Target entropy: -dim(A)."""
    alpha_min: float = 1e-4
    """Lower clamp of alpha = exp(log_alpha)."""
    initial_log_alpha: float = 0.0
    """log(alpha) at the start (alpha = 1 as DRIVE)."""
    seed: int = 0
    """Seed of the learner's noise generator."""


@dataclass(frozen=True)
class SLConfig:
    """DRIVE's ``pure_sl`` baseline: the same networks trained on the auxiliary losses only."""

    network: NetworkConfig = field(default_factory=NetworkConfig)
    """Network sizes."""
    aux: AuxLossConfig = field(default_factory=AuxLossConfig)
    """Auxiliary supervised losses."""
    autoencoder: AutoencoderConfig = field(default_factory=AutoencoderConfig)
    """RAE reconstruction step."""
    lr: float = 3e-4
    """Adam learning rate of each policy head."""
    policy_weight_decay: float = 1e-5
    """Adam weight decay of each policy head."""
    explore_noise_std: float = 0.1
    """Std of the clipped Gaussian noise added to the actions while collecting data."""
    explore_noise_std_final: float = 0.0
    """Final noise std, linearly annealed by ``set_progress``."""
    explore_noise_clip: float = 0.3
    """Clip of the exploration noise."""
    seed: int = 0
    """Seed of the learner's noise generator."""
