"""A recording as the target: the microphone's take of the performance, aligned to the
motion, checked to be this motion's shaker, the synthesis calibrated to it, and heard
against the caxixi simulated along the very motion.

:func:`recorded_target_sound` builds the :class:`~percussion_gym.audio.target.TargetSound`
(the container and scorer, :mod:`percussion_gym.audio.target`). The steps, in order:
the simulated renders (for the alignment, the ceiling and chance), the audio offset
(:mod:`percussion_gym.audio.audio_offset`), the shaker check (:mod:`percussion_gym.audio.shaker_check`),
the other-take refusal on the timing terms (before any fitting), the calibration (the
plain resonances of :mod:`percussion_gym.audio.plain_fit` or the grain model of
:mod:`percussion_gym.audio.grain_fit`; an instrument's own calibration levelled to the
take), and the refusals of a take that leaves a term undefined or too little to score.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace

import numpy as np

from percussion_gym.audio.audio_offset import AudioOffset, estimate_audio_offset, require_confident
from percussion_gym.audio.features import audio_slice, compute_features
from percussion_gym.audio.plain_fit import fit_calibration
from percussion_gym.audio.render import TARGET_FIT_SE, Render, TargetFit, render_in_order, target_poses
from percussion_gym.audio.shaker_check import check_shaker
from percussion_gym.audio.similarity import DEFAULT_WEIGHTS, RHYTHM_MAX_LAG_S, UNDEFINED_SPAN, Normaliser, quiet_normaliser
from percussion_gym.audio.sound_calibration import FMAX_HZ, FMIN_HZ, SoundCalibration
from percussion_gym.audio.synthesis import RATE, ShakerSoundParams
from percussion_gym.audio.target import TargetSound
from percussion_gym.demo.demonstration import Demonstration
from percussion_gym.demo.recording import Recording
from percussion_gym.errors import AudioError
from percussion_gym.sim.events import ImpactEvents
from percussion_gym.sim.scene import DEFAULT_N_SEEDS, target_scene

CALIBRATION_RENDERS = 2  # simulated renders whose impacts a recorded target's calibration fits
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
    """The grain, microphone and room model (:func:`~percussion_gym.audio.grain_fit.fit_sound`)
    fitted to the loudest ``FIT_EXCERPT_S`` of the motion ``segment`` and the renders' impacts there."""
    from percussion_gym.audio.grain_fit import fit_sound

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
    """The refusal of :func:`recorded_target_sound` on the timing terms (rhythm, tempo),
    before any calibration: they hear the impacts' timing, which the synthesis's colour does
    not move, so the default synthesis tells already whether the take is this motion's
    (the whole clip's, as :meth:`TargetSound._assemble` scores it)."""
    options = {"fmin": FMIN_HZ, "fmax": FMAX_HZ}
    take = compute_features(segment, RATE, **options)
    ceiling = [compute_features(r.audio, RATE, **options) for r in simulated[:-1]]
    chance = [compute_features(np.zeros_like(segment), RATE, **options), compute_features(random.audio, RATE, **options)]
    normaliser = quiet_normaliser(take, ceiling, chance, RHYTHM_MAX_LAG_S, UNDEFINED_SPAN)
    timing = [t for t in normaliser.undefined_terms() if t in ("rhythm", "tempo") and weights.get(t, 0.0) > 0]
    if timing:
        raise _not_the_motion(path, normaliser, timing, weights)



def recorded_target_sound(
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
    :mod:`~percussion_gym.audio.audio_offset`) and the calibration (``"fit"``: fitted to the
    recording, by ``calibration_model`` "plain" (:mod:`~percussion_gym.audio.plain_fit`)
    or "grain" (:func:`~percussion_gym.audio.grain_fit.fit_sound` on the loudest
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
    done = render_in_order(demo, rng, [False] * n_renders + [True], options, workers, show_progress)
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
    target = TargetSound.assemble(demo.name, window_s, (take,), heard[:-1], heard[-1], shake, counted,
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
