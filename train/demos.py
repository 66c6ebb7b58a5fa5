"""Expert demonstrations: iLQR episodes over a seeded task distribution, as a Minari dataset.

``arm-rod demos --task reach_point --episodes 100`` (or ``python -m arm_env.train.demos``)

1. Episode ``i`` of a run with ``--seed s`` resets ``ArmHoldingRod-v0`` (``random_task=True``)
   with the seed ``SeedSequence([s, i])``: the environment draws the target, obstacle and
   start state from :func:`arm_env.tasks.sample_task` exactly as it does for any user.
2. The iLQR expert, :class:`arm_env.baselines.policy.ILQRPolicy` in closed loop, plans that
   task (:func:`arm_env.baselines.expert.solve_expert`, multi-start; or one iLQR solve from
   the tuned warm start with ``--search single``) and acts in the environment with its
   feedback law ``u_k = u*_k + K_k (x_k - x*_k)`` (4.8) (with no noise this is the optimal
   open-loop control), through :func:`arm_env.rollout.rollout_episode`. Every transition is
   recorded: observations (``N + 1``), actions, rewards, terminations, truncations and the
   infos of the reset and of each step. The same seed is replayed with zero torque rate for
   the zero-policy return.
3. All episodes become one Minari dataset (``minari.create_dataset_from_buffers`` with
   :class:`minari.data_collector.EpisodeBuffer` built from whole arrays; no ``DataCollector``,
   no jax) under ``$MINARI_DATASETS_PATH`` (default ``~/.minari/datasets``), e.g.
   ``arm/reach-point-expert-v0``. Its reference scores make Minari's normalized score the
   fraction of optimal: ``ref_min_score`` is the zero policy's mean return and
   ``ref_max_score`` the expert's mean return over the dataset's own episodes (Minari 0.5.4
   takes both numbers and then rolls nothing out itself), so
   ``minari.get_normalized_score(dataset, returns)`` is 0 for doing nothing and 1 for iLQR.
   The stored env spec has ``max_episode_steps = N`` (d3rlpy's ``get_minari`` needs it);
   ``requirements`` are the package's runtime requirements (all on PyPI) and
   ``code_permalink`` names the module, version and git commit that wrote the dataset.

``--env-id ArmRod-ReachPoint-v0`` (any RL-ready id) collects in that id as registered
(``dt = 1e-2``, goal observation): the dataset's actions are then the expert's torque rates
over the id's ``action_bound``, float32 in ``[-1, 1]``, exactly the actions the id executed.

Episodes run in parallel, one per task, on local processes (``--backend process``, the
default; each worker with 1 thread) or on Ray (``--backend ray``); the dataset depends only on
the seed, not on the backend or the number of workers.

**Atomicity.** The dataset is built in a hidden temporary root next to its destination and
renamed into place only once complete; ``--overwrite`` swaps out an existing one with
:func:`arm_env.atomic.replace_dir`, which keeps the old copy beside it until the new one is in
place, and the next run moves it back if a kill came between the two renames. An interrupted
run leaves no dataset and no half-written folder; a rerun starts clean (episodes are not
resumed: with the expert's speed a rerun costs the same as a resume).

**Faults.** Free space and the file-size limit are checked before the episodes are computed
and again before writing (from the episodes' arrays). The HDF5 file is written by a separate
process: h5py crashes (SIGSEGV) when it closes a file after a failed write (full disk,
``ulimit -f``), and a crash there costs only that process. Any write error ends the run with
one line naming the dataset, the folder and the cause, exit status 1, and the old dataset
unchanged. Worker processes exit as soon as their parent dies (``kill -9`` included) instead of
blocking on the pool's pipes forever.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import errno
import io
import json
import os
import re
import shutil
import signal
import sys
import threading
import time
import uuid
import warnings
from collections.abc import Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import numpy as np

from arm_env.atomic import recover_dir, recover_dirs, replace_dir
from arm_env.rollout import rollout_episode
from arm_env.train.common import (
    ENV_ID,
    THREAD_VARS,
    episode_seed,
    limit_threads,
    make_env,
    script_main,
)

TMP_PREFIX = ".arm-rod-tmp-"
DEFAULT_NAMESPACE = "arm"
SPACE_FACTOR = 1.3
"""HDF5 file size / bytes of the episodes' arrays: 1.27 measured (1000-step episodes)."""
SPACE_PER_EPISODE = 32 * 1024
"""HDF5 bytes per episode beyond its arrays (groups, attributes, chunk padding) [B]."""
SPACE_MARGIN = 1024 * 1024
"""Free space left over after the dataset: metadata files, namespace file [B]."""
WRITE_ERRNOS = (errno.ENOSPC, errno.EFBIG, errno.EDQUOT)
"""The errors of a write that ran out of room (disk, file-size limit, quota)."""


class DatasetWriteError(OSError):
    """Writing the dataset's files failed (no room, I/O error, the writer process died).

    ``str()`` is the one-line message alone; ``errno`` is the cause's (or ``None``).
    """

    def __init__(self, message: str, err: int | None = None) -> None:
        super().__init__(message)
        self.errno = err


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
        search: ``"expert"`` (multi-start best plan) or ``"single"`` (one iLQR solve from
            the tuned warm start), as :class:`arm_env.baselines.policy.ILQRPolicy` plans.
        overwrite: replace an existing dataset with the same id.
        progress: show a tqdm progress bar.
        env_id: ``ArmHoldingRod-v0`` (configured by the fields above), or an RL-ready id
            (:data:`arm_env.registration.RL_IDS`) used as registered: its task, ``dt`` and
            goal observation; the dataset's actions are then in its ``[-1, 1]`` space.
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
    env_id: str = ENV_ID

    def resolved_id(self) -> str:
        """The dataset id (explicit or the default for the task)."""
        return self.dataset_id or default_dataset_id(self.task)

    def env_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of ``gym.make(self.env_id)`` for the collecting environment (none
        for an RL-ready id: it is used as registered)."""
        if self.env_id != ENV_ID:
            return {}
        kwargs: dict[str, Any] = {"task": self.task, "random_task": True,
                                  "observation": self.observation}
        if self.dt is not None:
            kwargs["dt"] = self.dt
        if self.horizon is not None:
            kwargs["horizon"] = self.horizon
        return kwargs


def rl_task(env_id: str) -> str | None:
    """The task of the RL-ready id ``env_id``, current or retired (``None`` for any other
    id)."""
    from arm_env.registration import rl_id_task

    return rl_id_task(env_id)


def episode_steps(cfg: DemoConfig) -> int:
    """``N = horizon / dt``: the steps of each episode of ``cfg``'s environment."""
    import gymnasium as gym

    from arm_env.params import ArmParams

    kwargs = {**gym.spec(cfg.env_id).kwargs, **cfg.env_kwargs()}
    return int(ArmParams(**{k: kwargs[k] for k in ("dt", "horizon") if k in kwargs}).n_steps)


def dataset_spec(cfg: DemoConfig) -> Any:
    """The env spec stored with the dataset: ``cfg.env_id``'s with the collecting keywords and
    ``max_episode_steps = N`` (what offline-RL loaders such as d3rlpy's ``get_minari`` read;
    the environment still terminates itself on step ``N``, the ``TimeLimit`` fires on the
    same step)."""
    import gymnasium as gym

    import arm_env  # noqa: F401  (registers the ids)

    base = gym.spec(cfg.env_id)
    return dataclasses.replace(base, kwargs={**base.kwargs, **cfg.env_kwargs()},
                               max_episode_steps=episode_steps(cfg))


BASE_REQUIREMENTS = ("numpy>=1.24,<2.6", "gymnasium>=1.0,<2")
"""The runtime requirements of ``arm-holding-rod`` (pyproject.toml), used when the installed
package's metadata cannot be read."""


def dataset_requirements() -> list[str]:
    """Minari ``requirements``: the environment's runtime requirements, all on PyPI.

    They are the installed ``arm-holding-rod``'s base dependencies (no extras), or
    :data:`BASE_REQUIREMENTS`. ``arm-holding-rod`` itself is not listed: it is not on PyPI, so
    ``pip install`` of it would not resolve (the dataset's ``code_permalink`` names the
    package, version and commit instead). ``MinariDataset.recover_environment`` checks each
    entry against the installed version and only warns.
    """
    import importlib.metadata

    try:
        reqs = importlib.metadata.requires("arm-holding-rod") or []
    except importlib.metadata.PackageNotFoundError:
        reqs = []
    base = [r.replace(" ", "") for r in reqs if "extra" not in r]
    return base or list(BASE_REQUIREMENTS)


def code_permalink() -> str:
    """Minari ``code_permalink``: what wrote the dataset, as far as this copy can tell: the
    module, ``arm-holding-rod``'s version and, in a git checkout, its commit (``-dirty`` with
    uncommitted changes). The project has no public URL to link to."""
    import subprocess

    import arm_env

    text = f"arm_env.train.demos (arm-holding-rod {arm_env.__version__}"
    git = ["git", "-C", str(Path(__file__).resolve().parent.parent)]
    env = {**os.environ, "GIT_OPTIONAL_LOCKS": "0"}  # read-only: never take the index lock
    try:
        head = subprocess.run([*git, "rev-parse", "HEAD"], capture_output=True, text=True,
                              timeout=10, env=env)
        if head.returncode == 0 and head.stdout.strip():
            dirty = subprocess.run([*git, "diff", "--quiet", "HEAD", "--"],
                                   capture_output=True, timeout=30, env=env).returncode
            text += f", git {head.stdout.strip()}" + ("-dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        pass
    return text + ")"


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


class _ScaledExpert:
    """:class:`~arm_env.baselines.policy.ILQRPolicy` for an env with ``[-1, 1]`` actions (the
    RL-ready ids): the policy plans and acts in N·m/s on the env's own task and returns
    ``u / action_bound`` in the env's dtype (float32), exactly the action the env then
    executes. ILQRPolicy itself refuses a normalized action space, so it is given a view of
    the env whose action space is the torque rate."""

    def __init__(self, env: Any, **kwargs: Any) -> None:
        import gymnasium as gym

        from arm_env.baselines.policy import ILQRPolicy

        base = env.unwrapped
        self.bound = float(base.action_bound)
        self.dtype = env.action_space.dtype
        view = type("TorqueRateView", (), {})()
        view.unwrapped = base
        view.action_space = gym.spaces.Box(-self.bound, self.bound, (3,), np.float64)
        self.policy = ILQRPolicy(view, **kwargs)

    def plan_for(self, i: int = 0) -> Any:
        return self.policy.plan_for(i)

    def predict(self, observation: np.ndarray, state: Any = None,
                episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        u, state = self.policy.predict(observation, state, episode_start, deterministic)
        return np.clip(np.asarray(u) / self.bound, -1.0, 1.0).astype(self.dtype), state


def _is_normalized(env: Any) -> bool:
    """Whether ``env``'s actions are ``[-1, 1]`` scaled by ``action_bound``."""
    bound = getattr(env.unwrapped, "action_bound", None)
    high = np.asarray(env.action_space.high, dtype=float)
    return bound is not None and not np.allclose(high, bound) and np.allclose(high, 1.0)


def expert_episode(env_kwargs: dict[str, Any], seed: int, search: str = "expert",
                   env_id: str = ENV_ID) -> dict[str, Any]:
    """Run the iLQR expert (closed loop) and the zero policy on the task drawn by ``seed``.

    The expert is :class:`arm_env.baselines.policy.ILQRPolicy` in ``"closed_loop"`` mode: it
    plans the episode when it starts (``search="expert"``: the multi-start expert
    :func:`arm_env.baselines.expert.solve_expert`; ``"single"``: one iLQR solve from the tuned
    warm start, faster, possibly a worse local minimum) and acts with the plan's feedback law
    ``u_k = u*_k + K_k (x_k - x*_k)`` (4.8). Both episodes run through
    :func:`arm_env.rollout.rollout_episode` with the same reset seed. The env is
    ``gym.make(env_id, **env_kwargs)``; for an RL-ready id the recorded actions are the
    expert's torque rates over ``action_bound``, in ``[-1, 1]``.

    Returns:
        dict with ``observations`` (N+1, d), ``actions`` (N, 3), ``rewards`` (N),
        ``terminations``, ``truncations`` (N), ``infos`` (dict of (N+1, ...) arrays), ``seed``,
        ``expert_return``, ``zero_return``, ``solve_time`` (the plan's solver wall time [s])
        and ``ilqr_cost``.
    """
    import gymnasium as gym

    from arm_env.baselines.policy import ILQRPolicy

    if search not in ("expert", "single"):
        raise ValueError(f"unknown search {search!r}; choose 'expert' or 'single'")
    env = make_env(**env_kwargs) if env_id == ENV_ID else gym.make(env_id, **env_kwargs)
    try:
        cls = _ScaledExpert if _is_normalized(env) else ILQRPolicy
        expert = cls(env, mode="closed_loop", search=search)
        episode = rollout_episode(env, expert, seed=seed, record=True)
        plan = expert.plan_for(0)
        zero = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)
        zero_return = rollout_episode(env, lambda obs: zero, seed=seed).total_return
    finally:
        env.close()
    infos = _stack_infos(episode.infos)
    # J* of the instance, beside every step (Minari needs one info structure per step), so
    # info["episode_cost"] / infos["optimal_cost"] is the cost ratio J / J*
    infos["optimal_cost"] = np.full(len(episode.observations), float(plan.cost))
    return {
        "seed": seed,
        "observations": episode.observations,
        "actions": episode.actions,
        "rewards": episode.rewards,
        "terminations": episode.terminations,
        # an RL-ready id's TimeLimit fires on the horizon's terminal step: recorded as the
        # termination alone (offline-RL loaders such as d3rlpy refuse a step that is both)
        "truncations": episode.truncations & ~episode.terminations,
        "infos": infos,
        "expert_return": float(np.sum(episode.rewards)),
        "zero_return": zero_return,
        "solve_time": float(plan.time_s),
        "ilqr_cost": float(plan.cost),
    }


def exit_with_parent(poll_s: float = 1.0) -> None:
    """Make this child process (pool worker, writer) end with ``os._exit(1)`` once its parent dies.

    A spawned pool worker holds both ends of the pool's pipes, so it never sees EOF when its
    parent is killed: it blocks forever, reparented. A daemon thread waits on the parent's
    sentinel (``multiprocessing.parent_process()``, readable once the parent is gone) and,
    every ``poll_s`` seconds, checks ``os.getppid()`` (it changes on reparenting). On Linux
    ``PR_SET_PDEATHSIG`` also has the kernel send ``SIGKILL`` when the parent dies, which ends
    even a worker stuck in compiled code that holds the GIL. Does nothing in the main process.
    """
    import multiprocessing as mp

    parent = mp.parent_process()
    if parent is None:
        return
    if sys.platform.startswith("linux"):
        with contextlib.suppress(Exception):
            import ctypes

            pr_set_pdeathsig = 1
            ctypes.CDLL(None, use_errno=True).prctl(pr_set_pdeathsig, int(signal.SIGKILL))
    ppid = parent.pid
    sentinel = parent.sentinel

    def watch() -> None:
        from multiprocessing.connection import wait

        while os.getppid() == ppid:
            if sentinel is None:
                time.sleep(poll_s)
            elif wait([sentinel], timeout=poll_s):
                break
        os._exit(1)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


def _worker_init() -> None:
    """Process-pool initializer: one thread per worker (see :func:`common.limit_threads`); the
    worker exits when the parent dies (:func:`exit_with_parent`)."""
    exit_with_parent()
    limit_threads(1)


def _job(args: tuple[dict[str, Any], int, int, str, str]) -> tuple[int, dict[str, Any]]:
    env_kwargs, index, seed, search, env_id = args
    return index, expert_episode(env_kwargs, seed, search, env_id)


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


def _run_process(jobs: list[tuple[dict[str, Any], int, int, str, str]], workers: int,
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


def _run_ray(jobs: list[tuple[dict[str, Any], int, int, str, str]], workers: int,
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
    """Remove temporary build roots left by killed runs (their process no longer exists).

    A build root never holds the only copy of a dataset: the old dataset of an ``--overwrite``
    swap waits beside its destination (:func:`arm_env.atomic.replace_dir`), not in here. A
    root left by an earlier version of this script may still hold one (``old``, moved out of
    its destination): it goes back to its destination if that is free; a root whose ``old``
    can be neither restored nor identified is kept. Returns the removed roots.
    """
    removed = []
    for tmp in root.glob(TMP_PREFIX + "*"):
        try:
            pid = int(tmp.name[len(TMP_PREFIX):].split("-")[0])
        except ValueError:
            continue
        if _pid_alive(pid):
            continue
        legacy = tmp / "old"
        if legacy.is_dir() and not _restore_legacy_old(root, legacy):
            warnings.warn(f"kept {tmp}: it holds a dataset ({legacy}) that could not be "
                          f"identified or moved back", RuntimeWarning, stacklevel=2)
            continue
        shutil.rmtree(tmp, ignore_errors=True)
        removed.append(tmp)
    return removed


def _restore_legacy_old(root: Path, old: Path) -> bool:
    """Move the dataset ``old`` back to ``root / <its id>`` unless a dataset is there; return
    whether ``old`` may go (restored, or its destination holds a dataset)."""
    try:
        meta = json.loads((old / "data" / "metadata.json").read_text(encoding="utf-8"))
        dest = root / str(meta["dataset_id"])
    except (OSError, ValueError, KeyError, TypeError):
        return False
    if (dest / "data").is_dir():
        return True
    try:
        dest.parent.mkdir(parents=True, exist_ok=True)
        if dest.exists():
            dest.rmdir()  # an empty leftover folder only; anything else raises and keeps old
        os.replace(old, dest)
    except OSError:
        return False
    return True


def recover_swaps(root: Path) -> list[Path]:
    """Move back every dataset an ``--overwrite`` swap under ``root`` left aside when killed
    between its two renames (:func:`arm_env.atomic.recover_dirs` in each namespace folder).

    Returns the restored dataset folders.
    """
    restored: list[Path] = []
    if not root.is_dir():
        return restored
    for folder, dirs, _ in os.walk(root):
        restored += recover_dirs(folder)
        # descend into namespaces only: not into datasets (data/), hidden or temporary folders
        dirs[:] = [d for d in dirs if not d.startswith(".")
                   and not (Path(folder) / d / "data").is_dir()]
    return restored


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


# ---------------------------------------------------------------------- room for the files
def _array_bytes(ep: dict[str, Any]) -> int:
    arrays = [v for v in ep.values() if isinstance(v, np.ndarray)]
    arrays += [np.asarray(v) for v in ep.get("infos", {}).values()]
    return int(sum(a.nbytes for a in arrays))


def estimate_dataset_bytes(episodes: list[dict[str, Any]]) -> int:
    """Bytes the dataset of ``episodes`` takes on disk (an estimate from their arrays)."""
    return int(SPACE_FACTOR * sum(_array_bytes(ep) for ep in episodes)
               + SPACE_PER_EPISODE * len(episodes))


def estimate_config_bytes(cfg: DemoConfig) -> int:
    """Bytes the dataset of ``cfg`` will take, from one step of its environment (before any
    episode is computed; an episode that ends early takes less)."""
    if cfg.env_id == ENV_ID:
        env = make_env(**cfg.env_kwargs())
    else:
        import gymnasium as gym

        env = gym.make(cfg.env_id)
    try:
        obs, info0 = env.reset(seed=0)
        action = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)
        obs1, reward, terminated, truncated, info1 = env.step(action)
        n = int(env.unwrapped.params.n_steps)
    finally:
        env.close()
    one = _stack_infos([info0, info1])
    ep = {"observations": np.stack([obs, obs1]), "actions": action[None],
          "rewards": np.zeros(1), "terminations": np.zeros(1, bool),
          "truncations": np.zeros(1, bool), "infos": one}
    per_step = _array_bytes(ep) / 2  # two observations and infos, one action
    return int(SPACE_FACTOR * per_step * (n + 1) * cfg.episodes
               + SPACE_PER_EPISODE * cfg.episodes)


def _existing_parent(path: Path) -> Path:
    while not path.exists() and path.parent != path:
        path = path.parent
    return path


def _file_size_limit() -> int | None:
    """The soft ``RLIMIT_FSIZE`` (``ulimit -f``) in bytes, ``None`` if unlimited or unknown."""
    try:
        import resource
    except ImportError:  # pragma: no cover - not on Windows
        return None
    soft = resource.getrlimit(resource.RLIMIT_FSIZE)[0]
    return None if soft == resource.RLIM_INFINITY else int(soft)


def _mb(n: float) -> str:
    return f"{n / 1e6:.3g} MB"


def check_space(root: Path, need: int, dataset_id: str) -> None:
    """Raise :class:`DatasetWriteError` (``ENOSPC`` / ``EFBIG``) if ``need`` bytes (plus
    :data:`SPACE_MARGIN`) do not fit under ``root``, or one file of ``need`` bytes exceeds the
    file-size limit (``ulimit -f``)."""
    free = shutil.disk_usage(_existing_parent(root)).free
    if free < need + SPACE_MARGIN:
        raise DatasetWriteError(
            f"no room for Minari dataset {dataset_id!r} under {root}: it needs about "
            f"{_mb(need + SPACE_MARGIN)}, {_mb(free)} free; nothing was written", errno.ENOSPC)
    limit = _file_size_limit()
    if limit is not None and limit < need:
        raise DatasetWriteError(
            f"Minari dataset {dataset_id!r} (about {_mb(need)}) exceeds the file-size limit "
            f"(ulimit -f) of {_mb(limit)} under {root}; raise it or write fewer episodes; "
            f"nothing was written", errno.EFBIG)


# ---------------------------------------------------------------------- the writer process
def _write_files(tmp_root: Path, dataset_id: str, episodes: list[dict[str, Any]], spec: Any,
                 ref_min_score: float, ref_max_score: float, description: str) -> None:
    """Write the Minari dataset under the datasets root ``tmp_root`` (in the writer process)."""
    from minari import create_dataset_from_buffers

    with _minari_root(tmp_root), warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        create_dataset_from_buffers(
            dataset_id, _episode_buffers(episodes), env=spec,
            algorithm_name="iLQR closed loop (arm_env.baselines.ilqr)",
            author="ArmHoldingRod contributors", author_email="n/a",
            code_permalink=code_permalink(),
            ref_min_score=ref_min_score, ref_max_score=ref_max_score,
            num_episodes_average_score=len(episodes), description=description,
            requirements=dataset_requirements())


def _errno_of(exc: BaseException) -> int | None:
    """The errno of an ``OSError``, or the ``errno = N`` that HDF5 writes into its messages."""
    if isinstance(exc, OSError) and exc.errno:
        return int(exc.errno)
    found = re.search(r"errno = (\d+)", str(exc))
    return int(found.group(1)) if found else None


def _report(exc: BaseException) -> tuple[Any, ...]:
    """``("error", errno, first line, file)`` of an exception, for the parent (an interrupt
    is ``("interrupted",)``)."""
    if isinstance(exc, KeyboardInterrupt):
        return ("interrupted",)
    text = " ".join(str(exc).split())
    found = re.search(r"filename = '([^']*)'", text)
    filename = found.group(1) if found else getattr(exc, "filename", None)
    return ("error", _errno_of(exc), f"{type(exc).__name__}: {text[:300]}",
            None if filename is None else str(filename))


def _writer_main(conn: Any, tmp_root: str, payload: dict[str, Any]) -> None:
    """Body of the writer process: write, then send ``("ok",)`` or :func:`_report`'s tuple.

    h5py reports a failed write (full disk, file-size limit) while it unwinds and then crashes
    inside HDF5 when it closes the file. The first such report (``sys.unraisablehook``) is
    sent to the parent at once and the process leaves with ``os._exit`` before the crash.
    What the write prints to ``sys.stderr`` is held back and shown only if it succeeds (the
    parent prints the one line of a failure).
    """
    exit_with_parent()
    stderr, held = sys.stderr, io.StringIO()

    def fail(exc: BaseException) -> None:
        with contextlib.suppress(Exception):
            conn.send(_report(exc))
        os._exit(3)  # no finalizers: h5py may crash closing a file after an error

    def on_unraisable(unraisable: Any) -> None:
        exc = unraisable.exc_value
        if exc is not None and ("write failed" in str(exc) or _errno_of(exc) in WRITE_ERRNOS):
            fail(exc)
        sys.__unraisablehook__(unraisable)

    sys.unraisablehook = on_unraisable
    sys.stderr = held
    try:
        _write_files(Path(tmp_root), **payload)
    except BaseException as exc:  # reported to the parent, which raises
        fail(exc)
    sys.stderr = stderr
    stderr.write(held.getvalue())
    conn.send(("ok",))
    conn.close()


def _fork_is_safe() -> bool:
    """Whether the writer may be forked: not once Ray is loaded in this process. A Ray
    driver's native threads (gRPC, its core worker) do not survive a fork, even after
    ``ray.shutdown()``; a child forked from a process that had run Ray was seen to die with
    SIGSEGV. Other threads of the parent (tqdm's monitor) are not run by the child."""
    return "ray" not in sys.modules


def _writer_context() -> Any:
    """``fork`` on Linux when :func:`_fork_is_safe` (the writer shares the episodes without a
    copy and starts in milliseconds; it runs only minari, h5py and the environment's
    constructor), ``spawn`` otherwise (a second or two to start)."""
    import multiprocessing as mp

    if (sys.platform.startswith("linux") and "fork" in mp.get_all_start_methods()
            and _fork_is_safe()):
        return mp.get_context("fork")
    return mp.get_context("spawn")


def _write_isolated(tmp_root: Path, payload: dict[str, Any]
                    ) -> tuple[int | None, str, str | None] | None:
    """Run :func:`_write_files` in a child process; ``None`` on success, else the errno (or
    ``None``), one line saying what went wrong and the file it happened in (or ``None``). An
    interrupt kills the child."""
    ctx = _writer_context()
    recv, send = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_writer_main, args=(send, str(tmp_root), payload),
                       name="arm-rod-demos-writer")
    message: tuple[Any, ...] | None = None
    try:
        proc.start()
        send.close()
        with contextlib.suppress(EOFError):
            message = recv.recv()
        proc.join()
    except BaseException:
        if proc.pid is not None:
            proc.kill()
            proc.join()
        raise
    finally:
        recv.close()
    if message == ("ok",) and proc.exitcode == 0:
        return None
    if message == ("interrupted",):
        raise KeyboardInterrupt
    if message is not None and message[0] == "error":
        return message[1], message[2], message[3]
    code = proc.exitcode
    how = (f"signal {signal.Signals(-code).name}" if code is not None and code < 0
           else f"exit status {code}")
    hint = ("" if ctx.get_start_method() == "fork" else
            " (it was spawned, not forked: a script that writes datasets then must guard its"
            " top level with `if __name__ == '__main__':`)")
    return None, f"the writer process died ({how}) without a report{hint}", None


def write_dataset(cfg: DemoConfig, episodes: list[dict[str, Any]]) -> Path:
    """Write ``episodes`` as the Minari dataset ``cfg.resolved_id()``, atomically.

    The files are written by a separate process into a temporary root, then swapped in with
    :func:`arm_env.atomic.replace_dir`. Room for them is checked first (:func:`check_space`).

    Returns:
        the dataset's folder.

    Raises:
        FileExistsError: the dataset exists and ``cfg.overwrite`` is not set.
        DatasetWriteError: no room, or writing failed; the old dataset (if any) is unchanged.
    """
    from minari.dataset.minari_dataset import parse_dataset_id

    dataset_id = cfg.resolved_id()
    namespace = parse_dataset_id(dataset_id)[0]
    root = datasets_root()
    final = root / dataset_id
    recover_dir(final)
    if final.exists() and not cfg.overwrite:
        raise FileExistsError(_exists_message(dataset_id, final))
    n_steps = int(sum(len(ep["rewards"]) for ep in episodes))
    assert n_steps > 0
    need = estimate_dataset_bytes(episodes)
    check_space(root, need, dataset_id)
    spec = dataset_spec(cfg)
    expert = float(np.mean([ep["expert_return"] for ep in episodes]))
    zero = float(np.mean([ep["zero_return"] for ep in episodes]))
    description = (
        f"{len(episodes)} iLQR expert episodes (closed loop) of {cfg.env_id}, task "
        f"{cfg.task!r}, random task instances (seed {cfg.seed}; episode i resets with "
        f"SeedSequence([seed, i])), {cfg.observation!r} observations. Reward = -(3.5) cost "
        f"per step. ref_min_score = zero policy mean return ({zero:.4g}), ref_max_score = "
        f"expert mean return ({expert:.4g}): normalized score = fraction of optimal.")
    tmp_root = root / f"{TMP_PREFIX}{os.getpid()}-{uuid.uuid4().hex[:8]}"
    kept = "the existing dataset is unchanged" if final.exists() else "nothing was written"
    try:
        failure = _write_isolated(tmp_root, {
            "dataset_id": dataset_id, "episodes": episodes, "spec": spec,
            "ref_min_score": zero, "ref_max_score": expert, "description": description})
        if failure is not None:
            raise DatasetWriteError(_failure_message(dataset_id, final, need, *failure)
                                    + f"; {kept}", failure[0])
        _ensure_namespace(namespace)
        final.parent.mkdir(parents=True, exist_ok=True)
        if final.exists() and not cfg.overwrite:  # written by another run meanwhile
            raise FileExistsError(_exists_message(dataset_id, final))
        replace_dir(tmp_root / dataset_id, final)
    finally:
        shutil.rmtree(tmp_root, ignore_errors=True)
    return final


def _failure_message(dataset_id: str, final: Path, need: int, err: int | None, detail: str,
                     filename: str | None) -> str:
    """One line on a failed write: the dataset, its destination, the cause, the file."""
    where = [f"in {filename}"] if filename else []
    if err in (errno.ENOSPC, errno.EDQUOT):
        free = shutil.disk_usage(_existing_parent(final.parent)).free
        where.append(f"about {_mb(need)} needed, {_mb(free)} free")
    elif err == errno.EFBIG:
        limit = _file_size_limit()
        where.append(f"about {_mb(need)} needed"
                     + (f", file-size limit (ulimit -f) {_mb(limit)}" if limit else ""))
    elif err is None:  # no report (h5py's crash): say so if room was short
        free = shutil.disk_usage(_existing_parent(final.parent)).free
        limit = _file_size_limit()
        if free < need + SPACE_MARGIN:
            where.append(f"probably a full disk: about {_mb(need)} needed, {_mb(free)} free")
        elif limit is not None and limit < need:
            where.append(f"probably the file-size limit (ulimit -f) of {_mb(limit)}: about "
                         f"{_mb(need)} needed")
    cause = f"[Errno {err}] {os.strerror(err)}" if err else detail
    return (f"cannot write Minari dataset {dataset_id!r} to {final}: {cause}"
            + (f" ({'; '.join(where)})" if where else ""))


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
    if cfg.env_id != ENV_ID:
        from arm_env.registration import RL_IDS

        task = rl_task(cfg.env_id)
        if task is None:
            raise ValueError(f"unknown env id {cfg.env_id!r}; choose {ENV_ID} or one of "
                             f"{list(RL_IDS.values())}")
        if cfg.task != task:
            raise ValueError(f"{cfg.env_id} is task {task!r}, not {cfg.task!r}")
        fixed = [f"--{name}" for name, val in (("dt", cfg.dt), ("horizon", cfg.horizon))
                 if val is not None]
        if cfg.observation != "goal":
            fixed.append("--observation state")
        if fixed:
            raise ValueError(f"{cfg.env_id} is used as registered (goal observation, dt = "
                             f"1e-2, horizon 1 s); drop {', '.join(fixed)} or use {ENV_ID}")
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
    root = datasets_root()
    recover_swaps(root)
    clean_stale_tmp(root)
    validate(cfg)
    check_space(root, estimate_config_bytes(cfg), cfg.resolved_id())
    workers = max(1, min(cfg.workers or os.cpu_count() or 1, cfg.episodes))
    env_kwargs = cfg.env_kwargs()
    jobs = [(env_kwargs, i, episode_seed(cfg.seed, i), cfg.search, cfg.env_id)
            for i in range(cfg.episodes)]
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
    parser.add_argument("--task", default=None,
                        help=f"task variant: {', '.join(TASK_NAMES)} (default {d.task}, or "
                             f"the task of --env-id)")
    parser.add_argument("--env-id", default=ENV_ID,
                        help=f"collecting env: {ENV_ID} (default; --task/--dt/--horizon/"
                             f"--observation configure it) or an RL-ready id such as "
                             f"ArmRod-ReachPoint-v0 (used as registered; actions in [-1, 1])")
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
    return parser


def config_from_args(args: argparse.Namespace) -> DemoConfig:
    """Build a :class:`DemoConfig` from parsed arguments."""
    task = args.task or rl_task(args.env_id) or DemoConfig.task
    return DemoConfig(task=task, env_id=args.env_id, episodes=args.episodes, seed=args.seed,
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
    except OSError as exc:  # no room, a failed write, an unwritable folder
        print(f"arm-rod demos: error: {exc}", file=sys.stderr)
        return 1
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
