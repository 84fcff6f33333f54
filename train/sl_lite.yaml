# Supervised-only baseline (DRIVE's pure_sl): the same networks trained on the auxiliary losses only.
# drivex train --config train/sl_lite.yaml --data BENCH --out runs/sl_lite
learner: sl
seed: 0
state: drivex         # DRIVE's pooled state plus where the saliency is, optical-flow motion and the gaze (drive: DRIVE's own)
flow: frame           # optical flow over the whole letterboxed frame (picture: inside the bars only, a measured variant)
saliency:
  model: lite          # 240x320 input, ~0.6 GFLOPs per frame
  weights: null        # null: first train G on the dataset's attention maps
  pretrain_epochs: 4
  pretrain_loss: kld+cc
env:
  batch_size: 5        # clips per batch of episodes (DRIVE: 5)
  interval: 5          # 30 fps -> 6 steps per second (DRIVE)
  fusion: dynamic      # DAF: top-down weight min(0.5, previous score)
  cache: memory
reward:
  lambda_fn: 1.0       # thesis false-negative penalty (0 reproduces DRIVE)
  lambda_fp: 0.0
  negative_weight: one # correct negatives earn 1 per step; DRIVE's 0 ("drive") leaves false alarms unpunished
                       # by the RL reward, and on the synthetic benchmark TD3 then alarms on every clip
replay:
  batch_size: 64
  updates_per_step: 4
train:
  epochs: 12
sl:
  lr: 3.0e-4
