"""Is it a shaker? Two measurable properties of a shaken instrument, checked before a
recording is calibrated on (``sound-calibrate``) or scored against (a recorded target).

Band power alone cannot tell: the calibration's EQ has ±20 dB at half-octave nodes and
shapes any broadband spectrum (white noise once calibrated to 0.47 dB). So:

* **not tonal**: the median kurtosis of the band-passed signal (``FMIN_HZ``–``FMAX_HZ``)
  over the louder half of its 20 ms frames is at least ``MIN_FRAME_KURTOSIS``. A tone or a
  sweep is 1.5 (a sinusoid), Gaussian noise 3, the real shakers 4.4–5.2 and the simulated
  caxixi 3.6 (many short grains: heavy-tailed);
* **a shaped spectrum, not a power law**: the long-term band spectrum (the calibration's
  mel bands, those the recorder could hold) deviates from its best straight line in dB over
  log frequency by at least ``MIN_SHAPE_DB`` RMS. White, pink and brown noise, at any length
  from 0.1 s and rate from 8 kHz, are 0.04–1.14 dB; amplitude-modulated noise (strokes with
  no grains inside them) 0.13–0.29 dB; sweeps 0.01–0.02 dB. The real shakers' resonances make
  3.05–6.13 dB, the simulated caxixi's 8.8 dB (docs/results/real_sound.md).

The thresholds sit between the two sets as measured; a real shaker whose spectrum were a
smooth power law would be refused, which none of the shipped recordings is.
"""

from __future__ import annotations

import numpy as np

from percussion_gym.audio.sound_calibration import FLOOR_DB, FMAX_HZ, FMIN_HZ, spectrum_db
from percussion_gym.audio.synthesis import RATE
from percussion_gym.errors import AudioError

FRAME_S = 0.02
MIN_FRAME_KURTOSIS = 2.5
MIN_SHAPE_DB = 2.0


def frame_kurtosis(recording: np.ndarray, rate: int = RATE) -> float:
    """The median kurtosis (3 for Gaussian noise) of the band-passed ``recording`` over the
    louder half of its ``FRAME_S`` frames."""
    from scipy.signal import butter, sosfiltfilt
    from scipy.stats import kurtosis

    x = np.asarray(recording, dtype=np.float64).reshape(-1)
    band = sosfiltfilt(butter(4, [FMIN_HZ, min(FMAX_HZ, 0.45 * rate)], "bandpass", fs=rate, output="sos"), x)
    n = int(round(FRAME_S * rate))
    frames = band[: band.size // n * n].reshape(-1, n)
    if frames.shape[0] == 0:
        return float("nan")
    rms = np.sqrt(np.mean(frames**2, axis=1))
    loud = frames[rms >= np.median(rms)]
    return float(np.median(kurtosis(loud, axis=1, fisher=False)))


def spectrum_shape_db(recording: np.ndarray, rate: int = RATE, source_rate: int | None = None) -> float:
    """The RMS deviation (dB) of ``recording``'s long-term band spectrum from its best power law,
    over the bands the recorder could hold (below 0.45 of ``source_rate``) and heard (within
    ``FLOOR_DB`` of the loudest)."""
    from percussion_gym.audio.features import compute_features

    db = spectrum_db(np.asarray(recording, dtype=np.float32).reshape(-1), rate)
    centres = compute_features(np.zeros(2048, np.float32), rate, fmin=FMIN_HZ, fmax=FMAX_HZ, max_lag_s=0.0).mel_centres_hz
    held = centres < (np.inf if source_rate is None else 0.45 * float(source_rate))
    heard = held & (db > db[held].max() - FLOOR_DB)
    line = np.column_stack([np.log2(centres[heard]), np.ones(int(heard.sum()))])
    coef, *_ = np.linalg.lstsq(line, db[heard], rcond=None)
    return float(np.sqrt(np.mean((db[heard] - line @ coef) ** 2)))


def check_shaker(recording: np.ndarray, rate: int = RATE, source_rate: int | None = None,
                 path: str = "recording") -> dict:
    """The two properties of the module docstring, measured; an :class:`AudioError` naming
    ``path``, the property that failed and its value when ``recording`` is not a shaker's."""
    kurt = frame_kurtosis(recording, rate)
    if not kurt >= MIN_FRAME_KURTOSIS:
        raise AudioError(f"{path}: not a shaker recording: it is tonal (median frame kurtosis {kurt:.2f}, a tone or "
                         f"a sweep is 1.5; a shaker's grains make at least {MIN_FRAME_KURTOSIS})")
    shape = spectrum_shape_db(recording, rate, source_rate)
    if shape < MIN_SHAPE_DB:
        raise AudioError(f"{path}: not a shaker recording: its spectrum is a smooth power law, as noise's is (it "
                         f"deviates {shape:.2f} dB RMS from one; a shaker's resonances make at least {MIN_SHAPE_DB} dB)")
    return {"frame_kurtosis": kurt, "spectrum_shape_db": shape}
