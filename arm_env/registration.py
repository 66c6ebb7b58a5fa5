"""Registration of the environments with Gymnasium (string entry points, as Minari needs).

* ``ArmHoldingRod-v0``: the exact, fully configurable problem of the thesis (every argument a
  ``gym.make`` keyword). It registers no ``max_episode_steps``: the environment terminates
  itself after ``N = horizon / dt`` steps, and ``N`` follows the keywords.
* The RL-ready ids (:data:`RL_IDS`, docs/benchmark.md#rl-ready-ids), one per task, for RL
  tools used as they are: a random task instance every episode, the goal observation (state,
  time phase, goal), a control step of ``dt = 1e-2`` s (``N = 100``; the cost (3.5)
  discretized at that step), actions in ``[-1, 1]`` (float32) scaled to a torque-rate bound
  that covers the expert's plans at that step, and ``max_episode_steps = N`` in the spec
  (the horizon still ends the episode with ``terminated=True``; the ``TimeLimit`` fires on the
  same step). ``render_fps = 1 / dt = 100``, so recorded videos play in real time.
* Retired RL-ready ids (:data:`RETIRED_RL_IDS`), still registered so that runs and models
  made on them load and replay: ``ArmRod-Obstacle-v0`` and ``ArmRod-ObstacleLess-v0`` drew
  their obstacles with ``obstacle_placement="approach"`` (suite v2's distribution); the
  ``-v1`` ids draw them closer to the target (``"close"``, suite v3's). Gymnasium warns when
  an outdated version is made.
"""

from __future__ import annotations

import gymnasium as gym

ENV_ID = "ArmHoldingRod-v0"
ENTRY_POINT = "arm_env.env:ArmHoldingRodEnv"
VECTOR_ENTRY_POINT = "arm_env.vector_env:ArmHoldingRodVectorEnv"

RL_DT = 1e-2  # s: N = 100 control steps per 1 s movement
RL_STEPS = 100
# Torque-rate bounds [N m/s] of the RL-ready ids: above the largest |u| of the expert's plans
# at dt = 1e-2 on random instances (scripts/rl_action_bounds.py, results/rl_action_bounds.md).
RL_ACTION_BOUNDS = {"reach_state": 500.0, "reach_point": 150.0, "reach_speed": 150.0,
                    "obstacle": 150.0, "obstacle_less": 150.0}
RL_IDS = {
    "reach_state": "ArmRod-ReachState-v0",
    "reach_point": "ArmRod-ReachPoint-v0",
    "reach_speed": "ArmRod-ReachSpeed-v0",
    "obstacle": "ArmRod-Obstacle-v1",
    "obstacle_less": "ArmRod-ObstacleLess-v1",
}
"""The current RL-ready id of each task."""
RETIRED_RL_IDS = {
    "ArmRod-Obstacle-v0": ("obstacle", {"obstacle_placement": "approach"}),
    "ArmRod-ObstacleLess-v0": ("obstacle_less", {"obstacle_placement": "approach"}),
}
"""Earlier RL-ready ids: their task and the keywords by which they differ from the current."""


def rl_kwargs(task: str) -> dict[str, object]:
    """The ``gym.make`` keywords of the current RL-ready id of ``task``."""
    return {"task": task, "random_task": True, "observation": "goal", "dt": RL_DT,
            "normalized_actions": True, "action_bound": RL_ACTION_BOUNDS[task]}


def rl_id_task(env_id: str) -> str | None:
    """The task of an RL-ready id, current or retired (``None`` for any other id)."""
    if env_id in RETIRED_RL_IDS:
        return RETIRED_RL_IDS[env_id][0]
    return next((task for task, rl_id in RL_IDS.items() if rl_id == env_id), None)


def rl_id_kwargs(env_id: str) -> dict[str, object]:
    """The ``gym.make`` keywords of an RL-ready id, current or retired.

    Raises:
        ValueError: ``env_id`` is not one.
    """
    task = rl_id_task(env_id)
    if task is None:
        raise ValueError(f"{env_id!r} is not an RL-ready id; choose one of "
                         f"{list(RL_IDS.values())}")
    return {**rl_kwargs(task), **(RETIRED_RL_IDS[env_id][1] if env_id in RETIRED_RL_IDS
                                  else {})}


def register_envs() -> None:
    """Register ``ArmHoldingRod-v0`` and the RL-ready ids (single and native vector entry
    points); idempotent."""
    if ENV_ID not in gym.registry:
        gym.register(ENV_ID, entry_point=ENTRY_POINT, vector_entry_point=VECTOR_ENTRY_POINT)
    for env_id in (*RL_IDS.values(), *RETIRED_RL_IDS):
        if env_id not in gym.registry:
            gym.register(env_id, entry_point=ENTRY_POINT,
                         vector_entry_point=VECTOR_ENTRY_POINT,
                         max_episode_steps=RL_STEPS, kwargs=rl_id_kwargs(env_id))
