r"""Cost terms with exact gradients and Hessians (thesis (3.5), (4.14), (6.1), Remark 6, §6.2).

Each term maps states ``x`` of shape ``(..., 9)`` to a value ``(...)``; ``derivatives`` also
returns the gradient ``(..., 9)`` and the Hessian ``(..., 9, 9)``. Terms of the gripper use the
chain rule ``grad = J' g_e``, ``hess = J' H_e J + sum_a g_e[a] d2e_a`` with the exact second
derivatives of the gripper position and velocity. A :class:`arm_env.tasks.Task` combines terms
into the running and terminal cost; the environment's reward and the expert's objective both
call these functions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from arm_env.dynamics import gripper_position, gripper_velocity
from arm_env.params import ArmParams

Derivatives = tuple[np.ndarray, np.ndarray, np.ndarray]


class CostTerm:
    """A scalar function of the state with exact first and second derivatives."""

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
        raise NotImplementedError


def _gripper_position_jet(params: ArmParams, x: np.ndarray):
    """``e^3``, its Jacobian ``(..., 2, 9)`` and second derivatives ``(..., 2, 9, 9)``."""
    l = np.asarray(params.lengths)
    th = x[..., :3]
    c, s = np.cos(th), np.sin(th)
    e = np.stack([(l * c).sum(-1), (l * s).sum(-1)], axis=-1)
    J = np.zeros(x.shape[:-1] + (2, 9))
    J[..., 0, :3] = -l * s
    J[..., 1, :3] = l * c
    H = np.zeros(x.shape[:-1] + (2, 9, 9))
    i = np.arange(3)
    H[..., 0, i, i] = -l * c
    H[..., 1, i, i] = -l * s
    return e, J, H


def _gripper_velocity_jet(params: ArmParams, x: np.ndarray):
    """``de^3/dt``, its Jacobian ``(..., 2, 9)`` and second derivatives ``(..., 2, 9, 9)``."""
    l = np.asarray(params.lengths)
    th, w = x[..., :3], x[..., 3:6]
    c, s = np.cos(th), np.sin(th)
    v = np.stack([-(l * w * s).sum(-1), (l * w * c).sum(-1)], axis=-1)
    J = np.zeros(x.shape[:-1] + (2, 9))
    J[..., 0, :3], J[..., 0, 3:6] = -l * w * c, -l * s
    J[..., 1, :3], J[..., 1, 3:6] = -l * w * s, l * c
    H = np.zeros(x.shape[:-1] + (2, 9, 9))
    i = np.arange(3)
    H[..., 0, i, i] = l * w * s
    H[..., 0, i, i + 3] = H[..., 0, i + 3, i] = -l * c
    H[..., 1, i, i] = -l * w * c
    H[..., 1, i, i + 3] = H[..., 1, i + 3, i] = -l * s
    return v, J, H


def _chain(value, g_e, H_e, J, H2, order, gauss_newton=False, cols=6):
    """Derivatives of ``phi(e(x))`` from those of ``phi`` in ``e`` and of ``e`` in ``x``.

    ``J`` and ``H2`` are nonzero only in their first ``cols`` columns (3: the angles, for the
    gripper position; 6: angles and angular velocities, for its velocity).
    """
    if order == 0:
        return value, None, None
    Jc = J[..., :cols]
    grad = np.zeros(value.shape + (9,))
    grad[..., :cols] = (g_e[..., :, None] * Jc).sum(-2)
    if order == 1:
        return value, grad, None
    hess = np.zeros(value.shape + (9, 9))
    HJ = np.einsum("...ab,...bj->...aj", H_e, Jc)
    hc = np.einsum("...ai,...aj->...ij", Jc, HJ)
    if not gauss_newton:
        hc += np.einsum("...a,...aij->...ij", g_e, H2[..., :cols, :cols])
    hess[..., :cols, :cols] = hc
    return value, grad, hess


def _squared_error(y, J, H2, target, order, gauss_newton, cols):
    d = y - target
    value = (d * d).sum(-1)
    H_e = np.broadcast_to(2.0 * np.eye(2), d.shape + (2,))
    return _chain(value, 2.0 * d, H_e, J, H2, order, gauss_newton, cols)


@dataclass(frozen=True)
class StateError(CostTerm):
    """``|x - x_final|^2`` (4.14)."""

    target: tuple[float, ...]

    def derivatives(self, params, x, order=2, gauss_newton=False):
        x = np.asarray(x, dtype=np.float64)
        d = x - np.asarray(self.target)
        value = (d * d).sum(-1)
        grad = 2.0 * d if order >= 1 else None
        hess = np.broadcast_to(2.0 * np.eye(9), x.shape + (9,)).copy() if order >= 2 else None
        return value, grad, hess


@dataclass(frozen=True)
class GripperPointError(CostTerm):
    """``|e^3(x) - e_final|^2`` (6.1)."""

    target: tuple[float, float]

    def derivatives(self, params, x, order=2, gauss_newton=False):
        x = np.asarray(x, dtype=np.float64)
        if order == 0:
            d = gripper_position(params, x) - np.asarray(self.target)
            return (d * d).sum(-1), None, None
        e, J, H2 = _gripper_position_jet(params, x)
        return _squared_error(e, J, H2, np.asarray(self.target), order, gauss_newton, 3)


@dataclass(frozen=True)
class GripperVelocityError(CostTerm):
    """``|de^3/dt - v_final|^2`` (reach at a speed, §6.1)."""

    target: tuple[float, float]

    def derivatives(self, params, x, order=2, gauss_newton=False):
        x = np.asarray(x, dtype=np.float64)
        if order == 0:
            d = gripper_velocity(params, x) - np.asarray(self.target)
            return (d * d).sum(-1), None, None
        v, J, H2 = _gripper_velocity_jet(params, x)
        return _squared_error(v, J, H2, np.asarray(self.target), order, gauss_newton, 6)


_TWIST_Q = np.array([[2.0, -1.0, 0.0], [-1.0, 2.0, -1.0], [0.0, -1.0, 1.0]])


@dataclass(frozen=True)
class TwistPenalty(CostTerm):
    """``<x, Qhat x> = th1^2 + (th2 - th1)^2 + (th3 - th2)^2`` (Remark 6, (5.3))."""

    def derivatives(self, params, x, order=2, gauss_newton=False):
        x = np.asarray(x, dtype=np.float64)
        th = x[..., :3]
        value = th[..., 0] ** 2 + (th[..., 1] - th[..., 0]) ** 2 + (th[..., 2] - th[..., 1]) ** 2
        grad = hess = None
        if order >= 1:
            grad = np.zeros(x.shape)
            grad[..., :3] = 2.0 * th @ _TWIST_Q
        if order >= 2:
            hess = np.zeros(x.shape + (9,))
            hess[..., :3, :3] = 2.0 * _TWIST_Q
        return value, grad, hess


@dataclass(frozen=True)
class ObstacleBarrier(CostTerm):
    """Relaxed barrier of the obstacle (§6.2): ``q = beta(s)``, ``s = |e^3 - c|^2 - r^2``.

    Outside, for ``s >= delta``, ``beta(s) = s^-2``: the thesis's ``| |e^3 - c|^2 - r |^-2`` with
    ``r^2`` in place of ``r`` (so that its singular set is the circle itself). For ``s < delta``
    (closer than ``delta`` [m^2] to the circle, and inside it) ``beta`` continues as the
    quadratic with the same value, slope and curvature at ``delta``; it keeps growing towards
    the centre. So the cost is finite and twice continuously differentiable everywhere, and
    crossing into the obstacle always costs more than skimming it (a capped or smoothed
    ``|s|^-2`` would let a trajectory tunnel through its thin ridge). SPEC §3 decisions.
    """

    center: tuple[float, float]
    radius: float
    delta: float = 0.02

    def _profile(self, s):
        d0 = self.delta
        inside = s < d0
        safe = np.where(inside, d0, s)
        ds = np.where(inside, s - d0, 0.0)
        b0, b1, b2 = safe**-2, -2.0 * safe**-3, 6.0 * safe**-4
        value = np.where(inside, b0 + b1 * ds + 0.5 * b2 * ds * ds, b0)
        slope = np.where(inside, b1 + b2 * ds, b1)
        return value, slope, b2

    def derivatives(self, params, x, order=2, gauss_newton=False):
        x = np.asarray(x, dtype=np.float64)
        c = np.asarray(self.center)
        if order == 0:
            delta = gripper_position(params, x) - c
            return self._profile((delta * delta).sum(-1) - self.radius**2)[0], None, None
        e, J, H2 = _gripper_position_jet(params, x)
        delta = e - c
        value, slope, curv = self._profile((delta * delta).sum(-1) - self.radius**2)
        g_e = (2.0 * slope)[..., None] * delta
        outer = delta[..., :, None] * delta[..., None, :]
        H_e = (4.0 * curv)[..., None, None] * outer
        if not gauss_newton:
            H_e = H_e + (2.0 * slope)[..., None, None] * np.eye(2)
        return _chain(value, g_e, H_e, J, H2, order, gauss_newton, 3)


@dataclass(frozen=True)
class SumOfTerms(CostTerm):
    """Sum of cost terms (e.g. the terminal cost of reaching at a speed)."""

    terms: tuple[CostTerm, ...]

    def derivatives(self, params, x, order=2, gauss_newton=False):
        parts = [t.derivatives(params, x, order, gauss_newton) for t in self.terms]
        value = sum(p[0] for p in parts)
        grad = sum(p[1] for p in parts) if order >= 1 else None
        hess = sum(p[2] for p in parts) if order >= 2 else None
        return value, grad, hess
