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
from dataclasses import dataclass, field, replace
from functools import lru_cache

import numpy as np
from scipy.signal import lfilter

from percussion_gym.demo.units import AUDIO_RATE_HZ
from percussion_gym.errors import AudioError
from percussion_gym.sim.events import SURFACES, ImpactEvents

RATE = AUDIO_RATE_HZ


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
class GrainSound:
    """Many-particle grain: the real seeds one simulated impact stands for (PhISEM's
    statistics, Cook 1997), each exciting the resonances a little differently.

    Every simulated impact of impulse J becomes ``grains_per_impact`` collisions at
    exponentially distributed delays (mean ``spread_s``) with random shares of the
    impulse (exponential weights scaled so that their energies sum to J², the energy
    of the one impact they replace). Their noise bursts are independent noises, so the
    gate is the square root of the summed burst powers (overlapping gates of one noise
    would add coherently and make a cluster louder than its parts). Each collision rings one of ``variants`` copies of
    the surface's resonator bank whose frequencies are scaled by exp(``resonance_spread``
    z), z the variants' equally spaced normal quantiles: the resonance varies from
    impact to impact as a seed strikes another spot of the basket, which smears the
    narrow lines into the broad hump a real shaker has.
    """

    grains_per_impact: int = 8
    spread_s: float = 3.0e-3
    resonance_spread: float = 0.08
    variants: int = 4

    def __post_init__(self) -> None:
        if isinstance(self.grains_per_impact, bool) or int(self.grains_per_impact) != self.grains_per_impact \
                or self.grains_per_impact < 1:
            raise AudioError(f"grains_per_impact must be an integer >= 1, got {self.grains_per_impact!r}")
        if not (np.isfinite(self.spread_s) and self.spread_s > 0):
            raise AudioError(f"grain spread_s must be a positive number of seconds, got {self.spread_s!r}")
        if not (np.isfinite(self.resonance_spread) and 0 <= self.resonance_spread <= 1):
            raise AudioError(f"resonance_spread must be in [0, 1] (std of log frequency), got {self.resonance_spread!r}")
        if isinstance(self.variants, bool) or int(self.variants) != self.variants or not 1 <= self.variants <= 16:
            raise AudioError(f"grain variants must be an integer in 1..16, got {self.variants!r}")

    def frequency_scales(self) -> np.ndarray:
        """exp(resonance_spread z_k) of the ``variants`` banks (z_k: normal quantiles (k + 1/2) / K)."""
        from scipy.stats import norm

        z = norm.ppf((np.arange(self.variants) + 0.5) / self.variants)
        return np.exp(self.resonance_spread * z)


@dataclass(frozen=True)
class MicRoom:
    """The microphone and the room, as part of the calibrated chain.

    eq_hz, eq_db: the microphone's (and the room's average) colouring, gains in dB at
        these frequencies, linear in log frequency between them and flat beyond; a
        linear-phase FIR of ``EQ_TAPS`` taps, centred, so that it delays nothing.
    rt60_s, wet: the room's reverberation, an exponentially decaying noise tail (60 dB
        in ``rt60_s``; a fixed draw, so that it is the same room every time) mixed in
        with power share ``wet`` (0: dry).
    """

    eq_hz: tuple[float, ...] = ()
    eq_db: tuple[float, ...] = ()
    rt60_s: float = 0.0
    wet: float = 0.0

    def __post_init__(self) -> None:
        if len(self.eq_hz) != len(self.eq_db):
            raise AudioError(f"MicRoom needs one eq_db per eq_hz (got {len(self.eq_hz)} and {len(self.eq_db)})")
        if any(not (np.isfinite(f) and f > 0) for f in self.eq_hz) or list(self.eq_hz) != sorted(set(self.eq_hz)):
            raise AudioError(f"eq_hz must be increasing positive frequencies, got {self.eq_hz}")
        if any(not np.isfinite(g) for g in self.eq_db):
            raise AudioError(f"eq_db must be finite gains in dB, got {self.eq_db}")
        if not (np.isfinite(self.rt60_s) and self.rt60_s >= 0) or not 0.0 <= self.wet <= 1.0:
            raise AudioError(f"rt60_s must be >= 0 and wet in [0, 1], got {self.rt60_s!r}, {self.wet!r}")

    def apply(self, audio: np.ndarray, rate: int) -> np.ndarray:
        """``audio`` (float64) through the microphone's colouring and the room."""
        from scipy.signal import oaconvolve

        out = audio
        if self.eq_hz and audio.size:
            out = oaconvolve(out, _eq_fir(self.eq_hz, self.eq_db, int(rate)), mode="same")
        if self.rt60_s > 0 and self.wet > 0 and audio.size:
            tail = oaconvolve(out, _room_tail(self.rt60_s, int(rate)))[: out.size]
            out = np.sqrt(1.0 - self.wet) * out + np.sqrt(self.wet) * tail
        return out


EQ_TAPS = 511


@lru_cache(maxsize=32)
def _eq_fir(eq_hz: tuple[float, ...], eq_db: tuple[float, ...], rate: int) -> np.ndarray:
    from scipy.signal import firwin2

    nyquist = rate / 2.0
    grid = np.geomspace(20.0, nyquist * 0.999, 256)
    gain_db = np.interp(np.log(grid), np.log(np.asarray(eq_hz)), np.asarray(eq_db))
    freq = np.concatenate([[0.0], grid, [nyquist]])
    gain = 10.0 ** (np.concatenate([[gain_db[0]], gain_db, [gain_db[-1]]]) / 20.0)
    return firwin2(EQ_TAPS, freq, gain, fs=rate)


@lru_cache(maxsize=8)
def _room_tail(rt60_s: float, rate: int) -> np.ndarray:
    n = max(1, int(round(rt60_s * rate)))
    t = np.arange(n) / rate
    tail = np.random.default_rng(0x500D).standard_normal(n) * np.exp(-6.91 * t / rt60_s)
    return tail / np.linalg.norm(tail)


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
    grain: the many-particle grain (:class:`GrainSound`); None: each simulated impact
        rings once (the plain synthesis)
    mic: the microphone and room (:class:`MicRoom`); None: heard dry and flat
    """

    surfaces: tuple[SurfaceSound, ...] = field(default_factory=_default_surfaces)
    seeds_per_simulated_seed: float = 1.0
    level: float = 1.0e4
    rate: int = RATE
    grain: GrainSound | None = None
    mic: MicRoom | None = None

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
            noise = rng.random(n, dtype=np.float32)
            if params.grain is None:
                jobs.append((sound, idx[mask], impulse[mask], noise, False))
            else:  # one more draw per surface: the seed of its grains' own generator
                grains = np.random.default_rng(int(rng.integers(2**63)))
                jobs.extend(_grain_jobs(sound, params.grain, idx[mask], impulse[mask], noise, n, rate, grains))

    def render(job) -> np.ndarray:
        sound, at, weights, noise, power_gate = job
        a = np.bincount(at, weights=weights, minlength=n)
        q = np.exp(-1.0 / (sound.noise_decay_s * rate))
        if power_gate:  # many collisions' bursts are independent noises: their powers add, not their gates
            env = np.sqrt(np.maximum(lfilter([1.0 - q * q], [1.0, -q * q], np.bincount(at, weights=weights**2,
                                                                                   minlength=n)), 0.0))
        else:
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
    if params.mic is not None:
        out = params.mic.apply(out, rate)
    out *= params.level * np.sqrt(params.seeds_per_simulated_seed)
    return out.astype(np.float32)


def _grain_jobs(sound: SurfaceSound, grain: GrainSound, at: np.ndarray, impulse: np.ndarray, noise: np.ndarray,
                n: int, rate: int, rng: np.random.Generator) -> list:
    """The render jobs of one surface's impacts split into grains (:class:`GrainSound`):
    one job per resonator variant, each with its share of the grains."""
    m = int(grain.grains_per_impact)
    delay = rng.exponential(grain.spread_s * rate, (at.size, m))
    share = rng.exponential(1.0, (at.size, m))
    variant = rng.integers(grain.variants, size=(at.size, m))
    share *= impulse[:, None] / np.sqrt(np.sum(share**2, axis=1, keepdims=True))
    when = at[:, None] + np.rint(delay).astype(np.int64)
    inside = when < n
    jobs = []
    for k, scale in enumerate(grain.frequency_scales()):
        pick = inside & (variant == k)
        if pick.any():
            freqs = tuple(float(min(f * scale, 0.45 * rate)) for f in sound.frequencies_hz)
            # the render centres its noise in place: every variant its own copy
            jobs.append((replace(sound, frequencies_hz=freqs), when[pick], share[pick],
                         noise if not jobs else noise.copy(), True))
    return jobs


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
