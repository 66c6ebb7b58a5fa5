r"""Forward pass of iLQR on the nonlinear dynamics (thesis §4, step 3).

``u^k = ubar^k + eta d^k + K^k (x^k - xbar^k)``, ``x^{k+1} = f(x^k, u^k)`` (3.4), from ``x^1``.
The compiled version loops over problems in parallel; the numpy version runs the same
kernel (:func:`arm_env.dynamics._step_kernel`) one step at a time.
"""

from __future__ import annotations

import numpy as np

from arm_env._jit import HAVE_NUMBA, njit, prange
from arm_env.arrays import as_float_array
from arm_env.costs import SPEC_SIZE, _trajectory_cost_kernel
from arm_env.dynamics import _step_kernel, _step_nb

PARALLEL_MIN_BATCH = 4
"""Batches smaller than this run serially: numba's thread pool costs more than it saves on
one or two problems (and much more on a busy machine)."""


@njit
def _forward_one(x0, xbar, ubar, K, d, eta, k, dt, X, U):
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
        _step_nb(X[t], U[t], k, dt, X[t + 1])
        for i in range(nx):
            if not np.isfinite(X[t + 1, i]) or abs(X[t + 1, i]) > 1e8:
                return False
    return True


@njit(nogil=True)
def _forward_cost(x0, xbar, ubar, K, d, eta, kc, dt, run_spec, term_spec, X, U):
    if not _forward_one(x0, xbar, ubar, K, d, eta, kc, dt, X, U):
        return False, np.inf
    return True, _trajectory_cost_kernel(X, U, run_spec, term_spec, kc, dt)


def forward_pass_arm(x0, xbar, ubar, K, d, eta, run_spec, term_spec, params):
    """Compiled forward pass of one problem and the cost ``J`` of its new trajectory.

    Shapes as :func:`forward_pass` without the problem axis. Returns ``X``, ``U``, ``ok`` and
    ``J`` (``inf`` where the state left ``|x| < 1e8``). Compiled with numba (then it releases
    the GIL); pure Python without it.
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
    ok, J = _forward_cost(x0, xbar, ubar, K, d, float(eta), params.constants, float(params.dt),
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
    state left ``|x| < 1e8`` or became non-finite).
    """
    B, N, nu = ubar.shape
    X = np.empty((B, N + 1, x0.shape[-1]))
    U = np.empty((B, N, nu))
    ok = np.ones(B, dtype=np.bool_)
    eta = np.asarray(eta, dtype=np.float64)
    if backend == "numba" or (backend == "auto" and HAVE_NUMBA):
        kernel = _forward_batch if parallel and B >= PARALLEL_MIN_BATCH else _forward_serial
        kernel(x0, xbar, ubar, K, d, eta, constants, dt, X, U, ok)
        return X, U, ok
    X[:, 0] = x0
    with np.errstate(all="ignore"):
        for t in range(N):
            U[:, t] = ubar[:, t] + eta[:, None] * d[:, t] + np.einsum(
                "bij,bj->bi", K[:, t], X[:, t] - xbar[:, t])
            _step_kernel(X[:, t], U[:, t], constants, dt, X[:, t + 1])
    ok = np.all(np.isfinite(X) & (np.abs(X) <= 1e8), axis=(1, 2))
    return X, U, ok
