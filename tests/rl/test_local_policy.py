"""The local conv actor (agents/local_policy.py): layout, locality, start, save/load."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

torch = pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")

from agents import train_ppo  # noqa: E402
from agents.local_policy import LocalConvPolicy, LocalExtractor, layout_for  # noqa: E402
from percussion_gym.envs.task import N_ONSET_BINS, observation_slices  # noqa: E402

PER_WINDOW = 40
SLICES = observation_slices(PER_WINDOW)
N_OBS = max(s.stop for s in SLICES.values())


class WindowShaped(gym.Env):
    """The window env's spaces (40 points, 3 dofs); reward: closeness to a fixed action."""

    observation_space = spaces.Box(-np.inf, np.inf, (N_OBS,), np.float32)
    action_space = spaces.Box(-1.0, 1.0, (3 * PER_WINDOW,), np.float32)

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(N_OBS, np.float32), {}

    def step(self, action):
        return np.zeros(N_OBS, np.float32), -float(np.mean((action - 0.3) ** 2)), True, False, {}


def test_layout_is_found_from_the_sizes_and_refused_when_it_fits_none():
    per_window, slices = layout_for(N_OBS, 3 * PER_WINDOW)
    assert per_window == PER_WINDOW and slices == SLICES
    with pytest.raises(ValueError, match="no window-env layout"):
        layout_for(N_OBS + 1, 3 * PER_WINDOW)
    with pytest.raises(ValueError, match="action_basis"):
        layout_for(N_OBS, 24)  # basis coefficients, not one action per point


def test_an_inputs_change_moves_only_the_actions_near_it():
    torch.manual_seed(0)
    net = LocalExtractor(N_OBS, 3 * PER_WINDOW)
    with torch.no_grad():
        net.actor[-1].weight.normal_()  # undo the small start, so that every change shows
        obs = torch.randn(1, N_OBS)
        changed = obs.clone()
        changed[0, SLICES["target_sound"].start + 2] += 3.0  # the target's onset bin 2: points 4 and 5
        point = SLICES["inducing_values"].start + 30 * 6  # point 30's first inducing value
        changed[0, point] += 3.0
        moved = (net.forward_actor(changed) - net.forward_actor(obs)).abs().reshape(PER_WINDOW, 3).sum(axis=1)
    reach = 3 * (5 // 2)  # three convolutions of kernel 5
    near = set(range(0, 5 + reach + 1)) | set(range(30 - reach, 30 + reach + 1))
    assert all(moved[k] > 0 for k in (4, 5, 30))
    assert all(moved[k] == 0 for k in range(PER_WINDOW) if k not in near)
    assert N_ONSET_BINS == 20  # the test's bin-to-point arithmetic


def test_it_starts_near_the_zero_action_and_learns_through_ppo(tmp_path):
    from stable_baselines3 import PPO

    kwargs = train_ppo.ppo_kwargs({"policy_kwargs": "dict(log_std_init=-2.0, channels=16, embedding=4)"})
    # lr 3e-3 over 2048 steps: on seeds 0-5, mean |a - 0.3| from 0.30 to 0.08-0.12 (lr 1e-2 over 512
    # steps ended anywhere from 0.11 to 1.07: a test of the seed, not of the learning)
    model = PPO(LocalConvPolicy, WindowShaped(), n_steps=64, batch_size=64, learning_rate=3e-3, seed=0, **kwargs)
    obs = np.zeros(N_OBS, np.float32)
    before = model.predict(obs, deterministic=True)[0]
    assert np.abs(before).max() < 0.05
    model.learn(2048)
    after = model.predict(obs, deterministic=True)[0]
    assert np.mean(np.abs(after - 0.3)) < np.mean(np.abs(before - 0.3)) - 0.1  # towards the rewarded action
    model.save(tmp_path / "local.zip")
    loaded = PPO.load(tmp_path / "local.zip", device="cpu")
    assert loaded.policy.local_kwargs == {"channels": 16, "kernel": 5, "embedding": 4}
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], after)


def test_a_dotted_policy_name_is_imported_and_a_bad_one_is_named():
    assert train_ppo.policy_class("MlpPolicy") == "MlpPolicy"
    assert train_ppo.policy_class("agents.local_policy.LocalConvPolicy") is LocalConvPolicy
    with pytest.raises(SystemExit, match="agents.local_policy.Nothing"):
        train_ppo.policy_class("agents.local_policy.Nothing")
