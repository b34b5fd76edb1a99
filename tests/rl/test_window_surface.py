"""The response surface per window that refine --robot searches with (agents/window_surface.py)."""

from __future__ import annotations

import numpy as np
import pytest

from agents.window_surface import ANSWER_EVERY, MIN_SAMPLES, fit_quadratic, next_trial, quadratic_features, surface_answer


def _bowl(z, best, height=0.8):
    """A concave quadratic per window with its top at ``best`` (windows, 2)."""
    return height - 0.01 * np.sum((z - best) ** 2, axis=-1)


def test_a_quadratic_is_fitted_back_from_its_samples():
    rng = np.random.default_rng(0)
    z = rng.uniform(-3, 3, size=(40, 2))
    true = np.array([0.5, 0.02, -0.03, -0.01, 0.004, -0.02])
    fitted = fit_quadratic(z, quadratic_features(z) @ true)
    assert np.allclose(fitted, true, atol=2e-3)  # the ridge is slight


def test_each_window_gets_its_own_best_point_from_noisy_samples():
    rng = np.random.default_rng(1)
    best = np.array([[1.5, -1.0], [-2.0, 0.5], [0.0, 2.0]])
    z = rng.uniform(-4, 4, size=(30, 3, 2))
    y = _bowl(z, best) + rng.normal(0, 0.01, size=(30, 3))
    answer = surface_answer(z, y, bound=6.0)
    assert np.abs(answer - best).max() < 0.8
    one_sample_each = z[np.argmax(y, axis=0), np.arange(3)]  # the best play of each window
    assert np.abs(answer - best).mean() < np.abs(one_sample_each - best).mean()


def test_the_answer_stays_where_the_samples_are():
    rng = np.random.default_rng(2)
    z = rng.uniform(-1, 1, size=(12, 1, 2))
    y = 0.5 + 0.1 * z[..., 0]  # still rising at the samples' edge: the fit knows nothing beyond it
    answer = surface_answer(z, y, bound=6.0)
    assert answer[0, 0] == pytest.approx(z[:, 0, 0].max())
    assert np.all(np.abs(surface_answer(z * 5, y, bound=2.0)) <= 2.0)  # and within the bound


def test_too_few_or_undefined_samples_leave_the_start():
    rng = np.random.default_rng(3)
    z = rng.uniform(-3, 3, size=(MIN_SAMPLES - 1, 2, 2))
    assert np.array_equal(surface_answer(z, _bowl(z, np.ones((2, 2))), 6.0), np.zeros((2, 2)))
    z = rng.uniform(-3, 3, size=(20, 2, 2))
    y = _bowl(z, np.ones((2, 2)))
    y[:, 1] = np.nan  # a window with no similarity (a recording's silence)
    answer = surface_answer(z, y, 6.0)
    assert np.array_equal(answer[1], [0.0, 0.0]) and np.abs(answer[0] - 1.0).max() < 0.5
    with pytest.raises(ValueError, match="expected points"):
        surface_answer(z[:, :, :1], y, 6.0)


def test_trials_are_drawn_from_the_seed_and_play_the_answer_in_turn():
    rng = np.random.default_rng(4)
    best = np.array([[2.0, -1.0], [-1.0, 1.0]])
    z, y, kinds = np.zeros((0, 2, 2)), np.zeros((0, 2)), []
    for k in range(3 * ANSWER_EVERY):
        point, kind = next_trial(k, z, y, 2, radius=3.0, bound=4.0, seed=7)
        again, _ = next_trial(k, z, y, 2, radius=3.0, bound=4.0, seed=7)
        assert np.array_equal(point, again)  # the same draws after a resume
        answer = surface_answer(z, y, 4.0) if len(z) else np.zeros((2, 2))
        if kind == "design":
            assert np.all(np.abs(point - answer) <= 3.0 + 1e-12) and np.all(np.abs(point) <= 4.0)
        else:
            assert np.array_equal(point, answer)
        kinds.append(kind)
        z = np.concatenate([z, point[None]])
        y = np.concatenate([y, (_bowl(point, best) + rng.normal(0, 0.005, 2))[None]])
    assert [k + 1 for k, kind in enumerate(kinds) if kind == "answer"] == \
        [n for n in range(MIN_SAMPLES + 1, 3 * ANSWER_EVERY + 1) if n % ANSWER_EVERY == 0]
    other, _ = next_trial(1, z[:1], y[:1], 2, 3.0, 4.0, seed=8)
    assert not np.array_equal(other, next_trial(1, z[:1], y[:1], 2, 3.0, 4.0, seed=7)[0])
