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

A recording as the target (the microphone's take, calibrated, checked to be this motion's)
is built by :func:`percussion_gym.audio.recorded_target.recorded_target_sound`.

The whole clip's rhythm term searches lags within +-50 ms (one offset for the whole
clip); a window's rhythm term searches +-``window_rhythm_lag_s`` (50 ms by default;
0 compares the same instants, so that windows cannot each be aligned on their own).

Windows are ``n = max(1, round(duration / window_s))`` equal slices of the clip (a 20 s
demonstration with ``window_s=1`` gives twenty 1 s windows); window ``i`` covers
``[edges[i], edges[i + 1])`` seconds.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from percussion_gym.audio.features import AudioFeatures, mean_features, span_features
from percussion_gym.audio.render import TARGET_FIT_SE, Render, TargetFit, render_in_order, target_poses
from percussion_gym.audio.similarity import RHYTHM_MAX_LAG_S, Normaliser, quiet_normaliser, similarity
from percussion_gym.audio.synthesis import ShakerSoundParams
from percussion_gym.demo.demonstration import Demonstration
from percussion_gym.errors import AudioError
from percussion_gym.sim.scene import DEFAULT_N_SEEDS, target_scene


def window_edges(duration_s: float, window_s: float) -> np.ndarray:
    """(n + 1,) window boundaries in s: ``n = max(1, round(duration_s / window_s))``
    equal windows covering [0, duration_s]."""
    if not (np.isfinite(window_s) and window_s > 0):
        raise AudioError(f"window_s must be a positive number of seconds, got {window_s!r}")
    if not (np.isfinite(duration_s) and duration_s > 0):
        raise AudioError(f"duration_s must be positive, got {duration_s!r}")
    n = max(1, int(round(duration_s / window_s)))
    return np.linspace(0.0, float(duration_s), n + 1)


@dataclass(frozen=True)
class WindowTarget:
    """The target's features and normaliser over one window."""

    start_s: float
    stop_s: float
    features: AudioFeatures
    normaliser: Normaliser
    ceiling_similarity: float  # the third render's similarity in this window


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
        with the serial build's numbers (:func:`~percussion_gym.audio.render.render_in_order`); ``poses``:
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
        done = render_in_order(demo, rng, random_motion, options, workers, show_progress)
        target, second, third, random = done[:4]
        return cls.assemble(demo.name, window_s, (target, *done[4:]), [second], third, random, weights,
                             window_rhythm_lag_s)

    @classmethod
    def assemble(cls, name: str, window_s: float, renders, ceiling: list[Render], third: Render, random: Render,
                  weights, window_rhythm_lag_s: float, undefined_below: float | None = None,
                  **extra) -> TargetSound:
        """Features, normalisers and ceilings of the whole clip and every window: the target
        is the mean of ``renders``' features, the ceiling the mean raw terms of ``ceiling``,
        chance silence and ``random``; ``third`` is scored like a candidate. ``undefined_below``:
        the normalisers' (None: the default rule, :class:`Normaliser`)."""
        options = {} if extra.get("feature_band_hz") is None else dict(zip(("fmin", "fmax"), extra["feature_band_hz"]))
        duration = renders[0].duration_s
        silence = np.zeros_like(renders[0].audio)

        edges = window_edges(duration, window_s)

        def analyse(start: float, stop: float, lag_s: float):
            a = mean_features([span_features(x.audio, start, stop, **options) for x in renders])
            b = [span_features(x.audio, start, stop, **options) for x in ceiling]
            c, r, s = (span_features(x, start, stop, **options) for x in (third.audio, random.audio, silence))
            normaliser = quiet_normaliser(a, b, [s, r], lag_s, undefined_below)
            return a, normaliser, similarity(a, c, normaliser, weights, lag_s)[0]

        features, normaliser, ceiling_similarity = analyse(0.0, duration, RHYTHM_MAX_LAG_S)
        windows = tuple(WindowTarget(float(lo), float(hi), *analyse(lo, hi, float(window_rhythm_lag_s)))
                        for lo, hi in zip(edges[:-1], edges[1:]))
        return cls(name, duration, float(window_s), edges, renders[0], ceiling[0], third, random, features,
                   normaliser, float(ceiling_similarity), windows, None if weights is None else dict(weights),
                   float(window_rhythm_lag_s), tuple(renders), **extra)

    def features_of(self, audio: np.ndarray) -> AudioFeatures:
        """A candidate's features of the whole clip (``audio`` from t = 0), as the target's."""
        return span_features(audio, 0.0, self.duration_s, **self._feature_options)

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
        return span_features(audio, w.start_s - start, w.stop_s - start, **self._feature_options)

    def score_window_features(self, index: int, candidate) -> tuple[float, dict[str, float]]:
        """Similarity of window ``index`` from the candidate's features of that window."""
        w = self.windows[index]
        return similarity(w.features, candidate, w.normaliser, self.weights, self.window_rhythm_lag_s)

    def score_window(self, index: int, audio: np.ndarray, offset_s: float | None = None) -> tuple[float, dict[str, float]]:
        """Similarity of window ``index``. ``audio`` starts at ``offset_s`` (default:
        the window's start, i.e. it is the window's audio)."""
        return self.score_window_features(index, self.window_features(index, audio, offset_s))
