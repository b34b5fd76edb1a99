"""Audio to motion: the recording's clock against the motion's: the offset from the sound itself.

The caxixi simulated along the motion (the target's renders) and the recording hear the
same strokes at the same motion times, whatever the seeds' chaos and the room do to each
impact. Both become onset envelopes (spectral flux of the log-mel spectrogram at a
``hop_s`` of 2 ms, bands above ``fmin_hz`` so that mains hum and room rumble do not
count; a static microphone colouring cancels in the log difference), their
cross-correlation is taken over every lag at which the motion lies inside the
recording, and the peak, refined by a parabola through its neighbours, is
``audio_offset_s`` (audio time − motion time of the same event, :mod:`.recording`).

``confidence``: 1 − (the highest correlation farther than ``exclusion_s`` from the
peak) / (the peak): 0 when another lag (a beat earlier or later, in a steady rhythm)
explains the recording as well; ``correlation``: the peak's normalised value;
``candidates``: the highest peaks (the beat's twins). Below ``LOW_CONFIDENCE`` the target
asks for the offset instead of guessing (:func:`require_confident`). On the built-in
styles' 20 s takes the twins correlate 0.10–0.18 against the peak's 0.54–0.78 (confidence
0.74–0.83, error under 2 ms, trimmed or not: scripts/experiments/sync/audio_offsets.py).

A recording may miss up to ``TRIM_TOLERANCE_S`` of the motion at either end (trimmed to
the take): those lags are searched too, and :meth:`.Recording.motion_segment` fills the
missing part with the recording's room tone.

(Audio to motion. The project's four alignments, one module each: motion to motion
(:mod:`percussion_gym.trajectory.motion_alignment`), audio to motion
(:mod:`percussion_gym.audio.audio_offset`), stream to stream
(:mod:`percussion_gym.demo.stream_sync`) and IMU to camera
(:mod:`percussion_gym.demo.readers.imu_camera_sync`).)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.fft

from percussion_gym.audio.features import compute_features
from percussion_gym.demo.recording import TRIM_TOLERANCE_S
from percussion_gym.errors import AudioError

HOP_S = 0.002
FMIN_HZ = 500.0  # a caxixi's sound is above 1 kHz; hum and rumble are below
LOW_CONFIDENCE = 0.1


@dataclass(frozen=True)
class AudioOffset:
    """An estimated clock offset (module docstring)."""

    audio_offset_s: float
    confidence: float
    correlation: float
    method: str = "onset cross-correlation"
    candidates: tuple = ()  # ((audio_offset_s, correlation), ...): the highest peaks, best first

    def as_dict(self) -> dict:
        return {"audio_offset_s": self.audio_offset_s, "confidence": self.confidence,
                "correlation": self.correlation, "method": self.method,
                "candidates": [{"audio_offset_s": lag, "correlation": c} for lag, c in self.candidates]}


def onset_envelope(audio: np.ndarray, rate: int, hop_s: float = HOP_S, fmin_hz: float = FMIN_HZ) -> np.ndarray:
    """The onset envelope used for alignment, one value per ``hop_s``, mean removed."""
    onset = compute_features(audio, rate, hop_s=hop_s, n_fft=512, n_mels=40, fmin=fmin_hz, max_lag_s=0.0).onset
    return onset - onset.mean()


def estimate_audio_offset(recording: np.ndarray, simulated: list[np.ndarray], rate: int, *,
                          exclusion_s: float = 0.1, hop_s: float = HOP_S,
                          trim_tolerance_s: float = TRIM_TOLERANCE_S, path: str = "the recording") -> AudioOffset:
    """The offset of ``recording`` (mono, ``rate`` Hz) against the sound simulated along
    the motion (``simulated``: one or more renders from motion time 0, their envelopes
    averaged: the sound the motion makes in expectation), module docstring. The motion may
    stick out of the recording by up to ``trim_tolerance_s`` at either end (a recording
    trimmed to the take)."""
    if not simulated:
        raise AudioError("estimating the offset needs at least one simulated render of the motion")
    reference = np.mean([onset_envelope(np.asarray(a, np.float32), rate, hop_s) for a in simulated], axis=0)
    heard = onset_envelope(np.asarray(recording, np.float32), rate, hop_s)
    pad = int(round(trim_tolerance_s / hop_s))
    heard = np.concatenate([np.zeros(pad), heard, np.zeros(pad)])  # the envelope's mean: neither onset nor quiet
    n_ref, n_rec = reference.size, heard.size
    if n_rec < n_ref:
        raise AudioError(f"{path}: the recording ({(n_rec - 2 * pad) * hop_s:.2f} s) is shorter than the motion "
                         f"({n_ref * hop_s:.2f} s) by more than the {1e3 * trim_tolerance_s:.0f} ms a trimmed "
                         "recording may miss")
    size = scipy.fft.next_fast_len(n_rec + n_ref)
    spectrum = scipy.fft.rfft(heard, size) * np.conj(scipy.fft.rfft(reference, size))
    correlation = scipy.fft.irfft(spectrum, size)[: n_rec - n_ref + 1]  # lag k: the motion starts k hops in
    # normalise by the energy of the recording under the motion at each lag
    energy = np.concatenate([[0.0], np.cumsum(heard**2)])
    window = np.sqrt(np.maximum(energy[n_ref:] - energy[:-n_ref], 1e-30))
    normalised = correlation / (window[: correlation.size] * np.sqrt(np.sum(reference**2)) + 1e-30)
    k = int(np.argmax(normalised))
    shift = 0.0
    if 0 < k < normalised.size - 1:  # a parabola through the peak and its neighbours
        y0, y1, y2 = normalised[k - 1 : k + 2]
        curvature = y0 - 2 * y1 + y2
        if curvature < 0:
            shift = float(np.clip(0.5 * (y0 - y2) / curvature, -0.5, 0.5))
    peak = float(normalised[k])
    far = np.abs(np.arange(normalised.size) - k) * hop_s > exclusion_s
    second = float(normalised[far].max()) if far.any() else 0.0
    confidence = float(np.clip(1.0 - max(second, 0.0) / peak, 0.0, 1.0)) if peak > 0 else 0.0
    exact_hop_s = max(1, int(round(hop_s * rate))) / rate
    # the other peaks (local maxima farther than exclusion_s from every higher one): a steady beat's twins
    order, kept = np.argsort(normalised)[::-1], [k]
    for j in order[: min(order.size, 20000)]:
        if len(kept) == 4:
            break
        if all(abs(int(j) - i) * hop_s > exclusion_s for i in kept):
            kept.append(int(j))
    candidates = tuple(((i - pad + (shift if i == k else 0.0)) * exact_hop_s, float(normalised[i])) for i in kept)
    return AudioOffset((k - pad + shift) * exact_hop_s, confidence, peak, candidates=candidates)


def require_confident(offset: AudioOffset, path: str) -> AudioOffset:
    """``offset`` if its confidence is at least ``LOW_CONFIDENCE``; otherwise an
    :class:`AudioError` naming the candidate offsets and asking for the offset rather than
    guessing (a steady loop, or a recording of something else, fits many lags alike)."""
    if offset.method == "given" or offset.confidence >= LOW_CONFIDENCE:
        return offset
    listed = ", ".join(f"{lag:+.3f} s ({c:.2f})" for lag, c in offset.candidates[:4])
    raise AudioError(f"{path}: the recording's offset is ambiguous (confidence {offset.confidence:.2f}): the offsets "
                     f"{listed} fit about equally well (a steady rhythm repeats itself, or the recording is of "
                     "another performance). Give it: --audio-offset SECONDS on the CLI, audio_offset_s= in the env, "
                     "or start the take with a sync tap")
