"""How large are the returns an RL learner sees on the RL-ready ids, diverging episodes included?

For each RL-ready id and ``--episodes`` instances (``reset(seed=EVAL_SEED0 + i)``, the eval
instances of ``benchmarks/rl_defaults.py``), play three exploring policies of the kind an
RL learner starts with: uniform random actions (``action_space.sample()``, seeded), a
random sign per joint held for 10 steps (bang-bang at the action bound), and the zero policy.
Prints per id the optimum's cost ``J*`` (the expert's, at the id's ``dt``), the zero policy's
``J0``, and per exploring policy the fraction of episodes that diverge and the quantiles of
the cost ``J = -return`` (a diverging episode is charged its costs so far, the terminal cost at
its last finite state, the divergence penalty and ``J0``: docs/tasks.md#divergence). It also
prints the largest state entry of the expert's plans, for comparison with the ids'
``divergence_limit``.

    python scripts/evidence/divergence_scale.py [--episodes 10]
"""

from __future__ import annotations

import argparse
import sys

import gymnasium as gym
import numpy as np

import arm_env  # noqa: F401  (registers the ids)
from arm_env.baselines.expert import solve_expert
from arm_env.registration import RL_IDS

EVAL_SEED0 = 1_000_000


def play(env: gym.Env, seed: int, policy: str, rng: np.random.Generator) -> tuple[float, bool]:
    """Cost ``J`` and whether the episode diverged."""
    env.reset(seed=seed)
    env.action_space.seed(seed)
    total, diverged, k = 0.0, False, 0
    hold = np.zeros(env.action_space.shape, dtype=np.float32)
    for k in range(env.unwrapped.n_steps):
        if policy == "uniform":
            a = env.action_space.sample()
        elif policy == "bang":
            if k % 10 == 0:
                hold = rng.choice([-1.0, 1.0], size=hold.shape).astype(np.float32)
            a = hold
        else:
            a = np.zeros(env.action_space.shape, dtype=np.float32)
        _, reward, terminated, truncated, info = env.step(a)
        total += reward
        if terminated or truncated:
            diverged = bool(info.get("diverged", False))
            break
    return -total, diverged


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", type=int, default=10)
    args = ap.parse_args(argv)
    if not 1 <= args.episodes <= 1000:
        ap.error("--episodes must be in [1, 1000]")
    print("| id | divergence limit | J* median | expert's largest state entry | J0 median "
          "| policy | diverged | J median | J 90th pct | J max |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for env_id in RL_IDS.values():
        env = gym.make(env_id)
        seeds = [EVAL_SEED0 + i for i in range(args.episodes)]
        j_star, biggest = [], 0.0
        for s in seeds:
            env.reset(seed=s)
            sol = solve_expert(env.unwrapped.task, env.unwrapped.params)
            j_star.append(sol.cost)
            biggest = max(biggest, float(np.abs(np.asarray(sol.states)).max()))
        rng = np.random.default_rng(0)
        zero = [play(env, s, "zero", rng)[0] for s in seeds]
        for policy in ("uniform", "bang"):
            runs = [play(env, s, policy, rng) for s in seeds]
            costs = np.array([c for c, _ in runs])
            print(f"| {env_id} | {env.unwrapped.divergence_limit:.0e} "
                  f"| {np.median(j_star):.3g} | {biggest:.3g} | {np.median(zero):.3g} "
                  f"| {policy} | {sum(d for _, d in runs)} of {len(runs)} "
                  f"| {np.median(costs):.3g} | {np.percentile(costs, 90):.3g} "
                  f"| {costs.max():.3g} |", flush=True)
        env.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
