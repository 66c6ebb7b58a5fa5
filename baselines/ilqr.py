r"""The thesis's iLQR (§4) for the arm, with DDP's second-order dynamics term as an option.

Problem (3.5): minimize ``J(u) = w_final q_final(x^{N+1}) + sum_k (l(x^k) + w2 |u^k|^2) dt``
over ``u^1..u^N`` subject to the Euler dynamics (3.4) from ``x^1``. Each iteration:

1. linearize the dynamics along the reference ``(xbar, ubar)`` (exact ``f_x, f_u``) and expand
   the cost to second order (4.2)-(4.3) in ``dx, du``; with ``second_order`` (DDP, Mayne 1966)
   add the dynamics' curvature ``sum_i v'_i f_i,xx`` to ``Q_xx``;
2. the backward pass (4.9)-(4.10) with the regularization ``mu`` (4.12) gives
   ``du^k = K^k dx^k + d^k``;
3. the forward pass on the nonlinear dynamics with ``eta = 1, gamma, gamma^2, ...`` until the
   ratio of actual to expected decrease lies in ``[xi1, xi2]`` (4.13);
4. stop by (4.1) ``|J(ubar) - J(ubar + du)| < eps`` (``stop="thesis"``), or when the expected
   decrease of a full step falls below ``expected_tol * max(1, J)`` (``stop="expected"``, the
   default: (4.1) can fire on a plateau, docs/decisions.md#e8-the-stop-rule-fires-on-plateaus).

Where ``Q_uu + mu I`` is not positive definite (the obstacle barrier's Hessian and DDP's term
are indefinite) or the line search fails, ``mu`` grows (``ILQRConfig.mu_growth``) and the pass
is repeated; after an accepted step it shrinks back towards ``config.mu``.

Steps 1-2 are one compiled pass (:func:`~arm_env.baselines.riccati.backward_pass_arm`:
Jacobians, cost expansion and Riccati recursion per time step, nothing stored) and step 3 one
compiled rollout that also sums the cost (:func:`~arm_env.baselines.forward.forward_pass_arm`);
:func:`line_search` is the step acceptance (4.13). Both passes release the GIL, so
:func:`solve_batch` solves problems on parallel threads, each at its own pace. Without numba,
or with ``backend="numpy"``, the same passes run uncompiled. ``tests/reference_ilqr.py``
holds independent numpy passes that the solver is tested against.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from arm_env.baselines.forward import forward_pass, forward_pass_arm
from arm_env.baselines.riccati import backward_pass_arm
from arm_env.kernels import HAVE_NUMBA, effort_hessian
from arm_env.params import ArmParams
from arm_env.tasks import Task
from arm_env.validation import (
    ArgumentTypeError,
    check_bool,
    check_choice,
    check_real,
    real_array,
)

STOP_RULES = ("thesis", "expected")
BACKENDS = ("auto", "numba", "numpy")
HESSIANS = ("exact", "gauss_newton")
REGULARIZATIONS = ("control", "state")
MAX_ITER_LIMIT = 1_000_000
MAX_THREADS = 4096
# hard caps of the inner loops, above what any accepted configuration needs (9261 and 4584):
# they bound the loops even for a configuration whose fields were altered after the check
MAX_BACKWARD_PASSES = 10_000
MAX_LINE_SEARCH_STEPS = 10_000


@dataclass(frozen=True)
class ILQRConfig:
    """Parameters of iLQR; defaults are the thesis's Appendix A where it gives them.

    Attributes:
        eps: stop rule (4.1) threshold on ``|dJ|`` (thesis ``1e-2``).
        stop: ``"expected"`` (default; stop when the expected decrease of a full step is below
            ``expected_tol * max(1, |J|)``, or (4.1) fires with ``|dJ| < expected_tol *
            max(1, |J|)``) or ``"thesis"`` (stop rule (4.1) with ``eps``).
        expected_tol: relative tolerance of the ``"expected"`` rule.
        mu: regularization (4.12) (thesis ``1e-8``), also the floor of the adaptive ``mu``.
        mu_growth: ``Delta_0`` of the adaptive ``mu``: where ``Q_uu + mu I`` is not positive
            definite or the line search fails, ``Delta = max(Delta_0, Delta Delta_0)`` and
            ``mu = max(mu Delta, r_uu)`` (Tassa, Erez & Todorov 2012, with a first jump to
            ``r_uu = 2 w2 dt``, the effort Hessian, below which ``mu`` changes nothing; with
            ``regularization="state"`` ``mu`` regularizes ``S`` and the jump is to
            ``r_uu / dt^2``); after an accepted step ``Delta = 1``,
            ``mu = max(config.mu, mu / Delta_0)``.
        mu_max: give up (``stop_reason="regularization"``) beyond this ``mu``.
        xi1, xi2: acceptance interval (4.13) of the line search (thesis ``0.1, 10``).
        gamma: step shrink factor of the line search (``< 1``).
        eta_min: smallest step tried before the line search counts as failed.
        max_iter: limit on the iterations attempted (an iteration whose line search fails
            counts too, so ``stop_reason="max_iter"`` can come with fewer accepted ones).
        backend: ``"auto"`` (compiled if numba is installed), ``"numba"`` (compiled; an error
            without numba) or ``"numpy"`` (the same passes uncompiled, run by the interpreter
            on numpy arrays, as without numba: slow, for checks).
        second_order: add DDP's second-order dynamics term ``sum_i v'_i f_i,xx`` to ``Q_xx``
            (default). Far from a minimum the term can make ``Q_uu`` indefinite (large
            costates); an iteration whose DDP pass fails then takes the iLQR pass (no
            ``f_xx`` term; the cost Hessians as ``hessian`` says) at the same ``mu`` before
            ``mu`` is raised. ``False`` is the thesis's iLQR.
        parallel: :func:`solve_batch` solves problems on parallel threads (compiled backend).
        threads: number of threads (``0``: numba's thread count, else the CPU count).
        hessian: ``"exact"`` (the second-order expansion (4.3) as the thesis writes it) or
            ``"gauss_newton"`` (positive semi-definite cost Hessians; same optimum).
        regularization: ``"control"`` (``Q_uu + mu I``, (4.12)) or ``"state"`` (``S + mu I``
            in the backward pass, Tassa et al. 2012).
        keep_history: keep the state trajectory of every iteration (for plots).

    Every field is checked for type and range (``ValueError`` naming the field, the value and
    the range; bools and strings are not numbers, floats are not integers, flags are
    bools): ``eps`` in ``(0, 1e12]``; ``expected_tol`` in ``(0, 1]``; ``mu`` in
    ``[1e-20, 1e10]``; ``mu_growth`` in ``[1.01, 1e6]``; ``mu_max`` in ``(mu, 1e20]``;
    ``xi1`` in ``(0, 1)``, ``xi2`` in ``[1, 1e12]``; ``gamma`` in ``(0, 0.99]``;
    ``eta_min`` in ``[1e-20, 1]``; ``max_iter`` an integer in ``[0, 1e6]``; ``threads`` an
    integer in ``[0, 4096]``. These bound every loop of the solver: an iteration makes at
    most :attr:`max_backward_passes` backward passes (``log(mu_max / mu) / log(mu_growth)``
    increases of ``mu``, each at least by ``mu_growth``; at most 9259) and
    :attr:`max_line_search_steps` forward passes (``log(eta_min) / log(gamma)``; at most
    4583), and a solve at most ``max_iter`` iterations.
    """

    eps: float = 1e-2
    stop: str = "expected"
    expected_tol: float = 1e-10
    mu: float = 1e-8
    mu_growth: float = 2.0
    mu_max: float = 1e10
    xi1: float = 0.1
    xi2: float = 10.0
    gamma: float = 0.5
    eta_min: float = 1e-8
    max_iter: int = 500
    backend: str = "auto"
    second_order: bool = True
    hessian: str = "exact"
    parallel: bool = True
    threads: int = 0
    regularization: str = "control"
    keep_history: bool = False

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        check_choice(self.stop, "stop rule", STOP_RULES)
        check_choice(self.backend, "backend", BACKENDS)
        check_choice(self.hessian, "hessian", HESSIANS)
        check_choice(self.regularization, "regularization", REGULARIZATIONS)
        for name in ("second_order", "parallel", "keep_history"):
            set_(self, name, check_bool(getattr(self, name), name))
        set_(self, "gamma", check_real(self.gamma, "gamma", 0.0, 0.99, lo_open=True))
        set_(self, "xi1", check_real(self.xi1, "xi1", 0.0, 1.0, lo_open=True, hi_open=True))
        xi2 = check_real(self.xi2, "xi2", 0.0, 1e12, lo_open=True)
        if not self.xi1 < 1.0 <= xi2:
            raise ValueError(f"need 0 < xi1 < 1 <= xi2, got xi1={self.xi1}, xi2={self.xi2}")
        set_(self, "xi2", xi2)
        set_(self, "eps", check_real(self.eps, "eps", 0.0, 1e12, lo_open=True))
        set_(self, "expected_tol", check_real(self.expected_tol, "expected_tol", 0.0, 1.0,
                                              lo_open=True))
        set_(self, "eta_min", check_real(self.eta_min, "eta_min", 1e-20, 1.0))
        set_(self, "mu", check_real(self.mu, "mu", 1e-20, 1e10))
        set_(self, "mu_growth", check_real(self.mu_growth, "mu_growth", 1.01, 1e6))
        set_(self, "mu_max", check_real(self.mu_max, "mu_max", 0.0, 1e20, lo_open=True))
        if not self.mu < self.mu_max:
            raise ValueError(f"mu_max must be > mu, got mu={self.mu}, mu_max={self.mu_max}")
        set_(self, "max_iter", check_real(self.max_iter, "max_iter", 0, MAX_ITER_LIMIT,
                                          integer=True))
        set_(self, "threads", check_real(self.threads, "threads", 0, MAX_THREADS,
                                         integer=True))

    @property
    def max_backward_passes(self) -> int:
        """Cap on the backward passes of one regularization loop: the DDP pass, its iLQR
        fallback, then one pass per increase of ``mu`` from ``mu`` to ``mu_max`` (each
        increase multiplies ``mu`` by at least ``mu_growth``), and slack."""
        try:
            n = math.log(self.mu_max / self.mu) / math.log(self.mu_growth)
            return min(MAX_BACKWARD_PASSES, max(1, math.ceil(n) + 4))
        except (ValueError, OverflowError, ZeroDivisionError):  # fields altered after checks
            return MAX_BACKWARD_PASSES

    @property
    def max_line_search_steps(self) -> int:
        """Cap on the forward passes of one line search (4.13): ``eta = 1, gamma, gamma^2,
        ...`` down to ``eta_min``, and slack."""
        try:
            n = math.log(self.eta_min) / math.log(self.gamma)
            return min(MAX_LINE_SEARCH_STEPS, max(1, math.floor(n) + 2))
        except (ValueError, OverflowError, ZeroDivisionError):  # fields altered after checks
            return MAX_LINE_SEARCH_STEPS


@dataclass
class ILQRSolution:
    """Result of one iLQR solve.

    Attributes:
        controls: ``u^1..u^N`` (N, 3) [N·m/s].
        states: ``x^1..x^{N+1}`` (N+1, 9).
        gains: feedback gains ``K^k`` (N, 3, 9) of a backward pass along the returned
            ``states, controls``: the local optimal feedback ``u = ubar^k + K^k (x - xbar^k)``.
        cost: ``J`` (3.5); ``cost_terms``: its ``terminal``, ``running`` and ``effort`` parts.
        cost_history: ``J`` of the reference at every iteration (``[0]`` is the initial one).
        iterations: accepted iterations; ``stop_reason``: why it stopped.
        second_order_iterations: accepted iterations whose step used DDP's term (the others
            fell back to the iLQR pass, or ``second_order`` was off).
        time_s: wall time; ``start``: name of the initial guess.
        state_history: trajectories per iteration when ``keep_history``.
    """

    task: Task
    params: ArmParams
    controls: np.ndarray
    states: np.ndarray
    gains: np.ndarray
    cost: float
    cost_terms: dict[str, float]
    cost_history: list[float]
    iterations: int
    stop_reason: str
    time_s: float
    start: str = "zeros"
    expected_decrease: float = float("nan")
    second_order_iterations: int = 0
    state_history: list[np.ndarray] = field(default_factory=list, repr=False)

    @property
    def final_distance(self) -> float:
        """Distance of the final gripper from the task's target [m]."""
        return float(self.task.distance(self.params, self.states[-1]))

    def summary(self) -> str:
        t = self.cost_terms
        return (f"{self.task.name}: J={self.cost:.6g} (terminal {t['terminal']:.4g}, running "
                f"{t['running']:.4g}, effort {t['effort']:.4g}), {self.iterations} iterations, "
                f"stop: {self.stop_reason}, final distance {self.final_distance * 100:.2f} cm, "
                f"{self.time_s * 1e3:.1f} ms")


def _check_controls(controls: np.ndarray, n_steps: int, name: str) -> np.ndarray:
    u = real_array(controls, name)
    if u.shape != (n_steps, 3):
        raise ValueError(f"{name} must have shape ({n_steps}, 3), got {u.shape}")
    if not np.all(np.isfinite(u)):
        raise ValueError(f"{name} contains NaN or inf")
    return u


def solve(task: Task, params: ArmParams | None = None, initial_controls: np.ndarray | None = None,
          config: ILQRConfig | None = None, start: str | None = None) -> ILQRSolution:
    """Solve one problem from ``initial_controls`` (default: zeros, (4.15)) with iLQR (§4),
    by default with DDP's second-order term (``ILQRConfig.second_order``)."""
    if not isinstance(task, Task):
        raise TypeError(f"task must be an arm_env.tasks.Task instance, got "
                        f"{type(task).__name__}")
    if start is not None and not isinstance(start, str):
        raise ArgumentTypeError(f"start must be a name (str) or None, got {start!r}")
    init = None if initial_controls is None else [initial_controls]
    return solve_batch([task], params, init, config, [start] if start else None)[0]


def solve_batch(tasks: Sequence[Task], params: ArmParams | None = None,
                initial_controls: Sequence[np.ndarray | None] | None = None,
                config: ILQRConfig | None = None,
                starts: Sequence[str] | None = None) -> list[ILQRSolution]:
    """Solve several problems, on parallel threads (``config.parallel``, compiled backend).

    Each problem runs its own iterations (no lock-step), so a slow problem holds up no other;
    the results are those of :func:`solve` on each problem alone.
    """
    params = ArmParams() if params is None else params
    config = ILQRConfig() if config is None else config
    if not isinstance(params, ArmParams):
        raise ArgumentTypeError(f"params must be an arm_env.params.ArmParams or None, got "
                                f"{params!r}")
    if not isinstance(config, ILQRConfig):
        raise ArgumentTypeError(f"config must be an ILQRConfig or None, got {config!r}")
    if isinstance(tasks, Task):
        raise ArgumentTypeError("tasks must be a sequence of Task instances; for one task "
                                "use solve()")
    tasks = list(tasks)
    if not tasks:
        return []
    for t in tasks:
        if not isinstance(t, Task):
            raise TypeError(f"tasks must be arm_env.tasks.Task instances, got {type(t).__name__}")
    B, N = len(tasks), params.n_steps
    if initial_controls is None:
        initial_controls = [None] * B
    initial_controls = list(initial_controls)
    if len(initial_controls) != B:
        raise ValueError(f"got {len(initial_controls)} initial controls for {B} tasks")
    inits = [np.zeros((N, 3)) if u is None else _check_controls(u, N, "initial_controls")
             for u in initial_controls]
    names = list(starts) if starts is not None else [
        "zeros" if u is None else "given" for u in initial_controls]
    if len(names) != B or not all(isinstance(n, str) for n in names):
        raise ValueError(f"starts must be {B} names (str), got {starts!r}")
    if config.backend == "numba" and not HAVE_NUMBA:
        raise ValueError("backend='numba' needs numba: pip install arm-holding-rod[fast]")
    compiled = HAVE_NUMBA and config.backend != "numpy"
    for t in tasks:
        for spec in (t.running_spec, t.terminal_spec):
            if spec is not None and spec.ndim != 1:
                raise ValueError(f"task {t.name!r} has stacked (array-valued) cost parameters; "
                                 "solve one task instance per problem")

    def one(b: int) -> ILQRSolution:
        passes = _Passes(tasks[b], params, config, compiled)
        return _solve_one(tasks[b], params, inits[b], config, names[b], passes)

    threads = _thread_count(config) if compiled and config.parallel else 1
    if threads <= 1 or B == 1:
        return [one(b) for b in range(B)]
    pool = ThreadPoolExecutor(max_workers=min(threads, B))
    try:
        futures = [pool.submit(one, b) for b in range(B)]
        return [f.result() for f in futures]
    except BaseException:
        pool.shutdown(wait=True, cancel_futures=True)  # an error: stop starting new problems
        raise
    finally:
        pool.shutdown(wait=True)


def _thread_count(config: ILQRConfig) -> int:
    if config.threads:
        return int(config.threads)
    if HAVE_NUMBA:
        import numba

        return int(numba.get_num_threads())
    return os.cpu_count() or 1


class _Passes:
    """The backward and forward passes of one problem (compiled, or the same code uncompiled).

    The interface :func:`_solve_one` iterates with (``tests/reference_ilqr.py`` gives an
    independent numpy implementation of it)."""

    def __init__(self, task: Task, params: ArmParams, config: ILQRConfig, compiled: bool = True):
        self.task, self.params, self.config, self.compiled = task, params, config, compiled
        self.gn = config.hessian == "gauss_newton"
        self.reg_state = config.regularization == "state"
        self.x0 = np.asarray(task.x_start, dtype=np.float64)

    def backward(self, X: np.ndarray, U: np.ndarray, mu: float, second_order: bool):
        """``K, d, fail (-1: success), dv1, dv2`` along ``(X, U)``."""
        t = self.task
        return backward_pass_arm(X, U, t.running_spec, t.terminal_spec, self.params, self.gn,
                                 second_order, mu, self.reg_state, self.compiled)

    def forward(self, X: np.ndarray, U: np.ndarray, K: np.ndarray, d: np.ndarray, eta: float):
        """New trajectory ``(X, U)`` for step ``eta`` and its cost (``inf`` if it diverged)."""
        t = self.task
        Xn, Un, _, Jn = forward_pass_arm(self.x0, X, U, K, d, eta, t.running_spec,
                                         t.terminal_spec, self.params, self.compiled)
        return Xn, Un, Jn


def _regularized_backward(passes: _Passes, X: np.ndarray, U: np.ndarray, mu: float,
                          delta: float, config: ILQRConfig):
    """A backward pass along ``(X, U)`` at ``mu``; where ``Q_uu`` is not positive definite,
    first the iLQR pass (no DDP term) at the same ``mu``, then ``mu`` raised by the schedule
    (``ILQRConfig.mu_growth``). Returns ``(pass or None, mu, delta, second_order)``: ``None``
    once ``mu`` exceeds ``mu_max``; ``second_order`` tells whether DDP's term was used."""
    second_order = config.second_order
    mu_jump = _mu_jump(passes.task, passes.params, config)
    for _ in range(config.max_backward_passes):  # bounded even if mu stalled (never does)
        res = passes.backward(X, U, mu, second_order)
        if res[2] < 0:
            return res, mu, delta, second_order
        if second_order:
            second_order = False
            continue
        mu, delta = _raise_mu(mu, delta, mu_jump, config)
        if not mu <= config.mu_max:  # also a non-finite mu
            return None, mu, delta, False
    return None, mu, delta, False


def _raise_mu(mu: float, delta: float, mu_jump: float, config: ILQRConfig) -> tuple[float, float]:
    """One increase of the schedule (``ILQRConfig.mu_growth``): ``(mu, Delta)``."""
    delta = max(config.mu_growth, delta * config.mu_growth)
    return max(mu * delta, mu_jump), delta


def _mu_jump(task: Task, params: ArmParams, config: ILQRConfig) -> float:
    """The first raised ``mu``: ``r_uu = 2 w2 dt``, where it starts to change ``Q_uu``
    (``S + mu I`` adds ``mu dt^2`` to ``Q_uu``, so ``r_uu / dt^2`` for state regularization)."""
    r_uu = float(effort_hessian(task.running_spec, params.dt))
    return r_uu / params.dt**2 if config.regularization == "state" else r_uu


def line_search(forward, X: np.ndarray, U: np.ndarray, J: float, K: np.ndarray,
                d: np.ndarray, dv1: float, dv2: float, config: ILQRConfig):
    """Backtracking line search with the acceptance test (4.13) of the thesis.

    Tries ``eta = 1, gamma, gamma^2, ...`` on the nonlinear model,
    ``forward(X, U, K, d, eta) -> (X_new, U_new, J_new)`` (``J_new = inf`` for a rollout that
    diverged), and accepts the first finite ``J_new`` with
    ``xi1 <= (J - J_new) / -(eta dv1 + eta^2 dv2) <= xi2``, the actual over the decrease that
    the backward pass predicts (``dJ(eta) = eta dv1 + eta^2 dv2``); where that prediction is
    not a decrease the ratio counts as 1 if ``J`` did not increase. Gives up when ``eta``
    would drop below ``eta_min`` (at most :attr:`ILQRConfig.max_line_search_steps` tries).

    Returns ``(X_new, U_new, J_new, J - J_new)`` of the accepted step, or ``None``.
    """
    eta = 1.0
    for _ in range(config.max_line_search_steps):
        Xn, Un, Jn = forward(X, U, K, d, eta)
        exp_dec = -(eta * dv1 + eta**2 * dv2)
        actual = J - Jn
        ratio = actual / exp_dec if exp_dec > 0 else (1.0 if actual >= 0 else -np.inf)
        if np.isfinite(Jn) and config.xi1 <= ratio <= config.xi2:
            return Xn, Un, Jn, actual
        if eta * config.gamma < config.eta_min:
            return None
        eta *= config.gamma
    return None


def _solve_one(task: Task, params: ArmParams, U: np.ndarray, config: ILQRConfig, name: str,
               passes: _Passes) -> ILQRSolution:
    """iLQR (§4) on one problem with ``passes`` (:class:`_Passes`); see the module docstring."""
    t0 = time.perf_counter()
    N = params.n_steps
    # the initial trajectory: the forward pass with no feedback and no step (K = 0, eta = 0)
    X, U, J = passes.forward(np.zeros((N + 1, 9)), U, np.zeros((N, 3, 9)), np.zeros((N, 3)),
                             0.0)
    if not np.isfinite(J):
        raise ValueError("the initial controls make the arm diverge (non-finite cost)")
    history = [float(J)]
    state_hist = [X.copy()] if config.keep_history else []
    mu, iterations, reason, n_second = config.mu, 0, "max_iter", 0
    delta, mu_jump = 1.0, _mu_jump(task, params, config)
    K = np.zeros((N, 3, 9))
    expected = np.nan
    for _ in range(int(config.max_iter)):
        res, mu, delta, second_order = _regularized_backward(passes, X, U, mu, delta, config)
        if res is None:
            reason = "regularization"
            break
        Kb, db, _, dv1, dv2 = res
        expected = -(dv1 + dv2)
        if not (np.isfinite(dv1) and np.isfinite(dv2)):
            reason = "non_finite"  # a non-finite expected decrease: no step can be judged
            break
        if config.stop == "expected" and expected <= config.expected_tol * max(1.0, abs(J)):
            K, reason = Kb, "expected_decrease"
            break
        step = line_search(passes.forward, X, U, J, Kb, db, dv1, dv2, config)
        if step is None:  # line search failed: regularize and retry
            mu, delta = _raise_mu(mu, delta, mu_jump, config)
            if not mu <= config.mu_max:
                reason = "line_search"
                break
            continue
        Xn, Un, Jn, actual = step
        X, U, K, J = Xn, Un, Kb, Jn
        iterations += 1
        n_second += second_order
        history.append(float(Jn))
        if config.keep_history:
            state_hist.append(Xn.copy())
        delta = 1.0
        mu = max(config.mu, mu / config.mu_growth)
        if config.stop == "thesis" and abs(actual) < config.eps:
            reason = "thesis_eps"
            break
        if config.stop == "expected" and abs(actual) < config.expected_tol * max(1.0, abs(Jn)):
            reason = "cost_change"
            break
    if reason in ("thesis_eps", "cost_change", "max_iter") and iterations > 0:
        # the last accepted step was planned along the previous iterate: gains of a pass
        # along the returned one, from the floor mu
        res = _regularized_backward(passes, X, U, config.mu, 1.0, config)[0]
        if res is not None:
            K = res[0]
    terms = {k: float(v) for k, v in task.cost_terms(params, X, U).items()}
    return ILQRSolution(
        task=task, params=params, controls=U.copy(), states=X.copy(), gains=K.copy(),
        cost=float(J), cost_terms=terms, cost_history=history, iterations=iterations,
        second_order_iterations=n_second,
        stop_reason=reason, time_s=time.perf_counter() - t0, start=name,
        expected_decrease=float(expected), state_history=state_hist)


def open_loop_rollout(params: ArmParams, x0: np.ndarray, U: np.ndarray,
                      backend: str = "auto") -> np.ndarray:
    """Batched open-loop rollout (3.4) through the forward-pass kernel (``K = 0``, ``d = 0``).

    ``x0`` (B, 9), ``U`` (B, N, 3) -> states (B, N+1, 9).

    Where the compiled kernel stopped on divergence the later states are unwritten: they are
    set to ``inf`` so that the cost is ``inf`` (never leftover memory).
    """
    B, N, _ = U.shape
    zeros_k = np.zeros((B, N, 3, 9))
    X, _, ok = forward_pass(x0, np.zeros((B, N + 1, 9)), U, zeros_k, np.zeros((B, N, 3)),
                            np.zeros(B), params.constants, params.dt, backend=backend)
    X[~ok] = np.inf
    return X
