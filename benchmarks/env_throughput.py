"""Throughput of ArmHoldingRod-v0 against Acrobot-v1, of the native vector env, and of a JAX
``jit(vmap)`` of the same step and reward, on one thread.

Usage: ``python benchmarks/env_throughput.py [--seconds 1] [--repeats 3] [--out PATH]``
(from the repository root; the report goes to ``results/env_throughput.md``, ``--out ''``
prints only).

* Single environments are built with ``gym.make`` (default wrappers) and stepped with
  pre-sampled actions; episodes are reset when they end. Target: >= 2x Acrobot-v1.
* The vector env (``gym.make_vec(..., vectorization_mode="vector_entry_point")``, default task,
  horizon 1000 steps, autoresets included) at 1, 64, 1024 and 4096 envs. Its time per call at
  1 env is the per-call overhead. Targets: overhead <= 20 us; 1024 envs > 2,000,000
  transitions/s.
* JAX peer (skipped when jax is not installed): ``jit(vmap(step))`` of the Euler step (3.4)
  and the reward of the running cost and effort (3.5), traced from the package's own kernels
  (``arm_env.kernels.acceleration``, ``cost`` and ``effort``, re-bound in their modules
  to ``jax.numpy`` in place of numpy), float64, state kept on the device. Its numbers are checked
  against the vector env's rewards and states before it is timed. Target: the vector env >=
  1.5x at 64, 1024 and 4096 envs.
* Compute bound: a compiled loop over 4096 states that does only the arithmetic of one
  transition (the step (3.4), the gripper (2.1) of the new state for the infos, the twist and
  effort terms of the reward: 12 sin/cos and ~130 flops), in ns per transition, on the states
  the vector env visits (same start, actions and horizon: sin and cos cost more at the larger
  angles of late steps). Target: the vector env at 4096 envs reaches at least half of it.

Everything runs on one thread of one CPU: the process is pinned to one CPU (Linux), and
``NUMBA_NUM_THREADS=1`` and XLA's CPU client without Eigen's thread pool are set before numba
and jax are imported. The CPU time over wall time of each column shows it (below 1: the CPU
was shared with other processes). Each repeat measures the vector env, its JAX peer (and at
4096 envs the compute bound) side by side, in alternating turns of 50 ms, so that all see the
same load of a shared machine; ratios are formed within a repeat and reported as ranges over
the repeats. A target is MET when every repeat meets it, "MET (median)" when the median
repeat does.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import types
from collections.abc import Callable
from pathlib import Path

# one thread, before numba and jax are imported (main() pins the process to one CPU, for
# whatever threads XLA starts)
os.environ["NUMBA_NUM_THREADS"] = "1"
os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") +
                           " --xla_cpu_multi_thread_eigen=false").strip()

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import arm_env  # noqa: E402,F401  (registers ArmHoldingRod-v0)
from arm_env import costs, dynamics, kernels  # noqa: E402
from arm_env.kernels import HAVE_NUMBA, njit  # noqa: E402
from arm_env.tasks import make_task  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from report import tee_report  # noqa: E402

SIZES = (1, 64, 1024, 4096)
JAX_SIZES = (64, 1024, 4096)
OVERHEAD_TARGET_US = 20.0
JAX_RATIO_TARGET = 1.5
BOUND_FRACTION_TARGET = 0.5
BOUND_N = 4096


# ---------------------------------------------------------------------------- single env
def single_env_steps_per_s(env_id: str, seconds: float, **kwargs) -> float:
    env = gym.make(env_id, **kwargs)
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(1000)]
    for a in actions[:50]:  # warm up (numba compile, passive checker)
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    env.reset()
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        for a in actions:
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                env.reset()
        steps += len(actions)
    return steps / (time.perf_counter() - start)


# ---------------------------------------------------------------------------- vector env
def _actions(num_envs: int) -> np.ndarray:
    batches = int(np.clip(65536 // num_envs, 8, 64))
    return np.random.default_rng(0).uniform(-100.0, 100.0, (batches, num_envs, 3))


def vector_runner(num_envs: int) -> Callable[[], int]:
    """One pass of the vector env through its pre-sampled actions; returns its transitions."""
    env = gym.make_vec("ArmHoldingRod-v0", num_envs=num_envs,
                       vectorization_mode="vector_entry_point")
    env.reset(seed=0)
    actions = _actions(num_envs)
    step = env.step
    for a in actions[:5]:
        step(a)

    def run() -> int:
        for a in actions:
            step(a)
        return actions.size // 3

    return run


def interleaved(runners: dict[str, Callable[[], int]], seconds: float,
                chunk: float = 0.05) -> dict[str, tuple[float, float]]:
    """``(transitions/s, CPU time / wall time)`` of each runner, run in turns of ``chunk``
    seconds until each has run ``seconds``: all of them see the same load of the machine."""
    done = dict.fromkeys(runners, 0)
    wall = dict.fromkeys(runners, 0.0)
    cpu = dict.fromkeys(runners, 0.0)
    while min(wall.values()) < seconds:
        for name, run in runners.items():
            t0, c0 = time.perf_counter(), time.process_time()
            while time.perf_counter() - t0 < chunk:
                done[name] += run()
            wall[name] += time.perf_counter() - t0
            cpu[name] += time.process_time() - c0
    return {k: (done[k] / wall[k], cpu[k] / wall[k]) for k in runners}


# ---------------------------------------------------------------------------- JAX peer
def _with_numpy(module: types.ModuleType, namespace: object) -> dict:
    """The functions of ``module`` re-bound to globals where ``np`` is ``namespace``."""
    glb = dict(vars(module))
    glb["np"] = namespace
    for name, obj in vars(module).items():
        if isinstance(obj, types.FunctionType) and obj.__module__ == module.__name__:
            glb[name] = types.FunctionType(obj.__code__, glb, name, obj.__defaults__,
                                           obj.__closure__)
    return glb


def jax_runner(num_envs: int) -> Callable[[], int] | str:
    """One pass of the JAX peer through the vector env's actions (as :func:`vector_runner`),
    or why there is none."""
    try:
        import jax
        import jax.numpy as jnp
    except ImportError:
        return "jax not installed (pip install jax)"
    jax.config.update("jax_enable_x64", True)
    env = gym.make_vec("ArmHoldingRod-v0", num_envs=num_envs,
                       vectorization_mode="vector_entry_point").unwrapped
    task, params = make_task("reach_point", env.params), env.params
    dyn = _with_numpy(dynamics, jnp)
    cst = _with_numpy(costs, jnp)
    accel, cost_kernel, effort_kernel = (dyn[kernels.acceleration.__name__],
                                         cst[kernels.cost.__name__],
                                         cst[kernels.effort.__name__])
    k = tuple(float(v) for v in params.constants)
    dt = float(params.dt)
    spec = np.array(task.running_spec)

    def one(x, u):
        a0, a1, a2 = accel(x, k)[:3]
        new = x + dt * jnp.stack([x[3], x[4], x[5], a0, a1, a2, u[0], u[1], u[2]])
        running = cost_kernel(x, spec, 1.0, k, 0, False, None, None) * dt
        effort = effort_kernel(u, spec, 1.0, 0, None) * dt
        return new, -(running + effort)

    step = jax.jit(jax.vmap(one))
    # same numbers as the vector env (one step from its start, then one more)
    obs, _ = env.reset(seed=0)
    U = np.random.default_rng(1).uniform(-100.0, 100.0, (2, num_envs, 3))
    X = jnp.asarray(obs)
    for u in U:
        obs, rewards, *_ = env.step(u)
        X, r = step(X, jnp.asarray(u))
        if not (np.allclose(np.asarray(X), obs, rtol=1e-12, atol=1e-12)
                and np.allclose(np.asarray(r), rewards, rtol=1e-12, atol=1e-15)):
            return "the JAX step differs from the vector env's; not timed"
    actions = [jnp.asarray(a) for a in _actions(num_envs)]
    state = [jnp.asarray(obs)]
    for u in actions[:5]:
        state[0] = step(state[0], u)[0]

    def run() -> int:
        X = state[0]
        for u in actions:
            X, r = step(X, u)
        state[0] = X.block_until_ready()
        return len(actions) * num_envs

    return run


# ---------------------------------------------------------------------------- compute bound
@njit(cache=False, _nrt=False)  # no reference counting of the row views
def _bound_kernel(X, X0, U, k, dt, w2, w_twist, t, n_steps):  # pragma: no cover - compiled
    """The arithmetic of the vector env's transitions, on the same states: from ``X0``, one
    Euler step (3.4) per action batch of ``U`` (in place), the gripper (2.1) of the new state
    and the twist and effort terms of the reward; back to ``X0`` after ``n_steps``."""
    acc = 0.0
    for b in range(U.shape[0]):
        if t == n_steps:
            for i in range(X.shape[0]):
                for j in range(9):
                    X[i, j] = X0[j]
            t = 0
        for i in range(X.shape[0]):
            x, u = X[i], U[b, i]
            a0, a1, a2 = kernels.acceleration(x, k)[:3]
            t0, t1, t2 = x[0], x[1], x[2]
            twist = t0 * t0 + (t1 - t0) * (t1 - t0) + (t2 - t1) * (t2 - t1)
            acc += (w_twist * twist + w2 * (u[0] * u[0] + u[1] * u[1] + u[2] * u[2])) * dt
            x[0], x[1], x[2] = x[0] + dt * x[3], x[1] + dt * x[4], x[2] + dt * x[5]
            x[3], x[4], x[5] = x[3] + dt * a0, x[4] + dt * a1, x[5] + dt * a2
            x[6], x[7], x[8] = x[6] + dt * u[0], x[7] + dt * u[1], x[8] + dt * u[2]
            gx, gy = kernels.gripper(x, k)
            acc += gx + gy
        t += 1
    return acc, t


def bound_runner() -> Callable[[], int]:
    """One pass of :func:`_bound_kernel` through the actions the vector env at
    :data:`BOUND_N` envs gets (:func:`_actions`), on the trajectories it follows (default
    task: the same start and horizon); returns the transitions."""
    task = make_task("reach_point")
    params = arm_env.ArmParams()
    x0 = np.array(task.x_start)
    X = np.tile(x0, (BOUND_N, 1))
    U = _actions(BOUND_N)
    k, dt, n_steps = params.constants, params.dt, params.n_steps
    w2, w_twist = task.w2, task.w_twist
    clock = [n_steps]  # start with a reset, as the env's first episode

    def run() -> int:
        clock[0] = _bound_kernel(X, x0, U, k, dt, w2, w_twist, clock[0], n_steps)[1]
        return U.shape[0] * BOUND_N

    run()
    return run


# ---------------------------------------------------------------------------- report
def _range(values: list[float], fmt: str) -> str:
    lo, hi = min(values), max(values)
    return format(lo, fmt) if format(lo, fmt) == format(hi, fmt) else \
        f"{format(lo, fmt)}-{format(hi, fmt)}"


def _verdict(values: list[float], ok: Callable[[float], bool]) -> str:
    if all(ok(v) for v in values):
        return "MET"
    if ok(float(np.median(values))):
        return f"MET (median; {sum(ok(v) for v in values)}/{len(values)} repeats)"
    return "NOT MET"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=1.0, help="time per measurement [s]")
    parser.add_argument("--repeats", type=int, default=3, help="side-by-side repeats")
    parser.add_argument("--out", default="results/env_throughput.md",
                        help="Markdown report ('' to print only)")
    args = parser.parse_args()
    cpu = None
    if hasattr(os, "sched_setaffinity"):
        cpu = min(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cpu})
    with tee_report(args.out or None, "Environment throughput"):
        run(args.seconds, args.repeats, cpu)


def run(seconds: float, repeats: int, cpu: int | None) -> None:
    print(f"numba: {HAVE_NUMBA}, cpus: {os.cpu_count()}, pinned to CPU {cpu}, "
          f"NUMBA_NUM_THREADS=1, {repeats} repeats of {seconds:g} s per measurement\n")
    print("## Single environment\n")
    acro = single_env_steps_per_s("Acrobot-v1", 2 * seconds)
    ours = single_env_steps_per_s("ArmHoldingRod-v0", 2 * seconds)
    obst = single_env_steps_per_s("ArmHoldingRod-v0", 2 * seconds, task="obstacle")
    print("```")
    print(f"{'environment':34s} {'steps/s':>12s} {'vs Acrobot':>11s}  target")
    print(f"{'Acrobot-v1 (gym.make)':34s} {acro:12,.0f}")
    print(f"{'ArmHoldingRod-v0 (gym.make)':34s} {ours:12,.0f} {ours / acro:10.2f}x  "
          f"{'MET' if ours >= 2 * acro else 'NOT MET'} (>= 2x Acrobot)")
    print(f"{'ArmHoldingRod-v0 task=obstacle':34s} {obst:12,.0f} {obst / acro:10.2f}x")
    print("```\n")

    ours_runs = {n: vector_runner(n) for n in SIZES}
    jax_runs: dict[int, Callable[[], int]] = {}
    why_no_jax = ""
    for n in JAX_SIZES:
        peer = jax_runner(n)
        if isinstance(peer, str):
            why_no_jax, jax_runs = peer, {}
            break
        jax_runs[n] = peer
    bound_run = bound_runner()
    ours_r: dict[int, list[float]] = {n: [] for n in SIZES}
    ours_cpu: dict[int, list[float]] = {n: [] for n in SIZES}
    jax_r: dict[int, list[float]] = {n: [] for n in jax_runs}
    jax_cpu: dict[int, list[float]] = {n: [] for n in jax_runs}
    bound: list[float] = []
    for _ in range(repeats):
        for n in SIZES:
            runners = {"ours": ours_runs[n]}
            if n in jax_runs:
                runners["jax"] = jax_runs[n]
            if n == BOUND_N:
                runners["bound"] = bound_run
            rates = interleaved(runners, seconds)
            ours_r[n].append(rates["ours"][0])
            ours_cpu[n].append(rates["ours"][1])
            if "jax" in rates:
                jax_r[n].append(rates["jax"][0])
                jax_cpu[n].append(rates["jax"][1])
            if "bound" in rates:
                bound.append(1e9 / rates["bound"][0])

    print("## Vector env (1 thread)\n")
    print("```")
    print(f"{'envs':>5s} {'us/step':>13s} {'cpu/wall':>9s} {'transitions/s':>23s} "
          f"{'ns/transition':>14s} {'JAX jit(vmap) /s':>23s} {'JAX cpu/wall':>12s} "
          f"{'vs JAX':>11s}")
    ratios: dict[int, list[float]] = {}
    for n in SIZES:
        rates = ours_r[n]
        us = [n / r * 1e6 for r in rates]
        ns = [1e9 / r for r in rates]
        line = (f"{n:5d} {_range(us, '.1f'):>13s} {_range(ours_cpu[n], '.2f'):>9s} "
                f"{_range(rates, ',.0f'):>23s} {_range(ns, '.0f'):>14s}")
        if n in jax_r:
            ratios[n] = [a / b for a, b in zip(rates, jax_r[n])]
            line += (f" {_range(jax_r[n], ',.0f'):>23s} {_range(jax_cpu[n], '.2f'):>12s} "
                     f"{_range(ratios[n], '.2f') + 'x':>11s}")
        print(line)
    print("```\n")
    if why_no_jax:
        print(f"JAX column skipped: {why_no_jax}.\n")
    fractions = [b / (1e9 / r) for b, r in zip(bound, ours_r[BOUND_N])]
    print(f"Compute bound (compiled loop of the arithmetic only, {BOUND_N} states): "
          f"{_range(bound, '.1f')} ns per transition; the vector env at {BOUND_N} envs "
          f"reaches {_range(fractions, '.2f')} of it.\n")

    print("## Targets\n")
    overhead = [1e6 / r for r in ours_r[1]]
    overhead_cpu = [o * c for o, c in zip(overhead, ours_cpu[1])]
    rows = [(f"per-call overhead (1 env) <= {OVERHEAD_TARGET_US:g} us",
             f"{_range(overhead, '.1f')} us (CPU time {_range(overhead_cpu, '.1f')} us)",
             _verdict(overhead, lambda v: v <= OVERHEAD_TARGET_US))]
    for n in JAX_SIZES:
        if n in ratios:
            rows.append((f"{n} envs >= {JAX_RATIO_TARGET:g}x JAX jit(vmap)",
                         f"{_range(ratios[n], '.2f')}x",
                         _verdict(ratios[n], lambda v: v >= JAX_RATIO_TARGET)))
        else:
            rows.append((f"{n} envs >= {JAX_RATIO_TARGET:g}x JAX jit(vmap)", "-",
                         "not measured (no JAX)"))
    rows.append((f"{BOUND_N} envs >= {BOUND_FRACTION_TARGET:g} of the compute bound",
                 _range(fractions, ".2f"),
                 _verdict(fractions, lambda v: v >= BOUND_FRACTION_TARGET)))
    rows.append(("1024 envs > 2,000,000 transitions/s", _range(ours_r[1024], ",.0f"),
                 _verdict(ours_r[1024], lambda v: v > 2e6)))
    print("| target | measured | verdict |\n|---|---|---|")
    for target, value, verdict in rows:
        print(f"| {target} | {value} | {verdict} |")
    print()


if __name__ == "__main__":
    main()
