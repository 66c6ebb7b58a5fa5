"""How the scene looks, shared by the pygame frames and the matplotlib figures.

The scene is the arm (segment end points (2.1)), the gripper target ``e_final`` with its
target velocity, and the obstacle disc. :class:`arm_env.rendering.ArmRenderer` draws it into
pixel frames with pygame and :func:`arm_env.baselines.plots.draw_scene` onto matplotlib axes;
both take their colours and the length of the velocity arrow from here, so a frame, a thesis
figure and a leaderboard figure show the same scene the same way. (One drawing routine for both
is not possible: pygame draws integer pixels on a surface, matplotlib artists in data
coordinates, and the environment must not import matplotlib.) Colours are RGB in ``0..255``.
"""

from __future__ import annotations

SEGMENT_COLOURS = ((40, 70, 160), (60, 130, 200), (150, 90, 40))  # upper arm, forearm, rod
JOINT = (30, 30, 30)
TRAIL = (120, 120, 120)
TARGET = (220, 30, 30)
VELOCITY = (240, 140, 0)
OBSTACLE = (60, 170, 80)
VELOCITY_ARROW_S = 0.25
"""The target velocity is drawn as the arrow of the distance it covers in this time [s]."""


def hex_colour(rgb: tuple[int, int, int]) -> str:
    """``(r, g, b)`` in ``0..255`` as matplotlib's ``"#rrggbb"``."""
    return "#{:02x}{:02x}{:02x}".format(*rgb)
