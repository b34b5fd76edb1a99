"""The synthetic percussionist: deterministic caxixi performances, ``builtin:NAME[/SEED]``.

A :class:`Style` describes how a player shakes the caxixi (tempo, subdivision, stroke
size, accents, timing looseness, wrist motion, tilt). :func:`perform` turns a style and
a seed into a :class:`SyntheticPerformance`: the noise-free ground truth, a mocap-like
measurement of it, and the stroke reversal times (where the seeds hit).

Geometry. Shoulder frame: x forward, y left, z up, metres. The instrument frame has its
origin at the centre of the gourd disc (the hard bottom), local z along the instrument
axis from the bottom to the handle and local x forward when held upright. The wrist
turns the caxixi about a pivot on the axis ``PIVOT_HEIGHT_M`` above the bottom (the
middle of the basket); the hand holds the handle ``HANDLE_OFFSET_M`` above the bottom
(stream ``"hand"``: instrument pose composed with that offset, same orientation).

Motion model (everything a smooth function of continuous time, sampled on the grid):

* strokes: back-and-forth along a unit direction pointing forward and
  ``stroke_elevation_rad`` down (yawed by ``stroke_yaw_rad``); the pivot moves between
  reversal points ``±a_k`` around a drifting centre, plus a small arc (the path rises
  by ``arc_m`` at a nominal excursion). Between reversals the velocity follows
  ``s·(s² + ε²)^((α−1)/2)`` with ``s = sin(πu)``, ``u`` the stroke's time fraction and
  ``α = velocity_exponent``: the speed stays high (∝ s^α) through most of the stroke
  and falls to zero within about ``reversal_time_s`` of the reversal, linearly (finite
  acceleration, tens of m/s²). The profile is integrated numerically (one table per
  performance). Position is C1: velocity is continuous and zero at each reversal.
* timing: reversal k falls at phase ``k + microtiming[k mod strokes_per_beat]`` of a
  clock slowed/sped by a smooth tempo drift (relative ``tempo_drift``), plus Gaussian
  jitter of ``jitter_s`` (clipped at ±3σ and ±20 % of a stroke).
* accents: reversal k is accented with the probability the style's ``accent_pattern``
  gives its position in the bar (``X`` 0.95, ``x`` 0.5, ``.`` 0.04); accented
  excursions are ``accent_gain`` times larger (so the strokes into and out of them are
  larger and faster). Excursions also vary by ``amplitude_jitter`` (relative σ).
* wrist: the axis is tilted back (bottom forward) by ``hold_tilt_rad`` + a pitch
  ``pitch_amplitude_rad · x / stroke_amplitude_m`` coupled to the stroke displacement
  x (the bottom leads on the forward stroke). Styles with ``tilt_every_beats > 0``
  alternate, every that many beats, between ``hold_tilt_rad`` (seeds hit the woven
  wall) and ``tilt_rad`` (the bottom faces the forward stroke, seeds hit the gourd), with
  C2 transitions of ``tilt_transition_s`` ending just before the segment's first stroke.
* drift: the centre wanders smoothly (sum of sinusoids of 0.02–0.12 Hz, per-axis scale
  ``drift_m``, half that vertically); the orientation too (scale ``drift_rad``).
* start: ``rest_s`` of rest, then a gentle lead-in (two stroke intervals, velocity ∝
  sin²) to the first reversal, and excursions ramping from 40 % to full over ``ramp_s``.

``bottom_hits[k]`` is geometric: the direction of the stroke arriving at reversal k,
seen in the instrument frame, lies within 45° of the bottom's outward normal (local −z),
so the seeds fly into the gourd disc. Reversals in the tilted posture alternate between
bottom hits (forward strokes) and hits on the woven top (backward strokes).

Measurement model (``measured``): white Gaussian noise on every valid sample, position
i.i.d. per axis with σ = 1 mm/√3 (RMS error *vector length* 1.0 mm), orientation a
body-frame rotation vector i.i.d. per axis with σ = 0.5°/√3 (RMS geodesic error 0.5°);
the hand stream gets its own independent noise of the same size. Occlusions: 3–6 gaps
(fewer if the recording is too short), one per equal slot of [1 s, duration − 1 s],
whose *bridged* duration (``Gap.duration_s``: between the valid samples around it) is
15–40 ms ("short", under the 50 ms fill limit) or 60–200 ms ("long"); at least one of
each whenever there are two or more. Instrument and hand share the occlusion mask.
Missing samples hold NaN.

Randomness comes only from ``numpy.random.default_rng([crc32(name), seed, k])``, one
stream ``k`` per ingredient, so a spec gives bit-identical arrays in every process,
and the truth does not depend on ``rate_hz``.
"""

from __future__ import annotations

import re
import zlib
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from percussion_gym.demo.demonstration import MIN_DURATION_S, Demonstration
from percussion_gym.errors import DemonstrationError

BUILTIN_PREFIX = "builtin:"
HANDLE_OFFSET_M = (0.0, 0.0, 0.12)  # hand (handle grip) in the instrument frame, m
PIVOT_HEIGHT_M = 0.06  # wrist rotation pivot on the instrument axis above the bottom, m
POSITION_NOISE_RMS_M = 1.0e-3  # RMS length of the position error vector, m
ORIENTATION_NOISE_RMS_RAD = float(np.deg2rad(0.5))  # RMS geodesic orientation error, rad
SHORT_GAP_S = (0.015, 0.040)  # bridged duration range of short occlusions, s
LONG_GAP_S = (0.060, 0.200)  # bridged duration range of long occlusions, s
GAP_COUNT = (3, 6)  # inclusive range of the number of occlusions
GAP_MIN_SLOT_S = 0.5  # each gap gets its own slot at least this long
GAP_MARGIN_S = 1.0  # no gaps within this of either end, s
ACCENT_PROBABILITY = {"X": 0.95, "x": 0.5, ".": 0.04}
BOTTOM_HIT_CONE_RAD = float(np.deg2rad(45.0))
LEAD_IN_STROKES = 2.0  # the first stroke from rest lasts this many stroke intervals
RAMP_START_GAIN = 0.4  # excursion of the first strokes relative to full
PROFILE_TABLE_SIZE = 8193

# Stream numbers of the independent generators (never renumber: it changes every spec).
_RNG_TEMPO, _RNG_JITTER, _RNG_ACCENT, _RNG_AMPLITUDE, _RNG_DRIFT = 0, 1, 2, 3, 4
_RNG_GAPS, _RNG_NOISE, _RNG_HAND_NOISE = 5, 6, 7


@dataclass(frozen=True)
class Style:
    """How a synthetic percussionist plays. Angles in radians, lengths in metres."""

    name: str
    description: str  # one line, shown by ``percussion-gym inspect --list``
    tempo_bpm: float
    strokes_per_beat: int = 4  # 4: sixteenths, 2: eighths (one stroke = one reversal)
    beats_per_bar: int = 4
    accent_pattern: str = "X...X...X...X..."  # one of X/x/. per stroke of a bar
    stroke_amplitude_m: float = 0.022  # nominal excursion of the pivot from the centre (half-stroke)
    accent_gain: float = 1.5  # excursion factor of accented reversals
    amplitude_jitter: float = 0.06  # relative σ of each excursion
    jitter_s: float = 0.008  # σ of the Gaussian timing error of each reversal
    tempo_drift: float = 0.02  # relative amplitude of the slow tempo wander
    microtiming: tuple[float, ...] = (0.0,)  # per position in the beat, fraction of a stroke
    velocity_exponent: float = 0.4  # α: speed ∝ sin(πu)^α between reversals
    reversal_time_s: float = 0.004  # duration of the linear speed ramp at a reversal
    stroke_elevation_rad: float = 0.35  # forward stroke points this much below horizontal
    stroke_yaw_rad: float = -0.15  # stroke direction (and tilt plane) yaw, to the right < 0
    arc_m: float = 0.004  # path rise at a nominal excursion (the stroke is a shallow arc)
    pitch_amplitude_rad: float = 0.14  # wrist pitch at a nominal excursion
    hold_tilt_rad: float = 0.12  # usual axis angle from vertical (bottom forward)
    tilt_rad: float = 0.0  # axis angle of the tilted (bottom-hitting) posture
    tilt_every_beats: float = 0.0  # alternate posture every this many beats; 0: never
    tilt_transition_s: float = 0.4  # duration of a posture change
    centre_m: tuple[float, float, float] = (0.34, -0.15, -0.14)  # pivot rest position
    drift_m: float = 0.012  # scale of the slow drift of the centre (per axis)
    drift_rad: float = 0.035  # scale of the slow orientation drift (per axis)
    rest_s: float = 0.5  # still before playing
    ramp_s: float = 1.0  # excursions grow to full over this after the first reversal

    def __post_init__(self) -> None:
        where = f"style {self.name!r}"
        positive = ("tempo_bpm", "stroke_amplitude_m", "accent_gain", "velocity_exponent",
                    "reversal_time_s", "tilt_transition_s", "ramp_s")
        for key in positive:
            value = getattr(self, key)
            if not (np.isfinite(value) and value > 0):
                raise DemonstrationError(f"{where}: {key} must be positive, got {value!r}")
        for key in ("amplitude_jitter", "jitter_s", "tempo_drift", "drift_m", "drift_rad",
                    "rest_s", "tilt_every_beats", "arc_m"):
            value = getattr(self, key)
            if not (np.isfinite(value) and value >= 0):
                raise DemonstrationError(f"{where}: {key} must be >= 0, got {value!r}")
        if self.velocity_exponent > 1:
            raise DemonstrationError(f"{where}: velocity_exponent must be in (0, 1], got {self.velocity_exponent}")
        if self.strokes_per_beat < 1 or self.beats_per_bar < 1:
            raise DemonstrationError(f"{where}: strokes_per_beat and beats_per_bar must be >= 1")
        bar = self.strokes_per_beat * self.beats_per_bar
        if len(self.accent_pattern) != bar or set(self.accent_pattern) - set(ACCENT_PROBABILITY):
            raise DemonstrationError(
                f"{where}: accent_pattern must have {bar} characters from {''.join(ACCENT_PROBABILITY)}, "
                f"got {self.accent_pattern!r}"
            )
        if len(self.microtiming) not in (1, self.strokes_per_beat) or max(map(abs, self.microtiming)) > 0.15:
            raise DemonstrationError(
                f"{where}: microtiming needs 1 or {self.strokes_per_beat} values within ±0.15, got {self.microtiming}"
            )
        if self.tempo_drift > 0.1:
            raise DemonstrationError(f"{where}: tempo_drift must be <= 0.1, got {self.tempo_drift}")
        if len(self.centre_m) != 3:
            raise DemonstrationError(f"{where}: centre_m needs 3 values, got {self.centre_m}")

    @property
    def stroke_interval_s(self) -> float:
        """Nominal time between reversals."""
        return 60.0 / (self.tempo_bpm * self.strokes_per_beat)

    @property
    def shake_frequency_hz(self) -> float:
        """Nominal back-and-forth frequency (two strokes per cycle)."""
        return 0.5 / self.stroke_interval_s

    def as_dict(self) -> dict[str, Any]:
        """JSON-like parameters (tuples as lists)."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}


BUILTIN_STYLES: dict[str, Style] = {
    style.name: style
    for style in (
        Style(
            name="samba",
            description="samba sixteenths at 100 bpm (3.3 Hz shake), accents on the beats and some 'a's, slight lilt",
            tempo_bpm=100.0,
            strokes_per_beat=4,
            accent_pattern="X..xX...X..xX...",
            stroke_amplitude_m=0.020,
            accent_gain=1.5,
            jitter_s=0.008,
            microtiming=(0.0, 0.05, -0.02, 0.04),
        ),
        Style(
            name="eighths",
            description="steady eighths at 140 bpm (2.3 Hz shake), longer strokes, accents on 1 and 3 (2 and 4 sometimes)",
            tempo_bpm=140.0,
            strokes_per_beat=2,
            accent_pattern="X.x.X.x.",
            stroke_amplitude_m=0.025,
            accent_gain=1.4,
            amplitude_jitter=0.05,
            jitter_s=0.010,
            tempo_drift=0.015,
            velocity_exponent=0.45,
            stroke_elevation_rad=0.30,
            pitch_amplitude_rad=0.12,
            hold_tilt_rad=0.10,
        ),
        Style(
            name="tilt",
            description="sixteenths at 108 bpm (3.6 Hz shake), alternating each bar between wall (upright) "
            "and bottom (tilted 60°) hits",
            tempo_bpm=108.0,
            strokes_per_beat=4,
            accent_pattern="X...x...X...x...",
            stroke_amplitude_m=0.020,
            accent_gain=1.5,
            jitter_s=0.007,
            microtiming=(0.0, 0.03, 0.0, 0.03),
            hold_tilt_rad=0.12,
            tilt_rad=float(np.deg2rad(60.0)),
            tilt_every_beats=4.0,
            tilt_transition_s=0.5,
            centre_m=(0.31, -0.15, -0.14),
        ),
    )
}


@dataclass(frozen=True)
class SyntheticPerformance:
    """One synthetic performance. Per-onset arrays share the index of ``onsets_s``
    (every stroke reversal in the recording, the first one the end of the lead-in)."""

    truth: Demonstration
    measured: Demonstration
    onsets_s: np.ndarray  # (K,) reversal times, s: where the seeds hit
    accents: np.ndarray  # (K,) bool: accented reversal
    bottom_hits: np.ndarray  # (K,) bool: the arriving stroke throws the seeds into the bottom
    style: Style
    seed: int = 0
    amplitudes_m: np.ndarray | None = None  # (K,) excursion of the pivot from its centre, m

    @property
    def name(self) -> str:
        return self.style.name

    @property
    def spec(self) -> str:
        return f"{BUILTIN_PREFIX}{self.style.name}/{self.seed}"


# ---------------------------------------------------------------------------- parsing
def _known() -> str:
    return ", ".join(sorted(BUILTIN_STYLES))


def parse_builtin(spec: str) -> tuple[str, int]:
    """``"builtin:NAME"`` → ``(NAME, 0)``; ``"builtin:NAME/SEED"`` → ``(NAME, SEED)``."""
    usage = f"expected {BUILTIN_PREFIX}NAME or {BUILTIN_PREFIX}NAME/SEED (SEED a non-negative integer)"
    if not isinstance(spec, str) or not spec.startswith(BUILTIN_PREFIX):
        raise DemonstrationError(f"{spec!r}: not a built-in demonstration; {usage}; known names: {_known()}")
    name, slash, seed_text = spec[len(BUILTIN_PREFIX):].partition("/")
    if name not in BUILTIN_STYLES:
        raise DemonstrationError(
            f"{spec!r}: unknown built-in performance {name!r}; known names: {_known()} ({usage})"
        )
    if not slash:
        return name, 0
    if not re.fullmatch(r"[0-9]+", seed_text):
        raise DemonstrationError(
            f"{spec!r}: bad seed {seed_text!r}; {usage}, e.g. {BUILTIN_PREFIX}{name}/3; known names: {_known()}"
        )
    return name, int(seed_text)


def load_builtin(
    spec: str, *, truth: bool = False, duration_s: float = 20.0, rate_hz: float = 300.0
) -> Demonstration:
    """The measured (default) or ground-truth demonstration of a ``builtin:`` spec."""
    name, seed = parse_builtin(spec)
    performance = perform(name, seed, duration_s=duration_s, rate_hz=rate_hz)
    return performance.truth if truth else performance.measured


# ---------------------------------------------------------------------------- helpers
def _rng(style: Style, seed: int, stream: int) -> np.random.Generator:
    return np.random.default_rng([zlib.crc32(style.name.encode("utf-8")), seed, stream])


def _smootherstep(x: np.ndarray) -> np.ndarray:
    """0 → 1, C2 (zero first and second derivative at both ends)."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * x * (x * (6.0 * x - 15.0) + 10.0)


def _wander(rng: np.random.Generator, dims: int, n_components: int = 3) -> tuple[np.ndarray, ...]:
    """Parameters of a smooth zero-start wander: per dim, sinusoids of 0.02–0.12 Hz
    with weights summing to 1 (so |value| <= 2)."""
    freq_hz = rng.uniform(0.02, 0.12, size=(dims, n_components))
    phase = rng.uniform(0.0, 2.0 * np.pi, size=(dims, n_components))
    weight = rng.uniform(0.5, 1.0, size=(dims, n_components))
    return freq_hz, phase, weight / weight.sum(axis=1, keepdims=True)


def _wander_at(params: tuple[np.ndarray, ...], t: np.ndarray) -> np.ndarray:
    freq_hz, phase, weight = params
    arg = 2.0 * np.pi * freq_hz[None] * t[:, None, None] + phase[None]
    return ((np.sin(arg) - np.sin(phase)[None]) * weight[None]).sum(axis=2)  # (N, dims)


def _continuous_quat(quat: np.ndarray) -> np.ndarray:
    """Flip quaternion signs so that consecutive ones have a non-negative dot product."""
    quat = quat.copy()
    if quat[0, 3] < 0:
        quat[0] = -quat[0]
    dots = np.einsum("ij,ij->i", quat[1:], quat[:-1])
    signs = np.cumprod(np.where(dots < 0, -1.0, 1.0))
    quat[1:] *= signs[:, None]
    return quat


class _Motion:
    """The continuous-time performance of one style and seed (independent of sampling)."""

    def __init__(self, style: Style, seed: int, duration_s: float) -> None:
        self.style = s = style
        tau = s.stroke_interval_s
        self.tau_s = tau
        self.t_first_s = s.rest_s + LEAD_IN_STROKES * tau  # nominal first reversal

        # Tempo: phase(t) = ∫ (1 + δ w(t)) dt / τ from the first reversal.
        self._tempo = _wander(_rng(s, seed, _RNG_TEMPO), 1)
        n = int(np.ceil((duration_s - self.t_first_s) / (tau * (1.0 - 2.5 * s.tempo_drift) * 0.8))) + 6
        k = np.arange(max(n, 4))
        micro = np.resize(np.asarray(s.microtiming, dtype=float), s.strokes_per_beat)
        target = k + micro[k % s.strokes_per_beat]
        times = self.t_first_s + tau * target
        for _ in range(8):  # Newton on phase(T) = target
            times = times - (self._phase(times) - target) * tau / self._rate(times)
        clip = min(3.0 * s.jitter_s, 0.2 * tau)
        jitter = np.clip(_rng(s, seed, _RNG_JITTER).normal(0.0, 1.0, k.size) * s.jitter_s, -clip, clip)
        self.reversal_s = times + jitter
        if not (np.all(np.diff(self.reversal_s) > 0.3 * tau) and self.reversal_s[0] > s.rest_s + 0.5 * tau):
            raise DemonstrationError(f"style {s.name!r}: reversal times are not increasing; reduce jitter/microtiming")
        if self.reversal_s[-1] <= duration_s + tau:  # pragma: no cover - n has ample margin
            raise DemonstrationError(f"style {s.name!r}: internal error, too few strokes generated")

        # Excursions: alternate forward (+, even k) and back; accents; ramp from rest.
        self.sign = np.where(k % 2 == 0, 1.0, -1.0)
        bar = s.strokes_per_beat * s.beats_per_bar
        p_accent = np.array([ACCENT_PROBABILITY[c] for c in s.accent_pattern])[k % bar]
        self.accents = _rng(s, seed, _RNG_ACCENT).random(k.size) < p_accent
        wobble = np.clip(1.0 + s.amplitude_jitter * _rng(s, seed, _RNG_AMPLITUDE).normal(size=k.size), 0.75, 1.25)
        envelope = RAMP_START_GAIN + (1.0 - RAMP_START_GAIN) * _smootherstep(
            (self.reversal_s - self.reversal_s[0]) / s.ramp_s
        )
        self.amplitude_m = s.stroke_amplitude_m * envelope * np.where(self.accents, s.accent_gain, 1.0) * wobble
        self.extreme_m = self.sign * self.amplitude_m

        # Velocity profile table: G(u) = ∫ g / ∫₀¹ g, g = s (s² + ε²)^((α-1)/2), s = sin πu.
        eps = np.pi * s.reversal_time_s / tau
        u = np.linspace(0.0, 1.0, PROFILE_TABLE_SIZE)
        sin = np.sin(np.pi * u).clip(min=0.0)
        g = sin * (sin * sin + eps * eps) ** ((s.velocity_exponent - 1.0) / 2.0)
        cumulative = np.concatenate([[0.0], np.cumsum((g[1:] + g[:-1]) * 0.5 * np.diff(u))])
        self._u = u
        self._profile = cumulative / cumulative[-1]

        # Stroke direction, drift, tilt schedule.
        e, yaw = s.stroke_elevation_rad, s.stroke_yaw_rad
        self.direction = np.array([np.cos(e) * np.cos(yaw), np.cos(e) * np.sin(yaw), -np.sin(e)])
        drift_rng = _rng(s, seed, _RNG_DRIFT)
        self._drift_position = _wander(drift_rng, 3)
        self._drift_rotation = _wander(drift_rng, 3)
        self._transitions: list[tuple[float, float]] = []  # (start_s, signed tilt change)
        if s.tilt_every_beats > 0:
            per_segment = max(1, int(round(s.tilt_every_beats * s.strokes_per_beat)))
            change = s.tilt_rad - s.hold_tilt_rad
            for j, kb in enumerate(range(per_segment, k.size, per_segment)):
                end = self.reversal_s[kb] - 0.2 * tau
                self._transitions.append((end - s.tilt_transition_s, change if j % 2 == 0 else -change))

    # -- timing
    def _phase(self, t: np.ndarray) -> np.ndarray:
        freq_hz, phase, weight = self._tempo
        w = 2.0 * np.pi * freq_hz[0]
        x = t - self.t_first_s
        integral = ((np.cos(phase[0]) - np.cos(w * x[:, None] + phase[0])) / w - np.sin(phase[0]) * x[:, None])
        return (x + self.style.tempo_drift * (integral * weight[0]).sum(axis=1)) / self.tau_s

    def _rate(self, t: np.ndarray) -> np.ndarray:
        return 1.0 + self.style.tempo_drift * _wander_at(self._tempo, t - self.t_first_s)[:, 0]

    # -- motion
    def displacement(self, t: np.ndarray) -> np.ndarray:
        """Scalar stroke displacement x(t) of the pivot along the stroke direction, m."""
        rev = self.reversal_s
        x = np.zeros_like(t)
        i = np.minimum(np.searchsorted(rev, t, side="right"), rev.size - 1)  # reversals at or before t
        lead = (i == 0) & (t > self.style.rest_s)
        u = (t[lead] - self.style.rest_s) / (rev[0] - self.style.rest_s)
        x[lead] = self.extreme_m[0] * (u - np.sin(2.0 * np.pi * u) / (2.0 * np.pi))
        play = i > 0
        j = i[play]
        u = (t[play] - rev[j - 1]) / (rev[j] - rev[j - 1])
        x0, x1 = self.extreme_m[j - 1], self.extreme_m[j]
        x[play] = x0 + (x1 - x0) * np.interp(u, self._u, self._profile)
        return x

    def tilt(self, t: np.ndarray) -> np.ndarray:
        theta = np.full_like(t, self.style.hold_tilt_rad)
        for start, change in self._transitions:
            theta += change * _smootherstep((t - start) / self.style.tilt_transition_s)
        return theta

    def pose(self, t: np.ndarray) -> tuple[np.ndarray, Rotation]:
        """Instrument origin (bottom centre) position and rotation at times t."""
        s = self.style
        x = self.displacement(t)
        nominal = x / s.stroke_amplitude_m
        pivot = (
            np.asarray(s.centre_m)[None]
            + _wander_at(self._drift_position, t) * (s.drift_m * np.array([1.0, 1.0, 0.5]))[None]
            + x[:, None] * self.direction[None]
            + (s.arc_m * nominal**2)[:, None] * np.array([0.0, 0.0, 1.0])[None]
        )
        theta = self.tilt(t) + s.pitch_amplitude_rad * nominal
        rotation = (
            Rotation.from_rotvec(_wander_at(self._drift_rotation, t) * s.drift_rad)
            * Rotation.from_rotvec([0.0, 0.0, s.stroke_yaw_rad])
            * Rotation.from_rotvec(np.outer(-theta, [0.0, 1.0, 0.0]))
        )
        position = pivot - rotation.apply([0.0, 0.0, PIVOT_HEIGHT_M])
        return position, rotation

    def bottom_hits(self) -> np.ndarray:
        """Per reversal: the arriving stroke's direction in the instrument frame is within
        ``BOTTOM_HIT_CONE_RAD`` of the bottom's outward normal (local −z)."""
        _, rotation = self.pose(self.reversal_s)
        local = rotation.inv().apply(self.sign[:, None] * self.direction[None])
        return local[:, 2] < -np.cos(BOTTOM_HIT_CONE_RAD)


def _gap_mask(style: Style, seed: int, t: np.ndarray, rate_hz: float) -> np.ndarray:
    """Occlusions as described in the module docstring."""
    rng = _rng(style, seed, _RNG_GAPS)
    n_gaps = int(rng.integers(GAP_COUNT[0], GAP_COUNT[1] + 1))
    kinds = rng.random(GAP_COUNT[1])  # drawn in full so the stream does not depend on duration
    where = rng.random(GAP_COUNT[1])
    sizes = rng.random(GAP_COUNT[1])
    order = rng.permutation(GAP_COUNT[1])
    missing = np.zeros(t.size, dtype=bool)
    span = t[-1] - 2.0 * GAP_MARGIN_S
    n_gaps = min(n_gaps, int(span // GAP_MIN_SLOT_S)) if span > 0 else 0
    if n_gaps == 0:
        return missing
    slot = span / n_gaps
    long = kinds[:n_gaps] < 0.5
    long[order[order < n_gaps][:2]] = [False, True] if n_gaps >= 2 else [False]
    for g in range(n_gaps):
        lo, hi = LONG_GAP_S if long[g] else SHORT_GAP_S
        bridged = lo + (hi - lo) * sizes[g]
        n_missing = max(1, int(round(bridged * rate_hz)) - 1)
        room = slot - (n_missing + 1) / rate_hz - 0.1
        start_s = GAP_MARGIN_S + g * slot + 0.05 + max(room, 0.0) * where[g]
        first = int(np.ceil(start_s * rate_hz))
        missing[first : first + n_missing] = True
    return missing


# ---------------------------------------------------------------------------- perform
def mocap_noise(position: np.ndarray, rotation: Rotation, rng: np.random.Generator) -> tuple[np.ndarray, Rotation]:
    """Poses as a motion-capture system measures them: white Gaussian noise of
    ``POSITION_NOISE_RMS_M`` (3-D RMS) and ``ORIENTATION_NOISE_RMS_RAD`` (RMS angle, as
    a body-frame rotation vector), i.i.d. per axis and sample."""
    sigma_p = POSITION_NOISE_RMS_M / np.sqrt(3.0)
    sigma_r = ORIENTATION_NOISE_RMS_RAD / np.sqrt(3.0)
    noisy_position = position + rng.normal(0.0, sigma_p, position.shape)
    return noisy_position, rotation * Rotation.from_rotvec(rng.normal(0.0, sigma_r, position.shape))


def retake(truth: Demonstration, seed: int, *, noise: bool = True, max_warp_s: float = 0.15,
           max_tempo_change: float = 0.02) -> Demonstration:
    """Another take of the same performance on its own clock: ``truth`` played with
    a smooth random time warp (tempo change up to ±``max_tempo_change`` plus a slow
    sinusoidal drift of up to ``max_warp_s``), measured with mocap noise. For
    multi-demonstration learning, where takes differ in timing, not in notes.
    The take's sample k at k / rate shows the truth at w(k / rate); samples whose
    w falls outside the truth's span are dropped."""
    from percussion_gym.demo.interpolation import interpolate_rotations, interpolate_vectors

    rng = np.random.default_rng([zlib.crc32(b"retake"), int(seed)])
    t = truth.t
    amplitude_s = rng.uniform(max_warp_s / 3, max_warp_s)
    period_s = rng.uniform(8.0, 15.0)
    tempo = rng.uniform(-max_tempo_change, max_tempo_change)
    warped = t * (1.0 + tempo) + amplitude_s * np.sin(2 * np.pi * t / period_s)
    keep = (warped >= 0.0) & (warped <= t[-1])
    ok = truth.valid
    position = interpolate_vectors(t[ok], truth.position[ok], warped[keep], "cubic")
    rotation = interpolate_rotations(t[ok], truth.rotation[ok], warped[keep], "spline")
    if noise:
        position, rotation = mocap_noise(position, rotation, rng)
    metadata = {**truth.metadata, "retake": {"seed": int(seed), "tempo_change": tempo, "warp_amplitude_s": amplitude_s,
                                             "warp_period_s": period_s, "noise": noise}}
    return Demonstration(t[keep], position, rotation, name=f"{truth.name} retake {seed}", metadata=metadata)


def perform(
    name: str | Style, seed: int = 0, *, duration_s: float = 20.0, rate_hz: float = 300.0
) -> SyntheticPerformance:
    """A deterministic synthetic performance of the built-in style ``name`` (or a
    :class:`Style`) with ``seed``, sampled at ``rate_hz`` for ``duration_s`` seconds
    (samples at k / rate_hz, k = 0 … round(duration_s · rate_hz)). The motion and the
    measurement model are described in the module docstring."""
    if isinstance(name, Style):
        style = name
    elif name in BUILTIN_STYLES:
        style = BUILTIN_STYLES[name]
    else:
        raise DemonstrationError(f"unknown built-in performance {name!r}; known names: {_known()}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise DemonstrationError(f"{style.name}: seed must be a non-negative integer, got {seed!r}")
    seed = int(seed)
    if not (np.isfinite(rate_hz) and rate_hz > 0):
        raise DemonstrationError(f"{style.name}: rate_hz must be positive, got {rate_hz!r}")
    if not (np.isfinite(duration_s) and duration_s >= MIN_DURATION_S):
        raise DemonstrationError(f"{style.name}: duration_s must be at least {MIN_DURATION_S} s, got {duration_s!r}")

    t = np.arange(int(round(duration_s * rate_hz)) + 1) / float(rate_hz)
    motion = _Motion(style, seed, float(t[-1]))
    position, rotation = motion.pose(t)
    quat = _continuous_quat(rotation.as_quat())
    offset = np.asarray(HANDLE_OFFSET_M)
    hand_position = position + rotation.apply(offset)

    measured_position, measured_rotation = mocap_noise(position, rotation, _rng(style, seed, _RNG_NOISE))
    measured_hand, measured_hand_rotation = mocap_noise(hand_position, rotation, _rng(style, seed, _RNG_HAND_NOISE))
    missing = _gap_mask(style, seed, t, float(rate_hz))

    base = {"builtin": style.name, "seed": seed, "style": style.as_dict(), "source": "synthetic",
            "spec": f"{BUILTIN_PREFIX}{style.name}/{seed}", "handle_offset_m": list(HANDLE_OFFSET_M)}
    truth = Demonstration(
        t, position, quat,
        streams={"hand": (hand_position, quat)},
        name=f"{style.name}/{seed} (truth)",
        metadata={**base, "truth": True, "noise": None},
    )
    measured_quat = _continuous_quat(measured_rotation.as_quat())
    measured = Demonstration(
        t,
        np.where(missing[:, None], np.nan, measured_position),
        np.where(missing[:, None], np.nan, measured_quat),
        missing=missing,
        streams={"hand": (
            np.where(missing[:, None], np.nan, measured_hand),
            np.where(missing[:, None], np.nan, _continuous_quat(measured_hand_rotation.as_quat())),
            missing,
        )},
        name=f"{style.name}/{seed} (measured)",
        metadata={**base, "truth": False, "noise": {
            "position_rms_m": POSITION_NOISE_RMS_M,
            "orientation_rms_rad": ORIENTATION_NOISE_RMS_RAD,
            "model": "white Gaussian, i.i.d. per axis; orientation as a body-frame rotation vector",
        }},
    )

    inside = motion.reversal_s <= t[-1]
    def frozen(a: np.ndarray) -> np.ndarray:
        a = np.array(a[inside])
        a.setflags(write=False)
        return a

    return SyntheticPerformance(
        truth=truth,
        measured=measured,
        onsets_s=frozen(motion.reversal_s),
        accents=frozen(motion.accents),
        bottom_hits=frozen(motion.bottom_hits()),
        style=style,
        seed=seed,
        amplitudes_m=frozen(motion.amplitude_m),
    )


__all__ = [
    "BUILTIN_STYLES", "HANDLE_OFFSET_M", "ORIENTATION_NOISE_RMS_RAD", "POSITION_NOISE_RMS_M",
    "Style", "SyntheticPerformance", "load_builtin", "mocap_noise", "parse_builtin", "perform", "retake",
]
