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
    # mixed task types: the stacked cost vectors are the tasks' own, and so are the rewards
    np.testing.assert_array_equal(vec.unwrapped.cost_specs,
                                  np.stack([t.cost_spec for t in vec.tasks]))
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


def _kernel_inputs(n: int = 16):
    """A batch with mixed tasks, rows at the horizon, a diverging row and a skipped row."""
    from arm_env import batch_kernels as bk

    vec = ArmHoldingRodVectorEnv(num_envs=n, observation="goal", divergence_limit=50.0)
    names = ["obstacle", "reach_point", "reach_speed", "reach_state"]
    vec.reset(seed=0, options={"task": [names[i % 4] for i in range(n)]})
    rng = np.random.default_rng(0)
    X = vec._X + rng.normal(0, 0.5, (n, 9))
    X[3, 3] = 49.99  # diverges (|dtheta| > 50 after the step)
    count = np.zeros(n, dtype=np.int64)
    count[[2, 7, 9]] = vec.params.n_steps - 1  # reach the horizon
    done = np.zeros(n, dtype=np.bool_)
    done[4] = True  # a next-step autoreset row: not stepped
    U = rng.uniform(-100, 100, (n, 3))
    c = vec._consts
    outputs = (np.full((n, 17), np.nan), np.full((bk.N_REAL, n), np.nan),
               np.zeros((bk.N_FLAGS, n), bool), np.full(n, -1), np.full((n, 2), np.nan),
               np.zeros((9, n), bool))
    return vec, [X, U, count, vec._rows.copy(), done, *c, *outputs, np.zeros((10, 9))]


def _copies(args):
    return [a.copy() if isinstance(a, np.ndarray) else a for a in args]


def test_numpy_path_matches_numba() -> None:
    from arm_env import batch_kernels as bk

    if not bk.HAVE_NUMBA:
        pytest.skip("numba not installed")
    vec, args = _kernel_inputs()
    a, b = _copies(args), _copies(args)
    assert bk.step_rows(*a) == bk._step_numpy(*b) == 4  # three at the horizon, one diverged
    for x, y, name in zip(a, b, ["X", "U", "count", "rows", "done", *"k dt bound limit "
                                 "penalty n_steps goal".split(), "obs", "real", "flags",
                                 "steps", "gripper", "masks", "scratch"]):
        if isinstance(x, np.ndarray):
            np.testing.assert_allclose(x.astype(float), y.astype(float), rtol=1e-13,
                                       atol=1e-13, err_msg=name)
    real, flags = a[13], a[14]
    assert flags[bk.DIVERGED, 3] and flags[bk.TERMINATED, [2, 3, 7, 9]].all()
    assert real[bk.COST_TERMINAL, 3] > vec.divergence_penalty and np.isnan(real[:, 4]).all()
    np.testing.assert_array_equal(a[0][3], args[0][3])  # the diverged row keeps its state
    # fill of the skipped row, both ways
    idx = np.array([4])
    bk.fill_rows(idx, a[0], a[2], a[3], *vec._consts, *a[12:17], True)
    bk._fill_numpy(idx, b[0], b[2], b[3], *vec._consts, *b[12:17], True)
    for x, y in zip(a[12:17], b[12:17]):
        np.testing.assert_allclose(x.astype(float), y.astype(float), rtol=1e-13, atol=1e-13)
    assert not np.isnan(a[13][:, 4]).any()
    # a bad action: reported by both, nothing changed
    for bad in (np.nan, 2e3):
        a, b = _copies(args), _copies(args)
        a[1][5, 1] = b[1][5, 1] = bad
        assert bk.step_rows(*a) == bk._step_numpy(*b) == -6
        np.testing.assert_array_equal(a[0], args[0])
        np.testing.assert_array_equal(a[2], args[2])
    a = _copies(args)
    a[1][4, 0] = np.nan  # the skipped row's action is not checked
    assert bk.step_rows(*a) == 4


def test_parallel_kernel_matches_serial() -> None:
    from arm_env import batch_kernels as bk

    if not bk.HAVE_NUMBA:
        pytest.skip("numba not installed")
    _, args = _kernel_inputs()
    a, b = _copies(args), _copies(args)
    assert bk.step_rows(*a) == bk.step_rows_parallel(*b)
    for x, y in zip(a, b):
        if isinstance(x, np.ndarray):
            np.testing.assert_array_equal(x, y)


def test_numpy_twin_matches_single_envs(monkeypatch) -> None:
    """The whole vector env on the batched-numpy twins (as without numba) == single envs."""
    from arm_env import batch_kernels as bk

    monkeypatch.setattr(bk, "step_rows", bk._step_numpy)
    monkeypatch.setattr(bk, "fill_rows", bk._fill_numpy)
    for mode in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
        test_matches_single_envs_across_autoreset(
            mode, {"task": "obstacle", "random_task": True, "observation": "goal"})


def test_every_returned_array_is_new() -> None:
    vec = ArmHoldingRodVectorEnv(num_envs=2, horizon=0.003)
    first = vec.reset(seed=0)
    kept = [first]
    for _ in range(5):  # through an episode end and its autoreset
        kept.append(vec.step(np.ones((2, 3))))
    snapshots = [[np.copy(v) for v in _arrays(out)] for out in kept]
    vec.step(np.ones((2, 3)))
    for out, snap in zip(kept, snapshots):
        for v, s in zip(_arrays(out), snap):
            np.testing.assert_array_equal(v, s)


def _arrays(out) -> list:
    info = out[-1]
    return [a for a in out[:-1]] + [info[k] for k in sorted(info)]


def test_observation_dtypes_and_info_keys_as_single_env() -> None:
    vec = ArmHoldingRodVectorEnv(num_envs=3, observation="goal")
    obs, info = vec.reset(seed=0)
    env = gym.make(ENV_ID, observation="goal")
    obs1, info1 = env.reset(seed=0)
    assert obs.dtype == obs1.dtype == np.float64 and obs.shape == (3, 17)
    assert set(info) == set(info1) | {"_" + k for k in info1}
    out = vec.step(np.zeros((3, 3)))
    assert out[1].dtype == np.float64 and out[2].dtype == out[3].dtype == np.bool_
    assert out[4]["step"].dtype == np.int64 and out[4]["gripper"].shape == (3, 2)
    assert vec.observation_space.contains(out[0])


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


def test_disabled_autoreset_matches_single_envs() -> None:
    n = 3
    kwargs = {"horizon": 0.005, "task": "reach_speed", "random_task": True}
    vec, ref = _pair(n, AutoresetMode.DISABLED, **kwargs)
    vec.reset(seed=3)
    ref.reset(seed=3)
    rng = np.random.default_rng(0)
    for t in range(11):
        U = rng.uniform(-300, 300, (n, 3))
        if t == 5:  # episodes of 5 steps: all ended at step 4; reset two of them, then one
            with pytest.raises(RuntimeError, match="reset_mask"):
                vec.step(U)
            mask = np.array([True, False, True])
            out_v = vec.reset(options={"reset_mask": mask})
            out_r = ref.reset(options={"reset_mask": mask})
            np.testing.assert_array_equal(out_v[0][mask], out_r[0][mask])
            np.testing.assert_array_equal(out_v[1]["_step"], mask)
            with pytest.raises(RuntimeError, match=r"sub-environments \[1\]"):
                vec.step(U)
            mask = np.array([False, True, False])
            vec.reset(options={"reset_mask": mask})
            ref.reset(options={"reset_mask": mask})
            continue
        out_v, out_r = vec.step(U), ref.step(U)
        np.testing.assert_allclose(out_v[0], out_r[0], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(out_v[1], out_r[1], rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(out_v[2], out_r[2])
        _assert_infos_equal(out_v[4], out_r[4], f"step {t}")


def test_parallel_env_matches_serial() -> None:
    kwargs = {"horizon": 0.01, "task": "obstacle", "random_task": True, "observation": "goal"}
    a = ArmHoldingRodVectorEnv(num_envs=5, **kwargs)
    b = ArmHoldingRodVectorEnv(num_envs=5, parallel=True, **kwargs)
    a.reset(seed=1)
    b.reset(seed=1)
    rng = np.random.default_rng(0)
    for _ in range(25):
        U = rng.uniform(-300, 300, (5, 3))
        out_a, out_b = a.step(U), b.step(U)
        for x, y in zip(out_a[:4], out_b[:4]):
            np.testing.assert_array_equal(x, y)
        for key in out_a[4]:
            np.testing.assert_array_equal(out_a[4][key], out_b[4][key])
