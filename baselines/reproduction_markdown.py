"""The text of ``reproduction.md``: the summary table (one row per thesis figure), the detail
table of every run, and the sections with pictures and notes (:func:`render_markdown`).

The text depends only on the solutions, so rerunning the reproduction rewrites the same file:
it holds no date and no run time.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from arm_env.baselines.ilqr import ILQRSolution
from arm_env.baselines.reproduction_notes import (
    GENERAL_NOTES,
    discrepancy_notes,
    format_cm,
    format_cost,
    min_clearance,
    point_task_notes,
    reach_state_notes,
)
from arm_env.baselines.reproduction_problems import FreeFall, Problem
from arm_env.kernels import gripper_position, gripper_velocity

THESIS_ITERATIONS = {"3": {"zeros": 14}, "4": {"thesis:warm": 4},
                     "5": {"zeros": 14, "thesis:warm": 4}}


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


def _extra(problem: Problem, sol: ILQRSolution) -> str:
    """Task-specific quality of a solution: state error, speed error or obstacle clearance."""
    t, p, x = problem.task, problem.params, sol.states
    if t.target_state is not None:
        return f"‖x−x_final‖ = {np.linalg.norm(x[-1] - np.asarray(t.target_state)):.3g}"
    if t.target_velocity is not None:
        v = gripper_velocity(p, x[-1])
        return (f"speed error {t.speed_error(p, x[-1]):.3g} m/s "
                f"(v = ({v[0]:.2f}, {v[1]:.2f}))")
    c = min_clearance(t, p, x)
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


def render_markdown(rows: Sequence[FigureRow], problems: Mapping[str, Problem], ff: FreeFall,
                    quick: bool, ff_image: str, conv_image: str) -> str:
    """The text of ``reproduction.md``: ``rows`` of the summary (one per figure and problem),
    the ``problems`` by key (``"reach_state/thesis"``, ``"reach_point"``, ...), the free fall
    ``ff`` and the file names of its picture and of the convergence picture."""
    dt = ff.params["thesis"].dt
    out: list[str] = [
        "# Reproduction of the thesis's figures 2-9",
        "",
        f"Generated by `arm-rod reproduce{' --quick' if quick else ''}` "
        f"(`arm_env.baselines.reproduce`), dt = {dt:g}"
        + (" (**quick mode**: coarse dt, fewer problems, numbers not comparable with the "
           "thesis)" if quick else "") + ".",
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
    rs = [p for p in problems.values() if p.setup.task_name == "reach_state"]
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
            free = problems.get("reach_point")
            out += [f"* {n}" for n in point_task_notes(row.figure, pr, free)] + [""]
    out += ["## Discrepancies with the thesis", ""]
    out += [f"* {n}" for n in discrepancy_notes(problems, dt)]
    out += [f"* {n}" for n in GENERAL_NOTES]
    out.append("")
    return "\n".join(out)

