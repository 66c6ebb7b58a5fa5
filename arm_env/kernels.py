r"""The model's kernels under public names: what the expert (``baselines/``) compiles with.

One place for the arm's step (3.4), its derivatives and the cost (3.5) of a task's cost
vectors, as kernels that numba-compiled code calls (and that run on numpy arrays, batched,
when numba is absent) and as compiled entry points for one state:

* the step ``x^{k+1} = x^k + dt (A(x^k) + B u^k)`` (3.4) and the divergence check;
* its Jacobians: ``f_x = I + dt [[0, I, 0], [jac], [0, 0, 0]]`` with ``jac = d ddtheta / dx``
  (:func:`accel_jacobian`), ``f_u = dt [0; 0; I]`` (constant), and the second derivatives
  ``sum_r p_r d^2 ddtheta_r / dx^2`` (:func:`accel_hessian`; DDP's term, docs/expert.md);
* the cost of a cost vector (:mod:`arm_env.costs`, ``Task.running_spec`` and
  ``Task.terminal_spec``): the state part with its gradient and Hessian (:func:`cost`, (4.3)),
  the control part ``w2 |u|^2`` with ``l_u`` and ``l_uu`` (:func:`effort`,
  :func:`effort_hessian`; ``l_ux = 0``), and ``J`` of a trajectory (:func:`trajectory_cost`);
* the gripper ``e^3`` (2.1).

``k`` is :attr:`arm_env.params.ArmParams.constants`. The kernels are defined in
:mod:`arm_env.dynamics` and :mod:`arm_env.costs`, whose changes drop the compiled caches of
every caller (:data:`arm_env._jit.KERNEL_SOURCES`); this module defines no kernel that
compiled code elsewhere calls, only compiled entry points of its own (the guarded step).
"""

from __future__ import annotations

import math

import numpy as np

from arm_env import costs, dynamics
from arm_env._jit import HAVE_NUMBA, jitable, njit, prange
from arm_env.costs import (  # the cost-vector layout: weight and parameter slots per kind
    CENTER,
    DELTA,
    POINT,
    RADIUS,
    RUNNING,
    SPEC_SIZE,
    STATE,
    STATE_WEIGHT_SLOTS,
    TERMINAL,
    VELOCITY,
    W_BARRIER,
    W_EFFORT,
    W_POINT,
    W_STATE,
    W_TWIST,
    W_VELOCITY,
)

__all__ = [  # the toolchain, the layout, and the kernels below
    "HAVE_NUMBA", "jitable", "inline_jitable", "njit", "prange", "uncompiled",
    "CENTER", "DELTA", "POINT", "RADIUS", "RUNNING", "SPEC_SIZE", "STATE", "STATE_WEIGHT_SLOTS",
    "TERMINAL", "VELOCITY", "W_BARRIER", "W_EFFORT", "W_POINT", "W_STATE", "W_TWIST",
    "W_VELOCITY", "CONTROL_DIM", "DIVERGENCE_LIMIT", "STATE_DIM",
    "step", "within_limit", "acceleration", "accel_jacobian", "accel_hessian", "trig",
    "accel_from_trig", "accel_jacobian_from", "accel_hessian_from", "gripper", "cost",
    "effort", "effort_hessian", "trajectory_cost",
    "step_one", "gripper_one", "cost_value", "stage_cost", "guarded_step", "OK",
    "ACTION_NONFINITE", "ACTION_BOUND", "DIVERGED", "zero_control_cost",
    "step_jacobians", "rollout", "mass_matrix", "bias_forces", "gripper_position",
    "gripper_velocity", "joint_positions", "energy", "cost_derivatives", "effort_derivatives",
]

STATE_DIM, CONTROL_DIM = dynamics.STATE_DIM, dynamics.CONTROL_DIM
DIVERGENCE_LIMIT = dynamics.DIVERGENCE_LIMIT

# ---------------------------------------------------------------- kernels (compiled code)
step = dynamics._step_kernel
"""``step(x, u, k, dt, out) -> out``: the Euler step (3.4) (``out`` may not alias ``x``)."""
within_limit = dynamics._within_limit
"""``within_limit(x, limit) -> bool``: every entry of one state finite and ``<= limit``."""
acceleration = dynamics._accel_kernel
"""``acceleration(x, k) -> (a0, a1, a2, M^-1 entries)``: ``ddtheta = M^-1 (tau - L)`` (2.4)."""
accel_jacobian = dynamics._accel_jacobian_kernel
"""``accel_jacobian(x, k, jac) -> (a0, a1, a2)``: ``d ddtheta / dx`` (3, 9) into ``jac``."""
accel_hessian = dynamics._accel_hessian_kernel
"""``accel_hessian(x, p, k, jac, out) -> out``: ``sum_r p_r d^2 ddtheta_r / dx^2`` (9, 9)."""
trig = dynamics._trig
"""``trig(x) -> cs``: the cosines and sines of one state's angles and of their differences;
with :func:`accel_from_trig`, :func:`accel_jacobian_from` and :func:`accel_hessian_from` the
three kernels above in parts that share them (the solver's backward pass)."""
accel_from_trig = dynamics._accel_from_trig
"""``accel_from_trig(x, k, cs) -> am``: :func:`acceleration` given ``cs = trig(x)``."""
accel_jacobian_from = dynamics._accel_jacobian_from
"""``accel_jacobian_from(x, k, cs, am, jac) -> (a0, a1, a2)``: :func:`accel_jacobian`."""
accel_hessian_from = dynamics._accel_hessian_from
"""``accel_hessian_from(x, p, k, jac, cs, am, out) -> out``: :func:`accel_hessian`."""
gripper = dynamics._gripper_kernel
"""``gripper(x, k) -> (e_x, e_y)``: the gripper ``e^3`` (2.1)."""
cost = costs._cost_kernel
"""``cost(x, spec, scale, k, order, gn, g, H) -> value``: state part of a cost vector, its
gradient and Hessian (exact, or Gauss-Newton with ``gn``) added into ``g``, ``H``."""
effort = costs._effort_kernel
"""``effort(u, spec, scale, order, g) -> value``: ``w2 |u|^2`` times ``scale``, ``l_u`` added
into ``g``."""
effort_hessian = costs._effort_hessian
"""``effort_hessian(spec, scale)``: ``l_uu = 2 w2 scale I`` (this scalar times ``I``)."""
trajectory_cost = costs._trajectory_cost_kernel
"""``trajectory_cost(X, U, run_spec, term_spec, k, dt) -> J`` (3.5) of one trajectory."""

# ---------------------------------------------------------------- compiled entry points
step_one = dynamics._step_nb
"""Compiled :func:`step` for one state (the kernel itself without numba)."""
gripper_one = dynamics._gripper_nb
"""Compiled :func:`gripper` for one state."""
cost_value = costs._cost_value_nb
"""``cost_value(x, spec, k)``: compiled state part of a cost vector at one state."""
stage_cost = costs._stage_cost_nb
"""``stage_cost(x, u, spec, k) -> (state part, w2 |u|^2)`` at one step, before ``dt``."""

# status codes of guarded_step
OK, ACTION_NONFINITE, ACTION_BOUND, DIVERGED = 0, 1, 2, 3


@njit
def guarded_step(x, u, k, dt, bound, limit, out):
    """The environment's step: checks the action (finite, ``|u_i| <= bound``) before the Euler
    step (3.4) into ``out`` and the new state (:func:`within_limit` ``limit``) after it.

    Returns :data:`OK`, :data:`ACTION_NONFINITE`, :data:`ACTION_BOUND` (``out`` unwritten,
    for the first bad entry) or :data:`DIVERGED`. Compiled; the same code without numba."""
    for i in range(3):
        v = u[i]
        if not math.isfinite(v):
            return ACTION_NONFINITE
        if abs(v) > bound:
            return ACTION_BOUND
    step(x, u, k, dt, out)
    return OK if within_limit(out, limit) else DIVERGED


@njit
def zero_control_cost(x0, run_spec, term_spec, k, dt, n_steps, limit):
    """``J`` (3.5) of doing nothing: the rollout of ``u = 0`` from ``x0`` for ``n_steps`` Euler
    steps (3.4), costed by the task's running and terminal cost vectors.

    The environment adds it to the penalty of a diverging episode, so that diverging always
    costs more than doing nothing (docs/tasks.md#divergence). Returns ``inf`` where the
    rollout leaves ``|x_i| <= limit``. Compiled; the same code without numba."""
    x = x0.copy()
    nxt = np.empty(9)
    u = np.zeros(3)
    g = np.empty(9)
    H = np.empty((9, 9))
    running = 0.0
    for _ in range(n_steps):
        running += cost(x, run_spec, 1.0, k, 0, False, g, H)
        step(x, u, k, dt, nxt)
        if not within_limit(nxt, limit):
            return math.inf
        x, nxt = nxt, x
    return cost(x, term_spec, 1.0, k, 0, False, g, H) + running * dt


def inline_jitable(fn):
    """:func:`jitable`, and inlined into its compiled callers (numba IR; for small helpers
    with many array arguments). The function itself without numba."""
    if not HAVE_NUMBA:
        return fn
    import numba.extending

    return numba.extending.register_jitable(inline="always")(fn)


def uncompiled(fn):
    """The Python function of a compiled entry point (itself without numba): the same code run
    by the interpreter (``ILQRConfig(backend="numpy")``)."""
    return getattr(fn, "py_func", fn)


# ---------------------------------------------------------------- batched numpy model
step_jacobians = dynamics.step_jacobians  # f_x (..., 9, 9), f_u (..., 9, 3) of (3.4)
rollout = dynamics.rollout  # x^1..x^{N+1} (3.4)
mass_matrix = dynamics.mass_matrix  # M(theta) (2.4)
bias_forces = dynamics.bias_forces  # L(theta, dtheta) (2.4)
gripper_position = dynamics.gripper_position  # e^3 (2.1)
gripper_velocity = dynamics.gripper_velocity  # de^3/dt
joint_positions = dynamics.joint_positions  # [0, e^1, e^2, e^3] (2.1)
energy = dynamics.energy  # K + P (2.2)
cost_derivatives = costs.cost_derivatives  # state part of a cost vector, (value, grad, Hess)
effort_derivatives = costs.effort_derivatives  # control part, (value, l_u, l_uu)
