"""Wrappers for listening to what an agent plays."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np

from percussion_gym.audio.synthesis import RATE, write_wav


class EpisodeAudioRecorder(gym.Wrapper):
    """Collect ``env.unwrapped.last_audio`` after every step and write each finished
    episode to ``folder/episode_NNNN.wav`` (44.1 kHz float32, absolute level)."""

    def __init__(self, env: gym.Env, folder: str | Path):
        super().__init__(env)
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.episode = 0
        self._parts: list[np.ndarray] = []
        self.paths: list[Path] = []

    def reset(self, **kwargs):
        self._parts = []
        return self.env.reset(**kwargs)

    def step(self, action):
        observation, reward, terminated, truncated, info = self.env.step(action)
        self._parts.append(np.asarray(self.env.unwrapped.last_audio, dtype=np.float32))
        if terminated or truncated:
            path = self.folder / f"episode_{self.episode:04d}.wav"
            write_wav(path, np.concatenate(self._parts) if self._parts else np.zeros(0, np.float32), RATE)
            self.paths.append(path)
            info = {**info, "episode_wav": str(path)}
            self.episode += 1
            self._parts = []
        return observation, reward, terminated, truncated, info
