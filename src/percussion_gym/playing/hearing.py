"""A take put on the motion's clock and scored: the project's audio offset estimate against
the sound the project's own simulation makes along the logged joints (never the twin's
controller or sound), then the similarity to a target."""

from __future__ import annotations

import numpy as np

from percussion_gym.errors import AudioError

N_RENDERS = 3  # simulated renders along the logged motion whose onsets the take is aligned to


def renders_along(program, log, n_renders: int = N_RENDERS, seed: int = 0) -> list[np.ndarray]:
    """The sound of the logged joints in the project's scene (default sound), from log time 0,
    from ``n_renders`` seed states."""
    from percussion_gym.audio.synthesis import synthesize
    from percussion_gym.playing.twin import twin_scene
    from percussion_gym.sim.impacts import simulate_impacts

    model = twin_scene(program)
    t = log.t_s - log.t_s[0]
    renders = []
    for k in range(n_renders):
        rng = np.random.default_rng([seed, k, 0xA11])
        _, events = simulate_impacts(model, rng, t, q_ref=log.actual_q)
        renders.append(synthesize(events, float(t[-1]), None, rng))
    return renders


def align_take(take: np.ndarray, rate_hz: int, program, log) -> dict:
    """The take's offset against the log's first cycle (audio time − log time, s) and its
    confidence; ``{"error": ...}`` when the sound cannot place it (a take too short or silent)."""
    from percussion_gym.audio.audio_offset import estimate_audio_offset

    if len(log) < 2:
        return {"error": "the log holds fewer than two cycles"}
    try:
        offset = estimate_audio_offset(take, renders_along(program, log), rate_hz, path="the take")
    except AudioError as exc:
        return {"error": str(exc)}
    return offset.as_dict()


def clip_on_program_clock(take: np.ndarray, rate_hz: int, audio_offset_s: float, program_start_log_s: float,
                          duration_s: float) -> np.ndarray:
    """The take's samples from the program's first command on, ``duration_s`` long (zero-padded)."""
    from percussion_gym.audio.features import audio_slice

    start = audio_offset_s + program_start_log_s
    return audio_slice(take, start, start + duration_s, rate_hz)


def score_clip(clip: np.ndarray, target) -> dict:
    """The clip's similarity to ``target`` (a :class:`~percussion_gym.audio.target.TargetSound`):
    whole clip, each window and their mean, as the env scores them."""
    total, terms = target.score(clip)
    windows = [target.score_window_features(i, target.window_features(i, clip, offset_s=0.0))[0]
               for i in range(target.n_windows)]
    return {"similarity": float(total), "terms": {k: float(v) for k, v in terms.items()},
            "window_similarity": float(np.mean(windows)), "window_similarities": [float(w) for w in windows]}
