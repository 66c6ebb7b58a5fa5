# SB3 PPO hyperparameters for ArmHoldingRod-v0, in the style of rl-baselines3-zoo
# (hyperparams/ppo.yml): one entry per task variant; `quick` overrides any entry for a
# seconds-long smoke run (`--quick`). Keys that are not PPO arguments:
#   n_envs, n_timesteps, normalize (VecNormalize kwargs or false), env_kwargs (gym.make),
#   eval_freq / n_eval_episodes (EvalCallback, in total timesteps), checkpoint_freq.
# Control step: RL acts every dt = 1e-2 s (N = 100 steps per 1 s movement, env_kwargs.dt);
# the cost (3.5) is discretized at that dt, so returns stay comparable as -J. The
# leaderboard evaluates the policy on the dt = 1e-3 suite, holding each action 10 steps.
# Actions are rescaled to [-1, 1] (gymnasium RescaleAction) from +-action_bound N m/s.
# This file drives `arm-rod ppo` and the leaderboard's ppo row on ArmHoldingRod-v0; the
# RL-ready ids' settings for every learner, in rl-zoo3's own format (loadable by
# `python -m rl_zoo3.train`), are train/hyperparams/<algo>.yml (`arm-rod grid`,
# docs/rl_baselines.md).
default: &default
  n_envs: 8
  n_timesteps: !!float 3e5
  policy: MlpPolicy
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0}
  n_steps: 256
  batch_size: 256
  gamma: 0.99
  gae_lambda: 0.95
  n_epochs: 10
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs:
    log_std_init: -1.0
    activation_fn: tanh
    net_arch: {pi: [128, 128], vf: [128, 128]}
  env_kwargs: {dt: 0.01, observation: goal, action_bound: 150.0, random_task: true}
  eval_freq: 20000
  n_eval_episodes: 10
  checkpoint_freq: 100000

reach_state:
  <<: *default
  env_kwargs: {dt: 0.01, observation: goal, action_bound: 400.0, random_task: true}
reach_point: *default
reach_speed: *default
obstacle: *default
obstacle_less: *default

quick:
  n_envs: 2
  n_timesteps: 1024
  n_steps: 128
  batch_size: 64
  n_epochs: 2
  eval_freq: 512
  n_eval_episodes: 2
  checkpoint_freq: 512
