r"""The problems the thesis reproduction solves (thesis Fig. 2-9), and their solutions.

For every figure the thesis's problem is solved with its own algorithm, iLQR (§4) stopped by
rule (4.1) ``|J(ubar) - J(ubar + du)| < eps``, ``eps = 1e-2`` (:func:`thesis_config`), from
zero control (4.15) and from every warm start (§5; the thesis's recipe and our tuned one, one
per IK branch for the §6 tasks), and by the expert (:func:`solve_expert`, the best of many
starts, polished to a stationary point) for the reference optimum; Fig. 2 is a free fall
(3.4). :mod:`arm_env.baselines.reproduction_notes` and
:mod:`arm_env.baselines.reproduction_markdown` put the results into words and tables.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from arm_env.baselines.expert import DEFAULT_METHODS, solve_expert
from arm_env.baselines.ilqr import ILQRConfig, ILQRSolution, solve
from arm_env.baselines.warm_start import best_warm_start, warm_starts
from arm_env.kernels import energy, rollout
from arm_env.params import ArmParams
from arm_env.tasks import Task, make_task

FULL_DT = 1e-3
QUICK_DT = 1e-2
THESIS_EPS = 1e-2
RECIPES = ("thesis", "tuned")


@dataclass(frozen=True)
class Setup:
    """One problem of the reproduction: a task in an inertia convention and weight preset.

    Attributes:
        key: short name used in file names (``"thesis"``, ``"default"``, or the task name).
        task_name: one of :data:`arm_env.tasks.TASK_NAMES`.
        inertia: ``"thesis"`` or ``"physical"`` (:class:`ArmParams`).
        preset: ``"thesis"`` or ``"default"`` (:func:`make_task`).
    """

    key: str
    task_name: str
    inertia: str
    preset: str

    @property
    def label(self) -> str:
        """Human-readable name of the setup."""
        if self.task_name == "reach_state":
            return ("thesis setup (inertia thesis, preset thesis)" if self.key == "thesis"
                    else "our setup (inertia physical, preset default)")
        return f"{self.task_name} (inertia {self.inertia}, preset {self.preset})"


REACH_STATE_SETUPS = (Setup("thesis", "reach_state", "thesis", "thesis"),
                      Setup("default", "reach_state", "physical", "default"))
POINT_FIGURES = (("6", "reach_point"), ("7", "reach_speed"), ("8", "obstacle"),
                 ("9", "obstacle_less"))


def thesis_config(**changes: object) -> ILQRConfig:
    """iLQR as the thesis runs it: no second-order dynamics term, stop rule (4.1) with
    ``eps = 1e-2``, history kept."""
    base: dict[str, object] = {"stop": "thesis", "eps": THESIS_EPS, "keep_history": True,
                               "second_order": False}
    base.update(changes)
    return ILQRConfig(**base)  # type: ignore[arg-type]


@dataclass
class Problem:
    """All runs of one setup.

    Attributes:
        setup: which problem.
        task, params: the task instance and arm parameters.
        runs: iLQR solutions by start: ``"zeros"`` and ``"<recipe>:<branch>"``
            (``thesis:warm``, ``tuned:warm_up``, ...), each with ``state_history``.
        expert: :func:`solve_expert`'s solution (the reference optimum).
        thesis_pick: the start the thesis's pipeline uses, the thesis-recipe warm start of lowest
            ``J`` (:func:`best_warm_start`).
        initial_costs: ``J`` of each start's initial control.
        ddp: our default solver (DDP's second-order term) from zeros, same stop rule (4.1).
    """

    setup: Setup
    task: Task
    params: ArmParams
    runs: dict[str, ILQRSolution]
    expert: ILQRSolution
    thesis_pick: str
    initial_costs: dict[str, float] = field(default_factory=dict)
    ddp: ILQRSolution | None = None


def solve_problem(setup: Setup, dt: float, quick: bool = False) -> Problem:
    """Run iLQR (rule (4.1)) from zeros and every warm start, and the expert, on ``setup``."""
    params = ArmParams(inertia=setup.inertia, dt=dt)
    task = make_task(setup.task_name, params, preset=setup.preset)
    config = thesis_config()
    runs: dict[str, ILQRSolution] = {"zeros": solve(task, params, None, config, start="zeros")}
    for recipe in RECIPES:
        for branch, u in warm_starts(task, params, recipe=recipe).items():
            if np.all(np.isfinite(u)):
                key = f"{recipe}:{branch}"
                runs[key] = solve(task, params, u, config, start=key)
    pick, _ = best_warm_start(task, params, recipe="thesis")
    methods = ("ddp",) if quick else DEFAULT_METHODS
    expert = solve_expert(task, params, methods=methods)
    initial = {k: float(s.cost_history[0]) for k, s in runs.items()}
    ddp = solve(task, params, None, thesis_config(second_order=True, keep_history=False),
                start="zeros/ddp")
    return Problem(setup, task, params, runs, expert, f"thesis:{pick}", initial, ddp)


@dataclass
class FreeFall:
    """Fig. 2: zero-torque motion from ``theta = dtheta = tau = 0`` in each convention."""

    params: dict[str, ArmParams]
    states: dict[str, np.ndarray]

    def energy_change(self, key: str) -> tuple[float, float]:
        """Mechanical energy (2.2) at ``t = 0`` and ``t = t_final`` [J]."""
        e = energy(self.params[key], self.states[key][[0, -1]])
        return float(e[0]), float(e[1])


def free_fall(dt: float) -> FreeFall:
    """Simulate Fig. 2 with (3.4): ``u = 0`` from rest at ``theta = 0`` for 1 s."""
    params = {k: ArmParams(inertia=k, dt=dt) for k in ("thesis", "physical")}
    states = {k: rollout(p, np.zeros(9), np.zeros((p.n_steps, 3))) for k, p in params.items()}
    return FreeFall(params, states)

