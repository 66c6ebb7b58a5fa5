"""Training throughput of the RL learners on an RL-ready id (environment steps per second).

Each learner is built from ``train/hyperparams/<algo>.yml`` exactly as ``arm-rod grid`` builds
it (:func:`arm_env.train.zoo.build_model`; variants override a few entries), then trains for
a fixed number of steps after a short warm-up (the off-policy learners start updating at
once: ``learning_starts`` is set to the warm-up, so the timed steps include their gradient
steps). Every timing is printed as a ratio against the reference learner, PPO with SB3's
defaults on ``gym.make(id)`` (what ``benchmarks/rl_defaults.py`` trains), timed in the same
process before and after the others, so a shared, loaded machine moves the ratios less than
the raw numbers. torch uses one thread.

    python benchmarks/rl_throughput.py                 # writes results/rl_throughput.md
    python benchmarks/rl_throughput.py --steps 0.2 --out /tmp/rl_throughput.md  # shorter
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]

VARIANTS: list[tuple[str, str, dict[str, Any], int]] = [
    # (name, algo, overrides of the yml entry, timed steps)
    ("ppo (yml: 8 envs, 128x128)", "ppo", {}, 8192),
    ("sac (yml: 256x256, batch 256, 2 gradient steps / 8 env steps)", "sac", {}, 1600),
    ("sac with rl-zoo3's 8 gradient steps / 8", "sac", {"gradient_steps": 8}, 800),
    ("sac 128x128, batch 128, 8 / 8", "sac", {"gradient_steps": 8, "batch_size": 128,
                                             "policy_kwargs": {"log_std_init": -3.0,
                                                               "net_arch": [128, 128]}}, 800),
    ("td3 (yml: 256x256, batch 256, 2 / 8)", "td3", {}, 1600),
    ("tqc (yml: 256x256, batch 256, 2 / 8)", "tqc", {}, 800),
]
REFERENCE_STEPS = 4096  # two 2048-step PPO rollouts and updates


def positive_float(text: str) -> float:
    """An argparse type: a float > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not value > 0 or value > 100:
        raise argparse.ArgumentTypeError(f"must be in (0, 100], got {text}")
    return value


def time_reference(env_id: str, steps: int) -> tuple[float, float]:
    """Steps per wall second and per CPU second of PPO with SB3's defaults on
    ``gym.make(env_id)``."""
    import gymnasium as gym
    from stable_baselines3 import PPO

    model = PPO("MlpPolicy", gym.make(env_id), seed=0, device="cpu")
    model.learn(total_timesteps=256)  # warm-up: imports, first rollout buffers
    t0, c0 = time.perf_counter(), time.process_time()
    model.learn(total_timesteps=steps, reset_num_timesteps=False)
    n = model.num_timesteps - 256
    return n / (time.perf_counter() - t0), n / (time.process_time() - c0)


def time_variant(algo: str, env_id: str, overrides: dict[str, Any], steps: int
                 ) -> tuple[float, float]:
    """Steps per wall second and per CPU second of ``algo`` built from its hyperparameter
    file with ``overrides``."""
    from arm_env.train.zoo import build_model, load_hyperparams

    hp = load_hyperparams(algo, env_id)
    warm = 256 if algo != "ppo" else int(hp.get("n_envs", 1)) * int(hp.get("n_steps", 2048))
    extra = {"learning_starts": warm} if algo != "ppo" else {}
    model, venv = build_model(algo, env_id, hp, seed=0, overrides={**extra, **overrides})
    model.learn(total_timesteps=warm)
    start = model.num_timesteps
    t0, c0 = time.perf_counter(), time.process_time()
    model.learn(total_timesteps=steps, reset_num_timesteps=False)
    n = model.num_timesteps - start
    rates = n / (time.perf_counter() - t0), n / (time.process_time() - c0)
    venv.close()
    return rates


def main(argv: list[str] | None = None) -> int:
    """Time the reference, the variants, the reference again; print and write the table."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env-id", default="ArmRod-ReachPoint-v0")
    p.add_argument("--steps", type=positive_float, default=1.0, metavar="X",
                   help="scale every timed step count by X (default 1)")
    p.add_argument("--out", default=str(ROOT / "results" / "rl_throughput.md"))
    args = p.parse_args(argv)

    from arm_env.atomic import write_text
    from arm_env.train.common import limit_threads

    limit_threads(1)
    import arm_env  # noqa: F401

    sys.path.insert(0, str(ROOT / "benchmarks"))
    from report import git_commit, machine

    scale = args.steps
    ref_steps = max(2048, int(REFERENCE_STEPS * scale))
    refs = [time_reference(args.env_id, ref_steps)]
    print(f"reference PPO defaults: {refs[0][0]:.0f} steps/s, {refs[0][1]:.0f} per CPU-s",
          flush=True)
    rows = []
    for name, algo, overrides, steps in VARIANTS:
        wall, cpu = time_variant(algo, args.env_id, overrides, max(64, int(steps * scale)))
        rows.append((name, wall, cpu))
        print(f"{name}: {wall:.0f} steps/s, {cpu:.0f} per CPU-s ({cpu / refs[0][1]:.3f} x "
              f"reference)", flush=True)
    refs.append(time_reference(args.env_id, ref_steps))
    ref = sum(r[0] for r in refs) / len(refs)
    ref_cpu = sum(r[1] for r in refs) / len(refs)
    opts = f" --steps {scale}" if scale != 1 else ""
    lines = [
        "# RL training throughput",
        "",
        f"- command: `python benchmarks/rl_throughput.py{opts}` (commit {git_commit()})",
        f"- machine: {machine()}; torch 1 thread; the machine was shared with other jobs, so "
        "the steps per wall second are lower bounds; steps per CPU second (the process's own "
        "CPU time) and their ratios to the reference (same process, timed before and after) "
        "are the comparable numbers",
        f"- env: `{args.env_id}`; learners built from `train/hyperparams/<algo>.yml` as "
        "`arm-rod grid` builds them; off-policy learners timed while updating",
        f"- reference: PPO with SB3's defaults on `gym.make(id)`, {ref_steps} steps: "
        f"{refs[0][1]:.0f} steps per CPU-s before, {refs[1][1]:.0f} after",
        "",
        "| learner | steps / wall s | steps / CPU s | CPU rate vs reference |",
        "|---|---|---|---|",
        f"| PPO SB3 defaults (reference) | {ref:.0f} | {ref_cpu:.0f} | 1 |",
    ]
    lines += [f"| {name} | {wall:.0f} | {cpu:.0f} | {cpu / ref_cpu:.3f} |"
              for name, wall, cpu in rows]
    write_text(args.out, "\n".join(lines) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
