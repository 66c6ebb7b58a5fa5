r"""The thesis's iLQR (§4) for the arm, batched over problems.

Problem (3.5): minimize ``J(u) = w_final q_final(x^{N+1}) + sum_k (l(x^k) + w2 |u^k|^2) dt``
over ``u^1..u^N`` subject to the Euler dynamics (3.4) from ``x^1``. Each iteration:

1. :func:`linearize` the dynamics along the reference ``(xbar, ubar)`` (exact ``f_x, f_u``) and
   :func:`quadratize` the cost (4.2)-(4.3) in ``dx, du``;
2. :func:`~arm_env.baselines.riccati.backward_pass` (4.9)-(4.10) with the regularization
   ``mu`` (4.12) gives ``du^k = K^k dx^k + d^k``;
3. :func:`~arm_env.baselines.forward.forward_pass` on the nonlinear dynamics with
   ``eta = 1, gamma, gamma^2, ...`` until the ratio of actual to expected decrease lies in
   ``[xi1, xi2]`` (4.13);
4. stop by (4.1) ``|J(ubar) - J(ubar + du)| < eps`` (``stop="thesis"``), or when the expected
   decrease of a full step falls below ``expected_tol * max(1, J)`` (``stop="expected"``, the
   default: (4.1) can fire on a plateau, SPEC §6).

Where ``Q_uu + mu I`` is not positive definite (the obstacle barrier's Hessian is indefinite)
or the line search fails, ``mu`` grows by ``mu_growth`` and the pass is repeated; after an
accepted step it shrinks back towards ``config.mu``. Several problems are solved in lock-step
(:func:`solve_batch`): linearization is one batched call, backward and forward passes run
in parallel over problems.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from arm_env._jit import HAVE_NUMBA
from arm_env.baselines.forward import forward_pass
from arm_env.baselines.riccati import PARALLEL_MIN_BATCH, backward_pass, backward_pass_arm
from arm_env.dynamics import acceleration_jacobians, step_jacobians
from arm_env.params import ArmParams
from arm_env.tasks import Task

STOP_RULES = ("thesis", "expected")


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
        mu_growth: factor applied to ``mu`` when ``Q_uu`` is not positive definite or the
            line search fails.
        mu_max: give up (``stop_reason="regularization"``) beyond this ``mu``.
        xi1, xi2: acceptance interval (4.13) of the line search (thesis ``0.1, 10``).
        gamma: step shrink factor of the line search (``< 1``).
        eta_min: smallest step tried before the line search counts as failed.
        max_iter: iteration limit.
        backend: ``"auto"`` (numba if installed), ``"numba"`` or ``"numpy"``.
        parallel: run the compiled passes of a batch of problems in parallel (numba threads,
            for batches of at least ``riccati.PARALLEL_MIN_BATCH`` problems).
        batch_chunk: :func:`solve_batch` runs at most this many problems in lock-step.
        hessian: ``"exact"`` (the second-order expansion (4.3) as the thesis writes it) or
            ``"gauss_newton"`` (positive semi-definite cost Hessians; same optimum).
        regularization: ``"control"`` (``Q_uu + mu I``, (4.12)) or ``"state"`` (``S + mu I``
            in the backward pass, Tassa et al. 2012).
        keep_history: keep the state trajectory of every iteration (for plots).
    """

    eps: float = 1e-2
    stop: str = "expected"
    expected_tol: float = 1e-10
    mu: float = 1e-8
    mu_growth: float = 10.0
    mu_max: float = 1e10
    xi1: float = 0.1
    xi2: float = 10.0
    gamma: float = 0.5
    eta_min: float = 1e-8
    max_iter: int = 500
    backend: str = "auto"
    hessian: str = "exact"
    parallel: bool = True
    batch_chunk: int = 8
    regularization: str = "control"
    keep_history: bool = False

    def __post_init__(self) -> None:
        if self.stop not in STOP_RULES:
            raise ValueError(f"unknown stop rule {self.stop!r}; choose one of {STOP_RULES}")
        if not 0.0 < self.gamma < 1.0:
            raise ValueError(f"gamma must lie in (0, 1), got {self.gamma}")
        if not 0.0 < self.xi1 < 1.0 <= self.xi2:
            raise ValueError(f"need 0 < xi1 < 1 <= xi2, got xi1={self.xi1}, xi2={self.xi2}")
        for name in ("eps", "expected_tol", "mu", "eta_min", "mu_max"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if self.mu_growth <= 1:
            raise ValueError(f"mu_growth must be > 1, got {self.mu_growth}")
        if int(self.batch_chunk) < 1:
            raise ValueError(f"batch_chunk must be >= 1, got {self.batch_chunk}")
        if int(self.max_iter) < 0:
            raise ValueError(f"max_iter must be >= 0, got {self.max_iter}")
        if self.regularization not in ("control", "state"):
            raise ValueError(f"unknown regularization {self.regularization!r}; "
                             "choose control or state")
        if self.hessian not in ("exact", "gauss_newton"):
            raise ValueError(f"unknown hessian {self.hessian!r}; choose exact or gauss_newton")
        if self.backend not in ("auto", "numba", "numpy"):
            raise ValueError(f"unknown backend {self.backend!r}; choose auto, numba or numpy")


@dataclass
class ILQRSolution:
    """Result of one iLQR solve.

    Attributes:
        controls: ``u^1..u^N`` (N, 3) [N·m/s].
        states: ``x^1..x^{N+1}`` (N+1, 9).
        gains: feedback gains ``K^k`` (N, 3, 9) of the last backward pass: the local optimal
            feedback ``u = ubar^k + K^k (x - xbar^k)``.
        cost: ``J`` (3.5); ``cost_terms``: its ``terminal``, ``running`` and ``effort`` parts.
        cost_history: ``J`` of the reference at every iteration (``[0]`` is the initial one).
        iterations: accepted iterations; ``stop_reason``: why it stopped.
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


# ----------------------------------------------------------------------- building blocks
def linearize(params: ArmParams, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact ``f_x (..., N, 9, 9)`` and ``f_u (..., N, 9, 3)`` along ``x^1..x^N`` (4.2)."""
    return step_jacobians(params, states[..., :-1, :])


def quadratize(task: Task, params: ArmParams, states: np.ndarray, controls: np.ndarray,
               gauss_newton: bool = False):
    """Second-order expansion of (3.5) along a trajectory (4.3).

    Returns ``l_x (N,9)``, ``l_xx (N,9,9)``, ``l_u (N,3)``, ``l_uu (N,3,3)`` of the running
    terms (each multiplied by ``dt``) and ``v = q_x``, ``S = q_xx`` of ``w_final q_final`` at
    ``x^{N+1}``.
    """
    dt = params.dt
    _, lx, lxx = task.running_derivatives(params, states[:-1], gauss_newton=gauss_newton,
                                          scale=dt)
    _, vN, SN = task.terminal_derivatives(params, states[-1], gauss_newton=gauss_newton)
    lu = 2.0 * task.w2 * dt * controls
    luu = np.broadcast_to(2.0 * task.w2 * dt * np.eye(3), controls.shape + (3,))
    return lx, lxx, lu, luu, vN, SN


def evaluate(task: Task, params: ArmParams, states: np.ndarray, controls: np.ndarray) -> float:
    """``J`` (3.5)."""
    return float(task.total_cost(params, states, controls))


def _check_controls(controls: np.ndarray, n_steps: int, name: str) -> np.ndarray:
    u = np.asarray(controls, dtype=np.float64)
    if u.shape != (n_steps, 3):
        raise ValueError(f"{name} must have shape ({n_steps}, 3), got {u.shape}")
    if not np.all(np.isfinite(u)):
        raise ValueError(f"{name} contains NaN or inf")
    return u


# ----------------------------------------------------------------------- solver
def solve(task: Task, params: ArmParams | None = None, initial_controls: np.ndarray | None = None,
          config: ILQRConfig | None = None, start: str | None = None) -> ILQRSolution:
    """Solve one problem with iLQR from ``initial_controls`` (default: zeros, (4.15))."""
    init = None if initial_controls is None else [initial_controls]
    return solve_batch([task], params, init, config, [start] if start else None)[0]


def solve_batch(tasks: Sequence[Task], params: ArmParams | None = None,
                initial_controls: Sequence[np.ndarray | None] | None = None,
                config: ILQRConfig | None = None,
                starts: Sequence[str] | None = None) -> list[ILQRSolution]:
    """Solve several problems in lock-step (shared linearization, parallel passes)."""
    params = params or ArmParams()
    config = config or ILQRConfig()
    tasks = list(tasks)
    if not tasks:
        return []
    chunk = int(config.batch_chunk)
    if len(tasks) > chunk:  # lock-step in cache-sized chunks: (B, N, 9, 9) Hessians add up
        inits = list(initial_controls) if initial_controls is not None else [None] * len(tasks)
        names_ = list(starts) if starts is not None else [None] * len(tasks)
        out: list[ILQRSolution] = []
        for i in range(0, len(tasks), chunk):
            sub_names = names_[i:i + chunk]
            out += solve_batch(tasks[i:i + chunk], params, inits[i:i + chunk], config,
                               None if starts is None else sub_names)
        return out
    for t in tasks:
        if not isinstance(t, Task):
            raise TypeError(f"tasks must be arm_env.tasks.Task instances, got {type(t).__name__}")
    B, N = len(tasks), params.n_steps
    if initial_controls is None:
        initial_controls = [None] * B
    if len(initial_controls) != B:
        raise ValueError(f"got {len(initial_controls)} initial controls for {B} tasks")
    names = list(starts) if starts is not None else [
        "zeros" if u is None else "given" for u in initial_controls]
    t0 = time.perf_counter()
    U = np.stack([np.zeros((N, 3)) if u is None else _check_controls(u, N, "initial_controls")
                  for u in initial_controls])
    x0 = np.stack([np.asarray(t.x_start, dtype=np.float64) for t in tasks])
    X = open_loop_rollout(params, x0, U, config.backend)
    J = np.array([evaluate(t, params, X[b], U[b]) for b, t in enumerate(tasks)])
    if not np.all(np.isfinite(J)):
        raise ValueError("the initial controls make the arm diverge (non-finite cost)")
    history = [[float(j)] for j in J]
    state_hist = [[X[b].copy()] if config.keep_history else [] for b in range(B)]
    mu = np.full(B, config.mu)
    active = np.ones(B, dtype=bool)
    iterations = np.zeros(B, dtype=int)
    reasons = ["max_iter"] * B
    K = np.zeros((B, N, 3, 9))
    expected = np.full(B, np.nan)
    k_consts, dt = params.constants, params.dt
    if config.backend == "numba" and not HAVE_NUMBA:
        raise ValueError("backend='numba' needs numba: pip install arm-holding-rod[fast]")
    compiled = HAVE_NUMBA and config.backend != "numpy"
    par = config.parallel

    for _ in range(int(config.max_iter)):
        idx = np.flatnonzero(active)
        if idx.size == 0:
            break
        if compiled:
            jac = acceleration_jacobians(params, _take(X, idx)[:, :-1],
                                         parallel=par and idx.size >= PARALLEL_MIN_BATCH)
        else:
            fx, fu = linearize(params, _take(X, idx))
        quad = [quadratize(tasks[b], params, X[b], U[b], config.hessian == "gauss_newton")
                for b in idx]
        if len(quad) == 1:  # views, no copies
            lx, lxx, lu, luu, vN, SN = (np.asarray(a)[None] for a in quad[0])
        else:
            lx, lxx, lu, luu, vN, SN = (np.stack([q[i] for q in quad]) for i in range(6))
        # backward pass, raising mu where Q_uu is not positive definite
        todo = np.arange(idx.size)
        Kb = db = dv1 = dv2 = None
        while todo.size:
            sel = todo
            reg_state = config.regularization == "state"
            if compiled:
                res = backward_pass_arm(jac[sel], dt, lx[sel], lxx[sel], lu[sel], luu[sel],
                                        vN[sel], SN[sel], mu[idx[sel]], reg_state, par)
            else:
                res = backward_pass(fx[sel], fu[sel], lx[sel], lxx[sel], lu[sel], luu[sel],
                                    vN[sel], SN[sel], mu[idx[sel]], backend="numpy",
                                    reg_state=reg_state)
            if Kb is None:  # first pass: all problems
                Kb, db, dv1, dv2 = res[0], res[1], res[3], res[4]
            else:
                Kb[sel], db[sel], dv1[sel], dv2[sel] = res[0], res[1], res[3], res[4]
            failed = res[2] >= 0
            mu[idx[sel[failed]]] *= config.mu_growth
            over = sel[failed][mu[idx[sel[failed]]] > config.mu_max]
            for j in over:
                active[idx[j]] = False
                reasons[idx[j]] = "regularization"
            todo = np.array([j for j in sel[failed] if active[idx[j]]], dtype=int)
        keep = active[idx]
        idx, Kb, db, dv1, dv2 = idx[keep], Kb[keep], db[keep], dv1[keep], dv2[keep]
        if idx.size == 0:
            continue
        expected[idx] = -(dv1 + dv2)
        # stop rule on the expected decrease of a full step
        if config.stop == "expected":
            small = expected[idx] <= config.expected_tol * np.maximum(1.0, np.abs(J[idx]))
            for j in np.flatnonzero(small):
                b = idx[j]
                active[b] = False
                reasons[b] = "expected_decrease"
                K[b] = Kb[j]
            idx, Kb, db, dv1, dv2 = (a[~small] for a in (idx, Kb, db, dv1, dv2))
            if idx.size == 0:
                continue
        # line search (4.13)
        eta = np.ones(idx.size)
        pending = np.arange(idx.size)
        while pending.size:
            p = pending
            ip = idx[p]
            Xn, Un, ok = forward_pass(_take(x0, ip), _take(X, ip), _take(U, ip), _take(Kb, p),
                                      _take(db, p), eta[p], k_consts, dt,
                                      backend=config.backend, parallel=par)
            still = []
            for j, (xs, us, fine) in enumerate(zip(Xn, Un, ok)):
                q = p[j]
                b = idx[q]
                Jn = evaluate(tasks[b], params, xs, us) if fine else np.inf
                exp_dec = -(eta[q] * dv1[q] + eta[q] ** 2 * dv2[q])
                actual = J[b] - Jn
                ratio = actual / exp_dec if exp_dec > 0 else (1.0 if actual >= 0 else -np.inf)
                if np.isfinite(Jn) and config.xi1 <= ratio <= config.xi2:
                    X[b], U[b], K[b] = xs, us, Kb[q]
                    J[b] = Jn
                    iterations[b] += 1
                    history[b].append(float(Jn))
                    if config.keep_history:
                        state_hist[b].append(xs.copy())
                    mu[b] = max(config.mu, mu[b] / config.mu_growth)
                    rel = config.expected_tol * max(1.0, abs(Jn))
                    if config.stop == "thesis" and abs(actual) < config.eps:
                        active[b], reasons[b] = False, "thesis_eps"
                    elif config.stop == "expected" and abs(actual) < rel:
                        active[b], reasons[b] = False, "cost_change"
                elif eta[q] * config.gamma < config.eta_min:
                    mu[b] *= config.mu_growth  # line search failed: regularize and retry
                    if mu[b] > config.mu_max:
                        active[b], reasons[b] = False, "line_search"
                else:
                    eta[q] *= config.gamma
                    still.append(q)
            pending = np.array(still, dtype=int)

    elapsed = time.perf_counter() - t0
    out = []
    for b, t in enumerate(tasks):
        terms = {k: float(v) for k, v in t.cost_terms(params, X[b], U[b]).items()}
        out.append(ILQRSolution(
            task=t, params=params, controls=U[b].copy(), states=X[b].copy(), gains=K[b].copy(),
            cost=float(J[b]), cost_terms=terms, cost_history=history[b],
            iterations=int(iterations[b]), stop_reason=reasons[b], time_s=elapsed,
            start=names[b], expected_decrease=float(expected[b]), state_history=state_hist[b]))
    return out


def _take(a: np.ndarray, index: np.ndarray) -> np.ndarray:
    """``a[index]``, without the copy when ``index`` is ``0, 1, ..., len(a) - 1``."""
    if index.size == a.shape[0] and (index.size == 0 or (index[0] == 0 and
                                                         index[-1] == index.size - 1)):
        return a
    return a[index]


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
