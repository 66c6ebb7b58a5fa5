r"""Task variants: one cost (3.5) per task, shared by the environment and the expert.

``J = w_final q_final(x^{N+1}) + sum_{k=1..N} (w1 q(x^k) + w_twist <x^k, Qhat x^k>) dt
+ sum_{k=1..N} w2 |u^k|^2 dt``.

A :class:`Task` holds the start state, the terminal term ``q_final``, the running term ``q``
and the weights. Named instances (docs/tasks.md#the-five-tasks): ``reach_state`` (4.14,
Fig. 3-5), ``reach_point`` (6.1, Fig. 6), ``reach_speed`` (Fig. 7), ``obstacle`` (§6.2,
Fig. 8), ``obstacle_less`` (Fig. 9). ``make_task(name, preset=...)`` builds one,
:func:`sample_task` draws one from the documented random distribution; :meth:`Task.to_dict`
and :meth:`Task.from_dict` write and read one as JSON-able ``make_task`` arguments.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from arm_env.costs import (
    CENTER,
    DELTA,
    POINT,
    RADIUS,
    RUNNING,
    STATE,
    TERMINAL,
    VELOCITY,
    CostTerm,
    GripperPointError,
    GripperVelocityError,
    ObstacleBarrier,
    StateError,
    SumOfTerms,
    TwistPenalty,
    cost_derivatives,
    effort_derivatives,
    pack,
)
from arm_env.dynamics import DIVERGENCE_LIMIT, gripper_position, gripper_velocity
from arm_env.params import ArmParams
from arm_env.placement import PlacementError, place_obstacle
from arm_env.validation import (
    ArgumentTypeError,
    check_choice,
    check_real,
    check_vector,
    range_text,
)

THETA_START = (-1.4, -1.4, -1.4)
FIG3_THETA_FINAL = (-0.5, 1.1, 1.4)
FIG3_DTHETA_FINAL = (-5.0, -5.0, -5.0)
TWIST_WEIGHT = 1e-5  # Remark 6
TASK_NAMES = ("reach_state", "reach_point", "reach_speed", "obstacle", "obstacle_less")
PRESETS = ("default", "thesis")
# sample_task's obstacle placements: the default (suite v3, the RL ids), suite v2's, an
# earlier fit, suite v1's
OBSTACLE_PLACEMENTS = ("close", "approach", "path", "segment")
DEFAULT_OBSTACLE_PLACEMENT = "close"
TARGET_DRAWS = 100  # point targets drawn before sample_task gives up placing an obstacle

# ---------------------------------------------------------------------- accepted ranges
# Chosen so that no accepted combination can overflow float64 anywhere in the cost (3.5)
# (tests/test_validation_props.py draws them): with every state entry |x_i| <= STATE_BOUND
# (the environment's largest divergence_limit) and lengths <= 100 m,
# w_final |x - x_final|^2 <= 1e12 * 9 * (2e8)^2 ~ 4e29, the gripper speed is <= 3e10 m/s,
# w_final |de/dt - v|^2 <= 2e33, the barrier w1 beta(s) <= 1e12 * 6 delta^-4 (r^2 + delta)^2
# <= 1e53 and w2 |u|^2 <= 1e12 * 3 * 1e12 (action_bound <= 1e6): all far below 1.8e308.
STATE_BOUND = DIVERGENCE_LIMIT  # |x_i| of a start or target state [rad, rad/s, N m]: 1e8
POINT_BOUND = 1e3  # |e_i| of a gripper target [m] (the workspace is within 300 m)
VELOCITY_BOUND = 1e3  # |v_i| of a gripper velocity target [m/s]
OBSTACLE_BOUND = 1e4  # |c_i| of an obstacle's centre and its radius r [m]
WEIGHT_MAX = 1e12  # w1, w2, w_final, w_twist
DELTA_RANGE = (1e-6, 1e2)  # obstacle_delta [m^2]
SUCCESS_RADIUS_MAX = 1e3  # m


@dataclass(frozen=True)
class Task:
    """One optimal control problem (3.5) on the arm.

    Attributes:
        name: task variant (one of :data:`TASK_NAMES`).
        x_start: start state ``x^1`` (9).
        terminal: ``q_final``.
        running: ``q`` (``None``: zero), weighted by ``w1``.
        w1, w2, w_final, w_twist: weights of ``q``, ``|u|^2``, ``q_final`` and Remark 6's term.
        target_point: gripper target ``e_final`` [m] (for ``reach_state``, the gripper of
            ``x_final``); used for ``distance`` / ``is_success`` and rendering.
        target_velocity: gripper velocity target [m/s] or ``None``.
        target_state: ``x_final`` for ``reach_state`` (else ``None``).
        obstacle: ``(cx, cy, r)`` or ``None``.
        success_radius: ``is_success`` when the final gripper is this close to the target [m].

    Every field is checked when a task is made, and again by :meth:`replace` (``ValueError``
    naming the field, the value and the accepted range; a ``bool`` or ``str`` is not a
    number). Accepted: ``w1, w_final, w_twist`` in ``[0, 1e12]``, ``w2`` in ``(0, 1e12]``;
    every entry of ``x_start`` and ``target_state`` within ``+-1e8`` (:data:`STATE_BOUND`);
    ``target_point`` within ``+-1e3`` m; ``target_velocity`` within ``+-1e3`` m/s; an
    ``obstacle``'s centre within ``+-1e4`` m and its radius in ``(0, 1e4]`` m;
    ``success_radius`` in ``(0, 1e3]`` m; the parameters of the built-in cost terms in the
    same ranges (their barrier's ``delta`` in ``[1e-6, 1e2]`` m^2). In these ranges every
    cost (3.5) of a state with entries within ``+-1e8`` is finite.
    Whether the target is reachable and the start and target lie outside the obstacle
    depends on the arm: :func:`check_task`.
    """

    name: str
    x_start: tuple[float, ...]
    terminal: CostTerm
    running: CostTerm | None
    w1: float
    w2: float
    w_final: float
    w_twist: float
    target_point: tuple[float, float]
    target_velocity: tuple[float, float] | None = None
    target_state: tuple[float, ...] | None = None
    obstacle: tuple[float, float, float] | None = None
    success_radius: float = 0.05
    preset: str = "default"
    _twist: TwistPenalty = field(default_factory=TwistPenalty, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str):
            raise ArgumentTypeError(f"Task name must be a str, got {self.name!r}")
        check_choice(self.preset, "preset", PRESETS)
        for attr, optional in (("terminal", False), ("running", True)):
            term = getattr(self, attr)
            if not (isinstance(term, CostTerm) or (optional and term is None)):
                raise ArgumentTypeError(f"Task.{attr} must be a CostTerm"
                                        f"{' or None' if optional else ''}, got {term!r}")
        if not isinstance(self._twist, TwistPenalty):
            raise ArgumentTypeError(f"Task._twist must be a TwistPenalty, got {self._twist!r}")
        setattr_ = object.__setattr__
        for name in ("w1", "w2", "w_final", "w_twist"):
            setattr_(self, name, _check_weight(getattr(self, name), name, positive=name == "w2"))
        setattr_(self, "success_radius", check_real(
            self.success_radius, "success_radius", 0.0, SUCCESS_RADIUS_MAX, lo_open=True))
        setattr_(self, "x_start", check_vector(self.x_start, "x_start", 9, STATE_BOUND))
        setattr_(self, "target_point", check_vector(self.target_point, "target_point", 2,
                                                    POINT_BOUND, "m"))
        if self.target_velocity is not None:
            setattr_(self, "target_velocity", check_vector(
                self.target_velocity, "target_velocity", 2, VELOCITY_BOUND, "m/s"))
        if self.target_state is not None:
            setattr_(self, "target_state", check_vector(self.target_state, "target_state", 9,
                                                        STATE_BOUND))
        if self.obstacle is not None:
            setattr_(self, "obstacle", _check_obstacle(self.obstacle))
        for attr in ("terminal", "running"):
            _check_term(getattr(self, attr), f"Task.{attr}")
        try:
            self.cost_spec  # noqa: B018 - pack now: a cost without a cost vector fails here
        except NotImplementedError as exc:
            raise ArgumentTypeError(f"Task: {exc}; a cost term needs a cost-vector form "
                                    f"(the built-in terms of arm_env.costs)") from exc
        except ValueError as exc:
            raise ValueError(f"Task: {exc}") from exc

    # ------------------------------------------------------------------ cost (3.5)
    @functools.cached_property
    def cost_spec(self) -> np.ndarray:
        """The task's cost (3.5) packed (:mod:`arm_env.costs`, read-only): row ``RUNNING`` is
        the running cost vector ``w1 q + w_twist <x, Qhat x>`` with the effort ``w2 |u|^2``
        (slot ``W_EFFORT``), row ``TERMINAL`` the terminal one ``w_final q_final``. Shape
        ``(2, SPEC_SIZE)``; the vector environment stacks these of its tasks."""
        running = pack([(self.running, self.w1), (self._twist, self.w_twist)], effort=self.w2)
        terminal = pack([(self.terminal, self.w_final)])
        spec = np.stack(np.broadcast_arrays(running, terminal), axis=-2)
        spec.flags.writeable = False
        return spec

    @property
    def running_spec(self) -> np.ndarray:
        """Running cost vector, with the effort: ``cost_spec[RUNNING]``."""
        return self.cost_spec[..., RUNNING, :]

    @property
    def terminal_spec(self) -> np.ndarray:
        """Terminal cost vector: ``cost_spec[TERMINAL]``."""
        return self.cost_spec[..., TERMINAL, :]

    def running_cost(self, params: ArmParams, x: np.ndarray) -> np.ndarray:
        """``w1 q(x) + w_twist <x, Qhat x>`` (not yet multiplied by ``dt``)."""
        return self.running_derivatives(params, x, order=0)[0]

    def running_derivatives(self, params: ArmParams, x: np.ndarray, order: int = 2,
                            gauss_newton: bool = False, scale: float = 1.0):
        """Value, gradient and Hessian of the running state cost (without ``dt``).

        ``gauss_newton``: positive semi-definite Hessians (see :class:`CostTerm`). ``scale``
        multiplies all three (the solver passes ``dt``), saving a pass over the arrays."""
        return cost_derivatives(params, self.running_spec, x, order, gauss_newton, scale)

    def terminal_cost(self, params: ArmParams, x: np.ndarray) -> np.ndarray:
        """``w_final q_final(x)``."""
        return self.terminal_derivatives(params, x, order=0)[0]

    def terminal_derivatives(self, params: ArmParams, x: np.ndarray, order: int = 2,
                             gauss_newton: bool = False):
        """Value, gradient and Hessian of ``w_final q_final``."""
        return cost_derivatives(params, self.terminal_spec, x, order, gauss_newton)

    def effort_cost(self, u: np.ndarray) -> np.ndarray:
        """``w2 |u|^2`` (not yet multiplied by ``dt``), the torque-change effort (2.5)."""
        return effort_derivatives(self.running_spec, u, order=0)[0]

    def effort_derivatives(self, u: np.ndarray, order: int = 2, scale: float = 1.0):
        """Value, gradient ``l_u`` and Hessian ``l_uu`` of ``w2 |u|^2`` (times ``scale``)."""
        return effort_derivatives(self.running_spec, u, order, scale)

    def cost_terms(self, params: ArmParams, states: np.ndarray, controls: np.ndarray):
        """Parts of ``J`` (3.5) for a trajectory: dict of ``terminal``, ``running``, ``effort``.

        ``states`` has shape ``(..., N + 1, 9)`` and ``controls`` ``(..., N, 3)``.
        """
        states = np.asarray(states, dtype=np.float64)
        dt = params.dt
        return {
            "terminal": self.terminal_cost(params, states[..., -1, :]),
            "running": self.running_cost(params, states[..., :-1, :]).sum(-1) * dt,
            "effort": self.effort_cost(controls).sum(-1) * dt,
        }

    def total_cost(self, params: ArmParams, states: np.ndarray, controls: np.ndarray):
        """``J`` (3.5) of a trajectory."""
        parts = self.cost_terms(params, states, controls)
        return parts["terminal"] + parts["running"] + parts["effort"]

    # ------------------------------------------------------------------ goal and success
    def distance(self, params: ArmParams, x: np.ndarray) -> np.ndarray:
        """Distance of the gripper from ``target_point`` [m]."""
        d = gripper_position(params, x) - np.asarray(self.target_point)
        return np.sqrt((d * d).sum(-1))

    def speed_error(self, params: ArmParams, x: np.ndarray) -> np.ndarray | None:
        """``|de^3/dt - v_final|`` [m/s], or ``None`` without a velocity target."""
        if self.target_velocity is None:
            return None
        d = gripper_velocity(params, x) - np.asarray(self.target_velocity)
        return np.sqrt((d * d).sum(-1))

    def obstacle_clearance(self, params: ArmParams, x: np.ndarray) -> np.ndarray | None:
        """Distance of the gripper from the obstacle's circle (negative inside) [m]."""
        if self.obstacle is None:
            return None
        cx, cy, r = self.obstacle
        d = gripper_position(params, x) - np.array([cx, cy])
        return np.sqrt((d * d).sum(-1)) - r

    def goal(self) -> np.ndarray:
        """Goal vector for goal-conditioned observations (:data:`GOAL_DIM` values).

        Point tasks: ``[e_x, e_y, v_x, v_y, c_x, c_y, r]`` (gripper target, target gripper
        velocity, obstacle; absent parts are zero). ``reach_state``, whose target is a whole
        state (4.14): ``[theta_final (3), dtheta_final (3), 0]``; its target torques are not
        in the goal (:func:`sample_task` draws them zero; a task with non-zero ones is not
        fully observed by a goal observation, docs/tasks.md#the-environments-reward).
        """
        if self.name == "reach_state":
            return np.array([*self.target_state[:6], 0.0], dtype=np.float64)
        v = self.target_velocity or (0.0, 0.0)
        o = self.obstacle or (0.0, 0.0, 0.0)
        return np.array([*self.target_point, *v, *o], dtype=np.float64)

    # ------------------------------------------------------------------ (de)serialization
    def to_dict(self) -> dict[str, Any]:
        """The task as JSON-able :func:`make_task` arguments (``name`` included): the inverse
        of :meth:`from_dict` for every task :func:`make_task` builds. The format of
        ``train/eval_suite_v1.json``; ``obstacle_delta`` only where it is not the default."""
        d: dict[str, Any] = {"name": self.name, "preset": self.preset,
                             "x_start": list(self.x_start), "w1": self.w1, "w2": self.w2,
                             "w_final": self.w_final, "w_twist": self.w_twist,
                             "success_radius": self.success_radius}
        if self.name == "reach_state":
            d["target_state"] = list(self.target_state)
        else:
            d["target"] = list(self.target_point)
        if self.target_velocity is not None:
            d["target_velocity"] = list(self.target_velocity)
        if self.obstacle is not None:
            d["obstacle"] = list(self.obstacle)
        delta = getattr(self.running, "delta", OBSTACLE_DELTA)
        if delta != OBSTACLE_DELTA:
            d["obstacle_delta"] = delta
        return d

    @classmethod
    def from_dict(cls, d: Any, params: ArmParams | None = None) -> Task:
        """The task of :meth:`to_dict`'s ``d``, built and checked by :func:`make_task` (against
        ``params``, default :class:`ArmParams`); ``ValueError`` for a malformed ``d``."""
        if not isinstance(d, dict) or not isinstance(d.get("name"), str):
            raise ArgumentTypeError(f"a task dict needs a 'name' (str), got {d!r}")
        kwargs = dict(d)
        return make_task(kwargs.pop("name"), params, **kwargs)

    def replace(self, **changes: Any) -> Task:
        """A copy with some fields changed (``dataclasses.replace``): every field is checked
        again and the cost vectors are those of the new fields. Whether the new task fits an
        arm (reachable target, start outside the obstacle) is :func:`check_task`'s."""
        return dataclasses.replace(self, **changes)


GOAL_DIM = 7


# ---------------------------------------------------------------------- validation
# parameters of the built-in cost terms (their cost-vector slots) and their accepted ranges
_TERM_PARAMETERS = (
    (STATE, "state target x_final", -STATE_BOUND, STATE_BOUND, False),
    (POINT, "gripper target", -POINT_BOUND, POINT_BOUND, False),
    (VELOCITY, "gripper velocity target", -VELOCITY_BOUND, VELOCITY_BOUND, False),
    (CENTER, "obstacle centre", -OBSTACLE_BOUND, OBSTACLE_BOUND, False),
    (RADIUS, "obstacle radius", 0.0, OBSTACLE_BOUND, True),
    (DELTA, "obstacle delta", DELTA_RANGE[0], DELTA_RANGE[1], False),
)


def _check_term(term: CostTerm | None, where: str) -> None:
    """Check the parameters of a cost term (also stacked ones) against
    :data:`_TERM_PARAMETERS` (a term without a cost-vector form is refused by
    :attr:`Task.cost_spec`)."""
    if term is None:
        return
    try:
        slots = term._slots(1.0)
    except NotImplementedError:
        return
    for slot, value in slots:
        for known, what, lo, hi, lo_open in _TERM_PARAMETERS:
            if slot != known:
                continue
            try:
                arr = np.asarray(value, dtype=np.float64)
            except (TypeError, ValueError) as exc:
                raise ArgumentTypeError(f"{where}: the {what} must be real numbers, got "
                                        f"{value!r}") from exc
            ok = np.isfinite(arr) & (arr <= hi) & ((arr > lo) if lo_open else (arr >= lo))
            if not np.all(ok):
                raise ValueError(f"{where}: the {what} must be finite and "
                                 f"{range_text(lo, hi, lo_open=lo_open)}, got {value!r}")


def _check_obstacle(value: Any) -> tuple[float, float, float]:
    """``(cx, cy, r)``: finite, centre within ``+-1e4`` m, radius in ``(0, 1e4]`` m."""
    obs = check_vector(value, "obstacle", 3, OBSTACLE_BOUND, "m")
    if obs[2] <= 0:
        raise ValueError(f"obstacle radius must be > 0, got {obs[2]}")
    return obs


def workspace_radii(params: ArmParams) -> tuple[float, float]:
    """Inner and outer radius of the gripper's workspace annulus [m]."""
    l1, l2, l3 = params.lengths
    inner = max(0.0, l3 - l1 - l2, l1 - l2 - l3, l2 - l1 - l3)
    return inner, l1 + l2 + l3


def check_reachable(params: ArmParams, point: tuple[float, float], name: str = "target") -> None:
    """Raise ``ValueError`` when ``point`` lies outside the workspace annulus."""
    inner, outer = workspace_radii(params)
    r = math.hypot(*point)
    if not (inner <= r <= outer):
        raise ValueError(
            f"unreachable {name} {point}: its distance {r:.3f} m from the shoulder must lie in "
            f"[{inner:.3f}, {outer:.3f}] m (the arm's workspace)"
        )


def check_task(task: Task, params: ArmParams) -> None:
    """The checks of a task against an arm, the same wherever a task enters (``make_task``,
    the environment's ``task=`` and ``reset(options=...)``, including ``x_start``):

    * the gripper target lies in the arm's workspace (except ``reach_state``, whose target is
      a state);
    * with an obstacle: neither the target nor the start gripper ``e^3(x_start)`` (2.1) lies
      inside it (the barrier of §6.2 assumes a start outside).

    Raises ``ValueError``; the fields themselves are checked by :class:`Task`.
    """
    if not isinstance(task, Task):
        raise ArgumentTypeError(f"task must be an arm_env.tasks.Task, got {task!r}")
    if not isinstance(params, ArmParams):
        raise ArgumentTypeError(f"params must be an arm_env.params.ArmParams, got {params!r}")
    point = task.target_point
    if task.name != "reach_state":
        check_reachable(params, point)
    obs = task.obstacle
    if obs is None:
        return
    if math.hypot(point[0] - obs[0], point[1] - obs[1]) <= obs[2]:
        raise ValueError(f"target {point} lies inside the obstacle {obs}")
    start = gripper_position(params, np.asarray(task.x_start))
    if math.hypot(start[0] - obs[0], start[1] - obs[1]) <= obs[2]:
        raise ValueError(f"the start gripper {tuple(round(float(v), 3) for v in start)} lies "
                         f"inside the obstacle {obs}")


def _check_weight(value: Any, name: str, positive: bool = False) -> float:
    """A weight of (3.5): a real number in ``[0, 1e12]`` (``(0, 1e12]`` if ``positive``)."""
    return check_real(value, name, 0.0, WEIGHT_MAX, lo_open=positive)


# ---------------------------------------------------------------------- defaults
# Weights chosen so that the optimal controller reaches each default target (README, "Tasks").
DEFAULT_WEIGHTS: dict[str, dict[str, float]] = {
    "reach_state": {"w_final": 1e4, "w2": 1e-2, "w1": 0.0},
    "reach_point": {"w_final": 1000.0, "w2": 1e-2, "w1": 0.0},
    "reach_speed": {"w_final": 1000.0, "w2": 1e-2, "w1": 0.0},
    "obstacle": {"w_final": 1000.0, "w2": 1e-2, "w1": 1e-2},
    "obstacle_less": {"w_final": 1000.0, "w2": 1e-2, "w1": 1e-4},
}
# The thesis as written: w_final = 1, w2 = 1e-2 (Appendix A); w1 is "??" there.
THESIS_WEIGHTS: dict[str, dict[str, float]] = {
    name: {**w, "w_final": 1.0, "w2": 1e-2} for name, w in DEFAULT_WEIGHTS.items()
}
DEFAULT_TARGET_POINT = (1.6, 1.2)
DEFAULT_TARGET_VELOCITY = (-1.0, 1.0)
DEFAULT_OBSTACLE = (1.9, -0.6, 0.3)
OBSTACLE_DELTA = 0.02


def make_task(
    name: str = "reach_point",
    params: ArmParams | None = None,
    *,
    preset: str = "default",
    x_start: Any = None,
    target: Any = None,
    target_state: Any = None,
    target_velocity: Any = None,
    obstacle: Any = None,
    w1: float | None = None,
    w2: float | None = None,
    w_final: float | None = None,
    w_twist: float | None = None,
    obstacle_delta: float = OBSTACLE_DELTA,
    success_radius: float = 0.05,
) -> Task:
    """Build a named task instance; unspecified parts take the documented defaults.

    Args:
        name: one of :data:`TASK_NAMES`.
        params: arm parameters (only used to check reachability).
        preset: ``"default"`` (weights with which the optimum reaches the target) or
            ``"thesis"`` (``w_final = 1``, ``w2 = 1e-2`` as the thesis states).
        x_start: start state (9); default ``[-1.4]*3 + [0]*6`` (Appendix A).
        target: gripper target ``(x, y)`` [m] (point, speed and obstacle tasks).
        target_state: ``x_final`` (9) for ``reach_state``; default Fig. 3's.
        target_velocity: gripper velocity target [m/s] (``reach_speed``).
        obstacle: ``(cx, cy, r)`` [m] (obstacle tasks).
        w1, w2, w_final, w_twist: override the preset's weights.
    """
    check_choice(name, "task", TASK_NAMES)
    check_choice(preset, "preset", PRESETS)
    params = _check_params(params)
    weights = dict((THESIS_WEIGHTS if preset == "thesis" else DEFAULT_WEIGHTS)[name])
    for key, val in (("w1", w1), ("w2", w2), ("w_final", w_final)):
        if val is not None:
            weights[key] = val
    w2_ = _check_weight(weights["w2"], "w2", positive=True)
    wf = _check_weight(weights["w_final"], "w_final")
    w1_ = _check_weight(weights["w1"], "w1")
    default_twist = 0.0 if name == "reach_state" else TWIST_WEIGHT
    wt = _check_weight(default_twist if w_twist is None else w_twist, "w_twist")
    xs = check_vector(x_start if x_start is not None else THETA_START + (0.0,) * 6, "x_start",
                      9, STATE_BOUND)
    succ = check_real(success_radius, "success_radius", 0.0, SUCCESS_RADIUS_MAX, lo_open=True)

    if name == "reach_state":
        if target is not None or target_velocity is not None or obstacle is not None:
            raise ValueError("reach_state takes target_state=, not target/target_velocity/obstacle")
        xf = check_vector(
            target_state if target_state is not None
            else FIG3_THETA_FINAL + FIG3_DTHETA_FINAL + (0.0,) * 3, "target_state", 9,
            STATE_BOUND)
        point = tuple(float(v) for v in gripper_position(params, np.asarray(xf)))
        task = Task(name, xs, StateError(xf), None, 0.0, w2_, wf, wt, point,
                    target_state=xf, success_radius=succ, preset=preset)
        check_task(task, params)
        return task

    if target_state is not None:
        raise ValueError(f"{name} takes target=(x, y), not target_state=")
    point = check_vector(DEFAULT_TARGET_POINT if target is None else target, "target", 2)
    check_reachable(params, point)
    velocity = None
    terminal: CostTerm = GripperPointError(point)
    if name == "reach_speed":
        velocity = check_vector(
            DEFAULT_TARGET_VELOCITY if target_velocity is None else target_velocity,
            "target_velocity", 2, VELOCITY_BOUND, "m/s")
        terminal = SumOfTerms((terminal, GripperVelocityError(velocity)))
    elif target_velocity is not None:
        raise ValueError(f"{name} takes no target_velocity (use task='reach_speed')")
    running = None
    obs = None
    if name in ("obstacle", "obstacle_less"):
        obs = _check_obstacle(DEFAULT_OBSTACLE if obstacle is None else obstacle)
        delta = check_real(obstacle_delta, "obstacle_delta", *DELTA_RANGE)
        running = ObstacleBarrier((obs[0], obs[1]), obs[2], delta)
    elif obstacle is not None:
        raise ValueError(f"{name} takes no obstacle (use task='obstacle')")
    else:
        w1_ = 0.0
    task = Task(name, xs, terminal, running, w1_, w2_, wf, wt, point,
                target_velocity=velocity, obstacle=obs, success_radius=succ, preset=preset)
    check_task(task, params)
    return task


def _check_params(params: Any) -> ArmParams:
    if params is None:
        return ArmParams()
    if not isinstance(params, ArmParams):
        raise ArgumentTypeError(f"params must be an arm_env.params.ArmParams or None, got "
                                f"{params!r}")
    return params


# ---------------------------------------------------------------------- random tasks
def _segment_obstacle(params: ArmParams, xs: np.ndarray, target: tuple[float, float],
                      rng: np.random.Generator, outer: float) -> tuple[float, float, float]:
    """Suite v1's ``"segment"`` placement (:func:`sample_task`), or :class:`PlacementError`."""
    start = gripper_position(params, xs)
    margin = outer / 30  # 0.1 m for the default arm
    for _ in range(1000):
        frac, r = rng.uniform(0.35, 0.65), rng.uniform(outer * 5 / 100, outer * 10 / 100)
        c = start + frac * (np.asarray(target) - start)
        if (np.hypot(*(start - c)) > r + margin
                and np.hypot(*(np.asarray(target) - c)) > r + margin):
            return float(c[0]), float(c[1]), float(r)
    raise PlacementError(f"could not place an obstacle between the start gripper "
                         f"{tuple(float(v) for v in start)} and the target {target} in 1000 draws")


def sample_task(name: str, rng: np.random.Generator, params: ArmParams | None = None,
                preset: str = "default", *, obstacle_placement: str = DEFAULT_OBSTACLE_PLACEMENT,
                **overrides: Any) -> Task:
    """Draw a task instance from the documented distribution (docs/tasks.md#random-tasks).

    * start: ``theta_i = -1.4 + U(-0.2, 0.2)``, ``dtheta = tau = 0``;
    * ``reach_state``: ``theta_final = Fig. 3 + U(-0.3, 0.3)``,
      ``dtheta_final = -5 + U(-1, 1)``, ``tau_final = 0``;
    * point targets: polar, radius ``U(0.4, 0.9)`` times the arm's reach (``U(1.2, 2.7)`` m for
      the default arm; at least 5 % of the reach outside the inner workspace radius), angle
      ``U(-pi/3, pi/2)`` from ``+x``;
    * ``reach_speed``: velocity of norm ``U(0, 2)`` m/s in a uniform direction;
    * obstacles (``obstacle_placement="close"``, the default, suite v3 and the RL ids): on a
      cheap approximation of the barrier-free optimal path, near its end where the
      near-optimal paths converge, so the obstacle changes the optimum
      (:func:`arm_env.placement.place_obstacle`; radius ``U(1/12, 1/9)`` times the reach,
      the circle's edge 0-0.075 m beyond the least clearance from the target; start and
      target at least ``r + reach / 30`` outside; ``results/obstacle_relevance.md``).
      ``"approach"`` (suite v2): radius ``U(1/15, 1/10)`` times the reach, the edge 0.05-0.2 m
      beyond that clearance. ``"path"``: the
      centre at ``u ~ U(0.4, 0.5)`` of the way (an earlier fit). ``"segment"`` is the placement
      of suite v1: centre on the straight segment from the start gripper to the target at a
      fraction ``U(0.35, 0.65)`` of it, radius ``U(0.05, 0.1)`` times the reach
      (``U(0.15, 0.3)`` m), redrawn until the start and the target are at least
      ``r + reach / 30`` (``r + 0.1`` m) outside it; the optimum often passes it by.

    Keyword ``overrides`` (e.g. ``w_final``) are passed to :func:`make_task`.
    """
    check_choice(name, "task", TASK_NAMES)
    check_choice(obstacle_placement, "obstacle_placement", OBSTACLE_PLACEMENTS)
    if not isinstance(rng, np.random.Generator):
        raise ArgumentTypeError(f"rng must be a numpy.random.Generator, got {rng!r}")
    params = _check_params(params)
    theta0 = np.asarray(THETA_START) + rng.uniform(-0.2, 0.2, 3)
    xs = np.concatenate([theta0, np.zeros(6)])
    if name == "reach_state":
        xf = np.concatenate([np.asarray(FIG3_THETA_FINAL) + rng.uniform(-0.3, 0.3, 3),
                             np.asarray(FIG3_DTHETA_FINAL) + rng.uniform(-1, 1, 3), np.zeros(3)])
        return make_task(name, params, preset=preset, x_start=xs, target_state=xf, **overrides)
    inner, outer = (round(r, 12) for r in workspace_radii(params))
    for _ in range(TARGET_DRAWS):  # a target too close to the start for an obstacle: redrawn
        radius = rng.uniform(max(outer * 4 / 10, inner + outer / 20), outer * 9 / 10)
        angle = rng.uniform(-np.pi / 3, np.pi / 2)
        target = (radius * np.cos(angle), radius * np.sin(angle))
        kwargs: dict[str, Any] = {}
        if name == "reach_speed":
            speed, direction = rng.uniform(0.0, 2.0), rng.uniform(-np.pi, np.pi)
            kwargs["target_velocity"] = (speed * np.cos(direction), speed * np.sin(direction))
        if name not in ("obstacle", "obstacle_less"):
            break
        try:
            kwargs["obstacle"] = (
                place_obstacle(params, xs, target, rng, placement=obstacle_placement)
                if obstacle_placement != "segment" else _segment_obstacle(params, xs, target,
                                                                          rng, outer))
            break
        except PlacementError:
            continue
    else:
        raise PlacementError(f"no target of the {TARGET_DRAWS} drawn from start {list(xs[:3])} "
                             f"leaves room for an obstacle")
    return make_task(name, params, preset=preset, x_start=xs, target=target, **kwargs,
                     **overrides)
