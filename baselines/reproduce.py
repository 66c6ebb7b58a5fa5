r"""Reproduce the thesis's figures 2-9: ``results/reproduction.md`` and its PNGs.

For every figure the thesis's problem is solved with its own algorithm, iLQR (§4) stopped by
rule (4.1) ``|J(ubar) - J(ubar + du)| < eps``, ``eps = 1e-2`` (``ILQRConfig(stop="thesis")``),
from zero control (4.15) and from every warm start (§5; the thesis's recipe and our tuned one,
one per IK branch for the §6 tasks), and compared with the expert (:func:`solve_expert`, the
best of many starts, polished to a stationary point). For each run the table gives the
iterations, ``J`` (3.5) with its terminal, running and effort parts and the final gripper
error.

* Fig. 2 — free fall from ``theta = 0`` for 1 s (picture only; energy drift of (3.4)).
* Fig. 3-5 — the reach_state problem (4.14): once as the thesis states it (inertia convention
  ``"thesis"``, preset ``"thesis"``: ``w_final = 1``, ``w2 = 1e-2``) and once in ours
  (``"physical"``, preset ``"default"``). Fig. 3 is the run from zero control, Fig. 4 the run
  from the thesis's warm start, Fig. 5 the convergence of both (and of the tuned warm start).
* Fig. 6-9 — reach_point, reach_speed, obstacle, obstacle_less (physical, preset
  ``"default"``). The picture shows the thesis's pipeline: iLQR from the warm start (thesis
  recipe) of lowest ``J`` (§6.1).

Usage: ``arm-rod reproduce [--out results] [--quick]`` or :func:`reproduce`. ``quick`` uses
``dt = 1e-2``, only the thesis's setup of Fig. 3-5 and an expert without the Gauss-Newton
restarts, so it runs in seconds. Every file is written atomically (temporary file, then
``os.replace``).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from arm_env.atomic import write_text
from arm_env.baselines import plots
from arm_env.baselines.expert import DEFAULT_METHODS, solve_expert
from arm_env.baselines.ilqr import ILQRConfig, ILQRSolution, solve
from arm_env.baselines.warm_start import best_warm_start, warm_starts
from arm_env.dynamics import energy, gripper_position, gripper_velocity, rollout
from arm_env.params import ArmParams
from arm_env.tasks import Task, make_task

FULL_DT = 1e-3
QUICK_DT = 1e-2
THESIS_EPS = 1e-2
RECIPES = ("thesis", "tuned")
THESIS_ITERATIONS = {"3": {"zeros": 14}, "4": {"thesis:warm": 4},
                     "5": {"zeros": 14, "thesis:warm": 4}}
REPORT_NAME = "reproduction.md"


# --------------------------------------------------------------------------- problems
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


# --------------------------------------------------------------------------- formatting
def format_cost(value: float) -> str:
    """How every ``J`` and cost part is written in the report (5 significant digits)."""
    return f"{value:.5g}"


def format_cm(metres: float) -> str:
    """A distance in centimetres with two decimals."""
    return f"{metres * 100:.2f} cm"


def _vec(values: Sequence[float]) -> str:
    return "[" + ", ".join(f"{v:g}" for v in values) + "]"


def describe_parameters(problem: Problem) -> str:
    """Table cell: inertia convention, preset and weights, ``dt`` and the task's targets."""
    t, p = problem.task, problem.params
    parts = [f"inertia {p.inertia}", f"preset {t.preset}: w_final={t.w_final:g}, w2={t.w2:g}"]
    if t.running is not None:
        parts[-1] += f", w1={t.w1:g}"
    if t.w_twist:
        parts[-1] += f", w_twist={t.w_twist:g}"
    parts.append(f"dt={p.dt:g}")
    if t.target_state is not None:
        xf = t.target_state
        parts.append(f"θ_final={_vec(xf[:3])}, dθ_final={_vec(xf[3:6])}, τ_final=0")
    else:
        parts.append(f"target {_vec(t.target_point)} m")
    if t.target_velocity is not None:
        parts.append(f"speed {_vec(t.target_velocity)} m/s")
    if t.obstacle is not None:
        cx, cy, r = t.obstacle
        parts.append(f"obstacle centre ({cx:g}, {cy:g}), r={r:g} m")
    return "; ".join(parts)


def _run_cell(problem: Problem, prefix: str, shown: str | None) -> str:
    keys = [k for k in problem.runs if k == prefix or k.startswith(prefix + ":")]
    if not keys:
        return "—"
    cells = []
    for k in keys:
        s = problem.runs[k]
        branch = k.split(":", 1)[1].replace("warm_", "").replace("warm", "") if ":" in k else ""
        text = f"{s.iterations} it, J={format_cost(s.cost)}"
        if branch:
            text = f"{branch}: {text}"
        cells.append(f"**{text}**" if k == shown else text)
    return "<br>".join(cells)


def _min_clearance(task: Task, params: ArmParams, states: np.ndarray) -> float | None:
    c = task.obstacle_clearance(params, states)
    return None if c is None else float(np.min(c))


def _extra(problem: Problem, sol: ILQRSolution) -> str:
    """Task-specific quality of a solution: state error, speed error or obstacle clearance."""
    t, p, x = problem.task, problem.params, sol.states
    if t.target_state is not None:
        return f"‖x−x_final‖ = {np.linalg.norm(x[-1] - np.asarray(t.target_state)):.3g}"
    if t.target_velocity is not None:
        v = gripper_velocity(p, x[-1])
        return (f"speed error {t.speed_error(p, x[-1]):.3g} m/s "
                f"(v = ({v[0]:.2f}, {v[1]:.2f}))")
    c = _min_clearance(t, p, x)
    if c is not None:
        return f"min. clearance {format_cm(c)}"
    return ""


def _stop(sol: ILQRSolution) -> str:
    return {"thesis_eps": "(4.1)", "expected_decrease": "expected", "cost_change": "ΔJ",
            "max_iter": "max_iter"}.get(sol.stop_reason, sol.stop_reason)


def detail_table(problem: Problem) -> list[str]:
    """Markdown table of every run of ``problem`` and of the expert."""
    lines = ["| start | J of start | iterations | stop | J | terminal | running | effort | "
             "gripper error | other |", "|---|---|---|---|---|---|---|---|---|---|"]
    rows = [(k, s, problem.initial_costs.get(k)) for k, s in problem.runs.items()]
    rows.append((f"expert ({problem.expert.start})", problem.expert, None))
    for k, s, j0 in rows:
        t = s.cost_terms
        lines.append(
            f"| {k} | {format_cost(j0) if j0 is not None else '—'} | {s.iterations} | "
            f"{_stop(s)} | {format_cost(s.cost)} | {format_cost(t['terminal'])} | "
            f"{format_cost(t['running'])} | {format_cost(t['effort'])} | "
            f"{format_cm(s.final_distance)} | {_extra(problem, s)} |")
    return lines


# --------------------------------------------------------------------------- figures
@dataclass
class FigureRow:
    """One row of the summary table: a thesis figure reproduced on one problem."""

    figure: str
    problem: Problem
    shown: str | None
    image: str

    @property
    def thesis_iterations(self) -> str:
        """Iterations the thesis reports for this figure (``—`` where it gives none)."""
        given = THESIS_ITERATIONS.get(self.figure)
        if not given:
            return "—"
        names = {"zeros": "from zeros", "thesis:warm": "from warm start"}
        return "<br>".join(f"{n} {names[k]}" for k, n in given.items())


def _solution_png(out: Path, name: str, problem: Problem, key: str, title: str) -> str:
    sol = problem.runs[key]
    t = problem.task
    e = problem.expert
    better = e.cost < sol.cost * (1 - 1e-6)
    fig = plots.solution_figure(
        problem.params, sol.states, sol.state_history, title, target=t.target_point,
        velocity=t.target_velocity, obstacle=t.obstacle,
        target_state=None if t.target_state is None else np.asarray(t.target_state),
        expert_states=e.states if better else None,
        expert_label=f"expert optimum, J = {format_cost(e.cost)}")
    plots.save_figure(fig, out / name)
    return name


def _run_title(figure: str, problem: Problem, key: str) -> str:
    s = problem.runs[key]
    start = "zero control" if key == "zeros" else f"warm start {key}"
    return (f"Fig. {figure}: {problem.setup.label}\nfrom {start}: {s.iterations} iterations, "
            f"J = {format_cost(s.cost)}, gripper error {format_cm(s.final_distance)}")


def _convergence_png(out: Path, problems: Sequence[Problem]) -> str:
    panels = {}
    optimum = {}
    for pr in problems:
        panels[pr.setup.label] = {k: pr.runs[k].cost_history for k in pr.runs}
        if pr.ddp is not None:
            panels[pr.setup.label]["zeros, DDP (ours)"] = pr.ddp.cost_history
        optimum[pr.setup.label] = pr.expert.cost
    name = "fig5_convergence.png"
    plots.save_figure(plots.convergence_figure(panels, optimum), out / name)
    return name


def _free_fall_png(out: Path, ff: FreeFall) -> str:
    panels = {f"inertia {k}" + (" (the thesis's picture)" if k == "thesis" else ""):
              (ff.params[k], ff.states[k]) for k in ff.params}
    name = "fig2_free_fall.png"
    plots.save_figure(plots.free_fall_figure(panels), out / name)
    return name


# --------------------------------------------------------------------------- discrepancies
def _rel(a: float, b: float) -> float:
    return abs(a - b) / max(abs(b), 1e-12)


def _straight_path_hits(problem: Problem) -> bool:
    """Whether the straight segment from the start gripper to the target crosses the obstacle."""
    t, p = problem.task, problem.params
    if t.obstacle is None:
        return False
    a = gripper_position(p, np.asarray(t.x_start))
    b = np.asarray(t.target_point)
    c, r = np.asarray(t.obstacle[:2]), t.obstacle[2]
    s = np.clip(np.dot(c - a, b - a) / np.dot(b - a, b - a), 0.0, 1.0)
    return bool(np.linalg.norm(a + s * (b - a) - c) < r)


def reach_state_notes(problem: Problem) -> list[str]:
    """Discrepancies with the thesis for Fig. 3-5 on one setup, in words, with our numbers."""
    r, e = problem.runs, problem.expert
    z = r["zeros"]
    warm = r.get("thesis:warm")
    tuned = r.get("tuned:warm")
    notes = [f"From zero control rule (4.1) stops after **{z.iterations}** iterations "
             f"(thesis: 14)" + (f", from the thesis's warm start after **{warm.iterations}** "
                                f"(thesis: 4)" if warm else "")
             + (f", from the tuned warm start after **{tuned.iterations}**." if tuned else ".")]
    if warm is not None:
        j0z, j0w = problem.initial_costs["zeros"], problem.initial_costs["thesis:warm"]
        verdict = ("barely better than" if j0w < j0z and _rel(j0w, j0z) < 0.2 else
                   "better than" if j0w < j0z else "worse than")
        notes.append(f"The thesis-recipe warm start's initial J = {format_cost(j0w)} is "
                     f"{verdict} zero control's J = {format_cost(j0z)}"
                     + (f"; the tuned warm start starts at "
                        f"J = {format_cost(problem.initial_costs['tuned:warm'])}." if tuned
                        else "."))
    t = e.cost_terms
    reached = e.final_distance < problem.task.success_radius
    notes.append(
        f"The expert's optimum (J = {format_cost(e.cost)}: terminal {format_cost(t['terminal'])}"
        f", effort {format_cost(t['effort'])}) leaves the gripper "
        f"{format_cm(e.final_distance)} from the target posture's gripper"
        + (" — the target is reached." if reached else
           f" — with these weights the arm does **not** reach the target: lowering "
           f"|x − x_final|² further costs more effort w2 Σ|u|² dt than it saves (w_final = "
           f"{problem.task.w_final:g}, w2 = {problem.task.w2:g})."))
    ends = {k: s.cost for k, s in r.items()}
    spread = max(ends.values()) - min(ends.values())
    if spread > 1e-3 * abs(e.cost):
        notes.append("The starts end in different places: " + ", ".join(
            f"{k} J = {format_cost(v)}" for k, v in ends.items())
            + " (several local minima, or (4.1) firing on a plateau before convergence).")
    else:
        notes.append(f"All starts end within {spread / max(abs(e.cost), 1e-12):.1e} (relative) "
                     f"of each other and within {_rel(min(ends.values()), e.cost):.1e} of the "
                     f"expert: the same minimum.")
    return notes


def point_task_notes(figure: str, problem: Problem, free: Problem | None = None) -> list[str]:
    """What can and cannot be compared for Fig. 6-9, with our numbers.

    ``free``: the reach_point problem (same target, no obstacle), for the obstacle tasks.
    """
    s, e = problem.runs[problem.thesis_pick], problem.expert
    notes = [f"Thesis pipeline (iLQR from the thesis-recipe warm start of lowest J, "
             f"`{problem.thesis_pick}`): {s.iterations} iterations, J = {format_cost(s.cost)}, "
             f"{100 * (s.cost - e.cost) / abs(e.cost):+.1f} % from the expert's "
             f"J = {format_cost(e.cost)} (`{e.start}`); gripper error "
             f"{format_cm(s.final_distance)}."]
    best = min(problem.runs, key=lambda k: problem.runs[k].cost)
    if best != problem.thesis_pick:
        notes.append(f"The thesis's pick is not the start that ends lowest: `{best}` ends at "
                     f"J = {format_cost(problem.runs[best].cost)} (local minima; the warm "
                     f"start's own J does not predict where iLQR ends).")
    if problem.task.obstacle is not None:
        t, p = problem.task, problem.params
        text = (f"The straight segment from the start gripper to the target "
                f"{'crosses' if _straight_path_hits(problem) else 'misses'} the obstacle")
        if free is not None:
            c = _min_clearance(t, p, free.expert.states)
            text += (f"; the optimal path without obstacle (reach_point's expert) comes within "
                     f"{format_cm(c)} of its circle" if c is not None and c >= 0 else
                     f"; the optimal path without obstacle (reach_point's expert) enters it "
                     f"({format_cm(-(c or 0.0))} deep)")
        text += (f". With the barrier the expert's gripper stays "
                 f"{format_cm(_min_clearance(t, p, e.states) or 0.0)} from the circle at the "
                 f"closest (w1 = {t.w1:g}). The barrier acts on the gripper only: the rod may "
                 f"sweep through the disc.")
        clear = _min_clearance(t, p, e.states) or 0.0
        if clear > 0.1:
            text += (f" **The optimum does not skim the obstacle**: it takes another route "
                     f"(J {format_cost(free.expert.cost) if free else '?'} without obstacle "
                     f"→ {format_cost(e.cost)}) that stays {format_cm(clear)} away, so this "
                     f"default instance does not show avoidance in the thesis's sense.")
        notes.append(text)
    return notes


GENERAL_NOTES = (
    "The seed text of the thesis has no images, so the pictures can only be compared with the "
    "captions: the layout (left: poses fading with time on a uniform grid; right: gripper path "
    "at each iteration, earlier paler) follows them.",
    "Fig. 6-9 have no parameters in the thesis (weights, targets and obstacles are '??') and no "
    "iteration counts; the targets, obstacle and weights used are this project's decisions "
    "([docs/decisions.md, D4](../docs/decisions.md#d4-defaults-for-the-unspecified-parameters)),"
    " so only the qualitative behaviour is reproduced.",
    "Why iteration counts differ from the thesis's 14 and 4 (possible causes; the thesis gives "
    "too little to decide): (i) its expansion (4.3)-(4.6), (4.10) counts the control gradient "
    "twice ([docs/decisions.md, E1](../docs/decisions.md#e1-expansion-about-the-corrected-"
    "trajectory)); we use the consistent form, so our steps differ from its literal steps; "
    "(ii) the line-search factor gamma is not given (we use 0.5) and our regularization mu "
    "adapts; (iii) rule (4.1) is an absolute threshold |ΔJ| < 1e-2, so the count depends on the "
    "scale of J and fires on plateaus, more so at coarse dt; (iv) it is not said whether the "
    "stopping iteration is counted (we count every accepted step, the stopping one included).",
)


# --------------------------------------------------------------------------- report
@dataclass
class Reproduction:
    """Everything :func:`reproduce` computed and wrote."""

    out_dir: Path
    report: Path
    images: list[Path]
    rows: list[FigureRow]
    problems: dict[str, Problem]
    free_fall: FreeFall
    quick: bool
    time_s: float


def summary_table(rows: Sequence[FigureRow], ff: FreeFall, ff_image: str) -> list[str]:
    """The one-row-per-figure table (Fig. 2 first); the figure's own run is in bold."""
    lines = ["| Fig. | task | parameters | thesis iterations | ours from zeros | "
             "ours from thesis warm start | ours from tuned warm start | "
             "DDP from zeros (our default solver) | "
             "expert J (terminal + running + effort) | expert gripper error | picture |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    p = ff.params["thesis"]
    e0, e1 = ff.energy_change("thesis")
    g = gripper_position(p, ff.states["thesis"][-1])
    lines.append(f"| 2 | free fall | θ=0, dθ=0, τ=0, u=0 for {p.horizon:g} s; dt={p.dt:g} | — "
                 f"| — | — | — | — | — | — (gripper at t=1: ({g[0]:.2f}, {g[1]:.2f}) m, energy "
                 f"{e0:.3g} → {e1:.3g} J, inertia thesis) | [png]({ff_image}) |")
    for row in rows:
        pr = row.problem
        e = pr.expert
        t = e.cost_terms
        lines.append(
            f"| {row.figure} | {pr.setup.task_name}"
            f"{' (' + pr.setup.key + ' setup)' if pr.setup.task_name == 'reach_state' else ''} "
            f"| {describe_parameters(pr)} | {row.thesis_iterations} | "
            f"{_run_cell(pr, 'zeros', row.shown)} | {_run_cell(pr, 'thesis', row.shown)} | "
            f"{_run_cell(pr, 'tuned', row.shown)} | {_ddp_cell(pr)} | {format_cost(e.cost)} "
            f"({format_cost(t['terminal'])} + {format_cost(t['running'])} + "
            f"{format_cost(t['effort'])}) | {format_cm(e.final_distance)} | "
            f"[png]({row.image}) |")
    return lines


def _ddp_cell(pr: Problem) -> str:
    if pr.ddp is None:
        return "—"
    return f"{pr.ddp.iterations} it, J={format_cost(pr.ddp.cost)}"


def render_markdown(result: Reproduction, ff_image: str, conv_image: str) -> str:
    """The text of ``reproduction.md``."""
    rows = result.rows
    ff = result.free_fall
    dt = ff.params["thesis"].dt
    out: list[str] = [
        "# Reproduction of the thesis's figures 2-9",
        "",
        f"Generated by `arm-rod reproduce{' --quick' if result.quick else ''}` "
        f"(`arm_env.baselines.reproduce`), dt = {dt:g}"
        + (" (**quick mode**: coarse dt, fewer problems, numbers not comparable with the "
           "thesis)" if result.quick else "") + ".",
        "",
        "All iLQR runs are the thesis's algorithm (no second-order dynamics term) with its stop "
        "rule (4.1), |J(ū) − J(ū + δu)| < ε, ε = 1e-2 (`ILQRConfig(stop=\"thesis\", "
        "second_order=False)`), so that iteration counts are comparable with the thesis; the "
        "column \"DDP from zeros\" is our default solver (DDP's term `Σ v'_i f_i,xx` added to "
        "Q_xx) with the same stop rule. The expert (`solve_expert`: every start, DDP and "
        "Gauss-Newton iLQR, then polished with the `expected` stop rule) gives the reference "
        "optimum J*. \"it\" = accepted iterations; "
        "gripper error = distance of the final gripper from the target point (for reach_state, "
        "from the gripper of x_final). Bold: the run the figure shows.",
        "",
        "## Summary",
        "",
        *summary_table(rows, ff, ff_image),
        "",
        "## Fig. 2: free fall",
        "",
        f"![Fig. 2]({ff_image})",
        "",
    ]
    for key in ff.params:
        e0, e1 = ff.energy_change(key)
        out.append(f"* inertia {key}: mechanical energy {e0:.4g} J at t = 0, {e1:.4g} J at "
                   f"t = 1 s (explicit Euler (3.4) with dt = {dt:g} does not conserve it).")
    grip = {k: gripper_position(ff.params[k], ff.states[k][-1]) for k in ff.params}
    out += ["", "The thesis's caption gives only the start (the arm horizontal, at rest, no "
            "torque). At t = 1 s the gripper is at "
            + " and ".join(f"({g[0]:.2f}, {g[1]:.2f}) m with inertia {k}"
                           for k, g in grip.items()) + ".", ""]
    rs = [p for p in result.problems.values() if p.setup.task_name == "reach_state"]
    out += ["## Fig. 3-5: reach a target state (4.14)", ""]
    for pr in rs:
        out += [f"### {pr.setup.label}", "", f"Parameters: {describe_parameters(pr)}.", ""]
        for row in rows:
            if row.problem is pr and row.figure in ("3", "4"):
                out += [f"![Fig. {row.figure}, {pr.setup.key}]({row.image})", ""]
        out += detail_table(pr) + [""]
        out += [f"* {n}" for n in reach_state_notes(pr)] + [""]
    out += ["### Fig. 5: convergence", "", f"![Fig. 5]({conv_image})", "",
            "J of the reference at every iteration, from zero control and from each warm start "
            "(top, log y, dashed: the expert's J*) and its gap to J* (bottom).", ""]
    out += ["## Fig. 6-9: gripper tasks (§6)", ""]
    for row in rows:
        if row.figure in ("6", "7", "8", "9"):
            pr = row.problem
            out += [f"### Fig. {row.figure}: {pr.setup.task_name}", "",
                    f"Parameters: {describe_parameters(pr)}.", "",
                    f"![Fig. {row.figure}]({row.image})", ""]
            out += detail_table(pr) + [""]
            free = result.problems.get("reach_point")
            out += [f"* {n}" for n in point_task_notes(row.figure, pr, free)] + [""]
    out += ["## Discrepancies with the thesis", ""]
    thesis_rs = result.problems.get("reach_state/thesis")
    if thesis_rs is not None:
        z = thesis_rs.runs["zeros"]
        w = thesis_rs.runs.get("thesis:warm")
        e = thesis_rs.expert
        out.append(
            f"* **Iterations.** Fig. 3: thesis 14 from zero control, ours {z.iterations}; "
            f"Fig. 4: thesis 4 from its warm start, ours "
            f"{w.iterations if w else '—'} (thesis setup, dt = {dt:g}).")
        out.append(
            f"* **The thesis's weights do not reach the target.** With w_final = 1, w2 = 1e-2 "
            f"the optimum (J* = {format_cost(e.cost)}) ends {format_cm(e.final_distance)} from "
            f"the target gripper point with |x − x_final|² = "
            f"{format_cost(e.cost_terms['terminal'])}; our default preset (w_final = 1e4) is "
            + (f"what makes the arm arrive (expert gripper error "
               f"{format_cm(result.problems['reach_state/default'].expert.final_distance)})."
               if "reach_state/default" in result.problems else "meant to make the arm arrive."))
        if w is not None:
            j0 = thesis_rs.initial_costs
            saved = z.iterations - w.iterations
            verdict = "no" if saved <= max(2, 0.2 * z.iterations) else f"{saved}"
            out.append(
                f"* **The thesis's warm start saves {verdict} iterations** here "
                f"({w.iterations} vs {z.iterations} from zeros; thesis: 4 vs "
                f"14). As stated (w1hat = w2hat = 1e-2, no dt in the sums, P = I) its effort "
                f"sum over N = {thesis_rs.params.n_steps} steps dominates, so ([docs/decisions.md, "
                f"E7](../docs/decisions.md#e7-the-warm-start-as-stated-barely-moves-the-arm)) "
                f"the LQ "
                f"arm barely moves, and its initial J is "
                f"{format_cost(j0['thesis:warm'])} against {format_cost(j0['zeros'])} for zero "
                f"control. "
                f"The tuned recipe (exact on (3.4), the task's weights) needs "
                f"{thesis_rs.runs['tuned:warm'].iterations}.")
        out.append("* Fig. 4 and 5 refer to 'problem (??)' (a broken reference in the seed); we "
                   "read it as the Fig. 3 problem (4.14), as their captions suggest.")
    out += [f"* {n}" for n in GENERAL_NOTES]
    out += ["", f"Run time: {result.time_s:.0f} s.", ""]
    return "\n".join(out)


def _write_text(path: Path, text: str) -> None:
    """Write ``text`` atomically (:func:`arm_env.atomic.write_text`)."""
    write_text(path, text)


def reproduce(out_dir: str | os.PathLike[str] = "results", quick: bool = False,
              verbose: bool = False) -> Reproduction:
    """Solve the thesis's problems, draw Fig. 2-9 and write ``<out_dir>/reproduction.md``.

    Args:
        out_dir: output folder (created).
        quick: ``dt = 1e-2``, only the thesis's setup of Fig. 3-5, a cheaper expert (seconds).
        verbose: print progress.

    Returns:
        a :class:`Reproduction` with every solution, the rows and the written paths.
    """
    t0 = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    dt = QUICK_DT if quick else FULL_DT
    log = print if verbose else (lambda *a, **k: None)

    problems: dict[str, Problem] = {}
    for setup in REACH_STATE_SETUPS[:1] if quick else REACH_STATE_SETUPS:
        log(f"solving reach_state, {setup.label} ...", flush=True)
        problems[f"reach_state/{setup.key}"] = solve_problem(setup, dt, quick)
    for _, name in POINT_FIGURES:
        log(f"solving {name} ...", flush=True)
        problems[name] = solve_problem(Setup(name, name, "physical", "default"), dt, quick)

    images: list[Path] = []
    rows: list[FigureRow] = []
    for pr in problems.values():
        if pr.setup.task_name != "reach_state":
            continue
        for fig, run in (("3", "zeros"), ("4", "thesis:warm")):
            if run in pr.runs:
                name = _solution_png(out, f"fig{fig}_{pr.setup.key}.png", pr, run,
                                     _run_title(fig, pr, run))
                images.append(out / name)
                rows.append(FigureRow(fig, pr, run, name))
    conv = _convergence_png(out, [p for p in problems.values()
                                  if p.setup.task_name == "reach_state"])
    images.append(out / conv)
    for pr in [p for p in problems.values() if p.setup.task_name == "reach_state"]:
        rows.append(FigureRow("5", pr, None, conv))
    rows.sort(key=lambda r: r.figure)
    for fig, name in POINT_FIGURES:
        pr = problems[name]
        png = _solution_png(out, f"fig{fig}_{name}.png", pr, pr.thesis_pick,
                            _run_title(fig, pr, pr.thesis_pick))
        images.append(out / png)
        rows.append(FigureRow(fig, pr, pr.thesis_pick, png))
    ff = free_fall(dt)
    ff_png = _free_fall_png(out, ff)
    images.insert(0, out / ff_png)

    result = Reproduction(out, out / REPORT_NAME, images, rows, problems, ff, quick,
                          time.perf_counter() - t0)
    _write_text(result.report, render_markdown(result, ff_png, conv))
    log(f"wrote {result.report} and {len(images)} PNGs in {result.time_s:.1f} s")
    return result


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: ``arm-rod reproduce [--out DIR] [--quick]``."""
    parser = argparse.ArgumentParser(
        prog="arm-rod reproduce",
        description="Reproduce the thesis's figures 2-9 (reproduction.md and PNGs).")
    parser.add_argument("--out", default="results", help="output folder (default: results)")
    parser.add_argument("--quick", action="store_true",
                        help=f"dt = {QUICK_DT:g} and fewer problems (seconds, for tests)")
    args = parser.parse_args(list(sys.argv[1:] if argv is None else argv))
    result = reproduce(args.out, quick=args.quick, verbose=True)
    if not math.isfinite(result.time_s):  # pragma: no cover - defensive
        return 1
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
