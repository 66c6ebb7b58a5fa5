"""``KinematicObservation``: the RL observation with the imitation learners' 17 kinematic
features appended (the same function for numpy and torch), accepted by the environment
checkers and the rl-zoo3 ``env_wrapper`` reader; a grid job trained behind it is evaluated
behind it, by the grid and through ``SB3Policy`` (meta.json, or job.json for older jobs)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import arm_env  # noqa: F401  (registers the ids)
from arm_env.train.features import N_FEATURES, OBS_DIM, kinematic_features
from arm_env.train.wrappers import (
    OBSERVATION_WRAPPERS,
    KinematicObservation,
    TerminalCostShaping,
    TerminalObservation,
)

KIN = "arm_env.train.wrappers.KinematicObservation"
SHAPING = "arm_env.train.wrappers.TerminalCostShaping"
ENV_ID = "ArmRod-Obstacle-v1"


def test_wrapper_appends_the_features_of_the_observation() -> None:
    env = KinematicObservation(gym.make(ENV_ID))
    assert env.observation_space.shape == (OBS_DIM + N_FEATURES,)
    obs, _ = env.reset(seed=3)
    lengths = np.asarray(env.unwrapped.params.lengths)
    rng = np.random.default_rng(0)
    for _ in range(5):
        base = env.unwrapped._observation()
        np.testing.assert_array_equal(obs[:OBS_DIM], base)
        np.testing.assert_allclose(obs[OBS_DIM:], kinematic_features(base, lengths),
                                   rtol=0, atol=0)
        obs, *_ = env.step(rng.uniform(-0.3, 0.3, 3).astype(np.float32))
    torch = pytest.importorskip("torch")
    batch = np.stack([obs, obs * 0.5])[:, :OBS_DIM]
    f_np = kinematic_features(batch, lengths)
    f_t = kinematic_features(torch.tensor(batch), torch.tensor(lengths)).numpy()
    assert f_np.shape == (2, N_FEATURES)
    np.testing.assert_allclose(f_np, f_t, rtol=1e-12, atol=1e-12)


def test_wrapper_passes_the_checkers_and_refuses_the_state_observation() -> None:
    from gymnasium.utils.env_checker import check_env

    check_env(KinematicObservation(gym.make(ENV_ID)), skip_render_check=True)
    sb3 = pytest.importorskip("stable_baselines3.common.env_checker")
    sb3.check_env(KinematicObservation(gym.make(ENV_ID)), warn=False)
    with pytest.raises(ValueError, match="goal observation"):
        KinematicObservation(gym.make("ArmHoldingRod-v0", observation="state"))


def test_zoo_names_it_and_evaluation_applies_only_observation_wrappers() -> None:
    pytest.importorskip("yaml")
    from arm_env.train.zoo import env_wrappers, observation_wrapper_names, wrap_for_evaluation

    assert env_wrappers([SHAPING, KIN]) == [TerminalCostShaping, KinematicObservation]
    assert observation_wrapper_names([SHAPING, {KIN: {}}]) == [KIN]
    assert observation_wrapper_names(SHAPING) == []
    env = wrap_for_evaluation(gym.make(ENV_ID), {"env_wrapper": [SHAPING, KIN]})
    assert isinstance(env, KinematicObservation) and not isinstance(env.env,
                                                                    TerminalCostShaping)
    plain = gym.make(ENV_ID)
    assert wrap_for_evaluation(plain, {}) is plain


@pytest.mark.parametrize("wrapper", [KIN, "arm_env.train.wrappers.TerminalObservation"])
def test_grid_job_behind_it_scores_the_same_through_sb3policy(tmp_path: Path,
                                                              wrapper: str) -> None:
    pytest.importorskip("stable_baselines3")
    from dataclasses import replace

    from arm_env.registration import RL_ACTION_BOUNDS
    from arm_env.train.grid import make_jobs, run_episode, run_grid
    from arm_env.train.ppo import SB3Policy

    job = make_jobs(["ppo"], ["ArmRod-ReachPoint-v0"], [0], 256, 128, 2, quick=True)[0]
    job = replace(job, hyperparams={**job.hyperparams, "env_wrapper": wrapper})
    run_grid([job], tmp_path, backend="serial", progress=False, report=False)
    folder = tmp_path / "runs" / "ArmRod-ReachPoint-v0" / "ppo" / "s0"
    meta = json.loads((folder / "meta.json").read_text())
    assert meta["observation_wrappers"] == [wrapper]
    width = OBS_DIM + OBSERVATION_WRAPPERS[wrapper].n_features
    curve = json.loads((folder / "curve.json").read_text())
    env = gym.make("ArmRod-ReachPoint-v0")  # the plain id: the policy adds the features
    bound = RL_ACTION_BOUNDS["reach_point"]

    def ratios(policy: SB3Policy) -> list[float]:
        out = []
        for i, seed in enumerate(curve["eval_seeds"]):
            ret, _ = run_episode(env, seed, lambda o: policy.predict(o)[0] / bound)
            out.append(-ret / curve["j_star"][i])
        return out

    policy = SB3Policy(folder)
    assert policy.observation_wrappers == [wrapper]
    assert int(policy.model.observation_space.shape[0]) == width
    np.testing.assert_allclose(ratios(policy), curve["points"][-1]["j_ratios"], rtol=1e-6)
    # a job written before meta.json named its wrappers: read from job.json
    older = tmp_path / "older"
    shutil.copytree(folder, older)
    del meta["observation_wrappers"]
    (older / "meta.json").write_text(json.dumps(meta))
    assert SB3Policy(older).observation_wrappers == [wrapper]
    # records that contradict the model, or name an unknown wrapper, are refused
    (older / "job.json").write_text(json.dumps({"hyperparams": {}}))
    with pytest.raises(ValueError, match=f"observes {width} values"):
        SB3Policy(older)
    (older / "meta.json").write_text(json.dumps({**meta, "observation_wrappers": ["os.system"]}))
    with pytest.raises(ValueError, match="unknown observation wrappers"):
        SB3Policy(older)


TARGET = "arm_env.train.wrappers.TargetStateObservation"


def test_target_state_features_measure_the_gap_to_the_target_state() -> None:
    from arm_env.train.features import N_TARGET_STATE_FEATURES, target_state_features
    from arm_env.train.wrappers import TargetStateObservation

    env = TargetStateObservation(gym.make("ArmRod-ReachState-v0"))
    assert env.observation_space.shape == (OBS_DIM + N_TARGET_STATE_FEATURES,)
    obs, _ = env.reset(seed=4)
    base, extra = obs[:OBS_DIM], obs[OBS_DIM:]
    lengths = np.asarray(env.unwrapped.params.lengths)
    np.testing.assert_array_equal(extra, target_state_features(base, lengths))
    theta_f, dtheta_f = base[10:13], base[13:16]
    np.testing.assert_allclose(extra[17:23], base[0:6] - base[10:16], rtol=0, atol=0)
    # the gripper error is the target state's gripper point minus the gripper's (2.1)
    e = np.array([lengths @ np.cos(base[0:3]), lengths @ np.sin(base[0:3])])
    e_f = np.array([lengths @ np.cos(theta_f), lengths @ np.sin(theta_f)])
    v_f = np.array([-(lengths * dtheta_f) @ np.sin(theta_f),
                    (lengths * dtheta_f) @ np.cos(theta_f)])
    np.testing.assert_allclose(extra[6:8], e, atol=1e-12)
    np.testing.assert_allclose(extra[10:12], e_f - e, atol=1e-12)
    de = extra[8:10]
    np.testing.assert_allclose(extra[12:14], v_f - de, atol=1e-12)
    # at the target state every error vanishes
    at = base.copy()
    at[0:6] = base[10:16]
    f = target_state_features(at, lengths)
    np.testing.assert_allclose(f[10:14], 0.0, atol=1e-12)
    np.testing.assert_array_equal(f[17:23], 0.0)
    torch = pytest.importorskip("torch")
    batch = np.stack([base, at])
    np.testing.assert_allclose(
        target_state_features(torch.tensor(batch), torch.tensor(lengths)).numpy(),
        target_state_features(batch, lengths), rtol=1e-12, atol=1e-12)


def test_target_state_wrapper_passes_the_checkers_and_refuses_point_tasks() -> None:
    from gymnasium.utils.env_checker import check_env

    from arm_env.train.wrappers import ENV_WRAPPERS, TargetStateObservation

    assert ENV_WRAPPERS[TARGET] is TargetStateObservation
    check_env(TargetStateObservation(gym.make("ArmRod-ReachState-v0")), skip_render_check=True)
    sb3 = pytest.importorskip("stable_baselines3.common.env_checker")
    sb3.check_env(TargetStateObservation(gym.make("ArmRod-ReachState-v0")), warn=False)
    with pytest.raises(ValueError, match="reads a reach_state goal, got a 'reach_point'"):
        TargetStateObservation(gym.make("ArmRod-ReachPoint-v0"))
    env = TargetStateObservation(gym.make("ArmHoldingRod-v0", task="reach_state",
                                          observation="goal"))
    with pytest.raises(ValueError, match="got a 'obstacle' task"):
        env.reset(seed=0, options={"task": "obstacle"})


def test_grid_job_behind_the_target_state_wrapper_scores_the_same_through_sb3policy(
        tmp_path: Path) -> None:
    pytest.importorskip("stable_baselines3")
    from dataclasses import replace

    from arm_env.registration import RL_ACTION_BOUNDS
    from arm_env.train.features import N_TARGET_STATE_FEATURES
    from arm_env.train.grid import make_jobs, run_episode, run_grid
    from arm_env.train.ppo import SB3Policy

    env_id = "ArmRod-ReachState-v0"
    job = make_jobs(["ppo"], [env_id], [0], 256, 128, 2, quick=True)[0]
    job = replace(job, hyperparams={**job.hyperparams, "env_wrapper": TARGET})
    run_grid([job], tmp_path, backend="serial", progress=False, report=False)
    folder = tmp_path / "runs" / env_id / "ppo" / "s0"
    assert json.loads((folder / "meta.json").read_text())["observation_wrappers"] == [TARGET]
    curve = json.loads((folder / "curve.json").read_text())
    policy = SB3Policy(folder)
    assert int(policy.model.observation_space.shape[0]) == OBS_DIM + N_TARGET_STATE_FEATURES
    env = gym.make(env_id)
    bound = RL_ACTION_BOUNDS["reach_state"]
    got = [-run_episode(env, seed, lambda o: policy.predict(o)[0] / bound)[0] / j
           for seed, j in zip(curve["eval_seeds"], curve["j_star"], strict=True)]
    np.testing.assert_allclose(got, curve["points"][-1]["j_ratios"], rtol=1e-6)


def test_terminal_observation_appends_the_predicted_miss_and_refuses_reach_state() -> None:
    """``TerminalObservation``: the kinematic features, then the imitation learners'
    ``terminal`` features with the environment's own horizon and step; at the last step the
    predicted miss is the gripper's miss one step ahead; the checkers accept it."""
    from gymnasium.utils.env_checker import check_env

    from arm_env.dynamics import gripper_position
    from arm_env.train.features import N_TERMINAL_FEATURES, terminal_features

    env = TerminalObservation(gym.make("ArmRod-ReachPoint-v0"))
    params = env.unwrapped.params
    assert env.observation_space.shape == (OBS_DIM + N_FEATURES + N_TERMINAL_FEATURES,)
    obs, _ = env.reset(seed=5)
    lengths = np.asarray(params.lengths)
    rng = np.random.default_rng(1)
    for _ in range(params.n_steps - 1):
        base = env.unwrapped._observation()
        np.testing.assert_array_equal(obs[:OBS_DIM], base)
        np.testing.assert_array_equal(obs[OBS_DIM:OBS_DIM + N_FEATURES],
                                      kinematic_features(base, lengths))
        np.testing.assert_array_equal(obs[OBS_DIM + N_FEATURES:], terminal_features(
            base, lengths, params.n_steps, params.dt))
        assert env.observation_space.contains(obs)
        obs, *_ = env.step(rng.uniform(-0.3, 0.3, 3).astype(np.float32))
    # one step left: 1 / t = 1 and the position miss is e_final minus the gripper at
    # theta + dtheta dt
    base = obs[:OBS_DIM]
    ahead = np.concatenate((base[0:3] + base[3:6] * params.dt, base[3:9]))
    term = obs[OBS_DIM + N_FEATURES:]
    assert term[0] == pytest.approx(1.0)
    np.testing.assert_allclose(term[2:4], base[10:12] - gripper_position(params, ahead),
                               atol=1e-12)
    check_env(TerminalObservation(gym.make("ArmRod-ObstacleLess-v1")), skip_render_check=True)
    sb3 = pytest.importorskip("stable_baselines3.common.env_checker")
    sb3.check_env(TerminalObservation(gym.make("ArmRod-ReachSpeed-v0")), warn=False)
    with pytest.raises(ValueError, match="reach_state goal is a state"):
        TerminalObservation(gym.make("ArmRod-ReachState-v0"))
