# DRIVE's published setting (sac_ae_mlnet.yml): SAC on MLNet (VGG-16) at 480x640, 5 clips per batch,
# every 5th frame. GPU-sized: an MLNet forward costs ~250 GFLOPs per frame.
# drivex train --config train/sac_mlnet.yaml --data DADA --out runs/sac_mlnet --set saliency.weights=mlnet_25.pth
learner: sac
seed: 123
saliency:
  model: mlnet
  input_shape: [480, 640]
  weights: null          # DRIVE's mlnet_25.pth, or null to train MLNet on the attention maps first
  pretrain_epochs: 25
  pretrain_batch_size: 4
env:
  batch_size: 5
  interval: 5
  fusion: dynamic
  margin: 0.5
  rho: 0.97
  cache: disk
reward:
  lambda_fn: 0.0         # DRIVE has no false-negative penalty
  lambda_fp: 0.0
replay:
  capacity: 1000000
  batch_size: 64
  updates_per_step: 4
train:
  epochs: 50
  device: cuda
sac:
  gamma: 0.99
  tau: 0.005
  lr: 3.0e-4
  lr_alpha: 5.0e-5
  policy_weight_decay: 1.0e-5
  actor_update_interval: 2
  target_update_interval: 1
  target_entropy: -3.0
  alpha_min: 1.0e-4
