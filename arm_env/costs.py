r"""Cost terms with exact gradients and Hessians (thesis (3.5), (4.14), (6.1), Remark 6, §6.2).

Each term maps states ``x`` of shape ``(..., 9)`` to a value ``(...)``; ``derivatives`` also
returns the gradient ``(..., 9)`` and the Hessian ``(..., 9, 9)``. Terms of the gripper use the
chain rule ``grad = J' g_e``, ``hess = J' H_e J + sum_a g_e[a] d2e_a`` with the exact second
derivatives of the gripper position and velocity.

One implementation: every term is a kernel written with ``x[..., i]`` indexing (like
:mod:`arm_env.dynamics`), reading its parameters from a *cost vector* (:data:`SPEC_SIZE`
floats, layout below) that holds the weight and parameters of each kind of term. On numpy
arrays the kernels are the batched model; compiled by numba they run inside the solver's
loops. The :class:`CostTerm` classes describe a cost declaratively and evaluate it through
these kernels; a :class:`arm_env.tasks.Task` packs its running and terminal cost into two cost
vectors, used by the environment's reward and the expert's objective alike.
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
SPEC_SIZE = 22
WEIGHT_SLOTS = (W_STATE, W_POINT, W_VELOCITY, W_TWIST, W_BARRIER)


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
    """The cost of a cost vector ``spec`` at ``x`` (times ``scale``), its gradient and Hessian
    added into ``g`` and ``H`` (``order`` >= 1, 2); ``gn``: Gauss-Newton Hessians.

    Terms whose weight is zero are skipped. Returns the value.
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


@njit
def _cost_value_nb(x, spec, k):
    """Compiled value of a cost vector at one state (the environment's per-step reward)."""
    g = np.empty(9)
    H = np.empty((9, 9))
    return _cost_kernel(x, spec, 1.0, k, 0, False, g, H)


def cost_derivatives(params: ArmParams, spec: np.ndarray, x: np.ndarray, order: int = 2,
                     gauss_newton: bool = False, scale: float = 1.0):
    """``(value, gradient, Hessian)`` of the cost vector ``spec`` at states ``x`` (..., 9).

    ``spec`` is ``(SPEC_SIZE,)`` or stacked ``(..., SPEC_SIZE)`` (one row per state);
    entries above ``order`` are ``None``; all three are multiplied by ``scale``.
    """
    x = np.asarray(x, dtype=np.float64)
    if x.shape[-1:] != (9,):
        raise ValueError(f"x must have shape (..., 9), got {x.shape}")
    if not (isinstance(spec, np.ndarray) and spec.dtype == np.float64
            and spec.shape[-1:] == (SPEC_SIZE,)):
        raise ValueError(f"spec must be a float64 cost vector of shape (..., {SPEC_SIZE}) "
                         f"(arm_env.costs.pack), got {getattr(spec, 'shape', type(spec))}")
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


# ------------------------------------------------------------------ declarative terms
def pack(weighted_terms, batch_shape: tuple[int, ...] = ()) -> np.ndarray:
    """One cost vector for ``sum_i w_i term_i`` from ``[(term, weight), ...]``.

    Terms with array parameters (the vector env stacks tasks) give a stacked ``(..., SPEC_SIZE)``
    array. Raises ``ValueError`` where two terms of the same kind are combined and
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
    if spec.ndim > 1:  # stacked rows without a barrier still evaluate it: keep it finite there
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


def is_packable(term: CostTerm | None) -> bool:
    """Whether ``term`` has a cost-vector form (all built-in terms do)."""
    if term is None:
        return True
    try:
        term.spec()
    except (NotImplementedError, ValueError):
        return False
    return True
