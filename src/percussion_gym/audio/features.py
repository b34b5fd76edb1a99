"""Audio features for comparing noise-like rhythmic sounds (shakers).

Frame-wise spectral distances of two noise renders are dominated by the noise, so
the comparison uses summaries that are stable across noise realisations:

onset: onset-strength envelope, one value per hop: spectral flux of the log-mel
    spectrogram (sum over bands of the half-wave rectified increase in dB from one
    frame to the next). Frame ``i`` is centred at ``i * hop`` samples.
onset_autocorr: autocorrelation of the mean-removed onset envelope for lags
    0..``max_lag_s`` (normalised so lag 0 is 1; all zeros for a flat envelope):
    the tempo / periodicity of the shaking.
mel_db: long-term average mel spectrum, dB (mean power over frames, then dB):
    timbre.
rms_db: RMS level of the whole signal in dB re full scale (absolute; silence
    gives the floor, -120 dB).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import scipy.fft

from percussion_gym.demo.units import AUDIO_RATE_HZ
from percussion_gym.errors import AudioError

DB_FLOOR = -120.0
_POWER_FLOOR = 10.0 ** (DB_FLOOR / 10.0)


@dataclass(frozen=True)
class AudioFeatures:
    rate: int
    hop_s: float  # exact hop (hop samples / rate)
    duration_s: float
    onset: np.ndarray  # (F,)
    onset_autocorr: np.ndarray  # (L,), lag k is k * hop_s
    mel_db: np.ndarray  # (M,)
    mel_centres_hz: np.ndarray  # (M,)
    rms_db: float

    @property
    def frame_times_s(self) -> np.ndarray:
        return np.arange(self.onset.size) * self.hop_s


def _hz_to_mel(f):
    return 2595.0 * np.log10(1.0 + np.asarray(f, dtype=float) / 700.0)


def _mel_to_hz(m):
    return 700.0 * (10.0 ** (np.asarray(m, dtype=float) / 2595.0) - 1.0)


@lru_cache(maxsize=16)
def mel_filterbank(rate: int, n_fft: int, n_mels: int, fmin: float, fmax: float) -> tuple[np.ndarray, np.ndarray]:
    """(filters (n_mels, n_fft//2+1), centres Hz): triangular filters on the HTK mel
    scale, each normalised to unit sum so a band's value is the mean power in it.
    Filters too narrow to contain an FFT bin take the bin nearest their centre."""
    freqs = np.fft.rfftfreq(n_fft, 1.0 / rate)
    edges = _mel_to_hz(np.linspace(_hz_to_mel(fmin), _hz_to_mel(fmax), n_mels + 2))
    lo, centre, hi = edges[:-2], edges[1:-1], edges[2:]
    up = (freqs[None, :] - lo[:, None]) / (centre - lo)[:, None]
    down = (hi[:, None] - freqs[None, :]) / (hi - centre)[:, None]
    fb = np.clip(np.minimum(up, down), 0.0, None)
    empty = fb.sum(axis=1) <= 0
    if empty.any():
        nearest = np.abs(freqs[None, :] - centre[empty, None]).argmin(axis=1)
        fb[np.flatnonzero(empty), nearest] = 1.0
    fb /= fb.sum(axis=1, keepdims=True)
    fb.setflags(write=False)
    return fb.astype(np.float32), centre


@lru_cache(maxsize=8)
def _window(n_fft: int) -> np.ndarray:
    w = np.hanning(n_fft + 2)[1:-1].astype(np.float32)
    # scale so a full-scale sinusoid's power reads as its mean square
    return w / np.sqrt(np.sum(w**2) * n_fft / 2.0)


def compute_features(
    audio: np.ndarray,
    rate: int,
    *,
    hop_s: float = 0.01,
    n_fft: int = 1024,
    n_mels: int = 40,
    fmin: float = 50.0,
    fmax: float | None = None,
    max_lag_s: float = 2.0,
) -> AudioFeatures:
    """Features of mono ``audio`` at ``rate`` Hz (see the module docstring)."""
    audio = np.asarray(audio, dtype=np.float32)
    if audio.ndim != 1:
        raise AudioError(f"compute_features expects mono audio (1-D), got shape {audio.shape}")
    if not np.all(np.isfinite(audio)):
        raise AudioError("audio contains NaN or infinite samples")
    hop = max(1, int(round(hop_s * rate)))
    fmax = rate / 2.0 if fmax is None else min(float(fmax), rate / 2.0)
    fb, centres = mel_filterbank(int(rate), n_fft, n_mels, float(fmin), float(fmax))

    n = audio.size
    n_frames = n // hop + 1
    padded = np.zeros((n_frames - 1) * hop + n_fft, dtype=np.float32)
    padded[n_fft // 2 : n_fft // 2 + n] = audio
    frames = np.lib.stride_tricks.as_strided(
        padded, shape=(n_frames, n_fft), strides=(hop * padded.strides[0], padded.strides[0]), writeable=False
    )
    spec = scipy.fft.rfft(frames * _window(n_fft), axis=1)  # float32 FFT, ~10x numpy's here
    power = spec.real**2 + spec.imag**2
    mel = power.astype(np.float32) @ fb.T  # (F, M)

    log_mel = 10.0 * np.log10(np.maximum(mel, _POWER_FLOOR))
    onset = np.zeros(n_frames)
    if n_frames > 1:
        onset[1:] = np.maximum(np.diff(log_mel, axis=0), 0.0).sum(axis=1)

    mel_db = 10.0 * np.log10(np.maximum(mel.mean(axis=0, dtype=np.float64), _POWER_FLOOR))
    rms = float(np.sqrt(np.mean(audio.astype(np.float64) ** 2))) if n else 0.0
    rms_db = max(DB_FLOOR, 20.0 * np.log10(rms)) if rms > 0 else DB_FLOOR

    return AudioFeatures(
        rate=int(rate),
        hop_s=hop / rate,
        duration_s=n / rate,
        onset=onset,
        onset_autocorr=onset_autocorrelation(onset, int(round(max_lag_s * rate / hop))),
        mel_db=mel_db,
        mel_centres_hz=centres,
        rms_db=float(rms_db),
    )


def onset_autocorrelation(onset: np.ndarray, max_lag: int) -> np.ndarray:
    """Autocorrelation of the mean-removed envelope at lags 0..min(max_lag, F-1),
    divided by lag 0 (biased estimate: long lags taper, as for every clip of the
    same length). A flat envelope gives zeros."""
    x = np.asarray(onset, dtype=float)
    x = x - x.mean() if x.size else x
    max_lag = int(max(0, min(max_lag, x.size - 1)))
    if x.size == 0:
        return np.zeros(0)
    size = 1 << int(np.ceil(np.log2(2 * x.size)))
    f = np.fft.rfft(x, size)
    ac = np.fft.irfft(f.real**2 + f.imag**2, size)[: max_lag + 1]
    if ac[0] <= 1e-12 * max(1.0, float(np.max(np.abs(x))) ** 2):
        return np.zeros(max_lag + 1)
    return ac / ac[0]


def mean_features(features: list[AudioFeatures]) -> AudioFeatures:
    """The expected sound of several renders of one motion: every feature averaged over
    ``features`` (onset envelope, its autocorrelation, mel spectrum in dB, RMS in dB).
    The seeds' chaos makes each render's impact pattern a random sample; the mean keeps
    what the motion decides (how many impacts when, how loud, how bright)."""
    if not features:
        raise AudioError("mean_features needs at least one AudioFeatures")
    first = features[0]
    for f in features[1:]:
        if (f.rate, f.onset.size, f.onset_autocorr.size, f.mel_db.size) != (first.rate, first.onset.size,
                                                                           first.onset_autocorr.size, first.mel_db.size):
            raise AudioError("mean_features: the renders' features have different shapes (rate, frames, bands)")
    return AudioFeatures(
        first.rate, first.hop_s, first.duration_s,
        np.mean([f.onset for f in features], axis=0),
        np.mean([f.onset_autocorr for f in features], axis=0),
        np.mean([f.mel_db for f in features], axis=0),
        first.mel_centres_hz,
        float(np.mean([f.rms_db for f in features])),
    )


def audio_slice(audio: np.ndarray, start_s: float, stop_s: float, rate: int = AUDIO_RATE_HZ) -> np.ndarray:
    """Samples of ``audio`` in [start_s, stop_s) (zero-padded if the audio is shorter)."""
    a, b = int(round(start_s * rate)), int(round(stop_s * rate))
    out = np.zeros(b - a, dtype=np.float32)
    part = np.asarray(audio[a:b], dtype=np.float32)
    out[: part.size] = part
    return out


def span_features(audio: np.ndarray, start_s: float, stop_s: float, rate: int = AUDIO_RATE_HZ, **options) -> AudioFeatures:
    """:func:`compute_features` of ``audio``'s [start_s, stop_s) (:func:`audio_slice`)."""
    return compute_features(audio_slice(audio, start_s, stop_s, rate), rate, **options)
