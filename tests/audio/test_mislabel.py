"""A recorded target refuses to mislabel (issue #36): a term whose ceiling is not above
chance is undefined (NaN, never 1), a recording of another take is refused, and the env
never rewards NaN."""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import replace

import numpy as np
import pytest

from percussion_gym.audio.features import compute_features
from percussion_gym.audio.similarity import (
    DEFAULT_WEIGHTS,
    TERMS,
    UNDEFINED_SPAN,
    Normaliser,
    fit_normaliser,
    raw_terms,
    similarity,
)
from percussion_gym.audio.synthesis import RATE

CHANCE = {"rhythm": 0.1, "tempo": 0.2, "timbre": 0.5, "loudness": 0.4}
CEILING = {"rhythm": 0.8, "tempo": 0.2, "timbre": 0.52, "loudness": 0.9}  # tempo, timbre: no better than chance


def _clicks(seed: int, duration_s: float = 3.0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    audio = np.zeros(int(duration_s * RATE), np.float32)
    audio[rng.integers(0, audio.size - 2000, 30)] = 1.0
    return np.convolve(audio, np.exp(-np.arange(400) / 40.0) * rng.standard_normal(400))[: audio.size].astype(np.float32)


@pytest.fixture(scope="module")
def pair():
    return compute_features(_clicks(0), RATE), compute_features(_clicks(1), RATE)


def test_the_default_rule_is_unchanged_and_the_strict_one_calls_a_flat_term_undefined():
    raw = {"rhythm": 0.45, "tempo": 0.3, "timbre": 0.6, "loudness": 0.1}
    legacy = Normaliser(CHANCE, CEILING).normalise(raw)
    assert legacy == {"rhythm": pytest.approx(0.5), "tempo": 1.0, "timbre": 1.0, "loudness": 0.0}
    strict = Normaliser(CHANCE, CEILING, undefined_below=UNDEFINED_SPAN)
    assert strict.undefined_terms() == ["tempo", "timbre"] and Normaliser(CHANCE, CEILING).undefined_terms() == []
    normalised = strict.normalise(raw)
    assert np.isnan(normalised["tempo"]) and np.isnan(normalised["timbre"])  # undefined, never 1
    assert (normalised["rhythm"], normalised["loudness"]) == (legacy["rhythm"], legacy["loudness"])


def test_similarity_averages_the_defined_terms_only(pair):
    target, candidate = pair
    raw = raw_terms(target, candidate)
    legacy = Normaliser(CHANCE, CEILING)
    total, terms = similarity(target, candidate, legacy)
    assert total == sum(DEFAULT_WEIGHTS[t] * terms[t] for t in TERMS) / sum(DEFAULT_WEIGHTS.values())  # bit for bit
    total, terms = similarity(target, candidate, replace(legacy, undefined_below=UNDEFINED_SPAN))
    assert np.isnan(terms["tempo"]) and np.isnan(terms["timbre"])
    assert total == pytest.approx((0.4 * terms["rhythm"] + 0.2 * terms["loudness"]) / 0.6)
    assert terms["rhythm"] == legacy.normalise(raw)["rhythm"]
    # no weighted term defined: no similarity
    nothing = Normaliser(CHANCE, dict(CHANCE), undefined_below=UNDEFINED_SPAN)
    total, terms = similarity(target, candidate, nothing)
    assert np.isnan(total) and all(np.isnan(v) for v in terms.values())
    strict = replace(legacy, undefined_below=UNDEFINED_SPAN)
    assert np.isnan(similarity(target, candidate, strict, {"tempo": 1.0, "timbre": 0.5})[0])


def test_fit_normaliser_warns_that_flat_terms_are_undefined(pair):
    target, _ = pair
    with pytest.warns(UserWarning, match=r"undefined \(NaN\)"):
        strict = fit_normaliser(target, target, [target], undefined_below=UNDEFINED_SPAN)
    assert strict.undefined_terms() == list(TERMS)
    with pytest.warns(UserWarning, match="only tell 'at the ceiling or not'"):
        assert fit_normaliser(target, target, [target]).undefined_below is None


# ------------------------------------------------------------------ recorded targets

pytest.importorskip("mujoco")
pytest.importorskip("soundfile")

from percussion_gym.audio import recorded_target as target_module  # noqa: E402
from percussion_gym.audio.standin import write_standin  # noqa: E402
from percussion_gym.audio.target import TargetSound  # noqa: E402
from percussion_gym.demo.recording import read_recording  # noqa: E402
from percussion_gym.demo.synthetic import perform  # noqa: E402
from percussion_gym.errors import AudioError  # noqa: E402

SHORT = perform("samba", 0, duration_s=6.0).measured  # the motion
OTHER = perform("eighths", 2, duration_s=6.0).measured  # another take (another piece)
NOT_THE_MOTION = "does not seem to belong to this motion"


@pytest.fixture(scope="module")
def other_take(tmp_path_factory):
    return write_standin(tmp_path_factory.mktemp("rec") / "other_take.flac", OTHER, seed=3)


@pytest.fixture
def confident(monkeypatch):
    """The offset estimate as it is, but confident: as if the other take aligned by chance."""
    estimate = target_module.estimate_audio_offset
    found = []

    def confident_estimate(*args, **kwargs):
        found.append(replace(estimate(*args, **kwargs), confidence=1.0))
        return found[-1]

    monkeypatch.setattr(target_module, "estimate_audio_offset", confident_estimate)
    return found


def _target(path, **kwargs) -> TargetSound:
    return target_module.recorded_target_sound(SHORT, read_recording(path), np.random.default_rng(0), n_renders=3, **kwargs)


def test_another_take_is_refused_naming_the_file_and_the_terms(other_take, confident):
    with pytest.raises(AudioError, match=NOT_THE_MOTION) as error:
        _target(other_take)
    message = str(error.value)
    assert message.startswith(str(other_take))
    for term in ("rhythm", "tempo"):  # refused on the timing terms before any calibration
        assert f"{term} (ceiling " in message
    assert "would not let it be scored" in message  # no timing term left: the offset is no way out


def test_a_recording_is_never_scored_without_a_timing_and_a_spectral_term(other_take, confident):
    """Given the offset, the other take is still refused: its timing terms are undefined, and
    a score on timbre (and loudness, which the calibration levels) alone says nothing of it."""
    with pytest.raises(AudioError, match=NOT_THE_MOTION):  # the offset it finds, for the next call
        _target(other_take)
    with pytest.raises(AudioError, match=r"other_take.flac: too little of the recording is heard to score it: no "
                                         r"timing term \(rhythm or tempo\) is defined \(undefined: .*rhythm \(ceiling"):
        _target(other_take, audio_offset_s=confident[0].audio_offset_s)


def test_a_recorded_target_leaves_out_the_loudness_its_calibration_levels():
    assert target_module.RECORDED_WEIGHTS["loudness"] == 0.0
    assert {k: v for k, v in target_module.RECORDED_WEIGHTS.items() if k != "loudness"} == \
        {k: v for k, v in DEFAULT_WEIGHTS.items() if k != "loudness"}


@pytest.fixture
def unsure(monkeypatch):
    """The offset estimate as it is, but not confident: as if the take's rhythm repeated itself."""
    estimate = target_module.estimate_audio_offset

    def unsure_estimate(*args, **kwargs):
        return replace(estimate(*args, **kwargs), confidence=0.0)

    monkeypatch.setattr(target_module, "estimate_audio_offset", unsure_estimate)


def test_another_take_is_refused_by_one_of_the_two_checks_naming_the_file(other_take):
    """Which check refuses it first (the ambiguous offset or the undefined timing terms)
    depends on the machine's floating point; that it is refused, and why, does not."""
    with pytest.raises(AudioError) as error:
        _target(other_take)
    message = str(error.value)
    assert message.startswith(f"{other_take}: the recording")
    assert ("offset is ambiguous" in message) or (NOT_THE_MOTION in message)
    assert "--audio-offset" in message and "audio_offset_s=" in message  # and what a given offset would do


def test_an_offset_that_is_not_confident_is_refused_as_ambiguous(other_take, unsure):
    with pytest.raises(AudioError, match=r"other_take.flac: the recording's offset is ambiguous \(confidence 0\.00\)"):
        _target(other_take)


def test_the_own_take_is_heard_with_every_whole_clip_term_defined(tmp_path):
    target = _target(write_standin(tmp_path / "take.flac", SHORT, seed=3))
    assert target.recording["undefined_terms"] == [] and target.normaliser.undefined_below == UNDEFINED_SPAN
    shake, silence = target.score(target.random.audio)[0], target.score(0.0 * target.target.audio)[0]
    assert target.ceiling_similarity > shake > silence


def test_listen_refuses_another_take_with_a_one_line_error(tmp_path, other_take, confident, capsys):
    from percussion_gym.cli import main
    from percussion_gym.demo.readers.native import write_npz

    write_npz(SHORT, tmp_path / "short.npz")
    out = tmp_path / "out"
    assert main(["listen", str(tmp_path / "short.npz"), "--audio", str(other_take), "--out", str(out)]) == 2
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert last.startswith(f"percussion-gym: error: {other_take}: the recording {NOT_THE_MOTION}")
    assert "rhythm (ceiling" in last and not (out / "listen.json").exists()


# ------------------------------------------------------------------ the env


def test_a_window_without_a_defined_term_counts_0_in_the_reward(monkeypatch):
    gym = pytest.importorskip("gymnasium")
    from percussion_gym.envs import performance

    monkeypatch.setattr(performance, "_CACHE", OrderedDict())  # the doctored scores stay in this test
    monkeypatch.delenv("PERCUSSION_GYM_CONTEXT_CACHE", raising=False)
    scored = TargetSound.score_window_features

    def undefined_in_window_1(self, index, candidate):
        total, terms = scored(self, index, candidate)
        return (float("nan"), dict.fromkeys(terms, float("nan"))) if index == 1 else (total, terms)

    monkeypatch.setattr(TargetSound, "score_window_features", undefined_in_window_1)
    env = gym.make("PercussionGym/CaxixiRefine-v8", demo=perform("samba", 0, duration_s=3.0).measured,
                   n_reference_states=2, n_target_renders=2, disable_env_checker=True)
    obs, _ = env.reset(seed=0)
    infos = []
    for _ in range(3):
        obs, reward, _, _, info = env.step(np.zeros(env.action_space.shape, np.float32))
        assert np.isfinite(reward) and np.all(np.isfinite(obs))
        infos.append(info)
    # the flag is there when it is True (a simulated target's info otherwise keeps its keys)
    assert [i.get("similarity_undefined") for i in infos] == [None, True, None]
    assert infos[1]["reward_similarity"] == infos[1]["similarity"] == infos[1]["baseline_similarity"] == 0.0
    assert infos[0]["reward_similarity"] > 0 and np.isfinite(infos[2]["clip_similarity"])
    assert np.all(np.isfinite(env.unwrapped.last_window_similarities))
