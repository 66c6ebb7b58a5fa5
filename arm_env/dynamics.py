r"""Dynamics of the arm, ``M(theta) ddtheta + L(theta, dtheta) = tau`` (2.4), and its step (3.4).

Notation (thesis §2-§3). State ``x = [theta, dtheta, tau]`` (9), absolute segment angles from
``+x``; control ``u = dtau/dt`` (3), the torque rate. Continuous dynamics (3.1)
``dx/dt = A(x) + B u`` with ``A(x) = [dtheta; M^-1 (tau - L); 0]``, ``B = [0; 0; I]``; the
discrete step (3.4) is ``x^{k+1} = x^k + dt (A(x^k) + B u^k)``.

Every ``_kernel`` below is written once with ``x[..., i]`` indexing: on a ``(..., 9)`` array it
is the batched numpy model, and compiled by numba (see :mod:`arm_env._jit`) it is the per-state
kernel of the solver's loops. ``M`` is inverted in closed form (adjugate), so no per-state
``np.linalg`` call is made. ``k`` is :attr:`ArmParams.constants`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from arm_env._jit import HAVE_NUMBA, jitable, njit, prange
from arm_env.params import ArmParams

STATE_DIM = 9
CONTROL_DIM = 3
DIVERGENCE_LIMIT = 1e8
"""A state with an entry beyond this (or not finite) has diverged: the largest state the model
admits (a task's start and target, the environment's largest ``divergence_limit``) and the
limit of the expert's rollouts. The environment's default ``divergence_limit`` is stricter."""


# --------------------------------------------------------------------------- kernels
@jitable
def _trig(x):
    """Cosines and sines of the angles and of their differences (``cos(a - b) = ca cb + sa sb``,
    ``sin(a - b) = sa cb - ca sb``: six transcendental calls instead of twelve)."""
    th0, th1, th2 = x[..., 0], x[..., 1], x[..., 2]
    return _trig_from(np.cos(th0), np.cos(th1), np.cos(th2),
                      np.sin(th0), np.sin(th1), np.sin(th2))


@jitable
def _trig_from(c0, c1, c2, s0, s1, s2):
    """:func:`_trig` given the angles' cosines and sines (any array type)."""
    return (c0, c1, c2, s0, s1, s2,
            c0 * c1 + s0 * s1, c0 * c2 + s0 * s2, c1 * c2 + s1 * s2,
            s0 * c1 - c0 * s1, s0 * c2 - c0 * s2, s1 * c2 - c1 * s2)


@jitable
def _mass_inverse(k, c01, c02, c12):
    """Entries of ``M`` off the diagonal and of ``M^-1`` (symmetric, adjugate / det)."""
    D0, D1, D2 = k[3], k[4], k[5]
    b01, b02, b12 = k[6] * c01, k[7] * c02, k[8] * c12
    C00 = D1 * D2 - b12 * b12
    C01 = b02 * b12 - b01 * D2
    C02 = b01 * b12 - b02 * D1
    det = D0 * C00 + b01 * C01 + b02 * C02
    inv = 1.0 / det
    return (C00 * inv, C01 * inv, C02 * inv, (D0 * D2 - b02 * b02) * inv,
            (b01 * b02 - D0 * b12) * inv, (D0 * D1 - b01 * b01) * inv)


@jitable
def _accel_kernel(x, k):
    """``ddtheta = M^-1 (tau - L)`` (2.4); returns the three components and ``M^-1``."""
    return _accel_from_trig(x, k, _trig(x))


@jitable
def _accel_from_trig(x, k, cs):
    """:func:`_accel_kernel` given ``cs = _trig(x)``."""
    c0, c1, c2, c01, c02, c12, s01, s02, s12 = cs[0], cs[1], cs[2], cs[6], cs[7], cs[8], \
        cs[9], cs[10], cs[11]
    w0, w1, w2 = x[..., 3], x[..., 4], x[..., 5]
    L0 = k[6] * s01 * w1 * w1 + k[7] * s02 * w2 * w2 + k[9] * c0
    L1 = -k[6] * s01 * w0 * w0 + k[8] * s12 * w2 * w2 + k[10] * c1
    L2 = -k[7] * s02 * w0 * w0 - k[8] * s12 * w1 * w1 + k[11] * c2
    r0, r1, r2 = x[..., 6] - L0, x[..., 7] - L1, x[..., 8] - L2
    i00, i01, i02, i11, i12, i22 = _mass_inverse(k, c01, c02, c12)
    a0 = i00 * r0 + i01 * r1 + i02 * r2
    a1 = i01 * r0 + i11 * r1 + i12 * r2
    a2 = i02 * r0 + i12 * r1 + i22 * r2
    return a0, a1, a2, i00, i01, i02, i11, i12, i22


@jitable
def _step_kernel(x, u, k, dt, out):
    """Euler step (3.4) written into ``out`` (may not alias ``x``)."""
    a0, a1, a2 = _accel_kernel(x, k)[:3]
    for i in range(3):
        out[..., i] = x[..., i] + dt * x[..., 3 + i]
        out[..., 6 + i] = x[..., 6 + i] + dt * u[..., i]
    out[..., 3] = x[..., 3] + dt * a0
    out[..., 4] = x[..., 4] + dt * a1
    out[..., 5] = x[..., 5] + dt * a2
    return out


@jitable
def _accel_jacobian_kernel(x, k, out):
    """``d ddtheta / dx`` (3 x 9) written into ``out[..., 3, 9]``; returns the acceleration.

    With ``a = M^-1 r``, ``r = tau - L``: ``da/dtau = M^-1``, ``da/ddth_j = -M^-1 dL/ddth_j``,
    ``da/dth_j = -M^-1 (dL/dth_j + (dM/dth_j) a)``.
    """
    cs = _trig(x)
    return _accel_jacobian_from(x, k, cs, _accel_from_trig(x, k, cs), out)


@jitable
def _accel_jacobian_from(x, k, cs, am, out):
    """:func:`_accel_jacobian_kernel` given ``cs = _trig(x)`` and
    ``am = _accel_from_trig(x, k, cs)`` (the acceleration and ``M^-1``)."""
    s0, s1, s2 = cs[3], cs[4], cs[5]
    c01, c02, c12, s01, s02, s12 = cs[6], cs[7], cs[8], cs[9], cs[10], cs[11]
    w0, w1, w2 = x[..., 3], x[..., 4], x[..., 5]
    a0, a1, a2, i00, i01, i02, i11, i12, i22 = am
    A01, A02, A12 = k[6], k[7], k[8]
    # T[i][j] = dL_i/dth_j + (dM/dth_j a)_i
    T01 = -A01 * c01 * w1 * w1 + A01 * s01 * a1
    T02 = -A02 * c02 * w2 * w2 + A02 * s02 * a2
    T10 = -A01 * c01 * w0 * w0 - A01 * s01 * a0
    T12 = -A12 * c12 * w2 * w2 + A12 * s12 * a2
    T20 = -A02 * c02 * w0 * w0 - A02 * s02 * a0
    T21 = -A12 * c12 * w1 * w1 - A12 * s12 * a1
    T00 = A01 * (c01 * w1 * w1 - s01 * a1) + A02 * (c02 * w2 * w2 - s02 * a2) - k[9] * s0
    T11 = A01 * (c01 * w0 * w0 + s01 * a0) + A12 * (c12 * w2 * w2 - s12 * a2) - k[10] * s1
    T22 = A02 * (c02 * w0 * w0 + s02 * a0) + A12 * (c12 * w1 * w1 + s12 * a1) - k[11] * s2
    # P[i][j] = dL_i/ddth_j = 2 A_ij sin(th_i - th_j) dth_j
    P01, P02, P12 = 2 * A01 * s01 * w1, 2 * A02 * s02 * w2, 2 * A12 * s12 * w2
    P10, P20, P21 = -2 * A01 * s01 * w0, -2 * A02 * s02 * w0, -2 * A12 * s12 * w1
    # rows of M^-1
    for i in range(3):
        if i == 0:
            m0, m1, m2 = i00, i01, i02
        elif i == 1:
            m0, m1, m2 = i01, i11, i12
        else:
            m0, m1, m2 = i02, i12, i22
        out[..., i, 0] = -(m0 * T00 + m1 * T10 + m2 * T20)
        out[..., i, 1] = -(m0 * T01 + m1 * T11 + m2 * T21)
        out[..., i, 2] = -(m0 * T02 + m1 * T12 + m2 * T22)
        out[..., i, 3] = -(m1 * P10 + m2 * P20)
        out[..., i, 4] = -(m0 * P01 + m2 * P21)
        out[..., i, 5] = -(m0 * P02 + m1 * P12)
        out[..., i, 6] = m0
        out[..., i, 7] = m1
        out[..., i, 8] = m2
    return a0, a1, a2


@jitable
def _accel_hessian_kernel(x, p, k, jac, out):
    """out[..., 9, 9] = sum_r p[..., r] * d^2 a_r / dx dx  (full symmetric 9x9), where
    a = ddtheta = M^-1 (tau - L) (2.4); jac is d a / dx (..., 3, 9) as written by
    _accel_jacobian_kernel at the same x. Returns out.

    With ``y = M^-1 p`` (``p . a = y . r``), ``z_i = (dM/dth_i) y`` (zero for ``i >= 3``) and
    ``a_j = jac[..., :, j]``:
    ``H_ij = -z_i . a_j - z_j . a_i + y . d2r/dx_i dx_j - y . (d2M/dth_i dth_j) a``.
    The tau-tau, dtheta-tau and off-diagonal dtheta-dtheta blocks are zero.
    """
    cs = _trig(x)
    return _accel_hessian_from(x, p, k, jac, cs, _accel_from_trig(x, k, cs), out)


@jitable
def _accel_hessian_from(x, p, k, jac, cs, am, out):
    """:func:`_accel_hessian_kernel` given ``cs = _trig(x)`` and
    ``am = _accel_from_trig(x, k, cs)`` (the solver computes both once per state)."""
    c0, c1, c2 = cs[0], cs[1], cs[2]
    c01, c02, c12, s01, s02, s12 = cs[6], cs[7], cs[8], cs[9], cs[10], cs[11]
    w0, w1, w2 = x[..., 3], x[..., 4], x[..., 5]
    q0, q1, q2 = w0 * w0, w1 * w1, w2 * w2
    A01, A02, A12 = k[6], k[7], k[8]
    e01, e02, e12 = A01 * s01, A02 * s02, A12 * s12  # -dM_pq/dth_p
    g01, g02, g12 = A01 * c01, A02 * c02, A12 * c12  # M_pq
    a0, a1, a2, i00, i01, i02, i11, i12, i22 = am
    p0, p1, p2 = p[..., 0], p[..., 1], p[..., 2]
    y0 = i00 * p0 + i01 * p1 + i02 * p2
    y1 = i01 * p0 + i11 * p1 + i12 * p2
    y2 = i02 * p0 + i12 * p1 + i22 * p2
    # z_i . v = y . (dM/dth_i) v; coefficients of v0, v1, v2
    z00, z01, z02 = -(e01 * y1 + e02 * y2), -e01 * y0, -e02 * y0
    z10, z11, z12 = e01 * y1, e01 * y0 - e12 * y2, -e12 * y1
    z20, z21, z22 = e02 * y2, e12 * y2, e02 * y0 + e12 * y1
    # -z_i . a_j into rows 0..2 (all columns)
    for j in range(STATE_DIM):
        v0, v1, v2 = jac[..., 0, j], jac[..., 1, j], jac[..., 2, j]
        out[..., 0, j] = -(z00 * v0 + z01 * v1 + z02 * v2)
        out[..., 1, j] = -(z10 * v0 + z11 * v1 + z12 * v2)
        out[..., 2, j] = -(z20 * v0 + z21 * v1 + z22 * v2)
    # theta-theta: -y . (d2L + d2M a) = sum_pairs Q_pq u_pq u_pq' + diag(y_i G_i c_i)
    Q01 = e01 * (y0 * q1 - y1 * q0) + g01 * (y0 * a1 + y1 * a0)
    Q02 = e02 * (y0 * q2 - y2 * q0) + g02 * (y0 * a2 + y2 * a0)
    Q12 = e12 * (y1 * q2 - y2 * q1) + g12 * (y1 * a2 + y2 * a1)
    out[..., 0, 0] = Q01 + Q02 + y0 * k[9] * c0 + 2.0 * out[..., 0, 0]
    out[..., 1, 1] = Q01 + Q12 + y1 * k[10] * c1 + 2.0 * out[..., 1, 1]
    out[..., 2, 2] = Q02 + Q12 + y2 * k[11] * c2 + 2.0 * out[..., 2, 2]
    h01 = out[..., 0, 1] + out[..., 1, 0] - Q01
    h02 = out[..., 0, 2] + out[..., 2, 0] - Q02
    h12 = out[..., 1, 2] + out[..., 2, 1] - Q12
    out[..., 0, 1] = h01
    out[..., 1, 0] = h01
    out[..., 0, 2] = h02
    out[..., 2, 0] = h02
    out[..., 1, 2] = h12
    out[..., 2, 1] = h12
    # theta-dtheta: -y . d2L/dth_i ddth_j
    yg01, yg02, yg12 = y0 * g01, y0 * g02, y1 * g12
    yg10, yg20, yg21 = y1 * g01, y2 * g02, y2 * g12
    out[..., 0, 3] += 2.0 * w0 * (yg10 + yg20)
    out[..., 1, 3] -= 2.0 * w0 * yg10
    out[..., 2, 3] -= 2.0 * w0 * yg20
    out[..., 0, 4] -= 2.0 * w1 * yg01
    out[..., 1, 4] += 2.0 * w1 * (yg01 + yg21)
    out[..., 2, 4] -= 2.0 * w1 * yg21
    out[..., 0, 5] -= 2.0 * w2 * yg02
    out[..., 1, 5] -= 2.0 * w2 * yg12
    out[..., 2, 5] += 2.0 * w2 * (yg02 + yg12)
    for i in range(3):
        for j in range(3, STATE_DIM):
            out[..., j, i] = out[..., i, j]
    # dtheta-dtheta (diagonal), dtheta-tau and tau-tau
    for i in range(3, STATE_DIM):
        for j in range(3, STATE_DIM):
            out[..., i, j] = 0.0
    out[..., 3, 3] = 2.0 * (y1 * e01 + y2 * e02)
    out[..., 4, 4] = 2.0 * (y2 * e12 - y0 * e01)
    out[..., 5, 5] = -2.0 * (y0 * e02 + y1 * e12)
    return out


@jitable
def _within_limit(x, limit):
    """Whether every entry of one state is finite and at most ``limit`` in magnitude."""
    for i in range(x.shape[0]):
        if not abs(x[i]) <= limit:  # also catches NaN
            return False
    return True


@jitable
def _gripper_kernel(x, k):
    """Gripper ``e^3`` (2.1) from the angles ``x[..., 0:3]`` (``k[0:3]`` are the lengths)."""
    th0, th1, th2 = x[..., 0], x[..., 1], x[..., 2]
    return (k[0] * np.cos(th0) + k[1] * np.cos(th1) + k[2] * np.cos(th2),
            k[0] * np.sin(th0) + k[1] * np.sin(th1) + k[2] * np.sin(th2))


_accel_nb = njit(_accel_kernel)
_gripper_nb = njit(_gripper_kernel)
_step_nb = njit(_step_kernel)
_accel_jacobian_nb = njit(_accel_jacobian_kernel)
_accel_hessian_nb = njit(_accel_hessian_kernel)


# --------------------------------------------------------------------------- public API
def _as_state(x: np.ndarray, name: str = "x") -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    if x.shape[-1:] != (STATE_DIM,):
        raise ValueError(f"{name} must have shape (..., 9), got {x.shape}")
    return x


def _as_control(u: np.ndarray, name: str = "u") -> np.ndarray:
    u = np.asarray(u, dtype=np.float64)
    if u.shape[-1:] != (CONTROL_DIM,):
        raise ValueError(f"{name} must have shape (..., 3), got {u.shape}")
    return u


def mass_matrix(params: ArmParams, theta: np.ndarray) -> np.ndarray:
    """Inertia matrix ``M(theta)`` of (2.4), shape ``(..., 3, 3)``.

    ``M_ij = mu_ij l_i l_j cos(th_i - th_j) + delta_ij beta m_i l_i^2 / 12``
    (docs/model.md#inertia-matrix-and-bias).
    """
    theta = np.asarray(theta, dtype=np.float64)
    k = params.constants
    diff = theta[..., :, None] - theta[..., None, :]
    A = np.array([[0.0, k[6], k[7]], [k[6], 0.0, k[8]], [k[7], k[8], 0.0]])
    M = A * np.cos(diff)
    M[..., 0, 0], M[..., 1, 1], M[..., 2, 2] = k[3], k[4], k[5]
    return M


def bias_forces(params: ArmParams, theta: np.ndarray, dtheta: np.ndarray) -> np.ndarray:
    """Centripetal, Coriolis and gravity vector ``L(theta, dtheta)`` of (2.4), shape ``(..., 3)``.

    ``L_i = sum_j mu_ij l_i l_j sin(th_i - th_j) dth_j^2 + g l_i cos(th_i) sum_k m_k a_ki``.
    """
    theta = np.asarray(theta, dtype=np.float64)
    dtheta = np.asarray(dtheta, dtype=np.float64)
    k = params.constants
    A = np.array([[0.0, k[6], k[7]], [k[6], 0.0, k[8]], [k[7], k[8], 0.0]])
    diff = theta[..., :, None] - theta[..., None, :]
    return np.einsum("...ij,...j->...i", A * np.sin(diff), dtheta**2) + k[9:12] * np.cos(theta)


def angular_acceleration(params: ArmParams, x: np.ndarray) -> np.ndarray:
    """``ddtheta = M^-1(theta) (tau - L(theta, dtheta))`` (2.4), shape ``(..., 3)``."""
    x = _as_state(x)
    return np.stack(_accel_kernel(x, params.constants)[:3], axis=-1)


def angular_acceleration_xp(x: Any, constants: Any, xp: Any) -> Any:
    """:func:`angular_acceleration` (2.4) for any array library ``xp`` with ``cos``, ``sin``
    and ``stack`` (``numpy``, ``torch``): the kernels' own formulas on ``x[..., i]``, so on
    torch tensors it is differentiable (and ``torch.func``-transformable), e.g. inside a
    policy network's feature layer. ``constants``: :attr:`ArmParams.constants` (a sequence of
    12 floats); no input checks (the caller's). Shape ``(..., 3)``."""
    k = [float(v) for v in constants]
    cos, sin = xp.cos(x[..., 0:3]), xp.sin(x[..., 0:3])
    trig = _trig_from(cos[..., 0], cos[..., 1], cos[..., 2], sin[..., 0], sin[..., 1],
                      sin[..., 2])
    return xp.stack(_accel_from_trig(x, k, trig)[:3], -1)


def continuous_dynamics(params: ArmParams, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Right-hand side ``A(x) + B u`` of (3.1), shape ``(..., 9)``."""
    x, u = _as_state(x), _as_control(u)
    acc = angular_acceleration(params, x)
    return np.concatenate(np.broadcast_arrays(x[..., 3:6], acc, u), axis=-1)


def step(params: ArmParams, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """One explicit Euler step (3.4): ``x + dt (A(x) + B u)``, batched over leading axes."""
    x, u = _as_state(x), _as_control(u)
    shape = np.broadcast_shapes(x.shape, u.shape[:-1] + (STATE_DIM,))
    out = np.empty(shape)
    return _step_kernel(np.broadcast_to(x, shape), u, params.constants, params.dt, out)


def step_jacobians(params: ArmParams, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact Jacobians of the discrete step (3.4): ``f_x`` (..., 9, 9) and ``f_u`` (..., 9, 3).

    ``f_x = I + dt [[0, I, 0], [da/dth, da/ddth, M^-1], [0, 0, 0]]``, ``f_u = dt [0; 0; I]``
    (``f_u`` does not depend on the state).
    """
    x = _as_state(x)
    fx = np.zeros(x.shape[:-1] + (STATE_DIM, STATE_DIM))
    jac = np.empty(x.shape[:-1] + (3, STATE_DIM))
    _accel_jacobian_kernel(x, params.constants, jac)
    dt = params.dt
    fx[..., 3:6, :] = dt * jac
    idx = np.arange(STATE_DIM)
    fx[..., idx, idx] += 1.0
    fx[..., np.arange(3), np.arange(3, 6)] = dt
    fu = np.zeros(x.shape[:-1] + (STATE_DIM, CONTROL_DIM))
    fu[..., np.arange(6, 9), np.arange(3)] = dt
    return fx, fu


def rollout(params: ArmParams, x0: np.ndarray, controls: np.ndarray) -> np.ndarray:
    """States ``x^1 .. x^{N+1}`` under controls ``u^1 .. u^N`` (3.4).

    Args:
        x0: start state, shape ``(..., 9)``.
        controls: shape ``(..., N, 3)``.

    Returns:
        states, shape ``(..., N + 1, 9)``.
    """
    x0, controls = _as_state(x0, "x0"), _as_control(controls, "controls")
    if controls.ndim < 2:
        raise ValueError(f"controls must have shape (..., N, 3), got {controls.shape}")
    batch = np.broadcast_shapes(x0.shape[:-1], controls.shape[:-2])
    n = controls.shape[-2]
    states = np.empty(batch + (n + 1, STATE_DIM))
    states[..., 0, :] = x0
    k, dt = params.constants, params.dt
    for i in range(n):
        _step_kernel(states[..., i, :], controls[..., i, :], k, dt, states[..., i + 1, :])
    return states


def gripper_position(params: ArmParams, x: np.ndarray) -> np.ndarray:
    """Gripper ``e^3 = sum_k l_k (cos th_k, sin th_k)`` (2.1), shape ``(..., 2)``."""
    gx, gy = _gripper_kernel(np.asarray(x, dtype=np.float64), params.constants)
    return np.stack([gx, gy], axis=-1)


def joint_positions(params: ArmParams, x: np.ndarray) -> np.ndarray:
    """Shoulder, elbow, wrist and gripper ``[0, e^1, e^2, e^3]`` (2.1), shape ``(..., 4, 2)``."""
    theta = np.asarray(x, dtype=np.float64)[..., :3]
    l = np.asarray(params.lengths)
    seg = l[:, None] * np.stack([np.cos(theta), np.sin(theta)], axis=-1)
    pts = np.cumsum(seg, axis=-2)
    zero = np.zeros(pts.shape[:-2] + (1, 2))
    return np.concatenate([zero, pts], axis=-2)


def gripper_velocity(params: ArmParams, x: np.ndarray) -> np.ndarray:
    """``de^3/dt = sum_k l_k dth_k (-sin th_k, cos th_k)``, shape ``(..., 2)``."""
    x = np.asarray(x, dtype=np.float64)
    theta, dtheta = x[..., :3], x[..., 3:6]
    lw = np.asarray(params.lengths) * dtheta
    return np.stack([-(lw * np.sin(theta)).sum(-1), (lw * np.cos(theta)).sum(-1)], axis=-1)


def energy(params: ArmParams, x: np.ndarray) -> np.ndarray:
    """Mechanical energy ``K + P`` (2.2): ``dth' M dth / 2 + sum_i G_i sin th_i``."""
    x = _as_state(x)
    M = mass_matrix(params, x[..., :3])
    dth = x[..., 3:6]
    kinetic = 0.5 * np.einsum("...i,...ij,...j->...", dth, M, dth)
    return kinetic + (params.constants[9:12] * np.sin(x[..., :3])).sum(-1)


@njit(parallel=True)
def _accel_jacobians_batch(X, k, out):
    for b in prange(X.shape[0]):
        for t in range(X.shape[1]):
            _accel_jacobian_kernel(X[b, t], k, out[b, t])


@njit
def _accel_jacobians_serial(X, k, out):
    for b in range(X.shape[0]):
        for t in range(X.shape[1]):
            _accel_jacobian_kernel(X[b, t], k, out[b, t])


def acceleration_jacobians(params: ArmParams, x: np.ndarray, parallel: bool = False) -> np.ndarray:
    """``d ddtheta / dx`` (..., 3, 9) of (2.4): the nontrivial rows of ``f_x`` (3.4).

    Compiled over a ``(B, T, 9)`` batch when numba is installed (in parallel over ``B`` with
    ``parallel``), batched numpy otherwise.
    """
    x = _as_state(x)
    out = np.empty(x.shape[:-1] + (3, STATE_DIM))
    if HAVE_NUMBA and x.ndim == 3:
        kernel = _accel_jacobians_batch if parallel else _accel_jacobians_serial
        kernel(np.ascontiguousarray(x), params.constants, out)
    else:
        _accel_jacobian_kernel(x, params.constants, out)
    return out


def acceleration_hessian(params: ArmParams, x: np.ndarray, p: np.ndarray) -> np.ndarray:
    """``sum_r p_r d^2 ddtheta_r / dx dx`` (..., 9, 9) of (2.4), symmetric.

    The second-order dynamics term of DDP, contracted with the weights ``p`` (..., 3) (e.g.
    ``dt`` times the value gradient w.r.t. ``dtheta``); ``x`` (..., 9) and ``p`` broadcast.
    """
    x, p = _as_state(x), _as_control(p, "p")
    shape = np.broadcast_shapes(x.shape[:-1], p.shape[:-1])
    jac = np.empty(x.shape[:-1] + (3, STATE_DIM))
    _accel_jacobian_kernel(x, params.constants, jac)
    out = np.empty(shape + (STATE_DIM, STATE_DIM))
    return _accel_hessian_kernel(x, p, params.constants, jac, out)
