r"""The iLQR expert as a policy with the stable-baselines3 ``predict`` interface.

For each (sub-)environment the policy plans the whole episode with iLQR when the episode
starts, then acts from observations:

* ``"open_loop"``: ``u = ubar^k`` (the planned controls);
* ``"closed_loop"``: ``u = ubar^k + K^k (x - xbar^k)`` with the gains of the last backward pass
  (4.8), the locally optimal feedback law;
* ``"receding"``: closed loop, and every ``replan_every`` steps a new iLQR solve from the
  current state over the remaining horizon, warm-started with the closed-loop continuation of
  the old plan (for starts and disturbances it was not planned for); since iLQR only accepts
  decreasing steps, a re-plan never predicts a higher cost than keeping the feedback law.

The policy reads the current task and step counter from the environment it was given
(``env.unwrapped.task`` / ``elapsed_steps`` for a single env, ``tasks`` / ``elapsed_steps`` for
the native vector env), so scripts can use it like any SB3 model::

    policy = ILQRPolicy(env, mode="closed_loop")
    obs, info = env.reset(seed=0)
    action, _ = policy.predict(obs, deterministic=True)
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from arm_env.baselines.expert import START_KINDS, solve_expert, solve_experts
from arm_env.baselines.forward import forward_pass
from arm_env.baselines.ilqr import ILQRConfig, ILQRSolution, solve, solve_batch
from arm_env.params import ArmParams
from arm_env.tasks import Task
from arm_env.validation import ArgumentTypeError, check_choice, check_real

MAX_REPLAN_EVERY = 1_000_000

MODES = ("open_loop", "closed_loop", "receding")


@dataclass
class _Plan:
    task: Task
    offset: int  # episode step of the plan's first control
    solution: ILQRSolution


class ILQRPolicy:
    """SB3-style policy acting with iLQR plans (see the module docstring).

    Args:
        env: a single ``ArmHoldingRod-v0`` environment (wrapped or not) or its native vector
            env; the policy reads tasks and step counters from it.
        mode: one of :data:`MODES`.
        replan_every: steps between re-plans in ``"receding"`` mode.
        search: ``"expert"`` (multi-start best, :func:`~arm_env.baselines.expert.solve_experts`)
            or ``"single"`` (one iLQR solve from the tuned warm start) for the first plan of
            each episode.
        config: iLQR parameters.
        starts: start kinds for ``search="expert"``.

    Checked: ``mode`` and ``search`` from their lists, ``replan_every`` an integer in
    ``[1, 1e6]`` (a float or bool is refused), ``config`` an :class:`ILQRConfig` or ``None``,
    ``starts`` a non-empty sequence of :data:`~arm_env.baselines.expert.START_KINDS`.
    """

    def __init__(self, env: Any, mode: str = "closed_loop", *, replan_every: int = 100,
                 search: str = "expert", config: ILQRConfig | None = None,
                 starts: tuple[str, ...] = START_KINDS) -> None:
        check_choice(mode, "mode", MODES)
        check_choice(search, "search", ("expert", "single"))
        replan_every = check_real(replan_every, "replan_every", 1, MAX_REPLAN_EVERY,
                                  integer=True)
        if config is not None and not isinstance(config, ILQRConfig):
            raise ArgumentTypeError(f"config must be an ILQRConfig or None, got {config!r}")
        if isinstance(starts, (str, bytes)) or not isinstance(starts, (tuple, list)) \
                or not starts or not all(isinstance(k, str) and k in START_KINDS
                                         for k in starts):
            raise ValueError(f"starts must be a non-empty sequence of {list(START_KINDS)}, "
                             f"got {starts!r}")
        self.env = env
        self.mode = mode
        self.replan_every = replan_every
        self.search = search
        self.config = config or ILQRConfig()
        self.starts = tuple(starts)
        base = getattr(env, "unwrapped", env)
        if not hasattr(base, "params") or not (hasattr(base, "task") or hasattr(base, "tasks")):
            raise TypeError(
                f"ILQRPolicy needs an ArmHoldingRod-v0 env or its native vector env "
                f"(gym.make_vec(..., vectorization_mode='vector_entry_point')), got "
                f"{type(base).__name__}; for Sync/AsyncVectorEnv use one policy per sub-env")
        space = getattr(env, "single_action_space", None) or getattr(env, "action_space", None)
        bound = getattr(base, "action_bound", None)
        if space is not None and bound is not None and hasattr(space, "high") \
                and not np.allclose(np.asarray(space.high, dtype=float), bound):
            raise ValueError(
                f"the env's action space {space} is not the torque rate in N·m/s "
                f"(+-{bound:g}): ILQRPolicy acts in N·m/s, so give it the env without "
                f"action wrappers such as RescaleAction")
        self._base = base
        self.params: ArmParams = base.params
        self.vectorized = hasattr(base, "num_envs") and hasattr(base, "tasks")
        self.num_envs = int(base.num_envs) if self.vectorized else 1
        self._plans: list[_Plan | None] = [None] * self.num_envs
        self.solve_count = 0

    # ------------------------------------------------------------------ environment state
    def _tasks_and_steps(self) -> tuple[list[Task], np.ndarray]:
        base = self._base
        if self.vectorized:
            steps = getattr(base, "elapsed_steps", None)
            if steps is None:
                steps = base._k
            return list(base.tasks), np.asarray(steps, dtype=int)
        return [base.task], np.array([base.elapsed_steps])

    # ------------------------------------------------------------------ planning
    def _first_plans(self, tasks: list[Task]) -> list[ILQRSolution]:
        if self.search == "expert" and len(tasks) == 1:
            sols = [solve_expert(tasks[0], self.params, self.config, starts=self.starts)]
        elif self.search == "expert":
            sols = solve_experts(tasks, self.params, self.config, starts=self.starts)
        else:
            from arm_env.baselines.warm_start import best_warm_start

            inits = [best_warm_start(t, self.params, recipe="tuned")[1] for t in tasks]
            sols = solve_batch(tasks, self.params, inits, self.config)
        self.solve_count += len(tasks)
        for sol in sols:
            self._check_bound(sol)
        return sols

    def _check_bound(self, sol: ILQRSolution) -> None:
        bound = getattr(self._base, "action_bound", None)
        peak = float(np.abs(sol.controls).max())
        if bound is not None and peak > bound:
            warnings.warn(
                f"the iLQR plan for {sol.task.name} needs torque rates up to {peak:.4g} N·m/s, "
                f"beyond the env's action_bound = {bound:g}: the actions are clipped, so the "
                f"episode's return will not be -J; make the env with a larger action_bound",
                RuntimeWarning, stacklevel=3)

    def _replan(self, i: int, x: np.ndarray, k: int) -> None:
        """Re-solve from ``x`` over the remaining horizon, warm-started with the closed-loop
        continuation of the current plan, so the new plan is never worse than following the
        old feedback law (iLQR only accepts decreasing steps)."""
        plan = self._plans[i]
        assert plan is not None
        remaining = self.params.n_steps - k
        if remaining < 2:
            return
        params = self.params.replace(horizon=remaining * self.params.dt)
        task = plan.task.replace(x_start=tuple(float(v) for v in x))
        old = plan.solution
        j = k - plan.offset
        _, init, ok = forward_pass(
            x[None], old.states[None, j:j + remaining + 1], old.controls[None, j:j + remaining],
            old.gains[None, j:j + remaining], np.zeros((1, remaining, 3)), np.zeros(1),
            self.params.constants, self.params.dt, backend=self.config.backend)
        if not ok[0]:
            init = old.controls[None, j:j + remaining]
        sol = solve(task, params, init[0], self.config, start="receding")
        self.solve_count += 1
        self._check_bound(sol)
        self._plans[i] = _Plan(plan.task, k, sol)

    def plan_for(self, i: int = 0) -> ILQRSolution | None:
        """The current plan of sub-environment ``i`` (``None`` before the first ``predict``)."""
        plan = self._plans[i]
        return None if plan is None else plan.solution

    # ------------------------------------------------------------------ acting
    def predict(self, observation: np.ndarray, state: Any = None,
                episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        """Actions for ``observation`` (``(9+)`` or ``(num_envs, 9+)``), SB3's signature.

        The first 9 entries of each observation must be the state ``[theta, dtheta, tau]``
        (true for both observation modes of the environment).
        """
        obs = self._check_observation(observation)
        single = obs.ndim == 1
        obs2 = obs[None] if single else obs
        tasks, steps = self._tasks_and_steps()
        starts = self._check_episode_start(episode_start)
        need = [i for i in range(self.num_envs)
                if starts[i] or self._plans[i] is None or self._plans[i].task is not tasks[i]
                or (steps[i] == 0 and self._plans[i].offset != 0)]
        if need:
            need_tasks = [tasks[i] for i in need]
            for i, sol in zip(need, self._first_plans(need_tasks)):
                self._plans[i] = _Plan(tasks[i], 0, sol)
        actions = np.zeros((self.num_envs, 3))
        n_total = self.params.n_steps
        for i in range(self.num_envs):
            k = int(steps[i])
            if k >= n_total:
                continue  # the episode is over (next step auto-resets)
            x = obs2[i, :9]
            if self.mode == "receding" and k > 0 and k % self.replan_every == 0 \
                    and self._plans[i].offset != k:
                self._replan(i, x, k)
            plan = self._plans[i]
            j = k - plan.offset
            sol = plan.solution
            u = sol.controls[j].copy()
            if self.mode != "open_loop":
                u += sol.gains[j] @ (x - sol.states[j])
            actions[i] = u
        bound = getattr(self._base, "action_bound", None)
        if bound is not None:
            np.clip(actions, -bound, bound, out=actions)
        return (actions[0] if single else actions), state

    def _expected_shape(self) -> str:
        return "(9+,)" if not self.vectorized else f"({self.num_envs}, 9+)"

    def _check_observation(self, observation: Any) -> np.ndarray:
        """The observation as a finite float64 array of shape ``(d,)`` (one env) or
        ``(num_envs, d)``, ``d >= 9``; else ``ValueError`` naming the expected shape."""
        expected = self._expected_shape()
        if self.num_envs == 1 and not self.vectorized:
            expected += " or (1, 9+)"
        if observation is None:
            raise ValueError(f"observation must have shape {expected} for {self.num_envs} "
                             f"env(s), got None")
        try:
            obs = np.asarray(observation)
        except (TypeError, ValueError) as exc:  # ragged sequences
            raise ValueError(f"observation must have shape {expected} for {self.num_envs} "
                             f"env(s), got a ragged {type(observation).__name__}") from exc
        if obs.dtype.kind not in "iuf":
            raise ValueError(f"observation must be a real-valued array of shape {expected}, "
                             f"got dtype {obs.dtype}")
        obs = obs.astype(np.float64, copy=False)
        ok_ndim = obs.ndim == 2 or (obs.ndim == 1 and self.num_envs == 1)
        if not ok_ndim or (obs.ndim == 2 and obs.shape[0] != self.num_envs) \
                or obs.shape[-1] < 9:
            raise ValueError(f"observation must have shape {expected} for {self.num_envs} "
                             f"env(s), got {obs.shape}")
        if not np.all(np.isfinite(obs)):
            raise ValueError(f"observation must be finite (shape {expected}), got "
                             f"{obs.tolist() if obs.size <= 40 else 'non-finite entries'}")
        return obs

    def _check_episode_start(self, episode_start: Any) -> np.ndarray:
        if episode_start is None:
            return np.zeros(self.num_envs, bool)
        arr = np.asarray(episode_start)
        if arr.dtype.kind not in "biu" or arr.size != self.num_envs:
            raise ValueError(f"episode_start must be {self.num_envs} bool(s), got "
                             f"{episode_start!r}")
        return arr.astype(bool).reshape(self.num_envs)

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        return self.predict(observation)[0]
