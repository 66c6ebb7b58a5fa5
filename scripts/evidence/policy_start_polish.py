"""Are the stored ``J*`` of the suite the best known? Starts from learned policies' episodes.

A learned policy may find a cheaper movement than the expert's search (a different local
minimum). For the rows given as the leaderboard takes them (``--policy NAME[@TASK]=MODEL``),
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

from arm_env.baselines.verify import polish
from arm_env.rollout import rollout_episode
from arm_env.tasks import Task
from arm_env.train import evaluation
from arm_env.train import leaderboard as lb
from arm_env.train import suite as suite_mod
from arm_env.train.common import make_env, write_json
from arm_env.train.policies import NOMINAL_BOUND


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--policy", action="append", default=[], metavar="NAME[@TASK]=MODEL")
    ap.add_argument("--max-ratio", type=float, default=1.5)
    ap.add_argument("--suite", type=Path, default=suite_mod.SUITE_PATH)
    ap.add_argument("--store", action="store_true", help="store lower J* in the suite file")
    args = ap.parse_args(argv)
    if not np.isfinite(args.max_ratio) or args.max_ratio < 1:
        ap.error("--max-ratio must be a finite number >= 1")
    entries = lb._extra_entries(argparse.Namespace(policy=args.policy, vecnormalize=[]), [])
    suite = json.loads(args.suite.read_text())
    params = suite_mod.suite_params(suite)
    found: dict[str, tuple[float, str]] = {}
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
            _, J = polish(task, params, np.asarray(run.actions, dtype=np.float64))
            print(f"{entry.name} run {entry.run} {ep['id']}: policy J / J* "
                  f"{-run.total_return / ep['optimal_cost']:.4f}, polished {J:.10g} vs "
                  f"stored {ep['optimal_cost']:.10g}", flush=True)
            if J < found.get(ep["id"], (np.inf, ""))[0]:
                found[ep["id"]] = (J, f"ipopt:from the {entry.name} policy's episode "
                                      f"(L-BFGS, IPOPT)")
    changed = suite_mod.store_lower_optimum(suite, found)
    print(f"lower J* on {len(changed)} instances: {changed}", file=sys.stderr)
    if args.store and changed:
        write_json(args.suite, suite)
        print(f"stored them in {args.suite}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
