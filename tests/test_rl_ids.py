"""The RL-ready ids: registered, checked by Gymnasium's and SB3's checkers, scaled actions,
time limit in the spec, real-time rendering; divergence always costs more than doing nothing."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest

import arm_env  # noqa: F401
from arm_env.registration import RL_ACTION_BOUNDS, RL_IDS, RL_STEPS

IDS = sorted(RL_IDS.values())


@pytest.mark.parametrize("env_id", IDS)
def test_rl_id_passes_the_checkers(env_id: str) -> None:
    from gymnasium.utils.env_checker import check_env

    env = gym.make(env_id)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped, skip_render_check=True)
    assert not [str(w.message) for w in caught]
    sb3 = pytest.importorskip("stable_baselines3.common.env_checker")
    sb3.check_env(env.unwrapped, warn=True)


@pytest.mark.parametrize("task", sorted(RL_IDS))
def test_rl_id_spec(task: str) -> None:
    env = gym.make(RL_IDS[task], render_mode="rgb_array")
    assert env.spec.max_episode_steps == RL_STEPS == env.unwrapped.n_steps
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
    assert env.observation_space.shape == (17,)
    assert env.unwrapped.metadata["render_fps"] == 100  # 1 / dt: videos play in real time
    assert env.unwrapped.action_bound == RL_ACTION_BOUNDS[task]
    starts = set()
    for seed in range(3):  # a random instance each episode
        obs, _ = env.reset(seed=seed)
        starts.add(tuple(obs[:3]))
    assert len(starts) == 3
    # small seeded random actions: full-bound unseeded ones diverged the arm on the last
    # steps of some reach_state episodes (a flaky end before the horizon)
    env.action_space.seed(0)
    steps, done = 0, False
    while not done:
        obs, _, terminated, truncated, info = env.step(0.1 * env.action_space.sample())
        steps, done = steps + 1, terminated or truncated
    assert not info["diverged"]
    assert steps == RL_STEPS and terminated and obs[9] == 1.0  # the horizon terminates it


def test_unit_actions_scale_and_clip_to_the_bound() -> None:
    kwargs = {"task": "reach_point", "dt": 1e-2, "action_bound": 150.0}
    unit = gym.make("ArmHoldingRod-v0", normalized_actions=True, **kwargs)
    raw = gym.make("ArmHoldingRod-v0", **kwargs)
    unit.reset(seed=0)
    raw.reset(seed=0)
    for a in (np.array([0.5, -0.25, 1.0], np.float32), np.array([3.0, -7.0, 0.1], np.float32)):
        obs_u, r_u = unit.step(a)[:2]
        obs_r, r_r = raw.step(np.clip(a.astype(np.float64), -1, 1) * 150.0)[:2]
        np.testing.assert_array_equal(obs_u, obs_r)
        assert r_u == r_r
    with pytest.raises(ValueError, match="finite"):
        unit.step(np.array([np.nan, 0.0, 0.0], np.float32))


def test_divergence_costs_more_than_doing_nothing() -> None:
    """At dt = 1e-2 a constant large torque rate diverges; its return is below the zero
    policy's, whatever the penalty."""
    for penalty in (0.0, 1e4):
        env = gym.make("ArmHoldingRod-v0", task="reach_point", dt=1e-2, action_bound=1e5,
                       divergence_penalty=penalty)
        returns = {}
        for name, action in (("zero", np.zeros(3)), ("push", np.array([1e5, -1e5, 1e5]))):
            env.reset(seed=0)
            total, done, info = 0.0, False, {}
            while not done:
                _, reward, terminated, truncated, info = env.step(action)
                total, done = total + reward, terminated or truncated
            returns[name] = (total, info["diverged"])
        assert returns["push"][1] and not returns["zero"][1]
        assert returns["push"][0] < returns["zero"][0] - penalty


@pytest.mark.parametrize("env_id", ["ArmRod-ReachPoint-v0", "ArmRod-ReachState-v0"])
def test_native_vector_env_of_an_rl_id_matches_single_envs(env_id: str) -> None:
    """make_vec passes the spec's max_episode_steps; the vector env takes it and its
    sub-environments step as the single envs do (unit actions included)."""
    n = 3
    vec = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point")
    singles = [gym.make(env_id) for _ in range(n)]
    assert vec.single_action_space == singles[0].action_space
    obs_v, _ = vec.reset(seed=5)
    obs_s = [e.reset(seed=5 + i)[0] for i, e in enumerate(singles)]
    np.testing.assert_allclose(obs_v, np.stack(obs_s), rtol=1e-12)
    rng = np.random.default_rng(0)
    for _ in range(RL_STEPS):
        actions = rng.uniform(-1.2, 1.2, (n, 3)).astype(np.float32)  # clipped to [-1, 1]
        obs_v, rew_v, term_v = vec.step(actions)[:3]
        for i, e in enumerate(singles):
            obs, rew, term = e.step(actions[i])[:3]
            np.testing.assert_allclose(obs_v[i], obs, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(rew_v[i], rew, rtol=1e-12)
            assert term_v[i] == term
    assert term_v.all()


def test_vector_env_refuses_a_time_limit_below_the_horizon() -> None:
    from arm_env.vector_env import ArmHoldingRodVectorEnv

    with pytest.raises(ValueError, match="max_episode_steps=50 is below the horizon's N = 100"):
        ArmHoldingRodVectorEnv(2, dt=1e-2, max_episode_steps=50)
    ArmHoldingRodVectorEnv(2, dt=1e-2, max_episode_steps=100)


def test_vector_env_charges_divergence_as_the_single_env() -> None:
    kwargs = {"task": "reach_point", "dt": 1e-2, "action_bound": 1e5}
    vec = gym.make_vec("ArmHoldingRod-v0", num_envs=2, vectorization_mode="vector_entry_point",
                       **kwargs)
    single = gym.make("ArmHoldingRod-v0", **kwargs)
    vec.reset(seed=0)
    single.reset(seed=0)
    push = np.array([1e5, -1e5, 1e5])
    for _ in range(200):
        _, rew_v, term_v, _, info_v = vec.step(np.stack([push, np.zeros(3)]))
        _, rew, term, _, info = single.step(push)
        assert rew_v[0] == rew and term_v[0] == term
        if term:
            break
    assert info["diverged"] and info_v["diverged"][0] and not info_v["diverged"][1]
    assert info_v["cost_terminal"][0] == info["cost_terminal"]
    assert info["cost_terminal"] > single.unwrapped.divergence_penalty + 1e3  # J_0 included


def test_obstacle_ids_versions_and_placement() -> None:
    """The obstacle ids are -v1 ("close" placement); the retired -v0 ids stay registered with
    suite v2's "approach" placement, and the placement is a checked gym.make keyword."""
    from arm_env import placement
    from arm_env.registration import RETIRED_RL_IDS, rl_id_kwargs, rl_id_task, rl_kwargs

    assert RL_IDS["obstacle"] == "ArmRod-Obstacle-v1"
    assert RL_IDS["obstacle_less"] == "ArmRod-ObstacleLess-v1"
    for old, (task, diff) in RETIRED_RL_IDS.items():
        assert gym.spec(old).kwargs == {**rl_kwargs(task), **diff} == rl_id_kwargs(old)
        assert rl_id_task(old) == task and diff == {"obstacle_placement": "approach"}
        with pytest.warns(DeprecationWarning, match="out of date"):
            env_old = gym.make(old)
        env_new = gym.make(RL_IDS[task])
        for env, radius in ((env_old, placement.RADIUS), (env_new, placement.CLOSE_RADIUS)):
            for seed in range(5):
                env.reset(seed=seed)
                r = env.unwrapped.task.obstacle[2]
                assert radius[0] * 3.0 - 1e-12 <= r <= radius[1] * 3.0 + 1e-12
    # the same reset seed: same start and target, the obstacle placed differently
    env_old.reset(seed=7)
    env_new.reset(seed=7)
    a, b = env_old.unwrapped.task, env_new.unwrapped.task
    assert a.x_start == b.x_start and a.target_point == b.target_point
    assert a.obstacle != b.obstacle
    # the native vector env draws as the single env does, placement included
    for env_id, single in ((old, env_old), (RL_IDS["obstacle_less"], env_new)):
        vec = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point")
        vec.reset(seed=11)
        single.reset(seed=11)
        assert vec.unwrapped.tasks[0].obstacle == single.unwrapped.task.obstacle
        vec.close()
    with pytest.raises(ValueError, match="obstacle_placement"):
        gym.make(RL_IDS["obstacle"], obstacle_placement="middle")
    with pytest.raises(ValueError, match="not an RL-ready id"):
        rl_id_kwargs("ArmHoldingRod-v0")
    assert rl_id_task("ArmHoldingRod-v0") is None


def test_expert_cost_cache_is_keyed_by_the_instance(tmp_path) -> None:
    """A cached J* is read only for the same instance: the key holds a digest of the task and
    dt, so the same seed under another distribution is solved again, not read stale."""
    import json

    pytest.importorskip("stable_baselines3")
    from arm_env.train.grid import expert_costs

    cache = tmp_path / "expert.json"
    cache.write_text(json.dumps({"5": 123.0}))  # an old, seed-only key: dropped
    with pytest.warns(DeprecationWarning):
        (j_old,) = expert_costs("ArmRod-Obstacle-v0", [5], cache)
    (j_new,) = expert_costs("ArmRod-Obstacle-v1", [5], cache)
    keys = json.loads(cache.read_text())
    assert len(keys) == 2 and "5" not in keys and j_old != j_new != 123.0
    assert all(k.startswith("5:") for k in keys)
    # cached values are read back, not re-solved
    cache.write_text(json.dumps({k: 1.0 for k in keys}))
    assert expert_costs("ArmRod-Obstacle-v1", [5], cache) == [1.0]
