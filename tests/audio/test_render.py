"""From motion to sound: the target render of a built-in, end to end."""

import json

import numpy as np
import pytest

pytest.importorskip("mujoco")

from percussion_gym.audio.features import compute_features  # noqa: E402
from percussion_gym.audio.render import (  # noqa: E402
    TARGET_FIT_MATERN,
    TargetFit,
    render_poses,
    render_target,
    target_poses,
)
from percussion_gym.audio.similarity import raw_terms  # noqa: E402
from percussion_gym.demo.loading import load_demonstration  # noqa: E402
from percussion_gym.errors import AudioError  # noqa: E402


@pytest.fixture(scope="module")
def demo():
    return load_demonstration("builtin:samba").slice_time(1.0, 4.0)


def test_target_render_is_deterministic_and_stable(demo):
    a = render_target(demo, np.random.default_rng(0))
    b = render_target(demo, np.random.default_rng(0))
    assert np.array_equal(a.audio, b.audio)
    assert a.audio.dtype == np.float32 and a.audio.size == pytest.approx(44100 * demo.duration_s, abs=2)
    assert not a.unstable and a.n_escaped_seeds == 0
    assert a.events_per_s > 50 and np.abs(a.audio).max() > 0


def test_render_target_is_the_free_caxixi_along_the_fitted_poses(demo):
    poses = target_poses(demo, fit=TARGET_FIT_MATERN)
    fitted = render_poses(*poses, np.random.default_rng(3))
    assert np.array_equal(render_target(demo, np.random.default_rng(3), fit=TARGET_FIT_MATERN).audio, fitted.audio)
    # poses fitted beforehand (a target's many renders fit the GP once) play the same sound
    given = render_target(demo, np.random.default_rng(3), fit=TARGET_FIT_MATERN, poses=poses)
    assert np.array_equal(given.audio, fitted.audio)


@pytest.mark.parametrize("kernel, dt, match", [("cubic", 0.025, "kernel"), ("se", 0.0, "inducing_dt_s"),
                                               ("se", float("nan"), "inducing_dt_s")])
def test_target_fit_rejects_bad_values(kernel, dt, match):
    with pytest.raises(AudioError, match=match):
        TargetFit(kernel, dt)


def test_two_seed_states_sound_alike(demo):
    # the ceiling of the similarity: the same motion with other seed states
    a = compute_features(render_target(demo, np.random.default_rng(0)).audio, 44100)
    b = compute_features(render_target(demo, np.random.default_rng(1)).audio, 44100)
    terms = raw_terms(a, b)
    assert terms["rhythm"] > 0.6 and terms["tempo"] > 0.8 and terms["loudness"] > 0.8


@pytest.mark.slow
def test_listen_command(tmp_path, capsys):
    from percussion_gym.cli import main

    assert main(["listen", "builtin:eighths", "--out", str(tmp_path), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert set(report["terms"]) == {"rhythm", "tempo", "timbre", "loudness"}
    # the ceiling is a third target render (seed chaos keeps it below 1), above the robot's score
    assert 0.0 <= report["similarity"] < report["ceiling_similarity"] <= 1.0
    assert report["random_motion_similarity"] < report["ceiling_similarity"]
    assert report["events_per_s"]["target"] > 0 and report["events_per_s"]["robot"] > 0
    assert report["realtime_factor"] > 1.0 and not report["sim_unstable"]
    for name in ("target.wav", "robot.wav", "comparison.png"):
        assert (tmp_path / name).stat().st_size > 1000


@pytest.mark.parametrize("random_motion", [False, True])
def test_skipping_a_render_draws_what_the_render_draws(demo, random_motion):
    # a parallel target build starts render k + 1 where this leaves the generator
    from percussion_gym.audio.render import skip_render_draws
    from percussion_gym.sim.scene import target_scene

    model, poses = target_scene(), target_poses(demo, fit=TARGET_FIT_MATERN)
    rendered, skipped = np.random.default_rng(5), np.random.default_rng(5)
    render = render_target(demo, rendered, model=model, fit=TARGET_FIT_MATERN, poses=poses, random_motion=random_motion)
    sounding = set(np.unique(np.asarray(render.events.surface)).tolist())
    skip_render_draws(skipped, poses[0], model=model, sounding=sounding, random_motion=random_motion)
    assert skipped.bit_generator.state == rendered.bit_generator.state
    other = np.random.default_rng(5)  # a wrong guess of the classes leaves it elsewhere
    skip_render_draws(other, poses[0], model=model, sounding=sounding ^ {3}, random_motion=random_motion)
    assert other.bit_generator.state != rendered.bit_generator.state


@pytest.mark.parametrize("first_guess", ["usual", "wrong"])
def test_a_target_built_in_parallel_is_the_serial_build(demo, monkeypatch, first_guess):
    # the same renders, features, normalisers and generator state afterwards, whether the
    # guess of the sounding surfaces holds or every render must be redone from the true state
    import percussion_gym.audio.render as render_module
    from percussion_gym.audio.target import TargetSound
    from percussion_gym.parallel import fork_map

    if first_guess == "wrong":
        monkeypatch.setattr(render_module, "_FIRST_GUESS", {False: frozenset({0, 1, 2, 3}), True: frozenset()})
    maps = []
    monkeypatch.setattr(render_module, "fork_map", lambda task, n, workers: maps.append(n) or fork_map(task, n, workers))
    built = {}
    for workers in (1, 2):
        rng = np.random.default_rng(11)
        built[workers] = TargetSound.build(demo, rng, fit=TARGET_FIT_MATERN, n_renders=3, workers=workers), \
            rng.bit_generator.state
    (serial, serial_end), (forked, forked_end) = built[1], built[2]
    assert forked_end == serial_end
    for a, b in zip((*serial.renders, serial.second, serial.third, serial.random),
                    (*forked.renders, forked.second, forked.third, forked.random)):
        assert np.array_equal(a.audio, b.audio)
    assert forked.ceiling_similarity == serial.ceiling_similarity
    # all six renders at once; a wrong guess for render 0 re-renders the five after it
    assert maps[0] == 6 and (first_guess == "usual" or maps[1] == 5)
    assert [w.ceiling_similarity for w in forked.windows] == [w.ceiling_similarity for w in serial.windows]
    assert np.array_equal(forked.features.onset, serial.features.onset)


def test_listen_hears_through_the_asked_controller(tmp_path, capsys):
    from percussion_gym.cli import main

    assert main(["listen", "builtin:eighths", "--out", str(tmp_path / "slow"), "--controller", "servoj:125:0.1:300",
                 "--json"]) == 0
    slow = json.loads(capsys.readouterr().out)
    assert slow["settings"]["controller"] == "servoj:125:0.1:300" and slow["settings"]["env_id"].endswith("-v11")
    assert main(["listen", "builtin:eighths", "--out", str(tmp_path / "bad"), "--controller", "randomized"]) == 2
    assert "one program plays through one controller" in capsys.readouterr().err
