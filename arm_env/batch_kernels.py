r"""One vector-env step over a batch, as one compiled call (thesis (2.1), (3.4), (3.5)).

:func:`step_rows` does, for every sub-environment ``i`` of the batch: the action check, the
Euler step (3.4) ``x^{k+1} = x^k + dt (A(x^k) + B u^k)``, the reward (3.5)
``-(l(x^k) + w2 |u^k|^2) dt`` (and at the horizon ``- w_final q_final(x^{N+1})``), the
divergence check (docs/tasks.md#the-environments-reward), and the numbers of the observation
and the infos: the gripper ``e^3`` (2.1) of the new state, its distance to the target,
success, step and time.
The costs are those of the tasks' cost vectors (:attr:`arm_env.tasks.Task.cost_spec`,
evaluated by the kernels of :mod:`arm_env.kernels`), stacked in a *task table*: one row per
sub-environment, laid out as

====================  =====================================================
``RUN0 ...``          the running cost vector, effort included (``SPEC_SIZE`` floats)
``TERM0 ...``         the terminal cost vector
``TARGET0, +1``       the gripper target ``e_final`` [m]
``RADIUS``            the success radius [m]
``GOAL0 ... +6``      the goal of goal observations (:meth:`arm_env.tasks.Task.goal`)
``START0 ... +8``     the start state ``x^1``
====================  =====================================================

built by :func:`task_row` when a sub-environment resets. The outputs go into arrays the
caller allocates per step: ``obs (n, d)``, ``real (N_REAL, n)`` (reward and the float infos),
``flags (N_FLAGS, n)`` (terminated, truncated, is_success, diverged), ``steps (n,)``,
``gripper (n, 2)`` and the info masks ``(9, n)``; ``scratch (10, 9)`` holds the cost kernels'
(unused) derivative buffers.

With numba the loops are compiled (:mod:`arm_env._jit`); without it, :func:`step_rows` and
:func:`fill_rows` are batched-numpy twins over the same kernels, giving the same numbers.
"""

from __future__ import annotations

import math

import numpy as np

from arm_env import kernels
from arm_env.kernels import HAVE_NUMBA, SPEC_SIZE, inline_jitable, jitable, njit, prange
from arm_env.tasks import GOAL_DIM, Task

# ------------------------------------------------------------------ task table
# compiled into the kernels, so defined here: a change of tasks.py (no kernel source,
# _jit.KERNEL_SOURCES) would not drop their cached machine code
GOAL_SIZE = 7
if GOAL_SIZE != GOAL_DIM:  # pragma: no cover
    raise ImportError(f"batch_kernels.GOAL_SIZE = {GOAL_SIZE} but tasks.GOAL_DIM = {GOAL_DIM}")
RUN0 = 0
TERM0 = RUN0 + SPEC_SIZE
TARGET0 = TERM0 + SPEC_SIZE
RADIUS = TARGET0 + 2
GOAL0 = RADIUS + 1
START0 = GOAL0 + GOAL_SIZE
ROW_SIZE = START0 + 9
COSTS, RUN, TERM = slice(RUN0, TARGET0), slice(RUN0, TERM0), slice(TERM0, TARGET0)
TARGET, GOAL, START = slice(TARGET0, TARGET0 + 2), slice(GOAL0, START0), slice(START0, ROW_SIZE)

# ------------------------------------------------------------------ outputs
REWARD, COST_RUNNING, COST_EFFORT, COST_TERMINAL, DISTANCE, TIME = range(6)
N_REAL = 6
TERMINATED, TRUNCATED, SUCCESS, DIVERGED = range(4)
N_FLAGS = 4


def task_row(task: Task) -> np.ndarray:
    """The task table's row of ``task`` (layout in the module docstring)."""
    row = np.empty(ROW_SIZE)
    row[COSTS] = task.cost_spec.ravel()  # running, then terminal
    row[TARGET] = task.target_point
    row[RADIUS] = task.success_radius
    row[GOAL] = task.goal()
    row[START] = task.x_start
    return row


# ------------------------------------------------------------------ compiled rows
@jitable
def _observe(o, x, count, n_steps, rw, goal_obs):
    """Observation row: the state, then (goal observations) the phase ``k / N`` and goal."""
    for j in range(9):
        o[j] = x[j]
    if goal_obs:
        o[9] = count / n_steps
        for j in range(GOAL_SIZE):
            o[10 + j] = rw[GOAL0 + j]


@inline_jitable
def _state_infos(i, x, count, rw, k, dt, obs, real, flags, steps, gripper, n_steps, goal_obs):
    """Gripper (2.1), distance, step, time and observation of row ``i`` at state ``x``."""
    gx, gy = kernels.gripper(x, k)
    dx, dy = gx - rw[TARGET0], gy - rw[TARGET0 + 1]
    distance = math.sqrt(dx * dx + dy * dy)
    gripper[i, 0] = gx
    gripper[i, 1] = gy
    real[DISTANCE, i] = distance
    real[TIME, i] = count * dt
    steps[i] = count
    _observe(obs[i], x, count, n_steps, rw, goal_obs)
    return distance


@jitable
def _constant_outputs(flags, masks):
    """Never truncated (docs/tasks.md#the-environments-reward); every info key valid."""
    for i in range(flags.shape[1]):
        flags[TRUNCATED, i] = False
    for j in range(masks.shape[0]):
        for i in range(masks.shape[1]):
            masks[j, i] = True


@jitable
def _first_bad_action(U, done, bound):
    """First row not in ``done`` with an action entry non-finite or above ``bound``, or -1."""
    for i in range(U.shape[0]):
        if done[i]:
            continue
        for j in range(3):
            if not abs(U[i, j]) <= bound:  # also catches NaN
                return i
    return -1


@inline_jitable
def _step_row(i, X, U, count, rows, k, dt, limit, penalty, n_steps, goal_obs, obs, real,
              flags, steps, gripper, g, H):
    """One sub-environment's step (3.4), reward (3.5) and infos; returns whether it ended."""
    x, u, rw = X[i], U[i], rows[i]
    a0, a1, a2 = kernels.acceleration(x, k)[:3]
    # the Euler step of kernels.step, with scalar stores
    n0, n1, n2 = x[0] + dt * x[3], x[1] + dt * x[4], x[2] + dt * x[5]
    n3, n4, n5 = x[3] + dt * a0, x[4] + dt * a1, x[5] + dt * a2
    n6, n7, n8 = x[6] + dt * u[0], x[7] + dt * u[1], x[8] + dt * u[2]
    ok = (abs(n0) <= limit) & (abs(n1) <= limit) & (abs(n2) <= limit) & \
        (abs(n3) <= limit) & (abs(n4) <= limit) & (abs(n5) <= limit) & \
        (abs(n6) <= limit) & (abs(n7) <= limit) & (abs(n8) <= limit)
    running = kernels.cost(x, rw[RUN0:RUN0 + SPEC_SIZE], 1.0, k, 0, False, g, H) * dt
    effort = kernels.effort(u, rw[RUN0:RUN0 + SPEC_SIZE], 1.0, 0, g) * dt
    c = count[i] + 1
    count[i] = c
    final = False
    terminal = 0.0
    if ok:
        x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8] = n0, n1, n2, n3, n4, n5, n6, \
            n7, n8
        if c >= n_steps:
            final = True
            terminal = kernels.cost(x, rw[TERM0:TERM0 + SPEC_SIZE], 1.0, k, 0, False, g, H)
    else:  # diverged: the state stays, the episode ends with the penalty (docs/tasks.md)
        terminal = kernels.cost(x, rw[TERM0:TERM0 + SPEC_SIZE], 1.0, k, 0, False, g, H) + \
            penalty
    distance = _state_infos(i, x, c, rw, k, dt, obs, real, flags, steps, gripper, n_steps,
                            goal_obs)
    real[REWARD, i] = -(running + effort + terminal)
    real[COST_RUNNING, i] = running
    real[COST_EFFORT, i] = effort
    real[COST_TERMINAL, i] = terminal
    ended = final or not ok
    flags[TERMINATED, i] = ended
    flags[SUCCESS, i] = final and distance < rw[RADIUS]
    flags[DIVERGED, i] = not ok
    return ended


# The serial kernels run without numba's reference counting (``_nrt=False``): they allocate
# nothing (the cost kernels' derivative buffers come in as ``scratch``), and the counting of
# the row views is most of a transition's time otherwise (~100 ns of ~150 ns with it).
@njit(_nrt=False)
def _step_serial(X, U, count, rows, done, k, dt, bound, limit, penalty, n_steps, goal_obs,
                 obs, real, flags, steps, gripper, masks, scratch):  # pragma: no cover
    """Step the rows not in ``done`` (the others are left for :func:`fill_rows` after their
    reset); ``X``, ``count`` (steps taken) and ``done`` are updated in place.

    Returns ``-(i + 1)`` for the first such row ``i`` whose action is not finite or exceeds
    ``bound`` (then nothing has changed), else the number of rows that ended."""
    bad = _first_bad_action(U, done, bound)
    if bad >= 0:
        return -(bad + 1)
    g, H = scratch[0], scratch[1:]  # unused at order 0
    ended = 0
    for i in range(X.shape[0]):
        if not done[i] and _step_row(i, X, U, count, rows, k, dt, limit, penalty, n_steps,
                                     goal_obs, obs, real, flags, steps, gripper, g, H):
            done[i] = True
            ended += 1
    _constant_outputs(flags, masks)
    return ended


@njit(parallel=True)
def _step_parallel(X, U, count, rows, done, k, dt, bound, limit, penalty, n_steps, goal_obs,
                   obs, real, flags, steps, gripper, masks, scratch):  # pragma: no cover
    bad = _first_bad_action(U, done, bound)
    if bad >= 0:
        return -(bad + 1)
    g, H = scratch[0], scratch[1:]  # never written at order 0: shared
    ended = 0
    for i in prange(X.shape[0]):
        if not done[i]:
            if _step_row(i, X, U, count, rows, k, dt, limit, penalty, n_steps, goal_obs,
                         obs, real, flags, steps, gripper, g, H):
                done[i] = True
                ended += 1
    _constant_outputs(flags, masks)
    return ended


@njit(_nrt=False)
def _fill_nb(idx, X, count, rows, k, dt, bound, limit, penalty, n_steps, goal_obs, obs, real,
             flags, steps, gripper, clear_step):  # pragma: no cover - compiled
    """Observation and infos of the rows ``idx`` at their state, with zero costs (a reset);
    with ``clear_step`` also reward 0 and not terminated (a next-step autoreset)."""
    for i in idx:
        _state_infos(i, X[i], count[i], rows[i], k, dt, obs, real, flags, steps, gripper,
                     n_steps, goal_obs)
        real[COST_RUNNING, i] = 0.0
        real[COST_EFFORT, i] = 0.0
        real[COST_TERMINAL, i] = 0.0
        flags[SUCCESS, i] = False
        flags[DIVERGED, i] = False
        if clear_step:
            real[REWARD, i] = 0.0
            flags[TERMINATED, i] = False
            flags[TRUNCATED, i] = False


# ------------------------------------------------------------------ batched numpy twins
def _step_numpy(X, U, count, rows, done, k, dt, bound, limit, penalty, n_steps, goal_obs,
                obs, real, flags, steps, gripper, masks, scratch=None):
    """Batched-numpy twin of the compiled step (same kernels, same checks, same outputs)."""
    ok = (np.abs(U) <= bound).all(-1) | done
    if not ok.all():
        return -(int(np.flatnonzero(~ok)[0]) + 1)
    masks[:] = True
    flags[TRUNCATED] = False
    idx = np.flatnonzero(~done)
    if idx.size == 0:
        return 0
    x, u, rw = X[idx], U[idx], rows[idx]
    zeros = np.zeros(idx.size)
    with np.errstate(over="ignore", invalid="ignore"):
        new = kernels.step(x, u, k, dt, np.empty_like(x))
        ok = (np.abs(new) <= limit).all(-1)
        running = (kernels.cost(x, rw[:, RUN], 1.0, k, 0, False, None, None) + zeros) * dt
        effort = kernels.effort(u, rw[:, RUN], 1.0, 0, None) * dt
        c = count[idx] + 1
        count[idx] = c
        final = ok & (c >= n_steps)
        xt = np.where(ok[:, None], new, x)
        terminal = zeros.copy()
        sel = final | ~ok
        if sel.any():
            terminal[sel] = kernels.cost(xt[sel], rw[sel, TERM], 1.0, k, 0, False, None,
                                         None) + zeros[sel]
        terminal[~ok] += penalty
    X[idx] = xt
    distance = _fill_numpy(idx, X, count, rows, k, dt, bound, limit, penalty, n_steps,
                           goal_obs, obs, real, flags, steps, gripper, False)
    real[REWARD, idx] = -(running + effort + terminal)
    real[COST_RUNNING, idx] = running
    real[COST_EFFORT, idx] = effort
    real[COST_TERMINAL, idx] = terminal
    ended = final | ~ok
    flags[TERMINATED, idx] = ended
    flags[SUCCESS, idx] = final & (distance < rw[:, RADIUS])
    flags[DIVERGED, idx] = ~ok
    done[idx] = ended
    return int(ended.sum())


def _fill_numpy(idx, X, count, rows, k, dt, bound, limit, penalty, n_steps, goal_obs, obs,
                real, flags, steps, gripper, clear_step):
    """Batched-numpy twin of the compiled fill (returns the distances)."""
    x, rw, c = X[idx], rows[idx], count[idx]
    gx, gy = kernels.gripper(x, k)
    dx, dy = gx - rw[:, TARGET0], gy - rw[:, TARGET0 + 1]
    distance = np.sqrt(dx * dx + dy * dy)
    gripper[idx, 0], gripper[idx, 1] = gx, gy
    real[DISTANCE, idx] = distance
    real[TIME, idx] = c * dt
    steps[idx] = c
    obs[idx, :9] = x
    if goal_obs:
        obs[idx, 9] = c / n_steps
        obs[idx, 10:] = rw[:, GOAL]
    for row in (COST_RUNNING, COST_EFFORT, COST_TERMINAL):
        real[row, idx] = 0.0
    flags[SUCCESS, idx] = False
    flags[DIVERGED, idx] = False
    if clear_step:
        real[REWARD, idx] = 0.0
        flags[TERMINATED, idx] = False
        flags[TRUNCATED, idx] = False
    return distance


if HAVE_NUMBA:
    step_rows, step_rows_parallel, fill_rows = _step_serial, _step_parallel, _fill_nb
else:  # pragma: no cover - exercised with ARM_ROD_NUMBA=0
    step_rows = step_rows_parallel = _step_numpy
    fill_rows = _fill_numpy
