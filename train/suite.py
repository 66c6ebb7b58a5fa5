"""The leaderboard's frozen evaluation suite: generating it once, loading it, its quick subset.

``train/eval_suite_v1.json`` lists task instances with all their parameters (so the suite does
not move when the task defaults change) and a reset seed per instance. It was drawn once by
:func:`generate_suite` (``arm-rod leaderboard --generate-suite``, which refuses to overwrite a
version) and is committed; a new suite is a new version file (docs/benchmark.md, "The
suite"). An instance is stored as :meth:`arm_env.tasks.Task.to_dict` and read back with
:meth:`~arm_env.tasks.Task.from_dict`.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from arm_env.train.common import episode_seed, require_file

SUITE_PATH = Path(__file__).with_name("eval_suite_v1.json")
QUICK_TASKS = ("reach_point", "obstacle")
QUICK_DT = 1e-2


def generate_suite(version: int = 1, per_task: int = 4, seed: int = 20_240_601) -> dict[str, Any]:
    """Draw ``per_task`` instances of every task with :func:`~arm_env.tasks.sample_task`
    (seeded), each with its reset seed."""
    from arm_env.tasks import TASK_NAMES, sample_task

    episodes = []
    for t, name in enumerate(TASK_NAMES):
        for i in range(per_task):
            rng = np.random.default_rng([seed, t, i])
            task = sample_task(name, rng,
                               obstacle_placement="segment" if version == 1 else "path")
            episodes.append({"id": f"{name}-{i}", "task": task.to_dict(),
                             "seed": episode_seed(seed, 1000 * t + i)})
    return {"name": "ArmHoldingRod evaluation suite", "version": version,
            "generated_by": f"arm_env.train.suite.generate_suite(version={version}, "
                            f"per_task={per_task}, seed={seed})",
            "env": {"dt": 1e-3, "horizon": 1.0}, "episodes": episodes}


def load_suite(path: str | Path = SUITE_PATH, quick: bool = False) -> dict[str, Any]:
    """The suite; ``quick``: the first instance of :data:`QUICK_TASKS` at ``dt = 1e-2``.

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
    if quick:
        first = [ep for name, ep in first_instances(suite).items() if name in QUICK_TASKS]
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
