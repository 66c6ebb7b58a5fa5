r"""Initial reference control for iLQR by feedback linearization and LQ (thesis §5, Algorithm 4).

Notation (thesis §5.2). The substitution (5.1) ``uhat = M^-1(x1) (tau - L(x1, x2))`` turns
``[theta, dtheta]`` into the double integrator (5.2)
``xhat^{k+1} = Ahat xhat^k + Bhat uhat^k``, ``Ahat = [[I, dt I], [0, I]]``,
``Bhat = [[0], [dt I]]``. The LQ problem (5.3)

    J = <xhat^{N+1} - x_final, P (xhat^{N+1} - x_final)>
        + w1hat sum_{k=1..N} <xhat^k, Qhat xhat^k> + w2hat sum_{k=1..N} |uhat^k|^2

(the thesis has ``P = I``; ``<x, Qhat x> = th1^2 + (th2 - th1)^2 + (th3 - th2)^2``, (5.4)) is
solved by the Riccati recursion of Theorem 3: with ``K_k = I + BB' S_{k+1} / w2hat``

    S_k = w1hat Qhat + A' S_{k+1} K_k^-1 A,
    v^k = A' (I - S_{k+1} K_k^-1 BB' / w2hat) v^{k+1},                        (5.11)
    S_{N+1} = P,  v^{N+1} = -P x_final,                                      (5.12)
    uhat^k = Lhat_k xhat^k + dhat^k,  Lhat_k = -B' S_{k+1} K_k^-1 A / w2hat,
    dhat^k = -B' (I - S_{k+1} K_k^-1 BB' / w2hat) v^{k+1} / w2hat.           (5.10)

**Erratum (verified):** the printed (5.10) has ``I - S K^-1 BB'`` in ``dhat``, without the
``1 / w2hat`` that (5.11) has; substituting ``lambda^{k+1} = S x^{k+1} + v`` into (5.7) gives the
factor, and without it the solution differs from the direct least-squares solve of (5.3) (see
the tests). The torques are recovered along the LQ trajectory, ``tauhat^k = M uhat^k + L`` with
``tauhat^{N+1} = 0``, and ``u^k = (tauhat^{k+1} - tauhat^k) / dt`` (5.5). Indices follow (3.4):
``xhat^1 = x_start`` (the thesis's (5.2) writes ``xhat^0``).

Recipes (:data:`RECIPES`):

* ``"thesis"`` — exactly the above: ``w1hat = w2hat = 1e-2``, ``P = I``, no ``dt`` in the
  sums. Measured: on the Fig. 3 problem the effort ``w2hat sum |uhat|^2`` (``N = 1000``
  terms) dominates the terminal term, so the LQ arm barely moves; moreover (5.5) starts from
  ``tauhat^1`` while the arm starts at ``tau_start``, so replayed on (3.4) the arm drifts off
  the LQ trajectory. It saves no iLQR iterations.
* ``"tuned"`` — the same construction one integrator higher, so that it is *exact* on the
  discrete model (3.4): the LQ state is ``z = [theta, dtheta, a]`` with ``a = M^-1 (tau - L)``
  the acceleration and the control its rate (a triple integrator). Because (3.4) is explicit
  Euler, ``theta^{k+1}, dtheta^{k+1}`` do not depend on ``u^k``, so the torques
  ``tau^k = M(theta^k) a^k + L(theta^k, dtheta^k)`` (5.5's recovery, now for
  ``k = 1..N+1``) replayed through (3.4) reproduce the LQ trajectory to rounding; the start
  ``a^1 = M^-1 (tau_start - L(x_start))`` makes ``tau^1 = tau_start``. The LQ weights come
  from the task: terminal ``P = w_final`` on the components its ``q_final`` constrains
  (all for ``reach_state`` with ``a_final = M^-1 (tau_final - L(x_final))``; angles for point
  targets; angles and velocities for ``reach_speed``), running ``w_twist <z, Qhat z> dt`` and
  effort ``w2 |da/dt|^2 dt`` (the ``dt`` of (3.5)), i.e. the LQ problem is the original (3.5)
  with the dynamics feedback-linearized and ``|u|^2`` replaced by ``|da/dt|^2``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from arm_env.baselines.kinematics import ELBOWS, ik_targets
from arm_env.kernels import HAVE_NUMBA, bias_forces, mass_matrix, njit
from arm_env.params import ArmParams
from arm_env.tasks import Task


@dataclass(frozen=True)
class WarmStartRecipe:
    """How the LQ problem (5.3) is set up and its solution turned into controls.

    Attributes:
        name: label of the recipe.
        order: ``2`` (the thesis's double integrator (5.2), control = acceleration) or ``3``
            (triple integrator, control = rate of the acceleration; exact on (3.4)).
        w1hat, w2hat: weights of ``<x, Qhat x>`` and ``|uhat|^2`` in (5.3); ``None`` takes the
            task's ``w_twist`` and ``w2``.
        w_terminal: weight ``P`` of the terminal term; ``None`` takes the task's ``w_final``.
        time_weighted: multiply the running sums by ``dt`` (as in (3.5)).
        task_terminal: weight only the components of ``x_final`` that the task's ``q_final``
            depends on (else all of them, ``P = w_terminal I``).
    """

    name: str
    order: int = 2
    w1hat: float | None = 1e-2
    w2hat: float | None = 1e-2
    w_terminal: float | None = 1.0
    time_weighted: bool = False
    task_terminal: bool = False


RECIPES: dict[str, WarmStartRecipe] = {
    "thesis": WarmStartRecipe("thesis"),
    "tuned": WarmStartRecipe("tuned", order=3, w1hat=None, w2hat=None, w_terminal=None,
                             time_weighted=True, task_terminal=True),
}


# --------------------------------------------------------------------------- LQ (5.2)-(5.12)
def twist_matrix(order: int = 2) -> np.ndarray:
    """``Qhat`` (5.4) padded to the LQ state ``(3 order, 3 order)``: only the angles enter."""
    Q = np.zeros((3 * order, 3 * order))
    Q[:3, :3] = [[2.0, -1.0, 0.0], [-1.0, 2.0, -1.0], [0.0, -1.0, 1.0]]
    return Q


def integrator_chain(dt: float, order: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """``Ahat, Bhat`` of (5.2) (``order=2``) or of the Euler triple integrator (``order=3``).

    ``order=2``: ``Ahat = [[I, dt I], [0, I]]``, ``Bhat = [[0], [dt I]]``; each block is
    ``3 x 3``. ``order=3`` adds the acceleration as a state: ``[[I, dt I, 0], [0, I, dt I],
    [0, 0, I]]``, ``Bhat = [0; 0; dt I]``.
    """
    n = 3 * order
    A = np.eye(n)
    for i in range(order - 1):
        A[3 * i:3 * i + 3, 3 * i + 3:3 * i + 6] = dt * np.eye(3)
    B = np.zeros((n, 3))
    B[-3:, :] = dt * np.eye(3)
    return A, B


def lq_backward(A: np.ndarray, B: np.ndarray, Q: np.ndarray, w1: float, w2: float,
                P: np.ndarray, x_final: np.ndarray, n_steps: int):
    """Riccati recursion (5.11)-(5.12) and gains (5.10) of Theorem 3, with the erratum fixed.

    The recursion for ``S`` does not involve ``x_final`` and ``v`` is linear in it
    (``v^{N+1} = -P x_final``), so :func:`_lq_riccati` computes, once per problem size and
    weights, the gains and the matrices ``C_k`` with ``dhat^k = C_k x_final``.

    Returns:
        ``Lhat`` (N, 3, n) and ``dhat`` (N, 3): ``uhat^k = Lhat_k xhat^k + dhat^k``.
    """
    key = (A.tobytes(), B.tobytes(), Q.tobytes(), float(w1), float(w2),
           np.asarray(P, dtype=np.float64).tobytes(), A.shape[0], int(n_steps))
    gains, C = _lq_riccati(key)
    return gains, C @ np.asarray(x_final, dtype=np.float64)


@functools.lru_cache(maxsize=32)
def _lq_riccati(key: tuple) -> tuple[np.ndarray, np.ndarray]:
    """Gains ``Lhat_k`` and offset maps ``C_k`` of (5.10)-(5.12) (see :func:`lq_backward`)."""
    a_bytes, b_bytes, q_bytes, w1, w2, p_bytes, n, n_steps = key
    A = np.frombuffer(a_bytes).reshape(n, n)
    B = np.frombuffer(b_bytes).reshape(n, -1)
    Q = np.frombuffer(q_bytes).reshape(n, n)
    P = np.frombuffer(p_bytes).reshape(n, n)
    eye = np.eye(n)
    BBt = B @ B.T / w2
    S = P.copy()
    V = -P.copy()  # v = V x_final
    gains = np.empty((n_steps, B.shape[1], n))
    C = np.empty((n_steps, B.shape[1], n))
    wQ = w1 * Q
    for k in range(n_steps - 1, -1, -1):
        SKinv = S @ np.linalg.inv(eye + BBt @ S)  # S_{k+1} K_k^-1
        G = eye - SKinv @ BBt  # I - S K^-1 BB' / w2
        gains[k] = -(B.T @ SKinv @ A) / w2
        C[k] = -(B.T @ G @ V) / w2
        S = wQ + A.T @ SKinv @ A
        S = 0.5 * (S + S.T)
        V = A.T @ G @ V
    gains.flags.writeable = False
    C.flags.writeable = False
    return gains, C


def lq_solve(A: np.ndarray, B: np.ndarray, Q: np.ndarray, w1: float, w2: float,
             P: np.ndarray, x_start: np.ndarray, x_final: np.ndarray,
             n_steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Algorithm 4's backward and forward pass: optimal ``xhat`` (N+1, n), ``uhat`` (N, 3).

    Minimizes ``<x^{N+1} - x_final, P (x^{N+1} - x_final)> + w1 sum_{k=1..N} <x^k, Q x^k>
    + w2 sum_{k=1..N} |u^k|^2`` subject to ``x^{k+1} = A x^k + B u^k``, ``x^1 = x_start``.
    """
    gains, offsets = lq_backward(A, B, Q, w1, w2, P, np.asarray(x_final, dtype=np.float64),
                                 n_steps)
    xs = np.empty((n_steps + 1, A.shape[0]))
    us = np.empty((n_steps, B.shape[1]))
    xs[0] = x_start
    if HAVE_NUMBA:  # the same loop compiled (4 ms -> 20 us for N = 1000)
        _lq_forward(np.ascontiguousarray(A), np.ascontiguousarray(B), gains, offsets, xs, us)
        return xs, us
    for k in range(n_steps):
        us[k] = gains[k] @ xs[k] + offsets[k]
        xs[k + 1] = A @ xs[k] + B @ us[k]
    return xs, us


@njit
def _lq_forward(A, B, gains, offsets, xs, us):
    """``u^k = Lhat_k x^k + dhat^k``, ``x^{k+1} = A x^k + B u^k`` from ``xs[0]``, in place."""
    n, m = A.shape[0], B.shape[1]
    for k in range(us.shape[0]):
        for i in range(m):
            acc = offsets[k, i]
            for j in range(n):
                acc += gains[k, i, j] * xs[k, j]
            us[k, i] = acc
        for i in range(n):
            acc = 0.0
            for j in range(n):
                acc += A[i, j] * xs[k, j]
            for j in range(m):
                acc += B[i, j] * us[k, j]
            xs[k + 1, i] = acc


# --------------------------------------------------------------------------- recipes
def _recipe(recipe: str | WarmStartRecipe) -> WarmStartRecipe:
    if isinstance(recipe, WarmStartRecipe):
        return recipe
    if recipe not in RECIPES:
        raise ValueError(f"unknown recipe {recipe!r}; choose one of {sorted(RECIPES)}")
    return RECIPES[recipe]


def _terminal_mask(task: Task | None, order: int) -> np.ndarray:
    """Which LQ state components the task's ``q_final`` constrains (1) or leaves free (0)."""
    mask = np.ones(3 * order)
    if task is None or task.target_state is not None:
        return mask
    mask[3:] = 0.0
    if task.target_velocity is not None:
        mask[3:6] = 1.0
    return mask


def acceleration(params: ArmParams, x: np.ndarray) -> np.ndarray:
    """``a = M^-1(theta) (tau - L(theta, dtheta))`` (5.1), the feedback-linearized control."""
    x = np.asarray(x, dtype=np.float64)
    M = mass_matrix(params, x[..., :3])
    rhs = x[..., 6:9] - bias_forces(params, x[..., :3], x[..., 3:6])
    return np.linalg.solve(M, rhs[..., None])[..., 0]


def torques(params: ArmParams, theta: np.ndarray, dtheta: np.ndarray,
            accel: np.ndarray) -> np.ndarray:
    """``tauhat = M(theta) uhat + L(theta, dtheta)`` (5.5), batched."""
    M = mass_matrix(params, theta)
    return np.einsum("...ij,...j->...i", M, accel) + bias_forces(params, theta, dtheta)


def warm_start(params: ArmParams, x_start, x_final, recipe: str | WarmStartRecipe = "thesis",
               task: Task | None = None) -> np.ndarray:
    """Algorithm 4: the initial control ``u`` (N, 3) steering ``x_start`` towards ``x_final``.

    Args:
        params: arm parameters (``dt``, ``N``).
        x_start: start state (9).
        x_final: target state (9), a minimizer of the task's ``q_final`` (e.g. from IK).
        recipe: ``"thesis"``, ``"tuned"`` or a :class:`WarmStartRecipe`.
        task: supplies the weights and the terminal mask when the recipe asks for them.
    """
    rc = _recipe(recipe)
    xs = np.asarray(x_start, dtype=np.float64)
    xf = np.asarray(x_final, dtype=np.float64)
    N, dt = params.n_steps, params.dt
    if rc.order not in (2, 3):
        raise ValueError(f"order must be 2 or 3, got {rc.order}")
    needs_task = None in (rc.w1hat, rc.w2hat, rc.w_terminal) or rc.task_terminal
    if needs_task and task is None:
        raise ValueError(f"recipe {rc.name!r} takes its weights from the task; pass task=")
    w1 = task.w_twist if rc.w1hat is None else rc.w1hat
    w2 = task.w2 if rc.w2hat is None else rc.w2hat
    wt = task.w_final if rc.w_terminal is None else rc.w_terminal
    if rc.time_weighted:
        w1, w2 = w1 * dt, w2 * dt
    mask = _terminal_mask(task if rc.task_terminal else None, rc.order)
    P = wt * np.diag(mask)
    A, B = integrator_chain(dt, rc.order)
    Q = twist_matrix(rc.order)
    if rc.order == 2:
        z0, zf = xs[:6], xf[:6]
    else:
        z0 = np.concatenate([xs[:6], acceleration(params, xs)])
        zf = np.concatenate([xf[:6], acceleration(params, xf)])
    z, uhat = lq_solve(A, B, Q, w1, w2, P, z0, zf, N)
    if rc.order == 2:
        # (5.5): tauhat^k = M uhat^k + L along the LQ trajectory, tauhat^{N+1} = 0
        tau = np.zeros((N + 1, 3))
        tau[:N] = torques(params, z[:N, :3], z[:N, 3:6], uhat)
    else:
        # tau^k = M a^k + L for k = 1..N+1; tau^1 = tau_start by construction of a^1
        tau = torques(params, z[:, :3], z[:, 3:6], z[:, 6:9])
        tau[0] = xs[6:9]
    return (tau[1:] - tau[:-1]) / dt


def warm_starts(task: Task, params: ArmParams | None = None,
                recipe: str | WarmStartRecipe = "thesis") -> dict[str, np.ndarray]:
    """Initial controls for a task: one per IK branch (§5-§6.1), each of shape (N, 3).

    ``reach_state``: ``{"warm": ...}`` towards ``task.target_state``. Point tasks:
    ``{"warm_up": ..., "warm_down": ...}`` towards the elbow-up / elbow-down IK postures
    (with speed IK for ``reach_speed``), expressed near the start posture.
    """
    params = params or ArmParams()
    if task.target_state is not None:
        return {"warm": warm_start(params, task.x_start, task.target_state, recipe, task)}
    targets = ik_targets(params, task.target_point, task.target_velocity,
                         reference=np.asarray(task.x_start)[:3])
    return {f"warm_{elbow}": warm_start(params, task.x_start, targets[elbow], recipe, task)
            for elbow in ELBOWS}


def best_warm_start(task: Task, params: ArmParams | None = None,
                    recipe: str | WarmStartRecipe = "thesis") -> tuple[str, np.ndarray]:
    """The warm start of lowest cost ``J`` (3.5) on the model, as the thesis selects (§6.1)."""
    from arm_env.baselines.ilqr import open_loop_rollout

    params = params or ArmParams()
    starts = warm_starts(task, params, recipe)
    keys = list(starts)
    U = np.stack([starts[k] for k in keys])
    x0 = np.broadcast_to(np.asarray(task.x_start, dtype=np.float64), (len(keys), 9))
    with np.errstate(all="ignore"):
        J = np.asarray(task.total_cost(params, open_loop_rollout(params, x0, U), U), dtype=float)
    J[~np.isfinite(J)] = np.inf
    key = keys[int(np.argmin(J))]
    return key, starts[key]
