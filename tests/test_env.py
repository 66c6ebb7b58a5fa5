"""ArmHoldingRod-v0: API, reward = -J (3.5), validation, divergence, seeding, pickling."""

from __future__ import annotations

import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest

import arm_env  # noqa: F401  (registers the environment)
from arm_env import dynamics
from arm_env.env import ArmHoldingRodEnv, gripper_xy
from arm_env.registration import register_envs
from arm_env.tasks import GOAL_DIM, TASK_NAMES, make_task

ENV_ID = "ArmHoldingRod-v0"


def _controls(n: int, seed: int = 0, scale: float = 60.0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(-scale, scale, (n, 3))


def test_registered_with_string_entry_points() -> None:
    register_envs()  # idempotent
    register_envs()
    spec = gym.spec(ENV_ID)
    assert spec.entry_point == "arm_env.env:ArmHoldingRodEnv"
    assert spec.vector_entry_point == "arm_env.vector_env:ArmHoldingRodVectorEnv"
    assert spec.max_episode_steps is None


@pytest.mark.parametrize("name", TASK_NAMES)
def test_return_equals_minus_total_cost(name: str) -> None:
    env = gym.make(ENV_ID, task=name)
    obs, info = env.reset(seed=1)
    task, params = env.unwrapped.task, env.unwrapped.params
    U = _controls(params.n_steps, seed=2)
    ret, terminated, steps = 0.0, False, 0
    parts = {"cost_running": 0.0, "cost_effort": 0.0, "cost_terminal": 0.0}
    while not terminated:
        obs, reward, terminated, truncated, info = env.step(U[steps])
        assert not truncated
        assert np.isfinite(reward) and np.all(np.isfinite(obs))
        for key in parts:
            parts[key] += info[key]
        assert reward == pytest.approx(-sum(info[k] for k in parts), rel=1e-12, abs=1e-15)
        ret += reward
        steps += 1
        if not terminated:
            assert info["cost_terminal"] == 0.0
    assert steps == params.n_steps and info["step"] == steps
    states = dynamics.rollout(params, np.asarray(task.x_start), U)
    J = task.total_cost(params, states, U)
    assert ret == pytest.approx(-J, rel=1e-9)
    terms = task.cost_terms(params, states, U)
    assert parts["cost_terminal"] == pytest.approx(terms["terminal"], rel=1e-12)
    assert parts["cost_running"] == pytest.approx(terms["running"], rel=1e-9, abs=1e-15)
    assert parts["cost_effort"] == pytest.approx(terms["effort"], rel=1e-9)
    np.testing.assert_allclose(obs, states[-1], rtol=1e-12, atol=1e-12)


def test_info_contents() -> None:
    env = ArmHoldingRodEnv(task="reach_point")
    _, info = env.reset(seed=0)
    assert set(info) == {"cost_running", "cost_effort", "cost_terminal", "gripper", "distance",
                         "is_success", "step", "time", "diverged", "episode_cost"}
    assert info["episode_cost"] == 0.0
    x = env.state
    np.testing.assert_allclose(info["gripper"], dynamics.gripper_position(env.params, x),
                               atol=1e-12)
    np.testing.assert_allclose(gripper_xy(env.params, x),
                               dynamics.gripper_position(env.params, x), atol=1e-12)
    assert info["distance"] == pytest.approx(float(env.task.distance(env.params, x)))
    assert info["step"] == 0 and info["time"] == 0.0 and info["is_success"] is False


def test_is_success_when_final_gripper_on_target() -> None:
    env = ArmHoldingRodEnv(task="reach_point")
    env.reset(seed=0)
    # put the target where the zero-control rollout ends: success at the final step
    U = np.zeros((env.n_steps, 3))
    xN = dynamics.rollout(env.params, np.asarray(env.task.x_start), U)[-1]
    target = tuple(dynamics.gripper_position(env.params, xN))
    env.reset(options={"target": target})
    for k in range(env.n_steps):
        _, _, terminated, _, info = env.step(U[k])
        assert info["is_success"] is (k == env.n_steps - 1)
    assert terminated and info["distance"] < 1e-9


def test_goal_observation() -> None:
    env = ArmHoldingRodEnv(task="obstacle", observation="goal")
    obs, _ = env.reset(seed=0)
    assert obs.shape == (9 + 1 + GOAL_DIM,) == env.observation_space.shape
    np.testing.assert_array_equal(obs[10:], env.task.goal())
    assert obs[9] == 0.0
    obs, *_ = env.step(np.zeros(3))
    assert obs[9] == pytest.approx(1 / env.n_steps)
    assert env.observation_space.contains(obs)


def test_default_action_bound_and_spaces() -> None:
    env = ArmHoldingRodEnv()
    assert env.action_space.shape == (3,)
    np.testing.assert_array_equal(env.action_space.high, [1000.0] * 3)
    np.testing.assert_array_equal(env.action_space.low, [-1000.0] * 3)
    assert env.observation_space.shape == (9,)


@pytest.mark.parametrize(
    ("action", "match"),
    [
        (np.zeros(4), "shape"),
        (np.zeros((1, 3)), "shape"),
        ("abc", "action"),
        (np.array([0.0, np.nan, 0.0]), "finite"),
        (np.array([np.inf, 0.0, 0.0]), "finite"),
        (np.array([0.0, 0.0, 1000.5]), "out of bounds"),
        ([0.0, -2000.0, 0.0], "out of bounds"),
    ],
)
def test_bad_action_raises(action, match: str) -> None:
    env = ArmHoldingRodEnv()
    env.reset(seed=0)
    before = env.state
    with pytest.raises(ValueError, match=match):
        env.step(action)
    np.testing.assert_array_equal(env.state, before)  # unchanged
    env.step(np.zeros(3))  # still usable


def test_action_dtypes_accepted() -> None:
    """float32 arrays, lists of ints and tuples step exactly as the float64 array does."""
    reference = ArmHoldingRodEnv()
    reference.reset(seed=0)
    env = ArmHoldingRodEnv()
    env.reset(seed=0)
    for action, same in ((np.ones(3, dtype=np.float32), np.ones(3)),
                         ([1, 2, 3], np.array([1.0, 2.0, 3.0])),
                         ((0.5, 0.5, 0.5), np.full(3, 0.5))):
        obs, reward = env.step(action)[:2]
        obs_ref, reward_ref = reference.step(same)[:2]
        np.testing.assert_array_equal(obs, obs_ref)
        assert reward == reward_ref
    assert not np.array_equal(env.state, env.task.x_start)  # the actions moved the arm


def test_step_after_end_raises() -> None:
    env = ArmHoldingRodEnv(horizon=0.01)
    env.reset(seed=0)
    for _ in range(10):
        *_, terminated, _, _ = env.step(np.zeros(3))
    assert terminated
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(3))


def test_bad_task_arguments_raise() -> None:
    with pytest.raises(ValueError, match="unknown task"):
        gym.make(ENV_ID, task="fly")
    with pytest.raises(ValueError, match="unreachable"):
        gym.make(ENV_ID, task="reach_point", target=(10.0, 0.0))
    with pytest.raises(ValueError, match="observation"):
        ArmHoldingRodEnv(observation="pixels")
    with pytest.raises(ValueError, match="random_task"):
        ArmHoldingRodEnv(random_task=True, target=(1.0, 1.0))
    with pytest.raises(TypeError, match="unknown argument"):
        ArmHoldingRodEnv(targte=(1.0, 1.0))
    env = ArmHoldingRodEnv()
    with pytest.raises(ValueError, match="unreachable"):
        env.reset(options={"target": (0.0, 9.0)})
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"tragte": (0.0, 1.0)})
    with pytest.raises(ValueError, match="x_start"):
        env.reset(options={"x_start": np.zeros(8)})


def test_divergence_ends_episode_without_nan() -> None:
    # a very coarse step with a huge torque rate blows the explicit Euler scheme up
    env = ArmHoldingRodEnv(dt=0.5, horizon=50.0, action_bound=1e9, divergence_limit=1e3)
    env.reset(seed=0)
    u = np.full(3, 1e8)
    for _ in range(100):
        obs, reward, terminated, truncated, info = env.step(u)
        assert np.all(np.isfinite(obs)) and np.isfinite(reward)
        if terminated:
            break
    assert terminated and info["diverged"] and not info["is_success"]
    assert np.abs(obs).max() <= 1e3
    assert env.observation_space.contains(obs)
    assert info["cost_terminal"] >= env.divergence_penalty
    assert reward == pytest.approx(-(info["cost_running"] + info["cost_effort"]
                                     + info["cost_terminal"]))


def test_nan_state_diverges() -> None:
    env = ArmHoldingRodEnv(divergence_limit=10.0)
    env.reset(seed=0, options={"x_start": [0.0, 0.0, 0.0, 9.99, 9.99, 9.99, 9.99, 9.99, 9.99]})
    for _ in range(100):
        obs, reward, terminated, _, info = env.step(np.full(3, 1000.0))
        assert np.all(np.isfinite(obs)) and np.isfinite(reward)
        if terminated:
            break
    assert info["diverged"]


def test_reset_options() -> None:
    env = ArmHoldingRodEnv()
    x0 = np.array([-1.0, -1.2, -1.3, 0, 0, 0, 0, 0, 0])
    obs, _ = env.reset(options={"x_start": x0})
    np.testing.assert_array_equal(obs, x0)
    obs, _ = env.reset()  # options last one episode only
    np.testing.assert_array_equal(obs, env.task.x_start)
    task = make_task("obstacle")
    env.reset(options={"task": task})
    assert env.task is task
    env.reset(options={"task": "reach_speed", "target_velocity": (0.5, 0.0)})
    assert env.task.name == "reach_speed" and env.task.target_velocity == (0.5, 0.0)
    env.reset(options={"target": (1.0, 1.5)})
    assert env.task.target_point == (1.0, 1.5)


def test_random_task_seeding_deterministic() -> None:
    def episode(seed: int):
        env = gym.make(ENV_ID, task="obstacle", random_task=True, observation="goal")
        tasks, obs_list = [], []
        obs, _ = env.reset(seed=seed)
        for _ in range(3):
            obs_list.append(obs)
            tasks.append(env.unwrapped.task)
            obs, _ = env.reset()
        return tasks, obs_list

    t1, o1 = episode(3)
    t2, o2 = episode(3)
    t3, _ = episode(4)
    assert [t.obstacle for t in t1] == [t.obstacle for t in t2]
    np.testing.assert_array_equal(np.array(o1), np.array(o2))
    assert len({t.obstacle for t in t1}) == 3  # a new task per episode
    assert t1[0].obstacle != t3[0].obstacle


def test_pickle_roundtrip() -> None:
    env = gym.make(ENV_ID, task="reach_speed", render_mode="rgb_array")
    env.reset(seed=5)
    for u in _controls(20):
        env.step(u)
    env.render()
    clone = pickle.loads(pickle.dumps(env))
    U = _controls(30, seed=9)
    a = [env.step(u)[:2] for u in U]
    b = [clone.step(u)[:2] for u in U]
    for (oa, ra), (ob, rb) in zip(a, b, strict=True):
        np.testing.assert_array_equal(oa, ob)
        assert ra == rb
    assert clone.render().shape == (500, 500, 3)


def test_gymnasium_check_env() -> None:
    from gymnasium.utils.env_checker import check_env

    for kwargs in ({}, {"task": "obstacle", "observation": "goal", "random_task": True}):
        env = gym.make(ENV_ID, render_mode="rgb_array", **kwargs)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            check_env(env.unwrapped)
        # the action space is in N m/s by design (documented); any other warning fails
        other = [str(w.message) for w in caught if "normalized space" not in str(w.message)]
        assert not other, other


def test_sb3_check_env() -> None:
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.env_checker import check_env

    check_env(ArmHoldingRodEnv(), warn=False)
    check_env(ArmHoldingRodEnv(task="obstacle_less", observation="goal", random_task=True),
              warn=False)


def test_thesis_preset_and_params() -> None:
    env = gym.make(ENV_ID, task="reach_state", preset="thesis", inertia="thesis", dt=2e-3)
    env.reset(seed=0)
    assert env.unwrapped.task.w_final == 1.0
    assert env.unwrapped.params.inertia == "thesis"
    assert env.unwrapped.n_steps == 500


def test_episode_cost_is_minus_the_return() -> None:
    """``info["episode_cost"]`` is ``J`` so far: at the end, minus the episode's return, in the
    single and the vector environment alike (autoreset included)."""
    import gymnasium as gym

    env = gym.make("ArmRod-ReachPoint-v0")
    _, info = env.reset(seed=3)
    total, rng = 0.0, np.random.default_rng(0)
    while True:
        _, r, term, trunc, info = env.step(rng.uniform(-0.3, 0.3, 3).astype(np.float32))
        total += r
        assert info["episode_cost"] == pytest.approx(-total, rel=1e-12)
        if term or trunc:
            break
    assert info["episode_cost"] > 0
    venv = gym.make_vec("ArmRod-ReachPoint-v0", num_envs=2,
                        vectorization_mode="vector_entry_point")
    venv.reset(seed=[3, 4])
    totals = np.zeros(2)
    for k in range(150):  # through the autoreset of the first episodes
        _, r, term, trunc, vinfo = venv.step(np.full((2, 3), 0.1, np.float32))
        totals += r
        np.testing.assert_allclose(vinfo["episode_cost"], -totals, rtol=1e-12)
        totals[term | trunc] = 0.0
        if k == 99:
            assert (term | trunc).all()
    venv.close()


def test_reach_state_goal_within_the_observation_space() -> None:
    """A reach_state goal holds the target rates, which may be as large as any state entry
    (1e8): the goal observation's bounds cover them (found by hypothesis)."""
    xf = np.zeros(9)
    xf[3:6] = [1e8, -1e8, 5.0]
    env = ArmHoldingRodEnv(task=make_task("reach_state", target_state=xf,
                                          x_start=np.zeros(9)),
                           observation="goal", divergence_limit=1e-3)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
