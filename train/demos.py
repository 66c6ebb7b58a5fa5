"""Expert demonstrations: iLQR episodes over a seeded task distribution, as a Minari dataset.

``arm-rod demos --task reach_point --episodes 100`` (or ``python -m arm_env.train.demos``)

1. Episode ``i`` of a run with ``--seed s`` resets ``ArmHoldingRod-v0`` (``random_task=True``)
   with the seed ``SeedSequence([s, i])``: the environment draws the target, obstacle and
   start state from :func:`arm_env.tasks.sample_task` exactly as it does for any user.
2. The iLQR expert (:func:`arm_env.baselines.expert.solve_expert`, multi-start; or one
   :func:`arm_env.baselines.ilqr.solve` from zero control with ``--search single``) solves
   that task and acts in the
   environment with its feedback law ``u_k = u*_k + K_k (x_k - x*_k)`` (closed loop; with no
   noise this is the optimal open-loop control). Every transition is recorded: observations
   (``N + 1``), actions, rewards, terminations, truncations and the infos of the reset and of
   each step. The same seed is replayed with zero torque rate for the zero-policy return.
3. All episodes become one Minari dataset (``minari.create_dataset_from_buffers`` with
   :class:`minari.data_collector.EpisodeBuffer` built from whole arrays; no ``DataCollector``,
   no jax) under ``$MINARI_DATASETS_PATH`` (default ``~/.minari/datasets``), e.g.
   ``arm/reach-point-expert-v0``. Its reference scores make Minari's normalized score the
   fraction of optimal: ``ref_min_score`` is the zero policy's mean return and
   ``ref_max_score`` the expert's mean return over the dataset's own episodes (Minari 0.5.4
   takes both numbers and then rolls nothing out itself), so
   ``minari.get_normalized_score(dataset, returns)`` is 0 for doing nothing and 1 for iLQR.

Episodes run in parallel, one per task, on local processes (``--backend process``, the
default; each worker with 1 thread) or on Ray (``--backend ray``); the dataset depends only on
the seed, not on the backend or the number of workers.

**Atomicity.** The dataset is built in a hidden temporary root next to its destination and
renamed into place only once complete (``--overwrite`` swaps out an existing one the same
way). An interrupted run leaves no dataset and no half-written folder; a rerun starts clean
(episodes are not resumed: with the expert's speed a rerun costs the same as a resume).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import os
import shutil
import sys
import time
import uuid
import warnings
from collections.abc import Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import numpy as np

from arm_env.train.common import (
    ENV_ID,
    THREAD_VARS,
    env_task,
    episode_seed,
    limit_threads,
    make_env,
    script_main,
)

TMP_PREFIX = ".arm-rod-tmp-"
DEFAULT_NAMESPACE = "arm"


@dataclasses.dataclass(frozen=True)
class DemoConfig:
    """What to generate.

    Attributes:
        task: task variant (one of :data:`arm_env.tasks.TASK_NAMES`).
        episodes: number of expert episodes.
        seed: base seed; episode ``i`` resets with ``SeedSequence([seed, i])``.
        dataset_id: Minari id; default ``arm/<task>-expert-v0`` (underscores as dashes).
        observation: ``"goal"`` (17-D, for goal-conditioned imitation) or ``"state"`` (9-D).
        dt: control step [s]; ``None``: the environment's default (1e-3).
        horizon: movement duration [s]; ``None``: the default (1 s).
        workers: parallel workers (``None``: all CPUs).
        backend: ``"process"`` or ``"ray"``.
        search: ``"expert"`` (multi-start best plan) or ``"single"`` (one iLQR solve).
        overwrite: replace an existing dataset with the same id.
        progress: show a tqdm progress bar.
    """

    task: str = "reach_point"
    episodes: int = 10
    seed: int = 0
    dataset_id: str | None = None
    observation: str = "goal"
    dt: float | None = None
    horizon: float | None = None
    workers: int | None = None
    backend: str = "process"
    search: str = "expert"
    overwrite: bool = False
    progress: bool = True

    def resolved_id(self) -> str:
        """The dataset id (explicit or the default for the task)."""
        return self.dataset_id or default_dataset_id(self.task)

    def env_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of ``gym.make`` for the collecting environment."""
        kwargs: dict[str, Any] = {"task": self.task, "random_task": True,
                                  "observation": self.observation}
        if self.dt is not None:
            kwargs["dt"] = self.dt
        if self.horizon is not None:
            kwargs["horizon"] = self.horizon
        return kwargs



def default_dataset_id(task: str) -> str:
    """``arm/<task>-expert-v0`` with the task's underscores as dashes."""
    return f"{DEFAULT_NAMESPACE}/{task.replace('_', '-')}-expert-v0"


# ---------------------------------------------------------------------- one episode
def _stack_infos(infos: list[dict[str, Any]]) -> dict[str, np.ndarray]:
    """Stack per-step info dicts into arrays (numeric and boolean entries only).

    A key missing from some infos (typically the reset's) is filled with NaN (floats),
    ``False`` (booleans) or 0 (integers) there.
    """
    keys: dict[str, np.ndarray] = {}
    for info in infos:
        for key, val in info.items():
            arr = np.asarray(val)
            if key not in keys and arr.dtype.kind in "biuf":
                keys[key] = arr
    out: dict[str, np.ndarray] = {}
    for key, proto in keys.items():
        if proto.dtype.kind == "b":
            fill: Any = False
        elif proto.dtype.kind in "iu":
            fill = 0
        else:
            fill = np.nan
        rows = []
        for info in infos:
            if key in info and np.shape(info[key]) == proto.shape:
                rows.append(np.asarray(info[key], dtype=proto.dtype))
            else:
                rows.append(np.full(proto.shape, fill, dtype=proto.dtype))
        out[key] = np.stack(rows)
    return out


def expert_episode(env_kwargs: dict[str, Any], seed: int, search: str = "expert"
                   ) -> dict[str, Any]:
    """Run the iLQR expert (closed loop) and the zero policy on the task drawn by ``seed``.

    ``search="expert"`` plans with the multi-start expert
    (:func:`arm_env.baselines.expert.solve_expert`), ``"single"`` with one iLQR solve from
    zero control (faster, possibly a worse local minimum).

    Returns:
        dict with ``observations`` (N+1, d), ``actions`` (N, 3), ``rewards`` (N),
        ``terminations``, ``truncations`` (N), ``infos`` (dict of (N+1, ...) arrays), ``seed``,
        ``expert_return``, ``zero_return``, ``solve_time`` [s] and ``ilqr_cost``.
    """
    from arm_env.baselines.expert import solve_expert
    from arm_env.baselines.ilqr import solve

    if search not in ("expert", "single"):
        raise ValueError(f"unknown search {search!r}; choose 'expert' or 'single'")
    env = make_env(**env_kwargs)
    try:
        obs, info = env.reset(seed=seed)
        base = env.unwrapped
        task, params = env_task(env), base.params
        t0 = time.perf_counter()
        sol = solve_expert(task, params) if search == "expert" else solve(task, params)
        solve_time = time.perf_counter() - t0
        n = sol.controls.shape[0]
        low, high = env.action_space.low, env.action_space.high
        peak = float(np.abs(sol.controls).max())
        if peak > float(np.min(high)):
            warnings.warn(f"episode seed {seed}: the expert's plan needs torque rates up to "
                          f"{peak:.4g} N·m/s, beyond the action bound {float(np.min(high)):g}; "
                          f"its actions are clipped, so this episode is not optimal (raise the "
                          f"env's action_bound)", RuntimeWarning, stacklevel=2)
        observations, actions, rewards, terms, truncs, infos = [obs], [], [], [], [], [info]
        for k in range(n):
            x = np.asarray(base.state, dtype=np.float64)
            u = sol.controls[k] + sol.gains[k] @ (x - sol.states[k])
            u = np.clip(u, low, high).astype(env.action_space.dtype)
            obs, reward, terminated, truncated, info = env.step(u)
            observations.append(obs)
            actions.append(u)
            rewards.append(float(reward))
            terms.append(bool(terminated))
            truncs.append(bool(truncated))
            infos.append(info)
            if terminated or truncated:
                break
        env.reset(seed=seed)
        zero = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)
        zero_return, done = 0.0, False
        while not done:
            _, reward, terminated, truncated, _ = env.step(zero)
            zero_return += float(reward)
            done = terminated or truncated
    finally:
        env.close()
    return {
        "seed": seed,
        "observations": np.asarray(observations, dtype=env.observation_space.dtype),
        "actions": np.asarray(actions, dtype=env.action_space.dtype),
        "rewards": np.asarray(rewards, dtype=np.float64),
        "terminations": np.asarray(terms, dtype=bool),
        "truncations": np.asarray(truncs, dtype=bool),
        "infos": _stack_infos(infos),
        "expert_return": float(np.sum(rewards)),
        "zero_return": zero_return,
        "solve_time": solve_time,
        "ilqr_cost": float(sol.cost),
    }


def _worker_init() -> None:
    """Process-pool initializer: one thread per worker (see :func:`common.limit_threads`)."""
    limit_threads(1)


def _job(args: tuple[dict[str, Any], int, int, str]) -> tuple[int, dict[str, Any]]:
    env_kwargs, index, seed, search = args
    return index, expert_episode(env_kwargs, seed, search)


# ---------------------------------------------------------------------- parallel backends
@contextlib.contextmanager
def _thread_env(n: int = 1) -> Iterator[None]:
    """Temporarily set the thread variables, so spawned workers start with ``n`` threads."""
    old = {var: os.environ.get(var) for var in THREAD_VARS}
    os.environ.update({var: str(n) for var in THREAD_VARS})
    try:
        yield
    finally:
        for var, val in old.items():
            if val is None:
                os.environ.pop(var, None)
            else:
                os.environ[var] = val


def _run_process(jobs: list[tuple[dict[str, Any], int, int, str]], workers: int,
                 bar: Any) -> list[dict[str, Any]]:
    results: dict[int, dict[str, Any]] = {}
    if workers <= 1:
        for job in jobs:
            index, ep = _job(job)
            results[index] = ep
            bar.update(1)
    else:
        import multiprocessing as mp

        with _thread_env(1), ProcessPoolExecutor(
                max_workers=workers, mp_context=mp.get_context("spawn"),
                initializer=_worker_init) as pool:
            futures = [pool.submit(_job, job) for job in jobs]
            try:
                for fut in as_completed(futures):
                    index, ep = fut.result()
                    results[index] = ep
                    bar.update(1)
            except BaseException:
                for fut in futures:
                    fut.cancel()
                raise
    return [results[i] for i in sorted(results)]


def _run_ray(jobs: list[tuple[dict[str, Any], int, int, str]], workers: int,
             bar: Any) -> list[dict[str, Any]]:
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    try:
        import ray
    except ImportError as exc:  # pragma: no cover - optional extra
        raise RuntimeError("--backend ray needs ray: pip install 'arm-holding-rod[ray]'") from exc
    started = not ray.is_initialized()
    if started:
        ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False,
                 configure_logging=False)
    try:
        remote = ray.remote(num_cpus=1)(_job)
        pending = [remote.remote(job) for job in jobs]
        results: dict[int, dict[str, Any]] = {}
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                index, ep = ray.get(ref)
                results[index] = ep
                bar.update(1)
    finally:
        if started:
            ray.shutdown()
    return [results[i] for i in sorted(results)]


# ---------------------------------------------------------------------- dataset files
@contextlib.contextmanager
def _minari_root(path: Path) -> Iterator[None]:
    """Point Minari at another datasets root for the duration of the block."""
    old = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(path)
    try:
        yield
    finally:
        if old is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = old


def datasets_root() -> Path:
    """Minari's datasets root: ``$MINARI_DATASETS_PATH`` or ``~/.minari/datasets``."""
    from minari.storage import get_dataset_path

    return Path(get_dataset_path())


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # pragma: no cover - someone else's process
        return True
    return True


def clean_stale_tmp(root: Path) -> list[Path]:
    """Remove temporary build roots left by killed runs (their process no longer exists)."""
    removed = []
    for tmp in root.glob(TMP_PREFIX + "*"):
        try:
            pid = int(tmp.name[len(TMP_PREFIX):].split("-")[0])
        except ValueError:
            continue
        if not _pid_alive(pid):
            shutil.rmtree(tmp, ignore_errors=True)
            removed.append(tmp)
    return removed


def _ensure_namespace(namespace: str | None) -> None:
    from minari.namespace import create_namespace, list_local_namespaces

    if namespace is not None and namespace not in list_local_namespaces():
        create_namespace(namespace)


def _episode_buffers(episodes: list[dict[str, Any]]) -> list[Any]:
    from minari.data_collector import EpisodeBuffer

    return [EpisodeBuffer(id=i, seed=ep["seed"], observations=ep["observations"],
                          actions=ep["actions"], rewards=ep["rewards"],
                          terminations=ep["terminations"], truncations=ep["truncations"],
                          infos=ep["infos"])
            for i, ep in enumerate(episodes)]


def write_dataset(cfg: DemoConfig, episodes: list[dict[str, Any]]) -> Path:
    """Write ``episodes`` as the Minari dataset ``cfg.resolved_id()``, atomically.

    Returns:
        the dataset's folder.
    """
    import gymnasium as gym
    from minari import create_dataset_from_buffers
    from minari.dataset.minari_dataset import parse_dataset_id

    import arm_env

    dataset_id = cfg.resolved_id()
    namespace = parse_dataset_id(dataset_id)[0]
    root = datasets_root()
    final = root / dataset_id
    spec = dataclasses.replace(gym.spec(ENV_ID), kwargs={**gym.spec(ENV_ID).kwargs,
                                                         **cfg.env_kwargs()})
    expert = float(np.mean([ep["expert_return"] for ep in episodes]))
    zero = float(np.mean([ep["zero_return"] for ep in episodes]))
    n_steps = int(sum(len(ep["rewards"]) for ep in episodes))
    description = (
        f"{len(episodes)} iLQR expert episodes (closed loop) of ArmHoldingRod-v0, task "
        f"{cfg.task!r}, random task instances (seed {cfg.seed}; episode i resets with "
        f"SeedSequence([seed, i])), {cfg.observation!r} observations. Reward = -(3.5) cost "
        f"per step. ref_min_score = zero policy mean return ({zero:.4g}), ref_max_score = "
        f"expert mean return ({expert:.4g}): normalized score = fraction of optimal.")
    tmp_root = root / f"{TMP_PREFIX}{os.getpid()}-{uuid.uuid4().hex[:8]}"
    trash = None
    try:
        with _minari_root(tmp_root), warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            create_dataset_from_buffers(
                dataset_id, _episode_buffers(episodes), env=spec,
                algorithm_name="iLQR closed loop (arm_env.baselines.ilqr)",
                author="ArmHoldingRod contributors", author_email="n/a",
                code_permalink="https://github.com/arm-holding-rod/arm-holding-rod",
                ref_min_score=zero, ref_max_score=expert, num_episodes_average_score=len(
                    episodes), description=description,
                requirements=[f"arm-holding-rod=={arm_env.__version__}"])
        _ensure_namespace(namespace)
        final.parent.mkdir(parents=True, exist_ok=True)
        if final.exists():
            if not cfg.overwrite:
                raise FileExistsError(_exists_message(dataset_id, final))
            trash = tmp_root / "old"
            os.replace(final, trash)
        os.replace(tmp_root / dataset_id, final)
    finally:
        shutil.rmtree(tmp_root, ignore_errors=True)
    assert n_steps > 0
    return final


def _exists_message(dataset_id: str, path: Path) -> str:
    return (f"Minari dataset {dataset_id!r} already exists at {path}; pass --overwrite "
            f"to replace it, or choose another --dataset-id (e.g. a new -vN version)")


# ---------------------------------------------------------------------- entry points
def validate(cfg: DemoConfig) -> None:
    """Raise ``ValueError`` / ``FileExistsError`` for a config that cannot produce a dataset."""
    from minari.dataset.minari_dataset import parse_dataset_id

    from arm_env.tasks import TASK_NAMES

    if cfg.task not in TASK_NAMES:
        raise ValueError(f"unknown task {cfg.task!r}; choose one of {list(TASK_NAMES)}")
    if cfg.episodes < 1:
        raise ValueError(f"--episodes must be >= 1, got {cfg.episodes}")
    if cfg.workers is not None and cfg.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {cfg.workers}")
    if cfg.search not in ("expert", "single"):
        raise ValueError(f"unknown search {cfg.search!r}; choose 'expert' or 'single'")
    from arm_env.params import ArmParams

    ArmParams(**{k: v for k, v in (("dt", cfg.dt), ("horizon", cfg.horizon)) if v is not None})
    if cfg.backend not in ("process", "ray"):
        raise ValueError(f"unknown backend {cfg.backend!r}; choose 'process' or 'ray'")
    if cfg.observation not in ("goal", "state"):
        raise ValueError(f"unknown observation {cfg.observation!r}; choose 'goal' or 'state'")
    dataset_id = cfg.resolved_id()
    try:
        namespace, _, version = parse_dataset_id(dataset_id)
    except (TypeError, ValueError, AttributeError):  # minari's parser fails on some shapes
        namespace, version = None, None
    if version is None or namespace is None or len(namespace) < 2:
        raise ValueError(f"dataset id {dataset_id!r} needs a namespace of >= 2 characters and "
                         f"a version, like 'arm/reach-point-expert-v0'")
    final = datasets_root() / dataset_id
    if final.exists() and not cfg.overwrite:
        raise FileExistsError(_exists_message(dataset_id, final))


def generate(cfg: DemoConfig) -> dict[str, Any]:
    """Generate the expert episodes of ``cfg`` and write the Minari dataset.

    Returns:
        summary dict: ``dataset_id``, ``path``, ``episodes``, ``steps``, ``expert_return``,
        ``zero_return`` (means), ``size_bytes``, ``wall_s``, ``episodes_per_s``.
    """
    validate(cfg)
    clean_stale_tmp(datasets_root())
    workers = max(1, min(cfg.workers or os.cpu_count() or 1, cfg.episodes))
    env_kwargs = cfg.env_kwargs()
    jobs = [(env_kwargs, i, episode_seed(cfg.seed, i), cfg.search) for i in range(cfg.episodes)]
    from tqdm.auto import tqdm

    t0 = time.perf_counter()
    with tqdm(total=len(jobs), desc=f"demos {cfg.task}", unit="ep",
              disable=not cfg.progress, dynamic_ncols=True) as bar:
        runner = _run_ray if cfg.backend == "ray" else _run_process
        episodes = runner(jobs, workers, bar)
    path = write_dataset(cfg, episodes)
    wall = time.perf_counter() - t0
    size = sum(f.stat().st_size for f in path.rglob("*") if f.is_file())
    return {
        "dataset_id": cfg.resolved_id(), "path": str(path), "episodes": len(episodes),
        "steps": int(sum(len(ep["rewards"]) for ep in episodes)),
        "expert_return": float(np.mean([ep["expert_return"] for ep in episodes])),
        "zero_return": float(np.mean([ep["zero_return"] for ep in episodes])),
        "solve_time_mean_s": float(np.mean([ep["solve_time"] for ep in episodes])),
        "size_bytes": int(size), "wall_s": wall, "episodes_per_s": len(episodes) / wall,
        "backend": cfg.backend, "workers": workers,
    }


def add_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the ``demos`` options to ``parser``."""
    from arm_env.tasks import TASK_NAMES

    d = DemoConfig()
    parser.add_argument("--task", default=d.task, help=f"task variant: {', '.join(TASK_NAMES)}")
    parser.add_argument("--episodes", "-n", type=int, default=d.episodes,
                        help="number of expert episodes (default %(default)s)")
    parser.add_argument("--seed", type=int, default=d.seed, help="base seed")
    parser.add_argument("--dataset-id", default=None,
                        help="Minari id (default arm/<task>-expert-v0)")
    parser.add_argument("--observation", choices=("goal", "state"), default=d.observation)
    parser.add_argument("--dt", type=float, default=None, help="control step [s]")
    parser.add_argument("--horizon", type=float, default=None, help="movement duration [s]")
    parser.add_argument("--workers", "-j", type=int, default=None,
                        help="parallel workers (default: all CPUs)")
    parser.add_argument("--backend", choices=("process", "ray"), default=d.backend)
    parser.add_argument("--search", choices=("expert", "single"), default=d.search,
                        help="multi-start expert plan (default) or a single iLQR solve")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace an existing dataset with the same id")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(func=run_from_args)
    return parser


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register the ``demos`` subcommand on an ``argparse`` subparsers object."""
    parser = subparsers.add_parser(
        "demos", help="generate iLQR expert demonstrations as a Minari dataset",
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawTextHelpFormatter)
    return add_arguments(parser)


def config_from_args(args: argparse.Namespace) -> DemoConfig:
    """Build a :class:`DemoConfig` from parsed arguments."""
    return DemoConfig(task=args.task, episodes=args.episodes, seed=args.seed,
                      dataset_id=args.dataset_id, observation=args.observation, dt=args.dt,
                      horizon=args.horizon, workers=args.workers, backend=args.backend,
                      search=args.search, overwrite=args.overwrite,
                      progress=not args.no_progress)


def run_from_args(args: argparse.Namespace) -> int:
    """Run ``demos`` from parsed arguments; print a summary; return the exit status."""
    try:
        summary = generate(config_from_args(args))
    except (ValueError, FileExistsError) as exc:
        print(f"arm-rod demos: error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {summary['dataset_id']} ({summary['episodes']} episodes, "
          f"{summary['steps']} steps, {summary['size_bytes'] / 1e6:.2f} MB) to "
          f"{summary['path']} in {summary['wall_s']:.1f} s "
          f"({summary['episodes_per_s']:.2f} episodes/s, backend {summary['backend']}, "
          f"{summary['workers']} workers); mean return expert {summary['expert_return']:.4g}, "
          f"zero policy {summary['zero_return']:.4g}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m arm_env.train.demos [options]``."""
    return script_main("arm-rod demos", __doc__, add_arguments, run_from_args, argv)


if __name__ == "__main__":
    raise SystemExit(main())
