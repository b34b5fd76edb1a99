"""Is it a shaker? The real recordings are accepted; noises, tones and sweeps are refused (issue #47)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("librosa")
sf = pytest.importorskip("soundfile")

from percussion_gym.audio.shaker_check import MIN_FRAME_KURTOSIS, MIN_SHAPE_DB, check_shaker  # noqa: E402
from percussion_gym.cli import main  # noqa: E402
from percussion_gym.demo.recording import read_recording  # noqa: E402
from percussion_gym.errors import AudioError  # noqa: E402
from scripts.experiments.real_sound.shaker_check_table import noise as coloured_noise  # noqa: E402

SHAKERS = Path(__file__).parents[1] / "data" / "real_shakers"


def negatives(rng):
    """(name, samples, rate): what a shaker is not (the issue's grid, at lengths CI affords)."""
    for rate in (8000, 44100, 48000):
        for length_s in (0.1, 1.0):
            for name, beta in (("white", 0), ("pink", 1), ("brown", 2)):
                yield f"{name} {length_s} s {rate} Hz", coloured_noise(int(rate * length_s), beta, rng), rate
    t = np.arange(3 * 44100) / 44100
    for hz in (2.0, 3.5, 5.0):  # strokes with no grains inside them: an envelope test alone accepts it
        yield f"noise amplitude-modulated at {hz} Hz", (0.3 * rng.standard_normal(t.size) * np.abs(np.sin(np.pi * hz * t))
                                                         ).astype(np.float32), 44100
    yield "a 1 kHz tone", (0.5 * np.sin(2 * np.pi * 1000 * t)).astype(np.float32), 44100
    yield "a sweep 500 Hz to 16 kHz", (0.5 * np.sin(2 * np.pi * (500 * t + (15500 / 6) * t**2))).astype(np.float32), 44100


@pytest.mark.parametrize("path", sorted(SHAKERS.glob("*.wav")), ids=lambda p: p.name)
def test_every_real_shaker_recording_is_accepted(path):
    recording = read_recording(path)
    found = check_shaker(recording.samples, recording.rate, recording.source_rate, path.name)
    assert found["frame_kurtosis"] >= MIN_FRAME_KURTOSIS and found["spectrum_shape_db"] >= MIN_SHAPE_DB


def test_noises_tones_and_sweeps_are_refused_by_a_named_property(tmp_path):
    rng = np.random.default_rng(0)
    for name, samples, rate in negatives(rng):
        path = tmp_path / "negative.wav"
        sf.write(path, samples, rate)
        recording = read_recording(path)
        with pytest.raises(AudioError, match=r"negative.wav: not a shaker recording: (it is tonal|its spectrum is a "
                                             r"smooth power law)"):
            check_shaker(recording.samples, recording.rate, recording.source_rate, str(path))


def test_sound_calibrate_refuses_white_noise_in_one_line_and_writes_nothing(tmp_path, capsys):
    """Once calibrated to 0.47 dB (issue #47): now refused before any fitting."""
    path = tmp_path / "noise.wav"
    sf.write(path, coloured_noise(8000 * 10, 0, np.random.default_rng(1)), 8000)
    assert main(["sound-calibrate", str(path), "--out", str(tmp_path / "c.json")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "noise.wav: not a shaker recording: its spectrum is a smooth power law" in err[0]
    assert not (tmp_path / "c.json").exists()


def test_the_report_holds_what_the_check_measured(tmp_path, capsys, monkeypatch):
    from percussion_gym.audio import grain_fit

    monkeypatch.setattr(grain_fit, "TEXTURE_GRID", {"grains_per_impact": (4,), "spread_s": (4e-3,), "room": ((0.0, 0.0),)})
    assert main(["sound-calibrate", str(SHAKERS / "fluidr3_cabasa_l.wav"), "--out", str(tmp_path / "c.json"),
                 "--evaluations", "2", "--json"]) == 0
    found = json.loads(capsys.readouterr().out)["shaker_check"]
    assert found["spectrum_shape_db"] >= MIN_SHAPE_DB and found["frame_kurtosis"] >= MIN_FRAME_KURTOSIS


def test_listen_and_refine_refuse_noise_as_a_target_even_with_the_offset_and_write_nothing(tmp_path, capsys):
    """Noise once scored 1.000 against samba (loudness the only term left): refused, no folder."""
    from percussion_gym.demo.readers.native import write_npz
    from percussion_gym.demo.synthetic import perform

    npz = write_npz(perform("samba", 0, duration_s=2.0).measured, tmp_path / "short.npz")
    sf.write(tmp_path / "noise.wav", coloured_noise(44100 * 3, 0, np.random.default_rng(2)), 44100)
    for command in ("listen", "refine"):
        out = tmp_path / command
        assert main([command, str(npz), "--audio", str(tmp_path / "noise.wav"), "--audio-offset", "0",
                     "--out", str(out)]) == 2
        assert "noise.wav: not a shaker recording" in capsys.readouterr().err and not out.exists(), command
