r"""Do the RL-ready ids' torque-rate bounds cover the expert's actions?

The RL-ready ids (``ArmRod-<Task>-v0``, docs/benchmark.md#rl-ready-ids) scale actions in
``[-1, 1]`` to :data:`arm_env.registration.RL_ACTION_BOUNDS` and clip outside, so a bound
below the expert's largest ``|u|`` would make the expert's behaviour unreachable for a learner.
For ``--n`` random instances of every task (:func:`arm_env.tasks.sample_task` with its
default placement, default arm at ``dt = 1e-2``, i.e. ``ArmParams(dt=1e-2)``, seeds
``[seed, task, i]`` disjoint from the suite's ``[20_240_601, t, i]``) this script

1. solves the instance with :func:`arm_env.baselines.expert.solve_expert` (the wide search)
   and records the peak ``|u|`` of the plan (all three joints, all steps);
2. runs :class:`arm_env.baselines.policy.ILQRPolicy` (``mode="closed_loop"``) on
   ``gym.make("ArmHoldingRod-v0", task=<instance>, params=ArmParams(dt=1e-2),
   action_bound=1e4)`` (wide enough never to clip) and records the peak ``|u|`` of the
   actions it took (the plan comes from ``solve_expert``'s cache: the same problem).

Per task it prints and writes the median / p90 / max of both peaks and ``MET`` when every
instance's peak (plan and closed loop) is below the bound, else ``NOT MET``.

Usage: ``NUMBA_NUM_THREADS=1 python scripts/rl_action_bounds.py [--n 20] [--seed 9000000]
[--tasks reach_state ...] [--out results/rl_action_bounds.md]``.
"""

from __future__ import annotations

import argparse
import datetime
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import arm_env  # noqa: F401  (registers the ids)
from arm_env import TASK_NAMES, ArmParams, sample_task
from arm_env.atomic import write_text
from arm_env.baselines.expert import solve_expert
from arm_env.baselines.policy import ILQRPolicy
from arm_env.registration import RL_ACTION_BOUNDS, RL_DT

REPO = Path(__file__).resolve().parents[1]
DEFAULT_SEED = 9_000_000  # suite [20_240_601, t, i]; verify_expert_search [7_000_000, t, i]
WIDE_BOUND = 1e4  # N m/s: the env's bound while measuring, far above any plan


def _git_state() -> str:
    """The commit, and the uncommitted files of the code that the numbers depend on."""
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO,
                                capture_output=True, text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--",
                                "arm_env", "baselines", "scripts/rl_action_bounds.py"],
                               cwd=REPO, capture_output=True, text=True,
                               check=True).stdout.split("\n")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    dirty = [line[3:] for line in dirty if line.strip()]
    if not dirty:
        return commit + " (arm_env/, baselines/ and this script as committed)"
    return commit + " (uncommitted changes in " + ", ".join(dirty) + ")"


def closed_loop_peak(task: arm_env.tasks.Task, params: ArmParams) -> tuple[float, bool]:
    """Peak ``|action|`` of the closed-loop expert on ``task``; and whether it diverged."""
    env = gym.make("ArmHoldingRod-v0", task=task, params=params, action_bound=WIDE_BOUND)
    try:
        policy = ILQRPolicy(env, mode="closed_loop")
        obs, _ = env.reset(seed=0)
        peak, diverged = 0.0, False
        while True:
            action, _ = policy.predict(obs, deterministic=True)
            peak = max(peak, float(np.max(np.abs(action))))
            obs, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                diverged = bool(info.get("diverged", False))
                return peak, diverged
    finally:
        env.close()


def _stats(v: np.ndarray) -> tuple[float, float, float]:
    return float(np.median(v)), float(np.percentile(v, 90)), float(np.max(v))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=20, help="instances per task")
    ap.add_argument("--seed", type=int, default=DEFAULT_SEED)
    ap.add_argument("--tasks", nargs="+", choices=TASK_NAMES, default=list(TASK_NAMES))
    ap.add_argument("--out", default="results/rl_action_bounds.md")
    args = ap.parse_args(argv)
    if args.n < 1:
        ap.error("--n must be at least 1")
    started = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    git = _git_state()
    params = ArmParams(dt=RL_DT)
    t0 = time.perf_counter()
    rows, details = [], []
    verdict_all = True
    for name in args.tasks:
        t_num = TASK_NAMES.index(name)
        plan_peaks, loop_peaks, n_div = [], [], 0
        for i in range(args.n):
            rng = np.random.default_rng([args.seed, t_num, i])
            task = sample_task(name, rng, params)
            sol = solve_expert(task, params)
            plan_peak = float(np.max(np.abs(sol.controls)))
            loop_peak, diverged = closed_loop_peak(task, params)
            n_div += diverged
            plan_peaks.append(plan_peak)
            loop_peaks.append(loop_peak)
            details.append(f"| {name} | {i} | {sol.cost:.6g} | {sol.stop_reason} | "
                           f"{plan_peak:.1f} | {loop_peak:.1f} |")
            print(f"{name:14s} {i:3d}  J*={sol.cost:.6g}  plan {plan_peak:8.1f}  "
                  f"closed loop {loop_peak:8.1f}  ({time.perf_counter() - t0:.0f} s)",
                  flush=True)
        bound = RL_ACTION_BOUNDS[name]
        pp, lp = np.array(plan_peaks), np.array(loop_peaks)
        met = bool(pp.max() < bound and lp.max() < bound and n_div == 0)
        verdict_all &= met
        ps, ls = _stats(pp), _stats(lp)
        rows.append(f"| {name} | {bound:g} | {ps[0]:.1f} / {ps[1]:.1f} / {ps[2]:.1f} | "
                    f"{ls[0]:.1f} / {ls[1]:.1f} / {ls[2]:.1f} | {lp.max() / bound:.2f} | "
                    f"{n_div} | {'MET' if met else 'NOT MET'} |")
    elapsed = time.perf_counter() - t0
    head = ("| task | bound [N·m/s] | plan peak \\|u\\| median / p90 / max | "
            "closed-loop peak \\|u\\| median / p90 / max | max / bound | diverged | verdict |\n"
            "|---|---|---|---|---|---|---|")
    cmd = "NUMBA_NUM_THREADS=1 python scripts/rl_action_bounds.py " + " ".join(
        argv if argv is not None else sys.argv[1:])
    text = f"""# RL-ready ids: do the action bounds cover the expert?

Generated by `scripts/rl_action_bounds.py` (the bounds: `arm_env.registration.RL_ACTION_BOUNDS`,
docs/benchmark.md#rl-ready-ids).

* command: `{cmd.strip()}`
* date: {started}; git commit: {git}; run time {elapsed:.0f} s
* instances: {args.n} per task, `sample_task(name, default_rng([{args.seed}, task index, i]),
  ArmParams(dt=1e-2))` (default placement), seeds disjoint from the suite's
  `[20_240_601, t, i]`
* plan: `solve_expert(task, ArmParams(dt=1e-2))` (wide search); peak = max over steps and
  joints of `|u|`
* closed loop: `ILQRPolicy(env, mode="closed_loop")` on `gym.make("ArmHoldingRod-v0",
  task=<instance>, params=ArmParams(dt=1e-2), action_bound=1e4)` (no clipping); peak of the
  actions taken
* verdict: MET when every instance's plan and closed-loop peak is below the bound and no
  episode diverged

{head}
{chr(10).join(rows)}

Overall: {'every bound MET' if verdict_all else 'a bound is NOT MET'}.

## Per instance

| task | i | J* | stop | plan peak | closed-loop peak |
|---|---|---|---|---|---|
{chr(10).join(details)}
"""
    out = Path(args.out)
    if not out.is_absolute():
        out = REPO / out
    write_text(out, text)
    print()
    print(head)
    print("\n".join(rows))
    print(f"\n{'every bound MET' if verdict_all else 'a bound is NOT MET'}; "
          f"wrote {out} ({elapsed:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
