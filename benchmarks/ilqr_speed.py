"""Speed of the iLQR expert (thesis §4) on the Fig. 3 problem, against other solvers.

Problem: ``make_task("reach_state", preset="thesis")`` (4.14), ``dt = 1e-3``, ``N = 1000``, from
zero control (4.15), in both inertia conventions (docs/model.md#inertia-convention). Measured
side by side in one process, each the minimum over ``--repeat`` runs (the machine is shared;
timings are noisy):

* ours: :func:`~arm_env.baselines.ilqr.solve` with the default config (DDP's second-order
  term; after a warm-up call that compiles numba), its time per iteration, and the thesis's
  iLQR (``second_order=False``); one backward pass
  (:func:`~arm_env.baselines.riccati.backward_pass_arm`) and one forward pass alone;
* the same solver with ``backend="numpy"`` (its passes uncompiled, as without numba);
* the generic dense backward pass on precomputed expansions, compiled
  (``benchmarks/generic_riccati.py``) and in numpy (``tests/reference_ilqr.py``, the tests'
  reference), and that reference's linearization and cost expansion;
* scipy L-BFGS-B on the exact adjoint gradient (:mod:`arm_env.baselines.adjoint`) from zero
  control, timed until it reaches ``J_ilqr (1 + 1e-6)`` (or its best within ``--lbfgs-limit``);
* CasADi/IPOPT (if installed) on the multiple-shooting NLP (:mod:`arm_env.baselines.verify`)
  from zero control: IPOPT's own time and the setup time;
* throughput of :func:`~arm_env.baselines.ilqr.solve_batch` on 64 sampled tasks
  (:func:`~arm_env.tasks.sample_task`) of the Fig. 3 type and of ``reach_point``.

Targets: a full solve under 100 ms; batched above 50 solves/s on 2 cores. For context
(reported elsewhere): plain numpy iLQR ~2-2.7 s (~55 ms/iteration), IPOPT ~0.5-1.8 s, the
crocoddyl FDDP C++ core ~2 ms/iteration.

Usage: ``python benchmarks/ilqr_speed.py [--repeat 5] [--batch 64] [--no-ipopt] [--quick]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from arm_env import ArmParams, make_task, sample_task
from arm_env.baselines.forward import forward_pass_arm
from arm_env.baselines.ilqr import ILQRConfig, solve, solve_batch
from arm_env.baselines.riccati import backward_pass_arm
from arm_env.baselines.verify import run_ipopt, run_lbfgs
from arm_env.baselines.warm_start import best_warm_start
from arm_env.kernels import HAVE_NUMBA

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from generic_riccati import backward_pass_numba  # noqa: E402  (benchmarks/, beside this file)
from reference_ilqr import backward_pass_numpy, linearize, quadratize  # noqa: E402

FULL_SOLVE_TARGET_S = 0.1
BATCH_TARGET_PER_S = 50.0


def best_of(fn: Callable[[], Any], repeat: int) -> tuple[float, Any]:
    """Minimum wall time of ``repeat`` calls and the last result."""
    best, out = np.inf, None
    for _ in range(max(1, repeat)):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def bench_convention(inertia: str, args: argparse.Namespace) -> dict[str, Any]:
    params = ArmParams(inertia=inertia)
    task = make_task("reach_state", params, preset="thesis")
    n = params.n_steps
    solve(task, params)  # warm-up: numba compilation (cached on disk after the first run)
    t_ours, sol = best_of(lambda: solve(task, params), args.repeat)
    r: dict[str, Any] = {"inertia": inertia, "J": sol.cost, "iterations": sol.iterations,
                         "stop": sol.stop_reason, "t_ours": t_ours,
                         "t_iter": t_ours / max(1, sol.iterations)}
    if HAVE_NUMBA and _thread_counts() != [1]:
        _set_threads(1)
        r["t_ours_1thread"] = best_of(lambda: solve(task, params), args.repeat)[0]
        _set_threads(_thread_counts()[-1])
    # the thesis's iLQR (no second-order term), same solver otherwise
    cfg_ilqr = ILQRConfig(second_order=False)
    t_il, sol_il = best_of(lambda: solve(task, params, config=cfg_ilqr), args.repeat)
    r.update(t_ilqr=t_il, J_ilqr_only=sol_il.cost, it_ilqr=sol_il.iterations)
    # one pass alone, along the solution
    X, U = sol.states, sol.controls
    if HAVE_NUMBA:
        for so in (True, False):
            r[f"t_backward_fused_{so}"] = best_of(
                lambda so=so: backward_pass_arm(X, U, task.running_spec, task.terminal_spec,
                                                params, second_order=so),
                3 * args.repeat)[0]
        r["t_forward"] = best_of(
            lambda: forward_pass_arm(X[0], X, U, sol.gains, np.zeros((n, 3)), 1.0,
                                     task.running_spec, task.terminal_spec, params),
            3 * args.repeat)[0]
    fx, fu = linearize(params, X)
    q = quadratize(task, params, X, U)
    arrays = [np.ascontiguousarray(a[None]) for a in (fx, fu, *q)]
    mu = np.full(1, ILQRConfig().mu)
    passes = {"numba": backward_pass_numba, "numpy": backward_pass_numpy}
    for backend in ("numba", "numpy") if HAVE_NUMBA else ("numpy",):
        passes[backend](*arrays, mu)
        r[f"t_backward_{backend}"] = best_of(
            lambda b=backend: passes[b](*arrays, mu), 3 * args.repeat)[0]
    r["t_linearize"] = best_of(lambda: (linearize(params, X), quadratize(task, params, X, U)),
                               args.repeat)[0]
    # the same solver's passes uncompiled
    cfg_np = dataclasses.replace(ILQRConfig(), backend="numpy")
    t_np, sol_np = best_of(lambda: solve(task, params, config=cfg_np), args.numpy_repeat)
    r.update(t_numpy=t_np, J_numpy=sol_np.cost, it_numpy=sol_np.iterations)
    # L-BFGS from zeros to the same cost
    target = sol.cost * (1 + 1e-6)
    runs = []
    for _ in range(args.lbfgs_repeat):
        t0 = time.perf_counter()
        _, J_lb, nit, nfev, msg, trace = run_lbfgs(task, params, np.zeros((n, 3)), target=target,
                                                   time_limit=args.lbfgs_limit, max_iter=100000)
        elapsed = time.perf_counter() - t0
        reached = [t for t, J in trace if J <= target]
        runs.append((reached[0] if reached else elapsed, J_lb, nit, nfev, bool(reached)))
    r["lbfgs"] = min(runs)
    # IPOPT from zeros
    if args.ipopt:
        tim: dict[str, float] = {}
        best = None
        for _ in range(args.ipopt_repeat):
            t0 = time.perf_counter()
            u, _, nit, _, status = run_ipopt(task, params, np.zeros((n, 3)), tol=1e-8,
                                             timings=tim)
            wall = time.perf_counter() - t0
            J_ip = float(task.total_cost(params, _rollout(params, task, u), u))
            cand = (tim["solve_s"], tim["setup_s"], wall, J_ip, nit, status)
            best = cand if best is None or cand < best else best
        r["ipopt"] = best
    return r


def _rollout(params: ArmParams, task: Any, u: np.ndarray) -> np.ndarray:
    from arm_env.kernels import rollout

    return rollout(params, np.asarray(task.x_start), u)


def _thread_counts() -> list[int]:
    if not HAVE_NUMBA:
        return [1]
    import numba

    top = numba.config.NUMBA_NUM_THREADS
    return sorted({1, top})


def _set_threads(n: int) -> None:
    if HAVE_NUMBA:
        import numba

        numba.set_num_threads(n)


def bench_batch(args: argparse.Namespace) -> list[tuple[str, int, int, float, float, int, float]]:
    """``(label, numba threads, batch, time, solves/s, median iterations, sequential /s)``.

    Each task kind runs from zero control and from the tuned warm start (its time included).
    """
    params = ArmParams()
    rng = np.random.default_rng(0)
    out = []
    kinds = {"reach_state (Fig. 3 type, thesis preset)": [
        sample_task("reach_state", rng, params, preset="thesis") for _ in range(args.batch)],
        "reach_point (default preset)": [
        sample_task("reach_point", rng, params) for _ in range(args.batch)]}
    def warm_batch(ts: list[Any]) -> list[Any]:
        """Tuned warm start (§5, ours) for each task, then the batch; both timed."""
        inits = [best_warm_start(t, params, recipe="tuned")[1] for t in ts]
        return solve_batch(ts, params, inits)

    for threads in _thread_counts():
        _set_threads(threads)
        for label, tasks in kinds.items():
            solve_batch(tasks[:2], params)  # warm-up
            t, sols = best_of(lambda ts=tasks: solve_batch(ts, params), args.batch_repeat)
            its = [s.iterations for s in sols]
            t_seq = sum(best_of(lambda tk=tk: solve(tk, params), 1)[0] for tk in tasks[:8]) / 8
            out.append((label, threads, len(tasks), t, len(tasks) / t, int(np.median(its)),
                        1.0 / t_seq))
            t, sols = best_of(lambda ts=tasks: warm_batch(ts), args.batch_repeat)
            its = [s.iterations for s in sols]
            label = f"{label}, tuned warm start (included)"
            t_seq = sum(best_of(lambda tk=tk: warm_batch([tk]), 1)[0] for tk in tasks[:8]) / 8
            out.append((label, threads, len(tasks), t, len(tasks) / t, int(np.median(its)),
                        1.0 / t_seq))
    _set_threads(_thread_counts()[-1])
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--numpy-repeat", type=int, default=2)
    ap.add_argument("--lbfgs-repeat", type=int, default=1)
    ap.add_argument("--lbfgs-limit", type=float, default=120.0, help="seconds")
    ap.add_argument("--ipopt-repeat", type=int, default=2)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--batch-repeat", type=int, default=2)
    ap.add_argument("--no-ipopt", dest="ipopt", action="store_false")
    ap.add_argument("--quick", action="store_true", help="one repeat of everything, batch 8")
    args = ap.parse_args(argv)
    if args.quick:
        args.repeat = args.numpy_repeat = args.ipopt_repeat = args.batch_repeat = 1
        args.batch, args.lbfgs_limit = 8, 20.0
    args.ipopt = args.ipopt and importlib.util.find_spec("casadi") is not None
    threads = "n/a"
    if HAVE_NUMBA:
        import numba

        threads = str(numba.get_num_threads())
    print(f"# iLQR speed, Fig. 3 problem (reach_state, preset thesis, dt=1e-3, N=1000)\n"
          f"cores {os.cpu_count()}, numba {'on' if HAVE_NUMBA else 'off'} (threads {threads}); "
          f"min over {args.repeat} runs; shared machine, noisy\n", flush=True)
    results = [bench_convention(inertia, args) for inertia in ("physical", "thesis")]
    for r in results:
        t = r["t_ours"]
        print(f"## inertia {r['inertia']}: J_ilqr = {r['J']:.10g}, {r['iterations']} iterations "
              f"(stop {r['stop']})")
        print("| solver | time | x ours | J | iterations | note |")
        print("|---|---|---|---|---|---|")
        print(f"| ours (numba), full solve | {t * 1e3:.1f} ms | 1.0 | {r['J']:.8g} | "
              f"{r['iterations']} | {r['t_iter'] * 1e3:.2f} ms/iteration |")
        if "t_ours_1thread" in r:
            t1 = r["t_ours_1thread"]
            print(f"| ours (numba, 1 thread), full solve | {t1 * 1e3:.1f} ms | {t1 / t:.2f} | "
                  f"{r['J']:.8g} | {r['iterations']} | "
                  f"{t1 / max(1, r['iterations']) * 1e3:.2f} ms/iteration |")
        print(f"| ours, thesis's iLQR (second_order=False) | {r['t_ilqr'] * 1e3:.1f} ms | "
              f"{r['t_ilqr'] / t:.2f} | {r['J_ilqr_only']:.8g} | {r['it_ilqr']} | "
              f"{r['t_ilqr'] / max(1, r['it_ilqr']) * 1e3:.2f} ms/iteration |")
        for key, label in (("t_backward_fused_True", "backward pass alone (fused, with DDP "
                            "term; the solver's)"),
                           ("t_backward_fused_False", "backward pass alone (fused, iLQR)"),
                           ("t_forward", "forward pass alone (with the cost)"),
                           ("t_backward_numba", "backward pass alone (generic dense, numba, "
                            "arrays precomputed)"),
                           ("t_backward_numpy", "backward pass alone (generic, numpy: the "
                            "tests' reference)"),
                           ("t_linearize", "linearize + quadratize (numpy, the tests' "
                            "reference)")):
            if key in r:
                print(f"| {label} | {r[key] * 1e3:.2f} ms | {r[key] / t:.3f} | | 1 | |")
        print(f"| ours, backend numpy (passes uncompiled) | {r['t_numpy'] * 1e3:.0f} ms | "
              f"{r['t_numpy'] / t:.1f} | "
              f"{r['J_numpy']:.8g} | {r['it_numpy']} | "
              f"{r['t_numpy'] / max(1, r['it_numpy']) * 1e3:.1f} ms/iteration |")
        tl, Jl, nit, nfev, ok = r["lbfgs"]
        print(f"| scipy L-BFGS-B (adjoint) | {tl:.2f} s | {tl / t:.0f} | {Jl:.8g} | {nit} "
              f"({nfev} evals) | {'reached' if ok else 'did NOT reach'} J_ilqr(1+1e-6) |")
        if "ipopt" in r:
            ts, tsu, wall, Ji, nit, status = r["ipopt"]
            print(f"| CasADi/IPOPT (multiple shooting) | {ts:.2f} s | {ts / t:.0f} | {Ji:.8g} | "
                  f"{nit} | {status}; setup {tsu:.2f} s, wall {wall:.2f} s; "
                  f"{'same' if Ji <= r['J'] * (1 + 1e-6) else 'higher'} J |")
        print(f"target full solve < {FULL_SOLVE_TARGET_S * 1e3:.0f} ms: "
              f"{'MET' if t < FULL_SOLVE_TARGET_S else 'NOT MET'} ({t * 1e3:.1f} ms)\n",
              flush=True)
    print("## batched solving (solve_batch: problems on parallel threads; N = 1000, from zeros "
          "unless stated)")
    print("| tasks | numba threads | batch | time | solves/s | median iterations | "
          "one at a time, solves/s |")
    print("|---|---|---|---|---|---|---|")
    rates: dict[str, dict[str, float]] = {"zero control": {}, "the tuned warm start": {}}
    for label, threads, b, tb, rate, med, seq in bench_batch(args):
        start = "the tuned warm start" if "warm start" in label else "zero control"
        kind = label.split(",")[0]
        rates[start][kind] = max(rates[start].get(kind, 0.0), rate)
        print(f"| {label} | {threads} | {b} | {tb:.2f} s | {rate:.1f} | {med} | {seq:.1f} |")
    print(f"target batched > {BATCH_TARGET_PER_S:.0f} solves/s on {os.cpu_count()} cores "
          "(worst task kind at its best thread count):")
    for start, by_kind in rates.items():
        worst = min(by_kind.values())
        print(f"  from {start}: {'MET' if worst > BATCH_TARGET_PER_S else 'NOT MET'} "
              f"({worst:.1f}/s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
