# TD3 on the RL-ready ids, in rl-zoo3's own format (keys: env ids). Loadable unchanged:
#   python -m rl_zoo3.train --algo td3 --env ArmRod-ReachPoint-v0 --gym-packages arm_env \
#     -conf train/hyperparams/td3.yml
# and by `arm-rod grid` (train/grid.py). Why each setting: docs/rl_baselines.md.
ArmRod-ReachPoint-v0: &td3
  n_timesteps: !!float 1e6
  policy: MlpPolicy
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0}
  learning_starts: 1000
  buffer_size: 300000
  batch_size: 256
  gamma: 0.99
  learning_rate: !!float 1e-3
  train_freq: 8           # 2 gradient steps every 8 env steps (results/rl_throughput.md)
  gradient_steps: 2
  noise_type: normal      # Gaussian action noise, std 0.1 of the [-1, 1] action
  noise_std: 0.1
  policy_kwargs:
    net_arch: [256, 256]
ArmRod-ReachState-v0: *td3
ArmRod-ReachSpeed-v0: *td3
ArmRod-Obstacle-v1: *td3
ArmRod-Obstacle-v0: *td3  # retired id (suite v2 placement)
ArmRod-ObstacleLess-v1: *td3
ArmRod-ObstacleLess-v0: *td3  # retired id (suite v2 placement)
