"""Leaderboard: every policy on a frozen evaluation suite, nominal and perturbed.

``arm-rod leaderboard --quick`` (or ``python -m arm_env.train.leaderboard --quick``)

1. **Suite.** ``train/eval_suite_v1.json`` lists task instances (all their parameters, so the
   suite does not move when defaults change) and reset seeds. It was generated once by
   :func:`generate_suite` (``--generate-suite``, which refuses to overwrite a version) and is
   committed; a new suite is a new version file.
2. **Policies** (rows): ``zero`` (no torque change), ``random`` (uniform torque rates),
   ``ilqr-open`` / ``ilqr-closed`` / ``ilqr-receding`` (:class:`arm_env.baselines.policy.
   ILQRPolicy`), ``bc-N`` (behaviour cloning from ``N`` expert demonstrations per task,
   trained here unless given) and ``ppo`` (trained here with ``ppo.yaml`` unless given).
   ``--policy NAME=SPEC`` adds a row; SPEC is one of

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
4. **Metrics** per track, policy and task (over the task's suite episodes): mean return ± std
   (return = ``-J`` (3.5)); normalized score ``(R - R_zero) / (R_ilqr - R_zero)`` per episode
   (zero policy = 0, the iLQR optimum of the nominal problem = 1), success % (final gripper
   within the task's radius), cost gap to iLQR ``(J - J*) / J*`` %, wall time per episode.
5. **Outputs** (``--out``, default ``results/``): ``leaderboard.md``, ``leaderboard.csv``,
   ``leaderboard.json``, ``leaderboard_paths.png`` (gripper paths of each policy on the same
   tasks), ``leaderboard_scores.png`` (normalized scores per track, task and policy) and,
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
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import datetime
import importlib
import io
import json
import os
import shlex
import shutil
import sys
import tempfile
import time
import zipfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from arm_env.train.common import (
    atomic_write,
    env_task,
    episode_seed,
    int_arg,
    make_env,
    require_file,
    save_figure,
    write_json,
    write_text,
)
from arm_env.train.wrappers import ROBUSTNESS_TRACKS

SUITE_PATH = Path(__file__).with_name("eval_suite_v1.json")
NOMINAL_BOUND = 1000.0
PERTURBED_BOUND = 1e9
QUICK_TASKS = ("reach_point", "obstacle")
QUICK_DT = 1e-2
RECORDS_FILE = "records.npz"
RECORDS_FORMAT = "arm-rod-leaderboard-records-v1"
REPORT_FILES = ("leaderboard.md", "leaderboard.csv", "leaderboard.json",
                "leaderboard_paths.png", "leaderboard_scores.png",
                "leaderboard_ppo_curves.png")


# ---------------------------------------------------------------------- suite
def task_to_dict(task: Any) -> dict[str, Any]:
    """All parameters of a :class:`Task` as JSON-able ``make_task`` arguments."""
    d: dict[str, Any] = {"name": task.name, "preset": task.preset,
                         "x_start": list(task.x_start), "w1": task.w1, "w2": task.w2,
                         "w_final": task.w_final, "w_twist": task.w_twist,
                         "success_radius": task.success_radius}
    if task.name == "reach_state":
        d["target_state"] = list(task.target_state)
    else:
        d["target"] = list(task.target_point)
    if task.target_velocity is not None:
        d["target_velocity"] = list(task.target_velocity)
    if task.obstacle is not None:
        d["obstacle"] = list(task.obstacle)
    return d


def task_from_dict(d: dict[str, Any], params: Any = None) -> Any:
    """Inverse of :func:`task_to_dict`."""
    from arm_env.tasks import make_task

    kwargs = dict(d)
    name = kwargs.pop("name")
    return make_task(name, params, **kwargs)


def generate_suite(version: int = 1, per_task: int = 4, seed: int = 20_240_601) -> dict[str, Any]:
    """Draw ``per_task`` instances of every task with :func:`sample_task` (seeded)."""
    from arm_env.tasks import TASK_NAMES, sample_task

    episodes = []
    for t, name in enumerate(TASK_NAMES):
        for i in range(per_task):
            rng = np.random.default_rng([seed, t, i])
            task = sample_task(name, rng)
            episodes.append({"id": f"{name}-{i}", "task": task_to_dict(task),
                             "seed": episode_seed(seed, 1000 * t + i)})
    return {"name": "ArmHoldingRod evaluation suite", "version": version,
            "generated_by": f"arm_env.train.leaderboard.generate_suite(version={version}, "
                            f"per_task={per_task}, seed={seed})",
            "env": {"dt": 1e-3, "horizon": 1.0}, "episodes": episodes}


def load_suite(path: str | Path = SUITE_PATH, quick: bool = False) -> dict[str, Any]:
    """The suite; ``quick``: the first instance of :data:`QUICK_TASKS` at ``dt = 1e-2``.

    Raises:
        FileNotFoundError: ``path`` does not exist.
        ValueError: it is not a suite (JSON with ``version``, ``env`` and ``episodes``).
    """
    path = require_file(path, "evaluation suite")
    try:
        suite = json.loads(path.read_text(encoding="utf-8"))
    except (ValueError, UnicodeDecodeError) as exc:
        raise ValueError(f"evaluation suite {path} is not valid JSON ({exc})") from None
    if not isinstance(suite, dict) or not isinstance(suite.get("episodes"), list) or not \
            suite["episodes"] or not isinstance(suite.get("env"), dict) or "version" not in suite:
        raise ValueError(f"evaluation suite {path} lacks 'version', 'env' or a non-empty "
                         f"'episodes' list")
    if quick:
        first: dict[str, dict[str, Any]] = {}
        for ep in suite["episodes"]:
            if ep["task"]["name"] in QUICK_TASKS:
                first.setdefault(ep["task"]["name"], ep)
        suite = {**suite, "episodes": list(first.values()),
                 "env": {**suite["env"], "dt": QUICK_DT}, "quick": True}
    return suite


# ---------------------------------------------------------------------- policies
@dataclasses.dataclass
class PolicyEntry:
    """A leaderboard row.

    Attributes:
        name: row name.
        make: ``make(env)`` -> object with SB3-style ``predict``, called once per episode.
        observation: observation mode the policy reads.
        control_dt: the policy's control step [s] (``None``: the suite's ``dt``).
        description: how the row was made.
    """

    name: str
    make: Callable[[Any], Any]
    observation: str = "goal"
    control_dt: float | None = None
    description: str = ""


class _Constant:
    def __init__(self, value: np.ndarray) -> None:
        self.value = value

    def predict(self, obs: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        return self.value.copy(), state


class _Random:
    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)

    def predict(self, obs: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        return self.rng.uniform(-NOMINAL_BOUND, NOMINAL_BOUND, 3), state


def builtin_entries() -> list[PolicyEntry]:
    """``zero``, ``random`` and the three iLQR policies."""

    def ilqr(mode: str, **kw: Any) -> Callable[[Any], Any]:
        def make(env: Any) -> Any:
            from arm_env.baselines.policy import ILQRPolicy

            return ILQRPolicy(env, mode=mode, **kw)
        return make

    return [
        PolicyEntry("zero", lambda env: _Constant(np.zeros(3)), "state",
                    description="u = 0"),
        PolicyEntry("random", lambda env: _Random(0), "state",
                    description=f"u ~ U(-{NOMINAL_BOUND:g}, {NOMINAL_BOUND:g})^3 N m/s"),
        PolicyEntry("ilqr-open", ilqr("open_loop"), "state",
                    description="iLQR optimal controls, open loop"),
        PolicyEntry("ilqr-closed", ilqr("closed_loop"), "state",
                    description="iLQR with its feedback gains u* + K (x - x*)"),
        PolicyEntry("ilqr-receding", ilqr("receding", replan_every=50), "state",
                    description="iLQR re-solved from the observed state every 50 steps"),
    ]


class _PerTask:
    """Dispatch to one policy per task name (loaded lazily)."""

    def __init__(self, loaders: dict[str, Callable[[], Any]]) -> None:
        self.loaders, self.cache = loaders, {}

    def __call__(self, env: Any) -> Any:
        name = env_task(env).name
        if name not in self.loaders:
            raise KeyError(f"no model for task {name!r} (have {sorted(self.loaders)})")
        if name not in self.cache:
            self.cache[name] = self.loaders[name]()
        return self.cache[name]


def _split_algo(spec: str) -> tuple[str | None, str]:
    """``ALGO:path`` -> ``(ALGO, path)`` where ALGO names an SB3 algorithm and path is a
    ``.zip`` or an existing path; else ``(None, spec)`` (``ppo:make`` stays an entry point)."""
    from arm_env.train.ppo import SB3_ALGORITHMS

    head, sep, tail = spec.partition(":")
    if sep and head.lower().replace("-", "_") in SB3_ALGORITHMS and tail and (
            tail.endswith(".zip") or Path(tail).exists()):
        return head, tail
    return None, spec


def entry_from_spec(name: str, spec: str | dict[str, str],
                    vecnormalize: str | None = None) -> PolicyEntry:
    """A row from a BC model, an SB3 model or folder (``[ALGO:]path``), ``module:callable``,
    or ``{task: path}``; ``vecnormalize``: the SB3 model's statistics file or ``"none"``.

    Raises:
        ValueError: the model file is missing or not a model, or the entry point cannot be
            imported (the message names the row and the path).
    """
    if isinstance(spec, dict):
        entries = {task: entry_from_spec(name, path) for task, path in spec.items()}
        first = next(iter(entries.values()))
        return PolicyEntry(name, _PerTask({t: (lambda e=e: e.make(None))
                                           for t, e in entries.items()}),
                           first.observation, first.control_dt,
                           f"per-task models: {json.dumps(spec)}")
    algo, target = _split_algo(spec)
    path = Path(target)
    if path.suffix == ".pt" and algo is None:
        from arm_env.train.bc import BCPolicy

        if not path.exists():
            raise ValueError(f"policy {name}: BC model file {path} not found (SPEC is a .pt BC "
                             f"model, a .zip or folder SB3 model, or an entry point "
                             f"'module:callable')")
        try:
            policy = BCPolicy.load(path)
        except (FileNotFoundError, ValueError) as exc:
            raise ValueError(f"policy {name}: {exc}") from None
        return PolicyEntry(name, lambda env: policy, policy.env_kwargs.get("observation",
                                                                           "goal"),
                           policy.env_kwargs.get("dt"), f"BC model {spec}")
    if algo is not None or path.suffix == ".zip" or path.is_dir():
        from arm_env.train.ppo import SB3Policy

        if not path.exists():
            raise ValueError(f"policy {name}: SB3 model {path} not found")
        try:
            sb3 = SB3Policy(path, algo=algo, vecnormalize=vecnormalize)
        except (FileNotFoundError, IsADirectoryError, ValueError) as exc:
            raise ValueError(f"policy {name}: {exc}") from None
        return PolicyEntry(name, lambda env: sb3, sb3.observation, sb3.control_dt,
                           sb3.description)
    if vecnormalize is not None:
        raise ValueError(f"policy {name}: --vecnormalize applies to SB3 models only")
    if ":" in spec and not path.exists():
        module, _, attr = spec.partition(":")
        try:
            obj = importlib.import_module(module)
            for part in attr.split("."):
                obj = getattr(obj, part)
        except (ImportError, AttributeError, ValueError) as exc:
            raise ValueError(f"policy {name}: cannot load entry point {spec!r}: {exc}") \
                from None
        if not callable(obj):
            raise ValueError(f"policy {name}: entry point {spec!r} is not callable")
        return PolicyEntry(name, obj, getattr(obj, "observation", "goal"),
                           getattr(obj, "control_dt", None), f"entry point {spec}")
    raise ValueError(f"policy {name}: {spec!r} is neither a model file (.pt, .zip, SB3 "
                     f"folder) nor an entry point 'module:callable'")


# ---------------------------------------------------------------------- evaluation
def run_episode(entry: PolicyEntry, task: Any, seed: int, track: str,
                env_cfg: dict[str, Any]) -> dict[str, Any]:
    """One episode of ``entry`` on ``task``; returns return, success, path and wall time."""
    wrap = ROBUSTNESS_TRACKS[track]
    kwargs = {"task": task, "observation": entry.observation, "dt": env_cfg["dt"],
              "horizon": env_cfg["horizon"],
              "action_bound": NOMINAL_BOUND if wrap is None else PERTURBED_BOUND}
    env = make_env(**kwargs)
    if wrap is not None:
        env = wrap(env)
    dt = env_cfg["dt"]
    repeat = max(1, round(entry.control_dt / dt)) if entry.control_dt else 1
    t0 = time.perf_counter()
    try:
        policy = entry.make(env)
        obs, info = env.reset(seed=seed)
        path = [info["gripper"]]
        total, done, k, state, start = 0.0, False, 0, None, True
        action = np.zeros(3)
        while not done:
            if k % repeat == 0:
                action, state = policy.predict(obs, state=state,
                                               episode_start=np.array([start]),
                                               deterministic=True)
                action = np.clip(np.asarray(action, dtype=np.float64).reshape(3),
                                 -NOMINAL_BOUND, NOMINAL_BOUND)
                start = False
            obs, reward, terminated, truncated, info = env.step(action)
            total += float(reward)
            path.append(info["gripper"])
            done = terminated or truncated
            k += 1
    finally:
        env.close()
    return {"return": total, "success": bool(info.get("is_success", False)),
            "distance": float(info.get("distance", np.nan)), "wall_s": time.perf_counter() - t0,
            "diverged": bool(info.get("diverged", False)), "path": np.asarray(path)}


def references(suite: dict[str, Any]) -> dict[str, dict[str, float]]:
    """Per suite episode: the nominal iLQR optimum ``-J*`` and the zero policy's return.

    ``J*`` is the expert's (multi-start best, :func:`arm_env.baselines.expert.solve_expert`),
    the same plan the iLQR rows act on, so the undisturbed iLQR rows score exactly 1.
    """
    from arm_env.baselines.expert import solve_expert
    from arm_env.params import ArmParams

    params = ArmParams(dt=suite["env"]["dt"], horizon=suite["env"]["horizon"])
    zero = builtin_entries()[0]
    out = {}
    for ep in suite["episodes"]:
        task = task_from_dict(ep["task"], params)
        sol = solve_expert(task, params)
        z = run_episode(zero, task, ep["seed"], "nominal", suite["env"])
        out[ep["id"]] = {"optimal_return": -float(sol.cost), "zero_return": z["return"]}
    return out


def evaluate(entries: Sequence[PolicyEntry], suite: dict[str, Any],
             tracks: Sequence[str] = tuple(ROBUSTNESS_TRACKS), progress: bool = True
             ) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """Run every policy on every suite episode and track.

    Returns:
        per-episode records and the references of :func:`references`.
    """
    from tqdm.auto import tqdm

    from arm_env.params import ArmParams

    refs = references(suite)
    params = ArmParams(dt=suite["env"]["dt"], horizon=suite["env"]["horizon"])
    records = []
    jobs = [(track, entry, ep) for track in tracks for entry in entries
            for ep in suite["episodes"]]
    for track, entry, ep in tqdm(jobs, desc="leaderboard", unit="ep", disable=not progress,
                                 dynamic_ncols=True):
        task = task_from_dict(ep["task"], params)
        res = run_episode(entry, task, ep["seed"], track, suite["env"])
        ref = refs[ep["id"]]
        opt, zero = ref["optimal_return"], ref["zero_return"]
        records.append({
            "track": track, "policy": entry.name, "task": task.name, "episode": ep["id"],
            "return": res["return"], "normalized_score": (res["return"] - zero) / (opt - zero),
            "cost_gap_pct": 100.0 * (res["return"] - opt) / opt,
            "success": res["success"], "distance": res["distance"],
            "diverged": res["diverged"], "wall_s": res["wall_s"], "path": res["path"],
        })
    return records, refs


def summarize(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Aggregate per (track, policy, task)."""
    groups: dict[tuple[str, str, str], list[dict[str, Any]]] = {}
    for r in records:
        groups.setdefault((r["track"], r["policy"], r["task"]), []).append(r)
    rows = []
    for (track, policy, task), rs in groups.items():
        ret = np.array([r["return"] for r in rs])
        rows.append({
            "track": track, "policy": policy, "task": task, "episodes": len(rs),
            "return_mean": float(ret.mean()), "return_std": float(ret.std()),
            "normalized_score": float(np.mean([r["normalized_score"] for r in rs])),
            "success_pct": 100.0 * float(np.mean([r["success"] for r in rs])),
            "cost_gap_pct": float(np.mean([r["cost_gap_pct"] for r in rs])),
            "wall_s_per_episode": float(np.mean([r["wall_s"] for r in rs])),
        })
    return rows


# ---------------------------------------------------------------------- reports
def _run_lines(run: dict[str, Any]) -> list[str]:
    """The "Run" section: command, date, budgets and wall times."""
    lines = ["## Run", "", f"* Command: `{run.get('command', 'arm-rod leaderboard')}`",
             f"* Date: {run.get('date', '?')}; git commit `{run.get('git_commit')}`; "
             f"{run.get('cpus')} CPUs (torch 1 thread)"]
    tr = run.get("training", {})
    if "demos" in tr:
        d = tr["demos"]
        walls = {t: v["wall_s"] for t, v in d["tasks"].items()}
        reused = [t for t, v in d["tasks"].items() if v["reused"]]
        lines.append(f"* Demonstrations: {d['episodes_per_task']} multi-start iLQR expert "
                     f"episodes per task (seed {d['seed']}, random task instances, not the "
                     f"suite's), {sum(walls.values()):.0f} s"
                     + (f" (reused: {', '.join(reused)})" if reused else ""))
    if "bc" in tr:
        b = tr["bc"]
        wall = sum(v["wall_s"] for v in b["models"].values())
        lines.append(f"* BC: demo counts N = {', '.join(map(str, b['demo_counts']))} per task "
                     f"({'quick' if b['quick'] else 'default'} BCConfig), {len(b['models'])} "
                     f"models, {wall:.0f} s")
    if "ppo" in tr:
        q = tr["ppo"]
        per = ", ".join(f"{t} {v['timesteps']:,} ({v['wall_s']:.0f} s, "
                        f"{v['timesteps_per_s']:.0f}/s)" for t, v in q["tasks"].items())
        wall = sum(v["wall_s"] or 0 for v in q["tasks"].values())
        over = (f", --ppo-timesteps {q['timesteps_override']}"
                if q["timesteps_override"] is not None else "")
        lines.append(f"* PPO: `{Path(q['config']).name}`{over}{' (quick)' if q['quick'] else ''}"
                     f"; timesteps per task: {per}; {wall:.0f} s of training")
    if "wall_s" in tr:
        lines.append(f"* Wall time: training {tr['wall_s']:.0f} s, evaluation (references "
                     f"included) {run.get('evaluation_wall_s', float('nan')):.0f} s, total "
                     f"{run.get('total_wall_s', float('nan')):.0f} s "
                     f"({run.get('total_wall_s', float('nan')) / 60:.1f} min)")
    elif "total_wall_s" in run:
        lines.append(f"* Wall time: {run['total_wall_s']:.0f} s")
    return lines + [""]


def _gap(v: float) -> str:
    """A cost gap [%] for a table: 0 below round-off, thousands separated above 100."""
    if not np.isfinite(v):
        return "nan"
    if abs(v) < 1e-6:
        return "0"
    return f"{v:,.0f}" if abs(v) >= 100 else f"{v:.2g}"


def _markdown(rows: list[dict[str, Any]], entries: Sequence[PolicyEntry],
              suite: dict[str, Any], run: dict[str, Any] | None = None,
              episodes: list[dict[str, Any]] | None = None) -> str:
    tracks = list(dict.fromkeys(r["track"] for r in rows))
    tasks = list(dict.fromkeys(r["task"] for r in rows))
    policies = [e.name for e in entries]
    lines = [f"# ArmHoldingRod leaderboard (suite v{suite['version']}"
             f"{', quick' if suite.get('quick') else ''})", "",
             f"{len(suite['episodes'])} task instances, dt = {suite['env']['dt']:g} s, "
             f"horizon {suite['env']['horizon']:g} s. Return = -J (3.5). Normalized score: "
             "zero policy = 0, nominal iLQR optimum = 1 (per episode, then averaged). "
             "Cost gap: (J - J*) / J*. Under a perturbation the reference stays the nominal "
             "optimum, and a policy is charged only the effort it commanded, so a score "
             "slightly above 1 there is possible.", ""]
    if run:
        lines += _run_lines(run)

    def mean_score(track: str, p: str) -> float:
        vals = [r["normalized_score"] for r in rows if r["track"] == track and
                r["policy"] == p]
        return float(np.mean(vals)) if vals else float("nan")

    def success(track: str, p: str) -> float:
        vals = [r["success_pct"] for r in rows if r["track"] == track and r["policy"] == p]
        return float(np.mean(vals)) if vals else float("nan")

    lines += ["## Summary: mean normalized score over tasks (success %)", "",
              "| policy | " + " | ".join(tracks) + " |", "|---|" + "---:|" * len(tracks)]
    for p in policies:
        lines.append(f"| {p} | " + " | ".join(
            f"{mean_score(t, p):.3f} ({success(t, p):.0f})" for t in tracks) + " |")
    lines.append("")
    if episodes:
        def med(track: str, p: str, key: str) -> float:
            vals = [e[key] for e in episodes if e["track"] == track and e["policy"] == p]
            return float(np.median(vals)) if vals else float("nan")

        lines += ["## Summary over episodes: median normalized score / median cost gap %", "",
                  "The zero policy's cost is 10^3 to 10^5 times the optimum, so a normalized "
                  "score of 0.99 can still be a cost several times the optimal one, and a "
                  "few diverging episodes dominate a mean; medians over the "
                  f"{len(suite['episodes'])} episodes and the cost gap show both.", "",
                  "| policy | " + " | ".join(tracks) + " |", "|---|" + "---:|" * len(tracks)]
        for p in policies:
            lines.append(f"| {p} | " + " | ".join(
                f"{med(t, p, 'normalized_score'):.3f} / {_gap(med(t, p, 'cost_gap_pct'))}"
                for t in tracks) + " |")
        lines.append("")
    for track in tracks:
        lines += [f"## Normalized score, {track}", "",
                  "| policy | " + " | ".join(tasks) + " | mean |",
                  "|---|" + "---:|" * (len(tasks) + 1)]
        for p in policies:
            vals = [next((r["normalized_score"] for r in rows if r["track"] == track and
                          r["policy"] == p and r["task"] == t), np.nan) for t in tasks]
            lines.append(f"| {p} | " + " | ".join(f"{v:.3f}" for v in vals) +
                         f" | {np.nanmean(vals):.3f} |")
        lines.append("")
    lines += ["## Details", "", "| track | policy | task | return (mean ± std) | normalized | "
              "success % | cost gap % | wall s/episode |", "|---|---|---|---:|---:|---:|---:|"
              "---:|"]
    for r in rows:
        lines.append(f"| {r['track']} | {r['policy']} | {r['task']} | {r['return_mean']:.4g} "
                     f"± {r['return_std']:.3g} | {r['normalized_score']:.3f} | "
                     f"{r['success_pct']:.0f} | {r['cost_gap_pct']:.3g} | "
                     f"{r['wall_s_per_episode']:.3f} |")
    lines += ["", "## Policies", ""] + [f"* **{e.name}**: {e.description}" for e in entries]
    return "\n".join(lines) + "\n"


def _csv(rows: list[dict[str, Any]]) -> str:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(rows[0]))
    writer.writeheader()
    writer.writerows(rows)
    return buf.getvalue()


_ILQR_STYLES = {"ilqr-open": dict(color="#1f77b4", lw=4.0, alpha=0.35, ls="-"),
                "ilqr-closed": dict(color="#1f77b4", lw=1.6, alpha=1.0, ls="--"),
                "ilqr-receding": dict(color="#17becf", lw=1.6, alpha=1.0, ls=":")}


def _styles(names: Sequence[str]) -> dict[str, dict[str, Any]]:
    """A fixed line style per policy: iLQR in blues (their nominal paths coincide, so they
    differ by width and dash), BC rows in oranges/reds by demo count, PPO green, others grey
    or tab10 colours."""
    import matplotlib

    out: dict[str, dict[str, Any]] = {}
    bcs = [n for n in names if n.startswith("bc-")]
    reds = matplotlib.colormaps["YlOrRd"]
    others = iter(["#9467bd", "#8c564b", "#e377c2", "#bcbd22", "#7f7f7f", "#d62728"] * 4)
    for n in names:
        if n in _ILQR_STYLES:
            out[n] = dict(_ILQR_STYLES[n])
        elif n == "zero":
            out[n] = dict(color="#555555", lw=1.4, alpha=1.0, ls="-")
        elif n == "random":
            out[n] = dict(color="#aaaaaa", lw=0.8, alpha=0.8, ls="-")
        elif n in bcs:
            frac = 0.45 + 0.5 * (bcs.index(n) / max(1, len(bcs) - 1))
            out[n] = dict(color=reds(frac), lw=1.1, alpha=0.9, ls="-")
        elif n == "ppo":
            out[n] = dict(color="#2ca02c", lw=1.3, alpha=0.9, ls="-")
        else:
            out[n] = dict(color=next(others), lw=1.2, alpha=0.9, ls="-")
    return out


def plot_paths(records: list[dict[str, Any]], suite: dict[str, Any], path: Path,
               names: Sequence[str] | None = None, track: str = "nominal") -> Path:
    """Gripper paths of every policy (but ``random``) on the first instance of each task.

    One panel per task (3 per row), the reachable workspace (radius = arm + rod length) as
    the axis limits, start (circle), target (star) and obstacle (grey disc); one shared legend.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from arm_env.params import ArmParams

    firsts: dict[str, dict[str, Any]] = {}
    for ep in suite["episodes"]:
        firsts.setdefault(ep["task"]["name"], ep)
    params = ArmParams(dt=suite["env"]["dt"], horizon=suite["env"]["horizon"])
    reach = float(sum(params.lengths))
    names = list(names) if names is not None else list(dict.fromkeys(
        r["policy"] for r in records))
    names = [n for n in names if n != "random"]
    styles = _styles(names)
    n = len(firsts)
    cols = min(3, n)
    rows_ = -(-(n + 1) // cols)
    fig, axes = plt.subplots(rows_, cols, figsize=(3.6 * cols, 3.6 * rows_),
                             constrained_layout=True, squeeze=False)
    flat = list(axes.flat)
    handles: dict[str, Any] = {}
    for ax, (name, ep) in zip(flat, firsts.items()):
        task = task_from_dict(ep["task"], params)
        ax.add_patch(plt.Circle((0, 0), reach, fill=False, color="0.8", lw=0.8, ls="--"))
        by_policy = {r["policy"]: r for r in records
                     if r["track"] == track and r["episode"] == ep["id"]}
        start = None
        for p in names:
            r = by_policy.get(p)
            if r is None:
                continue
            (line,) = ax.plot(r["path"][:, 0], r["path"][:, 1], **styles[p],
                              label=f"{p}")
            handles.setdefault(p, line)
            start = r["path"][0]
        if task.obstacle is not None:
            cx, cy, rad = task.obstacle
            handles.setdefault("obstacle", ax.add_patch(
                plt.Circle((cx, cy), rad, color="grey", alpha=0.45, label="obstacle")))
        if start is not None:
            handles.setdefault("start", ax.plot(*start, "ko", ms=5, mfc="white",
                                                label="start")[0])
        handles.setdefault("target", ax.plot(*task.target_point, "k*", ms=12,
                                             label="target")[0])
        ax.set_title(f"{name} ({ep['id']})", fontsize=10)
        ax.set_xlim(-reach - 0.2, reach + 0.2)
        ax.set_ylim(-reach - 0.2, reach + 0.2)
        ax.set_aspect("equal")
        ax.tick_params(labelsize=8)
        ax.grid(alpha=0.3)
    for ax in flat[n:]:
        ax.axis("off")
    legend_ax = flat[n] if n < len(flat) else flat[-1]
    legend_ax.legend(list(handles.values()), list(handles), loc="center", fontsize=9,
                     frameon=False, title=f"gripper paths, {track} track\n(nominal iLQR "
                     "rows coincide)")
    try:
        return save_figure(fig, path, dpi=100)
    finally:
        plt.close(fig)


def plot_scores(rows: list[dict[str, Any]], entries: Sequence[PolicyEntry], path: Path,
                floor: float = -1.0) -> Path:
    """Bar chart of normalized scores: one panel per track, per policy one bar per task.

    Bars below ``floor`` are cut there, hatched and labelled with their value; the black
    diamond is the mean over tasks (also cut at ``floor``).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tracks = list(dict.fromkeys(r["track"] for r in rows))
    tasks = list(dict.fromkeys(r["task"] for r in rows))
    names = [e.name for e in entries]
    colors = matplotlib.colormaps["tab10"]
    score = {(r["track"], r["policy"], r["task"]): r["normalized_score"] for r in rows}
    fig, axes = plt.subplots(len(tracks), 1, figsize=(max(7.0, 1.05 * len(names) + 2.5),
                                                      2.9 * len(tracks)),
                             constrained_layout=True, squeeze=False, sharex=True)
    width = 0.8 / len(tasks)
    x = np.arange(len(names))
    for ax, track in zip(axes[:, 0], tracks):
        for j, task in enumerate(tasks):
            vals = np.array([score.get((track, p, task), np.nan) for p in names])
            pos = x + (j - (len(tasks) - 1) / 2) * width
            cut = vals < floor
            ax.bar(pos, np.where(cut, floor, vals), width, color=colors(j), label=task,
                   hatch=None)
            if cut.any():
                ax.bar(pos[cut], np.full(cut.sum(), floor), width, color=colors(j),
                       hatch="////", edgecolor="white", lw=0)
                for xp, v in zip(pos[cut], vals[cut]):
                    ax.text(xp, floor + 0.04, f"{v:.3g}", rotation=90, ha="center",
                            va="bottom", fontsize=7, color="black",
                            bbox=dict(boxstyle="round,pad=0.1", fc="white", ec="none",
                                      alpha=0.8))
        means = np.array([np.nanmean([score.get((track, p, t), np.nan) for t in tasks])
                          for p in names])
        ax.plot(x, np.maximum(means, floor), "kD", ms=5, label="mean over tasks")
        ax.axhline(1.0, color="k", lw=0.8, ls="--")
        ax.axhline(0.0, color="k", lw=0.6)
        ax.set_ylim(floor - 0.08, 1.2)
        ax.set_ylabel("normalized score")
        ax.set_title(f"{track} (zero policy = 0, nominal iLQR optimum = 1; bars cut at "
                     f"{floor:g}, hatched, value printed)", fontsize=9)
        ax.grid(axis="y", alpha=0.3)
    axes[0, 0].legend(fontsize=7, ncol=len(tasks) + 1, loc="lower center",
                      bbox_to_anchor=(0.5, 1.12), frameon=False)
    axes[-1, 0].set_xticks(x, names, rotation=20)
    try:
        return save_figure(fig, path, dpi=100)
    finally:
        plt.close(fig)


def plot_ppo_curves(work: Path, tasks: Sequence[str], path: Path) -> Path | None:
    """PPO training curves of the per-task models under ``work/ppo`` (``None`` if none)."""
    curves = {t: json.loads((work / "ppo" / t / "curve.json").read_text()) for t in tasks
              if (work / "ppo" / t / "curve.json").exists()}
    if not curves:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(curves)
    cols = min(3, n)
    rows_ = -(-n // cols)
    fig, axes = plt.subplots(rows_, cols, figsize=(3.8 * cols, 3.0 * rows_),
                             constrained_layout=True, squeeze=False)
    for ax, (task, c) in zip(axes.flat, curves.items()):
        if c["train_return"]:
            ax.plot(c["train_timesteps"], c["train_return"], ".", ms=1.5, alpha=0.25,
                    color="C0", label="training episodes")
            k = max(1, len(c["train_return"]) // 30)
            smooth = np.convolve(c["train_return"], np.ones(k) / k, mode="valid")
            ax.plot(c["train_timesteps"][k - 1:], smooth, "-", lw=1.2, color="C0",
                    label=f"training, running mean of {k}")
        if c["eval_return"]:
            ax.plot(c["eval_timesteps"], c["eval_return"], "o-", ms=3, color="C1",
                    label="evaluation mean")
        ax.set_yscale("symlog", linthresh=10.0)
        ax.set_title(task, fontsize=10)
        ax.set_xlabel("timesteps", fontsize=8)
        ax.set_ylabel("return = -J", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    axes[0, 0].legend(fontsize=7, loc="lower right")
    metas = [work / "ppo" / t / "meta.json" for t in curves]
    dts = {json.loads(m.read_text()).get("control_dt") for m in metas if m.exists()}
    dt_txt = ", ".join(f"{d:g}" for d in sorted(d for d in dts if d)) or "?"
    fig.suptitle(f"PPO training curves (random task instances, control dt = {dt_txt} s)",
                 fontsize=10)
    try:
        return save_figure(fig, path, dpi=100)
    finally:
        plt.close(fig)


def write_reports(records: list[dict[str, Any]], refs: dict[str, Any],
                  entries: Sequence[PolicyEntry], suite: dict[str, Any],
                  out: str | Path, run: dict[str, Any] | None = None) -> dict[str, Path]:
    """Write the Markdown, CSV and JSON tables and the figures to ``out`` as one set.

    Every file is rendered into a fresh hidden folder in ``out`` first; only when all are
    complete are they moved onto their names (one ``os.replace`` each) and a PPO-curve figure
    of an earlier run that this run does not draw is removed. A failure while rendering leaves
    the previous reports as they were (the hidden folder is removed). ``out`` may hold other
    files (``results/``): only :data:`REPORT_FILES` are touched.

    ``run`` (command, date, budgets, wall times) goes into the Markdown and the JSON.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise NotADirectoryError(f"output folder {out} exists and is not a folder")
    out.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=".leaderboard.new-", dir=out))
    try:
        rows = summarize(records)
        paths = {
            "md": write_text(stage / "leaderboard.md", _markdown(rows, entries, suite, run,
                                                                   records)),
            "csv": write_text(stage / "leaderboard.csv", _csv(rows)),
            "json": write_json(stage / "leaderboard.json", {
                "suite_version": suite["version"], "quick": bool(suite.get("quick")),
                "env": suite["env"], "run": run or {}, "references": refs, "rows": rows,
                "episodes": [{k: v for k, v in r.items() if k != "path"} for r in records],
                "policies": {e.name: e.description for e in entries}}),
            "paths_png": plot_paths(records, suite, stage / "leaderboard_paths.png",
                                    [e.name for e in entries]),
            "scores_png": plot_scores(rows, entries, stage / "leaderboard_scores.png"),
        }
        if run and run.get("work") and "ppo" in run.get("training", {}):
            curves = plot_ppo_curves(Path(run["work"]), list(run["training"]["ppo"]["tasks"]),
                                     stage / "leaderboard_ppo_curves.png")
            if curves is not None:
                paths["ppo_curves_png"] = curves
        for key, staged in paths.items():
            os.replace(staged, out / staged.name)
            paths[key] = out / staged.name
        written = {p.name for p in paths.values()}
        for name in REPORT_FILES:
            if name not in written and (out / name).is_file():
                (out / name).unlink()
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    return paths


# ---------------------------------------------------------------------- training rows
def train_rows(suite: dict[str, Any], work: Path, bc_demos: Sequence[int], ppo: bool,
               quick: bool, seed: int = 0, progress: bool = True,
               ppo_timesteps: int | None = None, ppo_config: str | Path | None = None,
               info: dict[str, Any] | None = None) -> list[PolicyEntry]:
    """Generate demonstrations, train BC (per demo count) and PPO per task of the suite.

    Models land under ``work`` (``bc/<task>-N<n>.pt``, ``ppo/<task>/``); the Minari datasets
    under ``work/minari`` unless ``$MINARI_DATASETS_PATH`` is set. Existing models are reused
    (an existing PPO model only if it was trained with the requested number of timesteps).
    ``ppo_timesteps`` overrides ``n_timesteps`` of ``ppo_config`` (default ``train/ppo.yaml``)
    for every task. ``info`` (if given) receives the budgets and wall times of each stage.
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
            for n in bc_demos:
                out = work / "bc" / f"{task}-N{n}.pt"
                t0 = time.perf_counter()
                reused = out.exists()
                if not reused:
                    cfg_cls = bc_mod.BCConfig.quick if quick else bc_mod.BCConfig
                    bc_mod.train(cfg_cls(datasets=[dataset_id], out=str(out), max_episodes=n,
                                         seed=seed, progress=progress))
                try:
                    hist = bc_mod.BCPolicy.load(out).meta.get("history", [])
                except ValueError as exc:
                    raise ValueError(f"{exc}; delete {out} to have the leaderboard retrain "
                                     f"it") from None
                vals = [h["val_loss"] for h in hist if np.isfinite(h["val_loss"])]
                bc_info[f"{task}-N{n}"] = {"reused": reused,
                                           "wall_s": time.perf_counter() - t0,
                                           "best_val_loss": min(vals) if vals else None}
        for n in bc_demos:
            entries.append(entry_from_spec(f"bc-{n}", {t: str(work / "bc" / f"{t}-N{n}.pt")
                                                       for t in tasks}))
            entries[-1].description = (f"behaviour cloning from {n} iLQR demos per task "
                                       f"(80/20 episode split for validation)")
    if ppo:
        ppo_info: dict[str, Any] = {}
        info["ppo"] = {"config": str(ppo_config), "timesteps_override": ppo_timesteps,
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
    parser.add_argument("--suite", default=str(SUITE_PATH), help="evaluation suite JSON")
    parser.add_argument("--out", default="results", help="output folder")
    parser.add_argument("--work", default=None,
                        help="folder for trained models (default OUT/models), records.npz "
                             "and, unless $MINARI_DATASETS_PATH is set, the demonstration "
                             "datasets. Models found there are reused: the PPO rows' SB3 "
                             "models run code when loaded, so use a WORK only you write to")
    parser.add_argument("--policy", action="append", default=[], metavar="NAME=SPEC",
                        help="extra row: a BC model (.pt; runs no code), an SB3 model "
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
                        help="write a new suite to --suite (refuses to overwrite) and exit")
    parser.add_argument("--redraw", action="store_true",
                        help="rewrite the reports from WORK/records.npz of an earlier run "
                             "and exit (loads no model)")
    parser.add_argument("--no-progress", action="store_true")
    parser.set_defaults(func=run_from_args)
    return parser


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register the ``leaderboard`` subcommand."""
    parser = subparsers.add_parser("leaderboard", help="evaluate policies on the frozen suite",
                                   description=__doc__.split("\n\n")[0])
    return add_arguments(parser)


def _pairs(values: Sequence[str], flag: str) -> list[tuple[str, str]]:
    """``NAME=VALUE`` arguments of ``flag`` as pairs (one-line errors for malformed ones)."""
    out = []
    for spec in values:
        name, sep, value = spec.partition("=")
        if not sep or not name.strip() or not value:
            raise ValueError(f"{flag} needs NAME={'SPEC' if flag == '--policy' else 'PATH'}, "
                             f"got {spec!r}")
        out.append((name.strip(), value))
    return out


def _extra_entries(args: argparse.Namespace, taken: Sequence[str]) -> list[PolicyEntry]:
    """The ``--policy`` rows (with their ``--vecnormalize``), checked before any training."""
    policies = _pairs(args.policy, "--policy")
    stats = dict(_pairs(args.vecnormalize, "--vecnormalize"))
    names = [n for n, _ in policies]
    for name in stats:
        if name not in names:
            raise ValueError(f"--vecnormalize {name}=...: no --policy {name}=... row")
    seen = set(taken)
    for name in names:
        if name in seen:
            raise ValueError(f"--policy {name}=...: the row name {name!r} is taken")
        seen.add(name)
    return [entry_from_spec(name, spec, stats.get(name)) for name, spec in policies]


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
        path = Path(args.suite)
        if path.exists():
            raise FileExistsError(f"{path} exists; a new suite needs a new version file")
        write_json(path, generate_suite())
        print(f"wrote {path}")
        return 0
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
        "git_commit": _git_commit(), "cpus": os.cpu_count(), "suite": str(args.suite),
        "tracks": list(args.tracks), "training": {}}
    if train:
        t0 = time.perf_counter()
        entries += train_rows(suite, work, bc_demos, not args.no_ppo, args.quick,
                              args.seed, progress, ppo_timesteps=args.ppo_timesteps,
                              ppo_config=args.ppo_config, info=run_info["training"])
        run_info["training"]["wall_s"] = time.perf_counter() - t0
    entries += extra
    t0 = time.perf_counter()
    records, refs = evaluate(entries, suite, args.tracks, progress)
    run_info["evaluation_wall_s"] = time.perf_counter() - t0
    run_info["total_wall_s"] = time.perf_counter() - t_run
    run_info["work"] = str(work)
    _save_records(work / RECORDS_FILE, records, refs, entries, suite, run_info)
    paths = write_reports(records, refs, entries, suite, out, run_info)
    print(f"evaluated {len(entries)} policies x {len(suite['episodes'])} episodes x "
          f"{len(args.tracks)} tracks in {run_info['evaluation_wall_s']:.1f} s (total "
          f"{run_info['total_wall_s']:.1f} s); wrote "
          + ", ".join(str(p) for p in paths.values()))
    return 0


def _plain(obj: Any) -> Any:
    """JSON for numpy scalars and arrays and paths (records, references, run info)."""
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serializable: {type(obj).__name__}")


def _save_records(path: Path, records: list[dict[str, Any]], refs: dict[str, Any],
                  entries: Sequence[PolicyEntry], suite: dict[str, Any],
                  run: dict[str, Any]) -> Path:
    """Save everything :func:`write_reports` needs (paths included) to ``path`` (``.npz``).

    No pickle: a JSON text array ``meta`` (records without their paths, references, rows,
    suite, run) and two float/int arrays, ``paths`` (all gripper paths stacked, (P, 2)) and
    ``offsets`` (record ``i`` is ``paths[offsets[i]:offsets[i + 1]]``); written atomically.
    """
    rows = [{"name": e.name, "observation": e.observation, "control_dt": e.control_dt,
             "description": e.description} for e in entries]
    tracks = [np.asarray(r["path"], dtype=np.float64).reshape(-1, 2) for r in records]
    offsets = np.cumsum([0] + [len(t) for t in tracks]).astype(np.int64)
    meta = {"format": RECORDS_FORMAT,
            "records": [{k: v for k, v in r.items() if k != "path"} for r in records],
            "refs": refs, "entries": rows, "suite": suite, "run": run}
    text = np.array(json.dumps(meta, default=_plain))
    stacked = np.concatenate(tracks) if tracks else np.zeros((0, 2))

    def writer(tmp: Path) -> None:
        with open(tmp, "wb") as f:
            np.savez_compressed(f, meta=text, paths=stacked, offsets=offsets)

    return atomic_write(path, writer)


def load_records(path: str | Path) -> dict[str, Any]:
    """Read a records file of :func:`_save_records` (``allow_pickle=False``: never runs code).

    Raises:
        FileNotFoundError: no such file (the message says when a ``records.pkl`` of an older
            version lies beside it; it is never loaded, since a pickle can run code).
        ValueError: not a records file of this format.
    """
    path = Path(path)
    if not path.is_file():
        legacy = path.with_name("records.pkl")
        hint = (f"; {legacy} is a pickle written by an older version and is not loaded (loading "
                f"a pickle can run code): rerun the leaderboard to write {path.name}"
                if legacy.exists() else "; a leaderboard run writes it to its --work folder")
        raise FileNotFoundError(f"leaderboard records {path} not found{hint}")

    def bad(why: str) -> ValueError:
        return ValueError(f"not a leaderboard records file: {path} ({why})")

    try:
        with np.load(path, allow_pickle=False) as z:
            if not {"meta", "paths", "offsets"} <= set(z.files):
                raise bad("missing arrays meta, paths or offsets")
            text, stacked, offsets = z["meta"], z["paths"], z["offsets"]
    except (ValueError, OSError, EOFError, zipfile.BadZipFile) as exc:
        if isinstance(exc, ValueError) and str(exc).startswith("not a leaderboard"):
            raise
        raise bad(str(exc).splitlines()[0] if str(exc) else type(exc).__name__) from None
    if text.shape != () or text.dtype.kind != "U":
        raise bad("meta is not one text")
    try:
        meta = json.loads(str(text[()]))
    except ValueError:
        raise bad("meta is not JSON") from None
    if not isinstance(meta, dict) or meta.get("format") != RECORDS_FORMAT:
        raise bad(f"format {meta.get('format') if isinstance(meta, dict) else None!r}, this "
                  f"version reads {RECORDS_FORMAT!r}")
    records = meta.get("records")
    if not isinstance(records, list) or not all(isinstance(r, dict) for r in records):
        raise bad("records is not a list of objects")
    if stacked.ndim != 2 or stacked.shape[1] != 2 or stacked.dtype.kind != "f" \
            or offsets.shape != (len(records) + 1,) or offsets.dtype.kind != "i" \
            or offsets[0] != 0 or offsets[-1] != len(stacked) or np.any(np.diff(offsets) < 0):
        raise bad("paths and offsets do not fit the records")
    need = {"track", "policy", "task", "episode", "return", "normalized_score",
            "cost_gap_pct", "success", "wall_s"}
    for i, r in enumerate(records):
        if not need <= set(r):
            raise bad(f"record {i} lacks {sorted(need - set(r))}")
        r["path"] = stacked[offsets[i]:offsets[i + 1]]
    for key, kind in (("refs", dict), ("entries", list), ("suite", dict), ("run", dict)):
        if not isinstance(meta.get(key), kind):
            raise bad(f"{key} is not a JSON {kind.__name__}")
    if not all(isinstance(e, dict) and {"name", "observation", "control_dt", "description"}
               <= set(e) for e in meta["entries"]):
        raise bad("entries lack name, observation, control_dt or description")
    if not {"version", "env", "episodes"} <= set(meta["suite"]):
        raise bad("suite lacks version, env or episodes")
    return meta


def redraw(work: str | Path, out: str | Path) -> dict[str, Path]:
    """Rewrite the reports of ``out`` from ``work/records.npz`` (no training, no evaluation,
    no model loaded)."""
    payload = load_records(Path(work) / RECORDS_FILE)
    entries = [PolicyEntry(e["name"], lambda env: None, e["observation"], e["control_dt"],
                           e["description"]) for e in payload["entries"]]
    return write_reports(payload["records"], payload["refs"], entries, payload["suite"], out,
                         payload["run"])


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
