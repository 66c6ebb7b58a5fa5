"""ILQRPolicy: SB3-style predict, open/closed/receding modes, disturbances, vector env."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import arm_env  # noqa: F401
from arm_env.baselines.policy import ILQRPolicy
from arm_env.train.wrappers import TorqueDisturbance

KW = {"task": "reach_point", "dt": 1e-2}


def _episode(env: gym.Env, policy: ILQRPolicy, seed: int = 0) -> tuple[float, dict]:
    obs, info = env.reset(seed=seed)
    total, done, start = 0.0, False, True
    while not done:
        action, _ = policy.predict(obs, episode_start=np.array([start]), deterministic=True)
        start = False
        obs, reward, terminated, truncated, info = env.step(action)
        total += float(reward)
        done = terminated or truncated
    return total, info


@pytest.mark.parametrize("mode", ["open_loop", "closed_loop", "receding"])
def test_undisturbed_return_is_minus_J(mode: str) -> None:
    env = gym.make("ArmHoldingRod-v0", **KW)
    policy = ILQRPolicy(env, mode=mode, replan_every=25, search="single")
    ret, info = _episode(env, policy)
    plan_cost = ILQRPolicy(env, mode="open_loop", search="single")
    plan_cost.predict(env.reset(seed=0)[0])
    J = plan_cost.plan_for(0).cost
    # open and closed loop replay the plan exactly; receding re-plans from the same states
    tol = 1e-9 if mode != "receding" else 1e-6
    assert ret == pytest.approx(-J, rel=tol)
    assert info["is_success"]


def test_feedback_beats_open_loop_under_a_torque_disturbance() -> None:
    returns = {}
    for mode in ("open_loop", "closed_loop", "receding"):
        env = TorqueDisturbance(gym.make("ArmHoldingRod-v0", **KW), torque=(4.0, 2.0, 1.0),
                                start=0.3, duration=0.2)
        policy = ILQRPolicy(env, mode=mode, replan_every=10, search="single")
        returns[mode], _ = _episode(env, policy)
    assert returns["closed_loop"] > returns["open_loop"]
    assert returns["receding"] > returns["open_loop"]


def test_expert_search_is_no_worse_than_single_start() -> None:
    env = gym.make("ArmHoldingRod-v0", **KW)
    single = ILQRPolicy(env, search="single")
    expert = ILQRPolicy(env, search="expert")
    obs, _ = env.reset(seed=1)
    single.predict(obs)
    expert.predict(obs)
    assert expert.plan_for(0).cost <= single.plan_for(0).cost + 1e-9


def test_vector_env_matches_single_envs() -> None:
    n = 3
    venv = gym.make_vec("ArmHoldingRod-v0", num_envs=n, vectorization_mode="vector_entry_point",
                        random_task=True, **KW)
    policy = ILQRPolicy(venv, mode="closed_loop", search="single")
    obs, _ = venv.reset(seed=5)
    returns = np.zeros(n)
    for _ in range(venv.unwrapped.params.n_steps):
        actions, _ = policy.predict(obs)
        obs, rewards, term, trunc, _ = venv.step(actions)
        returns += rewards
    assert term.all()
    for i in range(n):
        assert returns[i] == pytest.approx(-policy.plan_for(i).cost, rel=1e-9)
    venv.close()


def test_bad_arguments() -> None:
    env = gym.make("ArmHoldingRod-v0", **KW)
    with pytest.raises(ValueError, match="unknown mode"):
        ILQRPolicy(env, mode="sideways")
    with pytest.raises(ValueError, match="replan_every"):
        ILQRPolicy(env, mode="receding", replan_every=0)
    policy = ILQRPolicy(env, search="single")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="observation must have shape"):
        policy.predict(np.zeros(4))


def test_clear_errors_for_unsupported_envs_and_a_warning_for_infeasible_plans() -> None:
    with pytest.raises(TypeError, match="native vector env"):
        ILQRPolicy(gym.make_vec("ArmHoldingRod-v0", num_envs=2, vectorization_mode="sync"))
    with pytest.raises(ValueError, match="RescaleAction"):
        ILQRPolicy(gym.wrappers.RescaleAction(gym.make("ArmHoldingRod-v0", **KW), -1.0, 1.0))
    env = gym.make("ArmHoldingRod-v0", **KW, action_bound=5.0)
    policy = ILQRPolicy(env, search="single")
    obs, _ = env.reset(seed=0)
    with pytest.warns(RuntimeWarning, match="beyond the env's action_bound"):
        policy.predict(obs)
