"""The real shaker recordings shipped for issue #36: complete, intact, licensed, readable."""

from __future__ import annotations

import hashlib
import json
import struct
from pathlib import Path

import numpy as np
import pytest

from percussion_gym.demo.recording import read_recording
from scripts.experiments.real_shakers.extract import WANTED, read_samples

HERE = Path(__file__).parent
MANIFEST = json.loads((HERE / "manifest.json").read_text())["recordings"]


def test_every_recording_is_listed_intact_and_licensed():
    listed = {entry["file"] for entry in MANIFEST}
    assert listed == {p.name for p in HERE.glob("*.wav")} == {f for f, _ in WANTED.values()}
    for entry in MANIFEST:
        data = (HERE / entry["file"]).read_bytes()
        assert hashlib.sha256(data).hexdigest() == entry["sha256"], entry["file"]
        assert entry["licence"].startswith("MIT") and entry["package"] and entry["version"] and entry["path"]
    assert "Frank Wen" in (HERE / "LICENSE-FluidR3.txt").read_text()
    assert sum(p.stat().st_size for p in HERE.iterdir()) < 2_000_000


def test_each_instrument_keeps_a_held_out_take():
    splits = {}
    for entry in MANIFEST:
        splits.setdefault(entry["sample"].split("(")[0].strip(), set()).add(entry["split"])
    assert splits and all(s == {"train", "held_out"} for s in splits.values()), splits


@pytest.mark.parametrize("entry", MANIFEST, ids=lambda e: e["file"])
def test_the_recordings_read_as_broadband_shaker_sound(entry):
    recording = read_recording(HERE / entry["file"])
    x = np.asarray(recording.samples, dtype=np.float64).reshape(-1)
    assert recording.rate == entry["rate_hz"] and x.size == entry["n_samples"]
    spectrum = np.abs(np.fft.rfft(x)) ** 2
    freqs = np.fft.rfftfreq(x.size, 1.0 / recording.rate)
    assert 2_000 < float((freqs * spectrum).sum() / spectrum.sum()) < 16_000  # a grain, not a tone or a thump


def test_the_extractor_reads_a_soundfonts_samples(tmp_path):
    """A minimal SoundFont 2: two named samples in smpl, found by their headers."""
    pcm = np.arange(-50, 50, dtype="<i2")

    def chunk(cid: bytes, payload: bytes) -> bytes:
        return cid + struct.pack("<I", len(payload)) + payload + (b"\0" if len(payload) % 2 else b"")

    def header(name: str, start: int, end: int) -> bytes:
        return name.encode().ljust(20, b"\0") + struct.pack("<5I", start, end, start, end, 22050) + b"\0" * 6

    sdta = chunk(b"LIST", b"sdta" + chunk(b"smpl", pcm.tobytes()))
    pdta = chunk(b"LIST", b"pdta" + chunk(b"shdr", header("A", 0, 40) + header("B", 40, 100) + header("EOS", 0, 0)))
    path = tmp_path / "tiny.sf2"
    path.write_bytes(chunk(b"RIFF", b"sfbk" + sdta + pdta))
    data, headers = read_samples(path)
    assert headers["A"] == (0, 40, 22050) and headers["B"] == (40, 100, 22050)
    np.testing.assert_array_equal(data[40:100], pcm[40:100])
    (tmp_path / "not.sf2").write_bytes(b"RIFF\0\0\0\0WAVE")
    with pytest.raises(SystemExit, match="not a SoundFont 2 file"):
        read_samples(tmp_path / "not.sf2")


@pytest.mark.long
def test_the_calibration_fitted_on_one_take_predicts_the_held_out_take_of_its_instrument():
    """Issue #36's goal, out of sample: ``sound-calibrate``'s fit on the train maracas, heard
    against the held-out maracas take (never fitted), is within 3 dB of its long-term
    spectrum, and nearer to it than to the other instruments' held-out takes (measured: 1.9 dB
    against 5.4 and 6.9 dB at 40 evaluations; a fit to white noise is 11-14 dB from all three).
    Its texture lies within the real recordings' spread (widened by the fitted model's
    render-to-render sd: the left and right takes of a sample are near copies, so the spread
    alone is narrow)."""
    from percussion_gym.audio.grain_fit import calibrate_instrument, predicted_spectrum_error_db
    from percussion_gym.audio.texture import FIGURES, texture

    def take(instrument: str, split: str):
        entry = next(e for e in MANIFEST if e["sample"].startswith(instrument) and e["split"] == split)
        return read_recording(HERE / entry["file"])

    train = take("Maracas", "train")
    calibration = calibrate_instrument(train.samples, train.rate, max_evaluations=40)
    report = calibration.report
    assert report["spectrum_error_db"]["before"] > 15.0
    held_out = {name: predicted_spectrum_error_db(calibration.sound, take(name, "held_out").samples)
                for name in ("Maracas", "Small Shaker", "Cabasa")}
    assert held_out["Maracas"] <= 3.0, held_out
    assert held_out["Maracas"] < min(held_out["Small Shaker"], held_out["Cabasa"]) - 1.5, held_out
    real = [texture(read_recording(HERE / e["file"]).samples, 44100).as_dict() for e in MANIFEST]
    for name in FIGURES:
        lo, hi = min(t[name] for t in real), max(t[name] for t in real)
        sd = report["texture"]["fitted_sd"][name]
        assert lo - sd <= report["texture"]["fitted"][name] <= hi + sd, (name, report["texture"]["fitted"][name], lo, hi, sd)
