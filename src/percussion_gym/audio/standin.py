"""Stand-in recordings: what a microphone beside the performer might have heard, made
from a known motion, to test the recorded-sound path without a microphone.

The caxixi along the human's motion (another seed state, and another instrument: every
resonance moved by ``resonance_scale``, drier or longer rings by ``decay_scale``), then
the room and the chain: reverb (an exponentially decaying noise tail of ``reverb_rt60_s``),
a microphone's colouring (a high-pass at ``highpass_hz`` and a presence peak), mains hum
with two harmonics, noise at ``snr_db``, a gain, a clock offset (``audio_offset_s`` of
room sound before the motion starts) and the recorder's rate. Deterministic for a
generator state.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from scipy.signal import butter, fftconvolve, lfilter, resample_poly, sosfilt

from percussion_gym.audio.render import TARGET_FIT_MATERN, TargetFit, render_target
from percussion_gym.audio.synthesis import RATE, ShakerSoundParams, SurfaceSound
from percussion_gym.errors import AudioError


@dataclass(frozen=True)
class StandInSettings:
    """How the stand-in differs from the simulated target (module docstring)."""

    audio_offset_s: float = 0.3  # audio time - motion time (the recorder started first)
    tail_s: float = 0.5  # room sound recorded after the motion ends
    rate: int = 48000
    resonance_scale: float = 1.12
    decay_scale: float = 1.3
    reverb_rt60_s: float = 0.35
    reverb_mix: float = 0.25  # wet share of the signal's energy
    highpass_hz: float = 150.0
    presence_hz: float = 4000.0
    presence_db: float = 5.0
    hum_hz: float = 50.0
    hum_dbfs: float = -45.0
    snr_db: float = 25.0
    gain_db: float = 6.0


def other_instrument(params: ShakerSoundParams, resonance_scale: float, decay_scale: float) -> ShakerSoundParams:
    """``params`` with every resonance moved by ``resonance_scale`` and every ring time
    constant multiplied by ``decay_scale``."""

    def surface(s: SurfaceSound) -> SurfaceSound:
        freqs = tuple(min(f * resonance_scale, 0.45 * params.rate) for f in s.frequencies_hz)
        radii = tuple(1.0 - (1.0 - r) / decay_scale for r in s.pole_radii)
        return replace(s, frequencies_hz=freqs, pole_radii=radii, noise_decay_s=s.noise_decay_s * decay_scale)

    return replace(params, surfaces=tuple(surface(s) for s in params.surfaces))


def _peaking(rate: int, f0: float, gain_db: float, q: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """A peaking-EQ biquad (the audio EQ cookbook's), ``gain_db`` at ``f0``."""
    a = 10.0 ** (gain_db / 40.0)
    w = 2.0 * np.pi * f0 / rate
    alpha = np.sin(w) / (2.0 * q)
    b = np.array([1 + alpha * a, -2 * np.cos(w), 1 - alpha * a])
    den = np.array([1 + alpha / a, -2 * np.cos(w), 1 - alpha / a])
    return b / den[0], den / den[0]


def standin_recording(demo, rng: np.random.Generator, settings: StandInSettings = StandInSettings(),
                      fit: TargetFit = TARGET_FIT_MATERN, sound: ShakerSoundParams | None = None) -> np.ndarray:
    """The stand-in recording of ``demo`` (float32, mono, at ``settings.rate``): the motion
    starts ``settings.audio_offset_s`` into it. ``sound``: the instrument (e.g. a
    calibration's, fitted to a real shaker); None: the default synthesis moved by the
    settings' ``resonance_scale`` and ``decay_scale``."""
    s = settings
    if s.audio_offset_s < 0:
        raise AudioError(f"a stand-in starts before the motion: audio_offset_s must be >= 0, got {s.audio_offset_s}")
    if sound is None:
        sound = other_instrument(ShakerSoundParams(), s.resonance_scale, s.decay_scale)
    dry = render_target(demo, rng, sound=sound, fit=fit).audio.astype(np.float64)
    lead, tail = int(round(s.audio_offset_s * RATE)), int(round(s.tail_s * RATE))
    dry = np.concatenate([np.zeros(lead), dry, np.zeros(tail)])
    t = np.arange(int(s.reverb_rt60_s * RATE)) / RATE
    response = rng.standard_normal(t.size) * np.exp(-6.9 * t / s.reverb_rt60_s)
    response *= np.sqrt(s.reverb_mix / (1.0 - s.reverb_mix) / np.sum(response**2))
    room = dry + fftconvolve(dry, response)[: dry.size]
    room = sosfilt(butter(2, s.highpass_hz, "highpass", fs=RATE, output="sos"), room)
    room = lfilter(*_peaking(RATE, s.presence_hz, s.presence_db), room)
    signal_rms = float(np.sqrt(np.mean(room[lead : room.size - tail] ** 2)))
    noise = rng.standard_normal(room.size) * signal_rms * 10.0 ** (-s.snr_db / 20.0)
    time = np.arange(room.size) / RATE
    hum = sum(10.0 ** (s.hum_dbfs / 20.0) / k * np.sin(2 * np.pi * k * s.hum_hz * time + k) for k in (1, 2, 3))
    heard = (room + noise + hum) * 10.0 ** (s.gain_db / 20.0)
    if s.rate != RATE:
        g = np.gcd(int(s.rate), RATE)
        heard = resample_poly(heard, int(s.rate) // g, RATE // g)
    return heard.astype(np.float32)


def write_standin(path: str | Path, demo, seed: int = 0, settings: StandInSettings = StandInSettings(),
                  sound: ShakerSoundParams | None = None) -> Path:
    """Write :func:`standin_recording` of ``demo`` (the instrument ``sound``) to ``path`` in
    the format its suffix names (.wav, .flac, .ogg, .mp3), atomically."""
    import soundfile as sf

    from percussion_gym.fileio import atomic_output

    path = Path(path)
    formats = {".wav": ("WAV", "PCM_24"), ".flac": ("FLAC", "PCM_24"), ".ogg": ("OGG", "VORBIS"),
               ".mp3": ("MP3", "MPEG_LAYER_III")}
    if path.suffix.lower() not in formats:
        raise AudioError(f"{path}: a stand-in is written as one of {sorted(formats)}")
    audio = standin_recording(demo, np.random.default_rng(seed), settings, sound=sound)
    peak = float(np.max(np.abs(audio)))
    if peak >= 1.0:
        raise AudioError(f"{path}: the stand-in peaks at {peak:.2f} of full scale: lower gain_db")
    kind, subtype = formats[path.suffix.lower()]
    with atomic_output(path) as handle:
        sf.write(handle, audio, int(settings.rate), format=kind, subtype=subtype)
    return path
