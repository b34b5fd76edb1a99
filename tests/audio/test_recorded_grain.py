"""A recorded target heard through the grain, microphone and room model (env v9's
``calibration_model="grain"``), and an instrument's calibration brought to the take's level."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mujoco")
pytest.importorskip("librosa")

from percussion_gym.audio.recorded_target import recorded_target_sound  # noqa: E402
from percussion_gym.audio.sound_calibration import SoundCalibration  # noqa: E402
from percussion_gym.audio.standin import StandInSettings, write_standin  # noqa: E402
from percussion_gym.demo.recording import read_recording  # noqa: E402
from percussion_gym.demo.synthetic import perform  # noqa: E402
from percussion_gym.errors import AudioError  # noqa: E402

SHORT = perform("samba", 0, duration_s=6.0).measured
# a train real maracas's calibration (sound-calibrate, docs/results/real_sound.md): the stand-in's instrument
REAL_LIKE = Path(__file__).parents[2] / "docs" / "results" / "real_sound" / "maracas_train.calibration.json"


@pytest.fixture(scope="module")
def take(tmp_path_factory):
    sound = SoundCalibration.load(REAL_LIKE).sound
    path = write_standin(tmp_path_factory.mktemp("grain") / "take.wav", SHORT, seed=3,
                         settings=StandInSettings(gain_db=-12.0), sound=sound)
    return read_recording(path)


@pytest.mark.long
def test_the_grain_fit_reaches_a_real_like_take_and_keeps_the_order(take, monkeypatch):
    from percussion_gym.audio import recorded_target as target_module

    monkeypatch.setattr(target_module, "GRAIN_FIT_EVALUATIONS", (40, 8))  # a third of the budget: CI's time
    target = recorded_target_sound(SHORT, take, np.random.default_rng(0), calibration_model="grain", n_renders=3,
                                        workers=1)
    report = target.recording["calibration"]["report"]
    assert report["spectrum_error_db"]["fitted"] < 0.3 * report["spectrum_error_db"]["before"]
    assert report["excerpt_s"][1] - report["excerpt_s"][0] == pytest.approx(4.0)
    assert target.sound.grain is not None and target.sound.mic is not None  # candidates heard through it
    random = target.score(target.random.audio)[0]
    assert target.ceiling_similarity > random > target.score(np.zeros_like(target.random.audio))[0]
    with pytest.raises(AudioError, match="calibration_model"):
        recorded_target_sound(SHORT, take, np.random.default_rng(0), calibration_model="fancy")


def test_an_instruments_calibration_is_brought_to_the_takes_level(take):
    calibration = SoundCalibration.load(REAL_LIKE)
    assert calibration.report["source"] == "instrument"
    gains, loudness = [], []
    for scale in (1.0, 1e-3):  # recorded 60 dB quieter: the same target
        quiet = replace(calibration, sound=replace(calibration.sound, level=calibration.sound.level * scale))
        target = recorded_target_sound(SHORT, take, np.random.default_rng(0), calibration=quiet, n_renders=3,
                                            workers=1, audio_offset_s=0.3)
        gains.append(target.recording["calibration"]["report"]["level_gain_db"])
        loudness.append(target.normaliser.ceiling["loudness"])
    assert gains[1] - gains[0] == pytest.approx(60.0, abs=0.01)
    assert loudness[0] == pytest.approx(loudness[1]) and loudness[0] > 0.9
