"""The refinement task: the observation's named slices, the action mapping, the reward terms."""

from __future__ import annotations

import numpy as np
import pytest

from percussion_gym.envs.task import (
    N_SOUND_FEATURES,
    POSITION_SCALE_M,
    ROTATION_SCALE_RAD,
    RefineTask,
    observation_slices,
)


def task(**kwargs):
    defaults = {"dofs": "position", "action_scale": (0.0005, 0.0025), "limit_weight": 0.1, "unreachable_weight": 0.5,
                "action_weight": 0.01, "observe_errors": True}
    return RefineTask(**{**defaults, **kwargs})


def test_slices_tile_the_observation_in_the_documented_order():
    layout = observation_slices(40)
    b = 31 + 6 * 40
    assert layout["target_sound"] == slice(0, 31) and layout["inducing_values"] == slice(31, b)
    assert layout["joint_angles"] == slice(b, b + 6) and layout["progress"] == slice(b + 12, b + 13)
    assert layout["last_similarity"] == slice(b + 17, b + 18)
    assert layout["zero_action_error"] == slice(b + 18, b + 49) and layout["last_error"] == slice(b + 49, b + 80)
    stops = [s.stop for s in layout.values()]
    starts = [s.start for s in layout.values()]
    assert starts[0] == 0 and starts[1:] == stops[:-1]  # contiguous, no gap or overlap
    assert "zero_action_error" not in observation_slices(40, observe_errors=False)
    assert task().n_obs(40) == 351 and task(observe_errors=False).n_obs(20) == 169  # v0's size


def test_observation_puts_each_part_in_its_slice_and_rejects_a_missing_one():
    t = task()
    layout = observation_slices(2)
    parts = {name: np.full(s.stop - s.start, float(k)) for k, (name, s) in enumerate(layout.items())}
    parts["progress"] = 0.25  # scalars are accepted
    obs = t.observation(2, parts)
    assert obs.dtype == np.float32 and obs.shape == (t.n_obs(2),)
    assert np.all(obs[layout["joint_angles"]] == list(layout).index("joint_angles")) and obs[layout["progress"]][0] == 0.25
    del parts["last_error"]
    with pytest.raises(ValueError, match="do not match the layout"):
        t.observation(2, parts)


def test_inducing_values_are_scaled_and_zero_padded():
    values = np.array([[0.05, 0.0, -0.1, 0.5, 0.0, 1.0]])
    out = RefineTask.encode_inducing(values, per_window=3).reshape(3, 6)
    np.testing.assert_allclose(out[0], [0.05 / POSITION_SCALE_M, 0, -0.1 / POSITION_SCALE_M, 0.5 / ROTATION_SCALE_RAD, 0,
                                        1.0 / ROTATION_SCALE_RAD])
    assert not out[1:].any()


def test_actions_move_the_chosen_dofs_by_the_scale_and_are_clipped():
    t = task(dofs="all", action_scale=(0.001, 0.01))
    gamma = np.zeros((5, 6))
    a = t.checked_action(np.r_[np.full(6, 2.0), np.full(6, -0.5)], t.action_shape(2))
    t.perturb(gamma, np.array([1, 3]), a)
    np.testing.assert_allclose(gamma[1], [0.001] * 3 + [0.01] * 3)  # 2 clipped to 1
    np.testing.assert_allclose(gamma[3], [-0.0005] * 3 + [-0.005] * 3)
    assert not gamma[[0, 2, 4]].any()
    position = task()
    g = np.zeros((2, 6))
    position.perturb(g, np.array([0, 1]), np.ones(6))
    assert not g[:, 3:].any() and np.allclose(g[:, :3], 0.0005)


@pytest.mark.parametrize("bad, match", [(np.full(5, 0.0), "shape"), (np.r_[np.nan, np.zeros(5)], r"action\[0\] is nan")])
def test_bad_actions_are_named(bad, match):
    with pytest.raises(ValueError, match=match):
        task().checked_action(bad, (6,))


@pytest.mark.parametrize("kwargs, match", [({"dofs": "wrist"}, "dofs"), ({"action_scale": (-1, 0)}, "action_scale")])
def test_bad_settings_are_named(kwargs, match):
    with pytest.raises(ValueError, match=match):
        task(**kwargs)


def test_reward_terms_weigh_each_penalty_and_cap_the_limit_change():
    terms = task().reward_terms(0.8, 3.0, 0.2, np.full(4, 0.5))
    assert terms == pytest.approx({"reward_similarity": 0.8, "reward_limit": -0.1, "reward_unreachable": -0.1,
                                   "reward_action": -0.0025})
    assert N_SOUND_FEATURES == 31


def test_the_smooth_basis_is_a_partition_of_unity():
    from percussion_gym.envs.task import smooth_basis

    for n_points, k in ((40, 6), (40, 2), (7, 7), (40, 3)):
        basis = smooth_basis(n_points, k)
        assert basis.shape == (n_points, k) and basis.min() >= 0.0
        assert np.allclose(basis.sum(axis=1), 1.0)
        assert np.all(basis.argmax(axis=0)[1:] > basis.argmax(axis=0)[:-1])  # bumps in order along the window
    for bad in (1, 41):
        with pytest.raises(ValueError, match="action_basis"):
            smooth_basis(40, bad)
