"""Are the stored ``J*`` of the suite the best known? Starts from learned policies' episodes.

A learned policy may find a cheaper movement than the expert's search (a different local
minimum). For the rows given as the leaderboard takes them (``--policy NAME[@TASK]=SPEC``),
replay every nominal-track suite episode whose ``J / J*`` is below ``--max-ratio``, take its
actions as controls and polish them on the instance with L-BFGS (adjoint gradient) and IPOPT
(``arm_env.baselines.verify``). Prints every instance where the polished ``J`` is below the
stored ``optimal_cost`` by more than 1e-6 relative; ``--store`` writes the lowest into the
suite file as the best known ``J*`` (``optimal_source``, ``expert_cost``, as
``scripts/verify_expert_search.py --store-best`` does).

Usage: ``python scripts/evidence/policy_start_polish.py --policy dagger@reach_point=M.pt ...
[--max-ratio 1.5] [--suite PATH] [--store]``
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from arm_env.baselines.adjoint import cost_and_gradient
from arm_env.baselines.verify import run_ipopt, run_lbfgs
from arm_env.rollout import rollout_episode
from arm_env.tasks import Task
from arm_env.train import evaluation
from arm_env.train import leaderboard as lb
from arm_env.train import suite as suite_mod
from arm_env.train.common import make_env, write_json
from arm_env.train.policies import NOMINAL_BOUND

TOL = 1e-6


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--policy", action="append", default=[], metavar="NAME[@TASK]=SPEC")
    ap.add_argument("--max-ratio", type=float, default=1.5)
    ap.add_argument("--suite", type=Path, default=suite_mod.SUITE_PATH)
    ap.add_argument("--store", action="store_true", help="store lower J* in the suite file")
    args = ap.parse_args(argv)
    if not np.isfinite(args.max_ratio) or args.max_ratio < 1:
        ap.error("--max-ratio must be a finite number >= 1")
    entries = lb._extra_entries(argparse.Namespace(policy=args.policy, vecnormalize=[]), [])
    suite = json.loads(args.suite.read_text())
    params = suite_mod.suite_params(suite)
    best: dict[str, tuple[float, str]] = {}
    for entry in entries:
        for ep in suite["episodes"]:
            if entry.tasks is not None and ep["task"]["name"] not in entry.tasks:
                continue
            task = Task.from_dict(ep["task"], params)
            env = make_env(task=task, observation=entry.observation, dt=suite["env"]["dt"],
                           horizon=suite["env"]["horizon"], action_bound=NOMINAL_BOUND)
            try:
                run = rollout_episode(env, entry.make(env), seed=ep["seed"],
                                      transform=evaluation._clip, record=True)
            finally:
                env.close()
            if -run.total_return > args.max_ratio * ep["optimal_cost"]:
                continue
            u = np.asarray(run.actions, dtype=np.float64)
            u, *_ = run_lbfgs(task, params, u, max_iter=5000)
            u, *_ = run_ipopt(task, params, u, max_iter=300)
            J = float(cost_and_gradient(task, params, u)[0])
            stored = float(ep["optimal_cost"])
            lower = (stored - J) / stored > TOL
            print(f"{entry.name} run {entry.run} {ep['id']}: policy J / J* "
                  f"{-run.total_return / stored:.4f}, polished {J:.10g} vs stored {stored:.10g}"
                  + (" LOWER" if lower else ""), flush=True)
            if lower and J < best.get(ep["id"], (np.inf, ""))[0]:
                best[ep["id"]] = (J, f"ipopt:from the {entry.name} policy's episode "
                                     f"(L-BFGS, IPOPT)")
    for ep in suite["episodes"]:
        if ep["id"] in best:
            ep.setdefault("expert_cost", float(ep["optimal_cost"]))
            ep["optimal_cost"], ep["optimal_source"] = best[ep["id"]]
    print(f"lower J* on {len(best)} instances: {sorted(best)}", file=sys.stderr)
    if args.store and best:
        write_json(args.suite, suite)
        print(f"stored them in {args.suite}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
