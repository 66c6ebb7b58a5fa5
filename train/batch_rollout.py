"""Many nominal episodes of one policy at once: the episodes of a batch of fixed tasks run in
lockstep on the native vector env (:class:`arm_env.vector_env.ArmHoldingRodVectorEnv`), with
one batched ``predict`` per step instead of one per episode and step.

The returns are those of the leaderboard's own nominal episode
(:func:`arm_env.train.evaluation.run_episode`: goal observation, every action clipped to the
nominal bound, the rewards added in step order): to the last bit with a batch of one, and to
the round-off of the network's batched matrix products otherwise (``tests/
test_batch_rollout.py`` checks both). The gate's relabelling
(:func:`arm_env.train.dagger.forced_mode_costs`) runs its ``instances x modes`` episodes
through it (docs/imitation.md#the-gate-relabelled).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from arm_env.train.policies import NOMINAL_BOUND
from arm_env.validation import check_real

MAX_BATCH = 100_000
"""The most episodes stepped together (the vector env's arrays grow with it)."""


def batch_returns(policy: Any, tasks: Sequence[Any], env_cfg: dict[str, Any],
                  modes: Sequence[int] | np.ndarray | None = None, batch: int = 256,
                  progress: bool = False) -> np.ndarray:
    """The nominal-track return ``-J`` (3.5) of ``policy`` on each of ``tasks``, ``(n,)``.

    Args:
        policy: an object with SB3's ``predict(obs, state, episode_start)`` taking batched
            goal observations ``(b, 17)`` (:class:`arm_env.train.bc.BCPolicy`).
        tasks: fixed :class:`arm_env.tasks.Task` instances (the episodes start at each one's
            start, reset seed 0 as the leaderboard's relabelling episodes).
        env_cfg: the suite's ``env`` settings (``dt``, ``horizon``).
        modes: a mode-gated policy's mode for each episode, held for the whole episode (its
            ``state``); ``None``: the policy's own ``state`` (its gate's pick on the first
            observation, ``episode_start`` set there).
        batch: episodes stepped together, at most :data:`MAX_BATCH`.
        progress: a progress bar over the batches.
    """
    from tqdm.auto import tqdm

    batch = check_real(batch, "batch", 1, MAX_BATCH, integer=True)
    tasks = list(tasks)
    n = len(tasks)
    held = None
    if modes is not None:
        held = np.asarray(modes)
        if held.shape != (n,) or held.dtype.kind not in "iu":
            raise ValueError(f"modes must be {n} ints (one per task), got "
                             f"{np.asarray(modes).dtype} array of shape {held.shape}")
        held = held.astype(np.int64)
    out = np.empty(n)
    starts = range(0, n, batch)
    for lo in tqdm(starts, desc="episodes", unit="batch", disable=not progress,
                   dynamic_ncols=True):
        chunk = tasks[lo:lo + batch]
        out[lo:lo + len(chunk)] = _returns(
            policy, chunk, env_cfg, None if held is None else held[lo:lo + len(chunk)])
    return out


def _returns(policy: Any, tasks: list[Any], env_cfg: dict[str, Any], modes: Any
             ) -> np.ndarray:
    """One lockstep batch of :func:`batch_returns`."""
    from arm_env.vector_env import ArmHoldingRodVectorEnv

    b = len(tasks)
    env = ArmHoldingRodVectorEnv(b, task=tasks[0], observation="goal", dt=env_cfg["dt"],
                                 horizon=env_cfg["horizon"], action_bound=NOMINAL_BOUND)
    try:
        obs, _ = env.reset(seed=[0] * b, options={"task": tasks})
        n_steps = env.params.n_steps
        rewards = np.zeros((b, n_steps))
        length = np.full(b, n_steps)  # an episode that diverges ends early
        live = np.ones(b, dtype=bool)
        state = modes
        for k in range(n_steps):  # bounded: every episode ends at the horizon's N steps
            start = np.zeros(b, dtype=bool) if modes is not None else np.full(b, k == 0)
            act, state = policy.predict(obs, state=state, episode_start=start,
                                        deterministic=True)
            if modes is not None:
                state = modes  # the forced modes stay whatever the policy hands back
            actions = np.clip(np.asarray(act, dtype=np.float64).reshape(b, 3),
                              -NOMINAL_BOUND, NOMINAL_BOUND)
            actions[~live] = 0.0  # finished episodes: stepped (autoreset), not counted
            obs, reward, terminated, truncated, _ = env.step(actions)
            rewards[live, k] = reward[live]
            ended = live & (np.asarray(terminated) | np.asarray(truncated))
            length[ended] = k + 1
            live &= ~ended
            if not live.any():
                break
    finally:
        env.close()
    # in step order, as a running total: Episode.total_return to the last bit
    return np.array([np.cumsum(rewards[i, :length[i]])[-1] for i in range(b)])
