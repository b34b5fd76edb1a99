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

import warnings
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from percussion_gym.audio.features import AudioFeatures, compute_features, mean_features
from percussion_gym.audio.render import TARGET_FIT_SE, Render, TargetFit, render_random_motion, render_target, target_poses
from percussion_gym.audio.similarity import RHYTHM_MAX_LAG_S, Normaliser, fit_normaliser, similarity
from percussion_gym.audio.synthesis import RATE, ShakerSoundParams
from percussion_gym.demo.demonstration import Demonstration
from percussion_gym.errors import AudioError
from percussion_gym.progress import progress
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
                rhythm_max_lag_s: float) -> Normaliser:
    # quiet windows (the lead-in) have terms whose ceiling is not above chance:
    # expected there, and handled by Normaliser; no warning per window
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        return fit_normaliser(target, second, chance, rhythm_max_lag_s=rhythm_max_lag_s)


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
    ) -> TargetSound:
        """Render and analyse the target of ``demo`` (its motion estimated by ``fit``);
        every render draws its seed state (and texture noise) from ``rng``, in a fixed order
        (the first render, second, third, random motion, then renders 2 … K of the target).
        ``window_rhythm_lag_s``: the windows' rhythm lag search (module docstring);
        ``n_renders``: K, the renders averaged into the target (module docstring);
        ``show_progress``: a progress bar (or lines) over the renders."""
        if not (np.isfinite(window_rhythm_lag_s) and window_rhythm_lag_s >= 0):
            raise AudioError(f"window_rhythm_lag_s must be a number >= 0 (s), got {window_rhythm_lag_s!r}")
        if isinstance(n_renders, bool) or not isinstance(n_renders, (int, np.integer)) or n_renders < 1:
            raise AudioError(f"n_renders must be an integer >= 1, got {n_renders!r}")
        model = target_scene(n_seeds=n_seeds)
        options = {"sound": sound, "model": model, "fit": fit, "poses": target_poses(demo, fit=fit)}  # one GP fit
        # in this order (each draws from rng): three renders, the random shake, renders 2 … K
        jobs = [render_target] * 3 + [render_random_motion] + [render_target] * (n_renders - 1)
        done = [job(demo, rng, **options) for job in progress(jobs, len(jobs), f"rendering the target of {demo.name}",
                                                              enabled=show_progress)]
        target, second, third, random = done[:4]
        renders = (target, *done[4:])
        duration = target.duration_s
        silence = np.zeros_like(target.audio)

        def analyse(start: float, stop: float, lag_s: float):
            a = mean_features([compute_features(audio_slice(x.audio, start, stop), RATE) for x in renders])
            b, c, r, s = (compute_features(audio_slice(x, start, stop), RATE)
                          for x in (second.audio, third.audio, random.audio, silence))
            normaliser = _normaliser(a, b, [s, r], lag_s)
            return a, normaliser, similarity(a, c, normaliser, weights, lag_s)[0]

        features, normaliser, ceiling = analyse(0.0, duration, RHYTHM_MAX_LAG_S)
        edges = window_edges(duration, window_s)
        windows = tuple(WindowTarget(float(lo), float(hi), *analyse(lo, hi, float(window_rhythm_lag_s)))
                        for lo, hi in zip(edges[:-1], edges[1:]))
        return cls(demo.name, duration, float(window_s), edges, target, second, third, random, features,
                   normaliser, float(ceiling), windows, None if weights is None else dict(weights),
                   float(window_rhythm_lag_s), renders)

    @property
    def n_windows(self) -> int:
        return len(self.windows)

    def score(self, audio: np.ndarray) -> tuple[float, dict[str, float]]:
        """Similarity (total, terms) of a whole clip to the target (audio from t = 0)."""
        candidate = compute_features(audio_slice(audio, 0.0, self.duration_s), RATE)
        return similarity(self.features, candidate, self.normaliser, self.weights)

    def window_features(self, index: int, audio: np.ndarray, offset_s: float | None = None):
        """Features of a candidate's window ``index``; ``audio`` starts at ``offset_s``
        (default: the window's start, i.e. it is the window's audio)."""
        if not 0 <= index < self.n_windows:
            raise AudioError(f"window index {index} outside 0..{self.n_windows - 1}")
        w = self.windows[index]
        start = w.start_s if offset_s is None else float(offset_s)
        return compute_features(audio_slice(audio, w.start_s - start, w.stop_s - start), RATE)

    def score_window_features(self, index: int, candidate) -> tuple[float, dict[str, float]]:
        """Similarity of window ``index`` from the candidate's features of that window."""
        w = self.windows[index]
        return similarity(w.features, candidate, w.normaliser, self.weights, self.window_rhythm_lag_s)

    def score_window(self, index: int, audio: np.ndarray, offset_s: float | None = None) -> tuple[float, dict[str, float]]:
        """Similarity of window ``index``. ``audio`` starts at ``offset_s`` (default:
        the window's start, i.e. it is the window's audio)."""
        return self.score_window_features(index, self.window_features(index, audio, offset_s))
