"""A microphone recording of the performance: read, checked, resampled, put on the motion's clock.

Any file libsndfile (through soundfile) decodes, WAV, FLAC, OGG and MP3 among them, or
failing that audioread (librosa's fallback), at any rate and channel count; the channels
are averaged to mono and the result resampled to the synthesis rate (librosa, soxr's
high-quality filter). librosa is the
``recording`` extra (``pip install 'percussion-gym[recording]'``).

Clock convention: ``audio_offset_s`` = audio time − motion time of the same event
(positive when the recording starts before the motion). Motion time ``t`` is audio
time ``t + audio_offset_s``; attached to a :class:`~percussion_gym.demo.demonstration.Demonstration`
the clip's ``offset_s`` (demonstration time of sample 0) is ``-audio_offset_s``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from percussion_gym.demo.units import AUDIO_RATE_HZ as RATE
from percussion_gym.errors import AudioError

TRIM_TOLERANCE_S = 0.05  # a recording trimmed to the take may miss this much of the motion at either end
ROOM_TONE_FRAME_S = 0.02  # the room tone: the recording's quietest frames of this length
SILENT_PEAK = 10.0 ** (-90.0 / 20.0)  # a peak below -90 dBFS: nothing was recorded
FULL_SCALE = 0.999  # |x| at or above this (of full scale 1) counts as clipped
CLIPPED_FRACTION = 0.05  # more than this share of clipped samples: clipped throughout


@dataclass(frozen=True)
class Recording:
    """Mono float32 samples at ``rate`` Hz, as read from ``path`` (its own rate and channels)."""

    samples: np.ndarray
    rate: int
    source_rate: int
    channels: int
    path: str

    @property
    def duration_s(self) -> float:
        return self.samples.size / self.rate

    def motion_segment(self, audio_offset_s: float, duration_s: float,
                       tolerance_s: float = TRIM_TOLERANCE_S) -> np.ndarray:
        """The samples heard over motion time [0, ``duration_s``) (audio time from
        ``audio_offset_s``). A recording trimmed to the take may miss up to ``tolerance_s``
        of the motion at either end: that part is filled with the recording's own room tone
        (:meth:`room_tone`), with a warning naming the amount; more is an :class:`AudioError`."""
        import warnings

        start, stop = audio_offset_s, audio_offset_s + duration_s
        before, after = max(0.0, -start), max(0.0, stop - self.duration_s)  # seconds of motion not recorded
        slack = 0.5 / self.rate + float(tolerance_s)
        if before > slack or after > slack:
            raise AudioError(f"{self.path}: the recording covers motion time {-audio_offset_s:.3f} to "
                             f"{self.duration_s - audio_offset_s:.3f} s; the motion needs 0 to {duration_s:.3f} s "
                             f"(audio_offset_s {audio_offset_s:+.3f} s): shorter than the motion by more than "
                             f"the {1e3 * tolerance_s:.0f} ms a trimmed recording may miss")
        a = int(round(start * self.rate))
        n = int(round(duration_s * self.rate))
        out = np.zeros(n, dtype=np.float32)
        part = self.samples[max(a, 0) : max(a + n, 0)]
        first = max(-a, 0)  # output samples before the recording's first
        out[first : first + part.size] = part
        missing_start, missing_end = first, n - first - part.size
        if missing_start + missing_end > 0:
            tone = self.room_tone(missing_start + missing_end)
            out[:missing_start] = tone[:missing_start]
            out[first + part.size :] = tone[missing_start:]
            if before * 1e3 >= 0.5 or after * 1e3 >= 0.5:
                warnings.warn(f"{self.path}: the recording misses {1e3 * before:.1f} ms of the motion at the start and "
                              f"{1e3 * after:.1f} ms at the end (trimmed to the take?); filled with its own room tone",
                              stacklevel=2)
        return out

    def room_tone(self, n: int) -> np.ndarray:
        """``n`` samples of the room with nothing played: the recording's quietest tenth of
        ``ROOM_TONE_FRAME_S`` frames (by RMS), joined in time order and repeated as needed."""
        frame = max(1, int(round(ROOM_TONE_FRAME_S * self.rate)))
        count = self.samples.size // frame
        if count == 0 or n <= 0:
            return np.zeros(max(n, 0), dtype=np.float32)
        frames = self.samples[: count * frame].reshape(count, frame)
        quiet = np.sort(np.argsort(np.sqrt(np.mean(frames.astype(np.float64) ** 2, axis=1)))[: max(1, count // 10)])
        pool = frames[quiet].ravel()
        return np.resize(pool, n).astype(np.float32)


def _librosa():
    try:
        import librosa
    except ImportError:
        raise AudioError("reading a recording needs librosa: pip install 'percussion-gym[recording]'") from None
    return librosa


def check_samples(samples: np.ndarray, path: str) -> None:
    """An :class:`AudioError` naming ``path`` for audio that cannot be a performance's
    recording: empty, not finite, silent, or clipped throughout (``samples``: (n,) or
    (n, channels), full scale 1)."""
    x = np.asarray(samples)
    if x.size == 0:
        raise AudioError(f"{path}: the recording has no samples")
    finite = np.isfinite(x)
    if not finite.all():
        bad = int(np.flatnonzero(~finite.reshape(x.shape[0], -1).all(axis=1))[0])
        raise AudioError(f"{path}: non-finite sample at index {bad}")
    peak = float(np.max(np.abs(x)))
    if peak < SILENT_PEAK:
        raise AudioError(f"{path}: the recording is silent (peak {20 * np.log10(max(peak, 1e-30)):.0f} dBFS)")
    clipped = float(np.mean(np.abs(x) >= FULL_SCALE))
    if clipped > CLIPPED_FRACTION:
        raise AudioError(f"{path}: the recording is clipped throughout ({100 * clipped:.0f} % of the samples at "
                         "full scale): record again with less gain")


def read_recording(path: str | Path, rate: int = RATE) -> Recording:
    """The recording at ``path`` as mono float32 at ``rate`` Hz (module docstring); an
    :class:`AudioError` naming the file when it is missing, unreadable or fails
    :func:`check_samples` (checked at its own rate, before resampling rings)."""
    path = Path(path)
    if not path.is_file():
        raise AudioError(f"{path}: no such audio file")
    librosa = _librosa()
    try:
        samples, source_rate = _decode(path, librosa)
    except Exception as error:  # libsndfile's and audioread's errors differ by format
        raise AudioError(f"{path}: cannot read it as audio ({type(error).__name__}: {error})") from None
    check_samples(samples.T, str(path))
    mono = samples.mean(axis=0)
    if int(source_rate) != int(rate):
        mono = librosa.resample(mono, orig_sr=int(source_rate), target_sr=int(rate), res_type="soxr_hq")
    return Recording(np.ascontiguousarray(mono, dtype=np.float32), int(rate), int(source_rate), samples.shape[0],
                     str(path))


def _decode(path: Path, librosa) -> tuple[np.ndarray, int]:
    """(samples (channels, n) float32, rate): libsndfile first (WAV, FLAC, OGG, MP3, ...),
    then whatever audioread finds (librosa's fallback, e.g. ffmpeg for AAC)."""
    import warnings

    import soundfile as sf

    try:
        samples, rate = sf.read(str(path), dtype="float32", always_2d=True)
        return samples.T, int(rate)
    except sf.LibsndfileError:
        with warnings.catch_warnings():  # librosa announces the fallback it is about to take
            warnings.simplefilter("ignore")
            samples, rate = librosa.load(path, sr=None, mono=False, dtype=np.float32)
        return np.atleast_2d(samples), int(rate)


def attach(demo, recording: Recording, audio_offset_s: float):
    """``demo`` with ``recording`` as its audio (kept in its NPZ): the clip's sample 0 at
    demonstration time ``-audio_offset_s``."""
    from percussion_gym.demo.demonstration import AudioClip

    return demo.replace(audio=AudioClip(recording.samples, recording.rate, -float(audio_offset_s)))
