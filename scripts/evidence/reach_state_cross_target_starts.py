"""Are the stored ``J*`` of suite v2's ``reach_state`` instances the best known? Cross-target
starts.

For each ``reach_state`` instance of the suite, solve the same instance with its target
rates replaced by their mean (-5 rad/s, the centre of ``sample_task``'s draw; the standard
search), then polish that plan on the true instance with L-BFGS (adjoint gradient) and IPOPT
(``arm_env.baselines.verify``). A start from another instance's optimum is one the expert's
search does not try. Prints every instance whose polished ``J`` is below the stored
``optimal_cost``; ``--store`` writes it into the suite as the best known ``J*``
(``optimal_source``, ``expert_cost``; as ``scripts/verify_expert_search.py --store-best``).

Usage: ``python scripts/evidence/reach_state_cross_target_starts.py [--suite PATH] [--store]``
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from arm_env.baselines.expert import solve_expert
from arm_env.baselines.verify import polish
from arm_env.tasks import Task
from arm_env.train import suite as suite_mod
from arm_env.train.common import write_json


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--suite", type=Path, default=suite_mod.SUITE_PATH)
    ap.add_argument("--store", action="store_true", help="store lower J* in the suite file")
    args = ap.parse_args(argv)
    suite = json.loads(args.suite.read_text())
    params = suite_mod.suite_params(suite)
    found: dict[str, tuple[float, str]] = {}
    for ep in suite["episodes"]:
        if ep["task"]["name"] != "reach_state":
            continue
        task = Task.from_dict(ep["task"], params)
        target = np.asarray(task.target_state)
        other = task.replace(target_state=tuple(np.r_[target[:3], -5.0, -5.0, -5.0,
                                                      target[6:]]))
        _, J = polish(task, params, solve_expert(other, params, search="standard",
                                                 cache=False).controls)
        found[ep["id"]] = (J, "ipopt:cross-target (mean-rate plan, L-BFGS, IPOPT)")
        print(f"{ep['id']}: stored J* {ep['optimal_cost']:.10g}, from the mean-rate plan "
              f"{J:.10g}", flush=True)
    changed = suite_mod.store_lower_optimum(suite, found)
    print(f"lower J* on {changed}")
    if args.store and changed:
        write_json(args.suite, suite)
        print(f"stored them in {args.suite}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
