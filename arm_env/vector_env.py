r"""Native batched ``ArmHoldingRod-v0``: ``n`` arms stepped together (like ``CartPoleVectorEnv``).

``gym.make_vec("ArmHoldingRod-v0", num_envs=n, vectorization_mode="vector_entry_point")``.
Each sub-environment behaves exactly as :class:`arm_env.env.ArmHoldingRodEnv` (same kwargs,
same rewards (3.5) and infos, its own random generator seeded ``seed + i`` as
``SyncVectorEnv`` does), so it matches ``n`` single environments step for step. The Euler
step (3.4) runs in one numba kernel over the batch (optionally ``prange``) when numba is
available, in batched numpy otherwise. Costs come from the :class:`arm_env.tasks.Task`
methods evaluated on the ``(n, 9)`` batch: sub-environments whose tasks share a structure and
weights are evaluated in one call, with the tasks' parameters (targets, obstacles) stacked so
they broadcast.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from arm_env import dynamics
from arm_env.arrays import as_float_array
from arm_env.costs import CostTerm
from arm_env.env import (
    CONTROL_DIM,
    STATE_DIM,
    EnvConfig,
    compiled_step_kernel,
    gripper_xy,
)
from arm_env.tasks import Task
from arm_env.validation import check_bool, check_real, real_array

MAX_NUM_ENVS = 1_000_000

_KERNELS: dict[str, Any] = {}


# ---------------------------------------------------------------------------- kernels
def _batch_step_factory(step_kernel: Any, parallel: bool) -> Any:
    import numba

    gripper_kernel = dynamics._gripper_kernel

    @numba.njit(parallel=parallel)
    def batch_step(X, U, k, dt, bound, limit, check, out, diverged, gripper):
        # pragma: no cover - compiled
        n = X.shape[0]
        if check:
            for i in range(n):
                for j in range(3):
                    if not abs(U[i, j]) <= bound:  # also catches NaN
                        return i
        for i in numba.prange(n):
            step_kernel(X[i], U[i], k, dt, out[i])
            bad = False
            for j in range(9):
                if not abs(out[i, j]) <= limit:
                    bad = True
            diverged[i] = bad
            # gripper e^3 (2.1) of the new state: the kernel of dynamics.gripper_position
            gx, gy = gripper_kernel(out[i], k)
            gripper[i, 0] = gx
            gripper[i, 1] = gy
        return -1

    return batch_step


def batch_step_kernel(parallel: bool = False) -> Any:
    """Compiled Euler step (3.4) over a batch, or ``None`` without numba.

    ``(X, U, k, dt, bound, limit, check, out, diverged, gripper) -> int``: with ``check``, the
    index of the first row whose action is not finite or exceeds ``bound`` (nothing stepped),
    else ``-1``; ``out`` gets the new states, ``diverged`` whether a new state is non-finite
    or exceeds ``limit``, ``gripper`` the new gripper positions.
    """
    step = compiled_step_kernel()
    if step is None:
        return None
    key = f"batch{int(parallel)}"
    if key not in _KERNELS:
        _KERNELS[key] = _batch_step_factory(step, parallel)
    return _KERNELS[key]


def _batch_step_numpy(X: np.ndarray, U: np.ndarray, k: np.ndarray, dt: float, bound: float,
                      limit: float, check: bool, out: np.ndarray, diverged: np.ndarray,
                      gripper: np.ndarray, params: Any) -> int:
    """Batched-numpy twin of the compiled kernel (same kernel code, same checks)."""
    if check:
        bad = np.flatnonzero(~(np.abs(U) <= bound).all(-1))
        if bad.size:
            return int(bad[0])
    with np.errstate(all="ignore"):
        dynamics._step_kernel(X, U, k, dt, out)
        diverged[:] = ~(np.abs(out) <= limit).all(-1)
        gripper[:] = dynamics.gripper_position(params, out)
    return -1


# ---------------------------------------------------------------------------- stacked tasks
def _same(values: list[Any]) -> bool:
    first = values[0]
    try:
        return all(bool(np.all(np.asarray(v) == np.asarray(first))) and
                   np.shape(v) == np.shape(first) for v in values[1:])
    except (TypeError, ValueError):
        return False


def _structure(term: Any) -> Any:
    """Hashable description of a cost term's type tree (its parameters left out)."""
    if term is None:
        return None
    if isinstance(term, tuple):
        return tuple(_structure(t) for t in term)
    if dataclasses.is_dataclass(term):
        return (type(term).__name__,) + tuple(
            _structure(getattr(term, f.name)) for f in dataclasses.fields(term)
            if isinstance(getattr(term, f.name), (CostTerm, tuple))
            and (not isinstance(getattr(term, f.name), tuple)
                 or all(isinstance(t, CostTerm) for t in getattr(term, f.name))))
    return type(term).__name__


def _stack_terms(terms: list[Any]) -> Any:
    """One cost term whose differing parameters are stacked along a leading batch axis.

    The cost code broadcasts (``x - target`` with ``x`` of shape ``(m, 9)`` and ``target`` of
    shape ``(m, 9)``), so the stacked term evaluates each row with its own parameters.
    """
    first = terms[0]
    if first is None:
        return None
    if isinstance(first, tuple):
        return tuple(_stack_terms([t[i] for t in terms]) for i in range(len(first)))
    changes = {}
    for f in dataclasses.fields(first):
        values = [getattr(t, f.name) for t in terms]
        if isinstance(values[0], CostTerm) or (
                isinstance(values[0], tuple) and values[0]
                and all(isinstance(v, CostTerm) for v in values[0])):
            changes[f.name] = _stack_terms(values)
        elif not _same(values):
            changes[f.name] = np.asarray(values, dtype=np.float64)
    return dataclasses.replace(first, **changes) if changes else first


def _group_key(task: Task) -> tuple:
    return (task.w1, task.w2, task.w_final, task.w_twist, _structure(task.terminal),
            _structure(task.running))


class _CostGroups:
    """Sub-environments grouped by task structure and weights, each with a stacked task."""

    def __init__(self, tasks: Sequence[Task]) -> None:
        groups: dict[tuple, list[int]] = {}
        for i, t in enumerate(tasks):
            groups.setdefault(_group_key(t), []).append(i)
        self.groups: list[tuple[np.ndarray | None, Task]] = []
        n = len(tasks)
        for idx in groups.values():
            members = [tasks[i] for i in idx]
            if all(m is members[0] for m in members):
                stacked = members[0]
            else:
                stacked = dataclasses.replace(
                    members[0], terminal=_stack_terms([m.terminal for m in members]),
                    running=_stack_terms([m.running for m in members]))
            self.groups.append((None if len(idx) == n else np.asarray(idx), stacked))
        self.single_task = self.groups[0][1] if len(self.groups) == 1 else None

    def running_and_effort(self, params: Any, X: np.ndarray, U: np.ndarray) -> tuple:
        if self.single_task is not None:
            t = self.single_task
            return t.running_cost(params, X), t.effort_cost(U)
        run, eff = np.empty(len(X)), np.empty(len(X))
        for idx, t in self.groups:
            run[idx] = t.running_cost(params, X[idx])
            eff[idx] = t.effort_cost(U[idx])
        return run, eff

    def terminal(self, params: Any, X: np.ndarray) -> np.ndarray:
        if self.single_task is not None:
            return self.single_task.terminal_cost(params, X)
        out = np.empty(len(X))
        for idx, t in self.groups:
            out[idx] = t.terminal_cost(params, X[idx])
        return out


# ---------------------------------------------------------------------------- vector env
class ArmHoldingRodVectorEnv(VectorEnv):
    """``num_envs`` copies of :class:`arm_env.env.ArmHoldingRodEnv`, stepped as one batch.

    Args:
        num_envs: number of sub-environments.
        autoreset_mode: ``AutoresetMode.NEXT_STEP`` (default, Gymnasium 1.x), ``SAME_STEP``
            (``info["final_obs"]``, ``info["final_info"]``) or ``DISABLED`` (reset finished
            sub-environments with ``reset(options={"reset_mask": mask})``).
        parallel: use numba's ``prange`` threads over the batch (default False: on a busy
            2-core machine the threads' barrier cost ~10 ms per step, 100x slower than serial).
        **kwargs: as :class:`arm_env.env.ArmHoldingRodEnv` (``task``, ``preset``,
            ``random_task``, task options, arm parameters, ``observation``,
            ``action_bound``, ...). With ``random_task=True`` each sub-environment draws its
            own task per episode.

    ``reset(seed=s)`` seeds sub-environment ``i`` with ``s + i``. ``reset(options=...)``
    takes the single environment's options for every reset sub-environment; ``"task"`` may
    also be a sequence of ``num_envs`` tasks and ``"x_start"`` an ``(num_envs, 9)`` array;
    ``"reset_mask"`` resets only some sub-environments. Infos are Gymnasium's vector infos:
    each key of the single environment's info as an array, with its ``_key`` mask.
    Actions are validated like the single environment's (``ValueError``), for the
    sub-environments that step.
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"],
                                "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, *, render_mode: str | None = None,
                 autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
                 parallel: bool = False, **kwargs: Any) -> None:
        self.num_envs = check_real(num_envs, "num_envs", 1, MAX_NUM_ENVS, integer=True)
        parallel = check_bool(parallel, "parallel")
        self._cfg = EnvConfig.from_kwargs(**kwargs)
        cfg = self._cfg
        self.params = cfg.params
        self.observation_mode = cfg.observation
        self.action_bound = cfg.action_bound
        self.divergence_limit = cfg.divergence_limit
        self.divergence_penalty = cfg.divergence_penalty
        try:
            self.autoreset_mode = AutoresetMode(autoreset_mode)
        except ValueError as exc:
            raise ValueError(f"unknown autoreset_mode {autoreset_mode!r}; choose one of "
                             f"{[m.value for m in AutoresetMode]}") from exc
        self.metadata = {**type(self).metadata, "autoreset_mode": self.autoreset_mode,
                         "render_fps": int(round(1.0 / self.params.dt))}
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be 'rgb_array' or None, got {render_mode!r}")
        self.render_mode = render_mode
        self.single_observation_space = cfg.observation_space()
        self.single_action_space = cfg.action_space()
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._parallel = bool(parallel)
        n = self.num_envs
        self._n = self.params.n_steps
        self._X = np.zeros((n, STATE_DIM))
        self._out = np.empty((n, STATE_DIM))
        self._diverged = np.zeros(n, dtype=np.bool_)
        self._k = np.zeros(n, dtype=np.int64)
        self._done = np.ones(n, dtype=np.bool_)  # needs reset
        self._needs_reset = True  # before the first reset, and after a reset that raised
        self._rngs: list[np.random.Generator] = []
        self.tasks: list[Task] = []
        self._goals = np.zeros((n, 7))
        self._targets = np.zeros((n, 2))
        self._success_radius = np.zeros(n)
        self._groups: _CostGroups | None = None
        self._renderers: list[Any] | None = None

    # ------------------------------------------------------------------ helpers
    def _set_task(self, i: int, task: Task) -> None:
        self.tasks[i] = task
        self._X[i] = task.x_start
        self._k[i] = 0
        self._goals[i] = task.goal()
        self._targets[i] = task.target_point
        self._success_radius[i] = task.success_radius
        if self._renderers is not None:
            self._renderers[i].reset()

    def _reset_envs(self, idx: np.ndarray, options: dict[str, Any] | None) -> None:
        opts = dict(options or {})
        tasks = opts.pop("task", None)
        x_start = opts.pop("x_start", None)
        per_task = tasks is not None and not isinstance(tasks, (str, Task))
        if per_task and len(tasks) != self.num_envs:
            raise ValueError(f"options['task'] must be one task or {self.num_envs}, "
                             f"got {len(tasks)}")
        xs = None if x_start is None else real_array(x_start, "options['x_start']")
        if xs is not None and xs.shape not in ((STATE_DIM,), (self.num_envs, STATE_DIM)):
            raise ValueError(f"options['x_start'] must have shape (9,) or "
                             f"({self.num_envs}, 9), got {xs.shape}")
        new = []  # all tasks first: a bad option changes no sub-environment
        for i in idx:
            o = dict(opts)
            if tasks is not None:
                o["task"] = tasks[i] if per_task else tasks
            if xs is not None:
                o["x_start"] = xs if xs.ndim == 1 else xs[i]
            new.append(self._cfg.episode_task(self._rngs[i], o or None))
        for i, task in zip(idx, new):
            self._set_task(i, task)
        self._done[idx] = False
        self._groups = _CostGroups(self.tasks)

    def _observations(self) -> np.ndarray:
        if self.observation_mode == "state":
            return self._X.copy()
        phase = (self._k / self._n)[:, None]
        return np.concatenate((self._X, phase, self._goals), axis=1)

    def _infos(self, running: np.ndarray, effort: np.ndarray, terminal: np.ndarray,
               final: np.ndarray, diverged: np.ndarray, mask: np.ndarray | None = None,
               gripper: np.ndarray | None = None) -> dict[str, Any]:
        if gripper is None:
            gripper = dynamics.gripper_position(self.params, self._X)
        dx = gripper[:, 0] - self._targets[:, 0]
        dy = gripper[:, 1] - self._targets[:, 1]
        distance = np.sqrt(dx * dx + dy * dy)
        info = {
            "cost_running": running,
            "cost_effort": effort,
            "cost_terminal": terminal,
            "gripper": gripper,
            "distance": distance,
            "is_success": final & (distance < self._success_radius),
            "step": self._k.copy(),
            "time": self._k * self.params.dt,
            "diverged": diverged,
        }
        m = np.ones(self.num_envs, dtype=np.bool_) if mask is None else mask
        for key in list(info):
            info[f"_{key}"] = m.copy()
        return info

    # ------------------------------------------------------------------ API
    def reset(self, *, seed: int | Sequence[int] | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset all sub-environments (or those of ``options["reset_mask"]``).

        A reset that raises (a bad seed or option) changes no sub-environment's task and
        leaves the vector env needing a reset: ``step`` raises ``RuntimeError`` until a reset
        succeeds."""
        self._needs_reset = True
        n = self.num_envs
        # the base class seeds self.np_random with an int only; per-env seeds are handled here
        super().reset(seed=seed if seed is None or isinstance(seed, (int, np.integer))
                      else int(np.random.SeedSequence(list(seed)).generate_state(1)[0]))
        if seed is None:
            seeds: list[int | None] = [None] * n
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(n)]
        else:
            seeds = list(seed)
            if len(seeds) != n:
                raise ValueError(f"seed must be an int or {n} seeds, got {len(seeds)}")
        if not self._rngs:
            self._rngs = [seeding.np_random(s)[0] for s in seeds]
            self.tasks = [None] * n  # type: ignore[list-item]
        else:
            for i, s in enumerate(seeds):
                if s is not None:
                    self._rngs[i] = seeding.np_random(s)[0]
        opts = dict(options or {})
        mask = opts.pop("reset_mask", None)
        if mask is None:
            mask = np.ones(n, dtype=np.bool_)
        else:
            mask = np.asarray(mask)
            if mask.shape != (n,) or mask.dtype != np.bool_ or not mask.any():
                raise ValueError(f"options['reset_mask'] must be a bool array of shape ({n},) "
                                 f"with at least one True")
        if self.render_mode is not None and self._renderers is None:
            from arm_env.rendering import ArmRenderer

            self._renderers = [ArmRenderer(self.params, self.render_mode) for _ in range(n)]
        if any(t is None for t in self.tasks) and not mask.all():
            raise ValueError("the first reset must reset all sub-environments")
        idx = np.flatnonzero(mask)
        self._reset_envs(idx, opts)
        zeros = np.zeros(n)
        false = np.zeros(n, dtype=np.bool_)
        info = self._infos(zeros, zeros.copy(), zeros.copy(), false, false.copy(),
                           None if mask.all() else mask)
        self._needs_reset = False
        self._record_trails()
        return self._observations(), info

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                  np.ndarray, dict[str, Any]]:
        """Step every sub-environment (autoreset the finished ones, as ``autoreset_mode`` says)."""
        if not self._rngs or self._needs_reset:
            raise RuntimeError("call reset() before step() (the vector env has not been reset, "
                               "or its last reset raised)")
        n, params, dt = self.num_envs, self.params, self.params.dt
        U = actions if (type(actions) is np.ndarray and actions.dtype == np.float64) else \
            self._as_actions(actions)
        if U.shape != (n, CONTROL_DIM):
            U = self._as_actions(actions)
        autoreset = self._done.copy() if self.autoreset_mode == AutoresetMode.NEXT_STEP else None
        if self.autoreset_mode == AutoresetMode.DISABLED and self._done.any():
            raise RuntimeError(f"sub-environments {np.flatnonzero(self._done).tolist()} have "
                               f"ended; reset them with reset(options={{'reset_mask': mask}})")
        stepping = ~autoreset if autoreset is not None and autoreset.any() else None
        X, out, div, grip = self._X, self._out, self._diverged, np.empty((n, 2))
        kernel = batch_step_kernel(self._parallel)
        args = (X, U, params.constants, dt, self.action_bound, self.divergence_limit)
        for check in (True, False):
            if kernel is not None:
                bad = kernel(*args, check, out, div, grip)
            else:
                bad = _batch_step_numpy(*args, check, out, div, grip, params)
            if bad < 0:
                break
            self._check_actions(U, stepping)  # raises unless only resetting rows are bad
        assert self._groups is not None
        running, effort = self._groups.running_and_effort(params, X, U)
        running = running * dt
        effort = effort * dt
        diverged = div.copy()
        if stepping is not None:
            diverged &= stepping
        self._k += 1
        final = self._k >= self._n
        terminal = np.zeros(n)
        any_div = diverged.any()
        if any_div:
            terminal[diverged] = self._groups.terminal(params, X)[diverged] + \
                self.divergence_penalty
            keep = ~diverged
            X[keep] = out[keep]
            grip[diverged] = dynamics.gripper_position(params, X[diverged])
        else:
            X[:] = out
        final &= ~diverged
        if final.any():
            terminal[final] = self._groups.terminal(params, X)[final]
        terminated = final | diverged
        rewards = -(running + effort + terminal)
        if stepping is not None:
            # next-step autoreset: these sub-environments start a new episode instead
            self._reset_envs(np.flatnonzero(autoreset), None)
            grip[autoreset] = dynamics.gripper_position(params, X[autoreset])
            rewards[autoreset] = 0.0
            terminated[autoreset] = False
            running[autoreset] = effort[autoreset] = terminal[autoreset] = 0.0
            diverged[autoreset] = False
            final[autoreset] = False
        infos = self._infos(running, effort, terminal, final, diverged, gripper=grip)
        truncated = np.zeros(n, dtype=np.bool_)
        self._done = terminated.copy()
        if self.autoreset_mode == AutoresetMode.SAME_STEP and terminated.any():
            done = np.flatnonzero(terminated)
            obs_final = self._observations()
            final_obs = np.full(n, None, dtype=object)
            for i in done:
                final_obs[i] = obs_final[i]
            final_info = {k: (v.copy() if not k.startswith("_") else terminated.copy())
                          for k, v in infos.items()}
            self._reset_envs(done, None)
            reset_infos = self._infos(np.zeros(n), np.zeros(n), np.zeros(n),
                                      np.zeros(n, dtype=np.bool_), np.zeros(n, dtype=np.bool_))
            for key, val in infos.items():
                if not key.startswith("_"):
                    val[done] = reset_infos[key][done]
            infos["final_obs"], infos["_final_obs"] = final_obs, terminated.copy()
            infos["final_info"], infos["_final_info"] = final_info, terminated.copy()
            self._done[:] = False
        self._record_trails()
        return self._observations(), rewards, terminated, truncated, infos

    def render(self) -> tuple[np.ndarray, ...] | None:
        """``rgb_array``: one ``(H, W, 3)`` frame per sub-environment."""
        if self._renderers is None:
            return None
        return tuple(r.render(self._X[i], self.tasks[i]) for i, r in enumerate(self._renderers))

    def close_extras(self, **kwargs: Any) -> None:
        if self._renderers is not None:
            for r in self._renderers:
                r.close()

    # ------------------------------------------------------------------ validation
    def _as_actions(self, actions: Any) -> np.ndarray:
        return as_float_array(actions, (self.num_envs, CONTROL_DIM),
                              "actions (torque rates [N m/s])")

    def _check_actions(self, U: np.ndarray, stepping: np.ndarray | None) -> None:
        m = np.abs(U).max(axis=1)
        ok = m <= self.action_bound
        if stepping is not None:
            ok |= ~stepping
        if ok.all():
            return
        i = int(np.flatnonzero(~ok)[0])
        if not np.all(np.isfinite(U[i])):
            raise ValueError(f"actions must be finite (torque rates in N m/s); "
                             f"sub-environment {i} got {U[i].tolist()}")
        raise ValueError(f"action {U[i].tolist()} of sub-environment {i} out of bounds: each "
                         f"torque rate must satisfy |u_i| <= action_bound = "
                         f"{self.action_bound} N m/s")

    def _record_trails(self) -> None:
        if self._renderers is None:
            return
        for i, r in enumerate(self._renderers):
            r.record(gripper_xy(self.params, self._X[i]))
