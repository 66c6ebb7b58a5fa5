r"""The solver's forward pass on the nonlinear dynamics (thesis §4, step 3).

``u^k = ubar^k + eta d^k + K^k (x^k - xbar^k)``, ``x^{k+1} = f(x^k, u^k)`` (3.4), from ``x^1``;
a state with an entry beyond :data:`arm_env.kernels.DIVERGENCE_LIMIT` (or not finite) ends
the rollout as diverged. :func:`forward_pass_arm` is the solver's (one problem, the cost ``J``
(3.5) summed from the task's cost vectors); :func:`forward_pass` runs a batch of problems (in
parallel threads). Both are compiled with numba; without it, or with ``backend="numpy"``
(``compiled=False``), the same code runs in the interpreter.
"""

from __future__ import annotations

import numpy as np

from arm_env.arrays import as_float_array
from arm_env.kernels import (
    DIVERGENCE_LIMIT,
    SPEC_SIZE,
    jitable,
    njit,
    prange,
    step,
    trajectory_cost,
    uncompiled,
    within_limit,
)

PARALLEL_MIN_BATCH = 4
"""Batches smaller than this run serially: numba's thread pool costs more than it saves on
one or two problems (and much more on a busy machine)."""


@jitable
def _forward_one(x0, xbar, ubar, K, d, eta, k, dt, X, U):
    """The closed-loop rollout of one problem into ``X``, ``U``; False where it diverged."""
    n_steps, nu = ubar.shape
    nx = x0.shape[0]
    for i in range(nx):
        X[0, i] = x0[i]
    dx = np.empty(nx)
    for t in range(n_steps):
        for i in range(nx):
            dx[i] = X[t, i] - xbar[t, i]
        for i in range(nu):
            acc = ubar[t, i] + eta * d[t, i]
            for j in range(nx):
                acc += K[t, i, j] * dx[j]
            U[t, i] = acc
        step(X[t], U[t], k, dt, X[t + 1])
        if not within_limit(X[t + 1], DIVERGENCE_LIMIT):
            return False
    return True


@njit(nogil=True)
def _forward_cost(x0, xbar, ubar, K, d, eta, kc, dt, run_spec, term_spec, X, U):
    if not _forward_one(x0, xbar, ubar, K, d, eta, kc, dt, X, U):
        return False, np.inf
    return True, trajectory_cost(X, U, run_spec, term_spec, kc, dt)


def forward_pass_arm(x0, xbar, ubar, K, d, eta, run_spec, term_spec, params, compiled=True):
    """The solver's forward pass of one problem and the cost ``J`` of its new trajectory.

    Shapes as :func:`forward_pass` without the problem axis. Returns ``X``, ``U``, ``ok`` and
    ``J`` (``inf`` where the rollout diverged). Compiled with numba (then it releases the
    GIL); the same code in the interpreter without it or with ``compiled=False``.
    """
    N = int(params.n_steps)
    x0 = as_float_array(x0, (9,), "x0")
    xbar = as_float_array(xbar, (N + 1, 9), "xbar")
    ubar = as_float_array(ubar, (N, 3), "ubar")
    K = as_float_array(K, (N, 3, 9), "K")
    d = as_float_array(d, (N, 3), "d")
    run_spec = as_float_array(run_spec, (SPEC_SIZE,), "run_spec")
    term_spec = as_float_array(term_spec, (SPEC_SIZE,), "term_spec")
    X = np.empty((N + 1, 9))
    U = np.empty((N, 3))
    fn = _forward_cost if compiled else uncompiled(_forward_cost)
    with np.errstate(all="ignore"):  # uncompiled: numpy scalars warn where numba does not
        ok, J = fn(x0, xbar, ubar, K, d, float(eta), params.constants, float(params.dt),
                   run_spec, term_spec, X, U)
    return X, U, bool(ok), float(J)


@njit(parallel=True)
def _forward_batch(x0, xbar, ubar, K, d, eta, k, dt, X, U, ok):
    for b in prange(x0.shape[0]):
        ok[b] = _forward_one(x0[b], xbar[b], ubar[b], K[b], d[b], eta[b], k, dt, X[b], U[b])


@njit
def _forward_serial(x0, xbar, ubar, K, d, eta, k, dt, X, U, ok):
    for b in range(x0.shape[0]):
        ok[b] = _forward_one(x0[b], xbar[b], ubar[b], K[b], d[b], eta[b], k, dt, X[b], U[b])


def forward_pass(x0, xbar, ubar, K, d, eta, constants, dt, backend="auto", parallel=True):
    """Closed-loop rollout for a batch of problems.

    Shapes: ``x0 (B,9)``, ``xbar (B,N+1,9)``, ``ubar (B,N,3)``, ``K (B,N,3,9)``, ``d (B,N,3)``,
    ``eta (B,)``. Returns ``X (B,N+1,9)``, ``U (B,N,3)`` and ``ok (B,)`` (False where the
    rollout diverged; its later states are unwritten). ``backend="numpy"`` runs the same code
    uncompiled (as without numba).
    """
    B, N, nu = ubar.shape
    X = np.empty((B, N + 1, x0.shape[-1]))
    U = np.empty((B, N, nu))
    ok = np.ones(B, dtype=np.bool_)
    eta = np.asarray(eta, dtype=np.float64)
    kernel = _forward_batch if parallel and B >= PARALLEL_MIN_BATCH else _forward_serial
    if backend == "numpy":
        kernel = uncompiled(_forward_serial)
    args = [np.ascontiguousarray(a, dtype=np.float64) for a in (x0, xbar, ubar, K, d, eta)]
    with np.errstate(all="ignore"):
        kernel(*args, constants, dt, X, U, ok)
    return X, U, ok
