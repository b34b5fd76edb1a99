"""The reference policies every evaluation pairs with: the zero action (the baseline itself),
uniform random and a constant action."""

from __future__ import annotations

from collections.abc import Callable

import gymnasium as gym
import numpy as np

Policy = Callable[[np.ndarray], np.ndarray]


def zero_policy(env: gym.Env) -> Policy:
    """The zero action: the unrefined demonstration, i.e. the baseline itself."""
    zeros = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)
    return lambda obs: zeros


def random_policy(env: gym.Env, seed: int) -> Policy:
    """Uniform actions from a private, seeded copy of the env's action space."""
    space = gym.spaces.Box(
        low=env.action_space.low, high=env.action_space.high, dtype=env.action_space.dtype
    )
    space.seed(seed)
    return lambda obs: space.sample()


def constant_policy(action: np.ndarray) -> Policy:
    """Always the same action (used to re-evaluate an optimised full-mode action)."""
    fixed = np.asarray(action, dtype=np.float32)
    return lambda obs: fixed
