"""Where the terminal cost of ``ArmRod-ReachState-v0`` comes from: angles, rates or torques?

``reach_state``'s cost is its terminal cost only, ``w_final |x - x_final|^2`` over the whole
9-D state (docs/tasks.md): angles [rad], rates [rad/s] and torques [N·m] weigh alike. For the
zero policy and uniform random actions (``action_space.sample()``, seeded) on the eval
instances of ``benchmarks/rl_defaults.py`` (``reset(seed=1_000_000 + i)``), prints the median
over instances of the squared final error of each group, and how many episodes diverged.

    python scripts/evidence/reach_state_terminal_error.py [--episodes 10]
"""

from __future__ import annotations

import argparse
import sys

import gymnasium as gym
import numpy as np

import arm_env  # noqa: F401  (registers the ids)

EVAL_SEED0 = 1_000_000


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", type=int, default=10)
    args = ap.parse_args(argv)
    if not 1 <= args.episodes <= 1000:
        ap.error("--episodes must be in [1, 1000]")
    env = gym.make("ArmRod-ReachState-v0")
    print("| policy | angles | rates | torques | diverged |")
    print("|---|---|---|---|---|")
    for policy in ("zero", "uniform"):
        rows = []
        for i in range(args.episodes):
            env.reset(seed=EVAL_SEED0 + i)
            env.action_space.seed(i)
            for _ in range(env.unwrapped.n_steps):
                a = (np.zeros(3, np.float32) if policy == "zero"
                     else env.action_space.sample())
                _, _, terminated, truncated, info = env.step(a)
                if terminated or truncated:
                    break
            u = env.unwrapped
            sq = (u._x - u.task.target_state) ** 2
            rows.append((sq[:3].sum(), sq[3:6].sum(), sq[6:].sum(), info["diverged"]))
        r = np.array(rows, dtype=float)
        med = np.median(r[:, :3], axis=0)
        print(f"| {policy} | {med[0]:.3g} | {med[1]:.3g} | {med[2]:.3g} "
              f"| {int(r[:, 3].sum())} of {len(r)} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
