"""The trial search of refinement by playing (agents/refine_by_playing.py): a response
surface per window.

Every window of the piece has its own two parameters, in the generalist's units
(agents/generalist_policy.py): the inversion's share and the strokes' scale. A trial plays
all windows at once, so one take gives each window one sample, its own window's
similarity: credit goes where the sound was made, as refine's windowed CMA-ES does in
simulation (agents/cmaes.py). A few dozen plays give each window a few dozen noisy samples
of a function of two numbers, and a quadratic fitted to them by least squares places the
window's best point better than any one sample: a play's window similarity moves with the
seeds' chaos.

Why not one search over a few gains for the whole piece: on the twin (docs/results/playing.md)
30 trials of CMA-ES over the generalist's four gains moved the program by 0.01 similarity,
and most of them sounded worse than where they started; the best share differs from
window to window (a fast stroke wants more of the inversion than a slow one).

The trials alternate: design points drawn uniformly within ``radius`` of the current answer
(each window's fitted best), and every :data:`ANSWER_EVERY`-th trial the answer itself, which
is the curve of the search against trials. Draws come from ``(seed, trial)`` alone, so a
resumed search draws what an uninterrupted one does.
"""

from __future__ import annotations

import numpy as np

N_PARAMS = 2  # per window: the inversion's share, the strokes' scale (generalist units)
MIN_SAMPLES = 8  # a quadratic in two variables has 6 coefficients: fit once it is over-determined
ANSWER_EVERY = 5  # every 5th trial plays the current answer
RIDGE = 1e-2  # on the non-constant coefficients, per sample (z in units of a few)
GRID = 41  # points per axis where a window's fitted surface is maximised


def quadratic_features(z: np.ndarray) -> np.ndarray:
    """(n, 2) points -> (n, 6): 1, a, b, a², ab, b²."""
    z = np.asarray(z, dtype=np.float64).reshape(-1, N_PARAMS)
    a, b = z[:, 0], z[:, 1]
    return np.column_stack([np.ones_like(a), a, b, a * a, a * b, b * b])


def fit_quadratic(z: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The quadratic's 6 coefficients fitted to samples ``y`` at points ``z`` (ridge least squares)."""
    x = quadratic_features(z)
    y = np.asarray(y, dtype=np.float64).reshape(-1)
    penalty = RIDGE * len(y) * np.diag([0.0] + [1.0] * (x.shape[1] - 1))
    return np.linalg.solve(x.T @ x + penalty, x.T @ y)


def surface_answer(z: np.ndarray, y: np.ndarray, bound: float) -> np.ndarray:
    """Each window's best point: the maximum of the quadratic fitted to its samples, over the
    range the samples span (a fit says nothing beyond it) within ``±bound``.

    ``z``: (trials, windows, 2) points played; ``y``: (trials, windows) window similarities.
    Zeros (the start) for a window with fewer than :data:`MIN_SAMPLES` finite samples."""
    z = np.asarray(z, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if z.ndim != 3 or z.shape[2] != N_PARAMS or y.shape != z.shape[:2]:
        raise ValueError(f"expected points (trials, windows, {N_PARAMS}) and similarities (trials, windows), got "
                         f"{z.shape} and {y.shape}")
    answer = np.zeros((z.shape[1], N_PARAMS))
    for w in range(z.shape[1]):
        known = np.isfinite(y[:, w])  # a recorded target's silent window has no similarity: no sample
        if known.sum() < MIN_SAMPLES:
            continue
        points, values = z[known, w], y[known, w]
        lo = np.maximum(points.min(axis=0), -bound)
        hi = np.minimum(points.max(axis=0), bound)
        grid = np.stack(np.meshgrid(np.linspace(lo[0], hi[0], GRID), np.linspace(lo[1], hi[1], GRID)), -1).reshape(-1, 2)
        fitted = quadratic_features(grid) @ fit_quadratic(points, values)
        answer[w] = grid[int(np.argmax(fitted))]
    return answer


def next_trial(trial: int, z: np.ndarray, y: np.ndarray, n_windows: int, radius: float, bound: float,
               seed: int) -> tuple[np.ndarray, str]:
    """Trial ``trial``'s points (windows, 2) and its kind: ``"answer"`` (every
    :data:`ANSWER_EVERY`-th, once the surface is fitted) or ``"design"`` (uniform within
    ``radius`` of the answer, clipped to ``±bound``), given the trials so far (``z``, ``y`` as
    :func:`surface_answer` takes them; empty arrays for none)."""
    answer = surface_answer(np.reshape(z, (-1, n_windows, N_PARAMS)), np.reshape(y, (-1, n_windows)), bound)
    if trial >= MIN_SAMPLES and (trial + 1) % ANSWER_EVERY == 0:
        return answer, "answer"
    rng = np.random.default_rng([seed, trial, 0x5EA])
    step = rng.uniform(-radius, radius, size=(n_windows, N_PARAMS))
    return np.clip(answer + step, -bound, bound), "design"
