"""Where an RL grid model's cost goes: effort against terminal miss, per instance (a probe,
docs/rl_baselines.md).

    python scripts/evidence/rl_cost_split.py --jobs results/rl_grid/runs/ArmRod-ReachPoint-v0/\
ppo/s0 [...] --out results/rl_cost_split_reach_point.md

Each job folder's model (SB3's format, with its ``VecNormalize`` statistics, as
:class:`arm_env.train.ppo.SB3Policy` reads it) drives the grid's 20 fixed evaluation
instances (``reset(seed=1000000 + i)``, deterministic); per instance the effort and the
terminal cost over the instance's ``J*`` (the grid's cached ``J*``), and the final gripper
distance [m]; the effort split over the three joints (shoulder, elbow, wrist: the effort
``w2 |u|^2 dt`` of (3.5) is isotropic, so each joint's share is its ``sum_k u_i^2``), next to
the expert's own split on the same instances (its plan at the environment's ``dt``, from
:func:`arm_env.baselines.expert.solve_expert`, the solver that gave the grid's ``J*``).
Also the effort that the zero-mean Gaussian exploration noise of the initial policy alone
would cost (``--noise-std``, in units of the ``[-1, 1]`` action).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def joints(split: np.ndarray) -> str:
    """Medians over instances of each joint's effort share, ``"a / b / c"``."""
    return " / ".join(f"{v:.2g}" for v in np.median(split, axis=0))


def main() -> int:
    import gymnasium as gym

    import arm_env  # noqa: F401
    from arm_env.atomic import write_text
    from arm_env.baselines.expert import solve_expert
    from arm_env.train.common import env_dt, env_task
    from arm_env.train.grid import deterministic_actor, eval_seeds
    from arm_env.train.ppo import SB3Policy
    from arm_env.train.zoo import wrap_for_evaluation

    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--jobs", nargs="+", required=True, help="grid job folders")
    parser.add_argument("--noise-std", type=float, nargs="+", default=[0.37, 0.14])
    parser.add_argument("--out", required=True)
    args = parser.parse_args()
    if any(not (s > 0) for s in args.noise_std):
        parser.error("--noise-std must be > 0")
    lines = ["# Where the RL models' cost goes", "",
             f"Command: `python scripts/evidence/rl_cost_split.py --jobs {' '.join(args.jobs)} "
             f"--noise-std {' '.join(map(str, args.noise_std))} --out {args.out}`", "",
             "Per job: medians over the grid's 20 evaluation instances of the effort and the "
             "terminal cost over `J*`, of the final gripper distance, and the success rate "
             "(final distance within 5 cm); the effort per joint over `J*` (shoulder / elbow / "
             "wrist), the expert's in the last row.", "",
             "| job | median J/J* | effort / J* | effort per joint / J* | terminal / J* | "
             "final distance [m] | success |", "|---|---|---|---|---|---|---|"]
    env_id = None
    expert_split: list[np.ndarray] = []
    for job in args.jobs:
        folder = Path(job)
        curve = json.loads((folder / "curve.json").read_text(encoding="utf-8"))
        env_id, j_star = curve["env_id"], np.asarray(curve["j_star"], dtype=np.float64)
        policy = SB3Policy(folder)  # behind the observation wrappers it was trained with
        env = wrap_for_evaluation(gym.make(env_id), {"env_wrapper": policy.observation_wrappers})
        act = deterministic_actor(policy.model, policy.vecnormalize)

        rows = []
        for i, seed in enumerate(eval_seeds(len(j_star))):
            obs, _ = env.reset(seed=seed)
            eff = term = cost = 0.0
            squares = np.zeros(3)
            for _ in range(env.spec.max_episode_steps):
                action = act(obs)
                obs, r, terminated, truncated, info = env.step(action)
                squares += np.clip(np.asarray(action, dtype=np.float64), -1, 1) ** 2
                eff += info["cost_effort"]
                term += info["cost_terminal"]
                cost -= float(r)
                if terminated or truncated:
                    break
            split = eff * squares / max(squares.sum(), 1e-300) / j_star[i]
            rows.append((cost / j_star[i], eff / j_star[i], term / j_star[i],
                         info["distance"], bool(info["is_success"]), *split))
            if len(expert_split) < len(j_star):  # the same instances for every job
                task = env_task(env)
                plan = solve_expert(task, env.unwrapped.params)
                u2 = (np.asarray(plan.controls, dtype=np.float64) ** 2).sum(0)
                expert_split.append([plan.cost / j_star[i],
                                     *(task.w2 * env_dt(env) * u2 / j_star[i])])
        a = np.array(rows, dtype=np.float64)
        lines.append(f"| {job} | {np.median(a[:, 0]):.3g} | {np.median(a[:, 1]):.3g} | "
                     f"{joints(a[:, 5:8])} | {np.median(a[:, 2]):.3g} | "
                     f"{np.median(a[:, 3]):.3f} | {a[:, 4].mean():.0%} |")
    e = np.array(expert_split)  # its J / J* (1 when the plan is the grid's optimum), split
    lines.append(f"| expert (solve_expert at the id's dt) | {np.median(e[:, 0]):.3g} | "
                 f"{np.median(e[:, 1:].sum(1)):.3g} | {joints(e[:, 1:])} | - | - | - |")
    env = gym.make(env_id)
    j_star = np.asarray(json.loads((Path(args.jobs[0]) / "curve.json").read_text())["j_star"])
    lines += ["", f"Exploration noise alone on {env_id} (actions `N(0, std^2)` clipped to "
              "`[-1, 1]`, no policy): median effort over `J*` on the same instances:", ""]
    for std in args.noise_std:
        effs = []
        for i, seed in enumerate(eval_seeds(len(j_star))):
            env.reset(seed=seed)
            rng = np.random.default_rng(seed)
            eff = 0.0
            for _ in range(env.spec.max_episode_steps):
                a = np.clip(rng.normal(0.0, std, 3), -1, 1).astype(np.float32)
                _, _, terminated, truncated, info = env.step(a)
                eff += info["cost_effort"]
                if terminated or truncated:
                    break
            effs.append(eff / j_star[i])
        lines.append(f"- std {std}: {np.median(effs):.3g}")
    write_text(args.out, "\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
