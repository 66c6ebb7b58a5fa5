r"""The expert as a labeller of any state: re-solve the remaining horizon (docs/imitation.md).

DAgger and DART need the expert's action at states the expert never visited. Two labels are
cheap and wrong far from the plan, as issue 9's probe measured: the plan's own control
``u*_k`` and its linear feedback law ``u*_k + K_k (x - x*_k)`` (4.8), whose labels grow without
bound with ``|x - x*_k|``. :class:`Labeller` instead solves the optimal control problem (3.5)
of the *remaining* horizon from the visited state (the principle of optimality: the optimal
action at ``(x, k)`` is the first control of the optimal plan of steps ``k..N`` from ``x``):

1. warm start: the closed-loop continuation of the current plan from ``x``, i.e. the forward
   pass ``u^j = u*_j + K_j (x^j - x*_j)`` from ``x`` (what following the old feedback law would
   do; :func:`arm_env.baselines.forward.forward_pass`), or, where that diverges, the plan's
   remaining controls open loop;
2. iLQR (docs/expert.md, DDP's term, ``"expected"`` stop) from it on the task with
   ``x_start = x`` and horizon ``(N - k) dt``, at most ``max_iter`` iterations; since iLQR only
   accepts decreasing steps, the new plan is never worse than the old feedback law;
3. the label is the new plan's first control; the new plan becomes the current one, so the
   next label (the next visited state) warm-starts from it: a chain of re-solves along any
   trajectory, each a few ms with the compiled solver.

**Refused states.** A state is refused (no label, ``ok=False``) when the warm start and the
plan's open-loop controls both diverge, the solver raises, the label is not finite, or the
optimal cost of the remaining horizon exceeds ``refuse_factor`` times the instance's
``J*``: the arm is then beyond recovery and its label would teach nothing useful. A label
beyond the action bound is clipped to it (counted in :attr:`Labeller.clipped`).

The first plan (step 0) is the expert's (:func:`arm_env.baselines.expert.solve_expert`, the
wide multi-start search), so the labels follow the same local minimum as ``J*``.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from arm_env.baselines.forward import forward_pass
from arm_env.baselines.ilqr import ILQRConfig, ILQRSolution, solve
from arm_env.params import ArmParams
from arm_env.tasks import Task

DEFAULT_MAX_ITER = 50
"""iLQR iterations per re-solve (a warm-started re-solve converges in 5-45, measured)."""
DEFAULT_REFUSE_FACTOR = 100.0
"""Refuse states whose remaining optimal cost exceeds this many times ``J*``."""


@dataclasses.dataclass
class Label:
    """The expert's answer at one state: ``action`` (3,) [N·m/s], the feedback ``gain``
    ``K`` (3, 9) of the re-solved plan at that state, the remaining optimal cost ``cost``, and
    ``ok`` (False: refused, ``action`` is then zeros and must not be used)."""

    action: np.ndarray
    gain: np.ndarray
    cost: float
    ok: bool
    clipped: bool = False


class Labeller:
    """Exact expert labels at visited states of one task instance (see the module docstring).

    Args:
        task, params: the instance and its parameters (``dt``, full horizon ``N``).
        plan: the expert's plan of the whole horizon (``solve_expert``).
        bound: clip labels to ``[-bound, bound]`` [N·m/s] (``None``: no clip).
        max_iter: iLQR iterations per re-solve.
        refuse_factor: refuse states whose remaining optimal cost exceeds this times ``J*``.

    Call :meth:`reset` at the start of every episode, then :meth:`label` at steps
    ``0, 1, ...`` in order (each call re-plans from the given state and keeps that plan).
    """

    def __init__(self, task: Task, params: ArmParams, plan: ILQRSolution,
                 bound: float | None = None, max_iter: int = DEFAULT_MAX_ITER,
                 refuse_factor: float = DEFAULT_REFUSE_FACTOR) -> None:
        if not isinstance(max_iter, int) or isinstance(max_iter, bool) or max_iter < 1:
            raise ValueError(f"max_iter must be an integer >= 1, got {max_iter!r}")
        if not (isinstance(refuse_factor, (int, float)) and math.isfinite(refuse_factor)
                and refuse_factor > 1):
            raise ValueError(f"refuse_factor must be a finite number > 1, got "
                             f"{refuse_factor!r}")
        if bound is not None and not (math.isfinite(bound) and bound > 0):
            raise ValueError(f"bound must be a finite number > 0 or None, got {bound!r}")
        self.task, self.params, self.expert = task, params, plan
        self.bound, self.refuse_factor = bound, float(refuse_factor)
        self.config = ILQRConfig(max_iter=max_iter, parallel=False)
        self.n_steps = params.n_steps
        self.solves = 0
        self.refused = 0
        self.clipped = 0
        self.reset()

    def reset(self) -> None:
        """Start a new episode: the current plan is the expert's, from step 0."""
        self._offset = 0
        self._controls = self.expert.controls
        self._states = self.expert.states
        self._gains = self.expert.gains

    def _refuse(self) -> Label:
        self.refused += 1
        return Label(np.zeros(3), np.zeros((3, 9)), math.inf, False)

    def label(self, x: np.ndarray, k: int) -> Label:
        """The expert's action at state ``x`` (9,) at step ``k`` (``0 <= k < N``)."""
        if not 0 <= k < self.n_steps:
            raise ValueError(f"step k must be in [0, {self.n_steps}), got {k}")
        x = np.asarray(x, dtype=np.float64)
        if x.shape != (9,) or not np.all(np.isfinite(x)):
            return self._refuse()
        j = k - self._offset
        if j < 0 or j >= len(self._controls):
            self.reset()
            j = k
        rem = self.n_steps - k
        X, init, ok = forward_pass(
            x[None], self._states[None, j:j + rem + 1], self._controls[None, j:j + rem],
            self._gains[None, j:j + rem], np.zeros((1, rem, 3)), np.zeros(1),
            self.params.constants, self.params.dt, parallel=False)
        init = init[0] if ok[0] else self._controls[j:j + rem].copy()
        try:
            task = self.task.replace(x_start=tuple(float(v) for v in x))
            params = self.params.replace(horizon=rem * self.params.dt)
            sol = solve(task, params, init, self.config, start="relabel")
        except (ValueError, FloatingPointError):
            return self._refuse()
        self.solves += 1
        u = np.asarray(sol.controls[0], dtype=np.float64)
        if not (np.all(np.isfinite(u)) and math.isfinite(sol.cost)) or \
                sol.cost > self.refuse_factor * self.expert.cost:
            return self._refuse()
        self._offset, self._controls = k, sol.controls
        self._states, self._gains = sol.states, sol.gains
        clipped = False
        if self.bound is not None and np.abs(u).max() > self.bound:
            u = np.clip(u, -self.bound, self.bound)
            clipped = True
            self.clipped += 1
        return Label(u, np.asarray(sol.gains[0]), float(sol.cost), True, clipped)


def best_rest_plan(task: Task, params: ArmParams, x: np.ndarray, k: int,
                   starts: list[np.ndarray], max_iter: int = 200) -> ILQRSolution | None:
    """The optimal plan of the remaining horizon ``N - k`` from state ``x``: the lowest-cost of
    iLQR solves (DDP's term, at most ``max_iter`` iterations) from each warm start in
    ``starts`` (``(N - k, 3)`` controls each); ``None`` where every start diverges or fails.

    Used where the chained :class:`Labeller` may lose its way, far from the expert's plan
    late in the horizon: give it the learner's own remaining actions (its continuation then
    costs at most what the learner's does) and the previous state's plan, shifted
    (docs/imitation.md#the-end-of-the-horizon-2026-12-21)."""
    if not 0 <= k < params.n_steps:
        raise ValueError(f"step k must be in [0, {params.n_steps}), got {k}")
    rem = params.n_steps - k
    sub = task.replace(x_start=tuple(float(v) for v in x))
    sub_params = params.replace(horizon=rem * params.dt)
    config = ILQRConfig(max_iter=max_iter, parallel=False)
    best = None
    for init in starts:
        init = np.array(init, dtype=np.float64)
        if init.shape != (rem, 3):
            raise ValueError(f"a warm start must have shape ({rem}, 3), got {init.shape}")
        try:
            sol = solve(sub, sub_params, init, config, start="rest")
        except (ValueError, FloatingPointError):
            continue
        if math.isfinite(sol.cost) and (best is None or sol.cost < best.cost):
            best = sol
    return best
