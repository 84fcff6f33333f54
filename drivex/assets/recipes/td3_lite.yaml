# TD3 on the lite saliency model: drivex's CPU default (thesis setting, lite observation model).
# drivex train --config train/td3_lite.yaml --data BENCH --out runs/td3_lite
learner: td3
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
  phase_jitter: true   # each epoch plays every clip from a random phase of the 5-frame interval: up to 5x the
                       # distinct episodes; TD3's head overfits less (fresh seeds: AP +0.03 to +0.08 on 60 clips)
td3:
  critic_lr: 3.0e-4
  actor_lr: 3.0e-4     # thesis 3e-5; the short CPU budget needs a faster actor (as SL's 3e-4)
  policy_weight_decay: 1.0e-3  # Adam weight decay on both heads (thesis 0): TD3's accident head overfits without it
  actor_q_normalise: false # the thesis' -Q1 (true: -Q1 / mean|Q1|, TD3+BC, the previous default)
  explore_noise_std: 0.2   # constant exploration noise (previous default 0.1 annealed to 0). Fresh seeds 7 / 8,
  explore_noise_std_final: 0.2  # three training seeds, 6 epochs: drive AP 0.80 / 0.83 -> 0.86 / 0.848, mTTA
  explore_noise_clip: 0.3       # 0.88 / 0.77 -> 0.96 / 0.76 s (docs/experiments.md, "Regularising TD3's heads")
  target_noise_std: 0.2
  target_noise_clip: 0.5
  aux:
    horizon_s: 1.5     # drivex's anticipation horizon for the supervised score loss: an accident clip's steps more
                       # than 1.5 s before it are trained as a normal clip's (null: DRIVE's exp_loss). Fresh seeds
                       # 7 / 8, three training seeds: drive AP 0.76 / 0.76 -> 0.80 / 0.83, mTTA@0.5 0.88 / 0.77 s
