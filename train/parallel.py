"""Independent jobs on Ray (local or a cluster) or in this process, with the same results.

Used by ``arm-rod grid`` (RL jobs) and ``arm-rod dagger`` (the labelled episodes of a DAgger
round or DART iteration). A job's outcome must depend only on its arguments: every worker
runs one thread (``OMP``/``MKL``/``NUMBA_NUM_THREADS=1`` in Ray's runtime environment; jobs
call :func:`arm_env.train.common.limit_threads` themselves), so ``backend="serial"`` and
``backend="ray"`` with any number of workers give identical results.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any

BACKENDS = ("serial", "ray")
WORKER_ENV = {v: "1" for v in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")}
"""Environment of every Ray worker: one thread each."""


@contextmanager
def ray_session(workers: int, address: str | None = None) -> Iterator[Any]:
    """The ``ray`` module, initialized: a local instance with ``workers`` CPUs, or the cluster
    at ``address``; shut down on exit if this call started it (an instance already running
    is used as it is).

    Raises:
        ValueError: ray is not installed.
    """
    try:
        import ray
    except ImportError:
        raise ValueError("--backend ray needs ray (pip install 'ray>=2.60'); or use "
                         "--backend serial") from None
    started = False
    if not ray.is_initialized():
        env = {"env_vars": dict(WORKER_ENV)}
        if address:
            ray.init(address=address, runtime_env=env, log_to_driver=False)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False,
                     runtime_env=env)
        started = True
    try:
        yield ray
    finally:
        if started:
            ray.shutdown()


def map_jobs(fn: Callable[[Any], Any], jobs: Sequence[Any], backend: str = "serial",
             workers: int = 2, address: str | None = None) -> list[Any]:
    """``[fn(job) for job in jobs]``, in order, in this process (``"serial"``) or as Ray
    tasks of one CPU each (``"ray"``; ``fn`` and the jobs must be picklable, as Ray ships
    them to its workers)."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; choose one of {list(BACKENDS)}")
    if backend == "serial" or not jobs:
        return [fn(job) for job in jobs]
    with ray_session(workers, address) as ray:
        remote = ray.remote(num_cpus=1, max_retries=0)(fn)
        return ray.get([remote.remote(job) for job in jobs])
