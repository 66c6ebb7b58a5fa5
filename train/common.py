"""Shared helpers of the training scripts: atomic writes, seeding, threads, env construction.

Every file the scripts in ``train/`` write goes through :func:`atomic_write` (write to a
temporary file in the destination folder, then ``os.replace``), so an interrupted run never
leaves a half-written model, table or figure behind.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from arm_env.atomic import atomic_write, write_text

ENV_ID = "ArmHoldingRod-v0"
REPO_ROOT = Path(__file__).resolve().parent.parent
"""The repository (the folder holding ``train/``; in an installed copy, the package's)."""
THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
"""Thread variables a process may set for itself and its children. ``NUMBA_NUM_THREADS`` is not
among them: numba refuses a change of it once its thread pool runs, so a running process uses
``numba.set_num_threads`` and only fresh worker processes set the variable."""


# ---------------------------------------------------------------------- atomic writes
def write_json(path: str | os.PathLike[str], data: Any) -> Path:
    """Write ``data`` as indented JSON to ``path`` atomically."""
    return write_text(path, json.dumps(data, indent=2, sort_keys=False, default=json_default)
                      + "\n")


def json_default(obj: Any) -> Any:
    """``json.dumps(default=...)`` for numpy scalars and arrays and paths."""
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serializable: {type(obj).__name__}")


def repo_path(path: str | os.PathLike[str]) -> str:
    """``path`` as results record it: relative to :data:`REPO_ROOT` (with ``/``) when it lies
    inside the repository, else as given, so a committed result names no folder of the
    machine that wrote it."""
    try:
        return Path(path).resolve().relative_to(REPO_ROOT).as_posix()
    except ValueError:
        return os.fspath(path)


def save_figure(fig: Any, path: str | os.PathLike[str], **kwargs: Any) -> Path:
    """Save a matplotlib figure atomically (format from ``path``'s suffix)."""
    fmt = Path(path).suffix.lstrip(".") or "png"
    return atomic_write(path, lambda p: fig.savefig(p, format=fmt, **kwargs))


# ---------------------------------------------------------------------- threads and seeds
def limit_threads(n: int = 1) -> None:
    """Use ``n`` threads in torch (if imported) and in children started after this call.

    torch's default of one thread per core collapses when anything else uses the CPU
    (docs/dependencies.md#torch: an Adam step went from 0.65 ms to 41.6 ms), so every script uses 1.
    """
    for var in THREAD_VARS:
        os.environ[var] = str(n)
    with contextlib.suppress(ImportError, ValueError):
        import numba

        numba.set_num_threads(min(n, numba.config.NUMBA_NUM_THREADS))
    try:
        import torch
    except ImportError:  # pragma: no cover - torch is a train extra
        return
    torch.set_num_threads(n)
    with contextlib.suppress(RuntimeError):  # only settable before first parallel work
        torch.set_num_interop_threads(n)


def episode_seed(seed: int, index: int) -> int:
    """Seed of episode ``index`` of a run seeded with ``seed`` (independent of workers)."""
    return int(np.random.SeedSequence([int(seed), int(index)]).generate_state(1)[0])


# ---------------------------------------------------------------------- environment
def make_env(**env_kwargs: Any) -> Any:
    """``gym.make(ArmHoldingRod-v0, **env_kwargs)`` (importing ``arm_env`` registers it)."""
    import gymnasium as gym

    import arm_env  # noqa: F401  (registers the environment)

    return gym.make(ENV_ID, **env_kwargs)


def env_dt(env: Any) -> float:
    """Control step ``dt`` [s] of an ArmHoldingRod environment (through wrappers)."""
    base = env.unwrapped
    for name in ("dt", "params"):
        val = getattr(base, name, None)
        if isinstance(val, (int, float)):
            return float(val)
        if val is not None and hasattr(val, "dt"):
            return float(val.dt)
    raise AttributeError("environment exposes neither .dt nor .params.dt")


def env_task(env: Any) -> Any:
    """The current :class:`arm_env.tasks.Task` of an ArmHoldingRod environment."""
    task = getattr(env.unwrapped, "task", None)
    if task is None:
        raise AttributeError("environment exposes no .task")
    return task


# ---------------------------------------------------------------------- command-line checks
def int_arg(min_value: int | None = None) -> Callable[[str], int]:
    """An argparse ``type``: an integer ``>= min_value`` (argparse names the flag on error)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
        if min_value is not None and value < min_value:
            raise argparse.ArgumentTypeError(f"must be an integer >= {min_value}, got {text!r}")
        return value

    return parse


def float_arg(low: float | None = None, high: float | None = None, *,
              low_open: bool = False, high_open: bool = False) -> Callable[[str], float]:
    """An argparse ``type``: a finite float in ``[low, high]`` (``low_open``/``high_open``
    exclude the ends); NaN and infinities are refused."""
    lo_txt = "" if low is None else f"{'>' if low_open else '>='} {low:g}"
    hi_txt = "" if high is None else f"{'<' if high_open else '<='} {high:g}"
    want = " and ".join(t for t in (lo_txt, hi_txt) if t)

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
        bad = not math.isfinite(value)
        bad = bad or (low is not None and (value <= low if low_open else value < low))
        bad = bad or (high is not None and (value >= high if high_open else value > high))
        if bad:
            raise argparse.ArgumentTypeError(
                f"must be a finite number{' ' + want if want else ''}, got {text!r}")
        return value

    return parse


def require_file(path: str | os.PathLike[str], what: str) -> Path:
    """``path`` as a :class:`Path` if it is a file; else a one-line error naming it."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{what} {path} not found")
    if not path.is_file():
        raise IsADirectoryError(f"{what} {path} is not a file")
    return path


def script_main(prog: str, doc: str | None, add_arguments: Any, run_from_args: Any,
                argv: Any = None) -> int:
    """``main(argv)`` of a training script: its parser (``add_arguments``), then
    ``run_from_args(args)`` (the same two functions ``arm-rod <command>`` uses)."""
    import argparse

    parser = argparse.ArgumentParser(prog=prog, description=doc,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(parser)
    return run_from_args(parser.parse_args(argv))
