"""Leaderboard: every policy on a frozen evaluation suite, nominal and perturbed.

``arm-rod leaderboard --quick`` (or ``python -m arm_env.train.leaderboard --quick``)

1. **Suite.** ``train/eval_suite_v3.json`` (the default; ``--suite`` picks another, e.g.
   ``train/eval_suite_v1.json``) lists task instances (all their parameters, so the suite does
   not move when defaults change), reset seeds and, from v2 on, each instance's optimal cost
   ``J*`` and zero-policy cost. It was generated once by :func:`arm_env.train.suite.
   write_suite` (``--generate-suite --suite-version 3``, which refuses to overwrite a file)
   and is committed; a new suite is a new version file.
2. **Policies** (rows): ``zero`` (no torque change), ``random`` (uniform torque rates),
   ``ilqr-open`` / ``ilqr-closed`` / ``ilqr-receding`` (:class:`arm_env.baselines.policy.
   ILQRPolicy`), ``bc-N`` (behaviour cloning from ``N`` expert demonstrations per task,
   trained here unless given) and ``ppo`` (trained here with ``ppo.yaml`` unless given).
   ``--policy NAME=MODEL`` adds a row; MODEL is one of

   * ``path.pt``: a BC model of :mod:`arm_env.train.bc` (tensors only; loading it runs no
     code, and a file holding anything else is refused);
   * ``[ALGO:]path.zip`` or ``[ALGO:]FOLDER``: an SB3 model (PPO, SAC, TD3, A2C, ... and
     sb3-contrib's if installed), the algorithm read from the zip unless ``ALGO`` names it
     (``SAC:run/model.zip``). FOLDER is a folder of :mod:`arm_env.train.ppo` (``model.zip``)
     or an rl-zoo3 run folder ``logs/<algo>/<ENV_ID>_<n>`` (``<ENV_ID>.zip``);
   * ``module:callable``: a Python entry point called as ``callable(env)`` once per episode
     and returning an object with SB3's ``predict(obs, state, episode_start,
     deterministic)``; it may carry ``observation`` (``"state"``/``"goal"``, default
     ``"goal"``) and ``control_dt`` attributes.

   **An SB3 model or VecNormalize file runs code when loaded, as any pickle does**: name only
   files you trust. They are loaded only from the path you name: the ``.zip`` (or the model
   file of the FOLDER you name), and its ``VecNormalize`` statistics from fixed names in that
   model's own folder F only: ``F/PREFIX_vecnormalize_N_steps.pkl`` beside a checkpoint
   ``F/PREFIX_N_steps.zip``, then ``F/vecnormalize.pkl``, then rl-zoo3's
   ``F/S/vecnormalize.pkl`` where S is ``ArmHoldingRod-v0``, the model file's name without
   ``.zip``, or F's name without its ``_<n>``. ``--vecnormalize NAME=PATH`` names the file
   instead, ``--vecnormalize NAME=none`` loads none. Where none is found and the run's
   records (``meta.json``, rl-zoo3's ``config.yml``) do not say the model was trained without
   them, a warning says so. Nothing is searched elsewhere; ``--redraw`` loads no model at
   all. The PPO rows trained here are SB3 models in ``WORK/ppo/<task>/``, reused (loaded) by
   a later run with the same ``--work``: keep WORK a folder only you write to.
3. **Tracks.** ``nominal``; ``motor_noise`` (signal-dependent noise on the torque,
   :class:`arm_env.train.wrappers.MotorNoise`) and ``disturbance`` (a torque pulse,
   :class:`arm_env.train.wrappers.TorqueDisturbance`). Every policy acts at the suite's
   ``dt`` (a policy with a coarser ``control_dt`` holds each action), actions clipped to the
   nominal bound of 1000 N·m/s.
4. **Metrics** (docs/benchmark.md#metrics): per episode the cost ``J = -return``, the cost
   ratio ``J / J*`` (1 = optimal), the normalized score ``(R - R_zero) / (R* - R_zero)``,
   success (final gripper within the task's radius) and the cost gap ``(J - J*) / J*``; per
   track and policy over runs x episodes the geometric median and log-IQM of ``J / J*`` and
   the success rate, each with a 95 % stratified bootstrap interval (strata = tasks,
   :mod:`arm_env.train.metrics`), the mean normalized score as a secondary column; per task
   the median ``J / J*``, mean return ± std, mean normalized score, success %, cost gap %,
   wall time per episode.
5. **Outputs** (``--out``, default ``results/``): ``leaderboard.md``, ``leaderboard.csv``,
   ``leaderboard.json``, ``leaderboard_paths.png`` (gripper paths of each policy on the same
   tasks), ``leaderboard_scores.png`` (normalized scores per track, task and policy),
   ``leaderboard_profile_<track>.png`` (performance profiles of ``J / J*``) and,
   with a PPO row trained here, ``leaderboard_ppo_curves.png``. All are rendered into a
   hidden folder first and moved in together only when every one is complete, so a failed
   run leaves the previous reports as they were. The Markdown and JSON record the command,
   date, commit, training budgets (demonstrations, BC demo counts, PPO timesteps per task:
   ``--ppo-timesteps`` / ``--ppo-config``) and wall times. Models, datasets and
   ``records.npz`` (every episode with its path, to redraw the figures; JSON text and
   arrays, read with ``allow_pickle=False``) go to ``--work`` (default ``OUT/models``,
   git-ignored for ``results/``); each PPO run folder there is swapped in whole.

``--quick`` evaluates the first instance of two tasks at ``dt = 1e-2`` (``N = 100``) with tiny
training budgets (BC from 3 demonstrations, PPO for 1024 steps): a smoke test of the whole
pipeline in about a minute whose numbers are not the leaderboard's.

This module is the pipeline (train the learned rows, evaluate, save, report) and its command
line; the pieces live in :mod:`~arm_env.train.suite` (the suite), :mod:`~arm_env.train.policies`
(rows and ``--policy`` specs), :mod:`~arm_env.train.evaluation` (episodes, references, scores),
:mod:`~arm_env.train.records` (``records.npz``), :mod:`~arm_env.train.reports` (Markdown, CSV,
JSON) and :mod:`~arm_env.train.figures` (the figures).
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import datetime
import json
import os
import shlex
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from arm_env.train.common import int_arg, repo_path, write_json
from arm_env.train.evaluation import evaluate
from arm_env.train.policies import PolicyEntry, builtin_entries, entry_from_spec
from arm_env.train.records import RECORDS_FILE, load_records, save_records
from arm_env.train.reports import write_reports
from arm_env.train.suite import SUITE_PATH, SUITE_SEEDS, generate_suite, load_suite, write_suite
from arm_env.train.wrappers import ROBUSTNESS_TRACKS


# ---------------------------------------------------------------------- training rows
def _bc_name(task: str, n: int, k: int) -> str:
    """File of the BC model of ``task`` from ``n`` demos, run ``k``."""
    return f"{task}-N{n}.pt" if k == 0 else f"{task}-N{n}-s{k}.pt"


def train_rows(suite: dict[str, Any], work: Path, bc_demos: Sequence[int], ppo: bool,
               quick: bool, seed: int = 0, progress: bool = True,
               ppo_timesteps: int | None = None, ppo_config: str | Path | None = None,
               info: dict[str, Any] | None = None, bc_seeds: int = 1) -> list[PolicyEntry]:
    """Generate demonstrations, train BC (per demo count) and PPO per task of the suite.

    Models land under ``work`` (``bc/<task>-N<n>.pt``, ``ppo/<task>/``); the Minari datasets
    under ``work/minari`` unless ``$MINARI_DATASETS_PATH`` is set. Existing models are reused
    (an existing PPO model only if it was trained with the requested number of timesteps).
    ``ppo_timesteps`` overrides ``n_timesteps`` of ``ppo_config`` (default ``train/ppo.yaml``)
    for every task. ``info`` (if given) receives the budgets and wall times of each stage.
    Each BC row has ``bc_seeds`` runs: models trained with the seeds ``seed .. seed +
    bc_seeds - 1`` on the same demonstrations (``bc/<task>-N<n>-s<k>.pt`` for ``k > 0``).
    """
    from arm_env.atomic import recover_dir
    from arm_env.train import bc as bc_mod
    from arm_env.train import demos as demos_mod
    from arm_env.train import ppo as ppo_mod

    info = {} if info is None else info
    if any(isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1
           for n in bc_demos):
        raise ValueError(f"BC demo counts (--bc-demos) must be integers >= 1, got "
                         f"{list(bc_demos)}")
    ppo_config = Path(ppo_config) if ppo_config else ppo_mod.CONFIG_PATH
    tasks = list(dict.fromkeys(ep["task"]["name"] for ep in suite["episodes"]))
    os.environ.setdefault("MINARI_DATASETS_PATH", str((work / "minari").resolve()))
    dt = suite["env"]["dt"]
    entries = []
    if bc_demos:
        n_max = max(bc_demos)
        demo_info: dict[str, Any] = {}
        bc_info: dict[str, Any] = {}
        info["demos"] = {"episodes_per_task": n_max, "search": "expert", "seed": seed + 1,
                         "tasks": demo_info}
        info["bc"] = {"demo_counts": list(bc_demos), "quick": quick, "models": bc_info}
        for task in tasks:
            tag = f"{dt:g}".replace(".", "p").replace("-", "m")
            dataset_id = f"arm/{task.replace('_', '-')}-leaderboard-dt{tag}-n{n_max}-v0"
            t0 = time.perf_counter()
            reused = (demos_mod.datasets_root() / dataset_id).exists()
            if not reused:
                demos_mod.generate(demos_mod.DemoConfig(
                    task=task, episodes=n_max, seed=seed + 1, dataset_id=dataset_id, dt=dt,
                    horizon=suite["env"]["horizon"], progress=progress))
            demo_info[task] = {"dataset_id": dataset_id, "reused": reused,
                               "wall_s": time.perf_counter() - t0}
            for n, k in ((n, k) for n in bc_demos for k in range(bc_seeds)):
                out = work / "bc" / _bc_name(task, n, k)
                t0 = time.perf_counter()
                reused = out.exists()
                if not reused:
                    cfg_cls = bc_mod.BCConfig.quick if quick else bc_mod.BCConfig
                    bc_mod.train(cfg_cls(datasets=[dataset_id], out=str(out), max_episodes=n,
                                         seed=seed + k, progress=progress))
                try:
                    hist = bc_mod.BCPolicy.load(out).meta.get("history", [])
                except ValueError as exc:
                    raise ValueError(f"{exc}; delete {out} to have the leaderboard retrain "
                                     f"it") from None
                vals = [h["val_loss"] for h in hist if np.isfinite(h["val_loss"])]
                bc_info[out.stem] = {"reused": reused,
                                           "wall_s": time.perf_counter() - t0,
                                           "best_val_loss": min(vals) if vals else None}
        for n, k in ((n, k) for n in bc_demos for k in range(bc_seeds)):
            entries.append(entry_from_spec(f"bc-{n}", {t: str(work / "bc" / _bc_name(t, n, k))
                                                       for t in tasks}))
            entries[-1].run = k
            entries[-1].description = (f"behaviour cloning from {n} iLQR demos per task "
                                       f"(80/20 episode split for validation)")
    if ppo:
        ppo_info: dict[str, Any] = {}
        info["ppo"] = {"config": repo_path(ppo_config), "timesteps_override": ppo_timesteps,
                       "quick": quick, "tasks": ppo_info}
        for task in tasks:
            out = work / "ppo" / task
            recover_dir(out)
            hp = ppo_mod.load_hyperparams(task, quick, ppo_config)
            want = int(ppo_timesteps if ppo_timesteps is not None else hp["n_timesteps"])
            meta_path = out / "meta.json"
            try:
                meta = json.loads(meta_path.read_text()) if meta_path.exists() else {}
            except ValueError:
                meta = {}  # not a finished run of ours: train afresh (the folder is replaced)
            reused = (out / "model.zip").exists() and meta.get("timesteps", -1) >= want \
                and meta.get("quick") == quick
            if not reused:
                ppo_mod.train(task, out, quick=quick, timesteps=want, seed=seed,
                              progress=progress, config_path=ppo_config)
                meta = json.loads(meta_path.read_text())
            ppo_info[task] = {"timesteps": meta.get("timesteps"), "wall_s": meta.get("wall_s"),
                              "timesteps_per_s": meta.get("timesteps_per_s"),
                              "n_envs": meta.get("hyperparams", {}).get("n_envs"),
                              "control_dt": meta.get("control_dt"), "reused": reused}
        total = sum(int(v["timesteps"] or 0) for v in ppo_info.values())
        cdt = next(iter(ppo_info.values()))["control_dt"]
        entries.append(entry_from_spec("ppo", {t: str(work / "ppo" / t) for t in tasks}))
        entries[-1].description = (f"SB3 PPO per task ({ppo_config.name}, "
                                   f"{total // max(1, len(tasks)):,} timesteps per task at "
                                   f"dt = {cdt:g} s, final model)")
    return entries


# ---------------------------------------------------------------------- command line
def add_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the leaderboard options to ``parser``."""
    parser.add_argument("--quick", action="store_true",
                        help="2 tasks at dt=1e-2, tiny training budgets (smoke test); "
                             "--bc-demos and --ppo-timesteps given explicitly still win")
    parser.add_argument("--suite", default=None,
                        help="evaluation suite JSON (default train/eval_suite_v3.json; with "
                             "--generate-suite: train/eval_suite_vV.json of --suite-version)")
    parser.add_argument("--out", default="results", help="output folder")
    parser.add_argument("--work", default=None,
                        help="folder for trained models (default OUT/models), records.npz "
                             "and, unless $MINARI_DATASETS_PATH is set, the demonstration "
                             "datasets. Models found there are reused: the PPO rows' SB3 "
                             "models run code when loaded, so use a WORK only you write to")
    parser.add_argument("--policy", action="append", default=[], metavar="NAME[@TASK]=MODEL",
                        help="extra row (NAME@TASK: its model for one task; a NAME given k "
                             "times: k runs of the row, e.g. training seeds): a BC model "
                             "(.pt; runs no code), an SB3 model "
                             "[ALGO:]path.zip or [ALGO:]FOLDER (ALGO e.g. SAC; default: read "
                             "from the zip), or module:callable. An SB3 model or VecNormalize "
                             "file RUNS CODE when loaded, as any pickle does: name only files "
                             "you trust. VecNormalize statistics are looked up only in the "
                             "model's own folder F: F/PREFIX_vecnormalize_N_steps.pkl for a "
                             "checkpoint F/PREFIX_N_steps.zip, F/vecnormalize.pkl, "
                             "F/S/vecnormalize.pkl (rl-zoo3; S: ArmHoldingRod-v0, the "
                             "model's file name without .zip, or F's name without _<n>)")
    parser.add_argument("--vecnormalize", action="append", default=[], metavar="NAME=PATH",
                        help="VecNormalize statistics of the SB3 row NAME (a pickle: runs "
                             "code when loaded), or NAME=none to load none and not warn")
    parser.add_argument("--bc-demos", type=int_arg(1), nargs="*", default=None, metavar="N",
                        help="BC rows from N demos per task, each >= 1 (default 10 50; "
                             "quick: 3; no value: no BC rows)")
    parser.add_argument("--bc-seeds", type=int_arg(1), default=None, metavar="K",
                        help="runs of each BC row: models trained with seeds SEED .. "
                             "SEED+K-1 on the same demonstrations (default 3; quick: 1)")
    parser.add_argument("--no-ppo", action="store_true", help="skip the PPO row")
    parser.add_argument("--ppo-timesteps", type=int_arg(1), default=None, metavar="N",
                        help="PPO timesteps per task, >= 1 (default: n_timesteps of the "
                             "config)")
    parser.add_argument("--ppo-config", default=None, metavar="YAML",
                        help="PPO hyperparameters (default train/ppo.yaml)")
    parser.add_argument("--no-train", action="store_true", help="no BC / PPO rows")
    parser.add_argument("--tracks", nargs="+", default=list(ROBUSTNESS_TRACKS),
                        choices=list(ROBUSTNESS_TRACKS))
    parser.add_argument("--seed", type=int_arg(0), default=0, help="training seed (>= 0)")
    parser.add_argument("--generate-suite", action="store_true",
                        help="write a new suite to --suite (refuses to overwrite) with its "
                             "references J* and J_zero per instance (slow: one wide expert "
                             "search per instance; checkpointed to SUITE.partial and resumed) "
                             "and exit")
    parser.add_argument("--suite-version", type=int, choices=sorted(SUITE_SEEDS),
                        default=max(SUITE_SEEDS),
                        help=f"version drawn by --generate-suite (default {max(SUITE_SEEDS)})")
    parser.add_argument("--suite-per-task", type=int_arg(1), default=None, metavar="N",
                        help="instances per task for --generate-suite (default: the "
                             "version's, 20 for v2 and v3)")
    parser.add_argument("--redraw", action="store_true",
                        help="rewrite the reports from WORK/records.npz of an earlier run "
                             "and exit (loads no model)")
    parser.add_argument("--no-progress", action="store_true")
    return parser


def _pairs(values: Sequence[str], flag: str) -> list[tuple[str, str]]:
    """``NAME=VALUE`` arguments of ``flag`` as pairs (one-line errors for malformed ones)."""
    out = []
    for spec in values:
        name, sep, value = spec.partition("=")
        if not sep or not name.strip() or not value:
            raise ValueError(f"{flag} needs NAME={'MODEL' if flag == '--policy' else 'PATH'}, "
                             f"got {spec!r}")
        out.append((name.strip(), value))
    return out


def _extra_entries(args: argparse.Namespace, taken: Sequence[str]) -> list[PolicyEntry]:
    """The ``--policy`` rows (with their ``--vecnormalize``), checked before any training.

    ``NAME=MODEL`` is a row for every task; ``NAME@TASK=MODEL`` gives a row's model for one
    task (one row from per-task models). A ``NAME`` (or ``NAME@TASK``) given k times is k runs
    of the row (training seeds), runs 0 .. k-1 in the order given.
    """
    from arm_env.tasks import TASK_NAMES

    policies = _pairs(args.policy, "--policy")
    stats = dict(_pairs(args.vecnormalize, "--vecnormalize"))
    specs: dict[str, dict[str | None, list[str]]] = {}
    for full, spec in policies:
        name, at, task = full.partition("@")
        name = name.strip()
        if at and task not in TASK_NAMES:
            raise ValueError(f"--policy {full}=...: unknown task {task!r}; choose one of "
                             f"{list(TASK_NAMES)}")
        if not name:
            raise ValueError(f"--policy {full}=...: empty row name")
        if name in taken:
            raise ValueError(f"--policy {name}=...: the row name {name!r} is taken")
        specs.setdefault(name, {}).setdefault(task if at else None, []).append(spec)
    for name in stats:
        if name not in specs:
            raise ValueError(f"--vecnormalize {name}=...: no --policy {name}=... row")
        runs = specs[name].get(None, [])
        if len(specs[name]) > 1 or len(runs) != 1:
            raise ValueError(f"--vecnormalize {name}=...: the row {name!r} has several runs "
                             f"or per-task models; keep each model's statistics in its own "
                             f"folder, where they are found")
    entries = []
    for name, by_task in specs.items():
        counts = {len(v) for v in by_task.values()}
        if None in by_task and len(by_task) > 1:
            raise ValueError(f"--policy {name}: give either NAME=MODEL or NAME@TASK=MODEL, "
                             f"not both")
        if len(counts) > 1:
            raise ValueError(f"--policy {name}@TASK: every task needs the same number of "
                             f"runs, got " + ", ".join(f"{t}: {len(v)}"
                                                       for t, v in by_task.items()))
        for k in range(counts.pop()):
            if None in by_task:
                entry = entry_from_spec(name, by_task[None][k], stats.get(name))
            else:
                entry = entry_from_spec(name, {t: v[k] for t, v in by_task.items()})
            entry.run = k
            entries.append(entry)
    return entries


def rows_of(entries: Sequence[PolicyEntry]) -> list[PolicyEntry]:
    """One entry per row name (its first), the description saying how many runs it has."""
    counts = collections.Counter(e.name for e in entries)
    rows: dict[str, PolicyEntry] = {}
    for e in entries:
        if e.name not in rows:
            k = counts[e.name]
            rows[e.name] = dataclasses.replace(e, description=e.description + (
                f" ({k} runs: training seeds, aggregated over runs x episodes)" if k > 1
                else ""))
    return list(rows.values())


def run_from_args(args: argparse.Namespace) -> int:
    """Run the leaderboard from parsed arguments; bad input ends in one line, exit 2."""
    try:
        return _run(args)
    except (ValueError, FileNotFoundError, FileExistsError, IsADirectoryError,
            NotADirectoryError) as exc:
        print(f"arm-rod leaderboard: error: {exc}", file=sys.stderr)
        return 2


def _run(args: argparse.Namespace) -> int:
    if args.generate_suite:
        path = Path(args.suite) if args.suite else SUITE_PATH.with_name(
            f"eval_suite_v{args.suite_version}.json")
        if path.exists():
            raise FileExistsError(f"{path} exists; a new suite needs a new version file")
        if args.suite_version == 1:
            write_json(path, generate_suite(1, args.suite_per_task))
        else:
            write_suite(path, args.suite_version, args.suite_per_task,
                        progress=not args.no_progress)
        print(f"wrote {path}")
        return 0
    if args.suite is None:
        args.suite = str(SUITE_PATH)
    out = Path(args.out)
    work = Path(args.work) if args.work else out / "models"
    for folder, flag in ((out, "--out"), (work, "--work")):
        if folder.exists() and not folder.is_dir():
            raise NotADirectoryError(f"{flag} {folder} exists and is not a folder")
    if args.redraw:
        paths = redraw(work, out)
        print("wrote " + ", ".join(str(p) for p in paths.values()))
        return 0
    from arm_env.train.common import limit_threads
    from arm_env.train.ppo import CONFIG_PATH, load_hyperparams

    limit_threads(1)
    t_run = time.perf_counter()
    progress = not args.no_progress
    suite = load_suite(args.suite, quick=args.quick)
    train = not args.no_train
    bc_demos = args.bc_demos if args.bc_demos is not None else ([3] if args.quick else [10, 50])
    if train and not args.no_ppo:  # a bad config fails now, not after the BC training
        for task in dict.fromkeys(ep["task"]["name"] for ep in suite["episodes"]):
            load_hyperparams(task, args.quick, args.ppo_config or CONFIG_PATH)
    entries = builtin_entries()
    planned = [e.name for e in entries]
    if train:
        planned += [f"bc-{n}" for n in bc_demos] + ([] if args.no_ppo else ["ppo"])
    extra = _extra_entries(args, planned)
    run_info: dict[str, Any] = {
        "command": getattr(args, "command", None) or "arm-rod leaderboard",
        "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "git_commit": _git_commit(), "cpus": os.cpu_count(), "suite": repo_path(args.suite),
        "tracks": list(args.tracks), "training": {}}
    if train:
        t0 = time.perf_counter()
        entries += train_rows(suite, work, bc_demos, not args.no_ppo, args.quick,
                              args.seed, progress, ppo_timesteps=args.ppo_timesteps,
                              ppo_config=args.ppo_config, info=run_info["training"],
                              bc_seeds=args.bc_seeds or (1 if args.quick else 3))
        run_info["training"]["wall_s"] = time.perf_counter() - t0
    entries += extra
    t0 = time.perf_counter()
    records, refs = evaluate(entries, suite, args.tracks, progress)
    run_info["evaluation_wall_s"] = time.perf_counter() - t0
    run_info["total_wall_s"] = time.perf_counter() - t_run
    run_info["work"] = repo_path(work)
    rows = rows_of(entries)
    save_records(work / RECORDS_FILE, records, refs, rows, suite, run_info)
    paths = write_reports(records, refs, rows, suite, out, run_info, work)
    print(f"evaluated {len(rows)} policies ({len(entries)} runs) x {len(suite['episodes'])} "
          f"episodes x "
          f"{len(args.tracks)} tracks in {run_info['evaluation_wall_s']:.1f} s (total "
          f"{run_info['total_wall_s']:.1f} s); wrote "
          + ", ".join(str(p) for p in paths.values()))
    return 0



def redraw(work: str | Path, out: str | Path) -> dict[str, Path]:
    """Rewrite the reports of ``out`` from ``work/records.npz`` (no training, no evaluation,
    no model loaded)."""
    payload = load_records(Path(work) / RECORDS_FILE)
    entries = [PolicyEntry(e["name"], lambda env: None, e["observation"], e["control_dt"],
                           e["description"]) for e in payload["entries"]]
    return write_reports(payload["records"], payload["refs"], entries, payload["suite"], out,
                         payload["run"], work)


def _git_commit() -> str | None:
    """The checkout's ``HEAD`` (with ``-dirty`` for uncommitted changes), if in git."""
    import subprocess

    root = Path(__file__).resolve().parent.parent
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root, check=True,
                              capture_output=True, text=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=root, check=True, capture_output=True, text=True,
                               timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return head + ("-dirty" if dirty else "")


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m arm_env.train.leaderboard [options]``."""
    parser = argparse.ArgumentParser(prog="arm-rod leaderboard", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(parser)
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(argv)
    args.command = shlex.join(["arm-rod", "leaderboard", *argv])
    return run_from_args(args)


if __name__ == "__main__":
    raise SystemExit(main())
