"""Evaluation on the suite: one episode of a row (:func:`run_episode`), the references the
scores are measured against (:func:`references`), every row on every episode and track
(:func:`evaluate`) and the per-task aggregates (:func:`summarize`).

Scores (docs/benchmark.md): per episode the cost ``J = -R`` (return ``R``, (3.5)), the
reference ``J*`` of the instance (stored in the suite, else solved here), the cost ratio
``J / J*`` (:func:`arm_env.train.metrics.cost_ratio`; 1 = optimal), the normalized score
``(J_zero - J) / (J_zero - J*)`` (zero policy = 0, the iLQR optimum of the nominal problem = 1),
the cost gap ``(J - J*) / J*`` and success (final gripper within the task's radius).
:func:`aggregate_policies` aggregates them per track and policy over runs x episodes
(:func:`arm_env.train.metrics.aggregate`: geometric median and log-IQM of ``J / J*`` and the
success rate with 95 % stratified bootstrap intervals, strata = tasks).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from arm_env.rollout import rollout_episode
from arm_env.tasks import Task
from arm_env.train import metrics
from arm_env.train.common import make_env
from arm_env.train.policies import NOMINAL_BOUND, PolicyEntry, builtin_entries
from arm_env.train.suite import has_references, suite_params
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
        ``(N + 1, 2)``, and ``episode``, the recorded :class:`~arm_env.rollout.Episode`
        itself (states, actions and per-step costs, for the probes that replay it).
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
            "path": np.asarray([i["gripper"] for i in episode.infos]), "episode": episode}


def references(suite: dict[str, Any]) -> dict[str, dict[str, float]]:
    """Per suite episode: the nominal iLQR optimum ``-J*`` and the zero policy's return.

    ``J*`` is the expert's (wide multi-start search, :func:`arm_env.baselines.expert.
    solve_expert`), the same plan the iLQR rows act on, so the undisturbed iLQR rows score 1.
    A suite that stores ``optimal_cost`` and ``zero_cost`` (v2) is read, not solved
    (``source``: ``"suite"``); otherwise (v1, the quick view at another ``dt``) both are
    computed here (``"solved"``).
    """
    if has_references(suite):
        return {ep["id"]: {"optimal_return": -float(ep["optimal_cost"]),
                           "zero_return": -float(ep["zero_cost"]), "source": "suite"}
                for ep in suite["episodes"]}
    from arm_env.baselines.expert import solve_expert

    params = suite_params(suite)
    zero = builtin_entries()[0]
    out = {}
    for ep in suite["episodes"]:
        task = Task.from_dict(ep["task"], params)
        sol = solve_expert(task, params)
        z = run_episode(zero, task, ep["seed"], "nominal", suite["env"])
        out[ep["id"]] = {"optimal_return": -float(sol.cost), "zero_return": z["return"],
                         "source": "solved"}
    return out


def score_episode(ret: float, ref: dict[str, Any]) -> dict[str, float]:
    """The scores of one episode of return ``ret`` against its references ``ref``
    (:func:`references`): ``cost`` ``J``, ``optimal_cost`` ``J*``, ``cost_ratio``,
    ``normalized_score`` and ``cost_gap_pct``."""
    opt, zero = float(ref["optimal_return"]), float(ref["zero_return"])
    J, J_star = -float(ret), -opt
    return {"cost": J, "optimal_cost": J_star,
            "cost_ratio": float(metrics.cost_ratio(max(J, 0.0), J_star)),
            "normalized_score": (float(ret) - zero) / (opt - zero),
            "cost_gap_pct": 100.0 * (float(ret) - opt) / opt}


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
            for ep in suite["episodes"]
            if entry.tasks is None or ep["task"]["name"] in entry.tasks]
    for track, entry, ep in tqdm(jobs, desc="leaderboard", unit="ep", disable=not progress,
                                 dynamic_ncols=True):
        task = Task.from_dict(ep["task"], params)
        res = run_episode(entry, task, ep["seed"], track, suite["env"])
        records.append({
            "track": track, "policy": entry.name, "task": task.name, "episode": ep["id"],
            "run": entry.run, "return": res["return"],
            **score_episode(res["return"], refs[ep["id"]]),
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
            "median_ratio": metrics.median_ratio([r["cost_ratio"] for r in rs]),
            "iqm_ratio": metrics.iqm_ratio([r["cost_ratio"] for r in rs]),
            "wall_s_per_episode": float(np.mean([r["wall_s"] for r in rs])),
        })
    return rows



def fill_scores(records: list[dict[str, Any]], refs: dict[str, Any]) -> list[dict[str, Any]]:
    """Records of an older version (no ``cost_ratio``) with the scores of
    :func:`score_episode` added (in place; also returned), so ``--redraw`` still works."""
    for r in records:
        if "cost_ratio" not in r:
            r.update(score_episode(r["return"], refs[r["episode"]]))
        r.setdefault("run", 0)
    return records


def ratio_matrix(records: list[dict[str, Any]]) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """The records of one track and policy as ``(runs, episodes)`` matrices of cost ratios
    and successes (runs = training seeds, ``record["run"]``), and the task of each episode
    column (the strata). Every run must have every episode."""
    runs = sorted({int(r.get("run", 0)) for r in records})
    episodes = list(dict.fromkeys(r["episode"] for r in records))
    col = {e: j for j, e in enumerate(episodes)}
    row = {k: i for i, k in enumerate(runs)}
    ratios = np.full((len(runs), len(episodes)), np.nan)
    succ = np.zeros((len(runs), len(episodes)), dtype=bool)
    tasks = [""] * len(episodes)
    for r in records:
        i, j = row[int(r.get("run", 0))], col[r["episode"]]
        ratios[i, j], succ[i, j], tasks[j] = r["cost_ratio"], bool(r["success"]), r["task"]
    if np.isnan(ratios).any():
        raise ValueError("every run of a row needs every episode for the aggregates")
    return ratios, succ, tasks


def aggregate_policies(records: list[dict[str, Any]], n_boot: int = metrics.DEFAULT_N_BOOT,
                       seed: int = 0) -> list[dict[str, Any]]:
    """Per (track, policy): :func:`arm_env.train.metrics.aggregate` of ``J / J*`` and success
    over runs x episodes (strata = tasks, seeded bootstrap: the same records give the same
    intervals), and the mean normalized score (the old headline, a secondary column)."""
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in records:
        groups.setdefault((r["track"], r["policy"]), []).append(r)
    out = []
    for (track, policy), rs in groups.items():
        ratios, succ, tasks = ratio_matrix(rs)
        agg = metrics.aggregate(ratios, succ, tasks, rng=seed, n_boot=n_boot)
        out.append({"track": track, "policy": policy, **agg,
                    "normalized_score_mean": float(np.mean([r["normalized_score"]
                                                            for r in rs]))})
    return out
