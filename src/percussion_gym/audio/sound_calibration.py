"""A calibration of the synthesis, whichever model fitted it: the
:class:`SoundCalibration` (the fitted
:class:`~percussion_gym.audio.synthesis.ShakerSoundParams` and what the fit changed, saved
and loaded as JSON), the band range both fits match and their spectrum error.

Two models fit one: the plain model (:mod:`percussion_gym.audio.plain_fit`: the
resonances' frequency and ring scales, the noise share, the surfaces' gains, fitted to a
recording along the simulated motion; the env's calibration_model "plain") and the grain model
(:mod:`percussion_gym.audio.grain_fit`: the grain, microphone and room, from a take or
from the instrument alone; "grain").
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from percussion_gym.audio.features import compute_features
from percussion_gym.audio.synthesis import RATE, GrainSound, MicRoom, ShakerSoundParams, SurfaceSound
from percussion_gym.errors import AudioError

FMIN_HZ = 500.0  # the calibration's and the recording target's lowest band (hum, rumble below)
FMAX_HZ = 16000.0  # and highest: lossy codecs (MP3, Vorbis at usual rates) cut above about 16 kHz
FLOOR_DB = 60.0  # bands this far below the recording's loudest band are left out of the fit (nothing heard)
FORMAT = "percussion_gym.sound_calibration/1"


def spectrum_db(audio: np.ndarray, rate: int = RATE) -> np.ndarray:
    """The long-term mel spectrum (dB) the calibration matches (bands ``FMIN_HZ`` to ``FMAX_HZ``)."""
    return compute_features(audio, rate, fmin=FMIN_HZ, fmax=FMAX_HZ, max_lag_s=0.0).mel_db


def band_error_db(relative_power: np.ndarray) -> float:
    """RMS over the bands of a spectrum's level relative to the recording's, dB."""
    return float(np.sqrt(np.mean((10.0 * np.log10(np.maximum(relative_power, 1e-12))) ** 2)))


@dataclass(frozen=True)
class SoundCalibration:
    """Synthesis parameters fitted to a recording, and what the fit changed."""

    sound: ShakerSoundParams
    scales: dict = field(default_factory=dict)  # group -> {"frequency": x, "decay": x}
    noise_mix: float | None = None
    report: dict = field(default_factory=dict)  # gaps before / after, recording, evaluations

    def as_dict(self) -> dict:
        return {"format": FORMAT, "sound": asdict(self.sound), "scales": self.scales, "noise_mix": self.noise_mix,
                "report": self.report}

    def save(self, path: str | Path) -> Path:
        from percussion_gym.fileio import write_text_atomic

        path = Path(path)
        write_text_atomic(path, json.dumps(self.as_dict(), indent=2))
        return path

    @classmethod
    def load(cls, path: str | Path) -> SoundCalibration:
        """A calibration saved by :meth:`save`; an :class:`AudioError` naming the file otherwise."""
        from percussion_gym.fileio import read_json

        path = Path(path)
        data = read_json(path, "a sound calibration", AudioError)
        return cls.load_dict(data, str(path))

    @classmethod
    def load_dict(cls, data, where: str = "calibration") -> SoundCalibration:
        """A calibration from :meth:`as_dict`'s form."""
        path = where
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            raise AudioError(f"{path}: not a sound calibration (expected \"format\": \"{FORMAT}\")")
        try:
            raw = data["sound"]
            surfaces = tuple(SurfaceSound(**{k: tuple(v) if isinstance(v, list) else v for k, v in s.items()})
                             for s in raw["surfaces"])
            grain = None if raw.get("grain") is None else GrainSound(**raw["grain"])
            mic = None if raw.get("mic") is None else MicRoom(**{k: tuple(v) if isinstance(v, list) else v
                                                                  for k, v in raw["mic"].items()})
            sound = ShakerSoundParams(surfaces, float(raw["seeds_per_simulated_seed"]), float(raw["level"]),
                                      int(raw["rate"]), grain, mic)
        except (KeyError, TypeError, AudioError) as error:
            raise AudioError(f"{path}: the calibration's sound parameters are malformed ({error})") from None
        return cls(sound, dict(data.get("scales", {})), data.get("noise_mix"), dict(data.get("report", {})))
