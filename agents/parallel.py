"""One-step episodes (full-mode fitness evaluations) spread over worker processes.

Each worker holds its own env, made once; a batch of (reset seed, action) pairs is split
over the workers and the similarities come back in order, so that a search gets the
same numbers whatever the worker count (the env is deterministic given the seed). On
Linux the workers are forked from a process that has already built the env, and so
inherit its cached demonstration context (the target renders) instead of rebuilding it.
"""

from __future__ import annotations

import math
import multiprocessing
import sys
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from agents.common import contract_value, make_env

_WORKER_ENV = None


def _start_worker(env_id: str, env_kwargs: dict) -> None:
    global _WORKER_ENV
    _WORKER_ENV = make_env(env_id, env_kwargs)


def one_step_similarity(env, seed: int, action: np.ndarray) -> float:
    """``reset(seed)`` then one ``step(action)``: the similarity (0 if not finite)."""
    env.reset(seed=int(seed))
    info = env.step(action)[4]
    sim = float(contract_value(info, "similarity"))
    return sim if math.isfinite(sim) else 0.0


def _evaluate(job: tuple[int, np.ndarray]) -> float:
    return one_step_similarity(_WORKER_ENV, *job)


class EnvPool:
    """``workers`` processes, each with ``make_env(env_id, env_kwargs)``; ``map`` keeps the order."""

    def __init__(self, env_id: str, env_kwargs: dict, workers: int):
        if workers < 1:
            raise ValueError(f"workers must be >= 1, got {workers}")
        method = "fork" if sys.platform.startswith("linux") else "spawn"
        self.workers = int(workers)
        self._executor = ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context(method),
                                             initializer=_start_worker, initargs=(env_id, dict(env_kwargs)))

    def map(self, seeds: Sequence[int], actions: Sequence[np.ndarray]) -> list[float]:
        jobs = list(zip((int(s) for s in seeds), actions))
        chunk = max(1, math.ceil(len(jobs) / self.workers))
        return list(self._executor.map(_evaluate, jobs, chunksize=chunk))

    def close(self) -> None:
        self._executor.shutdown(cancel_futures=True)

    def __enter__(self) -> EnvPool:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
