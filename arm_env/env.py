r"""``ArmHoldingRod-v0``: the Gymnasium environment of the arm holding a rod (thesis §2-§3, §6).

One step of the environment is one step ``k`` of the discrete problem: the Euler step (3.4)
``x^{k+1} = x^k + dt (A(x^k) + B u^k)`` and the ``k``-th summand of the cost (3.5). The reward
is the negated cost of the :class:`arm_env.tasks.Task` (one source of truth with the expert), so
an episode's return is ``-J``.

A step is :func:`arm_env.kernels.guarded_step` (the action check, the Euler step and the
divergence check in one compiled call; the same code without numba) and the reward the
kernels of the task's cost vectors (:func:`arm_env.kernels.stage_cost`).
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from arm_env.arrays import as_float_array
from arm_env.kernels import (
    ACTION_BOUND,
    ACTION_NONFINITE,
    CONTROL_DIM,
    DIVERGED,
    DIVERGENCE_LIMIT,
    STATE_DIM,
    cost_value,
    gripper_one,
    guarded_step,
    stage_cost,
    zero_control_cost,
)
from arm_env.params import ArmParams
from arm_env.tasks import (
    DEFAULT_OBSTACLE_PLACEMENT,
    GOAL_DIM,
    OBSTACLE_BOUND,
    OBSTACLE_PLACEMENTS,
    PRESETS,
    STATE_BOUND,
    TASK_NAMES,
    Task,
    check_task,
    make_task,
    sample_task,
)
from arm_env.validation import (
    ArgumentTypeError,
    check_bool,
    check_choice,
    check_real,
    check_vector,
)

OBSERVATION_MODES = ("state", "goal")
DEFAULT_ACTION_BOUND = 1000.0  # N m / s
DEFAULT_DIVERGENCE_LIMIT = 1e6
DEFAULT_DIVERGENCE_PENALTY = 1e4
# Accepted ranges of the environment's own arguments (EnvConfig); with the ranges of the task
# (arm_env.tasks) they keep every reward finite: e.g. w2 |u|^2 <= 1e12 * 3 * 1e18.
ACTION_BOUND_MAX = 1e9  # N m / s
DIVERGENCE_LIMIT_MAX = DIVERGENCE_LIMIT  # the model's; every state the env can be in is an
# admissible start (tasks.STATE_BOUND)
DIVERGENCE_PENALTY_MAX = 1e12
# |goal_i|: point targets, velocities and obstacles lie within 1e4, a reach_state goal (its
# target angles and rates) within the state's 1e8 (arm_env.tasks)
GOAL_BOUND = max(OBSTACLE_BOUND, STATE_BOUND)

# keyword arguments of make_task that describe the task's geometry (not its weights)
_GEOMETRY_KEYS = ("x_start", "target", "target_state", "target_velocity", "obstacle")
_WEIGHT_KEYS = ("w1", "w2", "w_final", "w_twist", "obstacle_delta", "success_radius")
_TASK_KEYS = _GEOMETRY_KEYS + _WEIGHT_KEYS
_RESET_KEYS = ("task",) + _TASK_KEYS
_PARAM_KEYS = ("lengths", "masses", "g", "inertia", "dt", "horizon")



def gripper_xy(params: ArmParams, x: np.ndarray) -> tuple[float, float]:
    """Gripper ``e^3`` (2.1) of one state as two floats (:func:`arm_env.kernels.gripper_one`)."""
    gx, gy = gripper_one(x, params.constants)
    return float(gx), float(gy)


# ---------------------------------------------------------------------------- configuration
@dataclass
class EnvConfig:
    """Validated constructor arguments shared by the single and the vector environment.

    Accepted (``ValueError`` otherwise, naming the argument; bools and strings are not
    numbers): ``task`` a name of :data:`~arm_env.tasks.TASK_NAMES` or a
    :class:`~arm_env.tasks.Task`; ``preset`` ``"default"`` or ``"thesis"``; ``random_task``
    a bool; ``params`` an :class:`~arm_env.params.ArmParams` or ``None`` (else the arm
    parameters as keywords, each in :class:`ArmParams`'s range); ``observation`` ``"state"``
    or ``"goal"``; ``action_bound`` in ``(0, 1e9]`` N·m/s; ``divergence_limit`` in
    ``(0, 1e8]``; ``divergence_penalty`` in ``[0, 1e12]``; ``normalized_actions`` a bool;
    ``obstacle_placement`` one of :data:`~arm_env.tasks.OBSTACLE_PLACEMENTS` (how
    ``random_task`` draws obstacles, :func:`~arm_env.tasks.sample_task`); task options as
    :func:`~arm_env.tasks.make_task` takes them.
    """

    params: ArmParams
    task_name: str
    preset: str
    random_task: bool
    task_options: dict[str, Any]
    observation: str
    action_bound: float
    divergence_limit: float
    divergence_penalty: float
    normalized_actions: bool = False
    default_task: Task | None = field(default=None)
    obstacle_placement: str = DEFAULT_OBSTACLE_PLACEMENT

    @classmethod
    def from_kwargs(cls, task: str | Task = "reach_point", *, preset: str = "default",
                    random_task: bool = False, params: ArmParams | None = None,
                    observation: str = "state", action_bound: float = DEFAULT_ACTION_BOUND,
                    divergence_limit: float = DEFAULT_DIVERGENCE_LIMIT,
                    divergence_penalty: float = DEFAULT_DIVERGENCE_PENALTY,
                    normalized_actions: bool = False,
                    obstacle_placement: str = DEFAULT_OBSTACLE_PLACEMENT,
                    **kwargs: Any) -> EnvConfig:
        unknown = set(kwargs) - set(_TASK_KEYS) - set(_PARAM_KEYS)
        if unknown:
            raise TypeError(
                f"unknown argument(s) {sorted(unknown)}; task options are {list(_TASK_KEYS)}, "
                f"arm parameters are {list(_PARAM_KEYS)}")
        param_kwargs = {k: kwargs.pop(k) for k in _PARAM_KEYS if k in kwargs}
        if params is not None and param_kwargs:
            raise ValueError(f"give either params= or {sorted(param_kwargs)}, not both")
        if params is not None and not isinstance(params, ArmParams):
            raise ArgumentTypeError(f"params must be an arm_env.params.ArmParams or None, got "
                                    f"{params!r}")
        params = params if params is not None else ArmParams(**param_kwargs)
        check_choice(preset, "preset", PRESETS)
        random_task = check_bool(random_task, "random_task")
        check_choice(observation, "observation mode", OBSERVATION_MODES)
        action_bound = check_real(action_bound, "action_bound", 0.0, ACTION_BOUND_MAX,
                                  lo_open=True)
        divergence_limit = check_real(divergence_limit, "divergence_limit", 0.0,
                                      DIVERGENCE_LIMIT_MAX, lo_open=True)
        divergence_penalty = check_real(divergence_penalty, "divergence_penalty", 0.0,
                                        DIVERGENCE_PENALTY_MAX)
        normalized_actions = check_bool(normalized_actions, "normalized_actions")
        check_choice(obstacle_placement, "obstacle_placement", OBSTACLE_PLACEMENTS)
        options = {k: v for k, v in kwargs.items() if v is not None}
        default_task = None
        if isinstance(task, Task):
            if options or random_task:
                raise ValueError("task= given as a Task takes no task options or random_task")
            check_task(task, params)
            default_task, name = task, task.name
        else:
            name = check_choice(task, "task", TASK_NAMES)
            if random_task:
                geometry = sorted(set(options) & set(_GEOMETRY_KEYS))
                if geometry:
                    raise ValueError(f"random_task=True draws the task's geometry; do not also "
                                     f"give {geometry}")
                # check the weights once, so that a bad one fails at construction
                sample_task(name, np.random.default_rng(0), params, preset,
                            obstacle_placement=obstacle_placement, **options)
            else:
                default_task = make_task(name, params, preset=preset, **options)
        cfg = cls(params, name, preset, random_task, options, observation, action_bound,
                  divergence_limit, divergence_penalty, normalized_actions, default_task,
                  obstacle_placement)
        if default_task is not None:
            cfg.check_start(default_task.x_start)
        return cfg

    @property
    def obs_dim(self) -> int:
        return STATE_DIM if self.observation == "state" else STATE_DIM + 1 + GOAL_DIM

    def observation_space(self) -> spaces.Box:
        """``Box`` of the state (``|x_i| <= divergence_limit``), then phase and goal if asked."""
        lim = self.divergence_limit
        low, high = np.full(STATE_DIM, -lim), np.full(STATE_DIM, lim)
        if self.observation == "goal":  # goals lie within +-GOAL_BOUND (arm_env.tasks' ranges)
            glim = max(lim, GOAL_BOUND)
            low = np.concatenate([low, [0.0], np.full(GOAL_DIM, -glim)])
            high = np.concatenate([high, [1.0], np.full(GOAL_DIM, glim)])
        return spaces.Box(low, high, dtype=np.float64)

    def action_space(self) -> spaces.Box:
        """``Box(-action_bound, action_bound)`` float64 [N·m/s], or with
        ``normalized_actions`` ``Box(-1, 1)`` float32 (scaled by ``action_bound``)."""
        if self.normalized_actions:
            return spaces.Box(-1.0, 1.0, shape=(CONTROL_DIM,), dtype=np.float32)
        b = self.action_bound
        return spaces.Box(-b, b, shape=(CONTROL_DIM,), dtype=np.float64)

    def zero_control_cost(self, task: Task) -> float:
        """``J`` of doing nothing on ``task``: the ``u = 0`` rollout
        (:func:`arm_env.kernels.zero_control_cost`), at most ``1e12``.

        A diverging episode is charged it on top of its costs so far, the terminal cost at
        its last finite state and ``divergence_penalty``; costs are non-negative, so
        diverging always costs more than doing nothing (docs/tasks.md#divergence)."""
        p = self.params
        j_zero = zero_control_cost(np.asarray(task.x_start, dtype=np.float64),
                                   task.running_spec, task.terminal_spec, p.constants, p.dt,
                                   p.n_steps, self.divergence_limit)
        return min(float(j_zero), DIVERGENCE_PENALTY_MAX)

    def check_start(self, x_start: Any) -> tuple[float, ...]:
        """``x_start`` as 9 floats: real numbers, finite, ``|x_i| <= divergence_limit``."""
        x = check_vector(x_start, "x_start", STATE_DIM)
        if max(abs(v) for v in x) > self.divergence_limit:
            raise ValueError(f"x_start must be finite and within divergence_limit="
                             f"{self.divergence_limit}, got {list(x)}")
        return x

    def episode_task(self, rng: np.random.Generator, options: Mapping[str, Any] | None) -> Task:
        """The task of a new episode: ``options`` (see the environment's ``reset``), else the
        configured task, else (``random_task``) one drawn by :func:`sample_task` from ``rng``.

        Every task goes through the same checks as the constructor's: the fields by
        :class:`Task`, the arm-dependent ones (reachable target, start gripper and target
        outside the obstacle) by :func:`~arm_env.tasks.check_task`, the start against
        ``divergence_limit`` by :meth:`check_start`; an ``x_start`` option included."""
        if options is not None and not isinstance(options, Mapping):
            raise ArgumentTypeError(f"reset options must be a dict or None, got {options!r}")
        opts = dict(options or {})
        unknown = set(opts) - set(_RESET_KEYS)
        if unknown:
            raise ValueError(f"unknown reset option(s) {sorted(unknown)}; "
                             f"allowed: {list(_RESET_KEYS)}")
        opts = {k: v for k, v in opts.items() if v is not None}
        chosen = opts.pop("task", None)
        x_start = opts.pop("x_start", None)
        checked = False  # task made by make_task / sample_task, which run check_task
        if isinstance(chosen, Task):
            if opts:
                raise ValueError(f"reset options {sorted(opts)} cannot modify a given Task; "
                                 f"use Task.replace or make_task")
            task = chosen
        else:
            name = self.task_name if chosen is None else chosen
            if not isinstance(name, str) or name not in TASK_NAMES:
                raise ValueError(f"unknown task {name!r}; choose one of {list(TASK_NAMES)}")
            checked = True
            if chosen is None and not opts and self.default_task is not None:
                task = self.default_task  # checked at construction
            elif self.random_task and not (set(opts) & set(_GEOMETRY_KEYS)):
                weights = {k: v for k, v in self.task_options.items() if k in _WEIGHT_KEYS}
                task = sample_task(name, rng, self.params, self.preset,
                                   obstacle_placement=self.obstacle_placement,
                                   **{**weights, **opts})
            else:
                base = {} if chosen is not None and chosen != self.task_name else \
                    self.task_options
                task = make_task(name, self.params, preset=self.preset, **{**base, **opts})
        if x_start is not None:
            task = task.replace(x_start=self.check_start(x_start))
            checked = False
        else:
            self.check_start(task.x_start)
        if not checked:
            check_task(task, self.params)
        return task


def _rearm_passive_checker(env: gym.Env) -> None:
    """Let Gymnasium's ``PassiveEnvChecker`` check the next reset again after this one raised.

    ``PassiveEnvChecker.reset`` (Gymnasium 1.x) marks the first reset as checked *before*
    calling it; when that call raises it keeps no reset data, and its first ``step`` then
    fails with ``TypeError: cannot unpack non-iterable NoneType`` however valid the next
    reset and step are. The checker calling this reset is found on the call stack (it is
    the wrapper whose ``unwrapped`` is ``env``); only a checker in exactly that state (reset
    marked checked, no reset data, no step yet) is re-armed."""
    try:
        from gymnasium.wrappers import PassiveEnvChecker
    except ImportError:  # pragma: no cover - every Gymnasium 1.x has it
        return
    frame = sys._getframe(1)
    for _ in range(64):  # the wrappers of gym.make are a few frames up
        if frame is None:
            return
        obj = frame.f_locals.get("self")
        if (isinstance(obj, PassiveEnvChecker) and obj.unwrapped is env
                and getattr(obj, "checked_reset", False) is True
                and getattr(obj, "checked_step", True) is False
                and getattr(obj, "_previous_data", ()) is None):
            obj.checked_reset = False
            return
        frame = frame.f_back


def _raise_bad_action(status: int, action: np.ndarray, bound: float) -> None:
    if status == ACTION_NONFINITE:
        raise ValueError(f"action must be finite (torque rates in N m/s), got {action.tolist()}")
    raise ValueError(f"action {action.tolist()} out of bounds: each torque rate must satisfy "
                     f"|u_i| <= action_bound = {bound} N m/s")


# ---------------------------------------------------------------------------- environment
class ArmHoldingRodEnv(gym.Env[np.ndarray, np.ndarray]):
    r"""
    ## Description

    A planar three-segment pendulum in a vertical plane: the upper arm, the forearm and a held
    rod (thesis "Mathematical modelling of the movements of an arm holding an object", §2).
    The shoulder is fixed at the origin and gravity points along ``-y``. The agent sets the
    *rate of change* of the three joint torques (the minimum torque-change criterion (2.5) of
    Uno, Kawato and Suzuki, 1989) and must bring the far end of the rod, the **gripper**, to a
    target within a fixed time: ``N = horizon / dt`` steps (1000 by default). Each step is one
    explicit Euler step (3.4) of ``M(theta) ddtheta + L(theta, dtheta) = tau`` (2.4); the
    return of an episode is minus the cost (3.5) of the task, so the optimal controller (the
    package's iLQR expert) maximises the return.

    Task variants (``task=``, docs/tasks.md#the-five-tasks): ``"reach_state"`` (4.14, Fig. 3),
    ``"reach_point"`` (6.1, Fig. 6), ``"reach_speed"`` (Fig. 7), ``"obstacle"`` (§6.2, Fig. 8) and
    ``"obstacle_less"`` (Fig. 9). See :func:`arm_env.tasks.make_task`.

    ## Action Space

    ``Box(-action_bound, action_bound, (3,), float64)``: the torque rates ``u = dtau/dt``
    [N·m/s] of the three joints. The default bound, 1000 N·m/s, leaves room for the optimal
    controls of the default tasks (they peak near 60-90 N·m/s on the §6 tasks and 320 N·m/s on
    ``reach_state``; 75 N·m/s with the thesis's weights); shorter horizons or larger terminal
    weights need more (``action_bound=``; :class:`ILQRPolicy` warns when its plan exceeds
    it). An action of the wrong shape, with a NaN or inf entry, or outside the bounds raises
    ``ValueError`` naming the problem (actions are not clipped). Any float dtype is accepted
    and used in float64.

    ``normalized_actions=True`` (the RL-ready ids, docs/benchmark.md#rl-ready-ids):
    ``Box(-1, 1, (3,), float32)``, scaled by ``action_bound``; actions outside ``[-1, 1]`` are
    clipped to it (as Gymnasium's Pendulum does), NaN or inf still raises.

    ## Observation Space

    ``observation="state"`` (default): ``Box(-divergence_limit, divergence_limit, (9,),
    float64)``, the state ``x = [theta_1..3, dtheta_1..3, tau_1..3]``:

    | index | observation | unit |
    |---|---|---|
    | 0-2 | absolute segment angles ``theta_i`` from the ``+x`` axis | rad |
    | 3-5 | angular velocities ``dtheta_i`` | rad/s |
    | 6-8 | joint torques ``tau_i`` (generalized forces of the absolute angles) | N·m |

    ``observation="goal"``: 17 values, the state, then the time phase ``k / N`` in ``[0, 1]``,
    then ``Task.goal()`` = ``[e_x, e_y, v_x, v_y, c_x, c_y, r]`` (gripper target [m], target
    gripper velocity [m/s], obstacle centre and radius [m]; absent parts are 0; the goal's
    bounds ``+-max(divergence_limit, 1e8)``); for ``reach_state``
    ``[theta_final, dtheta_final, 0]`` (the target angles [rad] and rates [rad/s]: its target
    is a state, not a point). With a fixed
    horizon and varying goals (``random_task=True``) this is the Markov observation.

    ## Rewards

    At step ``k = 1..N``:
    ``r_k = -(w1 q(x^k) + w_twist <x^k, Qhat x^k> + w2 |u^k|^2) dt``, i.e.
    ``-(task.running_cost(x^k) + task.effort_cost(u^k)) * dt``, and at the last step ``N``
    also ``- task.terminal_cost(x^{N+1}) = -w_final q_final(x^{N+1})``. The undiscounted
    return is exactly ``-J`` of (3.5). ``info`` has the three parts: ``cost_running``,
    ``cost_effort`` (both already multiplied by ``dt``) and ``cost_terminal`` (0 before the
    last step), with ``reward = -(cost_running + cost_effort + cost_terminal)``.

    ## Starting State

    ``x^1 = task.x_start``: by default ``theta = [-1.4, -1.4, -1.4]``, ``dtheta = tau = 0``
    (thesis Appendix A), the same every episode. With ``random_task=True`` each episode draws a
    task (start angles, target, obstacle, ...) by :func:`arm_env.tasks.sample_task` from
    ``self.np_random``. ``reset(options=...)`` may set for one episode: ``"task"`` (a
    :class:`Task` or a task name), ``"x_start"`` (9 values) and the task options below
    (``"target"``, ``"target_state"``, ``"target_velocity"``, ``"obstacle"``, weights).

    ## Episode End

    * Termination: after step ``N`` (the horizon is part of the problem): ``terminated=True``
      with the terminal cost in the reward. ``ArmHoldingRod-v0`` registers no
      ``max_episode_steps`` (``N`` follows ``dt`` and ``horizon``; pass
      ``max_episode_steps=N`` to ``gym.make`` where a tool needs one); the RL-ready ids set it
      to their ``N``, where the ``TimeLimit`` fires together with the termination.
    * Divergence: if the new state has a non-finite entry or one with
      ``|x_i| > divergence_limit`` (1e6 by default; e.g. with a coarse ``dt``), the episode
      ends (``terminated=True``) with ``info["diverged"] = True``. The state and the observation
      stay at the last finite state ``x^k``, and the reward is
      ``-(running + effort) * dt - task.terminal_cost(x^k) - divergence_penalty - J_0``
      (``divergence_penalty`` = 1e4 by default, ``J_0`` the cost of doing nothing on this
      instance: the ``u = 0`` rollout; the last three in ``info["cost_terminal"]``), so
      diverging always costs more than the zero policy, and a reward or observation is never
      NaN.
    * Calling ``step`` after the episode ended raises ``RuntimeError``.

    ``info`` at every step: ``cost_running``, ``cost_effort``, ``cost_terminal``,
    ``gripper`` (array ``[x, y]`` [m]), ``distance`` (gripper to ``task.target_point`` [m]),
    ``is_success`` (at the last step: ``distance < task.success_radius``; else False),
    ``step`` (``k``, steps taken), ``time`` (``k * dt`` [s]), ``diverged`` and
    ``episode_cost`` (``J`` of the episode so far, the sum of ``-reward``: at the last step the
    episode's cost (3.5), to divide by the instance's ``J*`` where it is known, e.g. the
    evaluation suite's ``optimal_cost`` or a demonstration dataset's ``infos/optimal_cost``).

    ## Arguments

    ```python
    import gymnasium as gym
    import arm_env  # registers ArmHoldingRod-v0

    env = gym.make("ArmHoldingRod-v0", task="obstacle", preset="default", random_task=False,
                   observation="state", action_bound=1000.0, dt=1e-3, horizon=1.0,
                   inertia="physical", render_mode="rgb_array")
    ```

    * ``task``: task name (default ``"reach_point"``) or a :class:`Task`.
    * ``preset``: ``"default"`` (weights with which the optimum reaches the target) or
      ``"thesis"`` (``w_final = 1``, ``w2 = 1e-2``, as the thesis states).
    * task options passed to :func:`make_task`: ``x_start``, ``target``, ``target_state``,
      ``target_velocity``, ``obstacle``, ``w1``, ``w2``, ``w_final``, ``w_twist``,
      ``obstacle_delta``, ``success_radius``.
    * ``random_task``: draw a task instance per episode (weights may still be given).
    * arm parameters (:class:`ArmParams`): ``lengths``, ``masses``, ``g``, ``inertia``
      (``"physical"`` or ``"thesis"``), ``dt``, ``horizon``; or ``params=ArmParams(...)``.
    * ``observation``: ``"state"`` or ``"goal"``.
    * ``action_bound``: torque-rate bound [N·m/s] (default 1000).
    * ``divergence_limit``, ``divergence_penalty``: see Episode End.
    * ``normalized_actions``: actions in ``[-1, 1]`` (float32) scaled by ``action_bound``.
    * ``render_mode``: ``None``, ``"rgb_array"`` or ``"human"`` (needs
      ``pip install arm-holding-rod[render]``). ``render_fps`` is ``1 / dt`` (real time).

    A bad task name, an unreachable target or an invalid weight raises ``ValueError``.
    Every argument is checked for type, finiteness and range, with a message naming it (the
    ranges: :class:`EnvConfig`, :class:`~arm_env.params.ArmParams`,
    :class:`~arm_env.tasks.Task`); in those ranges every reward and observation is finite.
    ``reset(options=...)`` runs the same checks (an ``x_start`` whose gripper lies inside the
    obstacle is refused as at construction), and a reset that raises leaves the environment
    needing a reset (``step`` raises ``RuntimeError``).

    ## Version History

    * v0: Initial version.
    """

    metadata: dict[str, Any] = {"render_modes": ["human", "rgb_array"], "render_fps": 1000}

    def __init__(self, task: str | Task = "reach_point", *, render_mode: str | None = None,
                 **kwargs: Any) -> None:
        self._cfg = EnvConfig.from_kwargs(task, **kwargs)
        cfg = self._cfg
        self.params: ArmParams = cfg.params
        self.observation_mode = cfg.observation
        self.action_bound = cfg.action_bound
        self.divergence_limit = cfg.divergence_limit
        self.divergence_penalty = cfg.divergence_penalty
        self._normalized = cfg.normalized_actions
        self.observation_space = cfg.observation_space()
        self.action_space = cfg.action_space()
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or "
                             f"None, got {render_mode!r}")
        self.render_mode = render_mode
        self.metadata = {**type(self).metadata, "render_fps": int(round(1.0 / self.params.dt))}
        self.task: Task = cfg.default_task if cfg.default_task is not None else sample_task(
            cfg.task_name, np.random.default_rng(0), self.params, cfg.preset)
        self._set_task(self.task)
        self._x = np.array(self.task.x_start, dtype=np.float64)
        self._x_next = np.empty(STATE_DIM)
        self._n = self.params.n_steps
        self._k = 0
        self._cost = 0.0  # J of the episode so far: the sum of -reward (3.5)
        self._done = True
        self._renderer: Any = None
        if render_mode is not None:
            from arm_env.rendering import ArmRenderer  # imports pygame only when drawing

            self._renderer = ArmRenderer(self.params, render_mode,
                                         fps=self.metadata["render_fps"])

    # ------------------------------------------------------------------ properties
    @property
    def state(self) -> np.ndarray:
        """Current state ``x^k`` (a copy), shape ``(9,)``."""
        return self._x.copy()

    @property
    def n_steps(self) -> int:
        """Number of steps ``N`` of an episode."""
        return self._n

    @property
    def elapsed_steps(self) -> int:
        """Steps taken in the current episode."""
        return self._k

    # ------------------------------------------------------------------ API
    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode at ``task.x_start`` (see the class docstring for ``options``).

        A reset that raises (a bad seed or option) leaves the environment needing a reset:
        ``step`` raises ``RuntimeError`` until a reset succeeds, and the old episode cannot
        be continued."""
        self._done = True  # until this reset has succeeded
        try:
            super().reset(seed=seed)
            task = self._cfg.episode_task(self.np_random, options)
        except BaseException:
            _rearm_passive_checker(self)
            raise
        self._set_task(task)
        self._x[:] = self.task.x_start
        self._k = 0
        self._cost = 0.0
        self._done = False
        if self._renderer is not None:
            self._renderer.reset()
            self._renderer.record(gripper_xy(self.params, self._x))
        info = self._info(0.0, 0.0, 0.0, False, False)
        if self.render_mode == "human":
            self.render()
        return self._observation(), info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Apply the torque rate ``u^k`` for one Euler step (3.4); reward is minus (3.5)'s
        ``k``-th summand. Raises ``ValueError`` on a bad action."""
        if self._done:
            raise RuntimeError("the episode has ended (or reset() was not called); "
                               "call reset() before step()")
        if not (type(action) is np.ndarray and action.dtype == np.float64
                and action.shape == (CONTROL_DIM,)):
            action = self._as_action(action)
        if self._normalized:  # [-1, 1] -> +-action_bound; NaN stays NaN and is refused below
            action = np.clip(action, -1.0, 1.0) * self.action_bound
        params, x, nxt = self.params, self._x, self._x_next
        status = guarded_step(x, action, params.constants, params.dt, self.action_bound,
                              self.divergence_limit, nxt)
        if status == ACTION_NONFINITE or status == ACTION_BOUND:
            _raise_bad_action(status, action, self.action_bound)
        dt = params.dt
        running, effort = stage_cost(x, action, self._run_spec, params.constants)
        running, effort = float(running) * dt, float(effort) * dt
        self._k += 1
        diverged = status == DIVERGED
        terminal = 0.0
        if diverged:
            terminal = float(cost_value(x, self._term_spec, params.constants)) + \
                self.divergence_penalty
            terminal += self._cfg.zero_control_cost(self.task)
            terminated = True
        else:
            self._x, self._x_next = nxt, x
            terminated = self._k >= self._n
            if terminated:
                terminal = float(cost_value(nxt, self._term_spec, params.constants))
        self._done = terminated
        reward = -(running + effort + terminal)
        self._cost -= reward
        info = self._info(running, effort, terminal, terminated and not diverged, diverged)
        if self._renderer is not None:
            self._renderer.record(info["gripper"])
            if self.render_mode == "human":
                self.render()
        return self._observation(), reward, terminated, False, info

    def render(self) -> np.ndarray | None:
        """``rgb_array``: an ``(H, W, 3)`` uint8 frame; ``human``: draw to a window."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode="
                            "'rgb_array' or 'human' to gym.make('ArmHoldingRod-v0', ...)")
            return None
        return self._renderer.render(self._x, self.task)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()

    # ------------------------------------------------------------------ helpers
    def _set_task(self, task: Task) -> None:
        """The episode's task, its goal vector and its cost vectors (3.5)."""
        self.task = task
        self._goal = task.goal()
        self._run_spec = np.ascontiguousarray(task.running_spec)
        self._term_spec = np.ascontiguousarray(task.terminal_spec)

    def _as_action(self, action: Any) -> np.ndarray:
        return as_float_array(action, (CONTROL_DIM,), "action (torque rates [N m/s])")

    def _observation(self) -> np.ndarray:
        if self.observation_mode == "state":
            return self._x.copy()
        return np.concatenate((self._x, (self._k / self._n,), self._goal))

    def _info(self, running: float, effort: float, terminal: float, final: bool,
              diverged: bool) -> dict[str, Any]:
        gx, gy = gripper_xy(self.params, self._x)
        tx, ty = self.task.target_point
        distance = math.hypot(gx - tx, gy - ty)
        return {
            "cost_running": running,
            "cost_effort": effort,
            "cost_terminal": terminal,
            "gripper": np.array((gx, gy)),
            "distance": distance,
            "is_success": bool(final and distance < self.task.success_radius),
            "step": self._k,
            "time": self._k * self.params.dt,
            "diverged": diverged,
            "episode_cost": self._cost,
        }
