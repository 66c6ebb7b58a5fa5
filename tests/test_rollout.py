"""The one episode loop: arm_env.rollout.rollout_episode."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import arm_env  # noqa: F401
from arm_env.rollout import rollout_episode


def _manual_return(env: gym.Env, action: np.ndarray, seed: int) -> tuple[float, int]:
    env.reset(seed=seed)
    total, steps, done = 0.0, 0, False
    while not done:
        _, reward, terminated, truncated, _ = env.step(action)
        total += float(reward)
        steps += 1
        done = terminated or truncated
    return total, steps


def test_callable_policy_matches_a_hand_written_loop() -> None:
    env = gym.make("ArmHoldingRod-v0", horizon=0.05)
    action = np.array([3.0, -2.0, 1.0])
    episode = rollout_episode(env, lambda obs: action, seed=3, record=True)
    total, steps = _manual_return(env, action, seed=3)
    assert episode.total_return == total and episode.length == steps == 50
    assert episode.observations.shape == (51, 9) and episode.actions.shape == (50, 3)
    assert episode.terminations[-1] and not episode.terminations[:-1].any()
    assert len(episode.infos) == 51 and episode.final_info["step"] == 50


class _CountingPredictor:
    """SB3-style predict; counts calls and checks episode_start."""

    def __init__(self) -> None:
        self.calls, self.starts = 0, []

    def predict(self, obs, state=None, episode_start=None, deterministic=False):
        assert deterministic
        self.calls += 1
        self.starts.append(bool(episode_start[0]))
        return np.ones(3), state


def test_predict_policy_with_action_repeat_and_transform() -> None:
    env = gym.make("ArmHoldingRod-v0", horizon=0.05)
    policy = _CountingPredictor()
    episode = rollout_episode(env, policy, action_repeat=10, record=True,
                              transform=lambda a: 2.0 * a)
    assert policy.calls == 5 and policy.starts == [True] + [False] * 4
    np.testing.assert_array_equal(episode.actions, np.full((50, 3), 2.0))


def test_frames_and_bounded_loop() -> None:
    env = gym.make("ArmHoldingRod-v0", horizon=0.05, render_mode="rgb_array")
    episode = rollout_episode(env, lambda obs: np.zeros(3), render_every=20)
    assert len(episode.frames) == 1 + 2 + 1  # reset, steps 20 and 40, the last step
    with pytest.raises(RuntimeError, match="did not end within 10 steps"):
        rollout_episode(env, lambda obs: np.zeros(3), max_steps=10)
    with pytest.raises(TypeError, match="callable"):
        rollout_episode(env, object())
    with pytest.raises(ValueError, match="action_repeat"):
        rollout_episode(env, lambda obs: np.zeros(3), action_repeat=0)


def test_total_return_is_the_running_total_and_infos_give_the_path() -> None:
    """The return is added up in step order, to the bit (the leaderboard's and demos' numbers),
    and the recorded infos carry the gripper of the reset and of every step."""
    env = gym.make("ArmHoldingRod-v0", dt=1e-2)
    rng = np.random.default_rng(0)
    episode = rollout_episode(env, lambda obs: rng.uniform(-50, 50, 3), seed=1, record=True)
    running = 0.0
    for r in episode.rewards:
        running += float(r)
    assert episode.total_return == running
    path = np.asarray([info["gripper"] for info in episode.infos])
    assert path.shape == (episode.length + 1, 2)
    np.testing.assert_array_equal(path[-1], episode.final_info["gripper"])
