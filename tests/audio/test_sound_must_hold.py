"""What the sound must tell apart, on the built-ins (issue: the caxixi and its sound).

Everything is scored against one cached :class:`TargetSound` per performance: the
first 8 s of the built-in (the lead-in and a few bars), to keep the suite quick.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

pytest.importorskip("mujoco")

from percussion_gym.audio.render import render_robot, render_target  # noqa: E402
from percussion_gym.audio.target import TargetSound, window_edges  # noqa: E402
from percussion_gym.demo.synthetic import BUILTIN_STYLES, perform  # noqa: E402
from percussion_gym.errors import AudioError  # noqa: E402
from percussion_gym.reproduction import SOUND_BASELINE, reproduce  # noqa: E402
from percussion_gym.sim.events import BOTTOM  # noqa: E402

SECONDS = 8.0
SAMBA = BUILTIN_STYLES["samba"]


def performance(style=SAMBA):
    return perform(style, 0, duration_s=SECONDS).measured


@pytest.fixture(scope="module")
def samba_target():
    return TargetSound.build(performance(), np.random.default_rng(0))


@pytest.fixture(scope="module")
def samba_robot():
    reproduction = reproduce(performance(), SOUND_BASELINE)
    return render_robot(reproduction.t_ref_s, reproduction.q_ref, np.random.default_rng(11))


def variant(**changes):
    """The same performance (same performer seed) with one style parameter changed."""
    return render_target(performance(dataclasses.replace(SAMBA, **changes)), np.random.default_rng(21))


def bottom_share(render) -> float:
    impulse = render.events.impulse_ns
    return float(impulse[render.events.surface == BOTTOM].sum() / impulse.sum())


@pytest.mark.parametrize("style", ["samba", pytest.param("tilt", marks=pytest.mark.slow),
                                   pytest.param("eighths", marks=pytest.mark.slow)])
def test_ordering_second_render_robot_silence_random(style, samba_target, samba_robot):
    if style == "samba":
        target, robot = samba_target, samba_robot
    else:
        demo = perform(style, 0, duration_s=SECONDS).measured
        target = TargetSound.build(demo, np.random.default_rng(0))
        reproduction = reproduce(demo, SOUND_BASELINE)
        robot = render_robot(reproduction.t_ref_s, reproduction.q_ref, np.random.default_rng(11))
    # a fresh random-motion render (not the one inside the normaliser) and a fourth target render
    from percussion_gym.audio.render import render_random_motion

    random_motion = render_random_motion(target_demo(style), np.random.default_rng(99))
    second = render_target(target_demo(style), np.random.default_rng(98))
    s_second = target.score(second.audio)[0]
    s_robot = target.score(robot.audio)[0]
    s_silence = target.score(np.zeros_like(robot.audio))[0]
    s_random = target.score(random_motion.audio)[0]
    assert s_second > s_robot > s_silence, (s_second, s_robot, s_silence)
    assert s_robot > s_random, (s_robot, s_random)
    assert s_second > 0.8 and s_silence == 0.0


def target_demo(style: str):
    return perform(style, 0, duration_s=SECONDS).measured


def test_other_tempo_lowers_rhythm_and_tempo(samba_target):
    _, same = samba_target.score(samba_target.third.audio)
    _, faster = samba_target.score(variant(tempo_bpm=130.0).audio)
    assert faster["rhythm"] < same["rhythm"] - 0.5
    assert faster["tempo"] < same["tempo"] - 0.5


def test_half_amplitude_lowers_loudness(samba_target):
    _, same = samba_target.score(samba_target.third.audio)
    half = variant(stroke_amplitude_m=SAMBA.stroke_amplitude_m / 2)
    _, terms = samba_target.score(half.audio)
    assert terms["loudness"] < same["loudness"] - 0.5
    assert half.events.impulse_ns.sum() < 0.8 * samba_target.target.events.impulse_ns.sum()


def test_tilt_moves_the_hits_to_another_surface_and_changes_timbre(samba_target):
    # upright samba: about half the impulse lands on the gourd bottom (the stroke points
    # 20° below horizontal and throws the seeds down); held 60° from vertical, more of
    # it does (0.51 -> 0.63 here), and the spectrum moves towards the bottom's resonances
    tilted = variant(hold_tilt_rad=float(np.deg2rad(60.0)))
    assert bottom_share(tilted) > bottom_share(samba_target.target) + 0.05
    _, same = samba_target.score(samba_target.third.audio)
    _, terms = samba_target.score(tilted.audio)
    assert terms["timbre"] < same["timbre"] - 0.3


def test_same_generator_seed_same_audio():
    demo = target_demo("samba").slice_time(0.0, 3.0)
    a = render_target(demo, np.random.default_rng(5))
    b = render_target(demo, np.random.default_rng(5))
    c = render_target(demo, np.random.default_rng(6))
    assert a.audio.dtype == np.float32 and np.array_equal(a.audio, b.audio)
    assert not np.array_equal(a.audio, c.audio)


def test_windows_cover_the_clip_and_score_like_the_whole(samba_target):
    edges = samba_target.edges_s
    assert samba_target.n_windows == 8 and edges[0] == 0.0 and edges[-1] == pytest.approx(samba_target.duration_s)
    # the target's own audio reaches the ceiling (1) in every window with sound
    own = [samba_target.score_window(i, samba_target.target.audio, offset_s=0.0)[0] for i in range(samba_target.n_windows)]
    assert min(own) == 1.0
    silent = [samba_target.score_window(i, np.zeros(44100, np.float32))[0] for i in range(samba_target.n_windows)]
    assert max(silent) < 0.01  # the quiet lead-in window has near-degenerate terms
    assert 0.5 < samba_target.ceiling_similarity < 1.0  # the third render: chaos keeps it below 1
    with pytest.raises(AudioError, match="window index 8"):
        samba_target.score_window(8, samba_target.target.audio)


def test_window_edges():
    assert np.allclose(window_edges(20.0, 1.0), np.arange(21.0))
    assert window_edges(0.4, 1.0).tolist() == [0.0, 0.4]
    with pytest.raises(AudioError, match="window_s"):
        window_edges(20.0, 0.0)


def test_a_mean_of_renders_is_the_target_and_another_stream_agrees_with_it_more():
    """With n_renders K the target's features are the mean over K renders; K = 1 is the
    single render. Two targets of the same motion from other random streams (what another
    CPU's floating-point path gives too) differ by the seeds' chaos; the mean of 4
    differs about half as much as one render (1/sqrt(K))."""
    from percussion_gym.audio.features import compute_features, mean_features
    from percussion_gym.audio.synthesis import RATE

    demo = perform(SAMBA, 0, duration_s=3.0).measured
    single = [TargetSound.build(demo, np.random.default_rng(seed)) for seed in (0, 1)]
    mean = [TargetSound.build(demo, np.random.default_rng(seed), n_renders=4) for seed in (0, 1)]
    assert len(mean[0].renders) == 4 and mean[0].renders[0] is mean[0].target and single[0].renders == (single[0].target,)
    expected = mean_features([compute_features(r.audio, RATE) for r in mean[0].renders])
    np.testing.assert_allclose(mean[0].features.onset, expected.onset)
    np.testing.assert_allclose(single[0].features.onset, compute_features(single[0].target.audio, RATE).onset)

    def spread(pair):
        a, b = (t.features.onset / t.features.onset.max() for t in pair)
        return float(np.linalg.norm(a - b))

    assert spread(mean) < 0.75 * spread(single), (spread(mean), spread(single))
    with pytest.raises(AudioError, match="n_renders"):
        TargetSound.build(demo, np.random.default_rng(0), n_renders=0)
