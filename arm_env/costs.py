r"""Cost terms with exact gradients and Hessians (thesis (3.5), (4.14), (6.1), Remark 6, §6.2).

Each term maps states ``x`` of shape ``(..., 9)`` to a value ``(...)``; ``derivatives`` also
returns the gradient ``(..., 9)`` and the Hessian ``(..., 9, 9)``. Terms of the gripper use the
chain rule ``grad = J' g_e``, ``hess = J' H_e J + sum_a g_e[a] d2e_a`` with the exact second
derivatives of the gripper position and velocity.

One implementation: every term is a kernel written with ``x[..., i]`` indexing (like
:mod:`arm_env.dynamics`), reading its parameters from a *cost vector* (:data:`SPEC_SIZE`
floats, layout below) that holds the weight and parameters of each kind of term, and the
effort weight ``w2`` of ``|u|^2`` (slot :data:`W_EFFORT`, the control part). On numpy arrays
the kernels are the batched model; compiled by numba they run inside the solver's loops. The
:class:`CostTerm` classes describe a cost declaratively; a :class:`arm_env.tasks.Task` packs
its cost (3.5) into two cost vectors, the running one (state terms and effort, each step) and
the terminal one: the environment's reward, the vector environment (stacked vectors), the
expert's passes and the adjoint gradient all evaluate these two vectors through the kernels
:func:`_cost_kernel` (state part), :func:`_effort_kernel` (control part) and
:func:`_trajectory_cost_kernel` (``J`` of a trajectory), public in :mod:`arm_env.kernels`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from arm_env._jit import HAVE_NUMBA, any_nonzero, jitable, njit
from arm_env.params import ArmParams

Derivatives = tuple[np.ndarray, np.ndarray, np.ndarray]

# ------------------------------------------------------------------ cost vector layout
W_STATE, STATE = 0, slice(1, 10)  # w |x - x_final|^2 (4.14)
W_POINT, POINT = 10, slice(11, 13)  # w |e^3 - e_final|^2 (6.1)
W_VELOCITY, VELOCITY = 13, slice(14, 16)  # w |de^3/dt - v_final|^2 (§6.1)
W_TWIST = 16  # w <x, Qhat x> (Remark 6)
W_BARRIER, CENTER, RADIUS, DELTA = 17, slice(18, 20), 20, 21  # w beta(|e^3 - c|^2 - r^2)
W_EFFORT = 22  # w2 |u|^2, the torque-change effort (2.5) (running vectors; 0 in terminal ones)
SPEC_SIZE = 23
STATE_WEIGHT_SLOTS = (W_STATE, W_POINT, W_VELOCITY, W_TWIST, W_BARRIER)
WEIGHT_SLOTS = STATE_WEIGHT_SLOTS + (W_EFFORT,)
RUNNING, TERMINAL = 0, 1  # rows of Task.cost_spec


# ------------------------------------------------------------------ kernels
@jitable
def _chain2(order, gn, ge0, ge1, h00, h01, h11, jx, jy, hxd, hyd, hxc, hyc, g, H):
    """Add the derivatives of ``phi(y(x))`` for a 2-vector ``y`` (gripper position or
    velocity) into ``g``, ``H``.

    ``ge = dphi/dy``, ``h = d2phi/dy2`` (``h00, h01, h11``); ``jx, jy``: the nonzero columns of
    ``dy/dx`` (the angles, or angles and angular velocities); ``hxd, hyd``: ``d2y/dth_i^2``;
    ``hxc, hyc``: ``d2y/dth_i d(dth_i)`` (velocity only; the other second derivatives are 0).
    Without ``gn`` the curvature of ``y`` (``sum_a ge_a d2y_a``) is included.
    """
    cols = len(jx)
    for i in range(cols):
        g[..., i] += ge0 * jx[i] + ge1 * jy[i]
    if order < 2:
        return
    for i in range(cols):
        ax = h00 * jx[i] + h01 * jy[i]
        ay = h01 * jx[i] + h11 * jy[i]
        for j in range(cols):
            H[..., i, j] += ax * jx[j] + ay * jy[j]
    if gn:
        return
    for i in range(3):
        H[..., i, i] += ge0 * hxd[i] + ge1 * hyd[i]
    if cols == 6:
        for i in range(3):
            c = ge0 * hxc[i] + ge1 * hyc[i]
            H[..., i, i + 3] += c
            H[..., i + 3, i] += c


@jitable
def _state_error_kernel(x, spec, w, order, g, H):
    """``w |x - x_final|^2`` (4.14)."""
    d = x[..., 0] - spec[..., 1]
    value = d * d
    if order >= 1:
        g[..., 0] += 2.0 * w * d
    for i in range(1, 9):
        d = x[..., i] - spec[..., 1 + i]
        value = value + d * d
        if order >= 1:
            g[..., i] += 2.0 * w * d
    if order >= 2:
        for i in range(9):
            H[..., i, i] += 2.0 * w
    return w * value


@jitable
def _gripper_trig(x, k):
    th0, th1, th2 = x[..., 0], x[..., 1], x[..., 2]
    c0, c1, c2 = np.cos(th0), np.cos(th1), np.cos(th2)
    s0, s1, s2 = np.sin(th0), np.sin(th1), np.sin(th2)
    lc = (k[0] * c0, k[1] * c1, k[2] * c2)
    ls = (k[0] * s0, k[1] * s1, k[2] * s2)
    return lc, ls


@jitable
def _position_chain(order, gn, ge0, ge1, h00, h01, h11, lc, ls, g, H):
    """:func:`_chain2` for ``phi(e^3)``: ``de/dth_i = l_i (-sin, cos)``,
    ``d2e/dth_i^2 = -l_i (cos, sin)``."""
    jx = (-ls[0], -ls[1], -ls[2])
    hxd = (-lc[0], -lc[1], -lc[2])
    _chain2(order, gn, ge0, ge1, h00, h01, h11, jx, lc, hxd, jx, hxd, jx, g, H)


@jitable
def _point_error_kernel(x, spec, w, k, order, gn, g, H):
    """``w |e^3(x) - e_final|^2`` (6.1), ``e^3 = sum_i l_i (cos th_i, sin th_i)`` (2.1)."""
    lc, ls = _gripper_trig(x, k)
    d0 = lc[0] + lc[1] + lc[2] - spec[..., 11]
    d1 = ls[0] + ls[1] + ls[2] - spec[..., 12]
    if order >= 1:
        _position_chain(order, gn, 2.0 * w * d0, 2.0 * w * d1, 2.0 * w, 0.0 * w, 2.0 * w,
                        lc, ls, g, H)
    return w * (d0 * d0 + d1 * d1)


@jitable
def _velocity_error_kernel(x, spec, w, k, order, gn, g, H):
    """``w |de^3/dt - v_final|^2`` (reach at a speed, §6.1)."""
    lc, ls = _gripper_trig(x, k)
    w0, w1, w2 = x[..., 3], x[..., 4], x[..., 5]
    d0 = -(ls[0] * w0 + ls[1] * w1 + ls[2] * w2) - spec[..., 14]
    d1 = lc[0] * w0 + lc[1] * w1 + lc[2] * w2 - spec[..., 15]
    if order >= 1:
        jx = (-lc[0] * w0, -lc[1] * w1, -lc[2] * w2, -ls[0], -ls[1], -ls[2])
        jy = (-ls[0] * w0, -ls[1] * w1, -ls[2] * w2, lc[0], lc[1], lc[2])
        hxd = (ls[0] * w0, ls[1] * w1, ls[2] * w2)
        hyd = (-lc[0] * w0, -lc[1] * w1, -lc[2] * w2)
        hxc = (-lc[0], -lc[1], -lc[2])
        hyc = (-ls[0], -ls[1], -ls[2])
        _chain2(order, gn, 2.0 * w * d0, 2.0 * w * d1, 2.0 * w, 0.0 * w, 2.0 * w, jx, jy,
                hxd, hyd, hxc, hyc, g, H)
    return w * (d0 * d0 + d1 * d1)


@jitable
def _twist_kernel(x, w, order, g, H):
    """``w <x, Qhat x> = w (th1^2 + (th2 - th1)^2 + (th3 - th2)^2)`` (Remark 6, (5.3))."""
    t0, t1, t2 = x[..., 0], x[..., 1], x[..., 2]
    a, b = t1 - t0, t2 - t1
    if order >= 1:
        g[..., 0] += 2.0 * w * (t0 - a)
        g[..., 1] += 2.0 * w * (a - b)
        g[..., 2] += 2.0 * w * b
    if order >= 2:
        H[..., 0, 0] += 4.0 * w
        H[..., 0, 1] += -2.0 * w
        H[..., 1, 0] += -2.0 * w
        H[..., 1, 1] += 4.0 * w
        H[..., 1, 2] += -2.0 * w
        H[..., 2, 1] += -2.0 * w
        H[..., 2, 2] += 2.0 * w
    return w * (t0 * t0 + a * a + b * b)


@jitable
def _barrier_kernel(x, spec, w, k, order, gn, g, H):
    """``w beta(s)``, ``s = |e^3 - c|^2 - r^2``: ``s^-2`` above ``delta``, its C2 quadratic
    continuation below (see :class:`ObstacleBarrier`)."""
    lc, ls = _gripper_trig(x, k)
    dx = lc[0] + lc[1] + lc[2] - spec[..., 18]
    dy = ls[0] + ls[1] + ls[2] - spec[..., 19]
    r, d0 = spec[..., 20], spec[..., 21]
    s = dx * dx + dy * dy - r * r
    safe = np.maximum(s, d0)
    ds = np.minimum(s - d0, 0.0)
    b0 = 1.0 / (safe * safe)
    b1 = -2.0 * b0 / safe
    b2 = -3.0 * b1 / safe
    if order >= 1:
        slope = w * (b1 + b2 * ds)
        curv = 4.0 * w * b2
        diag = 0.0 * w if gn else 2.0 * slope
        _position_chain(order, gn, 2.0 * slope * dx, 2.0 * slope * dy, curv * dx * dx + diag,
                        curv * dx * dy, curv * dy * dy + diag, lc, ls, g, H)
    return w * (b0 + b1 * ds + 0.5 * b2 * ds * ds)


@jitable
def _cost_kernel(x, spec, scale, k, order, gn, g, H):
    """The state part of a cost vector ``spec`` at ``x`` (times ``scale``), its gradient and
    Hessian added into ``g`` and ``H`` (``order`` >= 1, 2); ``gn``: Gauss-Newton Hessians.

    Terms whose weight is zero are skipped; the effort slot is :func:`_effort_kernel`'s.
    Returns the value.
    """
    value = 0.0
    w = spec[..., W_STATE] * scale
    if any_nonzero(w):
        value = value + _state_error_kernel(x, spec, w, order, g, H)
    w = spec[..., W_POINT] * scale
    if any_nonzero(w):
        value = value + _point_error_kernel(x, spec, w, k, order, gn, g, H)
    w = spec[..., W_VELOCITY] * scale
    if any_nonzero(w):
        value = value + _velocity_error_kernel(x, spec, w, k, order, gn, g, H)
    w = spec[..., W_TWIST] * scale
    if any_nonzero(w):
        value = value + _twist_kernel(x, w, order, g, H)
    w = spec[..., W_BARRIER] * scale
    if any_nonzero(w):
        value = value + _barrier_kernel(x, spec, w, k, order, gn, g, H)
    return value


@jitable
def _effort_kernel(u, spec, scale, order, g):
    """The control part ``w2 |u|^2`` of a cost vector (times ``scale``) at ``u`` (..., 3), its
    gradient ``l_u = 2 w2 scale u`` added into ``g`` (``order >= 1``). Returns the value; the
    Hessian is ``l_uu = 2 w2 scale I`` (:func:`_effort_hessian`) and ``l_ux = 0``."""
    w = spec[..., W_EFFORT] * scale
    if order >= 1:
        c = 2.0 * w
        for i in range(3):
            g[..., i] += c * u[..., i]
    return w * (u[..., 0] * u[..., 0] + u[..., 1] * u[..., 1] + u[..., 2] * u[..., 2])


@jitable
def _effort_hessian(spec, scale):
    """``r_uu / I = 2 w2 scale``: the effort's Hessian in ``u`` is this times the identity."""
    return 2.0 * (spec[..., W_EFFORT] * scale)


@jitable
def _trajectory_cost_kernel(X, U, run_spec, term_spec, k, dt):
    """``J`` (3.5) of one trajectory ``X (N+1, 9)``, ``U (N, 3)`` from the running and terminal
    cost vectors: ``q_final(x^{N+1}) + dt sum_k l(x^k) + w2 dt sum_k |u^k|^2``."""
    g = np.empty(9)
    H = np.empty((9, 9))
    n_steps = U.shape[0]
    running = 0.0
    effort = 0.0
    for t in range(n_steps):
        running += _cost_kernel(X[t], run_spec, 1.0, k, 0, False, g, H)
        effort += U[t, 0] * U[t, 0] + U[t, 1] * U[t, 1] + U[t, 2] * U[t, 2]
    terminal = _cost_kernel(X[n_steps], term_spec, 1.0, k, 0, False, g, H)
    return terminal + running * dt + run_spec[W_EFFORT] * effort * dt


@njit
def _cost_value_nb(x, spec, k):
    """Compiled value of a cost vector's state part at one state."""
    g = np.empty(9)
    H = np.empty((9, 9))
    return _cost_kernel(x, spec, 1.0, k, 0, False, g, H)


@njit
def _stage_cost_nb(x, u, spec, k):
    """Compiled state and control parts of a cost vector at one step (the environment's
    per-step reward, before ``dt``): ``(w1 q(x) + w_twist <x, Qhat x>, w2 |u|^2)``."""
    g = np.empty(9)
    H = np.empty((9, 9))
    return _cost_kernel(x, spec, 1.0, k, 0, False, g, H), _effort_kernel(u, spec, 1.0, 0, g)


def cost_derivatives(params: ArmParams, spec: np.ndarray, x: np.ndarray, order: int = 2,
                     gauss_newton: bool = False, scale: float = 1.0):
    """``(value, gradient, Hessian)`` of the state part of the cost vector ``spec`` at states
    ``x`` (..., 9) (the control part: :func:`effort_derivatives`).

    ``spec`` is ``(SPEC_SIZE,)`` or stacked ``(..., SPEC_SIZE)`` (one row per state);
    entries above ``order`` are ``None``; all three are multiplied by ``scale``.
    """
    x = np.asarray(x, dtype=np.float64)
    if x.shape[-1:] != (9,):
        raise ValueError(f"x must have shape (..., 9), got {x.shape}")
    _check_spec(spec)
    k = params.constants
    if order == 0 and x.ndim == 1 and spec.ndim == 1 and HAVE_NUMBA and scale == 1.0:
        return np.float64(_cost_value_nb(x, spec, k)), None, None
    shape = np.broadcast_shapes(x.shape[:-1], spec.shape[:-1])
    g = np.zeros(shape + (9,)) if order >= 1 else None
    H = np.zeros(shape + (9, 9)) if order >= 2 else None
    with np.errstate(over="ignore"):
        value = _cost_kernel(x, spec, scale, k, int(order), bool(gauss_newton), g, H)
    value = np.broadcast_to(np.asarray(value, dtype=np.float64), shape)
    return (value.copy() if value.ndim else value[()]), g, H


def effort_derivatives(spec: np.ndarray, u: np.ndarray, order: int = 2, scale: float = 1.0):
    """``(value, gradient, Hessian)`` of the control part ``w2 |u|^2`` of the cost vector
    ``spec`` at controls ``u`` (..., 3): ``w2 |u|^2``, ``2 w2 u`` and ``2 w2 I`` (..., 3, 3),
    all times ``scale``; entries above ``order`` are ``None``. ``spec`` may be stacked."""
    u = np.asarray(u, dtype=np.float64)
    if u.shape[-1:] != (3,):
        raise ValueError(f"u must have shape (..., 3), got {u.shape}")
    _check_spec(spec)
    shape = np.broadcast_shapes(u.shape[:-1], spec.shape[:-1])
    g = np.zeros(shape + (3,)) if order >= 1 else None
    value = np.broadcast_to(_effort_kernel(u, spec, scale, int(order), g), shape)
    H = None
    if order >= 2:
        H = np.asarray(_effort_hessian(spec, scale))[..., None, None] * np.eye(3)
        H = np.broadcast_to(H, shape + (3, 3)).copy()
    return (value.copy() if value.ndim else value[()]), g, H


def _check_spec(spec: np.ndarray) -> None:
    if not (isinstance(spec, np.ndarray) and spec.dtype == np.float64
            and spec.shape[-1:] == (SPEC_SIZE,)):
        raise ValueError(f"spec must be a float64 cost vector of shape (..., {SPEC_SIZE}) "
                         f"(arm_env.costs.pack), got {getattr(spec, 'shape', type(spec))}")


# ------------------------------------------------------------------ declarative terms
def pack(weighted_terms, batch_shape: tuple[int, ...] = (), effort: float = 0.0) -> np.ndarray:
    """One cost vector for ``sum_i w_i term_i(x) + effort |u|^2`` from ``[(term, weight), ...]``.

    Terms with array parameters give a stacked ``(..., SPEC_SIZE)`` array. Where a vector has
    no barrier, its ``delta`` is 1 (unused), so that stacked vectors evaluate finitely.
    Raises ``ValueError`` where two terms of the same kind are combined and
    ``NotImplementedError`` for a term with no cost-vector form (a user-defined
    :class:`CostTerm` without ``_slots``).
    """
    slots: list[tuple[int | slice, np.ndarray]] = []
    used: set[int] = set()
    for term, weight in weighted_terms:
        if term is None or (np.ndim(weight) == 0 and weight == 0.0):
            continue
        for slot, value in term._slots(weight):
            if isinstance(slot, int) and slot in WEIGHT_SLOTS:
                if slot in used:
                    raise ValueError(f"a cost vector holds one term of each kind; got two "
                                     f"{type(term).__name__} terms")
                used.add(slot)
            slots.append((slot, np.asarray(value, dtype=np.float64)))
    shapes = [v.shape if isinstance(s, int) else v.shape[:-1] for s, v in slots]
    shape = np.broadcast_shapes(batch_shape, *shapes)
    spec = np.zeros(shape + (SPEC_SIZE,))
    for slot, value in slots:
        spec[..., slot] = value
    spec[..., W_EFFORT] = effort
    # stacked rows without a barrier still evaluate it (numpy path): keep it finite there
    spec[..., DELTA] = np.where(spec[..., W_BARRIER] == 0.0, 1.0, spec[..., DELTA])
    return spec


class CostTerm:
    """A scalar function of the state with exact first and second derivatives."""

    def _slots(self, weight: float) -> list[tuple[int | slice, object]]:
        """Entries of the cost vector of ``weight * self``."""
        raise NotImplementedError(f"{type(self).__name__} has no cost-vector form")

    def spec(self, weight: float = 1.0) -> np.ndarray:
        """The cost vector of ``weight * self``."""
        return pack([(self, weight)])

    def value(self, params: ArmParams, x: np.ndarray) -> np.ndarray:
        return self.derivatives(params, x, order=0)[0]

    def derivatives(self, params: ArmParams, x: np.ndarray, order: int = 2,
                    gauss_newton: bool = False) -> Derivatives:
        """``(value, gradient, Hessian)``; entries above ``order`` are ``None``.

        With ``gauss_newton`` the Hessian of a composite ``phi(y(x))`` keeps only the
        positive semi-definite part ``J' H_phi J`` (no curvature of ``y``; for the barrier
        only ``beta''(s) grad s grad s'``): the same minimizers, and Newton steps that need no
        regularization far from the optimum.
        """
        return cost_derivatives(params, self.spec(), x, order, gauss_newton)


@dataclass(frozen=True)
class StateError(CostTerm):
    """``|x - x_final|^2`` (4.14)."""

    target: tuple[float, ...]

    def _slots(self, weight):
        return [(W_STATE, weight), (STATE, self.target)]


@dataclass(frozen=True)
class GripperPointError(CostTerm):
    """``|e^3(x) - e_final|^2`` (6.1)."""

    target: tuple[float, float]

    def _slots(self, weight):
        return [(W_POINT, weight), (POINT, self.target)]


@dataclass(frozen=True)
class GripperVelocityError(CostTerm):
    """``|de^3/dt - v_final|^2`` (reach at a speed, §6.1)."""

    target: tuple[float, float]

    def _slots(self, weight):
        return [(W_VELOCITY, weight), (VELOCITY, self.target)]


@dataclass(frozen=True)
class TwistPenalty(CostTerm):
    """``<x, Qhat x> = th1^2 + (th2 - th1)^2 + (th3 - th2)^2`` (Remark 6, (5.3))."""

    def _slots(self, weight):
        return [(W_TWIST, weight)]


@dataclass(frozen=True)
class ObstacleBarrier(CostTerm):
    """Relaxed barrier of the obstacle (§6.2): ``q = beta(s)``, ``s = |e^3 - c|^2 - r^2``.

    Outside, for ``s >= delta``, ``beta(s) = s^-2``: the thesis's ``| |e^3 - c|^2 - r |^-2`` with
    ``r^2`` in place of ``r`` (so that its singular set is the circle itself). For ``s < delta``
    (closer than ``delta`` [m^2] to the circle, and inside it) ``beta`` continues as the
    quadratic with the same value, slope and curvature at ``delta``; it keeps growing towards
    the centre. So the cost is finite and twice continuously differentiable everywhere, and
    crossing into the obstacle always costs more than skimming it (a capped or smoothed
    ``|s|^-2`` would let a trajectory tunnel through its thin ridge). See
    docs/tasks.md#obstacle-barrier and docs/decisions.md#d3-obstacle-barrier.
    """

    center: tuple[float, float]
    radius: float
    delta: float = 0.02

    def _slots(self, weight):
        return [(W_BARRIER, weight), (CENTER, self.center), (RADIUS, self.radius),
                (DELTA, self.delta)]


@dataclass(frozen=True)
class SumOfTerms(CostTerm):
    """Sum of cost terms of different kinds (e.g. the terminal cost of reaching at a speed)."""

    terms: tuple[CostTerm, ...]

    def _slots(self, weight):
        return [slot for t in self.terms for slot in t._slots(weight)]

