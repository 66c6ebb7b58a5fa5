# PPO behind the kinematic observation (arm_env.train.wrappers.KinematicObservation: the goal
# observation with the gripper's position and velocity and their errors to the target
# appended), gamma 0.999, a linearly annealed learning rate, 16 x 512-step rollouts and 20
# epochs per update; otherwise the settings of ../ppo.yml. Chosen by the one-change sweep on
# ReachPoint (scripts/ppo_sweep.py, variant kin-lin-b8k-e20;
# docs/rl_baselines.md#task-space-features-for-rl-2026-12-21). ReachState, whose goal is a
# joint-space state, sees its own features instead (TargetStateObservation).
# rl-zoo3 format, loadable unchanged:
#   python -m rl_zoo3.train --algo ppo --env ArmRod-ReachPoint-v0 --gym-packages arm_env \
#     -conf train/hyperparams/kinematic/ppo.yml
# and by `arm-rod grid --hyperparams train/hyperparams/kinematic --out results/rl_grid_kin`.
ArmRod-ReachPoint-v0: &ppo
  env_wrapper: arm_env.train.wrappers.KinematicObservation
  n_envs: 16
  # 244 whole rollouts of 16 x 512: rl-zoo3's lin_ schedule then ends at 0 instead of going
  # negative on an overshooting last rollout (docs/rl_baselines.md#the-last-update)
  n_timesteps: 1998848
  policy: MlpPolicy
  # observations span angles, rates and torques of very different scales; the return spans
  # 1e0 (optimum) to 1e4 (zero policy): normalize both (rl-zoo3 passes gamma to VecNormalize)
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0}
  n_steps: 512          # 16 x 512 = 8192 transitions (80 episodes) per update
  batch_size: 1024
  n_epochs: 20
  gamma: 0.999          # the terminal cost, 100 steps away, discounted by 0.90 only
  gae_lambda: 0.98
  learning_rate: lin_3e-4  # annealed to 0 over the budget: the late updates refine
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs:        # SB3's ActorCriticPolicy default activation is tanh
    log_std_init: -1.0  # std 0.37 of the [-1, 1] action: the expert uses at most half of it
    net_arch: {pi: [128, 128], vf: [128, 128]}
ArmRod-ReachState-v0:
  <<: *ppo
  env_wrapper: arm_env.train.wrappers.TargetStateObservation
ArmRod-ReachSpeed-v0: *ppo
ArmRod-Obstacle-v1: *ppo
ArmRod-Obstacle-v0: *ppo  # retired id (suite v2 placement)
ArmRod-ObstacleLess-v1: *ppo
ArmRod-ObstacleLess-v0: *ppo  # retired id (suite v2 placement)
