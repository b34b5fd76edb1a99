"""``sound-calibrate``: the synthesis fitted to a recording of the instrument alone (issue #36)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from percussion_gym.audio.grain_fit import SHAKE_AMPLITUDE_M, SHAKE_HZ, calibrate_instrument, generic_shake_poses, shake_impacts
from percussion_gym.audio.sound_calibration import SoundCalibration
from percussion_gym.audio.synthesis import AudioError, synthesize
from percussion_gym.cli import main
from percussion_gym.demo.recording import read_recording

MARACAS = Path(__file__).parents[1] / "data" / "real_shakers" / "fluidr3_maracas_l.wav"  # a train recording
SMALL_GRID = {"grains_per_impact": (4, 16), "spread_s": (4e-3,), "room": ((0.0, 0.0), (0.15, 0.2))}


@pytest.fixture(scope="module")
def quick():
    recording = read_recording(MARACAS)
    return recording, calibrate_instrument(recording.samples, recording.rate, max_evaluations=12,
                                           texture_grid=SMALL_GRID)


def test_the_generic_shake_is_a_hands_stroke_from_rest():
    t, poses = generic_shake_poses()
    z = poses[:, 2] - poses[0, 2]
    assert abs(z[: int(0.05 / (t[1] - t[0]))]).max() < 0.25 * SHAKE_AMPLITUDE_M  # starts from rest
    assert z.max() == pytest.approx(SHAKE_AMPLITUDE_M, rel=0.01)
    crossings = np.sum(np.diff(np.sign(z[t > 0.5])) > 0) / (t[-1] - 0.5)
    assert crossings == pytest.approx(SHAKE_HZ, abs=0.6)
    np.testing.assert_allclose(np.linalg.norm(poses[:, 3:], axis=1), 1.0)


def test_a_short_fit_already_closes_most_of_the_spectrum_gap(quick):
    _, calibration = quick
    error = calibration.report["spectrum_error_db"]
    assert error["before"] > 15.0  # the default synthesis is nowhere near a real maracas
    assert error["fitted"] < error["source_only"] < error["before"]
    assert error["fitted"] < 0.5 * error["before"]  # 12 evaluations of 160: most of the gap already
    texture = calibration.report["texture"]
    assert set(texture) == {"recording", "before", "fitted", "fitted_sd", "held_out"}
    assert texture["fitted"]["quiet_frame_fraction"] < texture["before"]["quiet_frame_fraction"]  # grain, not clicks
    assert calibration.sound.grain is not None and calibration.sound.mic is not None
    assert all(abs(g) <= 20.0 for g in calibration.report["eq"]["db"])


def test_the_fit_is_deterministic_and_round_trips(quick, tmp_path):
    recording, calibration = quick
    again = calibrate_instrument(recording.samples, recording.rate, max_evaluations=12, texture_grid=SMALL_GRID)
    assert again.as_dict() == calibration.as_dict()
    loaded = SoundCalibration.load(calibration.save(tmp_path / "c.json"))
    events = shake_impacts(renders=1)[0]
    np.testing.assert_array_equal(synthesize(events, 1.0, loaded.sound, np.random.default_rng(0)),
                                  synthesize(events, 1.0, calibration.sound, np.random.default_rng(0)))


def test_a_recording_at_another_rate_or_without_shaker_bands_is_refused():
    with pytest.raises(AudioError, match="44100"):
        calibrate_instrument(np.ones(4410, np.float32), 22050)
    hum = np.sin(2 * np.pi * 60 * np.arange(44100) / 44100).astype(np.float32)
    with pytest.raises(AudioError, match="hum.wav: only .* dB of its power lies between 500 and 16000 Hz"):
        calibrate_instrument(hum, 44100, path="hum.wav")


@pytest.mark.long
def test_the_command_writes_a_calibration_and_never_overwrites_unasked(tmp_path, capsys, monkeypatch):
    from percussion_gym.audio import grain_fit

    monkeypatch.setattr(grain_fit, "TEXTURE_GRID", SMALL_GRID)  # the command's plumbing, not the grid's search
    out = tmp_path / "calibration.json"
    assert main(["sound-calibrate", str(MARACAS), "--out", str(out), "--evaluations", "4", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["file"] == str(out) and set(report["spectrum_error_db"]) == {"before", "source_only", "fitted", "held_out"}
    assert report["spectrum_error_db"]["held_out"] is None and "too short to split" in report["held_out"]["reason"]
    assert SoundCalibration.load(out).report["source"] == "instrument"
    before = out.read_bytes()
    assert main(["sound-calibrate", str(MARACAS), "--out", str(out), "--evaluations", "4"]) == 2
    assert "--overwrite" in capsys.readouterr().err and out.read_bytes() == before
    assert main(["sound-calibrate", str(MARACAS), "--out", str(tmp_path), "--evaluations", "4"]) == 2
    assert "is a folder" in capsys.readouterr().err


def test_a_take_of_strokes_is_split_at_a_gap_and_a_single_hit_is_not():
    from percussion_gym.audio.grain_fit import held_out_split

    rng, rate = np.random.default_rng(0), 44100
    t = np.arange(int(0.8 * rate)) / rate
    strokes = rng.standard_normal(t.size) * (np.exp(-((t - 0.15) / 0.05) ** 2) + np.exp(-((t - 0.55) / 0.05) ** 2))
    cut = held_out_split(strokes, rate)
    assert cut is not None and 0.3 < cut / rate < 0.42  # in the gap between the two strokes
    hit = rng.standard_normal(t.size) * np.exp(-t / 0.03)  # one hit and its decay: the second part is silence
    assert held_out_split(hit, rate) is None
    assert held_out_split(strokes[: int(0.12 * rate)], rate) is None  # too short for two parts


def test_the_small_shakers_two_strokes_give_a_held_out_error(tmp_path, capsys, monkeypatch):
    """Done when of issue #47: fitted on the first stroke, judged on the second and the tail."""
    from percussion_gym.audio import grain_fit

    monkeypatch.setattr(grain_fit, "TEXTURE_GRID", SMALL_GRID)
    shaker = MARACAS.with_name("fluidr3_small_shaker_r.wav")
    assert main(["sound-calibrate", str(shaker), "--out", str(tmp_path / "s.json"), "--evaluations", "12",
                 "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    error, held = report["spectrum_error_db"], report["held_out"]
    assert held["split_s"] is not None and held["held_out_s"][1] == pytest.approx(30428 / 44100)
    assert np.isfinite(error["held_out"]) and error["held_out"] < 0.5 * error["before"], error
    assert set(report["texture"]["held_out"]) >= {"quiet_frame_fraction", "grain_rate_hz", "ridge_height_db"}


@pytest.mark.parametrize("n_samples", [1, 2205])  # one sample; 50 ms
def test_a_too_short_recording_is_refused_as_too_short(tmp_path, capsys, n_samples):
    import soundfile as sf

    path = tmp_path / "short.wav"
    sf.write(path, (0.3 * np.random.default_rng(0).standard_normal(n_samples)).astype(np.float32), 44100)
    assert main(["sound-calibrate", str(path), "--out", str(tmp_path / "c.json")]) == 2
    err = capsys.readouterr().err
    assert f"{path}: the recording is" in err and "too short to calibrate on (at least 80 ms" in err
    assert not (tmp_path / "c.json").exists()


def test_a_recording_made_at_a_low_rate_is_fitted_below_its_own_band_limit(tmp_path):
    """A 22.05 kHz take, resampled to 44.1 kHz, holds nothing above 11 kHz: those bands are
    not the instrument's and are left out (fitting them left 10.8 dB on a tiled maracas)."""
    import librosa
    import soundfile as sf

    from percussion_gym.audio.features import compute_features

    x, rate = sf.read(MARACAS)
    sf.write(tmp_path / "low.flac", librosa.resample(x, orig_sr=rate, target_sr=22050), 22050)
    low = read_recording(tmp_path / "low.flac")
    report = calibrate_instrument(low.samples, low.rate, max_evaluations=4, texture_grid=SMALL_GRID,
                                  texture_evaluations=2, source_rate=low.source_rate).report
    centres = compute_features(np.zeros(2048, np.float32), 44100, fmin=500.0, fmax=16000.0, max_lag_s=0.0).mel_centres_hz
    assert report["bands_fitted"] == int(np.sum(centres < 0.45 * 22050)) < report["bands"]
    # in the bands the take holds, the fit closes most of the gap (measured 1.8 dB of 16.1 after 4
    # evaluations; fitting the empty bands too, with source_rate=None, left 13.1 dB)
    error = report["spectrum_error_db"]
    assert error["fitted"] < 4.0 and error["fitted"] < 0.3 * error["before"], error
