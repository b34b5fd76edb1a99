"""Forked maps: the serial loop's results in its order, and serial where forking is not possible."""

from __future__ import annotations

import multiprocessing
import os

import pytest

from percussion_gym import parallel
from percussion_gym.errors import PercussionGymError


def test_fork_map_gives_the_serial_results_in_order_from_other_processes():
    data = {"offset": 7}  # held by the parent, inherited by the workers (nothing pickled in)

    def task(i):
        return i * i + data["offset"], os.getpid()

    results = parallel.fork_map(task, 9, workers=2)
    assert [value for value, _ in results] == [i * i + 7 for i in range(9)]
    assert os.getpid() not in {pid for _, pid in results}  # computed in the workers


def test_one_worker_or_one_task_runs_here():
    assert parallel.fork_map(lambda i: os.getpid(), 3, workers=1) == [os.getpid()] * 3
    assert parallel.fork_map(lambda i: os.getpid(), 1, workers=2) == [os.getpid()]
    assert parallel.fork_map(lambda i: i, 0, workers=2) == []


def test_a_task_that_fails_raises_its_error_here():
    def task(i):
        if i == 3:
            raise ValueError("task 3 broke")
        return i

    with pytest.raises(ValueError, match="task 3 broke"):
        parallel.fork_map(task, 5, workers=2)


def test_a_nested_map_runs_serially_inside_a_worker():
    def inner(i):
        return os.getpid()

    def outer(i):
        pids = parallel.fork_map(inner, 2, workers=2)
        return pids == [os.getpid()] * 2

    assert parallel.fork_map(outer, 2, workers=2) == [True, True]


def test_workers_are_capped_by_the_variable_and_the_tasks(monkeypatch):
    monkeypatch.setattr(parallel, "available_cpus", lambda: 8)
    monkeypatch.delenv(parallel.WORKERS_VARIABLE, raising=False)
    assert parallel.default_workers(100) == 8 and parallel.default_workers(3) == 3
    monkeypatch.setenv(parallel.WORKERS_VARIABLE, "2")
    assert parallel.default_workers(100) == 2
    for bad in ("0", "two"):
        monkeypatch.setenv(parallel.WORKERS_VARIABLE, bad)
        with pytest.raises(PercussionGymError, match=parallel.WORKERS_VARIABLE):
            parallel.default_workers(4)
    with pytest.raises(PercussionGymError, match="workers must be >= 1"):
        parallel.fork_map(lambda i: i, 2, workers=0)


def _daemon_default_workers(queue):
    queue.put(parallel.default_workers(4))


def test_a_daemonic_process_does_not_fork():
    # a SubprocVecEnv worker is daemonic: it may not have children
    context = multiprocessing.get_context("fork")
    queue = context.Queue()
    child = context.Process(target=_daemon_default_workers, args=(queue,), daemon=True)
    child.start()
    child.join(30)
    assert queue.get(timeout=5) == 1


_POOL_STATE: dict = {}


def _set_up(offset: int) -> None:
    _POOL_STATE["offset"] = offset  # once per worker


def _job(x: int) -> tuple[int, int]:
    return x + _POOL_STATE["offset"], os.getpid()


def test_a_worker_pool_sets_each_worker_up_once_and_keeps_the_order(monkeypatch):
    monkeypatch.delenv(parallel.WORKERS_VARIABLE, raising=False)
    with parallel.WorkerPool(2, _set_up, (100,)) as pool:
        first = pool.map(_job, list(range(7)))
        again = pool.map(_job, [5, 3])
    assert [v for v, _ in first] == [100 + x for x in range(7)] and [v for v, _ in again] == [105, 103]
    assert os.getpid() not in {pid for _, pid in first + again}
    monkeypatch.setenv(parallel.WORKERS_VARIABLE, "1")  # the one cap of every pool
    with parallel.WorkerPool(3, _set_up, (0,)) as pool:
        assert pool.workers == 1 and len({pid for _, pid in pool.map(_job, list(range(4)))}) == 1
    with pytest.raises(ValueError, match="workers must be >= 1"):
        parallel.WorkerPool(0, _set_up, (0,))
