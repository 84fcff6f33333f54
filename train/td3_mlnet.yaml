# The thesis' setting: TD3 with the false-negative penalty on DRIVE's MLNet observation model at 480x640.
# drivex train --config train/td3_mlnet.yaml --data DADA --out runs/td3_mlnet --set saliency.weights=mlnet_25.pth
learner: td3
seed: 123
saliency:
  model: mlnet
  input_shape: [480, 640]
  weights: null
  pretrain_epochs: 25
  pretrain_batch_size: 4
env:
  batch_size: 5
  interval: 5
  fusion: dynamic
  margin: 0.5
  cache: disk
reward:
  lambda_fn: 1.0
  lambda_fp: 0.0
replay:
  capacity: 1000000
  batch_size: 64
  updates_per_step: 4
train:
  epochs: 50
  device: cuda
td3:
  network:
    encoder_batch_norm: true   # thesis: batch norm in the RAE encoder
  critic_lr: 3.0e-4
  actor_lr: 3.0e-5
  explore_noise_std: 0.1
  explore_noise_clip: 0.3
  target_noise_std: 0.2
  target_noise_clip: 0.5
