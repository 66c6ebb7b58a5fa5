r"""The solver's backward pass: the Riccati recursion (4.9)-(4.10) in Q-function form.

For each step ``k = N .. 1`` (0-based ``N-1 .. 0`` here), with ``A = f_x``, ``B = f_u``:

    Q_x  = l_x + A' v          Q_u  = l_u + B' v
    Q_xx = l_xx + A' S A       Q_uu = l_uu + B' S B + mu I      Q_ux = B' S A
    K = -Q_uu^-1 Q_ux,  d = -Q_uu^-1 Q_u                      (du = K dx + d, (4.8))
    v = Q_x + K' Q_uu d + K' Q_u + Q_ux' d
    S = Q_xx + K' Q_uu K + K' Q_ux + Q_ux' K

starting from ``v^{N+1} = q_x(xbar^{N+1})``, ``S_{N+1} = q_xx`` (the consistent form of
(4.3)-(4.6), docs/decisions.md#e1-expansion-about-the-corrected-trajectory). ``mu`` is the
regularization (4.12), docs/expert.md#regularization. The thesis's Phi-form equals this
without second-order dynamics terms. Returns the expected change of the cost along
``du(eta) = K dx + eta d``: ``dJ(eta) = eta * dv1 + eta^2 * dv2``.

One implementation, :func:`backward_pass_arm`: a compiled pass that computes, per step, the
Jacobians, the cost expansion from the task's cost vectors and, optionally, DDP's
second-order term ``Q_xx += sum_i v'_i f_i,xx``, and uses the structure of the arm's
``f_x, f_u`` (the kernels of :mod:`arm_env.kernels`). Without numba (or uncompiled,
``ILQRConfig(backend="numpy")``) the same code runs in the interpreter. It returns ``-1`` on
success or the step index where ``Q_uu`` was not positive definite. The generic dense
recursion on precomputed expansions is ``tests/reference_ilqr.py`` (numpy, the reference the
solver is tested against) and ``benchmarks/generic_riccati.py`` (compiled, for timings).
"""

from __future__ import annotations

import numpy as np

from arm_env.arrays import as_float_array
from arm_env.kernels import (
    SPEC_SIZE,
    STATE_WEIGHT_SLOTS,
    accel_from_trig,
    accel_hessian_from,
    accel_jacobian_from,
    cost,
    effort,
    effort_hessian,
    inline_jitable,
    njit,
    trig,
    uncompiled,
)


@inline_jitable
def _cholesky_solve3(Q, rhs, out):
    """Solve ``Q X = rhs`` for a 3x3 SPD ``Q`` (Cholesky); ``rhs`` is (3, m). False if not PD."""
    a00 = Q[0, 0]
    if not a00 > 0.0:
        return False
    l00 = np.sqrt(a00)
    r00 = 1.0 / l00
    l10 = Q[1, 0] * r00
    l20 = Q[2, 0] * r00
    a11 = Q[1, 1] - l10 * l10
    if not a11 > 0.0:
        return False
    r11 = 1.0 / np.sqrt(a11)
    l21 = (Q[2, 1] - l20 * l10) * r11
    a22 = Q[2, 2] - l20 * l20 - l21 * l21
    if not a22 > 0.0:
        return False
    r22 = 1.0 / np.sqrt(a22)
    for j in range(rhs.shape[1]):
        y0 = rhs[0, j] * r00
        y1 = (rhs[1, j] - l10 * y0) * r11
        y2 = (rhs[2, j] - l20 * y0 - l21 * y1) * r22
        x2 = y2 * r22
        x1 = (y1 - l21 * x2) * r11
        out[0, j] = (y0 - l10 * x1 - l20 * x2) * r00
        out[1, j] = x1
        out[2, j] = x2
    return True


@inline_jitable  # inlined into the pass: ~10 % (no call with 15 array arguments)
def _gains_and_value(k, Qx, Qu, Qxx, Quu, Qux, Qreg, rhs, sol, K, d, v, S, mu, reg_state):
    """Step ``k`` of (4.8)-(4.10) from its Q-function: gains ``K^k, d^k`` (from the regularized
    ``Qreg`` and ``rhs = [Q_ux | Q_u]``), the expected-decrease terms, and ``v, S`` in place.

    ``v = Qx + K'(Quu d + Qu) + Qux' d``, ``S = Qxx + K'Quu K + K'Qux + Qux'K`` (Tassa et al.
    2012). With ``Qreg = Quu + mu I`` (control regularization) ``Quu K = -Qux - mu K`` and
    ``Quu d = -Qu - mu d``, so these are ``S = Qxx + (Qux - mu K)' K``,
    ``v = Qx + (Qux - mu K)' d``: the same numbers with half the products (to rounding: unlike
    the full form, which is stationary in ``K``, these pass ``K``'s rounding on at first order;
    6e-13 relative against 1e-14 on the Fig. 3 solution, where ``cond(Qreg) <= 12``). Returns
    ``(ok, d'Q_u, d'Q_uu d / 2)``; ``ok`` is False where ``Qreg`` is not positive definite.
    ``sol`` holds ``[K | d]`` afterwards.
    """
    nx, nu = Qx.shape[0], Qu.shape[0]
    if not _cholesky_solve3(Qreg, rhs, sol):
        return False, 0.0, 0.0
    dv1 = 0.0
    for i in range(nu):
        for j in range(nx + 1):
            sol[i, j] = -sol[i, j]  # [K | d]
        for j in range(nx):
            K[k, i, j] = sol[i, j]
        d[k, i] = sol[i, nx]
        dv1 += sol[i, nx] * Qu[i]
    d0, d1, d2 = sol[0, nx], sol[1, nx], sol[2, nx]
    dv2 = 0.5 * (d0 * (Quu[0, 0] * d0 + Quu[0, 1] * d1 + Quu[0, 2] * d2)
                 + d1 * (Quu[1, 0] * d0 + Quu[1, 1] * d1 + Quu[1, 2] * d2)
                 + d2 * (Quu[2, 0] * d0 + Quu[2, 1] * d1 + Quu[2, 2] * d2))
    # Z = the coefficients of K (and d) in S (and v): rhs[:, :nx] = Qux - mu K, or in general
    # (state regularization) [Quu K + Qux | Quu d + Qu] with the K'.. + Qux'.. sums below
    if reg_state:
        for i in range(nu):
            q0, q1, q2 = Quu[i, 0], Quu[i, 1], Quu[i, 2]
            for j in range(nx + 1):
                rhs[i, j] = q0 * sol[0, j] + q1 * sol[1, j] + q2 * sol[2, j]
            for j in range(nx):
                rhs[i, j] += Qux[i, j]
            rhs[i, nx] += Qu[i]
        for i in range(nx):
            k0, k1, k2 = sol[0, i], sol[1, i], sol[2, i]
            u0, u1, u2 = Qux[0, i], Qux[1, i], Qux[2, i]
            v[i] = (Qx[i] + k0 * rhs[0, nx] + k1 * rhs[1, nx] + k2 * rhs[2, nx]
                    + u0 * d0 + u1 * d1 + u2 * d2)
            for j in range(i, nx):
                S[i, j] = (Qxx[i, j] + k0 * rhs[0, j] + k1 * rhs[1, j] + k2 * rhs[2, j]
                           + u0 * sol[0, j] + u1 * sol[1, j] + u2 * sol[2, j])
    else:
        for i in range(nx):
            z0 = Qux[0, i] - mu * sol[0, i]
            z1 = Qux[1, i] - mu * sol[1, i]
            z2 = Qux[2, i] - mu * sol[2, i]
            v[i] = Qx[i] + z0 * d0 + z1 * d1 + z2 * d2
            for j in range(i, nx):
                S[i, j] = Qxx[i, j] + z0 * sol[0, j] + z1 * sol[1, j] + z2 * sol[2, j]
    for i in range(nx):
        for j in range(i):
            S[i, j] = S[j, i]
    return True, dv1, dv2


@njit(nogil=True)
def _backward_arm(X, U, run_spec, term_spec, kc, dt, gn, second_order, mu, reg_state, K, d,
                  quu_out):
    """The solver's backward pass for the arm (3.4), fused with the expansion of §4.

    At each step ``k = N .. 1`` it builds, in registers, the exact ``f_x = I + dt E``
    (``E = [[0, I, 0], [jac], [0, 0, 0]]``, ``jac = d ddtheta / dx``) and ``f_u = dt [0; 0; I]``,
    the cost expansion (4.3) from the cost vectors (:mod:`arm_env.costs`), and, with
    ``second_order``, DDP's term ``sum_i v'_i f_i,xx = dt sum_r v'_{3+r} d2 ddtheta_r / dx2``
    (``f_ux = f_uu = 0`` here: ``u`` enters the step linearly and alone). The products with
    ``f_x, f_u`` use their structure (a third of the dense flops); the recursion is
    the generic one's (``tests/reference_ilqr.py``). Returns ``(fail, dv1, dv2)``;
    ``fail = -1`` on success. ``quu_out (N, 3, 3)`` receives each step's unregularized
    ``Q_uu``.
    """
    n_steps = U.shape[0]
    nx, nu = 9, 3
    v = np.zeros(nx)
    S = np.zeros((nx, nx))
    cost(X[n_steps], term_spec, 1.0, kc, 2, gn, v, S)
    J = np.empty((3, nx))
    lx = np.zeros(nx)
    lxx = np.zeros((nx, nx))
    has_running = False
    for i in STATE_WEIGHT_SLOTS:
        if run_spec[i] != 0.0:
            has_running = True
    hess = np.zeros((nx, nx))
    p = np.empty(3)
    SA = np.empty((nx, nx))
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
    lu = np.empty(nu)
    ruu = effort_hessian(run_spec, dt)  # l_uu = ruu I, l_ux = 0
    for k in range(n_steps - 1, -1, -1):
        x = X[k]
        cs = trig(x)  # shared by the Jacobian and DDP's term
        am = accel_from_trig(x, kc, cs)
        accel_jacobian_from(x, kc, cs, am, J)
        if second_order:
            for r in range(3):
                p[r] = dt * v[3 + r]
            accel_hessian_from(x, p, kc, J, cs, am, hess)
        if has_running:
            lx[:] = 0.0
            lxx[:] = 0.0
            cost(x, run_spec, dt, kc, 2, gn, lx, lxx)
        # SA = S (I + dt E);  (S E)[:, j] = S[:, j-3] (3 <= j < 6) + sum_r S[:, 3+r] J[r, j]
        for i in range(nx):
            for j in range(nx):
                acc = S[i, 3] * J[0, j] + S[i, 4] * J[1, j] + S[i, 5] * J[2, j]
                if 3 <= j < 6:
                    acc += S[i, j - 3]
                SA[i, j] = S[i, j] + dt * acc
        # Qxx = lxx + SA + dt E' SA (+ hess), (E' M)[i, :] = M[i-3, :] (3 <= i < 6)
        #   + sum_r J[r, i] M[3+r, :]
        for i in range(nx):
            ev = J[0, i] * v[3] + J[1, i] * v[4] + J[2, i] * v[5]
            if 3 <= i < 6:
                ev += v[i - 3]
            Qx[i] = lx[i] + v[i] + dt * ev
            for j in range(i, nx):
                acc = J[0, i] * SA[3, j] + J[1, i] * SA[4, j] + J[2, i] * SA[5, j]
                if 3 <= i < 6:
                    acc += SA[i - 3, j]
                val = lxx[i, j] + SA[i, j] + dt * acc
                if second_order:
                    val += hess[i, j]
                Qxx[i, j] = val
                Qxx[j, i] = val
        lu[:] = 0.0
        effort(U[k], run_spec, dt, 1, lu)
        for i in range(nu):
            Qu[i] = lu[i] + dt * v[6 + i]
            for j in range(nu):
                Quu[i, j] = dt * dt * S[6 + i, 6 + j]
            Quu[i, i] += ruu
            for j in range(nx):
                Qux[i, j] = dt * SA[6 + i, j]
        for i in range(nu):
            for j in range(nu):
                quu_out[k, i, j] = Quu[i, j]
        for i in range(nu):
            for j in range(nx):
                rhs[i, j] = Qux[i, j]
            if reg_state:  # + mu f_u' f_x = mu dt [0 0 I]
                rhs[i, 6 + i] += mu * dt
            rhs[i, nx] = Qu[i]
            for j in range(nu):
                Qreg[i, j] = Quu[i, j]
            Qreg[i, i] += mu * dt * dt if reg_state else mu
        ok, ddv1, ddv2 = _gains_and_value(k, Qx, Qu, Qxx, Quu, Qux, Qreg, rhs, sol, K, d, v, S,
                                          mu, reg_state)
        if not ok:
            return k, dv1, dv2
        dv1 += ddv1
        dv2 += ddv2
    return -1, dv1, dv2


def backward_pass_arm(X, U, run_spec, term_spec, params, gauss_newton=False,
                      second_order=True, mu=1e-8, reg_state=False, compiled=True,
                      quu_out=None):
    """The solver's backward pass of one problem along ``X (N+1, 9)``, ``U (N, 3)``.

    The cost is given by its cost vectors (``Task.running_spec`` with the effort weight,
    ``Task.terminal_spec``, shape ``(SPEC_SIZE,)``); ``second_order`` adds DDP's term.
    Returns ``K (N,3,9)``, ``d (N,3)``, ``fail`` (``-1``, or the step whose ``Q_uu`` was not
    positive definite), ``dv1``, ``dv2`` (``K``, ``d`` zero before a failed step).
    ``quu_out``: an ``(N, 3, 3)`` float64 array that receives each step's ``Q_uu`` (without
    ``mu``): the Hessian of the cost-to-go in that step's control when the later controls
    follow the feedback law (:func:`action_hessians`). Compiled
    with numba (then it releases the GIL); the same code in the interpreter without it or
    with ``compiled=False`` (slow).
    """
    n = int(params.n_steps)
    X = as_float_array(X, (n + 1, 9), "X")
    U = as_float_array(U, (n, 3), "U")
    run_spec = as_float_array(run_spec, (SPEC_SIZE,), "run_spec")
    term_spec = as_float_array(term_spec, (SPEC_SIZE,), "term_spec")
    K = np.zeros((n, 3, 9))
    d = np.zeros((n, 3))
    if quu_out is None:
        quu_out = np.empty((n, 3, 3))
    elif quu_out.shape != (n, 3, 3) or quu_out.dtype != np.float64 \
            or not quu_out.flags.c_contiguous:
        raise ValueError(f"quu_out must be a C-contiguous float64 array of shape ({n}, 3, 3)")
    backward = _backward_arm if compiled else uncompiled(_backward_arm)
    with np.errstate(all="ignore"):  # uncompiled: numpy scalars warn where numba does not
        fail, dv1, dv2 = backward(X, U, run_spec, term_spec, params.constants, float(params.dt),
                                  bool(gauss_newton), bool(second_order), float(mu),
                                  bool(reg_state), K, d, quu_out)
    return K, d, int(fail), float(dv1), float(dv2)


def action_hessians(X, U, task, params) -> np.ndarray:
    """``Q_uu`` of every step along a plan ``X (N+1, 9)``, ``U (N, 3)`` of ``task``:
    ``r_uu I + dt^2 S^{k+1}_{tau tau}`` (the recursion above, DDP's term included, no
    regularization), ``(N, 3, 3)``, symmetric.

    At a converged plan ``Q_u = 0``, so ``dU^T Q_uu dU / 2`` is, to second order, what an
    error ``dU`` in the control of step ``k`` costs when the later controls follow the
    plan's feedback law (4.8): the weight of each step's action error in a cost-aware
    imitation loss (docs/imitation.md).
    """
    n = int(params.n_steps)
    quu = np.empty((n, 3, 3))
    _, _, fail, _, _ = backward_pass_arm(X, U, task.running_spec, task.terminal_spec,
                                         params, quu_out=quu)
    if fail >= 0:
        raise ValueError(f"Q_uu is not positive definite at step {fail} of the plan: "
                         "not a local minimum")
    return 0.5 * (quu + quu.transpose(0, 2, 1))
