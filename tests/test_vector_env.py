"""Native vector env: step-for-step equal to n single environments, autoreset, speed paths."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import arm_env  # noqa: F401
from arm_env.vector_env import ArmHoldingRodVectorEnv

ENV_ID = "ArmHoldingRod-v0"


def _pair(n: int, mode: AutoresetMode, **kwargs):
    vec = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point",
                       autoreset_mode=mode, **kwargs)
    ref = SyncVectorEnv([lambda: gym.make(ENV_ID, **kwargs) for _ in range(n)],
                        autoreset_mode=mode)
    return vec, ref


def _assert_infos_equal(a: dict, b: dict, where: str) -> None:
    for key, val in b.items():
        if key in ("final_obs", "_final_obs", "final_info", "_final_info"):
            continue
        assert key in a, f"{where}: missing info {key}"
        np.testing.assert_allclose(np.asarray(a[key], dtype=float), np.asarray(val, dtype=float),
                                   rtol=1e-12, atol=1e-12, err_msg=f"{where}: info {key}")


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
@pytest.mark.parametrize("kwargs", [
    {},
    {"task": "obstacle", "random_task": True, "observation": "goal"},
    {"task": "reach_speed", "random_task": True},
])
def test_matches_single_envs_across_autoreset(mode: AutoresetMode, kwargs: dict) -> None:
    n = 3
    kwargs = {"horizon": 0.02, **kwargs}  # N = 20: several episodes, several autoresets
    vec, ref = _pair(n, mode, **kwargs)
    obs_v, info_v = vec.reset(seed=11)
    obs_r, info_r = ref.reset(seed=11)
    np.testing.assert_array_equal(obs_v, obs_r)
    _assert_infos_equal(info_v, info_r, "reset")
    rng = np.random.default_rng(0)
    n_term = 0
    for t in range(65):
        U = rng.uniform(-300, 300, (n, 3))
        out_v, out_r = vec.step(U), ref.step(U)
        where = f"step {t}"
        np.testing.assert_allclose(out_v[0], out_r[0], rtol=1e-12, atol=1e-12, err_msg=where)
        np.testing.assert_allclose(out_v[1], out_r[1], rtol=1e-12, atol=1e-12, err_msg=where)
        np.testing.assert_array_equal(out_v[2], out_r[2], err_msg=where)
        np.testing.assert_array_equal(out_v[3], out_r[3], err_msg=where)
        _assert_infos_equal(out_v[4], out_r[4], where)
        if mode == AutoresetMode.SAME_STEP and out_r[2].any():
            done = np.flatnonzero(out_r[2])
            np.testing.assert_array_equal(out_v[4]["_final_obs"], out_r[4]["_final_obs"])
            for i in done:
                np.testing.assert_allclose(out_v[4]["final_obs"][i], out_r[4]["final_obs"][i],
                                           rtol=1e-12, atol=1e-12)
                for key in ("cost_terminal", "is_success", "distance"):
                    assert out_v[4]["final_info"][key][i] == pytest.approx(
                        out_r[4]["final_info"][key][i], rel=1e-12)
        n_term += int(out_r[2].sum())
    assert n_term >= 2 * n
    if kwargs.get("random_task"):
        assert len({str(t.target_point) for t in vec.unwrapped.tasks}) == n


def test_reset_mask_and_options() -> None:
    vec = ArmHoldingRodVectorEnv(num_envs=4)
    obs, _ = vec.reset(seed=0)
    x0 = np.array([-1.0, -1.0, -1.0, 0, 0, 0, 0, 0, 0])
    vec.step(np.zeros((4, 3)))
    mask = np.array([True, False, True, False])
    obs2, info = vec.reset(options={"reset_mask": mask, "x_start": x0})
    np.testing.assert_array_equal(obs2[0], x0)
    np.testing.assert_array_equal(obs2[2], x0)
    assert not np.array_equal(obs2[1], x0)
    np.testing.assert_array_equal(info["_step"], mask)
    tasks = [arm_env.make_task("obstacle"), "reach_point", "reach_speed", "reach_state"]
    vec.reset(options={"task": tasks})
    assert [t.name for t in vec.tasks] == ["obstacle", "reach_point", "reach_speed",
                                           "reach_state"]
    # mixed task types: grouped cost evaluation still matches each task's own cost
    U = np.random.default_rng(1).uniform(-50, 50, (4, 3))
    X = vec._X.copy()
    _, rewards, *_ = vec.step(U)
    for i, task in enumerate(vec.tasks):
        expected = -(task.running_cost(vec.params, X[i]) + task.effort_cost(U[i])) * 1e-3
        assert rewards[i] == pytest.approx(float(expected), rel=1e-12)


def test_bad_actions_raise() -> None:
    vec = ArmHoldingRodVectorEnv(num_envs=2)
    vec.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        vec.step(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="finite"):
        vec.step(np.array([[0.0, 0.0, 0.0], [np.nan, 0.0, 0.0]]))
    with pytest.raises(ValueError, match="out of bounds"):
        vec.step(np.array([[0.0, 0.0, 5000.0], [0.0, 0.0, 0.0]]))


def test_divergence_in_batch() -> None:
    vec = ArmHoldingRodVectorEnv(num_envs=2, dt=0.5, horizon=50.0, action_bound=1e9,
                                 divergence_limit=1e3)
    vec.reset(seed=0)
    U = np.array([[1e8, 1e8, 1e8], [0.0, 0.0, 0.0]])
    for _ in range(50):
        obs, rewards, terminated, _, info = vec.step(U)
        assert np.all(np.isfinite(obs)) and np.all(np.isfinite(rewards))
        if terminated[0]:
            break
    assert terminated[0] and info["diverged"][0] and not info["diverged"][1]
    assert not terminated[1]


def test_numpy_path_matches_numba() -> None:
    from arm_env.vector_env import _batch_step_numpy, batch_step_kernel

    kernel = batch_step_kernel(parallel=False)
    if kernel is None:
        pytest.skip("numba not installed")
    vec = ArmHoldingRodVectorEnv(num_envs=16)
    vec.reset(seed=0)
    rng = np.random.default_rng(0)
    X = vec._X + rng.normal(0, 0.5, (16, 9))
    U = rng.uniform(-100, 100, (16, 3))
    k, dt = vec.params.constants, vec.params.dt
    out_a, out_b = np.empty((16, 9)), np.empty((16, 9))
    div_a, div_b = np.zeros(16, bool), np.zeros(16, bool)
    g_a, g_b = np.empty((16, 2)), np.empty((16, 2))
    assert kernel(X, U, k, dt, 1e3, 1e6, True, out_a, div_a, g_a) == -1
    assert _batch_step_numpy(X, U, k, dt, 1e3, 1e6, True, out_b, div_b, g_b, vec.params) == -1
    np.testing.assert_allclose(out_a, out_b, rtol=1e-13, atol=1e-13)
    np.testing.assert_array_equal(div_a, div_b)
    np.testing.assert_allclose(g_a, g_b, rtol=1e-13, atol=1e-13)
    U[5, 1] = np.nan
    assert kernel(X, U, k, dt, 1e3, 1e6, True, out_a, div_a, g_a) == 5
    assert _batch_step_numpy(X, U, k, dt, 1e3, 1e6, True, out_b, div_b, g_b, vec.params) == 5


def test_rgb_render() -> None:
    vec = ArmHoldingRodVectorEnv(num_envs=2, render_mode="rgb_array")
    vec.reset(seed=0)
    vec.step(np.zeros((2, 3)))
    frames = vec.render()
    assert len(frames) == 2 and frames[0].shape == (500, 500, 3)


def test_reset_accepts_one_seed_per_env() -> None:
    venv = gym.make_vec("ArmHoldingRod-v0", num_envs=3, vectorization_mode="vector_entry_point",
                        random_task=True)
    a, _ = venv.reset(seed=[4, 5, 6])
    b, _ = venv.reset(seed=[4, 5, 6])
    c, _ = venv.reset(seed=[4, 5, 7])
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a[2], c[2]) and np.array_equal(a[:2], c[:2])
