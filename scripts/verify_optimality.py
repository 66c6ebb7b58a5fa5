"""Is the expert optimal? Independent optimizers from its solution on the thesis's grid.

For every task (docs/tasks.md#the-five-tasks) on the full problem (``dt = 1e-3``,
``N = 1000``, (3.4)-(3.5)):

1. the expert, :func:`arm_env.baselines.expert.solve_expert` (multi-start iLQR, §4-§5);
2. scipy L-BFGS-B on the exact adjoint gradient from its controls;
3. CasADi/IPOPT (if installed) on a separate symbolic model of the same discrete problem
   (multiple shooting), also from its controls;

and a table of ``J`` reached by each, the relative improvements over the expert (a pass is
``<= 1e-6``), ``|dJ/du|`` at the expert relative to ``|dJ/du(0)|``, and the times. The table is
printed and written to ``results/optimality.md`` (atomically: a temporary file, then
``os.replace``).

Usage: ``python scripts/verify_optimality.py [--tasks reach_state obstacle] [--inertia thesis]
[--preset thesis] [--dt 1e-3] [--no-ipopt] [--out results/optimality.md]``.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

from arm_env import TASK_NAMES, ArmParams, make_task
from arm_env.baselines.expert import solve_expert
from arm_env.baselines.verify import VerificationResult, verify_optimality

IMPROVEMENT_TOL = 1e-6
GRADIENT_TOL = 1e-5  # tests/test_optimality.py


def _row(name: str, J: float, t_expert: float, it: int, lb: VerificationResult,
         ip: VerificationResult | None) -> str:
    ok = lb.passed(IMPROVEMENT_TOL) and (ip is None or ip.passed(IMPROVEMENT_TOL))
    ok = ok and lb.relative_gradient < GRADIENT_TOL
    ip_cells = ("n/a", "n/a", "n/a", "n/a") if ip is None else (
        f"{ip.cost:.10g}", f"{ip.relative_improvement:+.2e}", f"{ip.time_s:.2f}",
        f"{ip.iterations} ({ip.message})")
    return (f"| {name} | {J:.10g} | {lb.cost:.10g} | {lb.relative_improvement:+.2e} | "
            f"{ip_cells[0]} | {ip_cells[1]} | {lb.relative_gradient:.2e} | {lb.grad_norm:.3e} | "
            f"{t_expert:.2f} ({it} it) | {lb.time_s:.2f} ({lb.iterations} it, "
            f"{lb.evaluations} ev) | {ip_cells[2]} | {ip_cells[3]} | "
            f"{'PASS' if ok else 'FAIL'} |")


def _write_atomic(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", nargs="+", default=list(TASK_NAMES), choices=TASK_NAMES)
    ap.add_argument("--preset", default="default", choices=("default", "thesis"))
    ap.add_argument("--inertia", default="physical", choices=("physical", "thesis"))
    ap.add_argument("--dt", type=float, default=1e-3)
    ap.add_argument("--no-ipopt", action="store_true", help="skip CasADi/IPOPT")
    ap.add_argument("--lbfgs-iter", type=int, default=20000)
    ap.add_argument("--out", type=Path, default=Path("results/optimality.md"))
    args = ap.parse_args(argv)

    params = ArmParams(dt=args.dt, inertia=args.inertia)
    use_ipopt = not args.no_ipopt and importlib.util.find_spec("casadi") is not None
    lines = [
        "# Optimality of the expert (independent optimizers from its solution)",
        "",
        f"Problem (3.4)-(3.5): dt = {params.dt:g}, N = {params.n_steps}, inertia "
        f"`{params.inertia}`, preset `{args.preset}`. Relative improvement = "
        f"(J_expert - J_method) / J_expert (pass: <= {IMPROVEMENT_TOL:g}); every J is "
        "re-evaluated with the package's rollout and cost. |g|/|g0| = |dJ/du| at the expert "
        f"over |dJ/du| at zero control (pass: < {GRADIENT_TOL:g}). Times in seconds on "
        f"{platform.machine()} with {os.cpu_count()} cores (shared; noisy). IPOPT: "
        f"{'CasADi ' + __import__('casadi').__version__ if use_ipopt else 'not installed'}.",
        "",
        "| task | J_expert | J_lbfgs | rel. impr. L-BFGS | J_ipopt | rel. impr. IPOPT | "
        "\\|g\\|/\\|g0\\| | \\|g\\| | expert s | L-BFGS s | IPOPT s | IPOPT it (status) | |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    print("\n".join(lines), flush=True)
    checks: list[str] = []
    for name in args.tasks:
        task = make_task(name, params, preset=args.preset)
        t0 = time.perf_counter()
        sol = solve_expert(task, params)
        t_expert = time.perf_counter() - t0
        lb = verify_optimality(sol, "lbfgs", max_iter=args.lbfgs_iter)
        ip = verify_optimality(sol, "ipopt") if use_ipopt else None
        row = _row(name, sol.cost, t_expert, sol.iterations, lb, ip)
        lines.append(row)
        print(row, flush=True)
        if ip is not None:
            checks.append(
                f"- {name}: expert start `{sol.start}`, stop `{sol.stop_reason}`; CasADi model "
                f"J at the expert's controls differs by {ip.extra['casadi_cost_rel_diff']:.1e} "
                f"(relative), largest dynamics defect {ip.extra['casadi_max_defect']:.1e}; "
                f"L-BFGS: {lb.message}")
        else:
            checks.append(f"- {name}: expert start `{sol.start}`, stop `{sol.stop_reason}`; "
                          f"L-BFGS: {lb.message}")
    lines += ["", "Agreement of the two implementations and termination messages:", "", *checks,
              ""]
    print("\n".join(lines[-len(checks) - 3:]), flush=True)
    _write_atomic(args.out, "\n".join(lines))
    print(f"wrote {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
