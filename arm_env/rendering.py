"""Drawing of the arm (segment end points (2.1)), the gripper's trail, the target and the obstacle.

Colours and the velocity arrow's length come from :mod:`arm_env.scene`, which the matplotlib
figures (:func:`arm_env.baselines.plots.draw_scene`) use too.

pygame-ce is imported lazily, on the first drawn frame; without it rendering raises
:class:`gymnasium.error.DependencyNotInstalled` (``pip install arm-holding-rod[render]``).
``"rgb_array"`` draws on an off-screen ``pygame.Surface`` and never opens a window (nor
initializes the display); ``"human"`` opens one window and keeps to ``fps``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.error import DependencyNotInstalled

from arm_env.dynamics import joint_positions
from arm_env.params import ArmParams
from arm_env.scene import (
    JOINT,
    OBSTACLE,
    SEGMENT_COLOURS,
    TARGET,
    TRAIL,
    VELOCITY,
    VELOCITY_ARROW_S,
)

BACKGROUND = (255, 255, 255)
GROUND = (200, 200, 200)
TARGET_RADIUS_PX = 8
MAX_TRAIL = 5000


def _import_pygame() -> Any:
    try:
        import pygame
    except ImportError as exc:
        raise DependencyNotInstalled(
            "pygame-ce is not installed, run `pip install arm-holding-rod[render]`") from exc
    return pygame


class ArmRenderer:
    """Renders frames of one arm; holds the gripper trail of the current episode.

    Args:
        params: arm parameters (segment lengths fix the world-to-pixel scale).
        render_mode: ``"rgb_array"`` or ``"human"``.
        size: frame width and height [px].
        fps: frame rate of ``"human"`` mode.
    """

    def __init__(self, params: ArmParams, render_mode: str = "rgb_array", size: int = 500,
                 fps: int = 50) -> None:
        if render_mode not in ("rgb_array", "human"):
            raise ValueError(f"render_mode must be 'rgb_array' or 'human', got {render_mode!r}")
        self.params = params
        self.render_mode = render_mode
        self.size = int(size)
        self.fps = int(fps)
        self.scale = self.size / (2.0 * 1.1 * params.reach)  # px per metre
        self.trail: list[tuple[float, float]] = []
        self._surface: Any = None
        self._window: Any = None
        self._clock: Any = None

    # ------------------------------------------------------------------ geometry
    def world_to_pixel(self, point: Any) -> tuple[int, int]:
        """Pixel ``(column, row)`` of a world point ``(x, y)`` [m] (shoulder at the centre)."""
        c = self.size / 2.0
        return int(round(c + self.scale * float(point[0]))), int(round(c - self.scale *
                                                                        float(point[1])))

    def reset(self) -> None:
        """Forget the trail (a new episode)."""
        self.trail.clear()

    def record(self, gripper: Any) -> None:
        """Append a gripper position to the trail."""
        if len(self.trail) < MAX_TRAIL:
            self.trail.append((float(gripper[0]), float(gripper[1])))

    # ------------------------------------------------------------------ drawing
    def render(self, x: np.ndarray, task: Any) -> np.ndarray | None:
        """Draw state ``x`` of ``task``; an ``(H, W, 3)`` uint8 array in ``rgb_array`` mode."""
        pygame = _import_pygame()
        if self._surface is None:
            self._surface = pygame.Surface((self.size, self.size))
        surf = self._surface
        surf.fill(BACKGROUND)
        w2p = self.world_to_pixel
        # ground line through the shoulder
        pygame.draw.line(surf, GROUND, (0, self.size // 2), (self.size, self.size // 2), 1)
        if task.obstacle is not None:
            cx, cy, r = task.obstacle
            pygame.draw.circle(surf, OBSTACLE, w2p((cx, cy)), max(1, round(r * self.scale)))
        target = task.target_point
        pygame.draw.circle(surf, TARGET, w2p(target), TARGET_RADIUS_PX)
        if task.target_velocity is not None:
            v = np.asarray(task.target_velocity) * VELOCITY_ARROW_S
            pygame.draw.line(surf, VELOCITY, w2p(target), w2p(np.asarray(target) + v), 3)
        if len(self.trail) > 1:
            pygame.draw.lines(surf, TRAIL, False, [w2p(p) for p in self.trail], 1)
        pts = [w2p(p) for p in joint_positions(self.params, x)]
        width = max(2, round(0.04 * self.scale))
        for i in range(3):
            pygame.draw.line(surf, SEGMENT_COLOURS[i], pts[i], pts[i + 1], width)
        for p in pts[:3]:
            pygame.draw.circle(surf, JOINT, p, width)
        pygame.draw.circle(surf, SEGMENT_COLOURS[2], pts[3], width // 2 + 1)

        if self.render_mode == "human":
            if self._window is None:
                pygame.display.init()
                pygame.display.set_caption("ArmHoldingRod-v0")
                self._window = pygame.display.set_mode((self.size, self.size))
                self._clock = pygame.time.Clock()
            pygame.event.pump()
            self._window.blit(surf, (0, 0))
            pygame.display.flip()
            self._clock.tick(self.fps)
            return None
        return np.transpose(pygame.surfarray.array3d(surf), (1, 0, 2)).copy()

    def close(self) -> None:
        """Close the window (``human`` mode)."""
        if self._window is not None:
            pygame = _import_pygame()
            pygame.display.quit()
            self._window = None
            self._clock = None

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_surface"] = state["_window"] = state["_clock"] = None
        return state
