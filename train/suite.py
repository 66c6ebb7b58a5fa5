"""The leaderboard's frozen evaluation suites: generating one once, loading it, its quick subset.

A suite file lists task instances with all their parameters (so the suite does not move when
the task defaults change) and a reset seed per instance. It was drawn once by
:func:`generate_suite` (``arm-rod leaderboard --generate-suite --suite-version V``, which
refuses to overwrite a file) and is committed; a new suite is a new version file
(docs/benchmark.md, "The suite"). An instance is stored as :meth:`arm_env.tasks.Task.to_dict`
and read back with :meth:`~arm_env.tasks.Task.from_dict`.

* ``train/eval_suite_v1.json``: 4 instances per task at ``dt = 1e-3``, obstacles drawn on the
  start-target segment (``obstacle_placement="segment"``), no stored references. Still
  loadable.
* ``train/eval_suite_v2.json``: 20 instances per task at the RL-ready ids' ``dt = 1e-2``,
  obstacles on the last part of the approximate optimal path (``obstacle_placement=
  "approach"``; the barrier-free optimum enters 89 % of them,
  ``results/obstacle_relevance.approach.md``), each with its references stored beside it
  (:func:`add_references`): ``optimal_cost`` (``J*``, the wide multi-start expert
  :func:`arm_env.baselines.expert.solve_expert` at the suite's ``dt``, checked against IPOPT
  and L-BFGS on every instance by ``scripts/verify_expert_search.py --suite``; where any
  method found a lower ``J`` (5 of 100), that one, with ``optimal_source`` and
  ``expert_cost``) and ``zero_cost`` (``J`` of the zero policy on the same instance and reset
  seed). Still loadable.
* ``train/eval_suite_v3.json`` (:data:`SUITE_PATH`, the leaderboard's default): v2 with the
  obstacles placed closer to the target and larger (``obstacle_placement="close"``, entered
  by the barrier-free optimum more often: ``results/obstacle_relevance.md``). It is drawn
  with v2's base seed, so its 60 instances without an obstacle are v2's, and their verified
  references are carried over (:data:`SUITE_CARRY`: an instance whose task and reset seed
  equal the earlier version's keeps that version's ``optimal_cost``, ``optimal_source``,
  ``expert_cost`` and ``zero_cost``); the 40 obstacle instances are new, with references
  computed and verified as v2's were (``results/expert_search_suite_v3.md``).

**Seeds disjoint from training.** The suite's base seeds (:data:`SUITE_SEEDS`, 20 240 601 and
20 261 215 (v2 and v3)) lie far above every base seed training uses: demonstrations reset
episode ``i`` with ``SeedSequence([s + 1, i])`` for the training seed ``s`` (``--seed``,
default 0), PPO seeds its ``n_envs`` training envs ``s .. s + n_envs - 1`` and its evaluation env
``s + 10 000``. A suite instance is drawn from ``default_rng([suite_seed, task, i])`` and
reset with ``SeedSequence([suite_seed, 1000 task + i])``; no training seed below 10^6 shares
a base seed with a suite, and the test of the suite checks that no suite reset seed equals a
demonstration reset seed of training seeds 0-9 (1000 episodes each).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from arm_env.train.common import episode_seed, require_file

SUITE_V1_PATH = Path(__file__).with_name("eval_suite_v1.json")
SUITE_V2_PATH = Path(__file__).with_name("eval_suite_v2.json")
SUITE_V3_PATH = Path(__file__).with_name("eval_suite_v3.json")
SUITE_PATH = SUITE_V3_PATH
"""The leaderboard's default suite."""
SUITE_SEEDS = {1: 20_240_601, 2: 20_261_215, 3: 20_261_215}
"""Base seed of each suite version."""
SUITE_PER_TASK = {1: 4, 2: 20, 3: 20}
QUICK_TASKS = ("reach_point", "obstacle")
QUICK_DT = 1e-2
SUITE_DT = {1: 1e-3, 2: 1e-2, 3: 1e-2}
"""Control step of each suite version [s]: v2 acts at the RL-ready ids' ``dt = 1e-2``, so a
policy trained there is scored on the problem it learned."""
SUITE_HORIZON = 1.0
SUITE_PLACEMENT = {1: "segment", 2: "approach", 3: "close"}
"""Obstacle placement (:func:`arm_env.tasks.sample_task`) of each suite version."""
SUITE_CARRY = {3: 2}
"""Version whose references a version carries over for identical instances (same task and
reset seed): v3 keeps v2's verified ``J*`` of the 60 instances without an obstacle."""
CARRIED_KEYS = ("optimal_cost", "optimal_source", "expert_cost", "optimal_wall_s", "zero_cost")


def generate_suite(version: int = 2, per_task: int | None = None, seed: int | None = None
                   ) -> dict[str, Any]:
    """Draw ``per_task`` instances of every task with :func:`~arm_env.tasks.sample_task`
    (seeded), each with its reset seed; no references (see :func:`add_references`).

    ``per_task`` and ``seed`` default to the version's (:data:`SUITE_PER_TASK`,
    :data:`SUITE_SEEDS`); the control step and the obstacle placement are the version's
    (:data:`SUITE_DT`, :data:`SUITE_PLACEMENT`).
    """
    from arm_env.tasks import TASK_NAMES, sample_task

    if version not in SUITE_SEEDS:
        raise ValueError(f"suite version must be one of {sorted(SUITE_SEEDS)}, got {version!r}")
    per_task = SUITE_PER_TASK[version] if per_task is None else int(per_task)
    seed = SUITE_SEEDS[version] if seed is None else int(seed)
    episodes = []
    for t, name in enumerate(TASK_NAMES):
        for i in range(per_task):
            rng = np.random.default_rng([seed, t, i])
            task = sample_task(name, rng, obstacle_placement=SUITE_PLACEMENT[version])
            episodes.append({"id": f"{name}-{i}", "task": task.to_dict(),
                             "seed": episode_seed(seed, 1000 * t + i)})
    suite = {"name": "ArmHoldingRod evaluation suite", "version": version,
             "generated_by": f"arm_env.train.suite.generate_suite(version={version}, "
                             f"per_task={per_task}, seed={seed})",
             "per_task": per_task,
             "env": {"dt": SUITE_DT[version], "horizon": SUITE_HORIZON},
             "placement": SUITE_PLACEMENT[version], "episodes": episodes}
    if per_task < SUITE_PER_TASK[version]:
        suite["note"] = (f"reduced: {per_task} of the planned {SUITE_PER_TASK[version]} "
                         f"instances per task (the references' solve time); the draws are "
                         f"the first {per_task} per task of the full suite, which "
                         f"generate_suite({version}) extends with identical instances")
    return suite


def add_references(suite: dict[str, Any], progress: bool = True,
                   on_episode: Callable[[dict[str, Any]], None] | None = None
                   ) -> dict[str, Any]:
    """Store ``optimal_cost`` (``J*`` of :func:`~arm_env.baselines.expert.solve_expert`, the
    wide search, at the suite's ``dt``) and ``zero_cost`` (``J`` of the zero policy) in every
    episode of ``suite`` that lacks them (in place; also returned), and the source and wall
    time in ``suite["references"]``. ``on_episode`` is called after each episode (e.g. to
    checkpoint)."""
    from arm_env.baselines.expert import solve_expert
    from arm_env.tasks import Task
    from arm_env.train.evaluation import run_episode
    from arm_env.train.policies import builtin_entries

    params = suite_params(suite)
    zero = builtin_entries()[0]
    t_all = time.perf_counter()
    for k, ep in enumerate(suite["episodes"]):
        if "optimal_cost" in ep and "zero_cost" in ep:
            continue
        task = Task.from_dict(ep["task"], params)
        t0 = time.perf_counter()
        sol = solve_expert(task, params, cache=False)
        ep["optimal_cost"] = float(sol.cost)
        ep["optimal_source"] = "expert"
        ep["optimal_wall_s"] = round(time.perf_counter() - t0, 2)
        ep["zero_cost"] = -float(run_episode(zero, task, ep["seed"], "nominal",
                                             suite["env"])["return"])
        if progress:
            print(f"[{k + 1}/{len(suite['episodes'])}] {ep['id']}: J* = "
                  f"{ep['optimal_cost']:.6g}, J_zero = {ep['zero_cost']:.6g} "
                  f"({ep['optimal_wall_s']:.1f} s)", flush=True)
        if on_episode is not None:
            on_episode(ep)
    suite["references"] = {
        "optimal_cost": "arm_env.baselines.expert.solve_expert(task, params) (search='wide', "
                        "multi-start iLQR/DDP) at the suite's dt; checked against IPOPT and "
                        "L-BFGS on every instance by scripts/verify_expert_search.py --suite "
                        f"(results/expert_search_suite_v{suite['version']}.md)",
        "optimal_source": OPTIMAL_SOURCE,
        "zero_cost": "J of the zero policy (no torque change) on the instance and reset seed",
        "wall_s": suite.get("references", {}).get("wall_s", 0.0)
        + (time.perf_counter() - t_all)}
    return suite


OPTIMAL_SOURCE = (
    "'expert': optimal_cost is solve_expert's J; otherwise the method that found a lower J "
    "(IPOPT or L-BFGS from some start; store_lower_optimum), and expert_cost is the "
    "expert's J")
"""What an episode's ``optimal_source`` says (stored in ``suite["references"]``)."""
LOWER_TOL = 1e-6
"""Relative margin by which a ``J`` must be below the stored ``optimal_cost`` to replace it."""


def store_lower_optimum(suite: dict[str, Any], found: dict[str, tuple[float, str]]
                        ) -> list[str]:
    """Lower the stored ``J*`` of the episodes in ``found`` (id -> ``(J, source)``) where
    ``J`` is below ``optimal_cost`` by more than :data:`LOWER_TOL` relative (in place; never
    raises one): ``optimal_cost = J``, ``optimal_source = source``, ``expert_cost`` keeps the
    expert's. Returns the ids changed. The caller writes the file (``write_json``)."""
    changed = []
    for ep in suite["episodes"]:
        if ep["id"] not in found:
            continue
        J, source = found[ep["id"]]
        stored = float(ep["optimal_cost"])
        if np.isfinite(J) and (stored - J) / stored > LOWER_TOL:
            if ep.get("optimal_source", "expert") == "expert":
                ep["expert_cost"] = stored
            ep["optimal_cost"], ep["optimal_source"] = float(J), source
            changed.append(ep["id"])
    suite.setdefault("references", {})["optimal_source"] = OPTIMAL_SOURCE
    return changed


def has_references(suite: dict[str, Any]) -> bool:
    """Whether every episode stores ``optimal_cost`` and ``zero_cost`` valid at the suite's
    ``dt`` (a quick view at another ``dt`` does not)."""
    return not suite.get("quick") and all(
        "optimal_cost" in ep and "zero_cost" in ep for ep in suite["episodes"])


def load_suite(path: str | Path = SUITE_PATH, quick: bool = False) -> dict[str, Any]:
    """The suite (any version); ``quick``: the first instance of :data:`QUICK_TASKS` at
    ``dt = 1e-2`` (its stored references do not hold there and are dropped).

    Raises:
        FileNotFoundError: ``path`` does not exist.
        ValueError: it is not a suite (JSON with ``version``, ``env`` and ``episodes``).
    """
    path = require_file(path, "evaluation suite")
    try:
        suite = json.loads(path.read_text(encoding="utf-8"))
    except (ValueError, UnicodeDecodeError) as exc:
        raise ValueError(f"evaluation suite {path} is not valid JSON ({exc})") from None
    if not isinstance(suite, dict) or not isinstance(suite.get("episodes"), list) or not \
            suite["episodes"] or not isinstance(suite.get("env"), dict) or "version" not in suite:
        raise ValueError(f"evaluation suite {path} lacks 'version', 'env' or a non-empty "
                         f"'episodes' list")
    for ep in suite["episodes"]:
        for key in ("optimal_cost", "zero_cost"):
            if key in ep and not (isinstance(ep[key], int | float) and np.isfinite(ep[key])
                                  and ep[key] > 0):
                raise ValueError(f"evaluation suite {path}: episode {ep.get('id')!r} has "
                                 f"{key} = {ep[key]!r} (must be a finite cost > 0)")
    if quick:
        first = [{k: v for k, v in ep.items() if k not in ("optimal_cost", "zero_cost",
                                                            "optimal_wall_s")}
                 for name, ep in first_instances(suite).items() if name in QUICK_TASKS]
        suite = {**suite, "episodes": first,
                 "env": {**suite["env"], "dt": QUICK_DT}, "quick": True}
    return suite


def suite_params(suite: dict[str, Any]) -> Any:
    """The :class:`~arm_env.params.ArmParams` of the suite's ``env`` (``dt``, ``horizon``)."""
    from arm_env.params import ArmParams

    return ArmParams(dt=suite["env"]["dt"], horizon=suite["env"]["horizon"])


def first_instances(suite: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """The first suite episode of each task, by task name (suite order)."""
    firsts: dict[str, dict[str, Any]] = {}
    for ep in suite["episodes"]:
        firsts.setdefault(ep["task"]["name"], ep)
    return firsts


def carry_references(suite: dict[str, Any], earlier: dict[str, Any]) -> list[str]:
    """Copy :data:`CARRIED_KEYS` from ``earlier`` into every episode of ``suite`` whose task
    and reset seed equal an ``earlier`` episode's at the same ``env`` (in place). Returns the
    ids carried; the suite's ``carried_from`` names the version and those ids."""
    if earlier.get("env") != suite["env"]:
        return []
    old = {(json.dumps(ep["task"], sort_keys=True), ep["seed"]): ep
           for ep in earlier["episodes"]}
    carried = []
    for ep in suite["episodes"]:
        match = old.get((json.dumps(ep["task"], sort_keys=True), ep["seed"]))
        if match is not None and "optimal_cost" in match and "zero_cost" in match:
            ep.update({k: match[k] for k in CARRIED_KEYS if k in match})
            carried.append(ep["id"])
    if carried:
        suite["carried_from"] = {"version": earlier["version"], "ids": carried}
    return carried


def write_suite(path: str | Path, version: int = 2, per_task: int | None = None,
                seed: int | None = None, progress: bool = True) -> Path:
    """Generate a suite with its references and write it to ``path`` atomically (refuses
    to overwrite). The references are checkpointed to ``path.partial`` after each episode
    and resumed from there."""
    from arm_env.train.common import write_json

    path = Path(path)
    if path.exists():
        raise FileExistsError(f"{path} exists; a new suite needs a new version file")
    suite = generate_suite(version, per_task, seed)
    if version in SUITE_CARRY:
        carried = carry_references(suite, load_suite(path.with_name(
            f"eval_suite_v{SUITE_CARRY[version]}.json")))
        if progress:
            print(f"carried the references of {len(carried)} identical instances from suite "
                  f"v{SUITE_CARRY[version]}", flush=True)
    partial = path.with_name(path.name + ".partial")
    if partial.is_file():
        done = {ep["id"]: ep for ep in json.loads(partial.read_text())["episodes"]}
        for ep in suite["episodes"]:
            old = done.get(ep["id"])
            if old and old["task"] == ep["task"] and old["seed"] == ep["seed"]:
                ep.update({k: old[k] for k in ("optimal_cost", "zero_cost", "optimal_wall_s")
                           if k in old})
    add_references(suite, progress, on_episode=lambda ep: write_json(partial, suite))
    write_json(path, suite)
    partial.unlink(missing_ok=True)
    return path
