"""Texture figures of a shaker sound: what a long-term spectrum cannot tell.

Two sounds can share a long-term spectrum and still differ in texture: a real shaker
is a continuous grain of many small collisions, a few simulated seeds are clicks with
silence between them and narrow resonance lines. Three figures tell them apart, each
computed over the sounding span (from the first to the last frame within
``SPAN_DB`` of the loudest, so that a single hit and a long take compare alike):

quiet_frame_fraction: the share of the span's frames (``FRAME_S``) more than
    ``QUIET_DB`` below the loudest frame: the silences inside the sound.
grain_rate_hz: local maxima per second of the frame level (above ``GRAIN_BAND_HZ``)
    that stand ``GRAIN_PROMINENCE_DB`` above both neighbouring minima: the collisions
    one hears as separate grains.
ridge_height_db: the 95th percentile over frequency (``RIDGE_BAND_HZ``) of the fine
    long-term spectrum (Welch, ``RIDGE_NFFT`` points) above its own running median over
    a third of an octave: how far narrow resonance lines stand out of the grain.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from percussion_gym.errors import AudioError

FRAME_S = 0.002
SPAN_DB = 40.0
QUIET_DB = 40.0
GRAIN_BAND_HZ = 2000.0
GRAIN_PROMINENCE_DB = 3.0
RIDGE_BAND_HZ = (1000.0, 16000.0)
RIDGE_NFFT = 256
FIGURES = ("quiet_frame_fraction", "grain_rate_hz", "ridge_height_db")


@dataclass(frozen=True)
class Texture:
    """The texture figures (module docstring) and the span they were measured over, s."""

    quiet_frame_fraction: float
    grain_rate_hz: float
    ridge_height_db: float
    span_s: float

    def as_dict(self) -> dict:
        return asdict(self)


def _frame_db(audio: np.ndarray, rate: int) -> np.ndarray:
    n = max(1, int(round(FRAME_S * rate)))
    count = audio.size // n
    frames = audio[: count * n].astype(np.float64).reshape(count, n)
    return 10.0 * np.log10(np.maximum(np.mean(frames**2, axis=1), 1e-30))


def _span(level_db: np.ndarray) -> slice:
    loud = np.flatnonzero(level_db > level_db.max() - SPAN_DB)
    return slice(int(loud[0]), int(loud[-1]) + 1)


def texture(audio: np.ndarray, rate: int) -> Texture:
    """The texture figures of mono ``audio`` at ``rate`` Hz (module docstring); an
    :class:`AudioError` for audio shorter than ten frames or silent."""
    from scipy.signal import butter, find_peaks, sosfiltfilt

    x = np.asarray(audio, dtype=np.float64).reshape(-1)
    if x.size < 10 * FRAME_S * rate:
        raise AudioError(f"texture needs at least {10 * FRAME_S * 1e3:.0f} ms of audio, got {1e3 * x.size / rate:.1f} ms")
    if not np.any(x):
        raise AudioError("texture of silence is undefined")
    level = _frame_db(x, rate)
    span = _span(level)
    span_s = (span.stop - span.start) * FRAME_S
    quiet = float(np.mean(level[span] < level.max() - QUIET_DB))
    high = sosfiltfilt(butter(4, GRAIN_BAND_HZ, "highpass", fs=rate, output="sos"), x)
    grains, _ = find_peaks(_frame_db(high, rate)[span], prominence=GRAIN_PROMINENCE_DB)
    n = int(round(FRAME_S * rate))
    ridge = _ridge_height_db(x[span.start * n: span.stop * n], rate)
    return Texture(quiet, grains.size / span_s, ridge, float(span_s))


def _ridge_height_db(part: np.ndarray, rate: int) -> float:
    """The 95th percentile over ``RIDGE_BAND_HZ`` of the Welch spectrum above its running
    median over a third of an octave (module docstring)."""
    from scipy.signal import welch

    freqs, power = welch(part, rate, nperseg=min(RIDGE_NFFT, part.size), noverlap=None)
    db = 10.0 * np.log10(np.maximum(power, 1e-30))
    step = freqs[1] - freqs[0]
    band = (freqs >= RIDGE_BAND_HZ[0]) & (freqs <= min(RIDGE_BAND_HZ[1], rate / 2))
    ridge = []
    for k in np.flatnonzero(band):
        half = max(1, int(round(freqs[k] * (2 ** (1 / 6) - 1) / step)))
        ridge.append(db[k] - np.median(db[max(0, k - half): k + half + 1]))
    return float(np.percentile(ridge, 95)) if ridge else 0.0
