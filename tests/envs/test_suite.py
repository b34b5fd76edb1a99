"""The suite of performances: deterministic variations, the performer split, the suite env."""

from __future__ import annotations

import numpy as np
import pytest

from percussion_gym.demo.loading import load_demonstration
from percussion_gym.demo.suite import (
    AMPLITUDE_SCALE,
    FIRST_TEST_PERFORMER,
    TEMPO_SCALE,
    draw_performances,
    suite_performance,
)
from percussion_gym.demo.synthetic import BUILTIN_STYLES, perform
from percussion_gym.errors import DemonstrationError


def test_a_performance_is_a_pure_function_of_style_and_performer():
    a, b = suite_performance("samba", 17), suite_performance("samba", 17)
    assert a == b and a != suite_performance("samba", 18) and a != suite_performance("tilt", 17)
    for p in draw_performances(30, seed=3):
        assert TEMPO_SCALE[0] <= p.tempo_scale <= TEMPO_SCALE[1]
        assert AMPLITUDE_SCALE[0] <= p.amplitude_scale <= AMPLITUDE_SCALE[1]
        style = BUILTIN_STYLES[p.style]
        assert len(p.accent_pattern) == style.strokes_per_beat * style.beats_per_bar


def test_the_variations_change_the_motion_as_named():
    p = suite_performance("eighths", 5)
    varied = p.demonstration(duration_s=6.0, truth=True)
    plain = perform("eighths", 5, duration_s=6.0).truth
    spread = lambda d: np.ptp(d.position[d.t > 2.0], axis=0).max()  # noqa: E731  (after the ramp)
    assert spread(varied) / spread(plain) == pytest.approx(p.amplitude_scale, rel=0.15)
    assert load_demonstration(p.spec).name == f"{p.spec} (measured)" and load_demonstration(p.spec).metadata["suite"]["performer"] == 5


def test_train_and_test_performers_never_meet():
    train = draw_performances(200, "train", seed=0)
    test = draw_performances(200, "test", seed=0)
    assert max(p.performer for p in train) < FIRST_TEST_PERFORMER <= min(p.performer for p in test)
    assert {p.split for p in train} == {"train"} and {p.split for p in test} == {"test"}
    assert len({p.spec for p in train}) == 200  # distinct
    assert {p.style for p in train} == set(BUILTIN_STYLES)
    assert draw_performances(5, seed=1) == draw_performances(5, seed=1) != draw_performances(5, seed=2)


@pytest.mark.parametrize("spec", ["suite:samba", "suite:cumbia/3", "suite:samba/-1", "suite:samba/x"])
def test_bad_suite_specs_are_clear_errors(spec):
    with pytest.raises(DemonstrationError, match="suite"):
        load_demonstration(spec)


@pytest.mark.long
def test_the_suite_env_draws_a_performance_per_reset_with_the_window_env_spaces():
    gym = pytest.importorskip("gymnasium")
    pytest.importorskip("mujoco")
    cheap = {"n_reference_states": 1, "n_target_renders": 1}
    env = gym.make("PercussionGym/CaxixiSuite-v0", n_performances=2, suite_seed=4, **cheap)
    window = gym.make("PercussionGym/CaxixiRefine-v5", demo="builtin:tilt", **cheap)
    older = gym.make("PercussionGym/CaxixiRefine-v4", demo="builtin:tilt", **cheap)
    assert env.observation_space == window.observation_space == older.observation_space
    assert env.action_space == window.action_space == older.action_space
    pool = {p.spec for p in draw_performances(2, "train", seed=4)}
    seen = set()
    for seed in range(6):
        _, info = env.reset(seed=seed)
        seen.add(info["demo"].split(" (")[0])
    assert seen == pool
    obs, reward, terminated, truncated, info = env.step(np.zeros(env.action_space.shape, np.float32))
    assert obs.shape == env.observation_space.shape and np.isfinite(reward)
    with pytest.raises(ValueError, match="window mode"):
        gym.make("PercussionGym/CaxixiSuite-v0", mode="full")
