r"""The generic dense Riccati recursion (4.9)-(4.10) compiled: a benchmark reference.

The solver's backward pass (:func:`arm_env.baselines.riccati.backward_pass_arm`) fuses the
linearization (4.2), the cost expansion (4.3) and the recursion per step and uses the
structure of the arm's ``f_x, f_u``. This is the textbook form on precomputed dense
expansions (the arrays of ``tests/reference_ilqr.py``'s ``linearize`` and ``quadratize``),
with the same Q-function update (``riccati._gains_and_value``), compiled by numba:
``benchmarks/ilqr_speed.py`` times it beside the fused pass.
"""

from __future__ import annotations

import numpy as np

from arm_env.baselines.riccati import _gains_and_value
from arm_env.kernels import njit, prange


@njit(cache=False)  # not cached: it calls a kernel of another file
def _backward_one(fx, fu, lx, lxx, lu, luu, vN, SN, mu, reg_state, K, d):
    n_steps = fx.shape[0]
    nx, nu = fx.shape[1], fu.shape[2]
    v = vN.copy()
    S = SN.copy()
    SA = np.empty((nx, nx))
    SB = np.empty((nx, nu))
    Qx = np.empty(nx)
    Qu = np.empty(nu)
    Qxx = np.empty((nx, nx))
    Quu = np.empty((nu, nu))
    Qux = np.empty((nu, nx))
    Qreg = np.empty((nu, nu))
    rhs = np.empty((nu, nx + 1))
    sol = np.empty((nu, nx + 1))
    dv1 = 0.0
    dv2 = 0.0
    for k in range(n_steps - 1, -1, -1):
        A = fx[k]
        B = fu[k]
        for i in range(nx):
            for j in range(nx):
                acc = 0.0
                for m in range(nx):
                    acc += S[i, m] * A[m, j]
                SA[i, j] = acc
            for j in range(nu):
                acc = 0.0
                for m in range(nx):
                    acc += S[i, m] * B[m, j]
                SB[i, j] = acc
        for i in range(nx):
            acc = lx[k, i]
            for m in range(nx):
                acc += A[m, i] * v[m]
            Qx[i] = acc
            for j in range(i, nx):
                acc = lxx[k, i, j]
                for m in range(nx):
                    acc += A[m, i] * SA[m, j]
                Qxx[i, j] = acc
                Qxx[j, i] = acc
        for i in range(nu):
            acc = lu[k, i]
            for m in range(nx):
                acc += B[m, i] * v[m]
            Qu[i] = acc
            for j in range(nu):
                acc = luu[k, i, j]
                for m in range(nx):
                    acc += B[m, i] * SB[m, j]
                Quu[i, j] = acc
            for j in range(nx):
                acc = 0.0
                for m in range(nx):
                    acc += B[m, i] * SA[m, j]
                Qux[i, j] = acc
        # regularization (4.12): Q_uu + mu I, or (reg_state) the Q of S + mu I:
        # Q_uu + mu B'B and Q_ux + mu B'A
        for i in range(nu):
            for j in range(nx):
                acc = Qux[i, j]
                if reg_state:
                    for m in range(nx):
                        acc += mu * B[m, i] * A[m, j]
                rhs[i, j] = acc
            rhs[i, nx] = Qu[i]
            for j in range(nu):
                acc = Quu[i, j]
                if reg_state:
                    for m in range(nx):
                        acc += mu * B[m, i] * B[m, j]
                elif i == j:
                    acc += mu
                Qreg[i, j] = acc
        ok, ddv1, ddv2 = _gains_and_value(k, Qx, Qu, Qxx, Quu, Qux, Qreg, rhs, sol, K, d, v, S,
                                          mu, reg_state)
        if not ok:
            return k, dv1, dv2
        dv1 += ddv1
        dv2 += ddv2
    return -1, dv1, dv2


@njit(parallel=True, cache=False)
def _backward_batch(fx, fu, lx, lxx, lu, luu, vN, SN, mu, reg_state, K, d, fail, dv1, dv2):
    for b in prange(fx.shape[0]):
        fail[b], dv1[b], dv2[b] = _backward_one(fx[b], fu[b], lx[b], lxx[b], lu[b], luu[b],
                                                vN[b], SN[b], mu[b], reg_state, K[b], d[b])


def backward_pass_numba(fx, fu, lx, lxx, lu, luu, vN, SN, mu, reg_state=False):
    """The generic backward pass, compiled; arrays carry a leading problem axis ``B``.

    Shapes: ``fx (B,N,9,9)``, ``fu (B,N,9,3)``, ``lx (B,N,9)``, ``lxx (B,N,9,9)``,
    ``lu (B,N,3)``, ``luu (B,N,3,3)``, ``vN (B,9)``, ``SN (B,9,9)``, ``mu (B,)``.
    Returns ``K (B,N,3,9)``, ``d (B,N,3)``, ``fail (B,)``, ``dv1 (B,)``, ``dv2 (B,)``.
    """
    B, N = fx.shape[:2]
    nu = fu.shape[-1]
    K = np.zeros((B, N, nu, fx.shape[-1]))
    d = np.zeros((B, N, nu))
    fail = np.empty(B, dtype=np.int64)
    dv1 = np.empty(B)
    dv2 = np.empty(B)
    _backward_batch(fx, fu, lx, lxx, lu, luu, vN, SN, np.asarray(mu, dtype=np.float64),
                    bool(reg_state), K, d, fail, dv1, dv2)
    return K, d, fail, dv1, dv2
