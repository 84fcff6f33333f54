# DRIVE's SAC on the lite saliency model (for comparison with td3_lite on the same budget).
# drivex train --config train/sac_lite.yaml --data BENCH --out runs/sac_lite
learner: sac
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
  phase_jitter: true   # each epoch plays every clip from a random phase of the 5-frame interval (fresh seeds,
                       # three training seeds: drive AP +0.01 to +0.03)
sac:
  lr: 3.0e-4
  lr_alpha: 5.0e-5
  initial_log_alpha: -2.3  # alpha 0.1 at the start (DRIVE: 1). At lr_alpha 5e-5 alpha moves slowly: from 1 it
                           # only reaches 0.56 in this budget, the entropy bonus dominates and the critic loss
                           # climbs to about 130 (test AP 0.20); from 0.1 it stays near 20 (test AP 0.54)
  policy_weight_decay: 1.0e-5
  target_entropy: -3.0
  alpha_min: 1.0e-4
  aux:
    horizon_s: 1.5         # drivex's anticipation horizon for the supervised score loss: an accident clip's steps
                           # more than 1.5 s before it are trained as a normal clip's (null: DRIVE's exp_loss).
                           # Fresh seeds 7 / 8, three training seeds: drive AP 0.80 / 0.87 -> 0.87 / 0.87 with
                           # mTTA@0.5 0.50 / 0.53 s (1.0 s: AP 0.84 / 0.88 but mTTA 0.25 / 0.37 s)
