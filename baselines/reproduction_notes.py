"""The reproduction's notes: what matches the thesis and what does not, in words, with our numbers.

Each function turns the solutions of :mod:`arm_env.baselines.reproduction_problems` into bullet
points of ``reproduction.md`` (:mod:`arm_env.baselines.reproduction_markdown`);
:func:`format_cost` and :func:`format_cm` write every ``J`` and distance of the report.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from arm_env.baselines.reproduction_problems import Problem
from arm_env.kernels import gripper_position
from arm_env.params import ArmParams
from arm_env.tasks import Task


def format_cost(value: float) -> str:
    """How every ``J`` and cost part is written in the report (5 significant digits)."""
    return f"{value:.5g}"


def format_cm(metres: float) -> str:
    """A distance in centimetres with two decimals."""
    return f"{metres * 100:.2f} cm"


def min_clearance(task: Task, params: ArmParams, states: np.ndarray) -> float | None:
    """The gripper's least distance from the obstacle's circle along ``states`` [m] (negative:
    inside; ``None`` without an obstacle)."""
    c = task.obstacle_clearance(params, states)
    return None if c is None else float(np.min(c))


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
            c = min_clearance(t, p, free.expert.states)
            text += (f"; the optimal path without obstacle (reach_point's expert) comes within "
                     f"{format_cm(c)} of its circle" if c is not None and c >= 0 else
                     f"; the optimal path without obstacle (reach_point's expert) enters it "
                     f"({format_cm(-(c or 0.0))} deep)")
        text += (f". With the barrier the expert's gripper stays "
                 f"{format_cm(min_clearance(t, p, e.states) or 0.0)} from the circle at the "
                 f"closest (w1 = {t.w1:g}). The barrier acts on the gripper only: the rod may "
                 f"sweep through the disc.")
        clear = min_clearance(t, p, e.states) or 0.0
        if clear > 0.1:
            text += (f" **The optimum does not skim the obstacle**: it takes another route "
                     f"(J {format_cost(free.expert.cost) if free else '?'} without obstacle "
                     f"→ {format_cost(e.cost)}) that stays {format_cm(clear)} away, so this "
                     f"default instance does not show avoidance in the thesis's sense.")
        notes.append(text)
    return notes


def discrepancy_notes(problems: Mapping[str, Problem], dt: float) -> list[str]:
    """The "Discrepancies with the thesis" bullets that need the thesis setup of Fig. 3-5
    (``problems["reach_state/thesis"]``; none without it), with our numbers at ``dt``."""
    thesis_rs = problems.get("reach_state/thesis")
    if thesis_rs is None:
        return []
    z = thesis_rs.runs["zeros"]
    w = thesis_rs.runs.get("thesis:warm")
    e = thesis_rs.expert
    notes = [
        f"**Iterations.** Fig. 3: thesis 14 from zero control, ours {z.iterations}; "
        f"Fig. 4: thesis 4 from its warm start, ours "
        f"{w.iterations if w else '—'} (thesis setup, dt = {dt:g}).",
        f"**The thesis's weights do not reach the target.** With w_final = 1, w2 = 1e-2 "
        f"the optimum (J* = {format_cost(e.cost)}) ends {format_cm(e.final_distance)} from "
        f"the target gripper point with |x − x_final|² = "
        f"{format_cost(e.cost_terms['terminal'])}; our default preset (w_final = 1e4) is "
        + (f"what makes the arm arrive (expert gripper error "
           f"{format_cm(problems['reach_state/default'].expert.final_distance)})."
           if "reach_state/default" in problems else "meant to make the arm arrive.")]
    if w is not None:
        j0 = thesis_rs.initial_costs
        saved = z.iterations - w.iterations
        verdict = "no" if saved <= max(2, 0.2 * z.iterations) else f"{saved}"
        notes.append(
            f"**The thesis's warm start saves {verdict} iterations** here "
            f"({w.iterations} vs {z.iterations} from zeros; thesis: 4 vs "
            f"14). As stated (w1hat = w2hat = 1e-2, no dt in the sums, P = I) its effort "
            f"sum over N = {thesis_rs.params.n_steps} steps dominates, so ([docs/decisions.md, "
            f"E7](../docs/decisions.md#e7-the-warm-start-as-stated-barely-moves-the-arm)) "
            f"the LQ arm barely moves, and its initial J is "
            f"{format_cost(j0['thesis:warm'])} against {format_cost(j0['zeros'])} for zero "
            f"control. The tuned recipe (exact on (3.4), the task's weights) needs "
            f"{thesis_rs.runs['tuned:warm'].iterations}.")
    notes.append("Fig. 4 and 5 refer to 'problem (??)' (a broken reference in the seed); we "
                 "read it as the Fig. 3 problem (4.14), as their captions suggest.")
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

