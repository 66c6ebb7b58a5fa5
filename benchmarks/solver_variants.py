"""Which solver variant ends where: DDP vs the thesis's iLQR, and the expert's method pair.

1. On the task sets of ``benchmarks/ilqr_speed.py`` (64 sampled Fig. 3 type tasks, thesis
   preset, and 64 ``reach_point`` tasks; seed 0), from zero control: median iterations and
   mean ``J`` of DDP (the default, ``second_order=True``) and of the thesis's iLQR.
2. On ``--tasks-per-kind`` random tasks of every variant (seed 5): the multi-start expert's
   search (:func:`~arm_env.baselines.expert.solve_experts`, no polish) with each of the four
   combinations of DDP / iLQR and exact / Gauss-Newton cost Hessians, and with the default
   pair ``("ddp", "gauss_newton")``: how far each ends above the best of all (mean relative
   excess of ``J``) and on how many tasks it finds that best.

Usage: ``python benchmarks/solver_variants.py [--tasks-per-kind 8]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from arm_env import TASK_NAMES, ArmParams, sample_task
from arm_env.baselines import expert
from arm_env.baselines.ilqr import ILQRConfig, solve_batch


def iterations_table(params: ArmParams) -> None:
    rng = np.random.default_rng(0)
    sets = {"reach_state (Fig. 3 type, thesis preset)":
            [sample_task("reach_state", rng, params, preset="thesis") for _ in range(64)],
            "reach_point (default preset)":
            [sample_task("reach_point", rng, params) for _ in range(64)]}
    print("## DDP vs the thesis's iLQR from zero control (64 tasks each)")
    print("| tasks | solver | median iterations | mean J |")
    print("|---|---|---|---|")
    for label, tasks in sets.items():
        for name, so in (("DDP (default)", True), ("iLQR (second_order=False)", False)):
            sols = solve_batch(tasks, params, config=ILQRConfig(second_order=so))
            print(f"| {label} | {name} | {np.median([s.iterations for s in sols]):g} | "
                  f"{np.mean([s.cost for s in sols]):.4f} |", flush=True)


COMBINATIONS = {"DDP, exact Hessians": {"hessian": "exact", "second_order": True},
                "iLQR, exact Hessians": {"hessian": "exact", "second_order": False},
                "DDP, Gauss-Newton Hessians": {"hessian": "gauss_newton", "second_order": True},
                "iLQR, Gauss-Newton Hessians": {"hessian": "gauss_newton",
                                                "second_order": False}}


def expert_table(params: ArmParams, per_kind: int) -> None:
    rng = np.random.default_rng(5)
    tasks = [sample_task(n, rng, params) for n in TASK_NAMES for _ in range(per_kind)]
    costs: dict[str, np.ndarray] = {}
    for label, overrides in COMBINATIONS.items():
        expert.METHODS["_bench"] = overrides
        try:
            sols = expert.solve_experts(tasks, params, methods=("_bench",), polish=False)
        finally:
            del expert.METHODS["_bench"]
        costs[label] = np.array([s.cost for s in sols])
    sols = expert.solve_experts(tasks, params, polish=False)
    costs[f"default pair {expert.DEFAULT_METHODS}"] = np.array([s.cost for s in sols])
    best = np.min(np.stack(list(costs.values())), axis=0)
    print(f"\n## The expert's search on {len(tasks)} random tasks ({per_kind} per variant)")
    print("| methods | mean excess of J over the best | tasks where it finds the best |")
    print("|---|---|---|")
    for label, c in costs.items():
        excess = c / best - 1
        print(f"| {label} | {100 * excess.mean():.2f} % | "
              f"{int((excess <= 1e-6).sum())} / {len(tasks)} |")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks-per-kind", type=int, default=8)
    args = ap.parse_args(argv)
    params = ArmParams()
    t0 = time.perf_counter()
    iterations_table(params)
    expert_table(params, args.tasks_per_kind)
    print(f"\n({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
