"""Lockstep nominal episodes (arm_env.train.batch_rollout): the leaderboard's returns."""

from __future__ import annotations

import numpy as np
import pytest

from arm_env.tasks import Task
from arm_env.train import dagger
from arm_env.train.batch_rollout import batch_returns
from arm_env.train.evaluation import run_episode
from arm_env.train.modes import ForcedGate, ModeGate
from arm_env.train.suite import SUITE_PATH, load_suite, suite_params

torch = pytest.importorskip("torch")


def _suite_tasks() -> tuple[list[Task], dict]:
    suite = load_suite(SUITE_PATH)
    params = suite_params(suite)
    picked: dict[str, list] = {}
    for ep in suite["episodes"]:
        picked.setdefault(ep["task"]["name"], []).append(ep["task"])
    tasks = [Task.from_dict(t, params) for ts in picked.values() for t in ts[:2]]
    return tasks, suite["env"]


def _gated_policy(scale: float) -> object:
    """A small random mode-gated BC model whose actions are ``scale`` times its net's."""
    from arm_env.train.bc import BCPolicy, build_mlp

    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    first = rng.normal(size=(16, 17)).astype(np.float32)
    gate = ModeGate.fit(first, rng.integers(0, 3, size=16), 3, 0, hidden=(8,), steps=20)
    net = build_mlp(20, 3, (16,))
    return BCPolicy(net, np.zeros(20), np.ones(20), np.zeros(3), np.full(3, scale),
                    np.full(3, -1000.0), np.full(3, 1000.0), {"observation": "goal"},
                    gate=gate)


@pytest.mark.parametrize("scale", [5.0, 800.0])
def test_batch_returns_are_the_leaderboard_episodes(scale: float) -> None:
    """With a batch of one, forced modes give ``run_episode``'s returns to the last bit (a
    tame policy and one whose episodes diverge early); stepped together, the tame policy's to
    the round-off of the batched products (the diverging episodes amplify it); and with the
    policy's own gate, its own episodes."""
    tasks, env_cfg = _suite_tasks()
    policy = _gated_policy(scale)
    modes = np.arange(len(tasks)) % policy.gate.n_modes
    own, forced = policy.gate, ForcedGate(policy.gate)
    expected, diverged = [], 0
    policy.gate = forced
    for task, mode in zip(tasks, modes):
        forced.mode = int(mode)
        res = run_episode(dagger.learner_entry(policy), task, 0, "nominal", env_cfg)
        expected.append(res["return"])
        diverged += res["diverged"]
    policy.gate = own
    expected = np.array(expected)
    assert (diverged > 0) == (scale > 100)  # the wild policy's episodes end early
    np.testing.assert_array_equal(batch_returns(policy, tasks, env_cfg, modes, batch=1),
                                  expected)
    if scale < 100:  # a diverging episode amplifies the last bit of its actions
        together = batch_returns(policy, tasks, env_cfg, modes, batch=4)
        np.testing.assert_allclose(together, expected, rtol=1e-4)
    own_runs = [run_episode(dagger.learner_entry(policy), t, 0, "nominal", env_cfg)["return"]
                for t in tasks]
    np.testing.assert_array_equal(batch_returns(policy, tasks, env_cfg, batch=1), own_runs)


def test_forced_mode_costs_is_every_mode_of_every_task() -> None:
    """The gate's relabelling costs: row ``i``, column ``c`` is task ``i`` with mode ``c``."""
    tasks, env_cfg = _suite_tasks()
    tasks = tasks[:3]
    policy = _gated_policy(5.0)
    costs = dagger.forced_mode_costs(policy, tasks, env_cfg, batch=1)
    assert costs.shape == (3, 3)
    for c in range(3):
        np.testing.assert_array_equal(
            costs[:, c], -batch_returns(policy, tasks, env_cfg, [c] * 3, batch=1))
    assert len(np.unique(costs)) == costs.size  # the modes drive different episodes


def test_batch_returns_refuses_bad_input() -> None:
    tasks, env_cfg = _suite_tasks()
    policy = _gated_policy(5.0)
    with pytest.raises(ValueError, match="modes must be 2 ints"):
        batch_returns(policy, tasks[:2], env_cfg, [0.5, 1.0])
    with pytest.raises(ValueError, match="modes must be 2 ints"):
        batch_returns(policy, tasks[:2], env_cfg, [0, 1, 2])
    with pytest.raises(ValueError, match="batch"):
        batch_returns(policy, tasks[:2], env_cfg, batch=0)
