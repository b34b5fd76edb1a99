"""Shaker sound from simulated impacts (a physics-driven PhISEM).

PhISEM (Cook's particle model, as in STK's Shakers) excites a few two-pole
resonators with short decaying noise bursts, one per particle collision, and
sends the sum through ``1 - z^-1``. Here the collisions are not random: they are
the simulated :class:`~percussion_gym.sim.events.ImpactEvents`, and every
surface class (woven wall, hard bottom, top, seed-seed) has its own sound.

Signal chain of one surface (all linear in the impulses, so the output level is
absolute and proportional to the impulse; there is NO per-clip normalisation)::

    a[n]   = sum of impulses (N s) of the surface's events landing on sample n
             (one np.bincount: the cost does not depend on the event count)
    env[n] = sqrt(1 - q^2) * sum_k q^k a[n-k]        one-pole decay, q = exp(-1/(decay fs))
    x[n]   = (1 - noise_mix) a[n] + noise_mix * w[n] env[n]     w: unit-variance white noise
    y      = x * contact pulse * (sum of two-pole resonators) * (1 - z^-1)

The texture of an event (the "noise burst" of the many small grain contacts a
simulated seed stands for) is white noise gated by ``env``: each event opens an
exponentially decaying gate of height proportional to its impulse, overlapping
events add. That costs one multiplication per sample and one IIR filter per
surface however many events there are. ``sqrt(1 - q^2)`` makes the burst energy
equal to ``impulse^2`` whatever the decay. The contact pulse is a raised cosine
of the contact time with unit sum (the force of a Hertz-like contact, whose
integral is the impulse): it is the low-pass that makes soft, long contacts dull.
The FIR pulse, the parallel resonator bank and the differentiator are merged into
one rational filter, so a surface costs two ``lfilter`` calls.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np
from scipy.signal import lfilter

from percussion_gym.errors import AudioError
from percussion_gym.sim.events import SURFACES, ImpactEvents

RATE = 44100


@dataclass(frozen=True)
class SurfaceSound:
    """The sound of impacts on one surface class.

    frequencies_hz: centre frequencies of the two-pole resonators, Hz
    pole_radii: pole radius of each resonator at ``RATE`` (44.1 kHz); the ring
        time constant is about ``1 / (RATE (1 - r))``: 0.96 -> 0.57 ms, 0.985 -> 1.5 ms.
        For other sample rates the radius is converted to keep the time constant.
    gains: linear gain of each resonator (each has unit gain at its centre)
    contact_time_s: duration of the contact force pulse (raised cosine), s
    noise_decay_s: time constant of the noise-burst envelope, s
    noise_mix: 0 = pure clicks, 1 = pure noise bursts
    """

    frequencies_hz: tuple[float, ...]
    pole_radii: tuple[float, ...]
    gains: tuple[float, ...]
    contact_time_s: float
    noise_decay_s: float
    noise_mix: float = 0.8

    def __post_init__(self) -> None:
        n = len(self.frequencies_hz)
        if n == 0 or len(self.pole_radii) != n or len(self.gains) != n:
            raise AudioError(
                "SurfaceSound needs as many pole radii and gains as frequencies "
                f"(got {n}, {len(self.pole_radii)}, {len(self.gains)})"
            )
        if not all(0.0 < r < 1.0 for r in self.pole_radii):
            raise AudioError(f"pole radii must be in (0, 1), got {self.pole_radii}")
        if not all(f > 0 for f in self.frequencies_hz):
            raise AudioError(f"resonator frequencies must be positive, got {self.frequencies_hz}")
        if not self.contact_time_s > 0 or not self.noise_decay_s > 0:
            raise AudioError("contact_time_s and noise_decay_s must be positive")
        if not 0.0 <= self.noise_mix <= 1.0:
            raise AudioError(f"noise_mix must be in [0, 1], got {self.noise_mix}")

    def contact_pulse(self, rate: int) -> np.ndarray:
        """Raised-cosine force pulse of the contact time, unit sum (FIR taps)."""
        n = max(1, int(round(self.contact_time_s * rate)))
        k = np.arange(1, n + 1)
        pulse = 0.5 * (1.0 - np.cos(2.0 * np.pi * k / (n + 1)))
        return pulse / pulse.sum()

    def filter_coefficients(self, rate: int) -> tuple[np.ndarray, np.ndarray]:
        """(b, a) of contact pulse * resonator bank * (1 - z^-1) as one filter."""
        dens, nums = [], []
        for f, r44, g in zip(self.frequencies_hz, self.pole_radii, self.gains):
            if f >= rate / 2:
                raise AudioError(f"resonator at {f} Hz is above the Nyquist frequency of {rate} Hz")
            r = r44 ** (RATE / rate)  # same decay time at any rate
            theta = 2.0 * np.pi * f / rate
            den = np.array([1.0, -2.0 * r * np.cos(theta), r * r])
            # unit gain at the centre frequency: |A(e^{j theta})|
            b0 = abs(np.polyval(den[::-1], np.exp(-1j * theta)))
            dens.append(den)
            nums.append(g * b0)
        a = np.array([1.0])
        for den in dens:
            a = np.convolve(a, den)
        num = np.zeros(2 * len(dens) - 1)
        for k, b0 in enumerate(nums):
            part = np.array([b0])
            for j, den in enumerate(dens):
                if j != k:
                    part = np.convolve(part, den)
            num[: part.size] += part
        b = np.convolve(np.convolve(self.contact_pulse(rate), num), [1.0, -1.0])
        return b, a


def _default_surfaces() -> tuple[SurfaceSound, ...]:
    return (
        # woven wall: bright and comparatively ringing (3-7 kHz, radii near the
        # PhISEM maraca's 0.96), soft contact of the basketry (~120 us).
        SurfaceSound((3200.0, 4800.0, 7000.0), (0.985, 0.975, 0.96), (1.0, 0.8, 0.5), 120e-6, 3.0e-3),
        # hard bottom (gourd disc): lower (1-2 kHz), drier (smaller radii, short
        # noise burst), a hard short contact.
        SurfaceSound((1100.0, 1700.0, 2600.0), (0.97, 0.96, 0.94), (1.0, 0.8, 0.4), 50e-6, 1.0e-3),
        # top: woven like the wall, slightly different modes so it is not identical.
        SurfaceSound((3000.0, 4400.0, 6500.0), (0.985, 0.975, 0.96), (1.0, 0.8, 0.5), 120e-6, 3.0e-3),
        # seed-seed: a very short, high click (hard seeds, ~30 us contact); gains
        # 0.2 bring one click's energy to that of a wall impact of equal impulse
        # (the differentiator and short contact otherwise make it ~12 dB louder).
        SurfaceSound((6500.0, 9500.0), (0.9, 0.88), (0.2, 0.14), 30e-6, 0.3e-3, 0.5),
    )


@dataclass(frozen=True)
class ShakerSoundParams:
    """Parameters of :func:`synthesize`; starting values, to be calibrated against
    a recording (caxixi resonances are not published).

    surfaces: one :class:`SurfaceSound` per surface class, in ``SURFACES`` order
    seeds_per_simulated_seed: how many real seeds one simulated seed stands for;
        their clicks are incoherent, so the amplitude is scaled by its square root
    level: output scale, full-scale units per (N s) of impulse after the filters;
        1e4 puts a 5e-5 N s wall impact (0.1 g seed at 0.5 m/s) near -42 dBFS peak
        (about -28 dB energy re full scale for one second), leaving headroom for
        hundreds of overlapping impacts
    rate: sample rate, Hz
    """

    surfaces: tuple[SurfaceSound, ...] = field(default_factory=_default_surfaces)
    seeds_per_simulated_seed: float = 1.0
    level: float = 1.0e4
    rate: int = RATE

    def __post_init__(self) -> None:
        if len(self.surfaces) != len(SURFACES):
            raise AudioError(f"need one SurfaceSound per surface class {SURFACES}, got {len(self.surfaces)}")
        if not self.seeds_per_simulated_seed > 0 or not self.level > 0 or not self.rate > 0:
            raise AudioError("seeds_per_simulated_seed, level and rate must be positive")


def synthesize(
    events: ImpactEvents,
    duration_s: float,
    params: ShakerSoundParams | None = None,
    rng: np.random.Generator | None = None,
    *,
    workers: int = 1,
) -> np.ndarray:
    """Mono audio (float32, ``params.rate``) of ``duration_s`` seconds from the impacts.

    Events outside [0, duration_s) are dropped. The same ``rng`` state gives
    bit-identical audio; the output is linear in the impulses (absolute level).
    The noise of a surface is drawn only if the surface has events. ``workers`` > 1
    filters the surfaces in that many threads (same result, ~2x faster on 2 cores;
    leave 1 inside process pools). ``rng`` None means ``default_rng(0)``.
    """
    params = params or ShakerSoundParams()
    if rng is None:
        rng = np.random.default_rng(0)
    if not np.isfinite(duration_s) or duration_s < 0:
        raise AudioError(f"duration_s must be a non-negative number, got {duration_s}")
    rate = params.rate
    n = int(round(duration_s * rate))
    out = np.zeros(n)
    if n == 0 or len(events) == 0:
        return out.astype(np.float32)
    time = np.asarray(events.time_s, dtype=float)
    impulse = np.asarray(events.impulse_ns, dtype=float)
    surface = np.asarray(events.surface)
    if not (np.all(np.isfinite(time)) and np.all(np.isfinite(impulse))):
        raise AudioError("impact times and impulses must be finite")
    idx = np.rint(time * rate).astype(np.int64)
    keep = (idx >= 0) & (idx < n)
    # draw the noise first, in surface order, so the result does not depend on
    # ``workers``; then filter the surfaces (lfilter releases the GIL).
    jobs = []
    for code, sound in enumerate(params.surfaces):
        mask = keep & (surface == code)
        if mask.any():
            jobs.append((sound, idx[mask], impulse[mask], rng.random(n, dtype=np.float32)))

    def render(job) -> np.ndarray:
        sound, at, weights, noise = job
        a = np.bincount(at, weights=weights, minlength=n)
        q = np.exp(-1.0 / (sound.noise_decay_s * rate))
        env = lfilter([np.sqrt(1.0 - q * q)], [1.0, -q], a)
        # unit-variance uniform noise 2 sqrt(3) (u - 1/2): 4x cheaper to draw than
        # Gaussian, and a gated, resonator-filtered noise need not be Gaussian.
        # Computed in place: x = (1 - mix) a + mix w env.
        noise -= np.float32(0.5)
        env *= noise
        env *= sound.noise_mix * 2.0 * np.sqrt(3.0)
        a *= 1.0 - sound.noise_mix
        env += a
        b, den = sound.filter_coefficients(rate)
        return lfilter(b, den, env)

    if workers > 1 and len(jobs) > 1:
        with ThreadPoolExecutor(min(workers, len(jobs))) as pool:
            parts = list(pool.map(render, jobs))
    else:
        parts = [render(job) for job in jobs]
    for part in parts:
        out += part
    out *= params.level * np.sqrt(params.seeds_per_simulated_seed)
    return out.astype(np.float32)


def write_wav(path: str | os.PathLike, audio: np.ndarray, rate: int = RATE) -> None:
    """Write mono float audio as a 32-bit float WAV, atomically (temporary file
    beside ``path``, renamed on success). Float keeps the absolute level: values
    beyond +-1 are kept, not clipped."""
    import soundfile as sf

    from percussion_gym.fileio import atomic_output

    audio = np.asarray(audio, dtype=np.float32)
    if audio.ndim != 1:
        raise AudioError(f"write_wav expects mono audio (1-D), got shape {audio.shape}")
    with atomic_output(path) as handle:
        sf.write(handle, audio, int(rate), format="WAV", subtype="FLOAT")


def read_wav(path: str | os.PathLike) -> tuple[np.ndarray, int]:
    """(mono float32 audio, rate); multi-channel files are averaged to mono."""
    import soundfile as sf

    audio, rate = sf.read(os.fspath(path), dtype="float32", always_2d=True)
    return audio.mean(axis=1).astype(np.float32), int(rate)
