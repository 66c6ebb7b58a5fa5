"""Tests of the training scripts (train/): demos, behaviour cloning, PPO, wrappers, atomic I/O.

Quick modes only; datasets and models go to ``tmp_path``.
"""

from __future__ import annotations

import os

import numpy as np
import pytest

pytest.importorskip("minari")
pytest.importorskip("torch")

from arm_env.atomic import atomic_path, write_text  # noqa: E402
from arm_env.train import demos  # noqa: E402
from arm_env.train.common import make_env  # noqa: E402
from arm_env.train.wrappers import ActionRepeat, MotorNoise, TorqueDisturbance  # noqa: E402

HORIZON = 0.2  # 200 steps: the expert's solve and the episodes take a fraction of a second


@pytest.fixture(scope="module")
def minari_root(tmp_path_factory: pytest.TempPathFactory) -> str:
    root = str(tmp_path_factory.mktemp("minari"))
    old = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = root
    yield root
    if old is None:
        os.environ.pop("MINARI_DATASETS_PATH", None)
    else:
        os.environ["MINARI_DATASETS_PATH"] = old


def _cfg(**kw):
    base = {"task": "reach_point", "episodes": 3, "seed": 7, "horizon": HORIZON, "workers": 1,
            "progress": False, "dataset_id": "arm/test-reach-v0"}
    return demos.DemoConfig(**{**base, **kw})


@pytest.fixture(scope="module")
def dataset(minari_root: str) -> str:
    demos.generate(_cfg())
    return "arm/test-reach-v0"


def test_dataset_contents(dataset: str) -> None:
    import minari

    ds = minari.load_dataset(dataset)
    assert ds.total_episodes == 3 and ds.total_steps == 3 * 200
    ep = next(ds.iterate_episodes())
    assert ep.observations.shape == (201, 17) and ep.actions.shape == (200, 3)
    assert ep.terminations[-1] and not ep.truncations.any()
    assert ep.infos["distance"].shape == (201,)
    # J / J* of the episode from its infos: the expert's own episode is near its plan's cost
    J, J_star = ep.infos["episode_cost"][-1], ep.infos["optimal_cost"][-1]
    assert J == pytest.approx(-ep.rewards.sum(), rel=1e-9)
    assert np.all(ep.infos["optimal_cost"] == J_star) and 1.0 - 1e-6 < J / J_star < 1.05
    # normalized score: expert mean = 1, zero policy = 0
    meta = ds.storage.metadata
    expert = np.mean([e.rewards.sum() for e in ds.iterate_episodes()])
    assert minari.get_normalized_score(ds, np.array([expert]))[0] == pytest.approx(1.0)
    assert meta["ref_min_score"] < meta["ref_max_score"]
    # the recorded seed reproduces the episode's task and first observation
    env = make_env(**ds.spec.env_spec.kwargs)
    import h5py

    with h5py.File(demos.datasets_root() / dataset / "data" / "main_data.hdf5") as f:
        seed = int(f["episode_0"].attrs["seed"])
    obs, _ = env.reset(seed=seed)
    np.testing.assert_allclose(obs, ep.observations[0])


def test_process_backend_matches_serial(minari_root: str, dataset: str) -> None:
    import minari

    demos.generate(_cfg(workers=2, dataset_id="arm/test-reach-par-v0"))
    a, b = minari.load_dataset(dataset), minari.load_dataset("arm/test-reach-par-v0")
    for ea, eb in zip(a.iterate_episodes(), b.iterate_episodes(), strict=True):
        np.testing.assert_array_equal(ea.observations, eb.observations)
        np.testing.assert_array_equal(ea.actions, eb.actions)


def test_ray_backend_matches_process(minari_root: str, dataset: str) -> None:
    pytest.importorskip("ray")
    import subprocess
    import sys

    import minari

    # Ray runs in a child process: a process that has started Ray must not fork later, and the
    # Minari writer of the other tests in this worker forks (a SIGSEGV, seen once)
    code = ("from arm_env.train import demos; demos.generate(demos.DemoConfig("
            f"task='reach_point', episodes=3, seed=7, horizon={HORIZON}, workers=2, "
            "progress=False, backend='ray', dataset_id='arm/test-reach-ray-v0'))")
    env = {**os.environ, "MINARI_DATASETS_PATH": minari_root}
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                          text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    a, b = minari.load_dataset(dataset), minari.load_dataset("arm/test-reach-ray-v0")
    for ea, eb in zip(a.iterate_episodes(), b.iterate_episodes(), strict=True):
        np.testing.assert_array_equal(ea.observations, eb.observations)
        np.testing.assert_array_equal(ea.rewards, eb.rewards)


def test_demos_errors(minari_root: str, dataset: str) -> None:
    with pytest.raises(ValueError, match="unknown task"):
        demos.generate(_cfg(task="nope"))
    with pytest.raises(ValueError, match="episodes"):
        demos.generate(_cfg(episodes=0))
    with pytest.raises(FileExistsError, match="--overwrite"):
        demos.generate(_cfg())
    assert demos.main(["--task", "nope", "--no-progress"]) == 2


def test_overwrite_and_interrupt_leave_no_partial_dataset(minari_root: str, monkeypatch) -> None:
    import minari

    cfg = _cfg(episodes=1, dataset_id="arm/test-atomic-v0")
    demos.generate(cfg)
    demos.generate(_cfg(episodes=2, dataset_id="arm/test-atomic-v0", overwrite=True))
    assert minari.load_dataset("arm/test-atomic-v0").total_episodes == 2

    def boom(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr("minari.create_dataset_from_buffers", boom)
    monkeypatch.setattr(demos, "_fork_is_safe", lambda: True)  # the child sees the patch
    with pytest.raises(KeyboardInterrupt):
        demos.generate(_cfg(episodes=1, dataset_id="arm/test-interrupted-v0"))
    root = demos.datasets_root()
    assert not (root / "arm" / "test-interrupted-v0").exists()
    assert not list(root.glob(demos.TMP_PREFIX + "*"))


def test_writer_is_not_forked_once_ray_is_loaded(minari_root: str, dataset: str,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    """Once Ray is loaded in the process the writer is spawned, not forked (a fork of a Ray
    driver can die with SIGSEGV), and writes the same dataset."""
    import sys
    import types

    import minari

    monkeypatch.delitem(sys.modules, "ray", raising=False)
    assert demos._writer_context().get_start_method() == "fork"
    monkeypatch.setitem(sys.modules, "ray", types.ModuleType("ray"))
    assert demos._writer_context().get_start_method() == "spawn"
    demos.generate(_cfg(dataset_id="arm/test-reach-spawned-v0"))
    a, b = minari.load_dataset(dataset), minari.load_dataset("arm/test-reach-spawned-v0")
    for ea, eb in zip(a.iterate_episodes(), b.iterate_episodes(), strict=True):
        np.testing.assert_array_equal(ea.observations, eb.observations)
        np.testing.assert_array_equal(ea.actions, eb.actions)


def test_bc_quick(dataset: str, tmp_path) -> None:
    from arm_env.train.bc import BCConfig, BCPolicy, train

    out = tmp_path / "bc.pt"
    policy, summary = train(BCConfig.quick(datasets=[dataset], out=str(out), progress=False))
    assert out.exists() and summary["episodes_val"] >= 1
    loaded = BCPolicy.load(out)
    obs = np.random.default_rng(0).normal(size=(5, 17))
    np.testing.assert_allclose(loaded.predict(obs)[0], policy.predict(obs)[0])
    assert loaded.predict(obs[0])[0].shape == (3,)
    assert loaded.env_kwargs["observation"] == "goal"
    with pytest.raises(ValueError, match=r"shape \(17,\).*observation='goal'"):
        loaded.predict(np.zeros(9))


def test_ppo_quick(tmp_path) -> None:
    from arm_env.train.ppo import SB3Policy, train

    summary = train("reach_point", tmp_path / "ppo", quick=True, timesteps=256,
                    progress=False)
    for name in ("model.zip", "vecnormalize.pkl", "meta.json", "curve.png"):
        assert (tmp_path / "ppo" / name).exists(), name
    assert summary["timesteps_per_s"] > 0
    policy = SB3Policy(tmp_path / "ppo")
    act, _ = policy.predict(np.zeros(17))
    assert act.shape == (3,) and np.all(np.abs(act) <= 150.0 + 1e-9)


def test_atomic_write_keeps_old_file_on_error(tmp_path) -> None:
    path = write_text(tmp_path / "a.txt", "old")
    with pytest.raises(RuntimeError), atomic_path(path) as tmp:
        tmp.write_text("half")
        raise RuntimeError
    assert path.read_text() == "old" and len(list(tmp_path.iterdir())) == 1


def _rollout(env, actions, seed=3):
    obs, _ = env.reset(seed=seed)
    out, rewards = [obs], []
    for u in actions:
        obs, r, term, trunc, _ = env.step(u)
        out.append(obs)
        rewards.append(r)
        if term or trunc:
            break
    return np.array(out), np.array(rewards)


def test_perturbation_wrappers() -> None:
    kwargs = {"task": "reach_point", "horizon": HORIZON, "action_bound": 1e9}
    u = np.tile([5.0, -3.0, 2.0], (200, 1))
    obs0, r0 = _rollout(make_env(**kwargs), u)
    # zero noise is the nominal environment
    obs1, r1 = _rollout(MotorNoise(make_env(**kwargs), sigma=0.0), u)
    np.testing.assert_allclose(obs1, obs0)
    np.testing.assert_allclose(r1, r0)
    # noise moves the torques but the effort is charged on the command only
    obs2, r2 = _rollout(MotorNoise(make_env(**kwargs), sigma=0.5), u)
    assert not np.allclose(obs2[:, 6:9], obs0[:, 6:9])
    np.testing.assert_allclose(r2[:5], r0[:5], rtol=1e-2)
    obs3, _ = _rollout(MotorNoise(make_env(**kwargs), sigma=0.5), u)
    np.testing.assert_array_equal(obs2, obs3)  # seeded
    # the pulse adds its torque during the window and removes it afterwards
    dist = TorqueDisturbance(make_env(**kwargs), torque=(1.0, 2.0, 3.0), start=0.05,
                             duration=0.05)
    obs4, _ = _rollout(dist, u)
    k_on, k_off = 50, 100
    np.testing.assert_allclose(obs4[k_on - 1, 6:9], obs0[k_on - 1, 6:9])
    np.testing.assert_allclose(obs4[k_on + 10, 6:9] - obs0[k_on + 10, 6:9], [1, 2, 3],
                               atol=1e-9)
    np.testing.assert_allclose(obs4[k_off + 1, 6:9], obs0[k_off + 1, 6:9], atol=1e-9)


def test_action_repeat_sums_rewards() -> None:
    env = ActionRepeat(make_env(task="reach_point", horizon=HORIZON), 10)
    obs, r = _rollout(env, np.zeros((100, 3)))
    assert len(r) == 20
    _, r_fine = _rollout(make_env(task="reach_point", horizon=HORIZON), np.zeros((200, 3)))
    assert r.sum() == pytest.approx(r_fine.sum())
