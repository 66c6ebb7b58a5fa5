# TQC (sb3-contrib) on the RL-ready ids, in rl-zoo3's own format (keys: env ids). Loadable
# unchanged:
#   python -m rl_zoo3.train --algo tqc --env ArmRod-ReachPoint-v0 --gym-packages arm_env \
#     -conf train/hyperparams/tqc.yml
# and by `arm-rod grid` (train/grid.py). Why each setting: docs/rl_baselines.md.
ArmRod-ReachPoint-v0: &tqc
  n_timesteps: !!float 1e6
  policy: MlpPolicy
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0}
  learning_starts: 1000
  buffer_size: 300000
  batch_size: 256
  gamma: 0.99
  tau: 0.02
  learning_rate: !!float 7.3e-4
  train_freq: 8           # 2 gradient steps every 8 env steps (results/rl_throughput.md)
  gradient_steps: 2
  ent_coef: auto
  top_quantiles_to_drop_per_net: 2
  use_sde: true
  policy_kwargs:
    log_std_init: -3.0
    net_arch: [256, 256]
ArmRod-ReachState-v0: *tqc
ArmRod-ReachSpeed-v0: *tqc
ArmRod-Obstacle-v1: *tqc
ArmRod-Obstacle-v0: *tqc  # retired id (suite v2 placement)
ArmRod-ObstacleLess-v1: *tqc
ArmRod-ObstacleLess-v0: *tqc  # retired id (suite v2 placement)
