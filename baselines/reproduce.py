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
``os.replace``). The files depend only on the solutions (no date, no run time: that is
printed), so a rerun of unchanged code rewrites them unchanged.

This module draws the figures and runs the whole; the problems and their solutions are in
:mod:`~arm_env.baselines.reproduction_problems`, the notes in words in
:mod:`~arm_env.baselines.reproduction_notes` and the Markdown in
:mod:`~arm_env.baselines.reproduction_markdown`.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from arm_env.atomic import write_text
from arm_env.baselines import plots
from arm_env.baselines.reproduction_markdown import FigureRow, render_markdown
from arm_env.baselines.reproduction_notes import format_cm, format_cost
from arm_env.baselines.reproduction_problems import (
    FULL_DT,
    POINT_FIGURES,
    QUICK_DT,
    REACH_STATE_SETUPS,
    FreeFall,
    Problem,
    Setup,
    free_fall,
    solve_problem,
)

REPORT_NAME = "reproduction.md"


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

    report = write_text(out / REPORT_NAME, render_markdown(rows, problems, ff, quick, ff_png,
                                                           conv))
    result = Reproduction(out, report, images, rows, problems, ff, quick,
                          time.perf_counter() - t0)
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
    reproduce(args.out, quick=args.quick, verbose=True)
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
