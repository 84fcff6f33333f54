learner: td3
seed: 0
state: drivex
flow: frame
saliency:
  model: lite
  input_shape: null
  weights: null
  pretrain_epochs: 4
  pretrain_batch_size: 8
  pretrain_lr: 0.001
  pretrain_loss: kld+cc
  pretrain_interval: 10
  pretrain_augment: false
env:
  batch_size: 5
  interval: 5
  fusion: dynamic
  rho: 0.97
  margin: 0.5
  cache: memory
  cache_gb: 4.0
reward:
  score_threshold: 0.5
  negative_weight: one
  lambda_fn: 1.0
  lambda_fp: 0.0
  fixation_eta: 10.0
  use_fixation_reward: true
  horizon_s: null
replay:
  capacity: 1000000
  states_fp16: false
  batch_size: 64
  updates_per_step: 4
train:
  epochs: 12
  val_split: validation
  select: ap
  keep_epochs: false
  phase_jitter: true
  val_every: 1
  max_train_clips: null
  max_val_clips: null
  threads: null
  device: cpu
  precision: fp32
  log_rerun: true
td3:
  network:
    dim_state: 128
    dim_latent: 64
    hidden: 64
    encoder_batch_norm: false
    tie_encoder: true
  aux:
    beta_accident: 1.0
    beta_fixation: 10.0
    fixation_metric: squared
    horizon_s: 1.5
    image_hw:
    - 330
    - 792
    input_hw:
    - 480
    - 640
  autoencoder:
    lr: 0.0003
    decoder_weight_decay: 1.0e-05
    latent_lambda: 0.0001
  gamma: 0.99
  tau: 0.005
  critic_lr: 0.0003
  actor_lr: 0.0003
  policy_weight_decay: 0.001
  policy_delay: 2
  actor_q_weight: 1.0
  actor_q_normalise: false
  explore_noise_std: 0.2
  explore_noise_std_final: 0.2
  explore_noise_clip: 0.3
  target_noise_std: 0.2
  target_noise_clip: 0.5
  seed: 0
sac:
  network:
    dim_state: 128
    dim_latent: 64
    hidden: 64
    encoder_batch_norm: false
    tie_encoder: true
  aux:
    beta_accident: 1.0
    beta_fixation: 10.0
    fixation_metric: squared
    horizon_s: null
    image_hw:
    - 330
    - 792
    input_hw:
    - 480
    - 640
  autoencoder:
    lr: 0.0003
    decoder_weight_decay: 1.0e-05
    latent_lambda: 0.0001
  gamma: 0.99
  tau: 0.005
  lr: 0.0003
  lr_alpha: 5.0e-05
  policy_weight_decay: 1.0e-05
  actor_update_interval: 2
  target_update_interval: 1
  target_entropy: -3.0
  alpha_min: 0.0001
  initial_log_alpha: 0.0
  seed: 0
sl:
  network:
    dim_state: 128
    dim_latent: 64
    hidden: 64
    encoder_batch_norm: false
    tie_encoder: true
  aux:
    beta_accident: 1.0
    beta_fixation: 10.0
    fixation_metric: squared
    horizon_s: null
    image_hw:
    - 330
    - 792
    input_hw:
    - 480
    - 640
  autoencoder:
    lr: 0.0003
    decoder_weight_decay: 1.0e-05
    latent_lambda: 0.0001
  lr: 0.0003
  policy_weight_decay: 1.0e-05
  explore_noise_std: 0.1
  explore_noise_std_final: 0.0
  explore_noise_clip: 0.3
  seed: 0
