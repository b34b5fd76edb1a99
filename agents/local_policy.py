"""A policy that acts locally in time: one small convolutional net over a window's inducing points.

The window env's raw action is one perturbation per inducing point (40 per 1 s window, a
point every 25 ms) and dof. An MLP maps the whole observation to all 120 numbers at once,
so what it learns about "an onset heard too weak at 0.3 s into the window" is tied to that
time of that piece: it memorises a performance. What ought to transfer between pieces is
local: the sound error near a moment and the motion near it decide the correction there.

:class:`LocalConvPolicy` builds the actor as a 1-D convolution over the window's points
(the same weights at every point, so the mapping is the same at any time of any piece).
Each point's input channels are its inducing values (6), the onset-envelope bins over it
of the target, of the zero action's error and of the last window's error (3), its place
in the window (1), and an embedding of the window-wide numbers (spectra, levels, joints,
progress, last terms; broadcast to every point). The conv's output is the action mean
per point and dof (no dense layer after it; SB3's state-independent log std per action
dimension is kept). The critic is SB3's MLP on the whole observation.

The observation layout is :func:`percussion_gym.envs.task.observation_slices` (the points
per window are found from the observation's size). Use it as ``policy:
agents.local_policy.LocalConvPolicy`` in a hyperparameter file (``train_ppo.py`` imports a
dotted policy name); ``policy_kwargs`` may set ``channels``, ``kernel`` and ``embedding``.
"""

from __future__ import annotations

import numpy as np
import torch
from stable_baselines3.common.policies import ActorCriticPolicy
from torch import nn

from percussion_gym.envs.task import N_ONSET_BINS, observation_slices

GLOBAL_PARTS = ("joint_angles", "joint_velocities", "progress", "last_terms", "last_similarity")
SOUND_PARTS = ("target_sound", "zero_action_error", "last_error")


def layout_for(n_obs: int, n_actions: int) -> tuple[int, dict[str, slice]]:
    """(points per window, slices) of a window env's observation of ``n_obs`` numbers."""
    for per_window in range(1, n_actions + 1):
        if n_actions % per_window:
            continue
        slices = observation_slices(per_window, observe_errors=True)
        if max(s.stop for s in slices.values()) == n_obs:
            return per_window, slices
    raise ValueError(f"LocalConvPolicy: no window-env layout (with the error slices) has {n_obs} observations "
                     f"and {n_actions} actions; it needs the window env with observe_errors and raw actions "
                     "(no action_basis)")


class LocalExtractor(nn.Module):
    """SB3's ``mlp_extractor``: the local conv actor (latent = action means) and an MLP critic."""

    def __init__(self, n_obs: int, n_actions: int, channels: int = 64, kernel: int = 5, embedding: int = 16,
                 critic: tuple[int, ...] = (64, 64)):
        super().__init__()
        self.per_window, slices = layout_for(n_obs, n_actions)
        self.n_dofs = n_actions // self.per_window
        p = self.per_window
        self.inducing = slices["inducing_values"]
        # onset bins of the three sound parts (the first N_ONSET_BINS numbers of each)
        self.onsets = [slice(slices[name].start, slices[name].start + N_ONSET_BINS) for name in SOUND_PARTS]
        # window-wide numbers: the sound parts' spectra and levels, then the global parts
        wide = [np.arange(slices[n].start + N_ONSET_BINS, slices[n].stop) for n in SOUND_PARTS]
        wide += [np.arange(slices[n].start, slices[n].stop) for n in GLOBAL_PARTS]
        self.register_buffer("wide_index", torch.as_tensor(np.concatenate(wide), dtype=torch.long))
        # which onset bin lies over each point, and each point's place in the window
        self.register_buffer("bin_of_point", torch.as_tensor(np.arange(p) * N_ONSET_BINS // p, dtype=torch.long))
        self.register_buffer("place", torch.linspace(0.0, 1.0, p).reshape(1, 1, p))
        self.embed = nn.Sequential(nn.Linear(len(self.wide_index), embedding), nn.Tanh())
        pad = kernel // 2
        self.actor = nn.Sequential(
            nn.Conv1d(6 + len(SOUND_PARTS) + 1 + embedding, channels, kernel, padding=pad), nn.Tanh(),
            nn.Conv1d(channels, channels, kernel, padding=pad), nn.Tanh(),
            nn.Conv1d(channels, self.n_dofs, kernel, padding=pad),
        )
        with torch.no_grad():  # start near the zero action, as SB3's action_net (gain 0.01)
            self.actor[-1].weight.mul_(0.01)
            self.actor[-1].bias.zero_()
        layers, width = [], n_obs
        for size in critic:
            layers += [nn.Linear(width, size), nn.Tanh()]
            width = size
        self.critic = nn.Sequential(*layers)
        self.latent_dim_pi = n_actions
        self.latent_dim_vf = width

    def point_inputs(self, obs: torch.Tensor) -> torch.Tensor:
        """(batch, channels, points): each point's inputs (module docstring)."""
        b, p = obs.shape[0], self.per_window
        values = obs[:, self.inducing].reshape(b, p, 6).transpose(1, 2)
        onsets = torch.stack([obs[:, s][:, self.bin_of_point] for s in self.onsets], dim=1)
        wide = self.embed(obs[:, self.wide_index]).unsqueeze(-1).expand(-1, -1, p)
        return torch.cat([values, onsets, self.place.expand(b, -1, -1), wide], dim=1)

    def forward_actor(self, obs: torch.Tensor) -> torch.Tensor:
        means = self.actor(self.point_inputs(obs))  # (batch, dofs, points)
        return means.transpose(1, 2).reshape(obs.shape[0], -1)  # point-major, as the env reads actions

    def forward_critic(self, obs: torch.Tensor) -> torch.Tensor:
        return self.critic(obs)

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.forward_actor(obs), self.forward_critic(obs)


class LocalConvPolicy(ActorCriticPolicy):
    """PPO's actor-critic with the local conv actor (module docstring)."""

    def __init__(self, *args, channels: int = 64, kernel: int = 5, embedding: int = 16, **kwargs):
        self.local_kwargs = {"channels": int(channels), "kernel": int(kernel), "embedding": int(embedding)}
        super().__init__(*args, **kwargs)

    def _build_mlp_extractor(self) -> None:
        self.mlp_extractor = LocalExtractor(int(np.prod(self.observation_space.shape)),
                                            int(np.prod(self.action_space.shape)), **self.local_kwargs)

    def _build(self, lr_schedule) -> None:
        super()._build(lr_schedule)
        self.action_net = nn.Identity()  # the conv's output is the action mean already
        self.optimizer = self.optimizer_class(self.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)

    def _get_constructor_parameters(self) -> dict:
        return {**super()._get_constructor_parameters(), **self.local_kwargs}
