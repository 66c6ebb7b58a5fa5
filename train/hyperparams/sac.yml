# SAC on the RL-ready ids, in rl-zoo3's own format (keys: env ids). Loadable unchanged:
#   python -m rl_zoo3.train --algo sac --env ArmRod-ReachPoint-v0 --gym-packages arm_env \
#     -conf train/hyperparams/sac.yml
# and by `arm-rod grid` (train/grid.py). Why each setting: docs/rl_baselines.md.
ArmRod-ReachPoint-v0: &sac
  n_timesteps: !!float 1e6
  policy: MlpPolicy
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0}
  learning_starts: 1000   # 10 episodes of random actions first
  buffer_size: 300000
  batch_size: 256
  gamma: 0.99
  tau: 0.02
  learning_rate: !!float 7.3e-4
  train_freq: 8           # 2 gradient steps every 8 env steps: 3.4x the steps/s of 8/8
  gradient_steps: 2       #   on 2 shared cores (results/rl_throughput.md)
  ent_coef: auto
  use_sde: true           # gSDE: smooth, state-dependent exploration for a torque rate
  policy_kwargs:
    log_std_init: -3.0
    net_arch: [256, 256]
ArmRod-ReachState-v0: *sac
ArmRod-ReachSpeed-v0: *sac
ArmRod-Obstacle-v1: *sac
ArmRod-Obstacle-v0: *sac  # retired id (suite v2 placement)
ArmRod-ObstacleLess-v1: *sac
ArmRod-ObstacleLess-v0: *sac  # retired id (suite v2 placement)
