"""The sound-equivalence test (fast form; the full one is scripts/experiments/timestep/):
the current physics from other seed states passes it, a coarser timestep does not."""

import numpy as np
import pytest

pytest.importorskip("mujoco")

from percussion_gym.audio.equivalence import EQUIVALENCE_TERMS, compare, render_states  # noqa: E402
from percussion_gym.audio.render import target_poses  # noqa: E402
from percussion_gym.demo.loading import load_demonstration  # noqa: E402
from percussion_gym.errors import AudioError  # noqa: E402
from percussion_gym.sim.scene import DEFAULT_TIMESTEP_S, target_scene  # noqa: E402

STATES = list(range(8))


@pytest.fixture(scope="module")
def motion():
    t, poses = target_poses(load_demonstration("builtin:samba").slice_time(0.0, 6.0))
    return t, poses


@pytest.fixture(scope="module")
def current(motion):
    t, poses = motion
    return render_states(target_scene(timestep_s=DEFAULT_TIMESTEP_S), t, STATES, poses=poses)


def test_the_current_physics_from_other_seed_states_passes(motion, current):
    t, poses = motion
    other = render_states(target_scene(timestep_s=DEFAULT_TIMESTEP_S), t, [s + 1000 for s in STATES], poses=poses)
    result = compare(current, other, np.random.default_rng(0))
    # a 95 % test per term: the null fails one term in about 40 by chance (docs/results/timestep.md),
    # and another machine's floating point is another draw of the seeds' chaos. So: no term shown
    # lower by more than 0.03 (the 1 ms physics below loses 0.15-0.2), nothing escaped or unstable
    assert all(t.difference_ci[1] >= -0.03 for t in result.terms.values()), result.as_dict()
    assert result.candidate_outside_samples == 0 and result.candidate_unstable == 0
    assert set(result.terms) == set(EQUIVALENCE_TERMS)
    for term in result.terms.values():
        assert term.difference_ci[0] <= term.across_mean - term.within_mean <= term.difference_ci[1]
    # the same seed states give the same renders: the across mean is then the render-to-render one
    same = compare(current, current, np.random.default_rng(0))
    assert all(t.across_mean == pytest.approx(t.within_mean) for t in same.terms.values())


def test_a_coarser_timestep_is_not_the_same_sound(motion, current):
    """At 1 ms the same motion's seeds are extracted as fewer, larger impacts (the
    extraction is per step), although the physics' momentum exchange is the same."""
    t, poses = motion
    coarse = render_states(target_scene(timestep_s=0.001), t, STATES, poses=poses)
    result = compare(current, coarse, np.random.default_rng(0))
    assert not result.passed
    assert not result.terms["impact_rate"].passed
    assert result.impacts_per_s[1] < 0.9 * result.impacts_per_s[0]
    assert result.exchange_n[1] == pytest.approx(result.exchange_n[0], rel=0.05)
    assert result.candidate_outside_samples == 0 and result.candidate_unstable == 0


def test_renders_are_deterministic_and_the_test_needs_three_states(motion, current):
    t, poses = motion
    again = render_states(target_scene(), t, STATES[:3], poses=poses)
    assert np.array_equal(again.impacts_per_s, current.impacts_per_s[:3])
    assert np.array_equal(again.exchange_n, current.exchange_n[:3])
    with pytest.raises(AudioError, match=">= 3 seed states"):
        compare(again, render_states(target_scene(), t, STATES[:2], poses=poses), np.random.default_rng(0))
