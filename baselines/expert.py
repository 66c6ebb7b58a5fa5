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

That search is not always the lowest minimum: on random instances independent optimizers
(IPOPT from the zero-control rollout, L-BFGS from zero control) find minima up to tens of
percent lower. ``search="wide"`` (the default, docs/expert.md#multi-start-search) widens it:
more methods (:data:`WIDE_METHODS`), short first-order descents (:func:`descent`) from zero
control and from every tuned warm start as further starts, a polish of the ``top_k`` lowest
distinct solutions, and rounds of restarts from smooth random perturbations of the best plan.
``scripts/verify_expert_search.py`` checks it against IPOPT and L-BFGS on random instances
(``results/expert_search.md``).
"""

from __future__ import annotations

import copy
import dataclasses
import time
from collections.abc import Sequence

import numpy as np

from arm_env.baselines.adjoint import cost_and_gradient, simulate
from arm_env.baselines.ilqr import ILQRConfig, ILQRSolution, solve_batch
from arm_env.baselines.warm_start import warm_starts
from arm_env.params import ArmParams
from arm_env.tasks import Task
from arm_env.validation import ArgumentTypeError, check_bool, check_choice, check_real

START_KINDS = ("zeros", "thesis", "tuned")
METHODS: dict[str, dict[str, object]] = {
    "ddp": {"hessian": "exact", "second_order": True},  # the solver's default
    "ilqr": {"hessian": "exact", "second_order": False},  # the thesis's iLQR
    "gauss_newton": {"hessian": "gauss_newton", "second_order": False},  # iLQR, PSD Hessians
}
DEFAULT_METHODS = ("ddp", "gauss_newton")
WIDE_METHODS = ("ddp", "gauss_newton", "ilqr")
SEARCHES = ("wide", "standard")
MAX_SEARCH_ITER = 1_000_000


@dataclasses.dataclass(frozen=True)
class WideSearch:
    """Settings of ``search="wide"`` (docs/expert.md#multi-start-search).

    Attributes:
        descent_iters: iterates of :func:`descent` (from zero control and every tuned warm
            start) taken as further starts.
        top_k: the lowest distinct solutions of the multi-start stage polished to convergence.
        perturb_rounds: rounds of restarts from the best plan plus smooth random perturbations.
        perturb_sigmas: their RMS relative to ``max(RMS(u), 1)``; ``perturb_per_sigma`` each.
        seed: of the perturbations (the search is deterministic).
    """

    descent_iters: tuple[int, ...] = (20, 50)
    top_k: int = 3
    perturb_rounds: int = 4
    perturb_sigmas: tuple[float, ...] = (0.1, 0.3, 1.0)
    perturb_per_sigma: int = 2
    seed: int = 0


WIDE = WideSearch()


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


def descent(task: Task, params: ArmParams, controls: np.ndarray | None,
            iterations: Sequence[int], memory: int = 20) -> dict[int, np.ndarray]:
    """Iterates of a short L-BFGS descent on ``J`` from ``controls`` (``None``: zeros).

    Limited-memory BFGS (two-loop recursion, ``memory`` pairs) on the exact adjoint gradient
    (:func:`~arm_env.baselines.adjoint.cost_and_gradient`, docs/expert.md#optimality-checks)
    with a backtracking Armijo line search; the first step is ``-g / |g|``. A first-order
    path moves all controls together and can enter a basin that DDP's Newton-like steps from
    the same start pass by. Returns ``{k: u_k}`` for each ``k`` in ``iterations`` reached
    (fewer if the line search fails first).
    """
    n = params.n_steps
    u = np.zeros((n, 3)) if controls is None else np.array(controls, dtype=np.float64)
    J, g = cost_and_gradient(task, params, u)
    out: dict[int, np.ndarray] = {}
    if not np.isfinite(J):
        return out
    u, g = u.ravel(), g.ravel()
    S: list[np.ndarray] = []
    Y: list[np.ndarray] = []
    for it in range(1, max(iterations, default=0) + 1):
        q = g.copy()
        alphas = []
        for s_, y_ in zip(reversed(S), reversed(Y)):
            rho = 1.0 / float(y_ @ s_)
            a = rho * float(s_ @ q)
            q -= a * y_
            alphas.append((a, rho))
        gamma = float(S[-1] @ Y[-1]) / float(Y[-1] @ Y[-1]) if S else \
            1.0 / max(float(np.linalg.norm(g)), 1e-300)
        r = gamma * q
        for (s_, y_), (a, rho) in zip(zip(S, Y), reversed(alphas)):
            r += s_ * (a - rho * float(y_ @ r))
        d = -r
        slope = float(g @ d)
        if not slope < 0.0:
            S, Y = [], []
            d = -g / max(float(np.linalg.norm(g)), 1e-300)
            slope = float(g @ d)
        step = 1.0
        for _ in range(60):
            u_new = u + step * d
            J_new, g_new = cost_and_gradient(task, params, u_new.reshape(n, 3))
            if np.isfinite(J_new) and J_new <= J + 1e-4 * step * slope:
                break
            step *= 0.5
        else:
            break
        g_new = g_new.ravel()
        s_, y_ = u_new - u, g_new - g
        if float(y_ @ s_) > 1e-12 * float(np.linalg.norm(y_) * np.linalg.norm(s_)):
            S.append(s_)
            Y.append(y_)
            if len(S) > memory:
                S.pop(0)
                Y.pop(0)
        u, J, g = u_new, J_new, g_new
        if it in iterations:
            out[it] = u.reshape(n, 3).copy()
    return out


def _smooth_noise(rng: np.random.Generator, n: int, modes: int = 6) -> np.ndarray:
    """A random smooth control perturbation (n, 3) of unit RMS: sine modes ``1..modes`` over
    the horizon with amplitudes ``N(0, 1) / m``."""
    t = (np.arange(n) + 0.5) / n
    out = np.zeros((n, 3))
    for m in range(1, modes + 1):
        out += rng.normal(size=3) / m * np.sin(np.pi * m * t)[:, None]
    return out / max(float(np.sqrt(np.mean(out ** 2))), 1e-300)


def _distinct(sols: Sequence[ILQRSolution], k: int, rel: float = 1e-6) -> list[ILQRSolution]:
    """The ``k`` lowest finite-cost solutions whose costs differ by more than ``rel``."""
    out: list[ILQRSolution] = []
    for s in sorted((s for s in sols if np.isfinite(s.cost)), key=lambda s: s.cost):
        if all(abs(s.cost - o.cost) > rel * max(1.0, abs(o.cost)) for o in out):
            out.append(s)
        if len(out) == k:
            break
    return out


def _merge(first: ILQRSolution, then: ILQRSolution) -> ILQRSolution:
    """``then`` (a solve started from ``first``'s controls) with the iteration counts and the
    cost history of both."""
    then.iterations += first.iterations
    then.second_order_iterations += first.second_order_iterations
    then.cost_history = first.cost_history + then.cost_history[1:]
    return then


def _wide_one(task: Task, params: ArmParams, config: ILQRConfig, starts: Sequence[str],
              methods: Sequence[str], polish: bool, search_max_iter: int,
              wide: WideSearch) -> ILQRSolution:
    """``search="wide"`` on one task (module docstring, docs/expert.md#multi-start-search)."""
    t0 = time.perf_counter()
    rng = np.random.default_rng(wide.seed)
    fine = dataclasses.replace(config, **METHODS["ddp"], stop="expected")  # type: ignore[arg-type]
    inits = dict(initial_guesses(task, params, starts))
    for name in [n for n in inits if n == "zeros" or n.startswith("tuned:")]:
        for it, u in descent(task, params, inits[name], wide.descent_iters).items():
            inits[f"descent{it}:{name}"] = u
    names = list(inits)
    cands: list[ILQRSolution] = []
    for m in methods:
        cfg = dataclasses.replace(config, **METHODS[m], keep_history=False,  # type: ignore[arg-type]
                                  max_iter=min(config.max_iter, search_max_iter))
        cands += solve_batch([task] * len(names), params, [inits[n] for n in names], cfg,
                             [f"{n}/{m}" for n in names])
    top = _distinct(cands, wide.top_k if polish else 1)
    best = top[0]
    if polish:
        for c, p in zip(top, solve_batch([task] * len(top), params, [c.controls for c in top],
                                         fine, [c.start for c in top])):
            if p.cost <= c.cost and p.cost < best.cost:
                best = _merge(c, p)
        for r in range(wide.perturb_rounds):
            scale = max(float(np.sqrt(np.mean(best.controls ** 2))), 1.0)
            us, labels = [], []
            for sigma in wide.perturb_sigmas:
                for j in range(wide.perturb_per_sigma):
                    u = best.controls + sigma * scale * _smooth_noise(rng, params.n_steps)
                    with np.errstate(all="ignore"):
                        ok = bool(np.all(np.isfinite(simulate(task, params, u))))
                    if ok:
                        us.append(u)
                        labels.append(f"{best.start}+perturb{r}:{sigma:g}#{j}")
            for p in solve_batch([task] * len(us), params, us, fine, labels):
                if np.isfinite(p.cost) and p.cost < best.cost:
                    best = p
    best.time_s = time.perf_counter() - t0
    return best


def solve_experts(tasks: Sequence[Task], params: ArmParams | None = None,
                  config: ILQRConfig | None = None, starts: Sequence[str] = START_KINDS,
                  methods: Sequence[str] | None = None, polish: bool = True,
                  search_max_iter: int = 150, search: str = "wide") -> list[ILQRSolution]:
    """Best solution of each task over ``starts x methods`` (see module docstring).

    Each start runs at most ``search_max_iter`` iterations (a start that has not converged
    by then is rarely the best); the polish runs to ``config.max_iter``.

    ``search="standard"``: the lowest of ``starts x methods`` (``methods`` default
    :data:`DEFAULT_METHODS`), polished with DDP. ``search="wide"`` (default; ``methods``
    default :data:`WIDE_METHODS`, settings :data:`WIDE`): also the :func:`descent` starts, the
    polish of the lowest distinct solutions and the perturbation rounds; ``polish=False``
    keeps only its multi-start stage.

    The returned solutions carry ``start`` = ``"<start>/<method>"`` of the winner (with
    ``+perturb<round>:<sigma>#<j>`` for a perturbation restart) and ``time_s`` = the wall
    time of the search (standard: of the whole batch divided by the number of tasks).

    Checked: ``params`` / ``config`` of their types; ``starts`` a non-empty sequence of
    :data:`START_KINDS`, ``methods`` of :data:`METHODS` (or ``None``); ``polish`` a bool;
    ``search_max_iter`` an integer in ``[1, 1e6]``; ``search`` one of :data:`SEARCHES`.
    """
    params, config = _check_common(params, config)
    starts = _names(starts, "start", START_KINDS)
    search = check_choice(search, "search", SEARCHES)
    if methods is None:
        methods = WIDE_METHODS if search == "wide" else DEFAULT_METHODS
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
    if search == "wide":
        return [_wide_one(t, params, config, starts, methods, polish, int(search_max_iter), WIDE)
                for t in tasks]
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
                best[i] = _merge(b, p)
    elapsed = (time.perf_counter() - t0) / max(1, len(tasks))
    for b in best:
        b.time_s = elapsed
    return best  # type: ignore[return-value]


def solve_expert(task: Task, params: ArmParams | None = None, config: ILQRConfig | None = None,
                 starts: Sequence[str] = START_KINDS,
                 methods: Sequence[str] | None = None, polish: bool = True,
                 cache: bool = True, search: str = "wide") -> ILQRSolution:
    """Best solution of one task (see :func:`solve_experts`; ``search="wide"`` by default).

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
    search = check_choice(search, "search", SEARCHES)
    if methods is None:
        methods = WIDE_METHODS if search == "wide" else DEFAULT_METHODS
    methods = _names(methods, "method", tuple(METHODS))
    polish = check_bool(polish, "polish")
    cache = check_bool(cache, "cache")
    key = (task, params, config, tuple(starts), tuple(methods), polish, search)
    if cache and key in _CACHE:
        return copy.deepcopy(_CACHE[key])
    sol = solve_experts([task], params, config, starts, methods, polish, search=search)[0]
    if cache:
        if len(_CACHE) >= _CACHE_SIZE:
            _CACHE.pop(next(iter(_CACHE)))
        _CACHE[key] = copy.deepcopy(sol)
    return sol


_CACHE: dict[tuple, ILQRSolution] = {}
_CACHE_SIZE = 256
