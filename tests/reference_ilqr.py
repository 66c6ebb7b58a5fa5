r"""An independent numpy implementation of the solver's passes: the reference of the tests.

The solver (:mod:`arm_env.baselines.ilqr`) runs one fused compiled backward pass and one
compiled forward pass. Here the same iteration's building blocks are written the textbook way
(docs/expert.md): the exact Jacobians ``f_x, f_u`` (4.2) of the whole trajectory at once
(:func:`linearize`), the second-order cost expansion (4.3) (:func:`quadratize`), the generic
dense Riccati recursion (4.9)-(4.10) in Q-function form with numpy products and a numpy
Cholesky factorization, DDP's term from the precomputed ``d^2 ddtheta / dx^2``
(:func:`backward_pass_numpy`), and a vectorized rollout (3.4) with :meth:`Task.total_cost`
(3.5) (:func:`forward_pass_numpy`). :class:`ReferencePasses` has the interface of
``ilqr._Passes``, so ``ilqr._solve_one`` iterates with it exactly as with the solver's.
"""

from __future__ import annotations

import numpy as np

from arm_env.baselines.ilqr import ILQRConfig
from arm_env.dynamics import acceleration_hessian, step, step_jacobians
from arm_env.params import ArmParams
from arm_env.tasks import Task


def linearize(params: ArmParams, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact ``f_x (..., N, 9, 9)`` and ``f_u (..., N, 9, 3)`` along ``x^1..x^N`` (4.2)."""
    return step_jacobians(params, states[..., :-1, :])


def quadratize(task: Task, params: ArmParams, states: np.ndarray, controls: np.ndarray,
               gauss_newton: bool = False):
    """Second-order expansion of (3.5) along a trajectory (4.3).

    Returns ``l_x (N,9)``, ``l_xx (N,9,9)``, ``l_u (N,3)``, ``l_uu (N,3,3)`` of the running
    terms (each multiplied by ``dt``) and ``v = q_x``, ``S = q_xx`` of ``w_final q_final`` at
    ``x^{N+1}``. The effort's derivatives are written from ``task.w2`` directly.
    """
    dt = params.dt
    _, lx, lxx = task.running_derivatives(params, states[:-1], gauss_newton=gauss_newton,
                                          scale=dt)
    _, vN, SN = task.terminal_derivatives(params, states[-1], gauss_newton=gauss_newton)
    lu = 2.0 * task.w2 * dt * controls
    luu = np.broadcast_to(2.0 * task.w2 * dt * np.eye(3), controls.shape + (3,))
    return lx, lxx, lu, luu, vN, SN


def backward_pass_numpy(fx, fu, lx, lxx, lu, luu, vN, SN, mu, reg_state=False,
                        accel_hessians=None, dt=None):
    """The generic backward pass on precomputed expansions; arrays carry a problem axis ``B``.

    Shapes: ``fx (B,N,9,9)``, ``fu (B,N,9,3)``, ``lx (B,N,9)``, ``lxx (B,N,9,9)``,
    ``lu (B,N,3)``, ``luu (B,N,3,3)``, ``vN (B,9)``, ``SN (B,9,9)``, ``mu (B,)``.
    ``accel_hessians`` (B, N, 3, 9, 9), ``d2 ddtheta_r / dx2`` along the reference, adds DDP's
    second-order term ``dt sum_r v'_{3+r} d2 ddtheta_r / dx2`` to ``Q_xx``. ``reg_state``:
    regularize ``S + mu I`` instead of ``Q_uu + mu I`` (4.12). Returns ``K (B,N,3,9)``,
    ``d (B,N,3)``, ``fail (B,)`` (``-1`` or the step where ``Q_uu`` was not positive definite),
    ``dv1 (B,)``, ``dv2 (B,)``.
    """
    B, N, nx, _ = fx.shape
    nu = fu.shape[-1]
    if accel_hessians is not None and dt is None:
        raise ValueError("accel_hessians needs the step dt (f_i,xx = dt d2 ddtheta / dx2)")
    step_dt = 0.0 if dt is None else float(dt)
    K = np.zeros((B, N, nu, nx))
    d = np.zeros((B, N, nu))
    fail = np.full(B, -1, dtype=np.int64)
    dv1 = np.zeros(B)
    dv2 = np.zeros(B)
    eye = np.eye(nu)
    for b in range(B):
        v, S = vN[b].copy(), SN[b].copy()
        for k in range(N - 1, -1, -1):
            A, Bk = fx[b, k], fu[b, k]
            SA, SB = S @ A, S @ Bk
            Qx, Qu = lx[b, k] + A.T @ v, lu[b, k] + Bk.T @ v
            Qxx = lxx[b, k] + A.T @ SA
            if accel_hessians is not None:
                Qxx = Qxx + np.tensordot(step_dt * v[3:6], accel_hessians[b, k], 1)
            Quu = luu[b, k] + Bk.T @ SB
            Qux = Bk.T @ SA
            if reg_state:
                Qreg, Qux_reg = Quu + mu[b] * Bk.T @ Bk, Qux + mu[b] * Bk.T @ A
            else:
                Qreg, Qux_reg = Quu + mu[b] * eye, Qux
            try:
                L = np.linalg.cholesky(Qreg)
            except np.linalg.LinAlgError:
                fail[b] = k
                break
            sol = np.linalg.solve(L.T, np.linalg.solve(L, np.column_stack([Qux_reg, Qu])))
            Kk, dk = -sol[:, :nx], -sol[:, nx]
            K[b, k], d[b, k] = Kk, dk
            dv1[b] += dk @ Qu
            dv2[b] += 0.5 * dk @ Quu @ dk
            if reg_state:
                v = Qx + Kk.T @ (Quu @ dk + Qu) + Qux.T @ dk
                S = Qxx + Kk.T @ (Quu @ Kk + Qux) + Qux.T @ Kk
            else:  # Quu K = -Qux - mu K (as the compiled pass)
                Z = Qux - mu[b] * Kk
                v = Qx + Z.T @ dk
                S = Qxx + Z.T @ Kk
            S = np.triu(S) + np.triu(S, 1).T
    return K, d, fail, dv1, dv2


def forward_pass_numpy(x0, xbar, ubar, K, d, eta, params: ArmParams):
    """Closed-loop rollout (3.4) of a batch, vectorized over it: ``X``, ``U``, ``ok``."""
    B, N, nu = ubar.shape
    X = np.empty((B, N + 1, x0.shape[-1]))
    U = np.empty((B, N, nu))
    X[:, 0] = x0
    with np.errstate(all="ignore"):
        for t in range(N):
            U[:, t] = ubar[:, t] + eta[:, None] * d[:, t] + np.einsum(
                "bij,bj->bi", K[:, t], X[:, t] - xbar[:, t])
            X[:, t + 1] = step(params, X[:, t], U[:, t])
    ok = np.all(np.isfinite(X) & (np.abs(X) <= 1e8), axis=(1, 2))
    return X, U, ok


class ReferencePasses:
    """``ilqr._Passes``'s interface on the numpy passes above."""

    def __init__(self, task: Task, params: ArmParams, config: ILQRConfig):
        self.task, self.params, self.config = task, params, config
        self.gn = config.hessian == "gauss_newton"
        self.reg_state = config.regularization == "state"
        self.x0 = np.asarray(task.x_start, dtype=np.float64)

    def backward(self, X: np.ndarray, U: np.ndarray, mu: float, second_order: bool):
        """``K, d, fail (-1: success), dv1, dv2`` along ``(X, U)``."""
        t, p = self.task, self.params
        fx, fu = linearize(p, X)
        q = quadratize(t, p, X, U, self.gn)
        hess = None
        if second_order:
            eye = np.eye(3)
            hess = np.stack([acceleration_hessian(p, X[:-1], eye[r]) for r in range(3)],
                            axis=1)[None]
        K, d, fail, dv1, dv2 = backward_pass_numpy(
            fx[None], fu[None], *(np.asarray(a)[None] for a in q), np.array([mu]),
            reg_state=self.reg_state, accel_hessians=hess, dt=p.dt)
        return K[0], d[0], int(fail[0]), float(dv1[0]), float(dv2[0])

    def forward(self, X: np.ndarray, U: np.ndarray, K: np.ndarray, d: np.ndarray, eta: float):
        """New trajectory ``(X, U)`` for step ``eta`` and its cost (``inf`` if it diverged)."""
        t, p = self.task, self.params
        Xn, Un, ok = forward_pass_numpy(self.x0[None], X[None], U[None], K[None], d[None],
                                        np.array([eta]), p)
        J = float(t.total_cost(p, Xn[0], Un[0])) if ok[0] else np.inf
        return Xn[0], Un[0], J


def reference_solve(task: Task, params: ArmParams, initial_controls=None,
                    config: ILQRConfig | None = None):
    """The solver's iteration (``ilqr._solve_one``) on :class:`ReferencePasses`."""
    from arm_env.baselines import ilqr

    config = ILQRConfig() if config is None else config
    u0 = np.zeros((params.n_steps, 3)) if initial_controls is None else initial_controls
    return ilqr._solve_one(task, params, np.asarray(u0, dtype=np.float64), config, "zeros",
                           ReferencePasses(task, params, config))
