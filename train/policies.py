"""The leaderboard's rows: :class:`PolicyEntry`, the built-in policies and the ``--policy`` specs.

A row is a name, a ``make(env)`` that returns an object with SB3's ``predict`` (called once per
episode), the observation mode it reads and its control step. :func:`builtin_entries` gives
``zero``, ``random`` and the three iLQR rows (:class:`arm_env.baselines.policy.ILQRPolicy`);
:func:`entry_from_spec` loads a BC model (``.pt``, tensors only: loading runs no code), an SB3
model or run folder (``[ALGO:]path``; **a pickle: loading it runs code**), a
``module:callable`` entry point, or one model per task.
"""

from __future__ import annotations

import dataclasses
import importlib
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from arm_env.train.common import env_task, repo_path

NOMINAL_BOUND = 1000.0
"""The nominal action bound [N·m/s]: the random row's range and every row's action clip."""


@dataclasses.dataclass
class PolicyEntry:
    """A leaderboard row.

    Attributes:
        name: row name.
        make: ``make(env)`` -> object with SB3-style ``predict``, called once per episode.
        observation: observation mode the policy reads.
        control_dt: the policy's control step [s] (``None``: the suite's ``dt``).
        description: how the row was made.
        run: the run (training seed) of the row this entry is; rows with several runs are
            aggregated over runs x episodes (docs/benchmark.md#metrics).
        tasks: the tasks the row has models for (``None``: every task); it plays only the
            suite's instances of these.
    """

    name: str
    make: Callable[[Any], Any]
    observation: str = "goal"
    control_dt: float | None = None
    description: str = ""
    run: int = 0
    tasks: tuple[str, ...] | None = None


class _Constant:
    def __init__(self, value: np.ndarray) -> None:
        self.value = value

    def predict(self, obs: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        return self.value.copy(), state


class _Random:
    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)

    def predict(self, obs: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        return self.rng.uniform(-NOMINAL_BOUND, NOMINAL_BOUND, 3), state


def builtin_entries() -> list[PolicyEntry]:
    """``zero``, ``random`` and the three iLQR policies."""

    def ilqr(mode: str, **kw: Any) -> Callable[[Any], Any]:
        def make(env: Any) -> Any:
            from arm_env.baselines.policy import ILQRPolicy

            return ILQRPolicy(env, mode=mode, **kw)
        return make

    return [
        PolicyEntry("zero", lambda env: _Constant(np.zeros(3)), "state",
                    description="u = 0"),
        PolicyEntry("random", lambda env: _Random(0), "state",
                    description=f"u ~ U(-{NOMINAL_BOUND:g}, {NOMINAL_BOUND:g})^3 N m/s"),
        PolicyEntry("ilqr-open", ilqr("open_loop"), "state",
                    description="iLQR optimal controls, open loop"),
        PolicyEntry("ilqr-closed", ilqr("closed_loop"), "state",
                    description="iLQR with its feedback gains u* + K (x - x*)"),
        PolicyEntry("ilqr-receding", ilqr("receding", replan_every=50), "state",
                    description="iLQR re-solved from the observed state every 50 steps"),
    ]


class _PerTask:
    """Dispatch to one policy per task name (loaded lazily)."""

    def __init__(self, loaders: dict[str, Callable[[], Any]]) -> None:
        self.loaders, self.cache = loaders, {}

    def __call__(self, env: Any) -> Any:
        name = env_task(env).name
        if name not in self.loaders:
            raise KeyError(f"no model for task {name!r} (have {sorted(self.loaders)})")
        if name not in self.cache:
            self.cache[name] = self.loaders[name]()
        return self.cache[name]


def _split_algo(spec: str) -> tuple[str | None, str]:
    """``ALGO:path`` -> ``(ALGO, path)`` where ALGO names an SB3 algorithm and path is a
    ``.zip`` or an existing path; else ``(None, spec)`` (``ppo:make`` stays an entry point)."""
    from arm_env.train.ppo import SB3_ALGORITHMS

    head, sep, tail = spec.partition(":")
    if sep and head.lower().replace("-", "_") in SB3_ALGORITHMS and tail and (
            tail.endswith(".zip") or Path(tail).exists()):
        return head, tail
    return None, spec


def entry_from_spec(name: str, spec: str | dict[str, str],
                    vecnormalize: str | None = None) -> PolicyEntry:
    """A row from a BC model, an SB3 model or folder (``[ALGO:]path``), ``module:callable``,
    or ``{task: path}``; ``vecnormalize``: the SB3 model's statistics file or ``"none"``.

    Raises:
        ValueError: the model file is missing or not a model, or the entry point cannot be
            imported (the message names the row and the path).
    """
    if isinstance(spec, dict):
        entries = {task: entry_from_spec(name, path) for task, path in spec.items()}
        first = next(iter(entries.values()))
        shown = {t: repo_path(p) for t, p in spec.items()}
        return PolicyEntry(name, _PerTask({t: (lambda e=e: e.make(None))
                                           for t, e in entries.items()}),
                           first.observation, first.control_dt,
                           f"per-task models: {json.dumps(shown)}", tasks=tuple(spec))
    algo, target = _split_algo(spec)
    path = Path(target)
    if path.suffix == ".pt" and algo is None:
        from arm_env.train.bc import BCPolicy

        if not path.exists():
            raise ValueError(f"policy {name}: BC model file {path} not found (MODEL is a .pt BC "
                             f"model, a .zip or folder SB3 model, or an entry point "
                             f"'module:callable')")
        try:
            policy = BCPolicy.load(path)
        except (FileNotFoundError, ValueError) as exc:
            raise ValueError(f"policy {name}: {exc}") from None
        return PolicyEntry(name, lambda env: policy, policy.env_kwargs.get("observation",
                                                                           "goal"),
                           policy.env_kwargs.get("dt"), f"BC model {repo_path(path)}")
    if algo is not None or path.suffix == ".zip" or path.is_dir():
        from arm_env.train.ppo import SB3Policy

        if not path.exists():
            raise ValueError(f"policy {name}: SB3 model {path} not found")
        try:
            sb3 = SB3Policy(path, algo=algo, vecnormalize=vecnormalize)
        except (FileNotFoundError, IsADirectoryError, ValueError) as exc:
            raise ValueError(f"policy {name}: {exc}") from None
        return PolicyEntry(name, lambda env: sb3, sb3.observation, sb3.control_dt,
                           sb3.description)
    if vecnormalize is not None:
        raise ValueError(f"policy {name}: --vecnormalize applies to SB3 models only")
    if ":" in spec and not path.exists():
        module, _, attr = spec.partition(":")
        try:
            obj = importlib.import_module(module)
            for part in attr.split("."):
                obj = getattr(obj, part)
        except (ImportError, AttributeError, ValueError) as exc:
            raise ValueError(f"policy {name}: cannot load entry point {spec!r}: {exc}") \
                from None
        if not callable(obj):
            raise ValueError(f"policy {name}: entry point {spec!r} is not callable")
        return PolicyEntry(name, obj, getattr(obj, "observation", "goal"),
                           getattr(obj, "control_dt", None), f"entry point {spec}")
    raise ValueError(f"policy {name}: {spec!r} is neither a model file (.pt, .zip, SB3 "
                     f"folder) nor an entry point 'module:callable'")
