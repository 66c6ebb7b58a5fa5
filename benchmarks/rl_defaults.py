"""Do SB3 defaults learn on the RL-ready ids? A cleanrl-style, top-to-bottom script.

The environment is ``gym.make(env_id)`` and nothing else: no normalization or other wrapper
(SB3 adds its own ``Monitor`` and ``DummyVecEnv``), and the model is
``PPO("MlpPolicy", env, seed=seed)`` or ``SAC("MlpPolicy", env, seed=seed)`` with SB3's
default hyperparameters. Every ``--eval-every`` steps (and at step 0) the deterministic policy
is evaluated on a fixed set of eval instances: ``gym.make(env_id).reset(seed=EVAL_SEED0 + i)``,
``i < --eval-episodes`` (training resets draw from the stream of ``--seed``, eval instances
from their own seeds). Per point: mean and median return, the success rate
(``info["is_success"]`` at the last step), the median of ``J / J*`` (``J = -return``, ``J*``
the expert's optimum of that instance at the id's ``dt``) and the mean training-episode
return of SB3's ``Monitor``. The zero policy's return on the same instances (``u = 0``: action
0) and ``J*`` are the reference lines; ``J*`` is solved once per instance and cached in
``<out>/expert/<env_id>.json``.

Output per run: ``<out>/<env_id>-<algo>-s<seed>/curve.json`` (written atomically when the run
has finished; ``curve.partial.json`` while it runs). At every evaluation the run also writes a
checkpoint, ``<run>/checkpoint/`` (the model in SB3's format, SAC's replay buffer as plain
arrays, the curve so far), and a rerun of an unfinished run resumes from it: a run killed with
its session loses at most ``--eval-every`` steps (a resumed run also lacks the checkpoint
step's own transition and update: SB3 calls the callback before it stores them). A resumed
run starts a new episode and
reseeds the model and its environment (``seed + k * 100003`` for segment ``k``); ``segments``
in ``curve.json`` records where each segment began. The checkpoint is removed when the run
finishes; being a pickle, ``model.zip`` is only ever read from that folder.

A run whose ``curve.json`` exists is
skipped, so the grid can be completed over several sessions (a finished run shorter than
``--timesteps`` is an error, not a skip: remove its folder to train it longer). After every
run the report ``<out>.md`` and the figure ``<out>.png`` (``results/rl_defaults.md`` /
``.png`` for the default ``--out``) are regenerated from all finished runs; ``--report-only``
regenerates them alone.

    python benchmarks/rl_defaults.py --algo ppo --env-id ArmRod-ReachPoint-v0 \
        --timesteps 200000 --seed 0
    python benchmarks/rl_defaults.py --quick --out results/quick/rl_defaults
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

from arm_env.train.grid import EVAL_SEED0, expert_costs, run_episode  # shared with arm-rod grid

ROOT = Path(__file__).resolve().parents[1]
ALGOS = ("ppo", "sac")


# ------------------------------------------------------------------------------ args
def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--algo", choices=ALGOS, default="ppo")
    p.add_argument("--env-id", default="ArmRod-ReachPoint-v0")
    p.add_argument("--timesteps", type=int, default=200_000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--eval-every", type=int, default=10_000)
    p.add_argument("--eval-episodes", type=int, default=10)
    p.add_argument("--out", default=str(ROOT / "results" / "rl_defaults"))
    p.add_argument("--no-expert", action="store_true", help="skip J* (no J/J* column)")
    p.add_argument("--report-only", action="store_true",
                   help="only regenerate <out>.md and <out>.png from finished runs")
    p.add_argument("--stop-after", type=int, default=None, metavar="STEP",
                   help="stop after the checkpoint at the first evaluation at or past STEP, "
                        "as a session's end would (a rerun resumes; for tests)")
    p.add_argument("--quick", action="store_true",
                   help="smoke test: 300 steps (PPO collects one 2048-step rollout), 2 eval "
                        "episodes, eval every 1000 steps")
    args = p.parse_args(argv)
    if args.quick:
        args.timesteps, args.eval_episodes, args.eval_every = 300, 2, 1000
    if args.timesteps < 1 or args.eval_every < 1 or args.eval_episodes < 1:
        p.error("--timesteps, --eval-every and --eval-episodes must be positive")
    return args


# ------------------------------------------------------------------------------ evaluation
def random_reference(env_id: str, seeds: list[int], cache_path: Path) -> dict:
    """The uniform random policy's returns on the eval instances (actions drawn by
    ``action_space.sample()`` seeded with 0 on each instance), cached in a JSON file."""
    from arm_env.atomic import write_text

    cache = json.loads(cache_path.read_text()) if cache_path.exists() else {}
    missing = [s for s in seeds if str(s) not in cache]
    if missing:
        env = gym.make(env_id)
        for s in missing:
            env.action_space.seed(0)
            cache[str(s)] = run_episode(env, s, lambda _obs: env.action_space.sample())[0]
        env.close()
        write_text(cache_path, json.dumps(cache, indent=1, sort_keys=True) + "\n")
    return {"median_return": float(np.median([cache[str(s)] for s in seeds])),
            "returns": [cache[str(s)] for s in seeds]}


def metrics(returns: list[float], successes: list[bool], j_star: list[float] | None) -> dict:
    r = np.asarray(returns, dtype=np.float64)
    out = {"mean_return": float(r.mean()), "median_return": float(np.median(r)),
           "success_rate": float(np.mean(successes)), "returns": [float(x) for x in r]}
    if j_star is not None:
        out["median_j_ratio"] = float(np.median(-r / np.asarray(j_star)))
    return out


# ------------------------------------------------------------------------------ one run
def train(args: argparse.Namespace, run_dir: Path) -> dict:
    import torch
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.callbacks import BaseCallback

    from arm_env.atomic import write_text

    torch.set_num_threads(1)
    env_id, seed, algo = args.env_id, args.seed, args.algo
    eval_seeds = [EVAL_SEED0 + i for i in range(args.eval_episodes)]
    eval_env = gym.make(env_id)

    zero = np.zeros(eval_env.action_space.shape, dtype=eval_env.action_space.dtype)
    zero_runs = [run_episode(eval_env, s, lambda _obs: zero) for s in eval_seeds]
    j_star = None if args.no_expert else expert_costs(
        env_id, eval_seeds, Path(args.out) / "expert" / f"{env_id}.json")
    reference = {"zero": metrics([r for r, _ in zero_runs], [s for _, s in zero_runs], j_star),
                 "j_star": j_star}
    if j_star is not None:
        reference["optimum"] = {"mean_return": -float(np.mean(j_star)),
                                "median_return": -float(np.median(j_star))}

    env = gym.make(env_id)
    cls = {"ppo": PPO, "sac": SAC}[algo]
    settings = {k: getattr(args, k.replace("-", "_")) for k in
                ("env_id", "algo", "seed", "timesteps", "eval_every", "eval_episodes",
                 "no_expert")}
    ckpt = run_dir / "checkpoint"
    clock = {"train": 0.0, "eval": 0.0, "mark": time.perf_counter()}
    resumed = _load_checkpoint(ckpt, settings, cls, env)
    if resumed is None:
        model = cls("MlpPolicy", env, seed=seed)  # SB3 defaults
        curve: dict = {"env_id": env_id, "algo": algo, "seed": seed,
                       "timesteps": args.timesteps, "eval_every": args.eval_every,
                       "eval_seeds": eval_seeds, "hyperparameters": "SB3 defaults",
                       "sb3": _version("stable_baselines3"), "reference": reference,
                       "points": [], "finished": False,
                       "segments": [{"start": 0, "env_seed": seed}]}
    else:
        model, curve, was = resumed
        clock["train"], clock["eval"] = was["train"], was["eval"]
        env_seed = seed + len(curve["segments"]) * RESUME_SEED_STRIDE
        curve["segments"].append({"start": int(model.num_timesteps), "env_seed": env_seed})
        model.set_random_seed(env_seed)
        print(f"{env_id} {algo} s{seed}: resumed from {ckpt} at step {model.num_timesteps}",
              flush=True)
    partial = run_dir / "curve.partial.json"

    def save_checkpoint() -> None:
        from arm_env.atomic import atomic_dir, write_text
        from arm_env.train.checkpoint import save_replay_buffer

        with atomic_dir(ckpt) as tmp:
            model.save(tmp / "model.zip")
            if getattr(model, "replay_buffer", None) is not None:
                save_replay_buffer(model.replay_buffer, tmp / "buffer.npz")
            write_text(tmp / "state.json", json.dumps(
                {"settings": settings, "timesteps": int(model.num_timesteps),
                 "clock": {"train": clock["train"], "eval": clock["eval"]},
                 "curve": curve}, indent=1) + "\n")

    def evaluate(step: int) -> None:
        now = time.perf_counter()
        clock["train"] += now - clock["mark"]
        runs = [run_episode(eval_env, s, lambda o: model.predict(o, deterministic=True)[0])
                for s in eval_seeds]
        point = {"timesteps": int(step), "train_wall_s": round(clock["train"], 2),
                 **metrics([r for r, _ in runs], [s for _, s in runs], j_star)}
        buf = model.ep_info_buffer
        if buf:
            point["train_return"] = float(np.mean([e["r"] for e in buf]))
        curve["points"].append(point)
        clock["eval"] += time.perf_counter() - now
        point["eval_wall_s"] = round(clock["eval"], 2)
        write_text(partial, json.dumps(curve, indent=1) + "\n")
        if 0 < step < args.timesteps:
            save_checkpoint()
        ratio = point.get("median_j_ratio", float("nan"))
        print(f"{env_id} {algo} s{seed} step {step:>8d} train {clock['train']:7.1f} s "
              f"({step / max(clock['train'], 1e-9):6.0f} steps/s)  median return "
              f"{point['median_return']:11.4g}  median J/J* {ratio:9.4g}  success "
              f"{point['success_rate']:.0%}", flush=True)
        if args.stop_after is not None and step >= args.stop_after:
            raise _Stopped(step)
        clock["mark"] = time.perf_counter()

    class EvalCallback(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps % args.eval_every == 0:
                evaluate(self.num_timesteps)
            return True

    try:
        if resumed is None:
            evaluate(0)
        clock["mark"] = time.perf_counter()
        model.learn(total_timesteps=args.timesteps - int(model.num_timesteps),
                    callback=EvalCallback(), reset_num_timesteps=resumed is None)
    except _Stopped as stop:
        print(f"{env_id} {algo} s{seed}: stopped after the checkpoint at step {stop.step} "
              f"(--stop-after); rerun to resume", flush=True)
        return curve
    if not curve["points"] or curve["points"][-1]["timesteps"] != model.num_timesteps:
        evaluate(model.num_timesteps)
    curve["finished"] = True
    curve["total_timesteps"] = int(model.num_timesteps)
    curve["train_wall_s"] = round(clock["train"], 2)
    curve["eval_wall_s"] = round(clock["eval"], 2)
    curve["steps_per_s"] = round(model.num_timesteps / max(clock["train"], 1e-9), 1)
    write_text(run_dir / "curve.json", json.dumps(curve, indent=1) + "\n")
    partial.unlink(missing_ok=True)
    shutil.rmtree(ckpt, ignore_errors=True)
    return curve


RESUME_SEED_STRIDE = 100_003
"""Segment ``k`` of a resumed run reseeds the model and its environment ``seed + k * stride``."""


class _Stopped(Exception):
    """``--stop-after``: the run stops after a checkpoint, as if its session had ended."""

    def __init__(self, step: int) -> None:
        super().__init__(step)
        self.step = step


def _load_checkpoint(ckpt: Path, settings: dict, cls, env) -> tuple | None:
    """``(model, curve, clock)`` from a run's checkpoint, or ``None`` if there is none.

    The checkpoint is this script's own output (``<out>/<run>/checkpoint/``: ``model.zip``
    in SB3's format, which unpickles when loaded, so keep that folder private; the replay
    buffer as plain arrays, :mod:`arm_env.train.checkpoint`). One written with other
    settings is refused by name."""
    from arm_env.train.checkpoint import load_replay_buffer

    state_path = ckpt / "state.json"
    if not state_path.is_file():
        return None
    state = json.loads(state_path.read_text(encoding="utf-8"))
    if state.get("settings") != settings:
        raise ValueError(f"{ckpt} is a checkpoint of other settings ({state.get('settings')}); "
                         f"remove it to start this run afresh")
    model = cls.load(ckpt / "model.zip", env=env, device="cpu")
    if getattr(model, "replay_buffer", None) is not None:
        load_replay_buffer(model.replay_buffer, ckpt / "buffer.npz")
    if int(model.num_timesteps) != int(state["timesteps"]):
        raise ValueError(f"{ckpt}: model at step {model.num_timesteps}, state at "
                         f"{state['timesteps']}")
    return model, state["curve"], state["clock"]


def _version(module: str) -> str:
    import importlib.metadata as md

    try:
        return md.version(module.replace("_", "-"))
    except md.PackageNotFoundError:
        return "unknown"


# ------------------------------------------------------------------------------ report
def load_runs(out: Path) -> list[dict]:
    runs = []
    for path in sorted(out.glob("*/curve.json")):
        curve = json.loads(path.read_text())
        if curve.get("finished"):
            runs.append(curve)
    return runs


def _fmt(x: float | None) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return f"{x:.3g}"


def write_report(out: Path) -> None:
    from arm_env.atomic import atomic_path, write_text

    sys.path.insert(0, str(ROOT / "benchmarks"))
    from report import git_commit, machine

    runs = load_runs(out)
    md_path, png_path = out.with_suffix(".md"), out.with_suffix(".png")
    lines = [
        "# SB3 defaults on the RL-ready ids",
        "",
        f"- generated by: `python benchmarks/rl_defaults.py` (commit {git_commit()})",
        f"- machine: {machine()}; torch 1 thread; the machine shared with other jobs, so "
        "wall times are upper bounds",
        "- setup: `env = gym.make(env_id)` only (no normalization), "
        "`PPO|SAC(\"MlpPolicy\", env, seed=seed)` with SB3's default hyperparameters",
        "- eval: deterministic policy on fixed instances `reset(seed=1000000 + i)`; "
        "`J = -return`, `J*` = the expert's optimum of the instance at dt = 1e-2; "
        "success = `info[\"is_success\"]` at the last step",
        "- references on the same instances: the zero policy (action 0), the uniform random "
        "policy (`action_space.sample()`, seeded) and the optimum (`-J*`)",
        "- train wall = training time without the evaluations",
        "",
        "- J0/J = the zero policy's cost over the policy's, per instance (median): above 1 "
        "the policy beats doing nothing; J0/J* is the most it can reach",
    ]
    from arm_env.registration import RETIRED_RL_IDS, RL_IDS

    retired = sorted({c["env_id"] for c in runs} & set(RETIRED_RL_IDS))
    if retired:
        lines.append(f"- retired ids ({', '.join(f'`{i}`' for i in retired)}): the obstacle "
                     "placement of suite v2; their runs are kept, the current ids are "
                     f"{', '.join(f'`{RL_IDS[RETIRED_RL_IDS[i][0]]}`' for i in retired)}")
    lines += [
        "",
        "## What each curve reaches",
        "",
        "Per id and algorithm, the longest run: its final and best median J/J* over the "
        "eval instances, and its final J0/J (above 1: better than doing nothing).",
        "",
        "| id | algo | steps | median J/J* (final) | best median J/J* (at step) "
        "| J0/J (final) | success (final) |",
        "|---|---|---|---|---|---|---|",
    ]
    longest: dict[tuple[str, str], dict] = {}
    for c in runs:
        k = (c["env_id"], c["algo"])
        if k not in longest or c["total_timesteps"] > longest[k]["total_timesteps"]:
            longest[k] = c
    for (env_id, algo), c in sorted(longest.items()):
        last, ref = c["points"][-1], c["reference"]
        best, gain = _best_and_gain(c)
        lines.append(f"| {env_id} | {algo} | {c['total_timesteps']} "
                     f"| {_fmt(last.get('median_j_ratio'))} | {best} | {_fmt(gain)} "
                     f"| {last['success_rate']:.0%} |")
    lines += [
        "",
        "## Every run",
        "",
        "| id | algo | seed | steps | train wall [s] | steps/s | median return (final) "
        "| zero policy | random policy | optimum | median J/J* (final) "
        "| best median J/J* (at step) | zero J0/J* | J0/J (final) | success (final) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for c in runs:
        last, ref = c["points"][-1], c["reference"]
        best, gain = _best_and_gain(c)
        opt = ref.get("optimum", {}).get("median_return")
        rand = random_reference(c["env_id"], c["eval_seeds"],
                                out / "reference" / f"{c['env_id']}-random.json")
        c["reference"]["random"] = rand
        lines.append(
            f"| {c['env_id']} | {c['algo']} | {c['seed']} | {c['total_timesteps']} "
            f"| {c['train_wall_s']:.0f} | {c['steps_per_s']:.0f} | {_fmt(last['median_return'])} "
            f"| {_fmt(ref['zero']['median_return'])} | {_fmt(rand['median_return'])} "
            f"| {_fmt(opt)} "
            f"| {_fmt(last.get('median_j_ratio'))} | {best} "
            f"| {_fmt(ref['zero'].get('median_j_ratio'))} | {_fmt(gain)} "
            f"| {last['success_rate']:.0%} |")
    if not runs:
        lines.append("| (no finished runs) |||||||||||||||")
    lines.append("")
    lines.append(f"![curves]({png_path.name})")
    lines.append("")
    _plot(runs, png_path, atomic_path)
    write_text(md_path, "\n".join(lines) + "\n")
    print(f"wrote {md_path} and {png_path} ({len(runs)} finished runs)")


def _best_and_gain(curve: dict) -> tuple[str, float]:
    """A run's best median J/J* with its step (text) and its final J0/J (median over the
    eval instances of the zero policy's cost over the run's)."""
    ratios = [(p["median_j_ratio"], p["timesteps"]) for p in curve["points"]
              if "median_j_ratio" in p]
    best = f"{_fmt(min(ratios)[0])} ({min(ratios)[1]})" if ratios else "-"
    zero = np.asarray(curve["reference"]["zero"]["returns"])
    return best, float(np.median(zero / np.asarray(curve["points"][-1]["returns"])))


def _plot(runs: list[dict], png_path: Path, atomic_path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter

    from arm_env.registration import RL_IDS

    order = list(RL_IDS.values())
    ids = sorted({c["env_id"] for c in runs},
                 key=lambda i: (order.index(i) if i in order else len(order), i)) or ["(none)"]
    cols = min(3, len(ids))
    rows = math.ceil(len(ids) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(5.2 * cols, 3.8 * rows), squeeze=False)
    colors = {"ppo": "tab:blue", "sac": "tab:orange"}
    for ax, env_id in zip(axes.flat, ids):
        ref_done = False
        for c in (c for c in runs if c["env_id"] == env_id):
            pts = [p for p in c["points"] if "median_j_ratio" in p]
            key, label = ("median_j_ratio", "median J/J*") if pts else ("median_return",
                                                                        "-median return")
            pts = pts or c["points"]
            x = [p["timesteps"] for p in pts]
            y = [p[key] if key == "median_j_ratio" else -p[key] for p in pts]
            ax.plot(x, y, color=colors[c["algo"]], marker=".os^vD"[c["seed"] % 6], ms=3,
                    lw=1.2,
                    label=f"{c['algo'].upper()} s{c['seed']} ({c['train_wall_s'] / 60:.0f} min)")
            ref = c["reference"]["zero"]
            if not ref_done:
                zero = ref.get("median_j_ratio") if key == "median_j_ratio" else \
                    -ref["median_return"]
                ax.axhline(zero, color="gray", ls="--", lw=1, label="zero policy")
                rand = c["reference"].get("random")
                if rand is not None and key == "median_j_ratio" and c["reference"]["j_star"]:
                    ax.axhline(float(np.median(-np.asarray(rand["returns"])
                                               / np.asarray(c["reference"]["j_star"]))),
                               color="tab:red", ls="-.", lw=1, label="random policy")
                if key == "median_j_ratio":
                    ax.axhline(1.0, color="tab:green", ls=":", lw=1.2, label="optimum (J*)")
                ref_done = True
            ax.set_ylabel(label)
        ax.set_yscale("log")
        ax.set_xlabel("environment steps")
        ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v / 1000:g}k"))
        ax.set_title(env_id, fontsize=10)
        ax.grid(True, which="both", alpha=0.3)
        if ref_done:
            ax.legend(fontsize=7)
    for ax in list(axes.flat)[len(ids):]:
        ax.axis("off")
    fig.suptitle("SB3 defaults on gym.make(id)\n(deterministic eval, median over fixed "
                 "instances)", fontsize=9)
    fig.tight_layout()
    with atomic_path(png_path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)


# ------------------------------------------------------------------------------ main
def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    import arm_env  # noqa: F401  (registers the ids)

    out = Path(args.out)
    if not args.report_only:
        run_dir = out / f"{args.env_id}-{args.algo}-s{args.seed}"
        if (run_dir / "curve.json").exists():
            done = json.loads((run_dir / "curve.json").read_text(encoding="utf-8"))
            if int(done.get("timesteps", 0)) < args.timesteps:
                print(f"rl_defaults: error: {run_dir / 'curve.json'} is a finished run of "
                      f"{done.get('timesteps')} steps, fewer than --timesteps "
                      f"{args.timesteps}; remove its folder to train it again",
                      file=sys.stderr)
                return 2
            print(f"{run_dir / 'curve.json'} exists: skipped")
        else:
            t0 = time.perf_counter()
            try:
                curve = train(args, run_dir)
            except ValueError as exc:
                print(f"rl_defaults: error: {exc}", file=sys.stderr)
                return 2
            if not curve["finished"]:
                return 0
            print(f"finished {run_dir.name}: {curve['total_timesteps']} steps, train "
                  f"{curve['train_wall_s']:.0f} s, total {time.perf_counter() - t0:.0f} s")
    write_report(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
