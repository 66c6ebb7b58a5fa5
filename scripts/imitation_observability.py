"""What the goal observation hides on ``reach_state``: results/imitation_observability.md.

``python scripts/imitation_observability.py``

The goal observation (docs/benchmark.md#rl-ready-ids) gives the target *gripper point* of a
``reach_state`` instance, not its target state: the three target angular velocities
(``-5 + U(-1, 1)`` rad/s each) and one of the three target angles are not observed, so two
instances that differ only there look the same to any policy of the observation. This script
measures what that costs on the suite's ``reach_state`` instances: the expert's plan for the
instance with the unobserved part replaced by its mean (target velocities ``-5`` rad/s;
angles kept, so only the velocities are hidden here: a lower estimate), replayed on the true
instance, against ``J*``. The standard search (``search="standard"``) plans it.
"""

from __future__ import annotations

import time

import numpy as np

from arm_env.atomic import write_text
from arm_env.baselines.expert import solve_expert
from arm_env.tasks import Task
from arm_env.train.evaluation import run_episode
from arm_env.train.policies import PolicyEntry
from arm_env.train.suite import load_suite, suite_params


class Replay:
    """The plan's controls in order, open loop (SB3's ``predict``)."""

    def __init__(self, controls: np.ndarray) -> None:
        self.controls, self.k = controls, 0

    def predict(self, obs: np.ndarray, state: object = None, episode_start: object = None,
                deterministic: bool = True) -> tuple[np.ndarray, object]:
        u = self.controls[min(self.k, len(self.controls) - 1)]
        self.k += 1
        return u, state


def main() -> int:
    suite = load_suite()
    params = suite_params(suite)
    rows = []
    for ep in suite["episodes"]:
        if ep["task"]["name"] != "reach_state":
            continue
        task = Task.from_dict(ep["task"], params)
        target = np.array(task.target_state)
        blind = task.replace(target_state=tuple(np.r_[target[:3], -5.0, -5.0, -5.0,
                                                      target[6:]]))
        sol = solve_expert(blind, params, search="standard")
        res = run_episode(PolicyEntry("replay", lambda env, u=sol.controls: Replay(u),
                                      "state"), task, ep["seed"], "nominal", suite["env"])
        rows.append((ep["id"], -res["return"] / ep["optimal_cost"], ep["optimal_cost"],
                     np.abs(target[3:6] + 5.0).max()))
    ratios = np.array([r[1] for r in rows])
    lines = ["# reach_state: what the goal observation hides", "",
             "`python scripts/imitation_observability.py`, "
             f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}. The expert's plan for "
             "each suite v2 `reach_state` instance with its target velocities replaced by "
             "their mean (-5 rad/s, what the goal observation cannot tell apart), replayed "
             "on the true instance (nominal track):", "",
             f"median J/J* = {10 ** np.median(np.log10(ratios)):.3g} (min "
             f"{ratios.min():.3g}, max {ratios.max():.3g}) over {len(ratios)} instances.",
             "", "| instance | J/J* | J* | max abs target-velocity offset [rad/s] |",
             "|---|---|---|---|"]
    lines += [f"| {i} | {r:.3g} | {j:.4g} | {d:.2f} |" for i, r, j, d in rows]
    write_text("results/imitation_observability.md", "\n".join(lines) + "\n")
    print(lines[4])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
