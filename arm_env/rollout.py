"""One episode loop for every consumer: :func:`rollout_episode` (demo, demonstrations, leaderboard).

A *policy* is either a callable ``policy(obs) -> action`` or an object with SB3's
``predict(obs, state=None, episode_start=None, deterministic=True) -> (action, state)`` (the
learned models, :class:`arm_env.baselines.policy.ILQRPolicy`). The loop is bounded: an episode
that has not ended after ``max_steps`` steps raises ``RuntimeError`` rather than running on.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np


@dataclass
class Episode:
    """What :func:`rollout_episode` recorded.

    Attributes:
        observations: ``(T + 1, d)`` (the reset observation first), if recorded.
        actions: ``(T, 3)`` actions as handed to ``env.step``, if recorded.
        rewards: ``(T,)`` rewards (always).
        terminations, truncations: ``(T,)`` flags, if recorded.
        infos: the reset info and one info per step (``T + 1``), if recorded.
        final_info: the info of the last step (always).
        frames: rendered frames (every ``render_every`` steps and the last one).
    """

    rewards: np.ndarray
    final_info: dict[str, Any]
    observations: np.ndarray | None = None
    actions: np.ndarray | None = None
    terminations: np.ndarray | None = None
    truncations: np.ndarray | None = None
    infos: list[dict[str, Any]] | None = None
    frames: list[np.ndarray] = field(default_factory=list)

    @property
    def total_return(self) -> float:
        """Sum of the rewards in step order, as a running total (what a hand-written loop or
        gymnasium's ``RecordEpisodeStatistics`` adds up, to the last bit): ``-J`` (3.5) for a
        whole episode of ``ArmHoldingRod``."""
        return float(np.cumsum(self.rewards)[-1]) if self.rewards.size else 0.0

    @property
    def length(self) -> int:
        return int(self.rewards.shape[0])


def _predictor(policy: Any) -> Callable[[Any, Any, bool], tuple[Any, Any]]:
    if hasattr(policy, "predict"):
        def predict(obs: Any, state: Any, start: bool) -> tuple[Any, Any]:
            return policy.predict(obs, state=state, episode_start=np.array([start]),
                                  deterministic=True)
        return predict
    if callable(policy):
        return lambda obs, state, start: (policy(obs), None)
    raise TypeError(f"policy must be callable or have predict(), got {type(policy).__name__}")


def _step_limit(env: gym.Env) -> int:
    spec_limit = getattr(env.spec, "max_episode_steps", None) if env.spec else None
    n_steps = getattr(env.unwrapped, "n_steps", None)
    limits = [int(v) for v in (spec_limit, n_steps) if v]
    if not limits:
        raise ValueError("the env has no step limit (spec.max_episode_steps or n_steps); "
                         "pass max_steps=")
    return min(limits)


def rollout_episode(env: gym.Env, policy: Any, *, seed: int | None = None,
                    options: Mapping[str, Any] | None = None, action_repeat: int = 1,
                    transform: Callable[[np.ndarray], np.ndarray] | None = None,
                    record: bool = False, render_every: int = 0,
                    max_steps: int | None = None) -> Episode:
    """Run ``policy`` on ``env`` for one episode (reset with ``seed``/``options``).

    Args:
        action_repeat: query the policy every ``action_repeat`` steps and hold its action in
            between (a policy trained at a coarser control step).
        transform: applied to each action before ``env.step`` (e.g. a clip to the bounds).
        record: keep observations, actions, flags and infos (else rewards and the final info).
        render_every: render a frame after reset and every ``render_every`` steps (and after
            the last one); 0 renders nothing.
        max_steps: bound on the loop (default: the env's horizon / spec time limit).
    """
    if not (isinstance(action_repeat, int) and action_repeat >= 1):
        raise ValueError(f"action_repeat must be an int >= 1, got {action_repeat!r}")
    if not (isinstance(render_every, int) and render_every >= 0):
        raise ValueError(f"render_every must be an int >= 0, got {render_every!r}")
    limit = _step_limit(env) if max_steps is None else int(max_steps)
    predict = _predictor(policy)
    obs, info = env.reset(seed=seed, options=dict(options) if options else None)
    frames = [env.render()] if render_every else []
    observations, actions, terms, truncs, infos = [obs], [], [], [], [info]
    rewards: list[float] = []
    state, action = None, None
    for k in range(limit):
        if k % action_repeat == 0:
            action, state = predict(obs, state, k == 0)
            if transform is not None:
                action = transform(np.asarray(action))
        obs, reward, terminated, truncated, info = env.step(action)
        rewards.append(float(reward))
        done = bool(terminated or truncated)
        if record:
            observations.append(obs)
            actions.append(np.asarray(action))
            terms.append(bool(terminated))
            truncs.append(bool(truncated))
            infos.append(info)
        if render_every and ((k + 1) % render_every == 0 or done):
            frames.append(env.render())
        if done:
            break
    else:
        raise RuntimeError(f"the episode did not end within {limit} steps")
    episode = Episode(rewards=np.asarray(rewards, dtype=np.float64), final_info=info,
                      frames=frames)
    if record:
        episode.observations = np.asarray(observations, dtype=env.observation_space.dtype)
        episode.actions = np.asarray(actions, dtype=env.action_space.dtype)
        episode.terminations = np.asarray(terms, dtype=bool)
        episode.truncations = np.asarray(truncs, dtype=bool)
        episode.infos = infos
    return episode
