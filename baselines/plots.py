r"""Pictures in the thesis's style (Fig. 2-9), drawn on matplotlib's Agg canvas (no pyplot).

Small reusable pieces that draw on a given ``Axes``:

* :func:`draw_arm_poses` — arm postures on a uniform time grid, earlier ones paler (the
  thesis's Fig. 2-4 "positions at earlier times are shown paler");
* :func:`draw_gripper_paths` — the gripper's path ``e^3(x^k)`` (2.1) at every iLQR iteration,
  earlier iterations paler (the right halves of Fig. 3, 4);
* :func:`draw_scene` — the task's scene: obstacle disc, target with its velocity arrow and,
  optionally, the reachable workspace; every matplotlib figure of the project draws its scene
  with it (the thesis figures here, the leaderboard's paths in :mod:`arm_env.train.figures`),
  in the colours the pygame frames use (:mod:`arm_env.scene`);
* :func:`draw_target_pose`, :func:`finish_axes` (equal axes, labels in metres).

and composite figures built from them: :func:`solution_figure` (left: poses of the final
solution, right: gripper paths per iteration), :func:`free_fall_figure` (Fig. 2) and
:func:`convergence_figure` (Fig. 5, ``J`` against iteration, log ``y``). :func:`save_figure`
writes a PNG atomically (temporary file, then ``os.replace``).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib import colormaps
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch
from matplotlib.ticker import MaxNLocator

from arm_env import scene
from arm_env.atomic import atomic_write
from arm_env.kernels import gripper_position, joint_positions
from arm_env.params import ArmParams

SEGMENT_COLOURS = tuple(scene.hex_colour(c) for c in scene.SEGMENT_COLOURS)
TARGET_COLOUR = scene.hex_colour(scene.TARGET)
VELOCITY_COLOUR = scene.hex_colour(scene.VELOCITY)
OBSTACLE_COLOUR = scene.hex_colour(scene.OBSTACLE)
PATH_CMAP = "Blues"
DPI = 100


# --------------------------------------------------------------------------- building blocks
def new_figure(figsize: tuple[float, float]) -> Figure:
    """A figure on the Agg canvas, outside pyplot's global state (no window, thread-safe)."""
    fig = Figure(figsize=figsize)
    FigureCanvasAgg(fig)
    return fig


def fade(n: int, lightest: float = 0.12, darkest: float = 1.0) -> np.ndarray:
    """Opacities for ``n`` items in time order: the first palest, the last ``darkest``."""
    if n <= 1:
        return np.full(max(n, 0), darkest)
    return np.linspace(lightest, darkest, n)


def pose_indices(n_states: int, n_poses: int) -> np.ndarray:
    """Indices of ``n_poses`` states on a uniform time grid from the first to the last state."""
    n_poses = max(1, min(n_poses, n_states))
    return np.unique(np.round(np.linspace(0, n_states - 1, n_poses)).astype(int))


def draw_arm_poses(ax: Axes, params: ArmParams, states: np.ndarray, n_poses: int = 11,
                   colours: Sequence[str] = SEGMENT_COLOURS, lightest: float = 0.12,
                   linewidth: float = 2.0) -> None:
    """Arm postures ``[0, e^1, e^2, e^3]`` (2.1) at ``n_poses`` uniform times, earlier paler.

    Args:
        ax: where to draw.
        params: segment lengths.
        states: trajectory ``x^1..x^{N+1}``, shape ``(N+1, 9)``.
        n_poses: number of postures (uniform time grid, first and last included).
        colours: colour of the upper arm, the forearm and the rod.
        lightest: opacity of the first posture (the last is opaque).
    """
    idx = pose_indices(len(states), n_poses)
    pts = joint_positions(params, np.asarray(states)[idx])  # (P, 4, 2)
    for alpha, p in zip(fade(len(idx), lightest), pts):
        for s in range(3):
            ax.plot(p[s:s + 2, 0], p[s:s + 2, 1], color=colours[s], alpha=float(alpha),
                    lw=linewidth, solid_capstyle="round", zorder=2)
        ax.plot(p[1:3, 0], p[1:3, 1], "o", color="k", ms=2.5, alpha=float(alpha), zorder=3)
    ax.plot(0.0, 0.0, "s", color="k", ms=6, zorder=4)  # the fixed shoulder


def draw_target_pose(ax: Axes, params: ArmParams, state: np.ndarray,
                     label: str | None = "target posture") -> None:
    """A posture drawn dashed in grey (e.g. ``x_final`` of the reach_state task)."""
    p = joint_positions(params, np.asarray(state))
    ax.plot(p[:, 0], p[:, 1], "--", color="0.45", lw=1.4, zorder=1, label=label)


def draw_gripper_paths(ax: Axes, params: ArmParams, trajectories: Sequence[np.ndarray],
                       cmap: str = PATH_CMAP, lightest: float = 0.25,
                       linewidth: float = 1.0) -> None:
    """Gripper path ``e^3(x^k)`` of every iteration; earlier iterations paler.

    Args:
        trajectories: the state trajectory of each iteration in order, each ``(N+1, 9)``
            (``ILQRSolution.state_history`` with ``keep_history=True``); the first is the
            initial reference, drawn dotted; the last, the final solution, drawn black.
    """
    n = len(trajectories)
    colours = colormaps[cmap](np.linspace(lightest, 0.95, max(n, 1)))
    for i, xs in enumerate(trajectories):
        e = gripper_position(params, np.asarray(xs))
        if i == n - 1:
            ax.plot(e[:, 0], e[:, 1], color="k", lw=2.0, zorder=3)
        else:
            ax.plot(e[:, 0], e[:, 1], color=colours[i], lw=linewidth, zorder=2,
                    ls=":" if i == 0 else "-")
    if n:
        e0 = gripper_position(params, np.asarray(trajectories[0])[0])
        ax.plot(*e0, "o", color="k", ms=5, mfc="w", zorder=4)


def draw_scene(ax: Axes, target: Sequence[float] | None = None,
               velocity: Sequence[float] | None = None,
               obstacle: Sequence[float] | None = None, *,
               workspace: float | None = None) -> list[np.ndarray]:
    """The task's scene on ``ax``, in the colours of the pygame frames (:mod:`arm_env.scene`).

    Args:
        target: the gripper target ``e_final``, a red cross.
        velocity: its target velocity, an arrow of the distance covered in
            :data:`arm_env.scene.VELOCITY_ARROW_S`.
        obstacle: ``(cx, cy, r)``, a translucent green disc.
        workspace: radius of the reachable workspace (arm + rod length), a dashed grey circle
            about the shoulder.

    Returns:
        points the axis limits must enclose.
    """
    if workspace is not None:
        ax.add_patch(Circle((0.0, 0.0), workspace, fill=False, edgecolor="0.8", lw=0.8,
                            ls="--", zorder=0))
    if obstacle is not None:
        cx, cy, r = obstacle
        ax.add_patch(Circle((cx, cy), r, facecolor=to_rgba(OBSTACLE_COLOUR, 0.3),
                            edgecolor=OBSTACLE_COLOUR, lw=1.5, zorder=1))
    if target is not None:
        ax.plot(target[0], target[1], "x", color=TARGET_COLOUR, ms=10, mew=2.5, zorder=5)
        if velocity is not None:
            tip = scene_points(target, velocity)[-1][0]
            ax.annotate("", xy=tuple(tip), xytext=(target[0], target[1]), zorder=5,
                        arrowprops={"arrowstyle": "->", "color": VELOCITY_COLOUR, "lw": 1.8})
    return scene_points(target, velocity, obstacle)


def scene_points(target: Sequence[float] | None = None,
                 velocity: Sequence[float] | None = None,
                 obstacle: Sequence[float] | None = None) -> list[np.ndarray]:
    """Points the axis limits must enclose to show the target, the tip of its velocity arrow
    and the whole obstacle (as :func:`draw_scene` draws them)."""
    pts: list[np.ndarray] = []
    if obstacle is not None:
        cx, cy, r = obstacle
        pts.append(np.array([[cx - r, cy - r], [cx + r, cy + r]]))
    if target is not None:
        point = np.asarray(target, dtype=float)
        pts.append(point[None])
        if velocity is not None:
            pts.append((point + scene.VELOCITY_ARROW_S * np.asarray(velocity))[None])
    return pts


def scene_handles(target: bool = True, velocity: bool = False,
                  obstacle: bool = False) -> list[Artist]:
    """Legend entries for what :func:`draw_scene` drew."""
    handles: list[Artist] = []
    if target:
        handles.append(Line2D([], [], color=TARGET_COLOUR, marker="x", mew=2, ls="",
                              label="target"))
    if velocity:
        handles.append(Line2D([], [], color=VELOCITY_COLOUR, lw=1.8, label="target velocity"))
    if obstacle:
        handles.append(Patch(facecolor=to_rgba(OBSTACLE_COLOUR, 0.3), edgecolor=OBSTACLE_COLOUR,
                             label="obstacle"))
    return handles


def finish_axes(ax: Axes, title: str | None = None, points: np.ndarray | None = None,
                margin: float = 0.25) -> None:
    """Equal axes in metres, a light grid, and limits that enclose ``points`` (..., 2)."""
    ax.set_aspect("equal", adjustable="box")
    if points is not None:
        p = np.asarray(points).reshape(-1, 2)
        p = p[np.all(np.isfinite(p), axis=1)]
        if p.size:
            lo, hi = p.min(0) - margin, p.max(0) + margin
            ax.set_xlim(lo[0], hi[0])
            ax.set_ylim(lo[1], hi[1])
    ax.grid(True, lw=0.4, alpha=0.5)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    if title:
        ax.set_title(title, fontsize=10)


# --------------------------------------------------------------------------- composite figures
def solution_figure(params: ArmParams, states: np.ndarray, history: Sequence[np.ndarray],
                    title: str, target: Sequence[float] | None = None,
                    velocity: Sequence[float] | None = None,
                    obstacle: Sequence[float] | None = None,
                    target_state: np.ndarray | None = None, n_poses: int = 11,
                    expert_states: np.ndarray | None = None,
                    expert_label: str = "expert optimum") -> Figure:
    """Thesis Fig. 3/4 layout: left, postures of the final solution; right, gripper paths.

    Args:
        params: arm parameters.
        states: final trajectory (N+1, 9).
        history: trajectories of every iteration (``state_history``).
        title: figure title (task, setup, iterations).
        target, velocity, obstacle: the task's gripper target, target velocity, obstacle.
        target_state: ``x_final`` of the reach_state task, drawn as a dashed posture.
        expert_states: another trajectory (the expert's) drawn dashed on the right panel.
        expert_label: its legend label.
    """
    states = np.asarray(states)
    history = list(history) if len(history) else [states]
    pts = [joint_positions(params, states[pose_indices(len(states), n_poses)]).reshape(-1, 2)]
    pts += [gripper_position(params, np.asarray(h)) for h in history]
    if expert_states is not None:
        pts.append(gripper_position(params, np.asarray(expert_states)))
    if target_state is not None:
        pts.append(joint_positions(params, np.asarray(target_state)))
    pts += scene_points(target, velocity, obstacle)
    allpts = np.concatenate(pts)
    width, height = np.ptp(allpts, axis=0) + 0.5
    panel_w = float(np.clip(4.4 * width / height, 4.0, 6.5))
    fig = new_figure((2 * panel_w + 1.2, 5.0))
    left, right = fig.subplots(1, 2)
    if target_state is not None:
        draw_target_pose(left, params, target_state)
    draw_arm_poses(left, params, states, n_poses)
    draw_scene(left, target, velocity, obstacle)
    finish_axes(left, f"arm, t = 0 .. {params.horizon:g} s (earlier paler)", allpts)
    draw_gripper_paths(right, params, history)
    if expert_states is not None:
        e = gripper_position(params, np.asarray(expert_states))
        right.plot(e[:, 0], e[:, 1], color="tab:orange", lw=2, ls="--", zorder=4)
    draw_scene(right, target, velocity, obstacle)
    finish_axes(right, f"gripper path, {len(history) - 1} iterations (earlier paler)", allpts)
    handles = [Line2D([], [], color=colormaps[PATH_CMAP](0.35), ls=":", label="initial"),
               Line2D([], [], color=colormaps[PATH_CMAP](0.7), label="iterations"),
               Line2D([], [], color="k", lw=2, label="final"),
               Line2D([], [], color="k", marker="o", mfc="w", ls="", label="start")]
    if expert_states is not None:
        handles.append(Line2D([], [], color="tab:orange", lw=2, ls="--", label=expert_label))
    handles += scene_handles(target is not None, velocity is not None and target is not None,
                             obstacle is not None)
    right.legend(handles=handles, fontsize=8, loc="best", framealpha=0.85)
    if target_state is not None:
        left.legend(fontsize=8, loc="best", framealpha=0.85)
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    return fig


def free_fall_figure(panels: Mapping[str, tuple[ArmParams, np.ndarray]],
                     n_poses: int = 11) -> Figure:
    """Fig. 2: free fall, one panel per ``label -> (params, states)``, earlier poses paler."""
    fig = new_figure((5.5 * len(panels), 3.6))
    axes = fig.subplots(1, len(panels), squeeze=False)
    for ax, (label, (params, states)) in zip(axes[0], panels.items()):
        draw_arm_poses(ax, params, states, n_poses)
        e = gripper_position(params, states)
        ax.plot(e[:, 0], e[:, 1], color="0.5", lw=0.8, zorder=1)
        r = params.reach
        finish_axes(ax, label, np.array([[-r, -r], [r, 0.3]]), margin=0.1)
    fig.suptitle(f"Fig. 2: free fall from theta = 0, t = 0 .. {params.horizon:g} s "
                 "(earlier paler)", fontsize=11)
    fig.tight_layout()
    return fig


def convergence_figure(panels: Mapping[str, Mapping[str, Sequence[float]]],
                       optimum: Mapping[str, float] | None = None) -> Figure:
    """Fig. 5: ``J`` per iteration for several starts (log ``y``), one column per setup.

    Args:
        panels: ``setup label -> {start label -> cost history}``.
        optimum: ``setup label -> best known J`` (the expert's); adds a dashed line and a second
            row with ``J - J*``.
    """
    rows = 2 if optimum else 1
    fig = new_figure((5.5 * len(panels), 3.6 * rows))
    axes = fig.subplots(rows, len(panels), squeeze=False)
    styles = ("o-", "s-", "^-", "v-", "D-", "x-")
    for c, (setup, curves) in enumerate(panels.items()):
        ax = axes[0, c]
        for (label, hist), st in zip(curves.items(), styles):
            ax.semilogy(np.arange(len(hist)), hist, st, ms=3, lw=1.2, label=label)
        if optimum:
            ax.axhline(optimum[setup], color="k", ls="--", lw=0.8, label="expert J*")
        ax.set_title(setup, fontsize=10)
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_xlabel("iteration")
        ax.set_ylabel("J")
        ax.grid(True, which="both", lw=0.3, alpha=0.5)
        ax.legend(fontsize=8)
        if optimum:
            ax2 = axes[1, c]
            for (label, hist), st in zip(curves.items(), styles):
                gap = np.asarray(hist, dtype=float) - optimum[setup]
                ax2.semilogy(np.arange(len(hist)), np.maximum(gap, 1e-8), st, ms=3, lw=1.2,
                             label=label)
            ax2.xaxis.set_major_locator(MaxNLocator(integer=True))
            ax2.set_xlabel("iteration")
            ax2.set_ylabel("J - J*")
            ax2.grid(True, which="both", lw=0.3, alpha=0.5)
    fig.suptitle("Fig. 5: convergence from zero control and from the warm starts", fontsize=11)
    fig.tight_layout()
    return fig


def save_figure(fig: Figure, path: str | os.PathLike[str], dpi: int = DPI) -> Path:
    """Write ``fig`` as a PNG atomically (temporary file in the same folder, ``os.replace``)."""
    path = Path(path)
    atomic_write(path, lambda tmp: fig.savefig(tmp, format="png", dpi=dpi))
    return path
