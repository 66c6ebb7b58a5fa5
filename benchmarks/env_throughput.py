"""Throughput of ArmHoldingRod-v0 against Acrobot-v1, and of the native vector env.

Usage: ``python benchmarks/env_throughput.py [--seconds 2]``. Single environments are built
with ``gym.make`` (default wrappers) and stepped with pre-sampled actions; episodes are reset
when they end. Targets: single env >= 2x Acrobot-v1; 1024 vector envs > 2,000,000
transitions/s.
"""

from __future__ import annotations

import argparse
import os
import time

import gymnasium as gym
import numpy as np

import arm_env  # noqa: F401  (registers ArmHoldingRod-v0)
from arm_env._jit import HAVE_NUMBA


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


def vector_transitions_per_s(num_envs: int, seconds: float) -> float:
    env = gym.make_vec("ArmHoldingRod-v0", num_envs=num_envs,
                       vectorization_mode="vector_entry_point")
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-100.0, 100.0, (64, num_envs, 3))
    for a in actions[:5]:
        env.step(a)
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        for a in actions:
            env.step(a)
        steps += len(actions)
    return steps * num_envs / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seconds", type=float, default=2.0, help="time per measurement [s]")
    args = parser.parse_args()
    print(f"numba: {HAVE_NUMBA}, cpus: {os.cpu_count()}")
    acro = single_env_steps_per_s("Acrobot-v1", args.seconds)
    ours = single_env_steps_per_s("ArmHoldingRod-v0", args.seconds)
    obst = single_env_steps_per_s("ArmHoldingRod-v0", args.seconds, task="obstacle")
    rows = [
        ("Acrobot-v1 (gym.make)", acro, "", ""),
        ("ArmHoldingRod-v0 (gym.make)", ours, f"{ours / acro:.2f}x",
         "met" if ours >= 2 * acro else "NOT met (>= 2x Acrobot)"),
        ("ArmHoldingRod-v0 task=obstacle", obst, f"{obst / acro:.2f}x", "(no target)"),
    ]
    for n in (1, 64, 1024):
        rate = vector_transitions_per_s(n, args.seconds)
        target = ""
        if n == 1024:
            target = "met" if rate > 2e6 else "NOT met (> 2,000,000/s)"
        rows.append((f"vector env, {n} envs", rate, f"{rate / acro:.1f}x", target))
    print(f"{'environment':34s} {'steps/s':>14s} {'vs Acrobot':>11s}  target")
    for name, rate, ratio, target in rows:
        print(f"{name:34s} {rate:14,.0f} {ratio:>11s}  {target}")


if __name__ == "__main__":
    main()
