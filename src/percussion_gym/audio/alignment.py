"""The recording's clock against the motion's: the offset from the sound itself.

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
explains the recording as well; ``correlation``: the peak's normalised value.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.fft

from percussion_gym.audio.features import compute_features
from percussion_gym.audio.recording import TRIM_TOLERANCE_S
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
                          trim_tolerance_s: float = TRIM_TOLERANCE_S) -> AudioOffset:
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
        raise AudioError(f"the recording ({(n_rec - 2 * pad) * hop_s:.2f} s) is shorter than the motion "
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
