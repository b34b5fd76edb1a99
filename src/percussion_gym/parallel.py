"""Work spread over this machine's cores by forked processes, in two forms with one
worker setting:

* :func:`fork_map`: independent pieces of one computation (a target's renders, the
  reference states' zero-action episodes), each task an index;
* :class:`WorkerPool`: processes that live across calls, each set up once (a search's
  envs, :mod:`agents.env_pools`), mapping jobs in order.

Forked workers inherit everything the parent has built (the demonstration, its GP,
the MuJoCo models), so a task is just an index: nothing is pickled on the way in, only
the results on the way out. Results come back in index order and are the same numbers
the serial loop gives (each task must be a pure function of its index and what the
parent holds). The serial loop runs instead where forking is not possible or not wise:
one worker, one task, no ``fork`` (Windows; macOS is left serial too, where forking a
process that has loaded system frameworks is unsafe), or inside a daemonic process (a
SubprocVecEnv worker, which may not have children). A Ray actor or task uses the CPUs Ray
gave it (one, for the vec env's and the pools' actors).

``PERCUSSION_GYM_WORKERS`` (an integer >= 1) caps the workers of both, for every caller,
e.g. 1 on a cluster node whose cores are already given to other jobs.
"""

from __future__ import annotations

import math
import multiprocessing
import os
import sys
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import TypeVar

from percussion_gym.errors import PercussionGymError

T = TypeVar("T")
WORKERS_VARIABLE = "PERCUSSION_GYM_WORKERS"

_TASK: Callable | None = None  # the forked workers' task (inherited, never pickled)


def available_cpus() -> int:
    """The CPUs this process may run on (its affinity mask where the OS has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def ray_assigned_cpus() -> int | None:
    """The CPUs Ray gave this process, when it is a Ray task or actor (None elsewhere): an
    actor of ``num_cpus=1`` builds serially instead of forking onto its neighbours' cores."""
    ray = sys.modules.get("ray")  # only if the process uses Ray already
    if ray is None or not ray.is_initialized():
        return None
    try:
        cpus = ray.get_runtime_context().get_assigned_resources().get("CPU")
    except AssertionError:  # the driver, which Ray gives no resources
        return None
    return None if cpus is None else max(1, int(cpus))


def can_fork() -> bool:
    """Whether :func:`fork_map` may fork here (Linux, and not a daemonic process)."""
    return sys.platform.startswith("linux") and not multiprocessing.current_process().daemon


def default_workers(n_tasks: int) -> int:
    """Workers for ``n_tasks`` tasks: one per available CPU (in a Ray worker: per CPU Ray
    gave it), at most one per task, at most ``PERCUSSION_GYM_WORKERS``; 1 where
    :func:`can_fork` says no."""
    if not can_fork():
        return 1
    workers = available_cpus()
    granted = ray_assigned_cpus()
    if granted is not None:
        workers = min(workers, granted)
    return max(1, min(workers, worker_cap() or workers, int(n_tasks)))


def worker_cap() -> int | None:
    """``PERCUSSION_GYM_WORKERS``, the cap on every pool's workers (None: not set)."""
    cap = os.environ.get(WORKERS_VARIABLE)
    if cap is None:
        return None
    try:
        value = int(cap)
    except ValueError:
        raise PercussionGymError(f"{WORKERS_VARIABLE} must be an integer >= 1, got {cap!r}") from None
    if value < 1:
        raise PercussionGymError(f"{WORKERS_VARIABLE} must be an integer >= 1, got {cap!r}")
    return value


def _run_task(index: int):
    return _TASK(index)


def fork_map(task: Callable[[int], T], n_tasks: int, workers: int | None = None) -> list[T]:
    """``[task(0), ..., task(n_tasks - 1)]``, computed by ``workers`` forked processes
    (default :func:`default_workers`); serially when that is 1 or forking is not possible."""
    global _TASK
    n_tasks = int(n_tasks)
    workers = default_workers(n_tasks) if workers is None else int(workers)
    if workers < 1:
        raise PercussionGymError(f"workers must be >= 1, got {workers}")
    workers = min(workers, n_tasks)
    if workers <= 1 or not can_fork():
        return [task(i) for i in range(n_tasks)]
    if _TASK is not None:  # a task that itself forks: its workers would replace ours
        return [task(i) for i in range(n_tasks)]
    _TASK = task
    try:
        with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("fork")) as pool:
            return list(pool.map(_run_task, range(n_tasks)))
    finally:
        _TASK = None


class WorkerPool:
    """``workers`` processes (at most ``PERCUSSION_GYM_WORKERS``), each set up once by
    ``initializer(*initargs)`` and kept across calls; :meth:`map` spreads jobs over them in
    even chunks and returns the results in order. Forked on Linux (the workers inherit what
    the parent has built), spawned elsewhere (``initializer`` and ``initargs`` must pickle)."""

    def __init__(self, workers: int, initializer: Callable, initargs: tuple = ()):
        if int(workers) < 1:
            raise ValueError(f"workers must be >= 1, got {workers}")
        self.workers = min(int(workers), worker_cap() or int(workers))
        method = "fork" if sys.platform.startswith("linux") else "spawn"
        self._executor = ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context(method),
                                             initializer=initializer, initargs=tuple(initargs))

    def map(self, fn: Callable, jobs: Sequence) -> list:
        """``[fn(job) for job in jobs]`` in the workers (``fn`` a module-level function)."""
        chunk = max(1, math.ceil(len(jobs) / self.workers))
        return list(self._executor.map(fn, jobs, chunksize=chunk))

    def close(self) -> None:
        self._executor.shutdown(cancel_futures=True)

    def __enter__(self) -> WorkerPool:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
