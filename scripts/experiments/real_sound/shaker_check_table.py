"""The shaker check's acceptance table (issue #47): every real recording and the issue's grid of
negatives, each written to a file and read back as a user's would be, then measured.

    python scripts/experiments/real_sound/shaker_check_table.py --out docs/results/shaker_check.md [--overwrite]

Negatives: white, pink and brown noise at 0.05, 1, 25 and 600 s and 8, 44.1 and 48 kHz; noise
amplitude-modulated at 2, 3.5 and 5 Hz (25 s); a tone, a linear sweep and a 60 Hz hum (25 s).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[3]


def noise(n: int, beta: float, rng) -> np.ndarray:
    spectrum = np.fft.rfft(rng.standard_normal(n))
    f = np.fft.rfftfreq(n)
    f[0] = f[1]
    x = np.fft.irfft(spectrum / f ** (beta / 2), n)
    return (0.5 * x / np.abs(x).max()).astype(np.float32)


def negatives(rng):
    for rate in (8000, 44100, 48000):
        for length_s in (0.05, 1.0, 25.0, 600.0):
            for name, beta in (("white", 0), ("pink", 1), ("brown", 2)):
                yield f"{name} noise, {length_s:g} s, {rate / 1000:g} kHz", noise(int(rate * length_s), beta, rng), rate
    t = np.arange(25 * 44100) / 44100
    for hz in (2.0, 3.5, 5.0):
        yield f"noise amplitude-modulated at {hz:g} Hz, 25 s", (0.3 * rng.standard_normal(t.size)
                                                                * np.abs(np.sin(np.pi * hz * t))).astype(np.float32), 44100
    yield "1 kHz tone, 25 s", (0.5 * np.sin(2 * np.pi * 1000 * t)).astype(np.float32), 44100
    yield "sweep 0.5-16 kHz, 25 s", (0.5 * np.sin(2 * np.pi * (500 * t + (15500 / 50) * t**2))).astype(np.float32), 44100
    yield "60 Hz hum with harmonics, 25 s", (0.4 * np.sin(2 * np.pi * 60 * t) + 0.1 * np.sin(2 * np.pi * 180 * t)
                                             ).astype(np.float32), 44100


def judge(path: Path) -> tuple[str, str]:
    """(verdict, the property and its value): the checks sound-calibrate runs before fitting."""
    from percussion_gym.audio.grain_fit import MIN_RECORDING_S, _require_band_share
    from percussion_gym.audio.shaker_check import frame_kurtosis, spectrum_shape_db
    from percussion_gym.demo.recording import read_recording
    from percussion_gym.errors import AudioError

    try:
        recording = read_recording(path)
        x = recording.samples
        if x.size < MIN_RECORDING_S * recording.rate:
            return "refused", f"too short ({1e3 * x.size / recording.rate:.0f} ms)"
        _require_band_share(x, path.name)
        kurt, shape = frame_kurtosis(x), spectrum_shape_db(x, recording.rate, recording.source_rate)
    except AudioError as error:
        return "refused", str(error).split(": ", 1)[1][:80]
    from percussion_gym.audio.shaker_check import MIN_FRAME_KURTOSIS, MIN_SHAPE_DB

    figures = f"kurtosis {kurt:.2f}, shape {shape:.2f} dB"
    if kurt < MIN_FRAME_KURTOSIS:
        return "refused", f"tonal ({figures})"
    if shape < MIN_SHAPE_DB:
        return "refused", f"smooth power law ({figures})"
    return "accepted", figures


def main(argv=None) -> int:
    import soundfile as sf

    from percussion_gym.fileio import write_text_atomic

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True)
    parser.add_argument("--overwrite", action="store_true")
    args = parser.parse_args(argv)
    out = Path(args.out)
    if out.exists() and not args.overwrite:
        sys.exit(f"{out} exists: --overwrite replaces it")
    rows = []
    for path in sorted((ROOT / "tests" / "data" / "real_shakers").glob("*.wav")):
        rows.append((f"real: {path.name}", *judge(path)))
        print(rows[-1], flush=True)
    with tempfile.TemporaryDirectory() as folder:
        for name, samples, rate in negatives(np.random.default_rng(0)):
            path = Path(folder) / "negative.wav"
            sf.write(path, samples, rate)
            rows.append((name, *judge(path)))
            print(rows[-1], flush=True)
    lines = ["# Is it a shaker? The acceptance table (issue #47)", "",
             f"Command: `.venv/bin/python scripts/experiments/real_sound/shaker_check_table.py --out {args.out}` "
             "(the checks `sound-calibrate` runs before fitting: length, band share, "
             "`audio/shaker_check.py`; a recorded target runs the last on its motion segment). Each negative is written to a WAV and read back as a user's file.", "",
             "| recording | verdict | property (value) |", "|---|---|---|"]
    lines += [f"| {name} | {verdict} | {why} |" for name, verdict, why in rows]
    write_text_atomic(out, "\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
