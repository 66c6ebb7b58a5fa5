"""``arm-rod demo``: make ``ArmHoldingRod-v0``, run a random, a zero and the iLQR policy.

Writes ``<out>/demo.png`` (a strip of rendered frames of each policy, one row per policy) and
``<out>/demo.gif`` (the random policy's episode), and prints each episode's return.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Sequence

import gymnasium as gym
import numpy as np

import arm_env  # noqa: F401  (registers ArmHoldingRod-v0)
from arm_env.atomic import atomic_write
from arm_env.rollout import rollout_episode


def _save_atomic(image, path: str, **kwargs) -> None:
    fmt = os.path.splitext(path)[1].lstrip(".").upper()
    atomic_write(path, lambda tmp: image.save(tmp, format=fmt, **kwargs))


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="arm-rod demo", description=__doc__)
    parser.add_argument("--out", default="results", help="output folder")
    parser.add_argument("--task", default="reach_point")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--frames", type=int, default=6, help="frames per strip row")
    parser.add_argument("--no-expert", action="store_true", help="skip the iLQR row")
    args = parser.parse_args(argv)
    if args.frames < 2:
        parser.error(f"--frames must be >= 2, got {args.frames}")
    from PIL import Image

    try:
        env = gym.make("ArmHoldingRod-v0", task=args.task, render_mode="rgb_array")
    except ValueError as exc:
        parser.error(str(exc))
    space = env.action_space
    space.seed(args.seed)
    scale = 0.1 * space.high  # a random policy at 10% of the action bound
    rng = np.random.default_rng(args.seed)
    policies = {
        "random": lambda obs: rng.uniform(-scale, scale),
        "zero": lambda obs: np.zeros(3),
    }
    if not args.no_expert:
        from arm_env.baselines.policy import ILQRPolicy

        expert = ILQRPolicy(env, mode="closed_loop", search="single")
        policies["iLQR"] = expert
    n = env.unwrapped.n_steps
    every = max(1, n // (args.frames - 1))
    rows, gif = [], []
    for name, policy in policies.items():
        episode = rollout_episode(env, policy, seed=args.seed, render_every=every)
        ret, frames = episode.total_return, episode.frames
        print(f"{name:6s} policy on {args.task}: return {ret:.4g} (= -J, the cost (3.5))")
        picks = [frames[i] for i in np.linspace(0, len(frames) - 1, args.frames).astype(int)]
        rows.append(np.concatenate(picks, axis=1))
        if name == "random":
            gif = frames
    env.close()
    strip = np.concatenate(rows, axis=0)
    path = os.path.join(args.out, "demo.png")
    _save_atomic(Image.fromarray(strip), path)
    images = [Image.fromarray(f).resize((250, 250)) for f in gif]
    _save_atomic(images[0], os.path.join(args.out, "demo.gif"), save_all=True,
                 append_images=images[1:], duration=150, loop=0)
    print(f"wrote {path} (rows: {', '.join(policies)}) and {os.path.join(args.out, 'demo.gif')}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
