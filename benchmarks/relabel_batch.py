"""Speed of the gate's relabelling episodes (``arm_env.train.dagger.forced_mode_costs``):
one episode at a time against episodes stepped together in lockstep batches.

A mode-gated model is run on the suite's instances of its task with each of its modes forced
(nominal track), first as the leaderboard runs an episode (``run_episode`` with the mode
forced on the gate, one ``predict`` per episode and step: the reference, timed before and
after the others in the same process), then through ``arm_env.train.batch_rollout.
batch_returns`` at several batch sizes. Printed per batch size: the wall time, its ratio to
the reference, the largest relative difference of the returns and whether every instance's
best mode is the same.

    python benchmarks/relabel_batch.py                     # writes results/relabel_batch.md
    python benchmarks/relabel_batch.py --instances 4 --out ''   # shorter, prints only
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from report import tee_report  # noqa: E402

DEFAULT_MODEL = "results/models/dagger/reach_speed/mbcs-n1000LRa-1000-s0.pt"
BATCHES = (1, 16, 64, 256)


def reference_costs(policy, tasks, env_cfg) -> np.ndarray:
    """``J`` per task and mode, one leaderboard episode at a time (the mode forced on the
    gate): what ``forced_mode_costs`` ran before the batches."""
    from arm_env.train.dagger import learner_entry
    from arm_env.train.evaluation import run_episode
    from arm_env.train.modes import ForcedGate

    own = policy.gate
    forced = ForcedGate(own)
    costs = np.empty((len(tasks), own.n_modes))
    policy.gate = forced
    try:
        for i, task in enumerate(tasks):
            for c in range(own.n_modes):
                forced.mode = c
                costs[i, c] = -run_episode(learner_entry(policy), task, 0, "nominal",
                                           env_cfg)["return"]
    finally:
        policy.gate = own
    return costs


def run(model: str, instances: int) -> None:
    import torch

    from arm_env.tasks import Task
    from arm_env.train.bc import BCPolicy
    from arm_env.train.dagger import forced_mode_costs
    from arm_env.train.suite import SUITE_PATH, load_suite, suite_params

    torch.set_num_threads(1)
    policy = BCPolicy.load(ROOT / model)
    if policy.gate is None:
        raise SystemExit(f"{model} is not a mode-gated model")
    suite = load_suite(SUITE_PATH)
    params = suite_params(suite)
    task_name = policy.meta.get("task")
    tasks = [Task.from_dict(ep["task"], params) for ep in suite["episodes"]
             if ep["task"]["name"] == task_name][:instances]
    if not tasks:
        raise SystemExit(f"the suite has no instance of {task_name!r}")
    env_cfg = suite["env"]
    m = policy.gate.n_modes
    print(f"model {model} ({task_name}, {m} modes), {len(tasks)} suite instances: "
          f"{len(tasks) * m} episodes of {params.n_steps} steps per measurement; torch 1 thread")
    reference_costs(policy, tasks[:1], env_cfg)  # warm-up: numba caches, torch
    t0 = time.perf_counter()
    ref = reference_costs(policy, tasks, env_cfg)
    ref_s = time.perf_counter() - t0
    rows = []
    for b in BATCHES:
        t0 = time.perf_counter()
        costs = forced_mode_costs(policy, tasks, env_cfg, batch=b)
        rows.append((b, time.perf_counter() - t0, costs))
    t0 = time.perf_counter()
    ref_after = reference_costs(policy, tasks, env_cfg)
    ref_s = 0.5 * (ref_s + time.perf_counter() - t0)
    assert np.array_equal(ref, ref_after)
    print(f"\nreference (one episode at a time): {ref_s:.2f} s (mean of before and after)\n")
    print("| batch | wall [s] | speed-up vs reference | max relative difference of J | "
          "same best mode |")
    print("|---|---|---|---|---|")
    for b, wall, costs in rows:
        diff = float(np.max(np.abs(costs / ref - 1.0)))
        same = "all" if np.array_equal(costs.argmin(1), ref.argmin(1)) else \
            f"{int((costs.argmin(1) == ref.argmin(1)).sum())}/{len(tasks)}"
        print(f"| {b} | {wall:.2f} | {ref_s / wall:.1f} | {diff:.2g} | {same} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--model", default=DEFAULT_MODEL, help="a mode-gated BC model file")
    parser.add_argument("--instances", type=int, default=20,
                        help="suite instances of the model's task (at most 20)")
    parser.add_argument("--out", default="results/relabel_batch.md",
                        help="Markdown report ('' to print only)")
    args = parser.parse_args()
    if not 1 <= args.instances <= 1000:
        parser.error(f"--instances must be in [1, 1000], got {args.instances}")
    with tee_report(args.out or None, "Gate relabelling: episodes one at a time or batched"):
        run(args.model, args.instances)


if __name__ == "__main__":
    main()
