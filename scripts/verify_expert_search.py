r"""Is ``J*`` the best known? The expert's multi-start search against independent optimizers.

The leaderboard divides each policy's cost by ``J*``, the cost (3.5) of the expert's plan, so
``J*`` must be the lowest cost any method finds, not only a converged local minimum
(docs/expert.md#multi-start-search, docs/decisions.md#e6-several-local-minima). For random
instances of every task (:func:`arm_env.tasks.sample_task`, seeds ``[seed, task, i]``, disjoint
from the evaluation suite's) this script runs

1. the former expert, :func:`arm_env.baselines.expert.solve_expert` with
   ``search="standard"`` (timed, no cache);
2. the widened search, ``solve_expert(search="wide")``, the default since issue 8.4 (timed);
3. independent optimizers (docs/expert.md#optimality-checks): CasADi/IPOPT on the separate
   multiple-shooting model (:func:`arm_env.baselines.verify.run_ipopt`) from the zero-control
   rollout, from every tuned warm start (§5, each IK branch) and from both experts' plans;
   scipy L-BFGS-B on the exact adjoint gradient (:func:`arm_env.baselines.verify.run_lbfgs`)
   from zero control, from both experts' plans and from the best IPOPT point.

Every ``J`` is re-evaluated with the package's rollout and cost. An expert is *beaten* on an
instance when the best independent ``J`` is lower than its own by more than ``1e-6``
relative. The table (per instance and in aggregate, with the time per instance of each expert)
is written atomically to ``--out``.

Usage: ``python scripts/verify_expert_search.py [--n-per-task 8] [--seed 7000000] [--quick]
[--tasks reach_state ...] [--max-instances K] [--cache DIR] [--out results/expert_search.md]``
or ``--suite train/eval_suite_v2.json`` (the suite's instances at its ``dt``; the report also
checks that every stored ``optimal_cost`` is the wide search's ``J``);
``--quick`` solves on ``dt = 1e-2`` (``N = 100``) with 2 instances per task (unless
``--n-per-task`` says otherwise). ``--cache DIR`` keeps the independent
optimizers' results (keyed by task, parameters, start controls and options) between runs.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import hashlib
import importlib.util
import os
import platform
import subprocess
import sys
import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from arm_env import TASK_NAMES, ArmParams, sample_task
from arm_env.atomic import write_text
from arm_env.baselines.adjoint import cost_and_gradient
from arm_env.baselines.expert import WIDE, WIDE_METHODS, initial_guesses, solve_expert
from arm_env.baselines.verify import run_ipopt, run_lbfgs
from arm_env.tasks import Task

IMPROVEMENT_TOL = 1e-6
DEFAULT_SEED = 7_000_000  # the suite draws [20_240_601, t, i]; obstacle_relevance [1, i]

# ----------------------------------------------------------------------------- checks
def _key(*parts: Any) -> str:
    h = hashlib.sha256()
    for p in parts:
        h.update(p.tobytes() if isinstance(p, np.ndarray) else repr(p).encode())
    return h.hexdigest()[:24]


class Cache:
    """Results of the independent optimizers on disk (``None``: no cache)."""

    def __init__(self, folder: Path | None):
        self.folder = folder
        if folder is not None:
            folder.mkdir(parents=True, exist_ok=True)

    def get(self, key: str) -> tuple[float, float, np.ndarray, str] | None:
        if self.folder is None or not (self.folder / f"{key}.npz").exists():
            return None
        with np.load(self.folder / f"{key}.npz") as z:
            return float(z["J"]), float(z["t"]), z["u"], str(z["msg"])

    def put(self, key: str, J: float, t: float, u: np.ndarray, msg: str) -> None:
        if self.folder is None:
            return
        path = self.folder / f"{key}.npz"
        tmp = path.with_suffix(".tmp.npz")
        np.savez(tmp, J=J, t=t, u=u, msg=msg)
        os.replace(tmp, path)


@dataclasses.dataclass
class Run:
    """One independent optimizer run: ``J`` re-evaluated by the package, controls, time."""

    label: str
    J: float
    time_s: float
    controls: np.ndarray
    message: str


def independent(task: Task, params: ArmParams, method: str, label: str, u0: np.ndarray,
                cache: Cache, options: dict[str, Any]) -> Run:
    """IPOPT or L-BFGS from ``u0``; ``J`` of its controls with the package's rollout."""
    key = _key(method, task, params, np.ascontiguousarray(u0, dtype=np.float64),
               sorted(options.items()))
    hit = cache.get(key)
    if hit is None:
        t0 = time.perf_counter()
        if method == "ipopt":
            u, _, _, _, msg = run_ipopt(task, params, u0, **options)
        else:
            u, _, _, _, msg, _ = run_lbfgs(task, params, u0, **options)
        t = time.perf_counter() - t0
        J = float(cost_and_gradient(task, params, u)[0])
        cache.put(key, J, t, u, msg)
    else:
        J, t, u, msg = hit
    return Run(f"{method}:{label}", J, t, u, msg)


def rel_gap(j_expert: float, j_other: float) -> float:
    """``(J_expert - J_other) / |J_expert|``: > 0 when ``J_other`` is lower."""
    return (j_expert - j_other) / max(abs(j_expert), 1e-300)


@dataclasses.dataclass
class Row:
    """One instance's results."""

    label: str
    j_today: float
    t_today: float
    start_today: str
    j_wide: float
    t_wide: float
    start_wide: str
    best_run: Run
    runs: list[Run]

    @property
    def j_indep(self) -> float:
        return self.best_run.J


def check_instance(label: str, task: Task, params: ArmParams, cache: Cache, *,
                   use_ipopt: bool, ipopt_iter: int, lbfgs_iter: int) -> Row:
    """Both experts and the independent optimizers on one instance."""
    t0 = time.perf_counter()
    today = solve_expert(task, params, cache=False, search="standard")
    t_today = time.perf_counter() - t0
    t0 = time.perf_counter()
    wide = solve_expert(task, params, cache=False, search="wide")
    t_wide = time.perf_counter() - t0
    zeros = np.zeros((params.n_steps, 3))
    ip = {"max_iter": ipopt_iter}
    lb = {"max_iter": lbfgs_iter}
    runs: list[Run] = []
    if use_ipopt:
        starts = {"zeros": zeros}
        starts.update({k: u for k, u in initial_guesses(task, params, ("tuned",)).items()
                       if u is not None})
        starts.update(standard=today.controls, wide=wide.controls)
        for name, u0 in starts.items():
            runs.append(independent(task, params, "ipopt", name, u0, cache, ip))
    for name, u0 in (("zeros", zeros), ("standard", today.controls), ("wide", wide.controls)):
        runs.append(independent(task, params, "lbfgs", name, u0, cache, lb))
    if use_ipopt:
        best_ip = min((r for r in runs if r.label.startswith("ipopt")), key=lambda r: r.J)
        r = independent(task, params, "lbfgs", "best-ipopt", best_ip.controls, cache, lb)
        runs.append(r)
    finite = [r for r in runs if np.isfinite(r.J)]
    best = min(finite, key=lambda r: r.J)
    return Row(label, today.cost, t_today, today.start, wide.cost, t_wide, wide.start, best,
               runs)


# ----------------------------------------------------------------------------- report
def instances(names: Sequence[str], n_per_task: int, seed: int,
              params: ArmParams) -> list[tuple[str, Task]]:
    """``n_per_task`` draws of each task, ``sample_task(name, default_rng([seed, t, i]))``."""
    out = []
    for i in range(n_per_task):  # task by task within each i: a partial run covers every task
        for name in names:
            t = TASK_NAMES.index(name)
            out.append((f"{name}-{i}", sample_task(name, np.random.default_rng([seed, t, i]),
                                                   params)))
    return out


def _progress(items: Sequence[Any], desc: str) -> Iterable[Any]:
    if importlib.util.find_spec("tqdm") is None:
        return items
    from tqdm import tqdm

    return tqdm(items, desc=desc, file=sys.stderr)


def _commit() -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                             text=True, check=True, cwd=Path(__file__).resolve().parent)
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True,
                               cwd=Path(__file__).resolve().parent).stdout.strip()
        return out.stdout.strip() + (" (with uncommitted changes)" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def _wide_settings() -> str:
    w = WIDE
    return (f"methods {', '.join(WIDE_METHODS)}; descent starts after "
            f"{'/'.join(map(str, w.descent_iters))} L-BFGS iterations from zero control and "
            f"every tuned warm start; the {w.top_k} lowest distinct polished; "
            f"{w.perturb_rounds} perturbation rounds of "
            f"{len(w.perturb_sigmas) * w.perturb_per_sigma} restarts, sigma "
            f"{'/'.join(map(str, w.perturb_sigmas))}")


def _cell(j_ref: float, run: Run) -> str:
    gap = f"{rel_gap(j_ref, run.J):+.1e}" if np.isfinite(run.J) else "diverged"
    return f"{gap} ({run.time_s:.0f} s)"


def report(rows: list[Row], args: argparse.Namespace, params: ArmParams, use_ipopt: bool,
           wall_s: float) -> str:
    """The markdown report."""
    tol = IMPROVEMENT_TOL
    gap_today = np.array([rel_gap(r.j_today, min(r.j_indep, r.j_wide)) for r in rows])
    gap_wide = np.array([rel_gap(r.j_wide, min(r.j_indep, r.j_today)) for r in rows])
    ind_today = np.array([rel_gap(r.j_today, r.j_indep) for r in rows])
    ind_wide = np.array([rel_gap(r.j_wide, r.j_indep) for r in rows])
    t_today = np.array([r.t_today for r in rows])
    t_wide = np.array([r.t_wide for r in rows])
    cmd = "python scripts/verify_expert_search.py " + " ".join(args.argv)
    if args.suite is not None:
        source = (f"the {len(rows)} instances of the evaluation suite `{args.suite.as_posix()}` "
                  f"(version {args.suite_version}; `Task.from_dict` of each episode's `task`)")
    else:
        source = (f"{len(rows)} instances "
                  f"`sample_task(name, numpy.random.default_rng([{args.seed}, t, i]))` (t = the "
                  f"task's index in TASK_NAMES, i < {args.n_per_task}; in the order i, then t"
                  + (f", the first {len(rows)}" if args.max_instances else "") + ")")
    lines = [
        "# Is J* the best known? The expert's search against independent optimizers",
        "",
        f"Command: `{cmd.strip()}`; {datetime.date.today().isoformat()}, commit {_commit()}; "
        f"{platform.machine()} with {os.cpu_count()} cores (shared, times noisy), "
        f"NUMBA_NUM_THREADS={os.environ.get('NUMBA_NUM_THREADS', 'unset')}.",
        "",
        f"Problem (3.4)-(3.5): dt = {params.dt:g}, N = {params.n_steps}; {source}. "
        "Standard: `solve_expert` with `search=\"standard\"` (the search before issue "
        "8.4: zero control, thesis and tuned warm starts per IK branch, DDP and "
        "Gauss-Newton, the best polished). Wide: "
        f"`solve_expert(search=\"wide\")`, the default ({_wide_settings()}). Independent: "
        + ("IPOPT (CasADi, multiple shooting, separate model) from the zero-control rollout, "
           "every tuned warm start and both experts' plans; " if use_ipopt else
           "IPOPT not installed; ")
        + "L-BFGS-B (adjoint gradient) from zero control, both experts' plans"
        + (" and the best IPOPT point" if use_ipopt else "")
        + f" (IPOPT max_iter {args.ipopt_iter}, L-BFGS max_iter {args.lbfgs_iter}). "
        "Every J is the package's rollout and cost of the method's controls.",
        "",
        "Gap = (J_expert - J_other) / J_expert, J_other the lowest cost found by any other "
        f"method (independent or the other expert); beaten: gap > {tol:g}.",
        "",
        "## Aggregate",
        "",
        "| expert | beaten by an independent optimizer | beaten by anything | largest gap | "
        "mean gap | time per instance: mean (median, max) s |",
        "|---|---|---|---|---|---|",
        f"| `search=\"standard\"` (before) | {int(np.sum(ind_today > tol))} / {len(rows)} | "
        f"{int(np.sum(gap_today > tol))} / {len(rows)} | {gap_today.max():+.2e} | "
        f"{gap_today.mean():+.2e} | {t_today.mean():.2f} ({np.median(t_today):.2f}, "
        f"{t_today.max():.2f}) |",
        f"| `search=\"wide\"` (default) | {int(np.sum(ind_wide > tol))} / {len(rows)} | "
        f"{int(np.sum(gap_wide > tol))} / {len(rows)} | {gap_wide.max():+.2e} | "
        f"{gap_wide.mean():+.2e} | {t_wide.mean():.2f} ({np.median(t_wide):.2f}, "
        f"{t_wide.max():.2f}) |",
        "",
        f"Time per instance, wide / standard: {t_wide.mean() / t_today.mean():.1f}x (means). "
        f"Wall time of the whole run: {wall_s / 60:.1f} min.",
        "",
    ]
    if args.suite is not None:
        stored = np.array([args.stored[r.label] for r in rows])
        diff = np.abs(stored - np.array([r.j_wide for r in rows])) / np.abs(stored)
        lines += [f"Stored `optimal_cost` of the suite equal to this run's wide `J` (relative "
                  f"difference <= 1e-9): {int(np.sum(diff <= 1e-9))} / {len(rows)} (largest "
                  f"difference {diff.max():.1e}).", ""]
    lines += [
        "## Per instance",
        "",
        "| instance | J standard | start standard | s | J wide | start wide | s | "
        "best independent J (by) | gap standard | gap wide |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r, g1, g2 in zip(rows, gap_today, gap_wide):
        lines.append(
            f"| {r.label} | {r.j_today:.10g} | `{r.start_today}` | {r.t_today:.2f} | "
            f"{r.j_wide:.10g} | `{r.start_wide}` | {r.t_wide:.2f} | {r.j_indep:.10g} "
            f"(`{r.best_run.label}`) | {g1:+.2e}{' **beaten**' if g1 > tol else ''} | "
            f"{g2:+.2e}{' **beaten**' if g2 > tol else ''} |")
    lines += ["", "## Independent runs", "",
              "Relative gap of each run's J to the wide search's (> 0: lower than it); "
              "`standard` = the standard search's plan, `wide` = the wide search's.", "",
              "| instance | " + " | ".join(r.label for r in rows[0].runs) + " |",
              "|---|" + "---|" * len(rows[0].runs)]
    for r in rows:
        if [x.label for x in r.runs] != [x.label for x in rows[0].runs]:
            lines.append(f"| {r.label} | " + " | ".join(
                f"{x.label} {_cell(r.j_wide, x)}" for x in r.runs) + " |")
            continue
        lines.append(f"| {r.label} | " + " | ".join(_cell(r.j_wide, x) for x in r.runs) + " |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Run the comparison and write the report."""
    argv = sys.argv[1:] if argv is None else argv
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-per-task", type=int, default=None,
                    help="instances per task (default 8; --quick: 2)")
    ap.add_argument("--seed", type=int, default=DEFAULT_SEED)
    ap.add_argument("--tasks", nargs="+", default=list(TASK_NAMES), choices=TASK_NAMES)
    ap.add_argument("--quick", action="store_true", help="dt = 1e-2 and 2 instances per task")
    ap.add_argument("--dt", type=float, default=None, help="time step (default 1e-3)")
    ap.add_argument("--no-ipopt", action="store_true", help="skip CasADi/IPOPT")
    ap.add_argument("--ipopt-iter", type=int, default=300)
    ap.add_argument("--lbfgs-iter", type=int, default=5000)
    ap.add_argument("--max-instances", type=int, default=None,
                    help="only the first K instances (the order interleaves the tasks)")
    ap.add_argument("--cache", type=Path, default=None,
                    help="folder keeping the independent optimizers' results between runs")
    ap.add_argument("--suite", type=Path, default=None,
                    help="check the instances of this evaluation suite (at its dt) instead")
    ap.add_argument("--ids", nargs="+", default=None,
                    help="with --suite: only these episode ids (e.g. reach_speed-2)")
    ap.add_argument("--store-best", action="store_true",
                    help="with --suite: where an independent optimizer found a lower J than "
                         "the expert (by more than the tolerance), store it in the suite file "
                         "as the episode's optimal_cost (with optimal_source and expert_cost)")
    ap.add_argument("--out", type=Path, default=Path("results/expert_search.md"))
    args = ap.parse_args(argv)
    args.argv = argv
    if args.n_per_task is None:
        args.n_per_task = 2 if args.quick else 8
    dt = args.dt if args.dt is not None else (1e-2 if args.quick else 1e-3)
    params = ArmParams(dt=dt)
    use_ipopt = not args.no_ipopt and importlib.util.find_spec("casadi") is not None
    cache = Cache(args.cache)
    if args.suite is not None:
        from arm_env.train.suite import load_suite, suite_params

        suite = load_suite(args.suite)
        params = suite_params(suite)
        args.suite_version = suite["version"]
        episodes = [ep for ep in suite["episodes"] if ep["task"]["name"] in args.tasks
                    and (args.ids is None or ep["id"] in args.ids)]
        if args.ids is not None and len(episodes) != len(set(args.ids)):
            known = {ep["id"] for ep in suite["episodes"]}
            ap.error(f"--ids not in the suite: {sorted(set(args.ids) - known)}")
        args.stored = {ep["id"]: float(ep.get("optimal_cost", np.nan)) for ep in episodes}
        todo = [(ep["id"], Task.from_dict(ep["task"], params))
                for ep in episodes][:args.max_instances]
    else:
        todo = instances(args.tasks, args.n_per_task, args.seed, params)[:args.max_instances]
    t0 = time.perf_counter()
    rows = []
    for label, task in _progress(todo, "instances"):
        row = check_instance(label, task, params, cache, use_ipopt=use_ipopt,
                             ipopt_iter=args.ipopt_iter, lbfgs_iter=args.lbfgs_iter)
        rows.append(row)
        print(f"{label}: standard {row.j_today:.10g} ({row.t_today:.1f} s, {row.start_today}) "
              f"wide {row.j_wide:.10g} ({row.t_wide:.1f} s, {row.start_wide}) indep "
              f"{row.j_indep:.10g} ({row.best_run.label}) gaps "
              f"{rel_gap(row.j_today, min(row.j_indep, row.j_wide)):+.2e} "
              f"{rel_gap(row.j_wide, min(row.j_indep, row.j_today)):+.2e}",
              file=sys.stderr, flush=True)
        write_text(args.out, report(rows, args, params, use_ipopt, time.perf_counter() - t0))
    print(f"wrote {args.out}", file=sys.stderr)
    if args.store_best and args.suite is not None:
        store_best(args.suite, rows)
    return 0


def store_best(path: Path, rows: Sequence[Row]) -> None:
    """Store each checked episode's lowest independent ``J`` in the suite file where it is
    below the stored ``optimal_cost`` (:func:`arm_env.train.suite.store_lower_optimum`)."""
    import json

    from arm_env.train.common import write_json
    from arm_env.train.suite import store_lower_optimum

    suite = json.loads(path.read_text())
    changed = store_lower_optimum(suite, {r.label: (r.j_indep, r.best_run.label)
                                          for r in rows})
    write_json(path, suite)
    print(f"checked {len(rows)} episodes of {path}: lower J* stored for {changed}",
          file=sys.stderr)

if __name__ == "__main__":
    raise SystemExit(main())
