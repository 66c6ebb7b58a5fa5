r"""Native batched ``ArmHoldingRod-v0``: ``n`` arms stepped together (like ``CartPoleVectorEnv``).

``gym.make_vec("ArmHoldingRod-v0", num_envs=n, vectorization_mode="vector_entry_point")``.
Each sub-environment behaves exactly as :class:`arm_env.env.ArmHoldingRodEnv` (same kwargs,
same rewards (3.5) and infos, its own random generator seeded ``seed + i`` as
``SyncVectorEnv`` does), so it matches ``n`` single environments step for step.

A step is one compiled call over the batch (:mod:`arm_env.batch_kernels`): for every
sub-environment the action check, the Euler step (3.4), the reward (3.5) from its task's cost
vectors, the divergence check and the numbers of the observation and the infos, written into
arrays allocated once per step. The tasks enter as a table with one row per sub-environment
(its task's cost vectors :attr:`arm_env.tasks.Task.cost_spec`, running with the effort and
terminal, side by side with the target, success radius, goal and start; ``cost_specs`` shows
them stacked), rewritten only where a sub-environment resets. Without numba the same step runs
in batched numpy over the same kernels.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import VectorEnv
from gymnasium.vector.utils import batch_space

try:
    from gymnasium.vector import AutoresetMode
except ImportError:  # gymnasium 1.0 (d3rlpy 2.8 pins it): AutoresetMode came in 1.1
    from enum import Enum

    class AutoresetMode(Enum):  # type: ignore[no-redef]
        """Gymnasium 1.1's modes (same values); this env implements all three itself. 1.0's
        own vector wrappers assume ``NEXT_STEP``, the default."""

        NEXT_STEP = "NextStep"
        SAME_STEP = "SameStep"
        DISABLED = "Disabled"

from arm_env import batch_kernels as bk
from arm_env.arrays import as_float_array
from arm_env.env import CONTROL_DIM, STATE_DIM, EnvConfig, gripper_xy
from arm_env.tasks import Task
from arm_env.validation import check_bool, check_real, real_array

MAX_NUM_ENVS = 1_000_000
INFO_KEYS = ("cost_running", "cost_effort", "cost_terminal", "gripper", "distance",
             "is_success", "step", "time", "diverged", "episode_cost")
"""The single environment's info keys (:class:`arm_env.env.ArmHoldingRodEnv`), in order."""


class ArmHoldingRodVectorEnv(VectorEnv):
    """``num_envs`` copies of :class:`arm_env.env.ArmHoldingRodEnv`, stepped as one batch.

    Args:
        num_envs: number of sub-environments.
        autoreset_mode: ``AutoresetMode.NEXT_STEP`` (default, Gymnasium 1.x), ``SAME_STEP``
            (``info["final_obs"]``, ``info["final_info"]``) or ``DISABLED`` (reset finished
            sub-environments with ``reset(options={"reset_mask": mask})``).
        parallel: use numba's ``prange`` threads over the batch (default False: on a busy
            2-core machine the threads' barrier cost ~10 ms per step, 100x slower than serial).
        max_episode_steps: what ``gym.make_vec`` passes from the spec (the RL-ready ids set
            it to ``N``): accepted when it is at least the horizon's ``N`` (episodes end at
            ``N`` with ``terminated=True``), refused below it (no truncation here).
        **kwargs: as :class:`arm_env.env.ArmHoldingRodEnv` (``task``, ``preset``,
            ``random_task``, task options, arm parameters, ``observation``,
            ``action_bound``, ...). With ``random_task=True`` each sub-environment draws its
            own task per episode.

    ``reset(seed=s)`` seeds sub-environment ``i`` with ``s + i``. ``reset(options=...)``
    takes the single environment's options for every reset sub-environment; ``"task"`` may
    also be a sequence of ``num_envs`` tasks and ``"x_start"`` an ``(num_envs, 9)`` array;
    ``"reset_mask"`` resets only some sub-environments. Infos are Gymnasium's vector infos:
    each key of the single environment's info as an array, with its ``_key`` mask. Every
    array a call returns is new (none is reused by a later call). Actions are validated like
    the single environment's (``ValueError``), for the sub-environments that step.
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"],
                                "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, *, render_mode: str | None = None,
                 autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
                 parallel: bool = False, max_episode_steps: int | None = None,
                 **kwargs: Any) -> None:
        self.num_envs = check_real(num_envs, "num_envs", 1, MAX_NUM_ENVS, integer=True)
        parallel = check_bool(parallel, "parallel")
        self._cfg = EnvConfig.from_kwargs(**kwargs)
        cfg = self._cfg
        if max_episode_steps is not None:
            limit = check_real(max_episode_steps, "max_episode_steps", 1, MAX_NUM_ENVS * 1e6,
                               integer=True)
            if limit < cfg.params.n_steps:
                raise ValueError(f"max_episode_steps={limit} is below the horizon's "
                                 f"N = {cfg.params.n_steps} steps; the vector env ends "
                                 f"episodes at N (terminated=True) and does not truncate")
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
        self._normalized = cfg.normalized_actions
        n = self.num_envs
        self._n = self.params.n_steps
        self._X = np.zeros((n, STATE_DIM))
        self._k = np.zeros(n, dtype=np.int64)
        self._cost = np.zeros(n)  # J of each sub-environment's episode so far (3.5)
        self._done = np.ones(n, dtype=np.bool_)  # needs reset (next-step autoreset pending)
        self._n_done = n  # how many of _done are True
        self._needs_reset = True  # before the first reset, and after a reset that raised
        self._rows = np.zeros((n, bk.ROW_SIZE))  # the tasks' table (batch_kernels.ROW_SIZE)
        self._row_of: tuple[Task | None, np.ndarray | None] = (None, None)
        self._rngs: list[np.random.Generator] = []
        self.tasks: list[Task] = []
        self._renderers: list[Any] | None = None
        self._shape = (n, CONTROL_DIM)
        self._shapes = ((n, cfg.obs_dim), (bk.N_REAL, n), (bk.N_FLAGS, n), n,
                        (len(INFO_KEYS), n))
        self._scratch = np.zeros((10, STATE_DIM))
        self._consts = (self.params.constants, self.params.dt, self.action_bound,
                        self.divergence_limit, self.divergence_penalty, self._n,
                        self.observation_mode == "goal")

    @property
    def cost_specs(self) -> np.ndarray:
        """The sub-environments' cost vectors stacked, ``(num_envs, 2, SPEC_SIZE)``: row ``i``
        is ``self.tasks[i].cost_spec`` (running with the effort, then terminal; a read-only
        view of the task table, rewritten where a sub-environment resets)."""
        view = self._rows[:, bk.COSTS].reshape(self.num_envs, 2, -1)
        view.flags.writeable = False
        return view

    # ------------------------------------------------------------------ helpers
    def _task_row(self, task: Task) -> np.ndarray:
        prev, row = self._row_of
        if task is not prev:
            row = bk.task_row(task)
            self._row_of = (task, row)
        return row

    def _reset_envs(self, idx: np.ndarray, options: dict[str, Any] | None) -> None:
        """New episodes for the sub-environments ``idx``: their tasks, rows and starts."""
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
        default = self._cfg.default_task
        if not opts and tasks is None and xs is None and default is not None:
            # what episode_task(rng, None) returns, checked at construction; no draw
            new = [default] * len(idx)
        else:
            new = []  # all tasks first: a bad option changes no sub-environment
            for i in idx:
                o = dict(opts)
                if tasks is not None:
                    o["task"] = tasks[i] if per_task else tasks
                if xs is not None:
                    o["x_start"] = xs if xs.ndim == 1 else xs[i]
                new.append(self._cfg.episode_task(self._rngs[i], o or None))
        rows = [self._task_row(t) for t in new]
        self._rows[idx] = rows[0] if all(r is rows[0] for r in rows) else np.stack(rows)
        self._X[idx] = self._rows[idx, bk.START]
        self._k[idx] = 0
        self._cost[idx] = 0.0
        for i, task in zip(idx, new):
            self.tasks[i] = task
            if self._renderers is not None:
                self._renderers[i].reset()

    def _outputs(self) -> tuple[np.ndarray, ...]:
        """New arrays for one call's results (observations, reals, flags, steps, gripper,
        info masks; batch_kernels' layout)."""
        obs_shape, real_shape, flags_shape, n, masks_shape = self._shapes
        empty, b = np.empty, np.bool_
        return (empty(obs_shape), empty(real_shape), empty(flags_shape, b),
                empty(n, np.int64), empty((n, 2)), empty(masks_shape, b))

    def _info(self, real: np.ndarray, flags: np.ndarray, steps: np.ndarray,
              gripper: np.ndarray, m: np.ndarray) -> dict[str, Any]:
        return {"cost_running": real[bk.COST_RUNNING], "cost_effort": real[bk.COST_EFFORT],
                "cost_terminal": real[bk.COST_TERMINAL], "gripper": gripper,
                "distance": real[bk.DISTANCE], "is_success": flags[bk.SUCCESS], "step": steps,
                "time": real[bk.TIME], "diverged": flags[bk.DIVERGED],
                "episode_cost": self._cost.copy(),
                # Gymnasium's vector-info masks, in the order of INFO_KEYS
                "_cost_running": m[0], "_cost_effort": m[1], "_cost_terminal": m[2],
                "_gripper": m[3], "_distance": m[4], "_is_success": m[5], "_step": m[6],
                "_time": m[7], "_diverged": m[8], "_episode_cost": m[0]}

    def _fill(self, idx: np.ndarray, outputs: tuple[np.ndarray, ...], clear_step: bool) -> None:
        """Observation and infos of the (just reset) sub-environments ``idx``."""
        bk.fill_rows(idx, self._X, self._k, self._rows, *self._consts, *outputs[:5],
                     clear_step)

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
        self._done[idx] = False
        self._n_done = int(self._done.sum())
        outputs = self._outputs()
        self._fill(np.arange(n), outputs, True)
        outputs[5][:] = mask
        self._needs_reset = False
        self._record_trails()
        return outputs[0], self._info(*outputs[1:])

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                  np.ndarray, dict[str, Any]]:
        """Step every sub-environment (autoreset the finished ones, as ``autoreset_mode`` says)."""
        if self._needs_reset:
            raise RuntimeError("call reset() before step() (the vector env has not been reset, "
                               "or its last reset raised)")
        U = as_float_array(actions, self._shape, "actions (torque rates [N m/s])")
        if self._normalized:  # [-1, 1] -> +-action_bound; NaN stays NaN and is refused below
            U = np.clip(U, -1.0, 1.0) * self.action_bound
        mode = self.autoreset_mode
        autoreset = None
        if self._n_done:
            if mode == AutoresetMode.DISABLED:
                raise RuntimeError(f"sub-environments {np.flatnonzero(self._done).tolist()} "
                                   f"have ended; reset them with "
                                   f"reset(options={{'reset_mask': mask}})")
            autoreset = np.flatnonzero(self._done)  # next-step autoreset: skipped, reset below
        outputs = self._outputs()
        obs, real, flags, steps, gripper, masks = outputs
        kernel = bk.step_rows_parallel if self._parallel else bk.step_rows
        status = kernel(self._X, U, self._k, self._rows, self._done, *self._consts, *outputs,
                        self._scratch)
        if status < 0:
            self._raise_bad_action(U, -status - 1)
        if status and flags[bk.DIVERGED].any():
            self._charge_divergence(flags, real, autoreset)
        self._cost -= real[bk.REWARD]  # the autoreset ones are zeroed by _reset_envs below
        if autoreset is not None:
            self._reset_envs(autoreset, None)
            self._done[autoreset] = False
            self._fill(autoreset, outputs, True)
        self._n_done = status
        if mode == AutoresetMode.SAME_STEP and status:
            done = np.flatnonzero(self._done)
            terminated = flags[bk.TERMINATED]
            final_obs = np.full(self.num_envs, None, dtype=object)
            for i in done:
                final_obs[i] = obs[i].copy()
            info = self._info(real, flags, steps, gripper, masks)
            final_info = {k: (v.copy() if not k.startswith("_") else terminated.copy())
                          for k, v in info.items()}
            self._reset_envs(done, None)
            self._done[done] = False
            self._n_done = 0
            self._fill(done, outputs, False)
            info = self._info(real, flags, steps, gripper, masks)
            info["final_obs"], info["_final_obs"] = final_obs, terminated.copy()
            info["final_info"], info["_final_info"] = final_info, terminated.copy()
        else:
            info = self._info(real, flags, steps, gripper, masks)
        if self._renderers is not None:
            self._record_trails()
        return obs, real[bk.REWARD], flags[bk.TERMINATED], flags[bk.TRUNCATED], info

    def render(self) -> tuple[np.ndarray, ...] | None:
        """``rgb_array``: one ``(H, W, 3)`` frame per sub-environment."""
        if self._renderers is None:
            return None
        return tuple(r.render(self._X[i], self.tasks[i]) for i, r in enumerate(self._renderers))

    def close_extras(self, **kwargs: Any) -> None:
        if self._renderers is not None:
            for r in self._renderers:
                r.close()

    # ------------------------------------------------------------------ rare paths
    def _charge_divergence(self, flags: np.ndarray, real: np.ndarray,
                           skipped: np.ndarray | None) -> None:
        """Add the instance's zero-control cost to the penalty of each sub-environment that
        diverged in this step, as the single environment does
        (:meth:`arm_env.env.EnvConfig.zero_control_cost`, on top of ``divergence_penalty``,
        which the compiled step has charged)."""
        rows = np.flatnonzero(flags[bk.DIVERGED])
        if skipped is not None:
            rows = np.setdiff1d(rows, skipped)
        for i in rows:
            real[bk.COST_TERMINAL, i] += self._cfg.zero_control_cost(self.tasks[i])
            real[bk.REWARD, i] = -(real[bk.COST_RUNNING, i] + real[bk.COST_EFFORT, i]
                                   + real[bk.COST_TERMINAL, i])

    def _raise_bad_action(self, U: np.ndarray, i: int) -> None:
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
