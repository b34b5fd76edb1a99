"""One-step episodes (full-mode fitness evaluations) spread over workers.

Each worker holds its own env, made once; a batch of (reset seed, action) pairs is split
over the workers and the similarities come back in order, so that a search gets the
same numbers whatever the worker count or backend (the env is deterministic given the
seed). Backends (:func:`make_pool`): ``serial`` (no pool), ``process`` (:class:`EnvPool`, a
:class:`percussion_gym.parallel.WorkerPool`: on Linux forked from a process that has already
built the env, so the workers inherit its cached demonstration context instead of
rebuilding it) and ``ray`` (:class:`RayEnvPool`: Ray actors on this machine or a cluster;
each builds its own env).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from agents.env_making import make_env
from agents.episodes import contract_value
from percussion_gym.parallel import WorkerPool

_WORKER_ENV = None


def _start_worker(env_id: str, env_kwargs: dict) -> None:
    global _WORKER_ENV
    _WORKER_ENV = make_env(env_id, env_kwargs)


def one_step_similarity(env, seed: int, action: np.ndarray, per_window: bool = False):
    """``reset(seed)`` then one ``step(action)``: the similarity (0 if not finite); with
    ``per_window``, the pair (similarity, each window's own similarity: an array, 0 where
    not finite)."""
    env.reset(seed=int(seed))
    info = env.step(action)[4]
    sim = float(contract_value(info, "similarity"))
    sim = sim if math.isfinite(sim) else 0.0
    if per_window:
        sims = np.asarray(env.unwrapped.last_window_similarities, dtype=float)
        return sim, np.where(np.isfinite(sims), sims, 0.0)
    return sim


def _evaluate(job: tuple[int, np.ndarray, bool]):
    return one_step_similarity(_WORKER_ENV, *job)


class EnvPool:
    """``workers`` processes, each with ``make_env(env_id, env_kwargs)``; ``map`` keeps the order."""

    def __init__(self, env_id: str, env_kwargs: dict, workers: int):
        self._pool = WorkerPool(workers, _start_worker, (env_id, dict(env_kwargs)))
        self.workers = self._pool.workers

    def map(self, seeds: Sequence[int], actions: Sequence[np.ndarray], per_window: bool = False) -> list:
        return self._pool.map(_evaluate, [(int(s), a, per_window) for s, a in zip(seeds, actions)])

    def close(self) -> None:
        self._pool.close()

    def __enter__(self) -> EnvPool:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class RayEnvPool:
    """``workers`` Ray actors, each with ``make_env(env_id, env_kwargs)``; ``map`` keeps the order."""

    def __init__(self, env_id: str, env_kwargs: dict, workers: int, address: str | None = None):
        import ray

        from agents.ray_vec_env import DEFAULT_TIMEOUT_S, connect

        if workers < 1:
            raise ValueError(f"workers must be >= 1, got {workers}")
        connect(address)
        self.timeout_s = DEFAULT_TIMEOUT_S
        remote = ray.remote(num_cpus=1)(_RayEvaluator)
        self._actors = [remote.remote(env_id, dict(env_kwargs)) for _ in range(int(workers))]

    def map(self, seeds: Sequence[int], actions: Sequence[np.ndarray], per_window: bool = False) -> list:
        import ray

        jobs = [(int(s), a, per_window) for s, a in zip(seeds, actions)]
        chunk = max(1, math.ceil(len(jobs) / len(self._actors)))
        parts = [jobs[k : k + chunk] for k in range(0, len(jobs), chunk)]
        refs = [actor.evaluate.remote(part) for actor, part in zip(self._actors, parts)]
        return [value for part in ray.get(refs, timeout=self.timeout_s) for value in part]

    def close(self) -> None:
        import ray

        for actor in self._actors:
            ray.kill(actor)

    def __enter__(self) -> RayEnvPool:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class _RayEvaluator:
    """The remote side of :class:`RayEnvPool`."""

    def __init__(self, env_id: str, env_kwargs: dict):
        self.env = make_env(env_id, env_kwargs)

    def evaluate(self, jobs: Sequence[tuple[int, np.ndarray, bool]]) -> list:
        return [one_step_similarity(self.env, *job) for job in jobs]


POOL_BACKENDS = ("serial", "process", "ray")


def make_pool(backend: str, env_id: str, env_kwargs: dict, workers: int, address: str | None = None):
    """None (serial), an :class:`EnvPool` or a :class:`RayEnvPool` of ``workers``."""
    if backend not in POOL_BACKENDS:
        raise ValueError(f"backend must be one of {POOL_BACKENDS}, got {backend!r}")
    if backend == "serial":
        return None
    if backend == "process":
        return EnvPool(env_id, env_kwargs, workers)
    return RayEnvPool(env_id, env_kwargs, workers, address)
