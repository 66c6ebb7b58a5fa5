"""Evaluation on the suite: one episode of a row (:func:`run_episode`), the references the
scores are measured against (:func:`references`), every row on every episode and track
(:func:`evaluate`) and the per-task aggregates (:func:`summarize`).

Scores (docs/benchmark.md): return ``R = -J`` (3.5); normalized score ``(R - R_zero) /
(R_ilqr - R_zero)`` per episode (zero policy = 0, the iLQR optimum of the nominal problem = 1);
cost gap ``(J - J*) / J*``; success = final gripper within the task's radius.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from arm_env.rollout import rollout_episode
from arm_env.tasks import Task
from arm_env.train.common import make_env
from arm_env.train.policies import NOMINAL_BOUND, PolicyEntry, builtin_entries
from arm_env.train.suite import suite_params
from arm_env.train.wrappers import ROBUSTNESS_TRACKS

PERTURBED_BOUND = 1e9
"""The env's action bound on the perturbed tracks: the wrappers' corrected actions must pass
unclipped (every row's own actions are still clipped to :data:`NOMINAL_BOUND`)."""


def _clip(action: Any) -> np.ndarray:
    """A row's action as 3 float64 torque rates within the nominal bound."""
    return np.clip(np.asarray(action, dtype=np.float64).reshape(3), -NOMINAL_BOUND,
                   NOMINAL_BOUND)


def run_episode(entry: PolicyEntry, task: Any, seed: int, track: str,
                env_cfg: dict[str, Any]) -> dict[str, Any]:
    """One episode of ``entry`` on ``task`` and ``track`` (:func:`arm_env.rollout.
    rollout_episode`; a row with a coarser ``control_dt`` holds each action, every action
    clipped to :data:`~arm_env.train.policies.NOMINAL_BOUND`).

    Returns:
        ``return``, ``success``, ``distance`` and ``diverged`` (of the last step), ``wall_s``
        (the policy's construction included) and ``path``, the gripper at every step
        ``(N + 1, 2)``.
    """
    wrap = ROBUSTNESS_TRACKS[track]
    kwargs = {"task": task, "observation": entry.observation, "dt": env_cfg["dt"],
              "horizon": env_cfg["horizon"],
              "action_bound": NOMINAL_BOUND if wrap is None else PERTURBED_BOUND}
    env = make_env(**kwargs)
    if wrap is not None:
        env = wrap(env)
    dt = env_cfg["dt"]
    repeat = max(1, round(entry.control_dt / dt)) if entry.control_dt else 1
    t0 = time.perf_counter()
    try:
        episode = rollout_episode(env, entry.make(env), seed=seed, action_repeat=repeat,
                                  transform=_clip, record=True)
    finally:
        env.close()
    info = episode.final_info
    return {"return": episode.total_return, "success": bool(info.get("is_success", False)),
            "distance": float(info.get("distance", np.nan)), "wall_s": time.perf_counter() - t0,
            "diverged": bool(info.get("diverged", False)),
            "path": np.asarray([i["gripper"] for i in episode.infos])}


def references(suite: dict[str, Any]) -> dict[str, dict[str, float]]:
    """Per suite episode: the nominal iLQR optimum ``-J*`` and the zero policy's return.

    ``J*`` is the expert's (multi-start best, :func:`arm_env.baselines.expert.solve_expert`),
    the same plan the iLQR rows act on, so the undisturbed iLQR rows score exactly 1.
    """
    from arm_env.baselines.expert import solve_expert

    params = suite_params(suite)
    zero = builtin_entries()[0]
    out = {}
    for ep in suite["episodes"]:
        task = Task.from_dict(ep["task"], params)
        sol = solve_expert(task, params)
        z = run_episode(zero, task, ep["seed"], "nominal", suite["env"])
        out[ep["id"]] = {"optimal_return": -float(sol.cost), "zero_return": z["return"]}
    return out


def evaluate(entries: Sequence[PolicyEntry], suite: dict[str, Any],
             tracks: Sequence[str] = tuple(ROBUSTNESS_TRACKS), progress: bool = True
             ) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """Run every policy on every suite episode and track.

    Returns:
        per-episode records and the references of :func:`references`.
    """
    from tqdm.auto import tqdm

    refs = references(suite)
    params = suite_params(suite)
    records = []
    jobs = [(track, entry, ep) for track in tracks for entry in entries
            for ep in suite["episodes"]]
    for track, entry, ep in tqdm(jobs, desc="leaderboard", unit="ep", disable=not progress,
                                 dynamic_ncols=True):
        task = Task.from_dict(ep["task"], params)
        res = run_episode(entry, task, ep["seed"], track, suite["env"])
        ref = refs[ep["id"]]
        opt, zero = ref["optimal_return"], ref["zero_return"]
        records.append({
            "track": track, "policy": entry.name, "task": task.name, "episode": ep["id"],
            "return": res["return"], "normalized_score": (res["return"] - zero) / (opt - zero),
            "cost_gap_pct": 100.0 * (res["return"] - opt) / opt,
            "success": res["success"], "distance": res["distance"],
            "diverged": res["diverged"], "wall_s": res["wall_s"], "path": res["path"],
        })
    return records, refs


def summarize(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Aggregate per (track, policy, task)."""
    groups: dict[tuple[str, str, str], list[dict[str, Any]]] = {}
    for r in records:
        groups.setdefault((r["track"], r["policy"], r["task"]), []).append(r)
    rows = []
    for (track, policy, task), rs in groups.items():
        ret = np.array([r["return"] for r in rs])
        rows.append({
            "track": track, "policy": policy, "task": task, "episodes": len(rs),
            "return_mean": float(ret.mean()), "return_std": float(ret.std()),
            "normalized_score": float(np.mean([r["normalized_score"] for r in rs])),
            "success_pct": 100.0 * float(np.mean([r["success"] for r in rs])),
            "cost_gap_pct": float(np.mean([r["cost_gap_pct"] for r in rs])),
            "wall_s_per_episode": float(np.mean([r["wall_s"] for r in rs])),
        })
    return rows

