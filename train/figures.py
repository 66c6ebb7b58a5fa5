"""The leaderboard's figures: gripper paths on the scene of each task (:func:`plot_paths`),
normalized scores (:func:`plot_scores`) and PPO training curves (:func:`plot_ppo_curves`).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from arm_env.tasks import Task
from arm_env.train.common import save_figure
from arm_env.train.policies import PolicyEntry
from arm_env.train.suite import first_instances, suite_params

_ILQR_STYLES = {"ilqr-open": dict(color="#1f77b4", lw=4.0, alpha=0.35, ls="-"),
                "ilqr-closed": dict(color="#1f77b4", lw=1.6, alpha=1.0, ls="--"),
                "ilqr-receding": dict(color="#17becf", lw=1.6, alpha=1.0, ls=":")}


def _styles(names: Sequence[str]) -> dict[str, dict[str, Any]]:
    """A fixed line style per policy: iLQR in blues (their nominal paths coincide, so they
    differ by width and dash), BC rows in oranges/reds by demo count, PPO green, others grey
    or tab10 colours."""
    import matplotlib

    out: dict[str, dict[str, Any]] = {}
    bcs = [n for n in names if n.startswith("bc-")]
    reds = matplotlib.colormaps["YlOrRd"]
    others = iter(["#9467bd", "#8c564b", "#e377c2", "#bcbd22", "#7f7f7f", "#d62728"] * 4)
    for n in names:
        if n in _ILQR_STYLES:
            out[n] = dict(_ILQR_STYLES[n])
        elif n == "zero":
            out[n] = dict(color="#555555", lw=1.4, alpha=1.0, ls="-")
        elif n == "random":
            out[n] = dict(color="#aaaaaa", lw=0.8, alpha=0.8, ls="-")
        elif n in bcs:
            frac = 0.45 + 0.5 * (bcs.index(n) / max(1, len(bcs) - 1))
            out[n] = dict(color=reds(frac), lw=1.1, alpha=0.9, ls="-")
        elif n == "ppo":
            out[n] = dict(color="#2ca02c", lw=1.3, alpha=0.9, ls="-")
        else:
            out[n] = dict(color=next(others), lw=1.2, alpha=0.9, ls="-")
    return out


def plot_paths(records: list[dict[str, Any]], suite: dict[str, Any], path: Path,
               names: Sequence[str] | None = None, track: str = "nominal") -> Path:
    """Gripper paths of every policy (but ``random``) on the first instance of each task.

    One panel per task (3 per row) on the task's scene (:func:`arm_env.baselines.plots.
    draw_scene`: target, velocity arrow, obstacle, the reachable workspace of radius arm + rod
    length as the axis limits), the start as a circle; one shared legend.
    """
    from arm_env.baselines import plots

    firsts = first_instances(suite)
    params = suite_params(suite)
    reach = float(sum(params.lengths))
    names = list(names) if names is not None else list(dict.fromkeys(
        r["policy"] for r in records))
    names = [n for n in names if n != "random"]
    styles = _styles(names)
    n = len(firsts)
    cols = min(3, n)
    rows_ = -(-(n + 1) // cols)
    fig = plots.new_figure((3.6 * cols, 3.6 * rows_))
    fig.set_layout_engine("constrained")
    flat = list(fig.subplots(rows_, cols, squeeze=False).flat)
    handles: dict[str, Any] = {}
    drawn = {"velocity": False, "obstacle": False}
    for ax, (name, ep) in zip(flat, firsts.items()):
        task = Task.from_dict(ep["task"], params)
        plots.draw_scene(ax, task.target_point, task.target_velocity, task.obstacle,
                         workspace=reach)
        drawn["velocity"] |= task.target_velocity is not None
        drawn["obstacle"] |= task.obstacle is not None
        by_policy = {r["policy"]: r for r in records
                     if r["track"] == track and r["episode"] == ep["id"]}
        start = None
        for p in names:
            r = by_policy.get(p)
            if r is None:
                continue
            (line,) = ax.plot(r["path"][:, 0], r["path"][:, 1], **styles[p], label=p)
            handles.setdefault(p, line)
            start = r["path"][0]
        if start is not None:
            handles.setdefault("start", ax.plot(*start, "ko", ms=5, mfc="white", zorder=6,
                                                label="start")[0])
        ax.set_title(f"{name} ({ep['id']})", fontsize=10)
        ax.set_xlim(-reach - 0.2, reach + 0.2)
        ax.set_ylim(-reach - 0.2, reach + 0.2)
        ax.set_aspect("equal")
        ax.tick_params(labelsize=8)
        ax.grid(alpha=0.3)
    for ax in flat[n:]:
        ax.axis("off")
    for h in plots.scene_handles(True, drawn["velocity"], drawn["obstacle"]):
        handles[h.get_label()] = h
    legend_ax = flat[n] if n < len(flat) else flat[-1]
    legend_ax.legend(list(handles.values()), list(handles), loc="center", fontsize=9,
                     frameon=False, title=f"gripper paths, {track} track\n(nominal iLQR "
                     "rows coincide)")
    return save_figure(fig, path, dpi=100)


def plot_scores(rows: list[dict[str, Any]], entries: Sequence[PolicyEntry], path: Path,
                floor: float = -1.0) -> Path:
    """Bar chart of normalized scores: one panel per track, per policy one bar per task.

    Bars below ``floor`` are cut there, hatched and labelled with their value; the black
    diamond is the mean over tasks (also cut at ``floor``).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tracks = list(dict.fromkeys(r["track"] for r in rows))
    tasks = list(dict.fromkeys(r["task"] for r in rows))
    names = [e.name for e in entries]
    colors = matplotlib.colormaps["tab10"]
    score = {(r["track"], r["policy"], r["task"]): r["normalized_score"] for r in rows}
    fig, axes = plt.subplots(len(tracks), 1, figsize=(max(7.0, 1.05 * len(names) + 2.5),
                                                      2.9 * len(tracks)),
                             constrained_layout=True, squeeze=False, sharex=True)
    width = 0.8 / len(tasks)
    x = np.arange(len(names))
    for ax, track in zip(axes[:, 0], tracks):
        for j, task in enumerate(tasks):
            vals = np.array([score.get((track, p, task), np.nan) for p in names])
            pos = x + (j - (len(tasks) - 1) / 2) * width
            cut = vals < floor
            ax.bar(pos, np.where(cut, floor, vals), width, color=colors(j), label=task,
                   hatch=None)
            if cut.any():
                ax.bar(pos[cut], np.full(cut.sum(), floor), width, color=colors(j),
                       hatch="////", edgecolor="white", lw=0)
                for xp, v in zip(pos[cut], vals[cut]):
                    ax.text(xp, floor + 0.04, f"{v:.3g}", rotation=90, ha="center",
                            va="bottom", fontsize=7, color="black",
                            bbox=dict(boxstyle="round,pad=0.1", fc="white", ec="none",
                                      alpha=0.8))
        means = np.array([np.nanmean([score.get((track, p, t), np.nan) for t in tasks])
                          for p in names])
        ax.plot(x, np.maximum(means, floor), "kD", ms=5, label="mean over tasks")
        ax.axhline(1.0, color="k", lw=0.8, ls="--")
        ax.axhline(0.0, color="k", lw=0.6)
        ax.set_ylim(floor - 0.08, 1.2)
        ax.set_ylabel("normalized score")
        ax.set_title(f"{track} (zero policy = 0, nominal iLQR optimum = 1; bars cut at "
                     f"{floor:g}, hatched, value printed)", fontsize=9)
        ax.grid(axis="y", alpha=0.3)
    axes[0, 0].legend(fontsize=7, ncol=len(tasks) + 1, loc="lower center",
                      bbox_to_anchor=(0.5, 1.12), frameon=False)
    axes[-1, 0].set_xticks(x, names, rotation=20)
    try:
        return save_figure(fig, path, dpi=100)
    finally:
        plt.close(fig)


def plot_ppo_curves(work: Path, tasks: Sequence[str], path: Path) -> Path | None:
    """PPO training curves of the per-task models under ``work/ppo`` (``None`` if none)."""
    curves = {t: json.loads((work / "ppo" / t / "curve.json").read_text()) for t in tasks
              if (work / "ppo" / t / "curve.json").exists()}
    if not curves:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(curves)
    cols = min(3, n)
    rows_ = -(-n // cols)
    fig, axes = plt.subplots(rows_, cols, figsize=(3.8 * cols, 3.0 * rows_),
                             constrained_layout=True, squeeze=False)
    for ax, (task, c) in zip(axes.flat, curves.items()):
        if c["train_return"]:
            ax.plot(c["train_timesteps"], c["train_return"], ".", ms=1.5, alpha=0.25,
                    color="C0", label="training episodes")
            k = max(1, len(c["train_return"]) // 30)
            smooth = np.convolve(c["train_return"], np.ones(k) / k, mode="valid")
            ax.plot(c["train_timesteps"][k - 1:], smooth, "-", lw=1.2, color="C0",
                    label=f"training, running mean of {k}")
        if c["eval_return"]:
            ax.plot(c["eval_timesteps"], c["eval_return"], "o-", ms=3, color="C1",
                    label="evaluation mean")
        ax.set_yscale("symlog", linthresh=10.0)
        ax.set_title(task, fontsize=10)
        ax.set_xlabel("timesteps", fontsize=8)
        ax.set_ylabel("return = -J", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    axes[0, 0].legend(fontsize=7, loc="lower right")
    metas = [work / "ppo" / t / "meta.json" for t in curves]
    dts = {json.loads(m.read_text()).get("control_dt") for m in metas if m.exists()}
    dt_txt = ", ".join(f"{d:g}" for d in sorted(d for d in dts if d)) or "?"
    fig.suptitle(f"PPO training curves (random task instances, control dt = {dt_txt} s)",
                 fontsize=10)
    try:
        return save_figure(fig, path, dpi=100)
    finally:
        plt.close(fig)



def plot_profiles(records: list[dict[str, Any]], names: Sequence[str], track: str,
                  path: Path) -> Path:
    """Performance profiles of ``track``: per policy the fraction of episodes (runs x suite
    instances) with ``J / J* <= tau`` against ``tau`` on a log axis, with a 95 % stratified
    bootstrap band (strata = tasks; :func:`arm_env.train.metrics.plot_performance_profiles`,
    drawn as rliable draws them)."""
    from arm_env.train import metrics
    from arm_env.train.evaluation import ratio_matrix

    profiles, strata = {}, {}
    for name in names:
        rs = [r for r in records if r["track"] == track and r["policy"] == name]
        if rs:
            profiles[name], _, strata[name] = ratio_matrix(rs)
    n_ep = next(iter(profiles.values())).shape[1] if profiles else 0
    return metrics.plot_performance_profiles(
        profiles, path, strata=strata, rng=0,
        taus=np.logspace(0.0, 6.0, 241),
        title=f"Performance profiles, {track} track ({n_ep} suite instances)")
