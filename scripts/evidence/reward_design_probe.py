"""Would a different reward make SB3's PPO defaults learn on ReachState and ReachSpeed?

SB3's PPO with its defaults (``PPO("MlpPolicy", env, seed=0)``) on an RL-ready id, with up to
three changes to the reward the learner sees (the evaluation always scores the id's own cost
``J = info["episode_cost"]``, (3.5)):

* ``--limit L``: the id's ``divergence_limit`` (1e6 by default) lowered to ``L``, so a
  diverging episode is charged the terminal cost of a smaller state
  (``results/divergence_scale.md``);
* ``--scale c``: rewards multiplied by ``c`` (``J0`` of order 1-10 instead of 1e4-1e6);
* ``--shaping``: potential-based shaping with the terminal cost ``T`` (Ng, Harada and Russell
  1999): the reward of step ``k`` becomes ``-(running + effort) dt + T(x^k) - T(x^{k+1})``,
  so the return is ``-J + T(x^1)``, a constant of the instance away from ``-J`` (the same
  optimal policy), but the terminal cost is paid step by step as the arm approaches.

Every 25 000 steps the deterministic policy plays the 10 eval instances of
``benchmarks/rl_defaults.py`` (``reset(seed=1_000_000 + i)``); printed: the median over them of
``J0 / J`` (how many times better than doing nothing; 1 = no better) and of ``J``.

    python scripts/evidence/reward_design_probe.py --env-id ArmRod-ReachState-v0 \\
        --limit 100 --scale 1e-5 --shaping --steps 200000
"""

from __future__ import annotations

import argparse
import sys

import gymnasium as gym
import numpy as np

import arm_env  # noqa: F401  (registers the ids)

EVAL_SEED0 = 1_000_000
EVAL_EVERY = 25_000


class TerminalCostShaping(gym.Wrapper):
    """Potential-based shaping by the terminal cost, and a constant reward scale."""

    def __init__(self, env: gym.Env, scale: float, shaping: bool) -> None:
        super().__init__(env)
        self.scale, self.shaping, self._t = scale, shaping, 0.0

    def _terminal(self) -> float:
        u = self.env.unwrapped
        return float(u.task.terminal_cost(u.params, u._x))

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._t = self._terminal()
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        if self.shaping:
            t_new = self._terminal()
            # the last step's reward (and a divergence's charge) already holds -T of the
            # final state: add T of the previous one; before it, add T(x^k) - T(x^{k+1})
            reward += self._t if terminated else self._t - t_new
            self._t = t_new
        return obs, reward * self.scale, terminated, truncated, info


def evaluate(env: gym.Env, policy, seeds: list[int]) -> np.ndarray:
    """``J`` of each eval instance (``info["episode_cost"]`` at the episode's end)."""
    costs = []
    for s in seeds:
        obs, _ = env.reset(seed=s)
        for _ in range(env.unwrapped.n_steps + 1):
            obs, _, terminated, truncated, info = env.step(policy(obs))
            if terminated or truncated:
                break
        costs.append(info["episode_cost"])
    return np.asarray(costs)


def main(argv: list[str] | None = None) -> int:
    import torch
    from stable_baselines3 import PPO

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--env-id", default="ArmRod-ReachState-v0")
    ap.add_argument("--limit", type=float, default=1e6, help="divergence_limit (default 1e6)")
    ap.add_argument("--scale", type=float, default=1.0, help="reward scale (default 1)")
    ap.add_argument("--shaping", action="store_true", help="terminal-cost shaping")
    ap.add_argument("--steps", type=int, default=200_000)
    ap.add_argument("--episodes", type=int, default=10)
    args = ap.parse_args(argv)
    if not (0 < args.limit <= 1e8 and 0 < args.scale <= 1e3):
        ap.error("--limit must be in (0, 1e8] and --scale in (0, 1e3]")
    if not (EVAL_EVERY <= args.steps <= 10_000_000 and 1 <= args.episodes <= 100):
        ap.error(f"--steps must be in [{EVAL_EVERY}, 1e7] and --episodes in [1, 100]")
    torch.set_num_threads(1)
    train_env = TerminalCostShaping(gym.make(args.env_id, divergence_limit=args.limit),
                                    args.scale, args.shaping)
    eval_env = gym.make(args.env_id, divergence_limit=args.limit)
    seeds = [EVAL_SEED0 + i for i in range(args.episodes)]
    j0 = evaluate(eval_env, lambda o: np.zeros(3, np.float32), seeds)
    model = PPO("MlpPolicy", train_env, seed=0, verbose=0)
    print(f"{args.env_id} limit {args.limit:g} scale {args.scale:g} shaping {args.shaping}: "
          f"median J0 {np.median(j0):.3g}", flush=True)
    for k in range(args.steps // EVAL_EVERY):
        model.learn(EVAL_EVERY, reset_num_timesteps=False)
        j = evaluate(eval_env, lambda o: model.predict(o, deterministic=True)[0], seeds)
        print(f"  step {(k + 1) * EVAL_EVERY:8d}  median J0/J {np.median(j0 / j):6.3g}  "
              f"median J {np.median(j):9.3g}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
