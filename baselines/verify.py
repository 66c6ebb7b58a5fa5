r"""Independent optimality checks of the expert on the same discrete problem (3.4)-(3.5).

The expert (:func:`arm_env.baselines.expert.solve_expert`) claims a local minimum of

    J(u) = w_final q_final(x^{N+1}) + sum_{k=1..N} l(x^k) dt + sum_{k=1..N} w2 |u^k|^2 dt,
    x^{k+1} = x^k + dt (A(x^k) + B u^k),  x^1 = x_start.                         (3.4), (3.5)

:func:`verify_optimality` restarts a different optimizer from the expert's controls and
reports how much lower it gets, together with the first-order measure
``|dJ/du(u*)| / |dJ/du(0)|`` (exact adjoint gradient, :mod:`arm_env.baselines.adjoint`):

* ``method="lbfgs"``: scipy's L-BFGS-B on the exact adjoint gradient, tight tolerances;
* ``method="ipopt"``: CasADi + IPOPT on a **separate implementation** of the problem: the
  inertia matrix ``M`` and bias ``L`` of (2.4) (docs/model.md#inertia-matrix-and-bias) built
  symbolically from the segment lengths and masses, the Euler step (3.4) and every task's cost
  term written again in CasADi operations, multiple shooting (states and controls as
  variables, the steps as equality constraints), exact Hessians. It shares no model code with
  the expert, so agreement also checks the model. ``casadi`` is imported lazily
  (``pip install arm-holding-rod[bench]``).

The cost each optimizer reaches is always re-evaluated with the package's own rollout and
:meth:`arm_env.tasks.Task.total_cost` on its controls, so the numbers compare like with like.
A relative improvement above ``~1e-6`` means the expert had not converged (or sits in a
worse basin reachable by descent, which from its own point means the same).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from arm_env.baselines.adjoint import cost_and_gradient, relative_gradient_norm, simulate
from arm_env.kernels import (
    CENTER,
    DELTA,
    POINT,
    RADIUS,
    STATE,
    VELOCITY,
    W_BARRIER,
    W_EFFORT,
    W_POINT,
    W_STATE,
    W_TWIST,
    W_VELOCITY,
)
from arm_env.params import ArmParams
from arm_env.tasks import Task

METHODS = ("lbfgs", "ipopt")
# beta of docs/model.md#inertia-convention (rotational inertia factor), written here again on
# purpose
_BETA = {"physical": 1.0, "thesis": 4.0}


@dataclass
class VerificationResult:
    """Outcome of one independent re-optimization from the expert's controls.

    Attributes:
        method: ``"lbfgs"`` or ``"ipopt"``.
        task: the task's name.
        cost_expert: ``J`` (3.5) of the expert's controls (package rollout).
        cost: ``J`` of the optimizer's controls (package rollout and cost).
        relative_improvement: ``(cost_expert - cost) / |cost_expert|`` (> 0: the optimizer went
            lower; the expert passes when it is ``<= 1e-6``).
        grad_norm: ``|dJ/du|`` at the expert's controls (Euclidean over all ``N x 3``).
        grad_norm_zero: ``|dJ/du|`` at zero controls (the iLQR start (4.15)).
        relative_gradient: ``grad_norm / grad_norm_zero``.
        iterations, evaluations: optimizer iterations and cost evaluations.
        time_s: wall time of the optimizer run.
        message: the optimizer's own termination message.
        controls: the optimizer's controls (N, 3).
        extra: method specifics (IPOPT: the CasADi model's ``J`` at the expert's controls and
            its largest dynamics defect along the package's rollout, i.e. the agreement of
            the two implementations).
    """

    method: str
    task: str
    cost_expert: float
    cost: float
    relative_improvement: float
    grad_norm: float
    grad_norm_zero: float
    relative_gradient: float
    iterations: int
    evaluations: int
    time_s: float
    message: str
    controls: np.ndarray = field(repr=False)
    extra: dict[str, float] = field(default_factory=dict)

    def passed(self, improvement_tol: float = 1e-6) -> bool:
        """True when the optimizer found no cost lower by more than ``improvement_tol``."""
        return bool(self.relative_improvement <= improvement_tol)


def _rel_improvement(j_ref: float, j_new: float) -> float:
    return (j_ref - j_new) / max(abs(j_ref), 1e-300)


# ----------------------------------------------------------------------- L-BFGS-B
def run_lbfgs(task: Task, params: ArmParams, controls: np.ndarray, *, max_iter: int = 20000,
              max_fun: int = 50000, ftol: float = 1e-15, gtol: float = 1e-14,
              memory: int = 50, target: float | None = None, time_limit: float | None = None
              ) -> tuple[np.ndarray, float, int, int, str, list[tuple[float, float]]]:
    """scipy L-BFGS-B on ``J`` with the exact adjoint gradient from ``controls``.

    ``target``: stop (via the callback) as soon as ``J <= target``; ``time_limit``: stop after
    that many seconds (both used by the speed benchmark). Returns ``(u, J, iterations,
    evaluations, message, trace)`` with ``trace`` the ``(elapsed_s, J)`` of every iteration;
    ``u``, ``J`` are the best evaluated.
    """
    from scipy.optimize import minimize

    n = params.n_steps
    t0 = time.perf_counter()
    trace: list[tuple[float, float]] = []
    best = {"J": math.inf, "u": np.asarray(controls, dtype=np.float64).copy()}

    def fun(z: np.ndarray) -> tuple[float, np.ndarray]:
        u = z.reshape(n, 3)
        J, g = cost_and_gradient(task, params, u)
        if not math.isfinite(J):
            return 1e300, np.zeros_like(z)
        if J < best["J"]:
            best["J"], best["u"] = J, u.copy()
        return J, g.ravel()

    def callback(intermediate_result: Any) -> None:
        J = float(intermediate_result.fun)
        trace.append((time.perf_counter() - t0, J))
        if target is not None and J <= target:
            raise StopIteration
        if time_limit is not None and trace[-1][0] > time_limit:
            raise StopIteration

    res = minimize(fun, np.asarray(controls, dtype=np.float64).ravel(), jac=True,
                   method="L-BFGS-B", callback=callback,
                   options={"maxiter": max_iter, "maxfun": max_fun, "ftol": ftol,
                            "gtol": gtol, "maxcor": memory})
    return best["u"], float(best["J"]), int(res.nit), int(res.nfev), str(res.message), trace


# ----------------------------------------------------------------------- CasADi model
def _casadi_model(params: ArmParams):
    """Symbolic Euler step (3.4) ``F(x, u) -> x + dt (A(x) + B u)`` with ``M``, ``L`` of (2.4).

    The formulas of docs/model.md#inertia-matrix-and-bias:

    ``a_ki = 1 (i<k), 1/2 (i=k), 0 (i>k)``, ``mu_ij = sum_k m_k a_ki a_kj``,
    ``M_ij = mu_ij l_i l_j cos(th_i - th_j) + delta_ij beta m_i l_i^2 / 12``,
    ``L_i = sum_j mu_ij l_i l_j sin(th_i - th_j) dth_j^2 + g l_i cos(th_i) sum_k m_k a_ki``.
    """
    import casadi as ca

    l, m, g, dt = list(params.lengths), list(params.masses), params.g, params.dt
    beta = _BETA[params.inertia]

    def a(k: int, i: int) -> float:
        return 1.0 if i < k else (0.5 if i == k else 0.0)

    mu = [[sum(m[k] * a(k, i) * a(k, j) for k in range(3)) for j in range(3)] for i in range(3)]
    x = ca.SX.sym("x", 9)
    u = ca.SX.sym("u", 3)
    th, dth, tau = x[0:3], x[3:6], x[6:9]
    M = ca.SX(3, 3)
    L = ca.SX(3, 1)
    for i in range(3):
        Li = g * l[i] * ca.cos(th[i]) * sum(m[k] * a(k, i) for k in range(3))
        for j in range(3):
            M[i, j] = mu[i][j] * l[i] * l[j] * ca.cos(th[i] - th[j])
            Li = Li + mu[i][j] * l[i] * l[j] * ca.sin(th[i] - th[j]) * dth[j] ** 2
        M[i, i] = M[i, i] + beta * m[i] * l[i] ** 2 / 12.0
        L[i] = Li
    ddth = ca.solve(M, tau - L)
    x_next = ca.vertcat(th + dt * dth, dth + dt * ddth, tau + dt * u)
    return ca.Function("euler_step", [x, u], [x_next])


def _casadi_gripper(params: ArmParams, x: Any) -> tuple[Any, Any]:
    """Gripper position (2.1) and velocity ``sum_k l_k dth_k (-sin th_k, cos th_k)``."""
    import casadi as ca

    l = params.lengths
    pos = ca.vertcat(sum(l[k] * ca.cos(x[k]) for k in range(3)),
                     sum(l[k] * ca.sin(x[k]) for k in range(3)))
    vel = ca.vertcat(sum(-l[k] * x[3 + k] * ca.sin(x[k]) for k in range(3)),
                     sum(l[k] * x[3 + k] * ca.cos(x[k]) for k in range(3)))
    return pos, vel


def _casadi_cost(spec: np.ndarray, params: ArmParams, x: Any) -> Any:
    """The state part of a cost vector (``Task.running_spec``, ``Task.terminal_spec``; the
    terms of docs/tasks.md#cost-terms, each with its weight) in CasADi operations: their
    formulas, not the package's kernels."""
    import casadi as ca

    pos, vel = _casadi_gripper(params, x)
    out = ca.SX(0)
    if spec[W_STATE]:  # (4.14)
        out += spec[W_STATE] * ca.sumsqr(x - ca.DM(spec[STATE]))
    if spec[W_POINT]:  # (6.1)
        out += spec[W_POINT] * ca.sumsqr(pos - ca.DM(spec[POINT]))
    if spec[W_VELOCITY]:  # §6.1, Fig. 7
        out += spec[W_VELOCITY] * ca.sumsqr(vel - ca.DM(spec[VELOCITY]))
    if spec[W_TWIST]:  # Remark 6
        out += spec[W_TWIST] * (x[0] ** 2 + (x[1] - x[0]) ** 2 + (x[2] - x[1]) ** 2)
    if spec[W_BARRIER]:
        # §6.2 with r^2 (docs/decisions.md#d3-obstacle-barrier): s^-2 for s >= delta, below it
        # the quadratic with the same value, slope and curvature at delta (written as a Taylor
        # expansion about max(s, delta), which is exactly s^-2 above delta).
        radius, delta = float(spec[RADIUS]), float(spec[DELTA])
        s = ca.sumsqr(pos - ca.DM(spec[CENTER])) - radius ** 2
        sp = ca.fmax(s, delta)
        ds = ca.fmin(s - delta, 0.0)
        out += spec[W_BARRIER] * (sp ** -2 - 2.0 * sp ** -3 * ds + 3.0 * sp ** -4 * ds ** 2)
    return out


def _casadi_problem(task: Task, params: ArmParams):
    """Functions ``step(x, u)``, ``stage(x, u) = (l(x) + w2 |u|^2) dt`` and
    ``terminal(x) = w_final q_final(x)`` of (3.5), from the task's cost vectors."""
    import casadi as ca

    x = ca.SX.sym("x", 9)
    u = ca.SX.sym("u", 3)
    run, term = task.running_spec, task.terminal_spec
    stage = ca.Function("stage", [x, u], [(_casadi_cost(run, params, x)
                                           + run[W_EFFORT] * ca.sumsqr(u)) * params.dt])
    terminal = ca.Function("terminal", [x], [_casadi_cost(term, params, x)])
    return _casadi_model(params), stage, terminal


def casadi_cost(task: Task, params: ArmParams, controls: np.ndarray) -> tuple[float, float]:
    """``J`` of the CasADi model (single shooting through its own step) at ``controls``, and
    the largest defect ``|x^{k+1} - F_casadi(x^k, u^k)|`` along the package's rollout."""
    step, stage, terminal = _casadi_problem(task, params)
    n = params.n_steps
    u = np.asarray(controls, dtype=np.float64)
    X = simulate(task, params, u)
    defect = float(np.abs(np.asarray(step.map(n)(X[:-1].T, u.T)) - X[1:].T).max())
    x = np.asarray(task.x_start, dtype=np.float64)
    J = 0.0
    for k in range(n):  # independent rollout in the CasADi model
        J += float(stage(x, u[k]))
        x = np.asarray(step(x, u[k])).ravel()
    J += float(terminal(x))
    return J, defect


def run_ipopt(task: Task, params: ArmParams, controls: np.ndarray, *, max_iter: int = 1000,
              tol: float = 1e-12, print_level: int = 0, timings: dict[str, float] | None = None
              ) -> tuple[np.ndarray, float, int, int, str]:
    """IPOPT on the multiple-shooting NLP of (3.4)-(3.5) from ``controls`` (and their states).

    Variables ``u^1..u^N`` and ``x^2..x^{N+1}``; constraints ``x^{k+1} = F(x^k, u^k)``.
    Returns ``(u, J_casadi, iterations, evaluations, status)``; ``timings`` (if given) receives
    ``setup_s`` (building the NLP) and ``solve_s`` (the IPOPT call).
    """
    t_setup = time.perf_counter()
    import casadi as ca

    step, stage, terminal = _casadi_problem(task, params)
    n = params.n_steps
    u0 = np.asarray(controls, dtype=np.float64)
    X0 = simulate(task, params, u0)
    U = ca.MX.sym("U", 3, n)
    Xf = ca.MX.sym("X", 9, n)  # x^2 .. x^{N+1}
    x1 = ca.DM(np.asarray(task.x_start, dtype=np.float64))
    Xall = ca.horzcat(x1, Xf)
    Fm, Sm = step.map(n, "serial"), stage.map(n, "serial")
    defects = Fm(Xall[:, :n], U) - Xf
    J = ca.sum2(Sm(Xall[:, :n], U)) + terminal(Xf[:, n - 1])
    z = ca.vertcat(ca.vec(U), ca.vec(Xf))
    nlp = {"x": z, "f": J, "g": ca.vec(defects)}
    opts = {"ipopt.print_level": print_level, "print_time": False, "ipopt.tol": tol,
            "ipopt.max_iter": max_iter, "ipopt.sb": "yes",
            "ipopt.constr_viol_tol": 1e-12, "ipopt.acceptable_iter": 0}
    solver = ca.nlpsol("ipopt_arm", "ipopt", nlp, opts)
    t_setup = time.perf_counter() - t_setup
    z0 = np.concatenate([u0.T.ravel(order="F"), X0[1:].T.ravel(order="F")])
    t_solve = time.perf_counter()
    sol = solver(x0=z0, lbg=0.0, ubg=0.0)
    t_solve = time.perf_counter() - t_solve
    stats = solver.stats()
    zs = np.asarray(sol["x"]).ravel()
    u = zs[: 3 * n].reshape(n, 3)
    nfev = int(stats.get("n_call_nlp_f", 0))
    if timings is not None:
        timings["setup_s"] = t_setup
        timings["solve_s"] = t_solve
    return u, float(sol["f"]), int(stats.get("iter_count", -1)), nfev, str(stats["return_status"])


# ----------------------------------------------------------------------- entry point
def polish(task: Task, params: ArmParams, controls: np.ndarray, *, lbfgs_iter: int = 5000,
           ipopt_iter: int = 300) -> tuple[np.ndarray, float]:
    """Descend from ``controls`` to the local minimum of (3.5) they lie in: L-BFGS on the
    adjoint gradient, then IPOPT from its point (if CasADi is installed). Returns the controls
    and their ``J`` by the package's rollout and cost."""
    import importlib.util

    u, *_ = run_lbfgs(task, params, controls, max_iter=lbfgs_iter)
    if importlib.util.find_spec("casadi") is not None:
        u, *_ = run_ipopt(task, params, u, max_iter=ipopt_iter)
    return u, float(cost_and_gradient(task, params, u)[0])


def verify_controls(task: Task, params: ArmParams, controls: np.ndarray, method: str = "lbfgs",
                    cost_expert: float | None = None, **options: Any) -> VerificationResult:
    """Re-optimize (3.5) from ``controls`` with ``method``; see :func:`verify_optimality`."""
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; choose one of {METHODS}")
    u0 = np.asarray(controls, dtype=np.float64)
    J0, _ = cost_and_gradient(task, params, u0)
    if cost_expert is not None and not math.isclose(J0, cost_expert, rel_tol=1e-9):
        raise ValueError(f"the solution's cost {cost_expert} is not J of its controls ({J0})")
    g, g0, rel = relative_gradient_norm(task, params, u0)
    extra: dict[str, float] = {}
    t0 = time.perf_counter()
    if method == "lbfgs":
        u, _, nit, nfev, msg, _ = run_lbfgs(task, params, u0, **options)
    else:
        u, j_nlp, nit, nfev, msg = run_ipopt(task, params, u0, **options)
        extra["ipopt_objective"] = j_nlp
    elapsed = time.perf_counter() - t0
    if method == "ipopt":
        j_model, defect = casadi_cost(task, params, u0)
        extra["casadi_cost_at_expert"] = j_model
        extra["casadi_cost_rel_diff"] = abs(j_model - J0) / max(abs(J0), 1e-300)
        extra["casadi_max_defect"] = defect
    J_report, _ = cost_and_gradient(task, params, u)  # the package's J of its controls
    return VerificationResult(
        method=method, task=task.name, cost_expert=J0, cost=J_report,
        relative_improvement=_rel_improvement(J0, J_report), grad_norm=g, grad_norm_zero=g0,
        relative_gradient=rel, iterations=nit, evaluations=nfev, time_s=elapsed, message=msg,
        controls=u, extra=extra)


def verify_optimality(solution: Any, method: str = "lbfgs", *, task: Task | None = None,
                      params: ArmParams | None = None, **options: Any) -> VerificationResult:
    """Check an expert solution against an independent optimizer on the same problem.

    Args:
        solution: an :class:`~arm_env.baselines.ilqr.ILQRSolution` (anything with ``task``,
            ``params``, ``controls`` and ``cost``), or an ``(N, 3)`` array of controls together
            with ``task=`` and ``params=``.
        method: ``"lbfgs"`` (scipy L-BFGS-B, exact adjoint gradient) or ``"ipopt"`` (CasADi,
            separate symbolic model, multiple shooting).
        options: passed to :func:`run_lbfgs` (``max_iter``, ``ftol``, ``gtol``, ``memory``) or
            :func:`run_ipopt` (``max_iter``, ``tol``, ``print_level``).

    Returns:
        :class:`VerificationResult`: the cost reached, the relative improvement over the expert
        (should be ``<= 1e-6``) and ``|dJ/du|`` at the expert relative to that at zero control.
    """
    if isinstance(solution, np.ndarray):
        if task is None or params is None:
            raise ValueError("controls given as an array need task= and params=")
        return verify_controls(task, params, solution, method, **options)
    task = task or solution.task
    params = params or solution.params
    return verify_controls(task, params, solution.controls, method,
                           cost_expert=float(solution.cost), **options)
