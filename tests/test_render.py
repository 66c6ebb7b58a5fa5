"""Rendering: headless rgb_array frames with the target, obstacle and arm; human mode, dummy SDL."""

from __future__ import annotations

import sys

import gymnasium as gym
import numpy as np
import pytest

import arm_env  # noqa: F401
from arm_env import dynamics
from arm_env.rendering import ArmRenderer
from arm_env.scene import OBSTACLE, SEGMENT_COLOURS, TARGET, TRAIL

pytest.importorskip("pygame")


def test_rgb_array_pixels() -> None:
    env = gym.make("ArmHoldingRod-v0", task="obstacle", render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.shape == (500, 500, 3)
    r = env.unwrapped._renderer
    col, row = r.world_to_pixel(env.unwrapped.task.target_point)
    assert tuple(frame[row, col]) == TARGET
    cx, cy, rad = env.unwrapped.task.obstacle
    col, row = r.world_to_pixel((cx, cy))
    assert tuple(frame[row, col]) == OBSTACLE
    # the middle of the held rod
    pts = dynamics.joint_positions(env.unwrapped.params, env.unwrapped.state)
    col, row = r.world_to_pixel((pts[2] + pts[3]) / 2)
    assert tuple(frame[row, col]) == SEGMENT_COLOURS[2]


def test_trail_drawn() -> None:
    env = gym.make("ArmHoldingRod-v0", render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(300):
        env.step(np.array([200.0, 100.0, 50.0]))
    frame = env.render()
    assert len(env.unwrapped._renderer.trail) == 301
    assert (frame == np.array(TRAIL, dtype=np.uint8)).all(-1).sum() > 10
    env.reset()
    assert len(env.unwrapped._renderer.trail) == 1


def test_rgb_array_opens_no_window() -> None:
    import pygame

    pygame.display.quit()
    env = gym.make("ArmHoldingRod-v0", render_mode="rgb_array")
    env.reset(seed=0)
    env.render()
    assert not pygame.display.get_init()
    env.close()


def test_human_mode_headless() -> None:
    env = gym.make("ArmHoldingRod-v0", render_mode="human", horizon=0.005)
    env.reset(seed=0)
    for _ in range(5):
        env.step(np.zeros(3))
    assert env.render() is None
    env.close()


def test_missing_pygame_raises(monkeypatch) -> None:
    from gymnasium.error import DependencyNotInstalled

    monkeypatch.setitem(sys.modules, "pygame", None)
    renderer = ArmRenderer(arm_env.ArmParams())
    task = arm_env.make_task("reach_point")
    with pytest.raises(DependencyNotInstalled, match=r"arm-holding-rod\[render\]"):
        renderer.render(np.array(task.x_start), task)
