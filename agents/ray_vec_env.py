"""A Stable-Baselines3 VecEnv whose envs live in Ray actors, on one machine or a cluster.

``RayVecEnv(env_fns, n_workers)`` spreads the envs over ``n_workers`` actors (one CPU each,
``cpus_per_worker``; default one env per actor; more workers than the cluster's CPUs is an error,
not a wait). It behaves as SubprocVecEnv does: ``seed`` / ``reset`` /
``step`` with the automatic reset and ``terminal_observation`` / ``TimeLimit.truncated``
in the infos, ``get_attr``, ``set_attr``, ``env_method``, ``env_is_wrapped``, ``close``;
VecNormalize, VecMonitor and SB3's checkpoints wrap it unchanged. A step sends one task
per actor (its envs' actions) and waits for all of them.

A worker that dies (its process killed, a node lost) or an env that raises ends the call
with :class:`RayWorkerError` naming the worker and the env indices; no call waits longer
than ``timeout_s`` (making the envs: ``start_timeout_s``). Needs the ``ray`` extra; ``ray.init(address=...)`` joins a cluster
(``connect``), otherwise a local Ray starts with this machine's CPUs.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

DEFAULT_TIMEOUT_S = 600.0  # one call (a step of every env, a reset) waits at most this long


class RayWorkerError(RuntimeError):
    """A Ray worker died, timed out or raised while serving its envs."""


def connect(address: str | None = None, num_cpus: int | None = None) -> None:
    """``ray.init`` once: join the cluster at ``address`` (``ray start --head`` prints it;
    "auto" finds a local one), else start a local Ray (``num_cpus``: default all)."""
    import ray

    if ray.is_initialized():
        return
    options: dict[str, Any] = {"include_dashboard": False, "logging_level": "ERROR"}
    if address:
        ray.init(address=address, **options)
    else:
        ray.init(num_cpus=num_cpus, **options)


class EnvWorker:
    """The envs of one actor (the remote side of :class:`RayVecEnv`)."""

    def __init__(self, env_fns: Sequence[Callable[[], gym.Env]]):
        self.envs = [fn() for fn in env_fns]

    def spaces(self):
        return self.envs[0].observation_space, self.envs[0].action_space

    def reset(self, seeds: Sequence[int | None], options: Sequence[dict]) -> list[tuple]:
        out = []
        for env, seed, option in zip(self.envs, seeds, options):
            out.append(env.reset(seed=seed, **({"options": option} if option else {})))
        return out

    def step(self, actions) -> list[tuple]:
        out = []
        for env, action in zip(self.envs, actions):
            obs, reward, terminated, truncated, info = env.step(action)
            done = terminated or truncated
            info["TimeLimit.truncated"] = truncated and not terminated
            reset_info = {}
            if done:  # as SubprocVecEnv: keep the last observation, start the next episode
                info["terminal_observation"] = obs
                obs, reset_info = env.reset()
            out.append((obs, reward, done, info, reset_info))
        return out

    def call(self, local: Sequence[int], what: str, name: str, args: tuple = (), kwargs: dict | None = None):
        results = []
        for i in local:
            env = self.envs[i]
            if what == "get_attr":
                results.append(env.get_wrapper_attr(name))
            elif what == "set_attr":
                results.append(setattr(env, name, args[0]))
            elif what == "env_method":
                results.append(env.get_wrapper_attr(name)(*args, **(kwargs or {})))
            elif what == "has_attr":
                results.append(hasattr(env, name) or _has_wrapper_attr(env, name))
            elif what == "is_wrapped":
                from stable_baselines3.common.env_util import is_wrapped

                results.append(is_wrapped(env, args[0]))
            elif what == "render":
                results.append(env.render())
        return results

    def close(self) -> None:
        for env in self.envs:
            env.close()


def _has_wrapper_attr(env, name: str) -> bool:
    try:
        env.get_wrapper_attr(name)
    except AttributeError:
        return False
    return True


class RayVecEnv(VecEnv):
    """``env_fns`` over ``n_workers`` Ray actors (default: one env each); see the module docstring."""

    def __init__(self, env_fns: Sequence[Callable[[], gym.Env]], n_workers: int | None = None, *,
                 address: str | None = None, timeout_s: float = DEFAULT_TIMEOUT_S, cpus_per_worker: float = 1.0,
                 start_timeout_s: float = DEFAULT_TIMEOUT_S):
        import ray

        if not env_fns:
            raise ValueError("RayVecEnv needs at least one env")
        n_workers = len(env_fns) if n_workers is None else int(n_workers)
        if not 1 <= n_workers <= len(env_fns):
            raise ValueError(f"n_workers must be in [1, {len(env_fns)}] (one env at least each), got {n_workers}")
        connect(address)
        cpus = float(ray.cluster_resources().get("CPU", 0.0))
        if n_workers * cpus_per_worker > cpus + 1e-9:  # Ray would wait for CPUs that never come
            raise ValueError(f"{n_workers} workers of {cpus_per_worker:g} CPU need {n_workers * cpus_per_worker:g} CPUs; "
                             f"the Ray cluster has {cpus:g}: use fewer workers (more envs each) or a smaller "
                             "cpus_per_worker")
        self.timeout_s = float(timeout_s)
        per = math.ceil(len(env_fns) / n_workers)
        self._groups = [list(range(k, min(k + per, len(env_fns)))) for k in range(0, len(env_fns), per)]
        remote = ray.remote(num_cpus=cpus_per_worker)(EnvWorker)
        self._workers = [remote.remote([env_fns[i] for i in group]) for group in self._groups]
        self._where = {i: (w, j) for w, group in enumerate(self._groups) for j, i in enumerate(group)}
        self.timeout_s, calls_timeout_s = float(start_timeout_s), self.timeout_s  # making an env builds its target
        spaces = self._get([w.spaces.remote() for w in self._workers], "making the envs", range(len(self._workers)))
        observation_space, action_space = spaces[0]
        self.timeout_s = calls_timeout_s
        super().__init__(len(env_fns), observation_space, action_space)
        self._actions = None
        self._closed = False

    @property
    def n_workers(self) -> int:
        return len(self._workers)

    def _get(self, refs: list, doing: str, workers: Sequence[int]) -> list:
        import ray
        from ray.exceptions import GetTimeoutError, RayActorError, RayTaskError

        try:
            return ray.get(refs, timeout=self.timeout_s)
        except GetTimeoutError:
            raise RayWorkerError(f"Ray workers {list(workers)} did not answer within {self.timeout_s:.0f} s "
                                 f"while {doing}") from None
        except RayActorError as exc:
            raise RayWorkerError(f"a Ray worker died while {doing} (workers {list(workers)}, envs "
                                 f"{[self._groups[w] for w in workers]}): {exc}") from None
        except RayTaskError as exc:
            raise RayWorkerError(f"an env raised in a Ray worker while {doing}: {exc}") from exc

    # ------------------------------------------------------------ VecEnv API
    def reset(self):
        refs = [w.reset.remote([self._seeds[i] for i in group], [self._options[i] for i in group])
                for w, group in zip(self._workers, self._groups)]
        results = [r for part in self._get(refs, "resetting", range(self.n_workers)) for r in part]
        obs, self.reset_infos = zip(*results)
        self._reset_seeds()
        self._reset_options()
        return np.stack(obs)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = [w.step.remote([actions[i] for i in group]) for w, group in zip(self._workers, self._groups)]

    def step_wait(self):
        refs, self._actions = self._actions, None
        results = [r for part in self._get(refs, "stepping", range(self.n_workers)) for r in part]
        obs, rewards, dones, infos, self.reset_infos = zip(*results)
        return np.stack(obs), np.stack(rewards), np.stack(dones), list(infos)  # the dtypes SubprocVecEnv gives

    def _call(self, what: str, name: str, indices: VecEnvIndices, args: tuple = (), kwargs: dict | None = None):
        wanted = self._get_indices(indices)
        by_worker: dict[int, list[int]] = {}
        for i in wanted:
            w, j = self._where[i]
            by_worker.setdefault(w, []).append(j)
        refs = [self._workers[w].call.remote(local, what, name, args, kwargs) for w, local in by_worker.items()]
        parts = self._get(refs, f"{what} {name!r}", list(by_worker))
        answers = {self._groups[w][j]: value for (w, local), part in zip(by_worker.items(), parts)
                   for j, value in zip(local, part)}
        return [answers[i] for i in wanted]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return self._call("get_attr", attr_name, indices)

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        self._call("set_attr", attr_name, indices, (value,))

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        return self._call("env_method", method_name, indices, method_args, method_kwargs)

    def has_attr(self, attr_name: str) -> bool:
        return all(self._call("has_attr", attr_name, None))

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return self._call("is_wrapped", "", indices, (wrapper_class,))

    def get_images(self) -> Sequence[np.ndarray | None]:
        return self._call("render", "", None)

    def close(self) -> None:
        if self._closed:
            return
        import ray

        self._closed = True
        try:
            self._get([w.close.remote() for w in self._workers], "closing", range(self.n_workers))
        except RayWorkerError:
            pass  # a dead worker has nothing left to close
        for worker in self._workers:
            ray.kill(worker)
