"""A tiny, cheap Gymnasium env honouring the agents' info contract (tests only).

Each window w has a hidden target vector t_w (the piece, ``piece_seed``, plus a small
draw of the target, ``target_seed``, as the real env's target is one draw of the seeds'
chaos), jittered a little per seed state so evaluation noise is real: ``reset(options={"seed_state": id})``
pins the state, an id of the ``seed_states`` split as in the real env; otherwise one
is drawn from ``np_random``). The window's similarity
for action a is exp(-|a - t_w|^2 / d), d the action dimension, computed
honestly, so optimising really improves it; the baseline is the zero action's
similarity and the ceiling is 1 (a = t_w). The reward is the similarity.

``AgentContract/Window-v0``: 5 windows per episode, observation = one-hot window.
``AgentContract/OneStep-v0``: one step per episode (like the full mode).
``AgentContract/OneStepWindows-v0``: one step plays all 5 windows, each with its own block
of the action (like the full mode with a window basis); the similarity is their mean and
``last_window_similarities`` holds each window's.

Usage::

    import agent_contract_env, gymnasium as gym
    agent_contract_env.register_envs()
    env = gym.make("AgentContract/OneStep-v0")
"""

from __future__ import annotations

from typing import ClassVar

import gymnasium as gym
import numpy as np

from percussion_gym.envs import seed_states as states

WINDOW_ID = "AgentContract/Window-v0"
ONE_STEP_ID = "AgentContract/OneStep-v0"
ONE_STEP_WINDOWS_ID = "AgentContract/OneStepWindows-v0"


class ContractEnv(gym.Env):
    """Hidden per-window targets; similarity = exp(-|a - t|^2 / d)."""

    metadata: ClassVar[dict] = {"render_modes": []}

    def __init__(self, n_windows: int = 5, action_dim: int = 3, jitter: float = 0.05,
                 piece_seed: int = 1234, target_seed: int = 0, target_jitter: float = 0.03,
                 unstable_above: float = np.inf, seed_states: str = "train", all_windows: bool = False):
        self.n_windows = int(n_windows)
        self.all_windows = bool(all_windows)  # one step plays every window
        self.action_dim = int(action_dim)
        self.jitter = float(jitter)
        self.unstable_above = float(unstable_above)
        self.seed_states = seed_states
        piece = np.random.default_rng(piece_seed).uniform(-0.7, 0.7, size=(self.n_windows, self.action_dim))
        # one draw of the target, as the real env's mean of a few chaotic renders
        draw = np.random.default_rng(target_seed).normal(0.0, target_jitter, size=piece.shape)
        self.targets = np.clip(piece + draw, -1.0, 1.0)
        size = self.action_dim * (self.n_windows if self.all_windows else 1)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(size,), dtype=np.float32)
        self.last_window_similarities = np.zeros(0)
        self.observation_space = gym.spaces.Box(0.0, 1.0, shape=(self.n_windows,), dtype=np.float32)
        self.max_episode_steps = self.n_windows
        self._episode_targets = self.targets.copy()
        self._w = 0

    def _obs(self) -> np.ndarray:
        obs = np.zeros(self.n_windows, dtype=np.float32)
        obs[min(self._w, self.n_windows - 1)] = 1.0
        return obs

    def _similarity(self, action: np.ndarray, window: int | None = None) -> float:
        diff = np.asarray(action, dtype=float) - self._episode_targets[self._w if window is None else window]
        return float(np.exp(-np.sum(diff**2) / self.action_dim))

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        if options and "seed_state" in options:
            state = states.check_state(options["seed_state"], self.seed_states)
        else:
            state = states.draw_state(self.np_random, self.seed_states)
        noise = np.random.default_rng(state).normal(0.0, self.jitter, size=self.targets.shape)
        self._episode_targets = np.clip(self.targets + noise, -1.0, 1.0)
        self._w = 0
        return self._obs(), {"seed_state": state}

    def step(self, action):
        action = np.clip(np.asarray(action, dtype=float), -1.0, 1.0)
        if self.all_windows:
            blocks = action.reshape(self.n_windows, self.action_dim)
            self.last_window_similarities = np.array([self._similarity(b, w) for w, b in enumerate(blocks)])
            sim = float(self.last_window_similarities.mean())
            zero = np.mean([self._similarity(np.zeros(self.action_dim), w) for w in range(self.n_windows)])
            info = {"similarity": sim, "baseline_similarity": float(zero), "ceiling_similarity": 1.0,
                    "sim_unstable": bool(np.max(np.abs(action)) > self.unstable_above)}
            return self._obs(), sim, True, False, info
        sim = self._similarity(action)
        info = {
            "similarity": sim,
            "baseline_similarity": self._similarity(np.zeros(self.action_dim)),
            "ceiling_similarity": 1.0,
            "sim_unstable": bool(np.max(np.abs(action)) > self.unstable_above),
        }
        self._w += 1
        terminated = self._w >= self.n_windows
        return self._obs(), sim, terminated, False, info


def register_envs() -> None:
    """Register both ids once (safe to call repeatedly, e.g. from tests and subprocesses)."""
    for env_id, n_windows, steps in ((WINDOW_ID, 5, 5), (ONE_STEP_ID, 1, 1), (ONE_STEP_WINDOWS_ID, 5, 1)):
        if env_id not in gym.registry:
            gym.register(
                id=env_id,
                entry_point=ContractEnv,
                kwargs={"n_windows": n_windows, "all_windows": env_id == ONE_STEP_WINDOWS_ID},
                max_episode_steps=steps,
            )


register_envs()
