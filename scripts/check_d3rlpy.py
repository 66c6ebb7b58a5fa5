"""d3rlpy on datasets from ``arm-rod demos``, in a venv with d3rlpy's own pins (gymnasium 1.0).

d3rlpy 2.8.1 pins ``gymnasium==1.0.0``, so it cannot share the project's main venv
(gymnasium 1.4). In a separate venv::

    python3 -m venv /tmp/g10
    /tmp/g10/bin/pip install -q "gymnasium==1.0.0" d3rlpy==2.8.1 numba "minari[hdf5]==0.5.4" \\
        pillow pyyaml tqdm rich scipy
    /tmp/g10/bin/pip install -q --no-deps -e .
    /tmp/g10/bin/python scripts/check_d3rlpy.py [--episodes 8] [--steps 500] [--out FILE]

Checks, printing each result:

1. versions; ``import arm_env``; ``gym.make`` and ``check_env`` of every registered id; the
   native vector env of every RL-ready id (one full episode, next-step autoreset).
2. ``arm-rod demos`` writes two datasets into a temporary ``MINARI_DATASETS_PATH``:
   ``--env-id ArmRod-ReachPoint-v0`` (actions in [-1, 1]) and ``--task reach_point --dt 0.01``
   (``ArmHoldingRod-v0``, actions in N·m/s).
3. ``d3rlpy.datasets.get_minari`` loads both (it needs ``spec.max_episode_steps``; it calls
   ``minari.load_dataset(id, download=True)``, which reads the local copy, and
   ``recover_environment()``).
4. d3rlpy BC and TD3+BC (default ``alpha = 2.5`` and ``alpha = 0.1``) train ``--steps``
   gradient steps on the RL-id dataset, both as ``get_minari`` loads it and aligned; each policy,
   the zero policy and the dataset's expert are evaluated on held-out seeds (returns and
   Minari's normalized score: 0 = zero policy, 1 = expert on the dataset's own tasks).

With ``--out`` the report is also written as markdown (results/d3rlpy.md).
"""

from __future__ import annotations

import argparse
import datetime
import importlib.metadata
import io
import os
import platform
import subprocess
import sys
import tempfile
import time
import warnings
from contextlib import redirect_stdout
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
RL_ID = "ArmRod-ReachPoint-v0"
LINES: list[str] = []


def say(text: str = "") -> None:
    print(text, flush=True)
    LINES.append(text)


def version(name: str) -> str:
    try:
        return importlib.metadata.version(name)
    except importlib.metadata.PackageNotFoundError:
        return "not installed"


def check_envs() -> None:
    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    import arm_env
    from arm_env.registration import ENV_ID, RL_IDS

    say(f"* `import arm_env` ({arm_env.__file__}): ok")
    for env_id in (ENV_ID, *RL_IDS.values()):
        env = gym.make(env_id)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            check_env(env.unwrapped, skip_render_check=True)
        say(f"* `gym.make({env_id!r})` + `check_env`: ok (max_episode_steps "
            f"{env.spec.max_episode_steps}, action space {env.action_space})")
        env.close()
    for env_id in RL_IDS.values():
        venv = gym.make_vec(env_id, num_envs=4, vectorization_mode="vector_entry_point")
        venv.reset(seed=0)
        zero = np.zeros((4, 3), np.float32)
        steps, done = 0, np.zeros(4, bool)
        while not done.all():
            _, _, term, trunc, _ = venv.step(zero)
            done |= term | trunc
            steps += 1
        _, reward, term, _, _ = venv.step(zero)  # the autoreset step
        ok = steps == 100 and not term.any() and not reward.any()
        say(f"* native vector env `{env_id}` (4 envs, autoreset_mode "
            f"{venv.metadata['autoreset_mode']}): {steps} steps to done, autoreset step "
            f"{'ok' if ok else 'WRONG'}")
        venv.close()


def write_demos(root: str, episodes: int) -> list[str]:
    env = {**os.environ, "MINARI_DATASETS_PATH": root}
    runs = [("arm/d3rlpy-rl-v0", ["--env-id", RL_ID]),
            ("arm/d3rlpy-exact-v0", ["--task", "reach_point", "--dt", "0.01"])]
    for dataset_id, extra in runs:
        cmd = [sys.executable, "-m", "arm_env.train.demos", *extra, "--episodes",
               str(episodes), "--dataset-id", dataset_id, "--no-progress",
               "-j", str(min(2, episodes))]
        out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
        shown = " ".join(["arm-rod demos", *cmd[3:]])
        if out.returncode != 0:
            say(f"* `{shown}`: FAILED ({out.returncode}): {out.stderr.strip()[-500:]}")
            raise SystemExit(1)
        say(f"* `MINARI_DATASETS_PATH={root} {shown}`: {out.stdout.strip()}")
    return [dataset_id for dataset_id, _ in runs]


def load(dataset_id: str):
    import minari
    from d3rlpy.datasets import get_minari

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        dataset, env = get_minari(dataset_id)
    ds = minari.load_dataset(dataset_id)
    meta = ds.storage.metadata
    noted = [str(w.message).splitlines()[0] for w in caught
             if "requirement" in str(w.message) or "install" in str(w.message)]
    ep0 = dataset.episodes[0]
    actions = np.concatenate([ep.actions for ep in dataset.episodes])
    say(f"* `get_minari({dataset_id!r})`: {dataset.transition_count} transitions, "
        f"{len(dataset.episodes)} episodes, observation {ep0.observations.shape[1:]}, action "
        f"{ep0.actions.shape[1:]} {actions.dtype} in [{actions.min():.3g}, {actions.max():.3g}]; "
        f"env {env.unwrapped.spec.id if env.unwrapped.spec else type(env.unwrapped).__name__}"
        f" in TimeLimit({env.spec.max_episode_steps if env.spec else env._max_episode_steps}); "
        f"requirements {meta.get('requirements')} "
        f"({'warnings: ' + '; '.join(noted) if noted else 'no warnings'}); "
        f"code_permalink {meta.get('code_permalink')!r}")
    shifted = [k for k, (mine, ref) in enumerate(zip(dataset.episodes, ds.iterate_episodes()))
               if not np.array_equal(mine.observations, ref.observations[:-1])]
    say("  * alignment with Minari's episodes (observations[:-1]): "
        + (f"episodes {shifted} of {len(dataset.episodes)} are SHIFTED (d3rlpy concatenates "
           f"Minari's N + 1 observations per episode with N actions, so episode k starts k "
           f"observations late)" if shifted else "all episodes aligned"))
    return dataset, env, ds


def aligned_buffer(ds):
    """The d3rlpy dataset ``get_minari`` means to build: each episode's first N observations
    (Minari stores N + 1) with its N actions, rewards and flags."""
    from d3rlpy.dataset import MDPDataset

    eps = list(ds.iterate_episodes())
    with redirect_stdout(io.StringIO()):
        return MDPDataset(
            observations=np.concatenate([ep.observations[:-1] for ep in eps]),
            actions=np.concatenate([ep.actions for ep in eps]),
            rewards=np.concatenate([ep.rewards for ep in eps]),
            terminals=np.concatenate([ep.terminations for ep in eps]),
            timeouts=np.concatenate([ep.truncations for ep in eps]))


def run_episode(env, act, seed: int) -> float:
    obs, _ = env.reset(seed=seed)
    total, done = 0.0, False
    while not done:
        obs, reward, term, trunc, _ = env.step(act(obs))
        total += float(reward)
        done = term or trunc
    return total


def evaluate(name: str, env, act, seeds: list[int], ds, zero: np.ndarray,
             expert: np.ndarray) -> np.ndarray:
    """Returns on ``seeds``; printed with the per-instance fraction of optimal
    ``(R - R_zero) / (R_expert - R_zero)`` and Minari's normalized score of the mean return
    (whose references are the dataset's own mean zero and expert returns)."""
    import minari

    returns = np.array([run_episode(env, act, s) for s in seeds])
    frac = (returns - zero) / (expert - zero)
    score = minari.get_normalized_score(ds, np.array([returns.mean()]))[0]
    say(f"| {name} | {returns.mean():.4g} | {np.median(returns):.4g} | {np.mean(frac):.4f} | "
        f"{np.median(frac):.4f} | {np.min(frac):.4f} | {score:.4f} |")
    return returns


def train(args: argparse.Namespace, buffers: dict, env, ds) -> None:
    import d3rlpy
    from d3rlpy.logging import NoopAdapterFactory

    seeds = [10_000 + i for i in range(args.eval_episodes)]
    algos = {
        "BC": d3rlpy.algos.BCConfig(batch_size=256, learning_rate=1e-3),
        "TD3+BC": d3rlpy.algos.TD3PlusBCConfig(
            batch_size=256, observation_scaler=d3rlpy.preprocessing.StandardObservationScaler()),
        # alpha weighs the Q term against BC (default 2.5): 0.1 stays closer to the data
        "TD3+BC alpha=0.1": d3rlpy.algos.TD3PlusBCConfig(
            batch_size=256, alpha=0.1,
            observation_scaler=d3rlpy.preprocessing.StandardObservationScaler()),
    }
    trained = {}
    for (name, config), (source, dataset) in [(a, b) for b in buffers.items()
                                              for a in algos.items()]:
        name = f"{name} ({source})"
        d3rlpy.seed(0)
        algo = config.create(device="cpu:0")
        t0 = time.perf_counter()
        with redirect_stdout(io.StringIO()), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            history = algo.fit(dataset, n_steps=args.steps,
                               n_steps_per_epoch=max(1, args.steps // 2),
                               logger_adapter=NoopAdapterFactory(), show_progress=False)
        wall = time.perf_counter() - t0
        losses = "; ".join(
            f"epoch {epoch}: " + ", ".join(f"{k} {v:.4g}" for k, v in metrics.items()
                                           if "loss" in k)
            for epoch, metrics in history)
        say(f"* {name}: {args.steps} gradient steps in {wall:.1f} s; {losses}")
        trained[name] = algo
    say()
    say(f"Evaluation on {len(seeds)} held-out task instances (reset seeds "
        f"{seeds[0]}..{seeds[-1]}; the dataset used SeedSequence([0, i])), `{RL_ID}`:")
    say()
    say("| policy | mean return | median return | mean fraction of optimal | median | worst | "
        "Minari normalized (mean return) |")
    say("|---|---|---|---|---|---|---|")
    from arm_env.train.demos import _ScaledExpert

    zero_action = np.zeros(env.action_space.shape, env.action_space.dtype)
    expert = _ScaledExpert(env, mode="closed_loop", search="expert")
    zero = np.array([run_episode(env, lambda obs: zero_action, s) for s in seeds])
    best = np.array([run_episode(env, lambda obs: expert.predict(obs)[0], s) for s in seeds])
    evaluate("zero action", env, lambda obs: zero_action, seeds, ds, zero, best)
    evaluate("iLQR expert (closed loop)", env, lambda obs: expert.predict(obs)[0], seeds, ds,
             zero, best)
    for name, algo in trained.items():
        evaluate(f"d3rlpy {name}", env,
                 lambda obs, a=algo: a.predict(obs[None].astype(np.float32))[0], seeds, ds,
                 zero, best)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=8, help="demos episodes per dataset")
    parser.add_argument("--steps", type=int, default=500, help="gradient steps per algorithm")
    parser.add_argument("--eval-episodes", type=int, default=5)
    parser.add_argument("--out", default=None, help="also write the report here (markdown)")
    args = parser.parse_args()
    commit = subprocess.run(["git", "-C", str(ROOT), "describe", "--always", "--dirty"],
                            capture_output=True, text=True).stdout.strip()
    say("# d3rlpy on `arm-rod demos` datasets (gymnasium 1.0)")
    say()
    say(f"Written by `{Path(sys.executable).parent.parent}/bin/python scripts/check_d3rlpy.py "
        f"--episodes {args.episodes} --steps {args.steps} --eval-episodes "
        f"{args.eval_episodes}` on {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} "
        f"UTC (git {commit}), {os.cpu_count()} CPUs, CPU only.")
    say()
    say("Versions: " + ", ".join(
        f"{n} {version(n)}" for n in ("gymnasium", "d3rlpy", "torch", "minari", "numpy",
                                      "numba", "arm-holding-rod"))
        + f", Python {platform.python_version()}")
    say()
    say("## Environments under this gymnasium")
    say()
    check_envs()
    say()
    say("## Datasets")
    say()
    with tempfile.TemporaryDirectory(prefix="d3rlpy-minari-") as root:
        os.environ["MINARI_DATASETS_PATH"] = root
        rl_id, exact_id = write_demos(root, args.episodes)
        say()
        say("## d3rlpy `get_minari`")
        say()
        dataset, env, ds = load(rl_id)
        load(exact_id)
        say()
        say(f"## d3rlpy BC and TD3+BC on `{rl_id}`")
        say()
        buffers = {"get_minari": dataset, "aligned": aligned_buffer(ds)}
        train(args, buffers, env, ds)
    if args.out:
        Path(args.out).write_text("\n".join(LINES) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
