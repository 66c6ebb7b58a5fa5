"""A small PPO (or SAC) sweep on one RL-ready id: a few one-change variants of
``train/hyperparams/<algo>.yml``, each run as grid jobs (``arm_env.train.grid``), against the
grid's own runs of the same algorithm and seeds at the same budget.

``python scripts/ppo_sweep.py --variants std2 net256 batch8k gamma999 --seeds 0 \\
--timesteps 1000000`` writes ``results/rl_sweep/<variant>/runs/...`` (the grid's job folders,
so a rerun skips finished jobs and ``--extend`` continues them) and ``results/rl_sweep-1M.md``
(the budget in the name; each variant is read at that budget). ``--algo sac`` sweeps the
SAC variants into ``results/rl_sweep_sac/`` and ``results/rl_sweep_sac-<budget>.md``. On
another id (``--env-id ArmRod-ReachState-v0``) the summary is ``results/rl_sweep-ReachState-
<budget>.md``.
Why each variant: docs/rl_baselines.md.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from arm_env.atomic import write_text
from arm_env.train.grid import make_jobs, run_grid

REPO = Path(__file__).resolve().parents[1]
BASE_NET = {"pi": [128, 128], "vf": [128, 128]}
KINEMATIC = "arm_env.train.wrappers.KinematicObservation"
DEFAULT_ENV_ID = "ArmRod-ReachPoint-v0"
SLACK = 16_384
"""Steps past the budget a job's last point may lie (its last rollout: up to 16 x 1024)."""
# the one changes the variants combine
STD2 = {"policy_kwargs": {"log_std_init": -2.0, "net_arch": BASE_NET}}
G999 = {"gamma": 0.999, "gae_lambda": 0.98}
G9995 = {"gamma": 0.9995, "gae_lambda": 0.99}
KIN = {"env_wrapper": KINEMATIC}
TARGET = {"env_wrapper": "arm_env.train.wrappers.TargetStateObservation"}  # reach_state only
TERM = {"env_wrapper": "arm_env.train.wrappers.TerminalObservation"}  # point-goal tasks
LIN = {"learning_rate": "lin_3e-4"}
B8K = {"n_envs": 16, "n_steps": 512, "batch_size": 1024}
B16K = {"n_envs": 32, "n_steps": 512, "batch_size": 2048}
E20 = {"n_epochs": 20}
E40 = {"n_epochs": 40}
SDE = {"use_sde": True, "sde_sample_freq": 4}
NET256 = {"policy_kwargs": {"log_std_init": -1.0, "net_arch": {"pi": [256, 256], "vf": [256, 256]}}}
VARIANTS: dict[str, tuple[str, dict[str, Any]]] = {
    "std2": ("initial action std 0.14 instead of 0.37 (log_std_init -2): less effort spent "
             "on exploration noise", STD2),
    "net256": ("256x256 actor and critic instead of 128x128", NET256),
    "batch8k": ("16 envs x 512 steps (8192 transitions, 80 episodes per update), batch 1024",
                B8K),
    "gamma999": ("gamma 0.999 and GAE lambda 0.98 (longer credit assignment)", G999),
    "gamma9995": ("gamma 0.9995 and GAE lambda 0.99 (longer still)", G9995),
    "gamma999-std2": ("gamma999 and std2 together", {**G999, **STD2}),
    "gamma999-kin": ("gamma999, the observation with its 17 kinematic features appended "
                     "(gripper, errors to the target: train/wrappers.KinematicObservation)",
                     {**G999, **KIN}),
    "gamma9995-kin": ("gamma9995 and the kinematic features", {**G9995, **KIN}),
    "gamma999-kin-lin": ("gamma999-kin with the learning rate annealed linearly to 0 "
                         "(rl-zoo3's lin_3e-4)", {**G999, **KIN, **LIN}),
    "kin-lin-std2": ("gamma999-kin-lin with the initial std 0.14 (log_std_init -2)",
                     {**G999, **KIN, **LIN, **STD2}),
    "kin-lin-9995": ("gamma9995-kin with the learning rate annealed linearly to 0",
                     {**G9995, **KIN, **LIN}),
    "kin-lin-b8k": ("gamma999-kin-lin with batch8k's rollouts (16 envs x 512 steps, batch 1024)",
                    {**G999, **KIN, **LIN, **B8K}),
    "kin-lin-b16k": ("gamma999-kin-lin with 32 envs x 512 steps (16384 transitions, 160 "
                     "episodes per update), batch 2048", {**G999, **KIN, **LIN, **B16K}),
    "kin-lin-b8k-e20": ("kin-lin-b8k with 20 epochs per update instead of 10",
                        {**G999, **KIN, **LIN, **B8K, **E20}),
    "term-lin-b8k-e20": ("kin-lin-b8k-e20 with the predicted terminal miss appended too "
                         "(time-to-go pair, the gripper's miss at the horizon's end with the "
                         "joint rates held, as it is and over T, T^2: train/wrappers."
                         "TerminalObservation)", {**G999, **TERM, **LIN, **B8K, **E20}),
    "kin-lin-b8k-e20-net256": ("kin-lin-b8k-e20 with 256x256 actor and critic instead of "
                               "128x128", {**G999, **KIN, **LIN, **B8K, **E20, **NET256}),
    "kin-lin-b8k-e40": ("kin-lin-b8k with 40 epochs per update instead of 10",
                        {**G999, **KIN, **LIN, **B8K, **E40}),
    "target-lin-b8k": ("kin-lin-b8k with reach_state's features instead (its target state's "
                       "gripper point and the joint-space errors: train/wrappers."
                       "TargetStateObservation; ReachState only)", {**G999, **TARGET, **LIN,
                                                                     **B8K}),
    "target-lin-b8k-shaped": ("target-lin-b8k with the terminal-cost shaping "
                              "(train/wrappers.TerminalCostShaping) in training",
                              {**G999, **LIN, **B8K, "env_wrapper": [
                                  "arm_env.train.wrappers.TerminalCostShaping",
                                  TARGET["env_wrapper"]]}),
    "gamma999-kin-sde": ("gamma999-kin with gSDE exploration (noise resampled every 4 steps, "
                         "initial std 0.14)", {**G999, **KIN, **SDE, **STD2}),
}
SAC_VARIANTS: dict[str, tuple[str, dict[str, Any]]] = {
    "kin": ("the observation with its 17 kinematic features appended "
            "(train/wrappers.KinematicObservation)", KIN),
    "kin-g999": ("the kinematic features and gamma 0.999", {**KIN, "gamma": 0.999}),
}
ALGO_VARIANTS = {"ppo": VARIANTS, "sac": SAC_VARIANTS}


def point_at(points: list[dict[str, Any]], step: int) -> dict[str, Any] | None:
    """The last evaluation at or before ``step`` (None if none)."""
    before = [p for p in points if p["timesteps"] <= step]
    return before[-1] if before else None


def summary_rows(out: Path, env_id: str, variants: list[str], seeds: list[int],
                 timesteps: int, algo: str = "ppo") -> list[dict[str, Any]]:
    from arm_env.train.grid import load_curves

    rows = []
    sources = [(f"base (train/hyperparams/{algo}.yml)", REPO / "results" / "rl_grid")] + [
        (v, out / v) for v in variants]
    for name, root in sources:
        finals, bests, succ, walls, rates = [], [], [], [], []
        for curve in load_curves(root):
            if curve["env_id"] != env_id or curve["algo"] != algo or curve["seed"] not in seeds:
                continue
            pts = [p for p in curve["points"] if p["timesteps"] <= timesteps + SLACK]
            last = point_at(pts, timesteps + SLACK)
            if last is None:
                continue
            finals.append(last["median_j_ratio"])
            bests.append(min(p["median_j_ratio"] for p in pts))
            succ.append(last["success_rate"])
            walls.append(last["train_wall_s"])
            rates.append(curve["steps_per_s"])
        if finals:
            rows.append({"variant": name, "seeds": len(finals),
                         "final": float(np.median(finals)), "finals": finals,
                         "best": float(np.median(bests)), "success": float(np.median(succ)),
                         "train_wall_s": float(np.median(walls)),
                         "steps_per_s": float(np.median(rates))})
    return rows


def figure(out: Path, env_id: str, variants: list[str], seeds: list[int], timesteps: int,
           path: Path, algo: str = "ppo") -> Path:
    """The base's and each variant's curves of ``seeds`` up to ``timesteps`` (median and 95 %
    interval over the seeds), drawn by the grid's own :func:`~arm_env.train.grid.plot_curves`."""
    from arm_env.train.grid import aggregate, load_curves, plot_curves, zero_policy_ratio

    curves = []
    for name, root in [(algo, REPO / "results" / "rl_grid")] + [
            (f"{algo}-{v}", out / v) for v in variants]:
        for c in load_curves(root):
            if c["env_id"] == env_id and c["algo"] == algo and c["seed"] in seeds:
                c["points"] = [p for p in c["points"] if p["timesteps"] <= timesteps + SLACK]
                curves.append({**c, "algo": name})
    if not curves:
        raise FileNotFoundError(f"no finished {algo} job of {env_id} under {out} or the grid")
    zero = {env_id: zero_policy_ratio(env_id, curves[0]["eval_seeds"], curves[0]["j_star"])}
    return plot_curves(aggregate(curves), path, zero)


def markdown(rows: list[dict[str, Any]], argv: list[str], env_id: str, timesteps: int,
             algo: str = "ppo") -> str:
    lines = [f"# {algo.upper()} sweep on {env_id}: one change at a time, {timesteps} steps", "",
             f"Command: `python scripts/ppo_sweep.py {' '.join(argv)}`. Each variant changes "
             f"`train/hyperparams/{algo}.yml`'s entry as listed; evaluation as the grid's "
             "(20 fixed instances, deterministic policy, median `J / J*`, success = final "
             "gripper within 5 cm); the base row is the grid's own run of the same algorithm "
             "and seed, read at the same step. "
             "Medians over seeds; one seed is a probe, not a result.", "",
             "| variant | change | seeds | final median J/J* (per seed) | best median J/J* | "
             "final success | train wall [s] | steps/s |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        table = ALGO_VARIANTS[algo]
        change = table[r["variant"]][0] if r["variant"] in table else "-"
        per = ", ".join(f"{x:.3g}" for x in r["finals"])
        lines.append(f"| {r['variant']} | {change} | {r['seeds']} | {r['final']:.3g} ({per}) | "
                     f"{r['best']:.3g} | {r['success']:.0%} | {r['train_wall_s']:.0f} | "
                     f"{r['steps_per_s']:.0f} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algo", choices=sorted(ALGO_VARIANTS), default="ppo")
    parser.add_argument("--variants", nargs="+", metavar="VARIANT",
                        help=f"PPO: {', '.join(VARIANTS)}; SAC: {', '.join(SAC_VARIANTS)} "
                             f"(default: all of the algorithm's)")
    parser.add_argument("--env-id", default=DEFAULT_ENV_ID)
    parser.add_argument("--seeds", nargs="+", type=int, default=[0])
    parser.add_argument("--timesteps", type=int, default=1_000_000)
    parser.add_argument("--eval-every", type=int, default=25_000)
    parser.add_argument("--out", default=None,
                        help="default results/rl_sweep (PPO), results/rl_sweep_sac (SAC)")
    parser.add_argument("--backend", choices=("serial", "ray"), default="serial")
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--extend", action="store_true")
    parser.add_argument("--no-progress", action="store_true")
    parser.add_argument("--quick", action="store_true",
                        help="tiny networks and rollouts, 2 evaluation instances (a test)")
    parser.add_argument("--report-only", action="store_true",
                        help="only write the summary of the finished jobs (missing seeds skipped)")
    args = parser.parse_args(argv)
    if args.timesteps < 1 or args.eval_every < 1 or any(s < 0 for s in args.seeds):
        parser.error("--timesteps and --eval-every must be >= 1, seeds >= 0")
    table = ALGO_VARIANTS[args.algo]
    args.variants = args.variants or sorted(table)
    unknown = [v for v in args.variants if v not in table]
    if unknown:
        parser.error(f"unknown {args.algo} variant(s) {unknown}; choose from {sorted(table)}")
    out = Path(args.out or ("results/rl_sweep" if args.algo == "ppo" else
                            f"results/rl_sweep_{args.algo}"))
    for variant in [] if args.report_only else args.variants:
        jobs = [replace(job, hyperparams={**job.hyperparams, **table[variant][1]})
                for job in make_jobs([args.algo], [args.env_id], args.seeds, args.timesteps,
                                     args.eval_every, 2 if args.quick else 20, args.quick)]
        (out / variant / "expert").mkdir(parents=True, exist_ok=True)
        cache = REPO / "results" / "rl_grid" / "expert" / f"{args.env_id}.json"
        target = out / variant / "expert" / cache.name
        if cache.is_file() and not target.is_file():
            target.write_text(cache.read_text(encoding="utf-8"), encoding="utf-8")
        run_grid(jobs, out / variant, backend=args.backend, workers=args.workers,
                 progress=not args.no_progress, report=False, extend=args.extend)
    rows = summary_rows(out, args.env_id, args.variants, args.seeds, args.timesteps, args.algo)
    budget = (f"{args.timesteps // 1_000_000}M" if args.timesteps % 1_000_000 == 0
              else str(args.timesteps))
    name = "" if args.env_id == DEFAULT_ENV_ID else args.env_id.split("-")[1] + "-"
    stem = out.parent / f"{out.name}-{name}{budget}"
    path = write_text(stem.with_suffix(".md"), markdown(rows, argv, args.env_id,
                                                        args.timesteps, args.algo) +
                      f"\n![curves]({stem.name}.png)\n")
    figure(out, args.env_id, args.variants, args.seeds, args.timesteps, stem.with_suffix(".png"),
           args.algo)
    print(f"wrote {path} and {stem.with_suffix('.png')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
