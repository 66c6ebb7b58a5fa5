"""Registration of ``ArmHoldingRod-v0`` with Gymnasium (string entry points, as Minari needs)."""

from __future__ import annotations

import gymnasium as gym

ENV_ID = "ArmHoldingRod-v0"


def register_envs() -> None:
    """Register ``ArmHoldingRod-v0`` (single and native vector entry points); idempotent.

    No ``max_episode_steps``: the environment terminates itself after ``N`` steps (the horizon
    is part of the control problem (3.5)).
    """
    if ENV_ID in gym.registry:
        return
    gym.register(
        ENV_ID,
        entry_point="arm_env.env:ArmHoldingRodEnv",
        vector_entry_point="arm_env.vector_env:ArmHoldingRodVectorEnv",
    )
