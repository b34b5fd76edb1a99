"""The human's sound for one demonstration, ready to score candidates against.

A :class:`TargetSound` is built once per demonstration (and seed) and cached by its
users (the ``listen`` command, the refinement environment). It holds:

* ``target``: the caxixi carried along the human's motion, seed state A; with
  ``n_renders`` K > 1, ``renders`` holds K such renders (``target`` is the first) and
  the target's features are their mean (:func:`~percussion_gym.audio.features.mean_features`):
  the sound the motion makes in expectation over the seeds' chaos. One render is one
  chaotic sample, and another CPU's floating-point path renders another: a policy
  that learns to match one sample learns noise that no other machine (and no real
  caxixi) repeats (docs/results/refinement.md);
* ``second``: the same motion from seed state B: the ceiling of the normaliser
  ("as close as a render is to the target");
* ``third``: seed state C, scored like any candidate: the honest ceiling
  similarity (``ceiling_similarity``), below 1 by the seeds' chaos;
* chance candidates: silence and ``random``, the caxixi along a random smooth motion
  of the same size (:func:`percussion_gym.audio.render.random_motion_poses`);
* features and normalisers for the whole clip and for every window.

The whole clip's rhythm term searches lags within +-50 ms (one offset for the whole
clip); a window's rhythm term searches +-``window_rhythm_lag_s`` (50 ms by default;
0 compares the same instants, so that windows cannot each be aligned on their own).

Windows are ``n = max(1, round(duration / window_s))`` equal slices of the clip (a 20 s
demonstration with ``window_s=1`` gives twenty 1 s windows); window ``i`` covers
``[edges[i], edges[i + 1])`` seconds.
"""

from __future__ import annotations

import sys
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, replace

import numpy as np

from percussion_gym.audio.alignment import AudioOffset, estimate_audio_offset, require_confident
from percussion_gym.audio.calibration import FMAX_HZ, FMIN_HZ, SoundCalibration, fit_calibration
from percussion_gym.audio.features import AudioFeatures, compute_features, mean_features
from percussion_gym.audio.recording import Recording
from percussion_gym.audio.render import TARGET_FIT_SE, Render, TargetFit, render_target, skip_render_draws, target_poses
from percussion_gym.audio.similarity import (
    DEFAULT_WEIGHTS,
    RHYTHM_MAX_LAG_S,
    UNDEFINED_SPAN,
    Normaliser,
    fit_normaliser,
    similarity,
)
from percussion_gym.audio.synthesis import RATE, ShakerSoundParams
from percussion_gym.demo.demonstration import Demonstration
from percussion_gym.errors import AudioError
from percussion_gym.parallel import default_workers, fork_map
from percussion_gym.progress import progress
from percussion_gym.sim.events import BOTTOM, TOP, WALL, ImpactEvents
from percussion_gym.sim.scene import DEFAULT_N_SEEDS, target_scene

CALIBRATION_RENDERS = 2  # simulated renders whose impacts a recorded target's calibration fits


def window_edges(duration_s: float, window_s: float) -> np.ndarray:
    """(n + 1,) window boundaries in s: ``n = max(1, round(duration_s / window_s))``
    equal windows covering [0, duration_s]."""
    if not (np.isfinite(window_s) and window_s > 0):
        raise AudioError(f"window_s must be a positive number of seconds, got {window_s!r}")
    if not (np.isfinite(duration_s) and duration_s > 0):
        raise AudioError(f"duration_s must be positive, got {duration_s!r}")
    n = max(1, int(round(duration_s / window_s)))
    return np.linspace(0.0, float(duration_s), n + 1)


def audio_slice(audio: np.ndarray, start_s: float, stop_s: float, rate: int = RATE) -> np.ndarray:
    """Samples of ``audio`` in [start_s, stop_s) (zero-padded if the audio is shorter)."""
    a, b = int(round(start_s * rate)), int(round(stop_s * rate))
    out = np.zeros(b - a, dtype=np.float32)
    part = np.asarray(audio[a:b], dtype=np.float32)
    out[: part.size] = part
    return out


@dataclass(frozen=True)
class WindowTarget:
    """The target's features and normaliser over one window."""

    start_s: float
    stop_s: float
    features: AudioFeatures
    normaliser: Normaliser
    ceiling_similarity: float  # the third render's similarity in this window


def _normaliser(target: AudioFeatures, second: AudioFeatures, chance: list[AudioFeatures],
                rhythm_max_lag_s: float, undefined_below: float | None) -> Normaliser:
    # quiet windows (the lead-in) have terms whose ceiling is not above chance:
    # expected there, and handled by Normaliser; no warning per window
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        return fit_normaliser(target, second, chance, rhythm_max_lag_s=rhythm_max_lag_s,
                              undefined_below=undefined_below)


# a recorded target's calibration levels the synthesis to the take, so its loudness term tells
# nothing of the take: recorded scores leave it out (unless the weights given ask for it)
RECORDED_WEIGHTS = {**DEFAULT_WEIGHTS, "loudness": 0.0}
# a score needs one of each defined: what the impacts' timing says and what their spectrum says
NEEDED_TERMS = {"timing term (rhythm or tempo)": ("rhythm", "tempo"), "spectral term (timbre)": ("timbre",)}


def _missing(defined: set[str]) -> list[str]:
    """The kinds of ``NEEDED_TERMS`` of which no term is in ``defined``."""
    return [kind for kind, terms in NEEDED_TERMS.items() if not defined & set(terms)]


def _levels(normaliser: Normaliser, terms) -> str:
    """``terms`` with their ceiling and chance, for a refusal's message."""
    return ", ".join(f"{t} (ceiling {normaliser.ceiling[t]:.3f}, chance {normaliser.chance[t]:.3f})" for t in terms)


def _too_little(path: str, normaliser: Normaliser, defined: set[str]) -> AudioError | None:
    """The refusal of a recording that leaves a score without a timing or a spectral term, or None."""
    missing = _missing(defined)
    if not missing:
        return None
    levels = _levels(normaliser, normaliser.undefined_terms())
    return AudioError(f"{path}: too little of the recording is heard to score it: no {' and no '.join(missing)} is "
                      f"defined (undefined: {levels or 'none'}; a term is defined when its ceiling is at least "
                      f"{UNDEFINED_SPAN} above chance). Not scored, even with a given offset: is it a recording of "
                      "this motion's shaker?")


def _not_the_motion(path: str, normaliser: Normaliser, terms: list[str], weights: Mapping[str, float]) -> AudioError:
    """The refusal of a recording whose whole-clip ``terms`` are undefined; it says whether a
    given offset would let it be scored (only while a timing and a spectral term stay defined)."""
    levels = _levels(normaliser, terms)
    scorable = not _missing({t for t, w in weights.items() if w > 0} - set(terms))
    advice = ("Give the offset (--audio-offset S on the CLI, audio_offset_s= in the env) to score it anyway, with "
              "those terms undefined" if scorable else "A given offset (--audio-offset S, audio_offset_s=) would not "
              "let it be scored: a score needs a " + " and a ".join(NEEDED_TERMS) + " defined")
    return AudioError(f"{path}: the recording does not seem to belong to this motion (another take?): the caxixi "
                      f"simulated along the motion comes no closer to it than silence and a random shake in {levels}, "
                      f"ceiling - chance below {UNDEFINED_SPAN}. {advice}")


# the surface classes (sim.events codes) a render is first guessed to hit: seeds rolling on
# the bottom into the wall along a human's motion; the random shake, as hard but with no
# rhythm, throws them at the top too. A wrong guess costs time, never numbers.
_FIRST_GUESS = {False: frozenset({WALL, BOTTOM}), True: frozenset({WALL, BOTTOM, TOP})}


def _render_all(demo: Demonstration, rng: np.random.Generator, random_motion: list[bool], options: dict,
                workers: int | None, show_progress: bool, guess: dict | None = None) -> list[Render]:
    """The renders (``random_motion[k]``: render k is the random shake), each drawing from
    ``rng`` where the previous one stopped, as one serial loop would, with ``workers``
    processes. Render k + 1's start is predicted by drawing what render k draws without
    simulating it (:func:`~percussion_gym.audio.render.skip_render_draws`), on a guess of
    the surface classes it hits (``guess`` by kind; the last render's of that kind once
    seen). Each render reports the generator state it ended at; from the first one that
    ended elsewhere than predicted, the rest is rendered again from the true state. The
    result, and ``rng`` afterwards, are the serial loop's."""
    n = len(random_motion)
    workers = default_workers(n) if workers is None else int(workers)
    description = f"rendering the target of {demo.name}"
    if workers <= 1 or n <= 1:
        jobs = progress(random_motion, n, description, enabled=show_progress)
        return [render_target(demo, rng, random_motion=shake, **options) for shake in jobs]
    guess = dict(_FIRST_GUESS if guess is None else guess)
    probe = _copy(rng)
    starts = []
    for shake in random_motion:
        starts.append(probe.bit_generator.state)
        skip_render_draws(probe, options["poses"][0], model=options["model"], sound=options["sound"],
                          sounding=guess[shake], random_motion=shake)

    def render(k: int) -> tuple[Render, dict]:
        own = _copy(rng)
        own.bit_generator.state = starts[k]
        return render_target(demo, own, random_motion=random_motion[k], **options), own.bit_generator.state

    if show_progress:
        print(f"  {description}: {n} renders on {min(workers, n)} processes", file=sys.stderr, flush=True)
    done = fork_map(render, n, workers)
    for k, (result, end) in enumerate(done):
        rng.bit_generator.state = end
        if k + 1 < n and end != starts[k + 1]:  # guessed wrong: the rest again, from the true state
            guess[random_motion[k]] = frozenset(int(c) for c in np.unique(np.asarray(result.events.surface)))
            rest = _render_all(demo, rng, random_motion[k + 1 :], options, workers, show_progress, guess)
            return [r for r, _ in done[: k + 1]] + rest
    return [r for r, _ in done]


def _heard_as(render: Render, sound: ShakerSoundParams | None, index: int) -> Render:
    """``render``'s impacts synthesised again with ``sound`` (texture noise from ``index``)."""
    from percussion_gym.audio.synthesis import synthesize

    audio = synthesize(render.events, render.duration_s, sound, np.random.default_rng([0xCA11B, index]))
    return replace(render, audio=audio)


FIT_EXCERPT_S = 4.0  # the grain model is fitted on the recording's loudest stretch this long (the fit's time)
FIT_STEP_S = 0.5  # searched in these steps
GRAIN_FIT_EVALUATIONS = (100, 20)  # the source's and the texture's Nelder-Mead budgets on a recorded take
# the texture's starting grid on a recorded take (12 points; sound-calibrate's has 105): a take is
# long, so its texture figures are steady, and the Nelder-Mead steps refine from the best point
GRAIN_FIT_GRID = {"grains_per_impact": (4, 16), "spread_s": (2e-3, 8e-3), "room": ((0.0, 0.0), (0.15, 0.2), (0.4, 0.4))}


def _fit_grain(segment: np.ndarray, events: list[ImpactEvents], duration_s: float, path: str,
               source_rate: int) -> SoundCalibration:
    """The grain, microphone and room model (:func:`~percussion_gym.audio.instrument.fit_sound`)
    fitted to the loudest ``FIT_EXCERPT_S`` of the motion ``segment`` and the renders' impacts there."""
    from percussion_gym.audio.instrument import fit_sound

    length = min(FIT_EXCERPT_S, duration_s)
    starts = np.arange(0.0, max(duration_s - length, 0.0) + 1e-9, FIT_STEP_S)
    energy = [float(np.sum(audio_slice(segment, a, a + length).astype(np.float64) ** 2)) for a in starts]
    start = float(starts[int(np.argmax(energy))])
    excerpt = audio_slice(segment, start, start + length)
    heard = [e.since(start).shifted(-start) for e in events]
    calibration = fit_sound(excerpt, heard, length, path=path, max_evaluations=GRAIN_FIT_EVALUATIONS[0],
                            texture_grid=GRAIN_FIT_GRID, texture_evaluations=GRAIN_FIT_EVALUATIONS[1],
                            source_rate=source_rate)
    calibration.report["excerpt_s"] = [start, start + length]
    return calibration


def _levelled(calibration: SoundCalibration, segment: np.ndarray, events: list[ImpactEvents],
              duration_s: float) -> SoundCalibration:
    """An instrument's calibration (``sound-calibrate``: the level of another recording) at
    this recording's level: one gain, so that the renders' RMS (high-passed at ``FMIN_HZ``,
    as the segment is) meets the segment's."""
    from scipy.signal import butter, sosfiltfilt

    from percussion_gym.audio.synthesis import synthesize

    highpass = butter(4, FMIN_HZ, "highpass", fs=RATE, output="sos")
    power = np.mean([np.mean(sosfiltfilt(highpass, synthesize(e, duration_s, calibration.sound,
                                                                np.random.default_rng(k)).astype(np.float64)) ** 2)
                     for k, e in enumerate(events)])
    gain_db = float(10.0 * np.log10(np.mean(segment.astype(np.float64) ** 2) / max(power, 1e-30)))
    sound = replace(calibration.sound, level=calibration.sound.level * 10.0 ** (gain_db / 20.0))
    return replace(calibration, sound=sound, report={**calibration.report, "level_gain_db": gain_db})


def _refuse_other_take(segment: np.ndarray, simulated: list[Render], random: Render, weights: Mapping[str, float],
                       path: str) -> None:
    """The refusal of :meth:`TargetSound.from_recording` on the timing terms (rhythm, tempo),
    before any calibration: they hear the impacts' timing, which the synthesis's colour does
    not move, so the default synthesis tells already whether the take is this motion's
    (the whole clip's, as :meth:`TargetSound._assemble` scores it)."""
    options = {"fmin": FMIN_HZ, "fmax": FMAX_HZ}
    take = compute_features(segment, RATE, **options)
    ceiling = [compute_features(r.audio, RATE, **options) for r in simulated[:-1]]
    chance = [compute_features(np.zeros_like(segment), RATE, **options), compute_features(random.audio, RATE, **options)]
    normaliser = _normaliser(take, ceiling, chance, RHYTHM_MAX_LAG_S, UNDEFINED_SPAN)
    timing = [t for t in normaliser.undefined_terms() if t in ("rhythm", "tempo") and weights.get(t, 0.0) > 0]
    if timing:
        raise _not_the_motion(path, normaliser, timing, weights)


def _copy(rng: np.random.Generator) -> np.random.Generator:
    """A generator of the same kind in the same state."""
    copy = np.random.Generator(type(rng.bit_generator)(0))
    copy.bit_generator.state = rng.bit_generator.state
    return copy


@dataclass(frozen=True)
class TargetSound:
    """Target renders of one demonstration with features and normalisers (module doc)."""

    demo_name: str
    duration_s: float
    window_s: float
    edges_s: np.ndarray
    target: Render
    second: Render
    third: Render
    random: Render
    features: AudioFeatures
    normaliser: Normaliser
    ceiling_similarity: float
    windows: tuple[WindowTarget, ...]
    weights: Mapping[str, float] | None = None
    window_rhythm_lag_s: float = RHYTHM_MAX_LAG_S
    renders: tuple[Render, ...] = ()  # the K renders whose mean is the target (K = 1: just ``target``)
    feature_band_hz: tuple[float, float] | None = None  # the features' mel range (None: compute_features' default)
    sound: ShakerSoundParams | None = None  # the synthesis candidates are heard with (a recording's calibration)
    recording: Mapping | None = None  # a recorded target: file, offset and its confidence, calibration

    @classmethod
    def build(
        cls,
        demo: Demonstration,
        rng: np.random.Generator,
        *,
        window_s: float = 1.0,
        n_seeds: int = DEFAULT_N_SEEDS,
        sound: ShakerSoundParams | None = None,
        weights: Mapping[str, float] | None = None,
        fit: TargetFit = TARGET_FIT_SE,
        window_rhythm_lag_s: float = RHYTHM_MAX_LAG_S,
        n_renders: int = 1,
        show_progress: bool = False,
        workers: int | None = None,
        poses: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> TargetSound:
        """Render and analyse the target of ``demo`` (its motion estimated by ``fit``);
        every render draws its seed state (and texture noise) from ``rng``, in a fixed order
        (the first render, second, third, random motion, then renders 2 … K of the target).
        ``window_rhythm_lag_s``: the windows' rhythm lag search (module docstring);
        ``n_renders``: K, the renders averaged into the target (module docstring);
        ``show_progress``: a progress bar (or lines) over the renders; ``workers``: processes
        rendering at once (default one per core, :func:`percussion_gym.parallel.default_workers`),
        with the serial build's numbers (:func:`_render_all`); ``poses``:
        ``target_poses(demo, fit=fit)`` when computed beforehand (it has no randomness)."""
        if not (np.isfinite(window_rhythm_lag_s) and window_rhythm_lag_s >= 0):
            raise AudioError(f"window_rhythm_lag_s must be a number >= 0 (s), got {window_rhythm_lag_s!r}")
        if isinstance(n_renders, bool) or not isinstance(n_renders, (int, np.integer)) or n_renders < 1:
            raise AudioError(f"n_renders must be an integer >= 1, got {n_renders!r}")
        model = target_scene(n_seeds=n_seeds)
        poses = target_poses(demo, fit=fit) if poses is None else poses  # one GP fit for all renders
        options = {"sound": sound, "model": model, "fit": fit, "poses": poses}
        # in this order (each draws from rng): three renders, the random shake, renders 2 … K
        random_motion = [False] * 3 + [True] + [False] * (n_renders - 1)
        done = _render_all(demo, rng, random_motion, options, workers, show_progress)
        target, second, third, random = done[:4]
        return cls._assemble(demo.name, window_s, (target, *done[4:]), [second], third, random, weights,
                             window_rhythm_lag_s)

    @classmethod
    def from_recording(
        cls,
        demo: Demonstration,
        recording: Recording,
        rng: np.random.Generator,
        *,
        audio_offset_s: float | None = None,
        calibration: SoundCalibration | str | None = "fit",
        calibration_model: str = "plain",
        window_s: float = 1.0,
        n_seeds: int = DEFAULT_N_SEEDS,
        weights: Mapping[str, float] | None = None,
        fit: TargetFit = TARGET_FIT_SE,
        window_rhythm_lag_s: float = RHYTHM_MAX_LAG_S,
        n_renders: int = 4,
        show_progress: bool = False,
        workers: int | None = None,
        poses: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> TargetSound:
        """The target of ``demo`` heard by a microphone: the ``recording``'s motion segment.

        ``n_renders`` (>= 2) simulated renders of the caxixi along the motion (seed states
        from ``rng``) give the alignment (``audio_offset_s`` estimated from them when None,
        :mod:`~percussion_gym.audio.alignment`) and the calibration (``"fit"``: fitted to the
        recording, by ``calibration_model`` "plain" (:mod:`~percussion_gym.audio.calibration`)
        or "grain" (:func:`~percussion_gym.audio.instrument.fit_sound` on the loudest
        ``FIT_EXCERPT_S``); a :class:`SoundCalibration` (one of the instrument alone, from
        ``sound-calibrate``, is brought to this recording's level first); None: the
        default synthesis). Heard through the calibrated synthesis, all renders but
        the last are the normaliser's ceiling (there is no second take: the ceiling is how
        close the simulated caxixi carried along the very motion comes to the recording) and
        the last one is ``ceiling_similarity``; chance is silence and the random shake.
        The normalisers are strict (:data:`~percussion_gym.audio.similarity.UNDEFINED_SPAN`):
        a term whose ceiling is not above chance is undefined (NaN, left out of the mean;
        a window without a defined term scores NaN). A weighted whole-clip term undefined
        means the recording is not of this motion: an :class:`AudioError` when the offset
        was estimated; with ``audio_offset_s`` given, listed in ``recording["undefined_terms"]``.
        Features use the bands from ``FMIN_HZ`` to ``FMAX_HZ`` and the recording is high-passed
        at ``FMIN_HZ``, so that hum, rumble and a lossy codec's cut-off do not count (the first
        ``CALIBRATION_RENDERS`` renders' impacts are the calibration's); candidates must use the calibrated synthesis
        (``sound``) to be heard as the microphone heard the performer."""
        from scipy.signal import butter, sosfiltfilt

        if isinstance(n_renders, bool) or not isinstance(n_renders, (int, np.integer)) or n_renders < 2:
            raise AudioError(f"a recorded target needs n_renders >= 2 (ceiling and check), got {n_renders!r}")
        if calibration_model not in ("plain", "grain"):
            raise AudioError(f"calibration_model must be 'plain' or 'grain', got {calibration_model!r}")
        model = target_scene(n_seeds=n_seeds)
        poses = target_poses(demo, fit=fit) if poses is None else poses
        options = {"sound": None, "model": model, "fit": fit, "poses": poses}
        done = _render_all(demo, rng, [False] * n_renders + [True], options, workers, show_progress)
        simulated, random = done[:-1], done[-1]
        duration = simulated[0].duration_s
        if audio_offset_s is None:
            offset = estimate_audio_offset(recording.samples, [r.audio for r in simulated], recording.rate,
                                           path=recording.path)
        else:
            offset = AudioOffset(float(audio_offset_s), float("nan"), float("nan"), "given")
        require_confident(offset, recording.path)
        segment = recording.motion_segment(offset.audio_offset_s, duration)
        segment = sosfiltfilt(butter(4, FMIN_HZ, "highpass", fs=recording.rate, output="sos"), segment)
        segment = segment.astype(np.float32)
        from percussion_gym.audio.shaker_check import check_shaker

        check_shaker(segment, recording.rate, recording.source_rate, recording.path)  # noise or a tone: not a target
        counted = RECORDED_WEIGHTS if weights is None else weights
        if offset.method != "given":  # another take is refused before the calibration's minute of fitting
            _refuse_other_take(segment, simulated, random, counted, recording.path)
        events = [r.events for r in simulated[:CALIBRATION_RENDERS]]
        if calibration == "fit" and calibration_model == "grain":
            calibration = _fit_grain(segment, events, duration, recording.path, recording.source_rate)
        elif calibration == "fit":
            calibration = fit_calibration(segment, events, duration, rate=recording.rate)
        elif calibration is not None and not isinstance(calibration, SoundCalibration):
            raise AudioError(f"calibration must be 'fit', a SoundCalibration or None, got {calibration!r}")
        elif calibration is not None and calibration.report.get("source") == "instrument":
            calibration = _levelled(calibration, segment, events, duration)
        sound = None if calibration is None else calibration.sound
        heard = [_heard_as(r, sound, k) for k, r in enumerate(simulated)]
        shake = _heard_as(random, sound, len(simulated))
        take = Render(ImpactEvents.empty(), segment, duration, float("nan"), False, 0)
        info = {"path": recording.path, "source_rate_hz": recording.source_rate, "channels": recording.channels,
                "duration_s": recording.duration_s, **offset.as_dict(),
                "calibration": None if calibration is None else calibration.as_dict()}
        target = cls._assemble(demo.name, window_s, (take,), heard[:-1], heard[-1], shake, counted,
                               window_rhythm_lag_s, undefined_below=UNDEFINED_SPAN,
                               feature_band_hz=(FMIN_HZ, FMAX_HZ), sound=sound, recording=info)
        undefined = [t for t in target.normaliser.undefined_terms() if counted.get(t, 0.0) > 0]
        if undefined and offset.method != "given":
            raise _not_the_motion(recording.path, target.normaliser, undefined, counted)
        defined = {t for t, w in counted.items() if w > 0} - set(target.normaliser.undefined_terms())
        too_little = _too_little(recording.path, target.normaliser, defined)
        if too_little is not None:
            raise too_little
        return replace(target, recording={**info, "undefined_terms": undefined})

    @classmethod
    def _assemble(cls, name: str, window_s: float, renders, ceiling: list[Render], third: Render, random: Render,
                  weights, window_rhythm_lag_s: float, undefined_below: float | None = None,
                  **extra) -> TargetSound:
        """Features, normalisers and ceilings of the whole clip and every window: the target
        is the mean of ``renders``' features, the ceiling the mean raw terms of ``ceiling``,
        chance silence and ``random``; ``third`` is scored like a candidate. ``undefined_below``:
        the normalisers' (None: the default rule, :class:`Normaliser`)."""
        options = {} if extra.get("feature_band_hz") is None else dict(zip(("fmin", "fmax"), extra["feature_band_hz"]))
        duration = renders[0].duration_s
        silence = np.zeros_like(renders[0].audio)

        def analyse(start: float, stop: float, lag_s: float):
            a = mean_features([compute_features(audio_slice(x.audio, start, stop), RATE, **options) for x in renders])
            b = [compute_features(audio_slice(x.audio, start, stop), RATE, **options) for x in ceiling]
            c, r, s = (compute_features(audio_slice(x, start, stop), RATE, **options)
                       for x in (third.audio, random.audio, silence))
            normaliser = _normaliser(a, b, [s, r], lag_s, undefined_below)
            return a, normaliser, similarity(a, c, normaliser, weights, lag_s)[0]

        features, normaliser, ceiling_similarity = analyse(0.0, duration, RHYTHM_MAX_LAG_S)
        edges = window_edges(duration, window_s)
        windows = tuple(WindowTarget(float(lo), float(hi), *analyse(lo, hi, float(window_rhythm_lag_s)))
                        for lo, hi in zip(edges[:-1], edges[1:]))
        return cls(name, duration, float(window_s), edges, renders[0], ceiling[0], third, random, features,
                   normaliser, float(ceiling_similarity), windows, None if weights is None else dict(weights),
                   float(window_rhythm_lag_s), tuple(renders), **extra)

    def features_of(self, audio: np.ndarray) -> AudioFeatures:
        """A candidate's features of the whole clip (``audio`` from t = 0), as the target's."""
        return compute_features(audio_slice(audio, 0.0, self.duration_s), RATE, **self._feature_options)

    @property
    def _feature_options(self) -> dict:
        return {} if self.feature_band_hz is None else dict(zip(("fmin", "fmax"), self.feature_band_hz))

    @property
    def n_windows(self) -> int:
        return len(self.windows)

    def score(self, audio: np.ndarray) -> tuple[float, dict[str, float]]:
        """Similarity (total, terms) of a whole clip to the target (audio from t = 0)."""
        return similarity(self.features, self.features_of(audio), self.normaliser, self.weights)

    def window_features(self, index: int, audio: np.ndarray, offset_s: float | None = None):
        """Features of a candidate's window ``index``; ``audio`` starts at ``offset_s``
        (default: the window's start, i.e. it is the window's audio)."""
        if not 0 <= index < self.n_windows:
            raise AudioError(f"window index {index} outside 0..{self.n_windows - 1}")
        w = self.windows[index]
        start = w.start_s if offset_s is None else float(offset_s)
        return compute_features(audio_slice(audio, w.start_s - start, w.stop_s - start), RATE, **self._feature_options)

    def score_window_features(self, index: int, candidate) -> tuple[float, dict[str, float]]:
        """Similarity of window ``index`` from the candidate's features of that window."""
        w = self.windows[index]
        return similarity(w.features, candidate, w.normaliser, self.weights, self.window_rhythm_lag_s)

    def score_window(self, index: int, audio: np.ndarray, offset_s: float | None = None) -> tuple[float, dict[str, float]]:
        """Similarity of window ``index``. ``audio`` starts at ``offset_s`` (default:
        the window's start, i.e. it is the window's audio)."""
        return self.score_window_features(index, self.window_features(index, audio, offset_s))
