r"""The expert: the best iLQR solution from several starts (docs/expert.md#multi-start-search).

The problems have several strict local minima, and which one iLQR ends in depends on its
start. :func:`solve_expert` runs the solver from every start in ``starts`` (zero control
(4.15), the thesis's warm start (§5) and the tuned warm start for each IK branch) with every
method in ``methods`` (:data:`METHODS`; all problems on parallel threads,
:func:`~arm_env.baselines.ilqr.solve_batch`), and keeps the solution of lowest ``J``. A final
polish from that solution with DDP and the ``"expected"`` stop rule makes it a converged
stationary point of (3.5).

Measured (``benchmarks/solver_variants.py``: 40 random tasks, 8 per task variant): the pair
``("ddp", "gauss_newton")`` ends in the best minimum that any of the four combinations of
DDP / iLQR and exact / Gauss-Newton cost Hessians finds on 39 tasks (mean excess 0.00 %); one
method alone misses it by 1.6 % (exact Hessians) to 6.6 % (Gauss-Newton) of ``J`` on average.
Different Hessians end in different local minima.
"""

from __future__ import annotations

import copy
import dataclasses
import time
from collections.abc import Sequence

import numpy as np

from arm_env.baselines.ilqr import ILQRConfig, ILQRSolution, solve_batch
from arm_env.baselines.warm_start import warm_starts
from arm_env.params import ArmParams
from arm_env.tasks import Task
from arm_env.validation import ArgumentTypeError, check_bool, check_real

START_KINDS = ("zeros", "thesis", "tuned")
METHODS: dict[str, dict[str, object]] = {
    "ddp": {"hessian": "exact", "second_order": True},  # the solver's default
    "ilqr": {"hessian": "exact", "second_order": False},  # the thesis's iLQR
    "gauss_newton": {"hessian": "gauss_newton", "second_order": False},  # iLQR, PSD Hessians
}
DEFAULT_METHODS = ("ddp", "gauss_newton")
MAX_SEARCH_ITER = 1_000_000


def _names(value: object, what: str, known: Sequence[str]) -> tuple[str, ...]:
    """A non-empty sequence of names from ``known`` (a single ``str`` is not a sequence of
    names: ``starts="zeros"`` would iterate its letters)."""
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence):
        raise ArgumentTypeError(f"{what}s must be a sequence of names from {list(known)}, "
                                f"got {value!r}")
    names = tuple(value)
    if not names:
        raise ValueError(f"{what}s must name at least one of {list(known)}, got {value!r}")
    for n in names:
        if not isinstance(n, str) or n not in known:
            raise ValueError(f"unknown {what} {n!r}; choose from {list(known)}")
    return names


def _check_common(params: ArmParams | None,
                  config: ILQRConfig | None) -> tuple[ArmParams, ILQRConfig]:
    params = ArmParams() if params is None else params
    config = ILQRConfig() if config is None else config
    if not isinstance(params, ArmParams):
        raise ArgumentTypeError(f"params must be an arm_env.params.ArmParams or None, got "
                                f"{params!r}")
    if not isinstance(config, ILQRConfig):
        raise ArgumentTypeError(f"config must be an ILQRConfig or None, got {config!r}")
    return params, config


def initial_guesses(task: Task, params: ArmParams,
                    starts: Sequence[str] = START_KINDS) -> dict[str, np.ndarray | None]:
    """Named initial controls: ``zeros`` and ``<recipe>:<branch>`` for each warm recipe."""
    out: dict[str, np.ndarray | None] = {}
    for kind in _names(starts, "start", START_KINDS):
        if kind == "zeros":
            out["zeros"] = None
        elif kind in ("thesis", "tuned"):
            for name, u in warm_starts(task, params, recipe=kind).items():
                if np.all(np.isfinite(u)):
                    out[f"{kind}:{name}"] = u
        else:
            raise ValueError(f"unknown start {kind!r}; choose from {START_KINDS}")
    return out


def solve_experts(tasks: Sequence[Task], params: ArmParams | None = None,
                  config: ILQRConfig | None = None, starts: Sequence[str] = START_KINDS,
                  methods: Sequence[str] = DEFAULT_METHODS, polish: bool = True,
                  search_max_iter: int = 150) -> list[ILQRSolution]:
    """Best solution of each task over ``starts x methods`` (see module docstring).

    Each start runs at most ``search_max_iter`` iterations (a start that has not converged
    by then is rarely the best); the polish of the winner runs to ``config.max_iter``.

    The returned solutions carry ``start`` = ``"<start>/<method>"`` of the winner and
    ``time_s`` = the wall time of the whole search divided by the number of tasks.

    Checked: ``params`` / ``config`` of their types; ``starts`` a non-empty sequence of
    :data:`START_KINDS`, ``methods`` of :data:`METHODS`; ``polish`` a bool;
    ``search_max_iter`` an integer in ``[1, 1e6]``.
    """
    params, config = _check_common(params, config)
    starts = _names(starts, "start", START_KINDS)
    methods = _names(methods, "method", tuple(METHODS))
    polish = check_bool(polish, "polish")
    search_max_iter = check_real(search_max_iter, "search_max_iter", 1, MAX_SEARCH_ITER,
                                 integer=True)
    if isinstance(tasks, Task):
        raise ArgumentTypeError("tasks must be a sequence of Task instances; for one task "
                                "use solve_expert()")
    tasks = list(tasks)
    for t in tasks:
        if not isinstance(t, Task):
            raise TypeError(f"tasks must be arm_env.tasks.Task instances, got {type(t).__name__}")
    t0 = time.perf_counter()
    owners: list[int] = []
    inits: list[np.ndarray | None] = []
    names: list[str] = []
    for i, task in enumerate(tasks):
        for name, u in initial_guesses(task, params, starts).items():
            owners.append(i)
            inits.append(u)
            names.append(name)
    best: list[ILQRSolution | None] = [None] * len(tasks)
    for m in methods:
        cfg = dataclasses.replace(config, **METHODS[m], keep_history=False,  # type: ignore[arg-type]
                                  max_iter=min(config.max_iter, search_max_iter))
        sols = solve_batch([tasks[i] for i in owners], params, inits, cfg,
                           [f"{n}/{m}" for n in names])
        for i, sol in zip(owners, sols):
            if np.isfinite(sol.cost) and (best[i] is None or sol.cost < best[i].cost):
                best[i] = sol
    if polish:
        cfg = dataclasses.replace(config, **METHODS["ddp"], stop="expected")  # type: ignore[arg-type]
        polished = solve_batch(tasks, params, [b.controls for b in best], cfg,
                               [b.start for b in best])
        for i, (b, p) in enumerate(zip(best, polished)):
            if p.cost <= b.cost:
                p.iterations += b.iterations
                p.second_order_iterations += b.second_order_iterations
                p.cost_history = b.cost_history + p.cost_history[1:]
                best[i] = p
    elapsed = (time.perf_counter() - t0) / max(1, len(tasks))
    for b in best:
        b.time_s = elapsed
    return best  # type: ignore[return-value]


def solve_expert(task: Task, params: ArmParams | None = None, config: ILQRConfig | None = None,
                 starts: Sequence[str] = START_KINDS,
                 methods: Sequence[str] = DEFAULT_METHODS, polish: bool = True,
                 cache: bool = True) -> ILQRSolution:
    """Best solution of one task (see :func:`solve_experts`).

    With ``cache`` the solution of an identical problem (task, parameters and search
    settings are frozen dataclasses) is reused within the process: the leaderboard's
    reference and its three iLQR rows plan each task once. Arguments are checked as by
    :func:`solve_experts`; ``cache`` is a bool.
    """
    if not isinstance(task, Task):
        raise TypeError(f"task must be an arm_env.tasks.Task instance, got "
                        f"{type(task).__name__}")
    params, config = _check_common(params, config)
    starts = _names(starts, "start", START_KINDS)
    methods = _names(methods, "method", tuple(METHODS))
    polish = check_bool(polish, "polish")
    cache = check_bool(cache, "cache")
    key = (task, params, config, tuple(starts), tuple(methods), polish)
    if cache and key in _CACHE:
        return copy.deepcopy(_CACHE[key])
    sol = solve_experts([task], params, config, starts, methods, polish)[0]
    if cache:
        if len(_CACHE) >= _CACHE_SIZE:
            _CACHE.pop(next(iter(_CACHE)))
        _CACHE[key] = copy.deepcopy(sol)
    return sol


_CACHE: dict[tuple, ILQRSolution] = {}
_CACHE_SIZE = 256
