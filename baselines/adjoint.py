r"""Exact gradient of the discrete cost (3.5) with respect to the controls (adjoint method).

Problem (3.5) on the Euler grid (3.4):

    J(u) = w_final q_final(x^{N+1}) + sum_{k=1..N} l(x^k) dt + sum_{k=1..N} w2 |u^k|^2 dt,
    x^{k+1} = f(x^k, u^k) = x^k + dt (A(x^k) + B u^k),   x^1 = x_start,

with ``l = w1 q + w_twist <x, Qhat x>`` (Remark 6). Differentiating the Lagrangian
``J + sum_k lambda^{k+1}' (f(x^k, u^k) - x^{k+1})`` gives the costate (adjoint) recursion

    lambda^{N+1} = grad(w_final q_final)(x^{N+1}),
    lambda^k     = l_x(x^k) dt + f_x^k' lambda^{k+1},        k = N .. 2,
    dJ/du^k      = 2 w2 dt u^k + f_u^k' lambda^{k+1},         k = 1 .. N,

with the exact Jacobians ``f_x, f_u`` of :func:`arm_env.kernels.step_jacobians`
(``f_u = dt [0; 0; I]``). One rollout, one batched Jacobian call and one backward sweep:
the gradient costs about two rollouts, whatever ``N``. This is the first-order optimality
test of the expert (``dJ/du = 0`` at a stationary point of (3.5)) and the gradient that
:mod:`arm_env.baselines.verify` hands to L-BFGS.
"""

from __future__ import annotations

import numpy as np

from arm_env.baselines.ilqr import open_loop_rollout
from arm_env.kernels import CONTROL_DIM, STATE_DIM, njit, step_jacobians
from arm_env.params import ArmParams
from arm_env.tasks import Task

__all__ = ["cost_and_gradient", "costate", "relative_gradient_norm", "simulate"]


@njit
def _costate_sweep(fx: np.ndarray, lx_dt: np.ndarray, lam_final: np.ndarray,
                   lam: np.ndarray) -> None:
    """``lam[k] = lambda^{k+1}`` (0-based ``k = 0..N``): ``lam[N] = lambda^{N+1}`` and
    ``lam[k-1] = lx_dt[k] + fx[k]' lam[k]`` for ``k = N-1 .. 1``; ``lam[0]`` is ``lambda^1``
    without the (constant) start state's running term (unused by the gradient)."""
    n = fx.shape[0]
    nx = fx.shape[1]
    for i in range(nx):
        lam[n, i] = lam_final[i]
    for k in range(n - 1, -1, -1):
        for j in range(nx):
            acc = lx_dt[k, j] if k > 0 else 0.0
            for i in range(nx):
                acc += fx[k, i, j] * lam[k + 1, i]
            lam[k, j] = acc


def _check(task: Task, params: ArmParams, controls: np.ndarray) -> np.ndarray:
    if not isinstance(task, Task):
        raise TypeError(f"task must be an arm_env.tasks.Task, got {type(task).__name__}")
    u = np.asarray(controls, dtype=np.float64)
    if u.shape != (params.n_steps, CONTROL_DIM):
        raise ValueError(f"controls must have shape ({params.n_steps}, 3), got {u.shape}")
    return u


def simulate(task: Task, params: ArmParams, controls: np.ndarray) -> np.ndarray:
    """States ``x^1..x^{N+1}`` (N+1, 9) of (3.4) from ``task.x_start`` (compiled if possible).

    A rollout that diverges (a state beyond :data:`~arm_env.kernels.DIVERGENCE_LIMIT` or
    non-finite) comes back non-finite."""
    u = _check(task, params, controls)
    x0 = np.asarray(task.x_start, dtype=np.float64)
    return open_loop_rollout(params, x0[None], u[None])[0]


def costate(task: Task, params: ArmParams, states: np.ndarray) -> np.ndarray:
    """Costates ``lambda^2..lambda^{N+1}`` (N, 9) along ``states`` (N+1, 9), by the recursion
    in the module docstring: row ``k`` (0-based) is ``lambda^{k+2} = dJ/dx^{k+2}``."""
    states = np.asarray(states, dtype=np.float64)
    fx, _ = step_jacobians(params, states[:-1])
    _, lx, _ = task.running_derivatives(params, states[:-1], order=1)
    _, q_x, _ = task.terminal_derivatives(params, states[-1], order=1)
    lam = np.empty((states.shape[0], STATE_DIM))
    _costate_sweep(np.ascontiguousarray(fx), np.ascontiguousarray(lx * params.dt),
                   np.ascontiguousarray(q_x, dtype=np.float64), lam)
    return lam[1:]


def cost_and_gradient(task: Task, params: ArmParams, controls: np.ndarray
                      ) -> tuple[float, np.ndarray]:
    """``J`` (3.5) and its exact gradient ``dJ/du`` (N, 3) by the adjoint recursion.

    Args:
        task: the cost (3.5) and the start state ``x^1``.
        params: arm parameters (``dt``, ``N``).
        controls: ``u^1..u^N``, shape ``(N, 3)`` [N·m/s].

    Returns:
        ``(J, grad)``; ``J`` is ``inf`` and ``grad`` NaN when the rollout diverges.
    """
    u = _check(task, params, controls)
    with np.errstate(all="ignore"):
        states = simulate(task, params, u)
        if not np.all(np.isfinite(states)):
            return float("inf"), np.full_like(u, np.nan)
        J = float(task.total_cost(params, states, u))
        lam = costate(task, params, states)
    # r_u = 2 w2 dt u from the running cost vector; f_u^k' lambda^{k+1} = dt lambda^{k+1}[6:9]
    # (f_u = dt [0; 0; I])
    grad = task.effort_derivatives(u, order=1, scale=params.dt)[1] + params.dt * lam[:, 6:9]
    return J, grad


def relative_gradient_norm(task: Task, params: ArmParams, controls: np.ndarray
                           ) -> tuple[float, float, float]:
    """``(|dJ/du(u)|, |dJ/du(0)|, ratio)``: the first-order optimality measure of ``u``.

    The Euclidean norm over all ``N x 3`` entries; the ratio to the gradient at zero control
    (the iLQR start (4.15)) makes it independent of the task's scale.
    """
    _, g = cost_and_gradient(task, params, controls)
    _, g0 = cost_and_gradient(task, params, np.zeros((params.n_steps, CONTROL_DIM)))
    n, n0 = float(np.linalg.norm(g)), float(np.linalg.norm(g0))
    return n, n0, n / n0 if n0 > 0 else float("inf")
