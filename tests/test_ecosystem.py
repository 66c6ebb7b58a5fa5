"""Ecosystem fit of the datasets written by ``arm-rod demos``: the env spec they store has
``max_episode_steps = N`` (d3rlpy's ``get_minari`` needs it), their Minari ``requirements`` all
resolve on PyPI and hold for the installed packages, ``code_permalink`` names what wrote them,
and ``--env-id`` collects in an RL-ready id with actions in its ``[-1, 1]`` space.

d3rlpy itself (which pins gymnasium 1.0.0) is exercised by scripts/check_d3rlpy.py in its own
venv (results/d3rlpy.md), not here.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import os
import warnings

import numpy as np
import pytest

pytest.importorskip("minari")

from packaging.requirements import Requirement  # noqa: E402
from packaging.version import Version  # noqa: E402

import arm_env  # noqa: E402
from arm_env.train import demos  # noqa: E402


@pytest.fixture(scope="module")
def minari_root(tmp_path_factory: pytest.TempPathFactory) -> str:
    root = str(tmp_path_factory.mktemp("minari-eco"))
    old = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = root
    yield root
    if old is None:
        os.environ.pop("MINARI_DATASETS_PATH", None)
    else:
        os.environ["MINARI_DATASETS_PATH"] = old


def _cfg(**kw):
    base = {"task": "reach_point", "episodes": 1, "seed": 3, "workers": 1, "progress": False,
            "search": "single"}
    return demos.DemoConfig(**{**base, **kw})


@pytest.fixture(scope="module")
def exact_dataset(minari_root: str):
    import minari

    demos.generate(_cfg(dt=0.02, dataset_id="arm/eco-exact-v0"))  # N = 1 s / 0.02 = 50
    return minari.load_dataset("arm/eco-exact-v0")


@pytest.fixture(scope="module")
def rl_dataset(minari_root: str):
    import minari

    demos.generate(_cfg(env_id="ArmRod-ReachPoint-v0", dataset_id="arm/eco-rl-v0"))
    return minari.load_dataset("arm/eco-rl-v0")


def test_spec_has_max_episode_steps(exact_dataset) -> None:
    spec = exact_dataset.env_spec
    assert spec.id == "ArmHoldingRod-v0"
    assert spec.max_episode_steps == 50 == exact_dataset.total_steps
    assert spec.kwargs["dt"] == 0.02 and spec.kwargs["random_task"] is True
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no requirement warnings
        env = exact_dataset.recover_environment()
    assert env.spec.max_episode_steps == 50
    env.close()


def test_requirements_resolve_and_hold(exact_dataset) -> None:
    reqs = exact_dataset.storage.metadata["requirements"]
    assert reqs == demos.dataset_requirements()
    names = {Requirement(r).name for r in reqs}
    assert names == {"numpy", "gymnasium"}  # both on PyPI; arm-holding-rod is not
    for r in map(Requirement, reqs):
        assert r.specifier.contains(Version(importlib.metadata.version(r.name)))


def test_requirements_fallback(monkeypatch: pytest.MonkeyPatch) -> None:
    def missing(name: str):
        raise importlib.metadata.PackageNotFoundError(name)

    monkeypatch.setattr(importlib.metadata, "requires", missing)
    assert demos.dataset_requirements() == list(demos.BASE_REQUIREMENTS)


def test_code_permalink(exact_dataset) -> None:
    link = exact_dataset.storage.metadata["code_permalink"]
    assert link == demos.code_permalink()
    assert link.startswith(f"arm_env.train.demos (arm-holding-rod {arm_env.__version__}")
    assert "github.com" not in link


def test_rl_id_dataset(rl_dataset) -> None:
    import gymnasium as gym

    spec = rl_dataset.env_spec
    assert spec.id == "ArmRod-ReachPoint-v0" and spec.max_episode_steps == 100
    assert rl_dataset.action_space == gym.make("ArmRod-ReachPoint-v0").action_space
    ep = next(rl_dataset.iterate_episodes())
    assert ep.actions.dtype == np.float32 and ep.actions.shape == (100, 3)
    assert np.abs(ep.actions).max() <= 1.0
    assert ep.terminations[-1] and not ep.truncations.any()  # never both (d3rlpy refuses it)
    # the recorded actions are exactly what the RL id executed: replay gives the same rewards
    env = rl_dataset.recover_environment()
    obs, _ = env.reset(seed=demos.episode_seed(3, 0))
    np.testing.assert_array_equal(obs, ep.observations[0])
    rewards = []
    for action in ep.actions:
        obs, reward, terminated, truncated, _ = env.step(action)
        rewards.append(reward)
    np.testing.assert_array_equal(rewards, ep.rewards)
    np.testing.assert_array_equal(obs, ep.observations[-1])
    assert terminated and truncated  # the horizon and the TimeLimit end the same step
    env.close()


@pytest.mark.parametrize("kw, match", [
    ({"env_id": "ArmRod-ReachPoint-v0", "dt": 0.01}, "as registered"),
    ({"env_id": "ArmRod-ReachPoint-v0", "observation": "state"}, "as registered"),
    ({"env_id": "ArmRod-ReachState-v0"}, "is task 'reach_state'"),
    ({"env_id": "CartPole-v1"}, "unknown env id"),
])
def test_env_id_refused(kw: dict, match: str, minari_root: str) -> None:
    with pytest.raises(ValueError, match=match):
        demos.validate(_cfg(dataset_id="arm/eco-refused-v0", **kw))


def test_env_id_sets_task() -> None:
    parser = demos.add_arguments(argparse.ArgumentParser())
    cfg = demos.config_from_args(parser.parse_args(["--env-id", "ArmRod-ReachState-v0"]))
    assert cfg.task == "reach_state" and cfg.env_id == "ArmRod-ReachState-v0"
    assert cfg.env_kwargs() == {}
    assert demos.config_from_args(parser.parse_args([])).task == "reach_point"
    assert demos.episode_steps(cfg) == 100


def test_vector_env_without_autoreset_mode(monkeypatch: pytest.MonkeyPatch) -> None:
    """Under gymnasium 1.0 (no ``gymnasium.vector.AutoresetMode``) ``arm_env.vector_env``
    defines the same enum itself and the native vector env works (run here by hiding the
    name and reloading the module in a copy)."""
    import importlib.util

    import gymnasium.vector

    import arm_env.vector_env as real

    monkeypatch.delattr(gymnasium.vector, "AutoresetMode")
    spec = importlib.util.spec_from_file_location("_vector_env_g10", real.__file__)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert module.AutoresetMode is not real.AutoresetMode
    assert [(m.name, m.value) for m in module.AutoresetMode] == \
        [(m.name, m.value) for m in real.AutoresetMode]
    from arm_env.registration import rl_kwargs

    venv = module.ArmHoldingRodVectorEnv(num_envs=2, max_episode_steps=100,
                                         **rl_kwargs("reach_point"))
    assert venv.autoreset_mode is module.AutoresetMode.NEXT_STEP
    venv.reset(seed=0)
    zero = np.zeros((2, 3), np.float32)
    for _ in range(100):
        _, _, term, trunc, _ = venv.step(zero)
    assert (term | trunc).all()
    _, reward, term, _, _ = venv.step(zero)  # next-step autoreset
    assert not term.any() and not reward.any()
    same = module.ArmHoldingRodVectorEnv(num_envs=1, autoreset_mode="SameStep",
                                         **rl_kwargs("reach_point"))
    assert same.autoreset_mode is module.AutoresetMode.SAME_STEP
