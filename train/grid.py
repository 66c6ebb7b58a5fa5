"""``arm-rod grid``: RL baselines as a grid of independent jobs (algorithms x env ids x seeds),
on Ray or serially.

    arm-rod grid --algos ppo --env-ids ArmRod-ReachPoint-v0 --seeds 0,1,2 --timesteps 1000000
    arm-rod grid --quick --backend serial          # a tiny grid in seconds
    arm-rod grid --report-only                     # regenerate results/rl_grid.md / .png

Each job trains one learner (SB3 PPO, SAC, TD3 or sb3-contrib TQC) on one RL-ready id with
one seed, from the id's entry of ``train/hyperparams/<algo>.yml`` (rl-zoo3's own format, read
by :mod:`arm_env.train.zoo`; ``--timesteps`` overrides ``n_timesteps``). Every
``--eval-every`` steps (and at 0 and at the end) the deterministic policy is evaluated on
fixed instances (``reset(seed=EVAL_SEED0 + i)``, ``i < --eval-episodes``): the median over
instances of ``J / J*`` (``J = -return``, ``J*`` the expert's optimum of the instance at the
id's ``dt = 1e-2``, solved once in the driver and cached in ``<out>/expert/<env_id>.json``, as
``benchmarks/rl_defaults.py`` does) and the success rate (``info["is_success"]`` at the last
step). The evaluation uses no randomness and a separate environment, so it does not change
training.

A job's folder ``<out>/runs/<env_id>/<algo>/s<seed>/`` holds ``model.zip``,
``vecnormalize.pkl`` (if the hyperparameters normalize), ``meta.json`` (what
:class:`arm_env.train.ppo.SB3Policy` reads to score it: dt, observation, action bound),
``curve.json`` (the evaluation points, steps/s, wall time), ``job.json`` (the job's
settings) and, for SAC, TD3 and TQC, ``replay_buffer.npz`` (the replay buffer as plain arrays,
git-ignored, what ``--extend`` needs to continue them); while it runs,
``s<seed>.partial.json`` beside it holds the points so far (removed when the job finishes;
never read by the report). The folder is written into a hidden folder
and renamed into place when complete (:func:`arm_env.atomic.atomic_dir`), so a job is
finished exactly when its folder exists with ``job.json``; a rerun skips finished jobs, and a
grid can be completed over several sessions.

Results do not depend on the backend or the number of workers: a job's outcome depends only
on its settings and seed (SB3 seeds its model, the environments and the global generators from
it; torch uses one thread in every job). ``--backend ray`` (the default) starts a local Ray
instance with ``--workers`` CPUs (or joins ``--address``), one CPU per job;
``--backend serial`` runs the jobs one after the other in this process, without Ray.

The driver regenerates the report ``<out>.md`` and the figure ``<out>.png`` (median and 95 %
interval over seeds of the median ``J / J*`` and of the success rate, against timesteps, per
algorithm and id) after every finished job.

Loading: ``model.zip`` and ``vecnormalize.pkl`` are SB3's own formats, pickles that run code
when loaded; the report reads only the JSON files.
"""

from __future__ import annotations

import argparse
import copy
import hashlib
import json
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from arm_env.train.common import int_arg, limit_threads, script_main, write_json
from arm_env.train.zoo import (
    ALGOS,
    HYPERPARAMS_DIR,
    algorithm,
    load_hyperparams,
    observation_wrapper_names,
    wrap_for_evaluation,
)

EVAL_SEED0 = 1_000_000  # eval instance i: reset(seed=EVAL_SEED0 + i), as rl_defaults.py
DEFAULT_OUT = "results/rl_grid"
QUICK_OUT = "results/quick/rl_grid"
QUICK_OVERRIDES: dict[str, dict[str, Any]] = {
    "ppo": {"n_envs": 2, "n_steps": 64, "batch_size": 64, "n_epochs": 2,
            "policy_kwargs": {"log_std_init": -1.0, "net_arch": {"pi": [32], "vf": [32]}}},
    "sac": {"learning_starts": 64, "batch_size": 32, "train_freq": 8, "gradient_steps": 1,
            "policy_kwargs": {"log_std_init": -3.0, "net_arch": [32]}},
    "td3": {"learning_starts": 64, "batch_size": 32, "train_freq": 8, "gradient_steps": 1,
            "policy_kwargs": {"net_arch": [32]}},
    "tqc": {"learning_starts": 64, "batch_size": 32, "train_freq": 8, "gradient_steps": 1,
            "policy_kwargs": {"log_std_init": -3.0, "net_arch": [32], "n_critics": 2,
                              "n_quantiles": 5}, "top_quantiles_to_drop_per_net": 1},
}
"""``--quick``: tiny networks and rollouts, so that a job takes a second or two."""


@dataclass(frozen=True)
class Job:
    """One learner on one id with one seed."""

    algo: str
    env_id: str
    seed: int
    timesteps: int
    eval_every: int
    eval_episodes: int
    hyperparams: dict[str, Any] = field(hash=False, compare=False)
    quick: bool = False

    @property
    def rel_dir(self) -> str:
        """The job's folder under ``<out>/runs``."""
        return f"{self.env_id}/{self.algo}/s{self.seed}"

    @property
    def key(self) -> str:
        """A digest of every setting that changes the job's outcome."""
        text = json.dumps(canonical(asdict(self)), sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    @property
    def base_key(self) -> str:
        """A digest of every setting but the budget (:func:`base_key`)."""
        return base_key(asdict(self))


EXTENDABLE = ("ppo", "sac", "td3", "tqc")
"""Algorithms whose finished job can be continued to a larger budget (``--extend``): PPO keeps
nothing between updates but the model and the normalization statistics; the off-policy
learners (:data:`OFF_POLICY`) also need their replay buffer, which the job folder keeps as
arrays (:mod:`arm_env.train.replay_store`, git-ignored)."""
OFF_POLICY = ("sac", "td3", "tqc")
SEGMENT_SEED_STRIDE = 100_003
"""Segment ``k`` of an extended job seeds its training environments ``seed + k * stride``."""


def canonical(record: dict[str, Any]) -> dict[str, Any]:
    """A job's settings with ``policy_kwargs["use_sde"]`` dropped where it repeats the
    top-level ``use_sde``: SB3's off-policy algorithms write it into the ``policy_kwargs``
    mapping they are given, so the job files written before :func:`~arm_env.train.zoo.
    build_model` passed a copy hold it there, and they are the same settings."""
    hp = record.get("hyperparams")
    pk = hp.get("policy_kwargs") if isinstance(hp, dict) else None
    if isinstance(pk, dict) and "use_sde" in pk and pk["use_sde"] == hp.get("use_sde", False):
        pk = {k: v for k, v in pk.items() if k != "use_sde"}
        record = {**record, "hyperparams": {**hp, "policy_kwargs": pk}}
    return record


def base_key(record: dict[str, Any]) -> str:
    """Digest of a job's settings without its budget (``timesteps`` and the hyperparameters'
    ``n_timesteps``): equal for a job and the same job with a larger budget."""
    record = canonical(record)
    settings = {k: v for k, v in record.items()
                if k not in ("timesteps", "key", "base_key", "segments")}
    settings["hyperparams"] = {k: v for k, v in (settings.get("hyperparams") or {}).items()
                               if k != "n_timesteps"}
    text = json.dumps(settings, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


# ---------------------------------------------------------------------- evaluation
def eval_seeds(n: int) -> list[int]:
    """Seeds of the fixed evaluation instances."""
    return [EVAL_SEED0 + i for i in range(n)]


def run_episode(env: Any, seed: int, act: Any) -> tuple[float, bool]:
    """Return and final ``is_success`` of one episode of ``env`` on instance ``seed``;
    bounded by the id's ``max_episode_steps`` (``TimeLimit``)."""
    obs, _ = env.reset(seed=seed)
    ret, done, info = 0.0, False, {}
    while not done:
        obs, r, terminated, truncated, info = env.step(act(obs))
        ret += float(r)
        done = terminated or truncated
    return ret, bool(info.get("is_success", False))


def instance_key(seed: int, env: Any) -> str:
    """Cache key of the instance an environment drew at ``reset(seed=seed)``: the seed and a
    digest of the task and ``dt`` (so a changed distribution or step never reads a stale
    ``J*``)."""
    import hashlib

    task = env.unwrapped.task.to_dict()
    blob = json.dumps({"task": task, "dt": env.unwrapped.params.dt}, sort_keys=True)
    return f"{int(seed)}:{hashlib.sha256(blob.encode()).hexdigest()[:16]}"


def expert_costs(env_id: str, seeds: Sequence[int], cache_path: Path,
                 env_kwargs: dict[str, Any] | None = None) -> list[float]:
    """``J*`` of each instance (the expert's optimum at the id's ``dt``), cached in a JSON
    file (:func:`instance_key` -> J*; only missing instances are solved; keys of another
    form, from earlier versions, are dropped)."""
    import gymnasium as gym

    from arm_env.atomic import write_text
    from arm_env.baselines.expert import solve_expert

    cache_path = Path(cache_path)
    cache: dict[str, float] = {}
    if cache_path.is_file():
        cache = json.loads(cache_path.read_text(encoding="utf-8"))
        if not isinstance(cache, dict):
            raise ValueError(f"{cache_path} is not an instance -> J* mapping")
    stale = [k for k in cache if ":" not in k]
    for k in stale:
        del cache[k]
    env = gym.make(env_id, **(env_kwargs or {}))
    keys, solved, t0 = [], 0, time.perf_counter()
    for s in seeds:
        env.reset(seed=int(s))
        key = instance_key(s, env)
        if key not in cache:
            cache[key] = float(solve_expert(env.unwrapped.task, env.unwrapped.params).cost)
            solved += 1
        keys.append(key)
    env.close()
    if solved:
        print(f"expert J* of {solved} instances of {env_id}: "
              f"{time.perf_counter() - t0:.1f} s", flush=True)
    if solved or stale:
        write_text(cache_path, json.dumps(cache, indent=1, sort_keys=True) + "\n")
    return [float(cache[k]) for k in keys]


def deterministic_actor(model: Any, norm: Any = None) -> Any:
    """``obs -> action`` of ``model`` in the id's ``[-1, 1]`` action space, deterministic,
    the observation normalized by the ``VecNormalize`` ``norm`` (read, not updated) if given:
    how the grid evaluates a job's model."""

    def act(obs: np.ndarray) -> np.ndarray:
        o = norm.normalize_obs(obs) if norm is not None else obs
        return model.predict(np.asarray(o, dtype=np.float32), deterministic=True)[0]

    return act


def evaluate(model: Any, venv: Any, env: Any, seeds: Sequence[int],
             j_star: Sequence[float]) -> dict[str, Any]:
    """Deterministic episodes of ``model`` on the instances ``seeds``: per-instance
    ``J / J*``, their median, the success rate and the median return. Observations are
    normalized with the training ``VecNormalize`` statistics (read, not updated)."""
    from stable_baselines3.common.vec_env import VecNormalize

    act = deterministic_actor(model, venv if isinstance(venv, VecNormalize) else None)
    runs = [run_episode(env, s, act) for s in seeds]
    returns = np.array([r for r, _ in runs])
    ratios = -returns / np.asarray(j_star, dtype=np.float64)
    return {"median_j_ratio": float(np.median(ratios)),
            "success_rate": float(np.mean([ok for _, ok in runs])),
            "median_return": float(np.median(returns)),
            "j_ratios": [float(x) for x in ratios]}


# ---------------------------------------------------------------------- one job
def run_job(job: Job, j_star: list[float], out: str, extend: bool = False
            ) -> dict[str, Any]:
    """Train ``job``, evaluate it along the way, write its folder under ``out`` atomically.

    ``extend``: continue the job's finished folder (the same settings with a smaller budget,
    :func:`job_status` ``"extend"``) to ``job.timesteps`` instead of starting afresh: the
    model and normalization statistics are loaded from it, the training environments are
    reseeded for the new segment (``seed + k * SEGMENT_SEED_STRIDE`` for segment ``k``) and
    the points so far are kept; ``segments`` in ``curve.json`` and ``job.json`` records
    where each segment started. The folder is replaced whole when the segment is done.

    Returns the job's summary (``curve.json`` without the points)."""
    limit_threads(1)
    import gymnasium as gym
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.logger import Logger

    import arm_env  # noqa: F401
    from arm_env.atomic import atomic_dir, atomic_write
    from arm_env.registration import RL_ACTION_BOUNDS, RL_DT, rl_id_kwargs
    from arm_env.train.ppo import META_FORMAT
    from arm_env.train.replay_store import REPLAY_FILE, save_replay_buffer
    from arm_env.train.zoo import build_model

    hp = dict(job.hyperparams)
    folder = Path(out) / "runs" / job.rel_dir
    partial = folder.with_name(f"{folder.name}.partial.json")
    points: list[dict[str, Any]] = []
    clock = {"train": 0.0, "eval": 0.0, "mark": time.perf_counter()}
    segments = [{"start": 0, "env_seed": job.seed}]
    if extend:
        model, venv, before = _resume(job, folder)
        points = before["points"]
        clock["train"] = float(before["train_wall_s"])
        clock["eval"] = float(before["eval_wall_s"])
        segments = list(before.get("segments") or [{"start": 0, "env_seed": job.seed}])
        segments.append({"start": int(model.num_timesteps),
                         "env_seed": job.seed + len(segments) * SEGMENT_SEED_STRIDE})
        model.set_random_seed(segments[-1]["env_seed"])
    else:
        model, venv = build_model(job.algo, job.env_id, hp, job.seed)
    model.set_logger(Logger(folder=None, output_formats=[]))  # no SB3-<date> folders
    eval_env = wrap_for_evaluation(gym.make(job.env_id, **(hp.get("env_kwargs") or {})), hp)
    seeds = eval_seeds(job.eval_episodes)

    def point(step: int) -> None:
        now = time.perf_counter()
        clock["train"] += now - clock["mark"]
        p = {"timesteps": int(step), "train_wall_s": round(clock["train"], 3),
             **evaluate(model, venv, eval_env, seeds, j_star)}
        points.append(p)
        write_json(partial, {"algo": job.algo, "env_id": job.env_id, "seed": job.seed,
                             "budget": job.timesteps, "points": points})
        clock["eval"] += time.perf_counter() - now
        clock["mark"] = time.perf_counter()

    class Every(BaseCallback):
        """Evaluates at the first step at or past each multiple of ``eval_every``."""

        next_at = (int(model.num_timesteps) // job.eval_every + 1) * job.eval_every

        def _on_step(self) -> bool:
            if self.num_timesteps >= self.next_at:
                point(self.num_timesteps)
                while self.next_at <= self.num_timesteps:
                    self.next_at += job.eval_every
            return True

    t_start = time.perf_counter() - (float(before["wall_s"]) if extend else 0.0)
    if not extend:
        point(0)
    clock["mark"] = time.perf_counter()
    model.learn(total_timesteps=job.timesteps - int(model.num_timesteps), callback=Every(),
                reset_num_timesteps=not extend)
    if points[-1]["timesteps"] == model.num_timesteps and len(points) > 1:
        points.pop()  # taken inside the last rollout, before its update: the saved model's
    point(model.num_timesteps)  # the final point is the saved model's
    train_s = clock["train"]
    task = eval_env.unwrapped.task.name
    env_kwargs = {**rl_id_kwargs(job.env_id), **(hp.get("env_kwargs") or {})}
    bound = float(env_kwargs.get("action_bound", RL_ACTION_BOUNDS[task]))
    from arm_env.train.zoo import normalize_kwargs

    normalized = normalize_kwargs(hp.get("normalize", False)) is not None
    summary = {
        "algo": job.algo, "env_id": job.env_id, "task": task, "seed": job.seed,
        "timesteps": int(model.num_timesteps), "budget": job.timesteps,
        "train_wall_s": round(train_s, 2), "eval_wall_s": round(clock["eval"], 2),
        "wall_s": round(time.perf_counter() - t_start, 2),
        "steps_per_s": round(model.num_timesteps / max(train_s, 1e-9), 1),
        "final": {k: v for k, v in points[-1].items() if k != "j_ratios"},
        "best_median_j_ratio": min(p["median_j_ratio"] for p in points),
        "best_success_rate": max(p["success_rate"] for p in points),
        "eval_seeds": seeds, "j_star": j_star, "key": job.key, "quick": job.quick,
        "eval_every": job.eval_every, "machine": _machine(), "segments": segments,
    }
    with atomic_dir(folder) as tmp:
        atomic_write(tmp / "model.zip", lambda p: model.save(p))
        if job.algo in OFF_POLICY:
            save_replay_buffer(model.replay_buffer, tmp / REPLAY_FILE)
        if normalized:
            atomic_write(tmp / "vecnormalize.pkl", lambda p: venv.save(p))
        write_json(tmp / "meta.json", {
            "format": META_FORMAT, "algo": type(model).__name__, "env_id": job.env_id,
            "task": task, "env_kwargs": env_kwargs, "observation": env_kwargs["observation"],
            "control_dt": float(env_kwargs.get("dt", RL_DT)), "action_low": -bound,
            "action_high": bound, "action_rescaled": True, "normalize": normalized,
            "timesteps": int(model.num_timesteps), "seed": job.seed,
            "observation_wrappers": observation_wrapper_names(hp.get("env_wrapper")),
            "trained_by": "arm-rod grid"})
        write_json(tmp / "curve.json", {**summary, "points": points})
        write_json(tmp / "job.json", {**asdict(job), "key": job.key,
                                      "base_key": job.base_key, "segments": segments})
    partial.unlink(missing_ok=True)
    venv.close()
    eval_env.close()
    return summary


def _resume(job: Job, folder: Path) -> tuple[Any, Any, dict[str, Any]]:
    """The model, training ``VecEnv`` and curve of the finished job in ``folder``, to be
    continued (files this grid wrote; ``model.zip`` and ``vecnormalize.pkl`` are SB3's
    formats). The training environments are :func:`~arm_env.train.zoo.build_venv`'s, seeded
    for the new segment, with the job's normalization statistics; an off-policy model gets
    its replay buffer back (``replay_buffer.npz``, plain arrays)."""
    from arm_env.train.replay_store import REPLAY_FILE, load_replay_buffer
    from arm_env.train.zoo import algorithm, build_venv

    before = json.loads((folder / "curve.json").read_text(encoding="utf-8"))
    k = len(before.get("segments") or [None])
    venv = build_venv(job.env_id, job.hyperparams, job.seed + k * SEGMENT_SEED_STRIDE,
                      folder / "vecnormalize.pkl")
    model = algorithm(job.algo).load(folder / "model.zip", env=venv, device="cpu")
    if job.algo in OFF_POLICY:
        load_replay_buffer(model.replay_buffer, folder / REPLAY_FILE)
    return model, venv, before


def _machine() -> str:
    """CPU model and count, Python and the learners' versions, for the report."""
    import importlib.metadata as md
    import os
    import platform

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            cpu = next((ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name")),
                       cpu)
    except OSError:
        pass
    versions = []
    for pkg in ("stable-baselines3", "torch"):
        try:
            versions.append(f"{pkg} {md.version(pkg)}")
        except md.PackageNotFoundError:
            continue
    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, " + \
        ", ".join(versions)


def _run_job_remote(job: Job, j_star: list[float], out: str, extend: bool = False
                    ) -> dict[str, Any]:
    """:func:`run_job` in a Ray worker (the same function; Ray wraps it)."""
    return run_job(job, j_star, out, extend)


# ---------------------------------------------------------------------- the grid
def make_jobs(algos: Sequence[str], env_ids: Sequence[str], seeds: Sequence[int],
              timesteps: int | None, eval_every: int, eval_episodes: int, quick: bool = False,
              hyperparams_dir: str | Path = HYPERPARAMS_DIR) -> list[Job]:
    """The jobs of the grid, in a fixed order (id, algorithm, seed)."""
    jobs = []
    for env_id in env_ids:
        for algo in algos:
            hp = load_hyperparams(algo, env_id, Path(hyperparams_dir) / f"{algo}.yml")
            if quick:
                hp.update(copy.deepcopy(QUICK_OVERRIDES[algo]))
            steps = int(timesteps if timesteps is not None else hp["n_timesteps"])
            hp["n_timesteps"] = steps
            for seed in seeds:
                jobs.append(Job(algo, env_id, int(seed), steps, eval_every, eval_episodes,
                                hp, quick))
    return jobs


def job_status(job: Job, out: Path) -> str:
    """``"todo"``, ``"done"`` (finished with these settings, or extended to this budget),
    ``"extend"`` (finished with these settings and a smaller budget, by an algorithm of
    :data:`EXTENDABLE`: ``--extend`` continues it), ``"no-buffer"`` (such an off-policy job
    whose folder lacks its replay buffer: a clone without the git-ignored file, or a job
    finished before the buffer was kept; skipped) or ``"stale"`` (finished with other
    settings: kept, and skipped, until removed)."""
    from arm_env.atomic import recover_dir
    from arm_env.train.replay_store import REPLAY_FILE

    folder = out / "runs" / job.rel_dir
    recover_dir(folder)
    record = folder / "job.json"
    if not record.is_file():
        return "todo"
    try:
        done = json.loads(record.read_text(encoding="utf-8"))
    except (ValueError, UnicodeDecodeError):
        return "stale"
    if not isinstance(done, dict):
        return "stale"
    if done.get("key") == job.key:
        return "done"
    if base_key(done) != job.base_key or not isinstance(done.get("timesteps"), int):
        return "stale"
    if done["timesteps"] == job.timesteps:
        return "done"  # extended to this budget
    if done["timesteps"] < job.timesteps and job.algo in EXTENDABLE:
        if job.algo in OFF_POLICY and not (folder / REPLAY_FILE).is_file():
            return "no-buffer"
        return "extend"
    return "stale"


def run_grid(jobs: Sequence[Job], out: str | Path, backend: str = "ray", workers: int = 2,
             address: str | None = None, progress: bool = True,
             report: bool = True, extend: bool = False) -> dict[str, Any]:
    """Run the unfinished ``jobs``; regenerate the report after each finished one.
    ``extend``: also continue finished jobs of a smaller budget (:func:`job_status`
    ``"extend"``) to theirs.

    Returns:
        ``{"ran": [...summaries], "skipped": [rel_dir...], "stale": [rel_dir...]}``.
    """
    from tqdm import tqdm

    out = Path(out)
    status = {job: job_status(job, out) for job in jobs}
    if not extend:
        for job in jobs:
            if status[job] == "extend":
                print(f"{out / 'runs' / job.rel_dir} finished with a smaller budget: skipped "
                      f"(--extend continues it to {job.timesteps} steps)", file=sys.stderr)
                status[job] = "short"
    todo = [j for j in jobs if status[j] in ("todo", "extend")]
    for job in jobs:
        if status[job] == "no-buffer":
            print(f"{out / 'runs' / job.rel_dir} finished with a smaller budget but without "
                  f"its replay buffer (replay_buffer.npz): cannot be continued, skipped "
                  f"(remove the folder to rerun it to {job.timesteps} steps)", file=sys.stderr)
    stale = [j.rel_dir for j in jobs if status[j] == "stale"]
    for rel in stale:
        print(f"{out / 'runs' / rel} finished with other settings: skipped (remove it to "
              f"rerun)", file=sys.stderr)
    skipped = [j.rel_dir for j in jobs if j not in todo]
    extending = {j for j in todo if status[j] == "extend"}
    j_stars = {}
    for job in todo:
        k = (job.env_id, job.eval_episodes)
        if k not in j_stars:
            j_stars[k] = expert_costs(job.env_id, eval_seeds(job.eval_episodes),
                                      out / "expert" / f"{job.env_id}.json",
                                      job.hyperparams.get("env_kwargs"))
    bar = tqdm(total=len(jobs), initial=len(skipped), desc="grid jobs", unit="job",
               disable=not progress)
    ran: list[dict[str, Any]] = []

    def landed(summary: dict[str, Any]) -> None:
        ran.append(summary)
        bar.update(1)
        bar.write(f"finished {summary['env_id']} {summary['algo']} s{summary['seed']}: "
                  f"{summary['timesteps']} steps, {summary['steps_per_s']:.0f} steps/s, final "
                  f"median J/J* {summary['final']['median_j_ratio']:.4g}, success "
                  f"{summary['final']['success_rate']:.0%}")
        if report:
            write_report(out)

    try:
        if backend == "serial":
            for job in todo:
                landed(run_job(job, j_stars[(job.env_id, job.eval_episodes)], str(out),
                               job in extending))
        elif todo:
            _run_ray(todo, j_stars, out, workers, address, landed, extending)
    finally:
        bar.close()
    if report and not ran:
        write_report(out)
    return {"ran": ran, "skipped": skipped, "stale": stale}


def _run_ray(todo: Sequence[Job], j_stars: dict[tuple[str, int], list[float]], out: Path,
             workers: int, address: str | None, landed: Any,
             extending: set[Job] | frozenset[Job] = frozenset()) -> None:
    """The jobs as Ray tasks of one CPU each; ``landed`` is called as each one finishes."""
    from arm_env.train.parallel import ray_session

    with ray_session(workers, address) as ray:
        remote = ray.remote(num_cpus=1, max_retries=0)(_run_job_remote)
        pending = [remote.remote(job, j_stars[(job.env_id, job.eval_episodes)], str(out),
                                 job in extending) for job in todo]
        for _ in range(len(pending)):  # bounded: one job lands per pass
            done, pending = ray.wait(pending, num_returns=1)
            landed(ray.get(done[0]))


# ---------------------------------------------------------------------- report
def load_curves(out: str | Path) -> list[dict[str, Any]]:
    """``curve.json`` of every finished job under ``<out>/runs`` (JSON only)."""
    runs = Path(out) / "runs"
    curves = []
    for path in sorted(runs.glob("*/*/s*/curve.json")):
        if (path.parent / "job.json").is_file():
            curves.append(json.loads(path.read_text(encoding="utf-8")))
            job = json.loads((path.parent / "job.json").read_text(encoding="utf-8"))
            curves[-1]["hyperparams"] = job.get("hyperparams") or {}
    return curves


def hyperparams_changes(curve: dict[str, Any], folder: Path = HYPERPARAMS_DIR
                        ) -> dict[str, Any]:
    """The hyperparameters of a finished job that differ from its entry in the committed
    ``<folder>/<algo>.yml`` (default ``train/hyperparams``; budget aside): what a report must
    name for a run made with another file (``--hyperparams``) or ``--quick``."""
    try:
        default = load_hyperparams(curve["algo"], curve["env_id"],
                                   Path(folder) / f"{curve['algo']}.yml")
    except (OSError, ValueError):
        default = {}
    used = canonical({"hyperparams": curve.get("hyperparams") or {}})["hyperparams"]
    return {k: used.get(k) for k in sorted(set(used) | set(default))
            if k != "n_timesteps" and used.get(k) != default.get(k)}


def hyperparams_folder(curve: dict[str, Any]) -> Path | None:
    """The committed folder (``train/hyperparams`` or one of its sub-folders, e.g.
    ``kinematic``) whose ``<algo>.yml`` entry is exactly the job's settings (budget aside), so
    that a report can give the ``--hyperparams`` that reruns it; None if none is."""
    subs = sorted(p for p in HYPERPARAMS_DIR.iterdir() if p.is_dir())
    for folder in [HYPERPARAMS_DIR, *subs]:
        if (folder / f"{curve['algo']}.yml").is_file() and not hyperparams_changes(curve,
                                                                                   folder):
            return folder
    return None


def seed_band(values: np.ndarray, n_boot: int = 2000) -> tuple[float, float, float]:
    """Median over seeds and a 95 % percentile-bootstrap interval of it (fixed generator;
    with one seed the interval is the value itself)."""
    values = np.asarray(values, dtype=np.float64)
    med = float(np.median(values))
    if values.size < 2:
        return med, med, med
    rng = np.random.default_rng(0)
    boots = np.median(rng.choice(values, size=(n_boot, values.size), replace=True), axis=1)
    return med, float(np.percentile(boots, 2.5)), float(np.percentile(boots, 97.5))


def aggregate(curves: Sequence[dict[str, Any]]) -> dict[tuple[str, str], dict[str, Any]]:
    """Per (id, algorithm): the seeds, and at every evaluation step all seeds reached, the
    median and 95 % interval over seeds of the median ``J / J*`` and of the success rate."""
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for c in curves:
        groups.setdefault((c["env_id"], c["algo"]), []).append(c)
    out = {}
    for key, cs in groups.items():
        common = sorted(set.intersection(*({p["timesteps"] for p in c["points"]} for c in cs)))
        rows = []
        for t in common:
            at = [next(p for p in c["points"] if p["timesteps"] == t) for c in cs]
            rows.append({"timesteps": t,
                         "ratio": seed_band([p["median_j_ratio"] for p in at]),
                         "success": seed_band([p["success_rate"] for p in at])})
        out[key] = {"curves": cs, "points": rows}
    return out


def zero_policy_ratio(env_id: str, seeds: Sequence[int], j_star: Sequence[float]) -> float:
    """Median ``J / J*`` of the zero policy (action 0) on the instances ``seeds``."""
    import gymnasium as gym

    import arm_env  # noqa: F401

    env = gym.make(env_id)
    zero = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)
    costs = [-run_episode(env, s, lambda _obs: zero)[0] for s in seeds]
    env.close()
    return float(np.median(np.asarray(costs) / np.asarray(j_star)))


def _eval_every(curve: dict[str, Any]) -> int:
    """The ``--eval-every`` of a finished job (its record, else its second point)."""
    if "eval_every" in curve:
        return int(curve["eval_every"])
    pts = curve["points"]
    return int(pts[1]["timesteps"]) if len(pts) > 2 else int(curve["budget"])


def _fmt(x: float | None) -> str:
    if x is None or not math.isfinite(x):
        return "-"
    return f"{x:.3g}"


def write_report(out: str | Path) -> tuple[Path, Path]:
    """``<out>.md`` and ``<out>.png`` from the finished jobs under ``out``."""
    from arm_env.atomic import write_text

    out = Path(out)
    curves = load_curves(out)
    agg = aggregate(curves)
    md, png = out.with_suffix(".md"), out.with_suffix(".png")
    lines = [
        "# RL baselines on the RL-ready ids (`arm-rod grid`)",
        "",
        "Generated by `arm-rod grid` (train/grid.py) from the finished jobs under "
        f"`{out.name}/runs/`; settings and why: docs/rl_baselines.md. Hyperparameters: "
        "`train/hyperparams/<algo>.yml` (rl-zoo3 format; a group run with others names the "
        "keys that differ under Commands). Evaluation: deterministic policy on "
        "the fixed instances `reset(seed=1000000 + i)`; `J / J*` per instance (J* the "
        "expert's optimum at dt = 1e-2), its median over instances, and success = "
        "`info[\"is_success\"]` at the last step. Over seeds: median and 95 % "
        "percentile-bootstrap interval.",
        "",
        "## Per algorithm and id",
        "",
        "| id | algo | seeds | steps per seed | eval instances | steps/s (median) "
        "| train wall per seed [min] | final median J/J* [95 % CI] | best median J/J* (at step) "
        "| final success [95 % CI] | best success (at step) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for (env_id, algo), g in sorted(agg.items()):
        cs, pts = g["curves"], g["points"]
        if not pts:
            continue
        last = pts[-1]
        best_r = min(pts, key=lambda p: p["ratio"][0])
        best_s = max(pts, key=lambda p: p["success"][0])
        lines.append(
            f"| {env_id} | {algo} | {','.join(str(c['seed']) for c in cs)} "
            f"| {last['timesteps']} | {len(cs[0]['eval_seeds'])} "
            f"| {np.median([c['steps_per_s'] for c in cs]):.0f} "
            f"| {', '.join(format(c['train_wall_s'] / 60, '.0f') for c in cs)} "
            f"| {_fmt(last['ratio'][0])} [{_fmt(last['ratio'][1])}, {_fmt(last['ratio'][2])}] "
            f"| {_fmt(best_r['ratio'][0])} ({best_r['timesteps']}) "
            f"| {last['success'][0]:.0%} [{last['success'][1]:.0%}, {last['success'][2]:.0%}] "
            f"| {best_s['success'][0]:.0%} ({best_s['timesteps']}) |")
    lines += ["", "## Commands and budgets", "",
              "Each group as one command (jobs are independent: the same results come from "
              "any split of seeds over commands, backends or workers):", ""]
    for (env_id, algo), g in sorted(agg.items()):
        c0 = g["curves"][0]
        seeds = ",".join(str(c["seed"]) for c in g["curves"])
        where = "" if out.as_posix().endswith(DEFAULT_OUT) else f" --out {out.as_posix()}"
        folder = hyperparams_folder(c0)
        if folder is not None and folder != HYPERPARAMS_DIR:  # a committed file: name it
            where += f" --hyperparams train/hyperparams/{folder.name}"
        changes = {} if folder is not None else hyperparams_changes(c0)
        changed = ("; hyperparameters that differ from `train/hyperparams/" + algo + ".yml`: "
                   + ", ".join(f"`{k}: {json.dumps(v)}`" for k, v in changes.items())
                   ) if changes else ""
        lines.append(f"- `arm-rod grid --algos {algo} --env-ids {env_id} --seeds {seeds} "
                     f"--timesteps {c0['budget']} --eval-every {_eval_every(c0)} "
                     f"--eval-episodes {len(c0['eval_seeds'])}{where}`: "
                     f"{sum(c['train_wall_s'] for c in g['curves']) / 3600:.2f} h of training "
                     f"in all, machine: {c0.get('machine', '-')}{changed}")
    target = agg.get(("ArmRod-ReachPoint-v0", "ppo")), agg.get(("ArmRod-ReachPoint-v0", "sac"))
    best = [(max(p["success"][0] for p in g["points"]), algo, g["points"][-1]["timesteps"])
            for g, algo in zip(target, ("ppo", "sac")) if g and g["points"]]
    if best:
        rate, algo, steps = max(best)
        verdict = "MET" if rate >= 0.8 and steps <= 2_000_000 else "NOT MET"
        lines += ["", f"Issue target (reach_point success >= 80 % within 2M steps): {verdict} "
                  f"in the budget run; best seed-median success {rate:.0%} ({algo.upper()}, "
                  f"{steps} steps per seed, of the 2M the target allows)."]
    lines += ["", "## Per job", "",
              "| id | algo | seed | steps | steps/s | train wall [s] | eval wall [s] "
              "| final median J/J* | best median J/J* | final success | best success |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
    for c in curves:
        lines.append(
            f"| {c['env_id']} | {c['algo']} | {c['seed']} | {c['timesteps']} "
            f"| {c['steps_per_s']:.0f} | {c['train_wall_s']:.0f} | {c['eval_wall_s']:.0f} "
            f"| {_fmt(c['final']['median_j_ratio'])} | {_fmt(c['best_median_j_ratio'])} "
            f"| {c['final']['success_rate']:.0%} | {c['best_success_rate']:.0%} |")
    if not curves:
        lines.append("| (no finished jobs) ||||||||||")
    zero = {}
    for c in curves:
        if c["env_id"] not in zero:
            zero[c["env_id"]] = zero_policy_ratio(c["env_id"], c["eval_seeds"], c["j_star"])
    if zero:
        lines += ["", "Zero policy (action 0) on the same instances, median J/J*: " + ", ".join(
            f"{k} {_fmt(v)}" for k, v in sorted(zero.items())) + "."]
    lines += ["", f"![learning curves]({png.name})", ""]
    plot_curves(agg, png, zero)
    write_text(md, "\n".join(lines) + "\n")
    return md, png


def plot_curves(agg: dict[tuple[str, str], dict[str, Any]], path: Path,
                zero: dict[str, float] | None = None) -> Path:
    """Per id: median J/J* (log) and success rate against timesteps, a line per algorithm
    (median over seeds) with its 95 % interval shaded; ``zero``: the zero policy's median
    J/J* per id, drawn as a reference."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter

    from arm_env.registration import RL_IDS
    from arm_env.train.common import save_figure

    order = list(RL_IDS.values())
    ids = sorted({k[0] for k in agg}, key=lambda i: (order.index(i) if i in order else 99, i))
    ids = ids or ["(no finished jobs)"]
    cols = min(3, len(ids))
    rows = math.ceil(len(ids) / cols)
    # many curves (a sweep's variants): the legend beside the axes, not over the curves
    outside = max((sum(1 for eid, _ in agg if eid == i) for i in ids), default=0) > 6
    fig, axes = plt.subplots(2 * rows, cols, figsize=(max(6.5, 5.0 * cols) + 3.0 * outside
                                                      * cols, 6.4 * rows), squeeze=False)
    for idx in range(len(ids), rows * cols):
        axes[2 * (idx // cols), idx % cols].axis("off")
        axes[2 * (idx // cols) + 1, idx % cols].axis("off")
    colors = {"ppo": "tab:blue", "sac": "tab:orange", "td3": "tab:green", "tqc": "tab:purple"}
    palette = ("tab:red", "tab:brown", "tab:pink", "tab:olive", "tab:cyan", "tab:gray", "black",
               "gold", "navy", "lime")
    others = sorted({algo for _, algo in agg} - set(colors))  # e.g. a sweep's variants
    colors.update({algo: palette[i % len(palette)] for i, algo in enumerate(others)})
    # past the palette the colours come round again, dashed: no two curves look the same
    styles = {algo: "--" if i >= len(palette) else "-" for i, algo in enumerate(others)}
    kfmt = FuncFormatter(lambda v, _pos: f"{v / 1000:g}k")
    for idx, env_id in enumerate(ids):
        row, col = 2 * (idx // cols), idx % cols
        top, bottom = axes[row, col], axes[row + 1, col]
        for (eid, algo), g in sorted(agg.items()):
            if eid != env_id or not g["points"]:
                continue
            x = [p["timesteps"] for p in g["points"]]
            n = len(g["curves"])
            for ax, key, scale in ((top, "ratio", 1.0), (bottom, "success", 100.0)):
                med = [p[key][0] * scale for p in g["points"]]
                lo = [p[key][1] * scale for p in g["points"]]
                hi = [p[key][2] * scale for p in g["points"]]
                ax.plot(x, med, color=colors.get(algo), ls=styles.get(algo, "-"), lw=1.5,
                        marker=".", ms=3,
                        label=f"{algo.upper()} ({n} seed{'s' if n > 1 else ''})")
                ax.fill_between(x, lo, hi, color=colors.get(algo), alpha=0.2, lw=0)
        if zero and env_id in zero:
            top.axhline(zero[env_id], color="gray", ls="--", lw=1, label="zero policy")
        top.axhline(1.0, color="k", ls=":", lw=1, label="optimum (J*)")
        top.set_yscale("log")
        top.set_ylabel("median J / J* over instances")
        top.set_title(env_id, fontsize=10)
        bottom.set_ylabel("success [%]")
        bottom.set_ylim(-3, 103)
        for ax in (top, bottom):
            ax.set_xlabel("environment steps")
            ax.xaxis.set_major_formatter(kfmt)
            ax.grid(True, which="both", alpha=0.3)
            if outside:
                ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
            else:
                ax.legend(fontsize=7)
    fig.suptitle("arm-rod grid: median over seeds, shaded 95 % bootstrap interval over seeds",
                 fontsize=9)
    fig.tight_layout(rect=(0, 0, 1, 1 - 0.25 / fig.get_figheight()))  # room for the title
    try:
        return save_figure(fig, path, dpi=110)
    finally:
        plt.close(fig)


# ---------------------------------------------------------------------- command line
def _list(kind: Any, what: str) -> Any:
    """An argparse type: a comma-separated list of ``kind`` values, non-empty, distinct."""

    def parse(text: str) -> list[Any]:
        items = [t.strip() for t in text.split(",") if t.strip()]
        if not items:
            raise argparse.ArgumentTypeError(f"empty list of {what}")
        values = [kind(t) for t in items]
        if len(set(values)) != len(values):
            raise argparse.ArgumentTypeError(f"repeated {what} in {text!r}")
        return values

    return parse


def _algo(text: str) -> str:
    if text not in ALGOS:
        raise argparse.ArgumentTypeError(f"unknown algorithm {text!r}; choose from "
                                         f"{', '.join(ALGOS)}")
    return text


def _env_id(text: str) -> str:
    from arm_env.registration import RL_IDS, rl_id_task

    if text in RL_IDS:
        return RL_IDS[text]
    if rl_id_task(text) is None:
        raise argparse.ArgumentTypeError(f"{text!r} is not an RL-ready id; choose from "
                                         f"{', '.join(RL_IDS.values())} (or a task name)")
    return text


def add_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """The grid's options."""
    seed = int_arg(0)
    parser.add_argument("--algos", type=_list(_algo, "algorithms"), default=["ppo", "sac"],
                        help=f"comma-separated, from {', '.join(ALGOS)} (default ppo,sac)")
    parser.add_argument("--env-ids", type=_list(_env_id, "env ids"),
                        default=["ArmRod-ReachPoint-v0"],
                        help="comma-separated RL-ready ids or task names "
                             "(default ArmRod-ReachPoint-v0)")
    parser.add_argument("--seeds", type=_list(seed, "seeds"), default=[0, 1, 2],
                        help="comma-separated integers >= 0 (default 0,1,2)")
    parser.add_argument("--timesteps", type=int_arg(1), default=None, metavar="N",
                        help="steps per job (default: the file's n_timesteps)")
    parser.add_argument("--eval-every", type=int_arg(1), default=None, metavar="K",
                        help="evaluate every K steps (default 20000; --quick 128)")
    parser.add_argument("--eval-episodes", type=int_arg(1), default=None, metavar="M",
                        help="fixed evaluation instances (default 20; --quick 2)")
    parser.add_argument("--hyperparams", default=str(HYPERPARAMS_DIR), metavar="DIR",
                        help="folder of <algo>.yml files (default train/hyperparams)")
    parser.add_argument("--backend", choices=("ray", "serial"), default="ray")
    parser.add_argument("--workers", type=int_arg(1), default=2, metavar="N",
                        help="CPUs of the local Ray instance: jobs at once (default 2)")
    parser.add_argument("--address", default=None,
                        help="join a running Ray cluster (e.g. ray://host:10001 or auto)")
    parser.add_argument("--out", default=None,
                        help=f"output folder (default {DEFAULT_OUT}; --quick {QUICK_OUT}); "
                             "the report is <out>.md / <out>.png")
    parser.add_argument("--quick", action="store_true",
                        help="tiny grid in seconds: tiny networks, 256 steps, 2 instances")
    parser.add_argument("--report-only", action="store_true",
                        help="only regenerate the report from finished jobs")
    parser.add_argument("--extend", action="store_true",
                        help="continue finished jobs of a smaller budget to --timesteps "
                             "(their model, normalization statistics and, for SAC/TD3/TQC, "
                             "replay buffer; the training envs reseeded for the new "
                             "segment) instead of skipping them")
    parser.add_argument("--no-progress", action="store_true")
    return parser


def run_from_args(args: argparse.Namespace) -> int:
    """Run the grid (or the report) from parsed arguments."""
    out = Path(args.out or (QUICK_OUT if args.quick else DEFAULT_OUT))
    try:
        if args.report_only:
            md, png = write_report(out)
            print(f"wrote {md} and {png}")
            return 0
        if args.workers > 1024:
            raise ValueError(f"--workers must be at most 1024, got {args.workers}")
        if args.eval_episodes is not None and args.eval_episodes > 1000:
            raise ValueError(f"--eval-episodes must be at most 1000, got {args.eval_episodes}")
        for algo in args.algos:
            algorithm(algo)
        jobs = make_jobs(args.algos, args.env_ids, args.seeds,
                         256 if args.quick and args.timesteps is None else args.timesteps,
                         args.eval_every or (128 if args.quick else 20_000),
                         args.eval_episodes or (2 if args.quick else 20), args.quick,
                         args.hyperparams)
        result = run_grid(jobs, out, args.backend, args.workers, args.address,
                          progress=not args.no_progress, extend=args.extend)
    except (ValueError, FileNotFoundError) as exc:
        print(f"arm-rod grid: error: {exc}", file=sys.stderr)
        return 2
    print(f"{len(result['ran'])} jobs ran, {len(result['skipped'])} skipped (finished); "
          f"report {out.with_suffix('.md')}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m arm_env.train.grid [options]``."""
    return script_main("arm-rod grid", __doc__, add_arguments, run_from_args, argv)


if __name__ == "__main__":
    raise SystemExit(main())
