"""Motion to motion: time alignment of several performances of one piece to a reference performance.

The exoskeleton paper learns one trajectory from several demonstrations of the same
task. Before pooling performances into one fit (:func:`percussion_gym.trajectory.
features.pose_samples` concatenates samples), each one is put on the reference's clock
by dynamic time warping (DTW). :func:`dtw_time_map` finds the map, :func:`retime`
applies it, :func:`align_to_reference` does both for a list of demonstrations.

1. *Features.* Both demonstrations are resampled to ``feature_rate_hz`` (instrument
   pose only). Per frame: the position (3) and the unwrapped rotation vector relative
   to one common rotation (3; the chordal mean of both demonstrations' rotations), and
   by default (``features="both"``) also their velocities (central differences): the
   rhythm lives in the stroke reversals, where the velocity changes sign, and the
   velocities ignore the slow drift of the playing position, which differs between
   performances. Each group (position, rotation, their velocities) is standardised with
   one shared mean and scale for both sequences (the scale pooled over the group's
   three components, so the distance keeps the group's geometry and a component that
   holds only noise is not blown up to unit variance); ``rotation_weight`` weights
   the rotation groups.
2. *Missing samples.* Frames missing after resampling are filled by linear
   interpolation of the features. Frames inside a gap bridging more than
   ``DEFAULT_MAX_FILL_S`` (50 ms, the loader's fill limit) or at an unmeasured end are
   *weak*: every cost involving them is replaced by the cost of a typical good match
   (the median over rows of the least in-band cost), so they neither attract nor repel
   the path nor favour one step over another, and the map is interpolated across them
   from the frames around them.
3. *DTW.* Squared Euclidean cost; Sakoe–Chiba band of ±``band_s`` (reference
   seconds) around the straight line from both starts to both ends, so a uniform
   tempo difference costs no band; steps (1, 1) weighted 2, (1, 0) and (0, 1)
   weighted 1 plus ``step_penalty`` × the median in-band cost (the penalty keeps the
   path from slipping a whole shake cycle to match a different accent pattern:
   periodic motion is otherwise ambiguous). The path starts at (0, 0) (both recordings
   start together; a rest at the start absorbs a small offset) and, with ``open_end``,
   ends in the last row or column, wherever the cost per unit path weight is least:
   recordings cut at the same length end at different places in the music. The
   cumulative cost is one numpy pass per row: the in-row recursion
   ``D[j] = min(B[j], D[j−1] + c[j] + p)`` is a running minimum of ``B − cumsum(c + p)``.
4. *Map.* ``t_ref`` averaged per demo frame along the path (cells on weak reference
   frames not counted; still demo frames, where the timing is unobservable, and weak
   ones interpolated over); its deviation from the straight line through the path's
   ends is Gaussian-smoothed (σ = ``smoothing_s``), which also recovers sub-frame
   timing, with the ends kept. Beyond the path's end the map continues with its mean
   slope. Where it would rise by less than ``MIN_SLOPE_FRACTION`` of the mean slope it
   rises by exactly that until it rejoins, so it is strictly increasing and invertible.

Errors (:class:`TrajectoryError`): ``band_s`` not positive, a band narrower than one
feature frame or that leaves no connected path, a recording shorter than twice the
band (the alignment could then cover only a sliver of it) or than a few feature
frames, non-finite features (e.g. absurdly large coordinates).

(Motion to motion. The project's four alignments, one module each: motion to motion
(:mod:`percussion_gym.trajectory.motion_alignment`), audio to motion
(:mod:`percussion_gym.audio.audio_offset`), stream to stream
(:mod:`percussion_gym.demo.stream_sync`) and IMU to camera
(:mod:`percussion_gym.demo.readers.imu_camera_sync`).)
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.ndimage import gaussian_filter1d, uniform_filter1d
from scipy.spatial.transform import Rotation

from percussion_gym.demo.demonstration import Demonstration
from percussion_gym.demo.gaps import DEFAULT_MAX_FILL_S
from percussion_gym.demo.resample import interpolate_pose_on, regular_grid
from percussion_gym.errors import PercussionGymError, TrajectoryError
from percussion_gym.trajectory.features import as_demo_list
from percussion_gym.trajectory.rotations import reference_rotation, relative_rotvec

DEFAULT_BAND_S = 1.0  # Sakoe–Chiba half-width, reference seconds
DEFAULT_FEATURE_RATE_HZ = 50.0
DEFAULT_ROTATION_WEIGHT = 1.0  # weight of the rotation groups relative to the position groups
DEFAULT_SMOOTHING_S = 0.15  # σ of the Gaussian smoothing of the path, s
DEFAULT_STEP_PENALTY = 0.5  # extra cost of a non-diagonal step, in median in-band costs
FEATURE_KINDS = ("both", "velocity", "pose")
DEFAULT_FEATURES = "both"
MIN_SLOPE_FRACTION = 0.05  # every step of the map rises at least this fraction of the mean slope
MIN_FEATURE_FRAMES = 8  # frames each recording needs at feature_rate_hz
STILL_WINDOW_S = 0.5  # window of the motion activity measure, s
STILL_FRACTION = 0.1  # a demo frame is still where its activity is below this fraction of the median
TIME_TOLERANCE_S = 1e-9
_DIAG, _UP, _LEFT = 0, 1, 2


# ------------------------------------------------------------------------ time map
@dataclass(frozen=True, eq=False)
class TimeMap:
    """A strictly increasing piecewise-linear map from a demonstration's clock to the
    reference clock, through the knots (``t_demo_s[k]``, ``t_ref_s[k]``); beyond the
    knots it continues with the slope of the end segments."""

    t_demo_s: np.ndarray  # (K,) knots on the demonstration's clock, strictly increasing, s
    t_ref_s: np.ndarray  # (K,) the same instants on the reference clock, strictly increasing, s

    def __post_init__(self) -> None:
        arrays = []
        for what in ("t_demo_s", "t_ref_s"):
            a = np.array(getattr(self, what), dtype=np.float64)
            if a.ndim != 1 or a.size < 2:
                raise TrajectoryError(f"TimeMap: {what} must be a 1-D array of at least 2 knots, got shape {a.shape}")
            if not np.all(np.isfinite(a)):
                raise TrajectoryError(f"TimeMap: {what} has a non-finite knot at index {int(np.flatnonzero(~np.isfinite(a))[0])}")
            bad = np.flatnonzero(np.diff(a) <= 0)
            if bad.size:
                raise TrajectoryError(
                    f"TimeMap: {what} must be strictly increasing; knot {int(bad[0]) + 1} "
                    f"({a[bad[0] + 1]!r} s) does not follow {a[bad[0]]!r} s"
                )
            a.setflags(write=False)
            arrays.append(a)
        if arrays[0].shape != arrays[1].shape:
            raise TrajectoryError(
                f"TimeMap: t_demo_s and t_ref_s need the same number of knots, got {arrays[0].size} and {arrays[1].size}"
            )
        object.__setattr__(self, "t_demo_s", arrays[0])
        object.__setattr__(self, "t_ref_s", arrays[1])

    @staticmethod
    def _apply(x_knots: np.ndarray, y_knots: np.ndarray, x: Any) -> np.ndarray:
        x = np.asarray(x, dtype=np.float64)
        y = np.interp(x, x_knots, y_knots)
        lo_slope = (y_knots[1] - y_knots[0]) / (x_knots[1] - x_knots[0])
        hi_slope = (y_knots[-1] - y_knots[-2]) / (x_knots[-1] - x_knots[-2])
        y = np.where(x < x_knots[0], y_knots[0] + (x - x_knots[0]) * lo_slope, y)
        return np.where(x > x_knots[-1], y_knots[-1] + (x - x_knots[-1]) * hi_slope, y)

    def __call__(self, t_demo_s: Any) -> np.ndarray:
        """Reference times of demonstration times ``t_demo_s``."""
        return self._apply(self.t_demo_s, self.t_ref_s, t_demo_s)

    def inverse(self, t_ref_s: Any) -> np.ndarray:
        """Demonstration times of reference times ``t_ref_s``."""
        return self._apply(self.t_ref_s, self.t_demo_s, t_ref_s)

    @classmethod
    def identity(cls, duration_s: float) -> TimeMap:
        return cls(np.array([0.0, float(duration_s)]), np.array([0.0, float(duration_s)]))

    @property
    def max_shift_s(self) -> float:
        """max |t_ref − t_demo| over the knots, s."""
        return float(np.max(np.abs(self.t_ref_s - self.t_demo_s)))

    @property
    def time_scale(self) -> float:
        """Mean slope: reference span over demonstration span (> 1: the demo is faster)."""
        return float((self.t_ref_s[-1] - self.t_ref_s[0]) / (self.t_demo_s[-1] - self.t_demo_s[0]))

    @property
    def max_deviation_s(self) -> float:
        """max distance (reference seconds) from the straight line joining the end knots:
        the non-uniform part of the warp."""
        line = self.t_ref_s[0] + (self.t_demo_s - self.t_demo_s[0]) * self.time_scale
        return float(np.max(np.abs(self.t_ref_s - line)))


# ------------------------------------------------------------------------ features
@dataclass(frozen=True)
class _Frames:
    """One demonstration on the feature grid: raw position / rotation vector (filled),
    and which frames are weak (in a long gap or at an unmeasured end)."""

    t_s: np.ndarray
    position: np.ndarray
    rotvec: np.ndarray
    weak: np.ndarray
    activity_m: np.ndarray  # RMS distance of the position from its mean over STILL_WINDOW_S, m


def _check_positive(value: float, what: str, allow_zero: bool = False) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise TrajectoryError(f"{what} must be a number, got {value!r}") from None
    if not np.isfinite(value) or value < 0 or (value == 0 and not allow_zero):
        raise TrajectoryError(f"{what} must be {'>= 0' if allow_zero else 'positive'}, got {value!r}")
    return value


def _resampled(demo: Demonstration, rate_hz: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(t, position, quat, missing) of the instrument on a regular grid at ``rate_hz``,
    as :meth:`Demonstration.resample` makes them (the extra streams are not needed)."""
    if demo.duration_s * rate_hz + 1 < MIN_FEATURE_FRAMES:
        raise TrajectoryError(
            f"{demo.name}: {demo.duration_s:.3f} s gives fewer than {MIN_FEATURE_FRAMES} frames at "
            f"feature_rate_hz={rate_hz}; raise feature_rate_hz"
        )
    t = regular_grid(demo.duration_s, rate_hz)
    max_step = 1.5 / demo.rate_hz  # as Demonstration.resample: bridge one sample step, never a gap
    position, quat, missing = interpolate_pose_on(
        demo.t, demo.position, demo.quat_xyzw, demo.valid, t, "linear", max_step
    )
    return t, position, quat, missing


def _weak_frames(missing: np.ndarray, rate_hz: float) -> np.ndarray:
    """Missing frames in runs that bridge more than DEFAULT_MAX_FILL_S, or at an end."""
    edges = np.diff(np.concatenate([[0], missing.astype(np.int8), [0]]))
    weak = np.zeros_like(missing)
    for start, stop in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)):
        at_end = start == 0 or stop == missing.size
        if at_end or (stop - start + 1) / rate_hz > DEFAULT_MAX_FILL_S + TIME_TOLERANCE_S:
            weak[start:stop] = True
    return weak


def _frames(demo: Demonstration, rate_hz: float, reference: Rotation) -> _Frames:
    t, position, quat, missing = _resampled(demo, rate_hz)
    valid = ~missing
    if valid.sum() < 2:
        raise TrajectoryError(f"{demo.name}: fewer than 2 valid frames at {rate_hz} Hz; nothing to align")
    index = np.arange(t.size)
    rotvec_valid = relative_rotvec(Rotation.from_quat(quat[valid]), reference)

    def filled(values_valid: np.ndarray) -> np.ndarray:
        return np.stack([np.interp(index, index[valid], column) for column in values_valid.T], axis=1)

    position = filled(position[valid])
    window = max(1, round(STILL_WINDOW_S * rate_hz))
    with np.errstate(all="ignore"):  # absurd coordinates are reported by _features
        mean = uniform_filter1d(position, window, axis=0, mode="nearest")
        mean_square = uniform_filter1d(np.sum(position**2, axis=1), window, mode="nearest")
        activity = np.sqrt(np.maximum(mean_square - np.sum(mean**2, axis=1), 0.0))
    return _Frames(t, position, filled(rotvec_valid), _weak_frames(missing, rate_hz), activity)


def _groups(frames: _Frames, kind: str, rate_hz: float) -> list[np.ndarray]:
    """Feature groups (each (N, 3)) in the order position, rotation."""
    pose = [frames.position, frames.rotvec]
    if kind == "pose":
        return pose
    with np.errstate(all="ignore"):
        velocity = [np.gradient(g, axis=0) * rate_hz for g in pose]
    return velocity if kind == "velocity" else pose + velocity


def _features(
    demo: Demonstration, reference: Demonstration, rate_hz: float, kind: str, rotation_weight: float
) -> tuple[np.ndarray, np.ndarray, _Frames, _Frames]:
    """Standardised feature matrices (demo, reference) and the frames they came from."""
    rotations = np.concatenate([demo.quat_xyzw[demo.valid], reference.quat_xyzw[reference.valid]])
    common = reference_rotation(Rotation.from_quat(rotations))
    frames_d = _frames(demo, rate_hz, common)
    frames_r = _frames(reference, rate_hz, common)
    groups_d = _groups(frames_d, kind, rate_hz)
    groups_r = _groups(frames_r, kind, rate_hz)
    columns_d, columns_r = [], []
    with np.errstate(all="ignore"):
        for k, (gd, gr) in enumerate(zip(groups_d, groups_r)):
            weight = rotation_weight if k % 2 == 1 else 1.0  # groups alternate position, rotation
            if weight == 0.0:
                continue
            pooled = np.vstack([gd[~frames_d.weak], gr[~frames_r.weak]])
            mean = pooled.mean(axis=0)
            scale = float(np.sqrt(np.mean((pooled - mean) ** 2)))  # one scale for the group's 3 components
            if scale == 0.0:  # a constant group carries no timing information
                scale = 1.0
            columns_d.append((gd - mean) * (np.sqrt(weight) / scale))
            columns_r.append((gr - mean) * (np.sqrt(weight) / scale))
            if not np.isfinite(scale):
                columns_d[-1] = columns_r[-1] = np.full_like(gd, np.nan)  # reported below
    x, y = np.hstack(columns_d), np.hstack(columns_r)
    for what, f, name in (("demo", x, demo.name), ("reference", y, reference.name)):
        if not np.all(np.isfinite(f)):
            frame = int(np.flatnonzero(~np.isfinite(f).all(axis=1))[0])
            raise TrajectoryError(
                f"{name}: non-finite alignment feature at frame {frame} ({frame / rate_hz:.3f} s) of the {what}; "
                "positions (m) or rotations too large to standardise"
            )
    return x, y, frames_d, frames_r


# ------------------------------------------------------------------------ DTW
def _band(n: int, m: int, band_frames: float) -> tuple[np.ndarray, np.ndarray]:
    """Per row i of n: the inclusive column range of the band around the line (0, 0)–(n−1, m−1)."""
    centre = np.arange(n) * ((m - 1) / (n - 1))
    lo = np.clip(np.ceil(centre - band_frames - 1e-9), 0, m - 1).astype(np.int64)
    hi = np.clip(np.floor(centre + band_frames + 1e-9), 0, m - 1).astype(np.int64)
    return lo, hi


def _band_cost(x: np.ndarray, y: np.ndarray, lo: np.ndarray, width: int) -> np.ndarray:
    """Squared distances c[i, k] = ‖x_i − y_{lo_i + k}‖² (columns past the end repeat the last)."""
    columns = np.minimum(lo[:, None] + np.arange(width)[None], y.shape[0] - 1)
    cost = np.empty((x.shape[0], width))
    chunk = max(1, 2_000_000 // max(1, width * x.shape[1]))
    for start in range(0, x.shape[0], chunk):
        stop = min(start + chunk, x.shape[0])
        diff = y[columns[start:stop]] - x[start:stop, None, :]
        cost[start:stop] = np.einsum("ikd,ikd->ik", diff, diff)
    return cost


def _dtw_path(
    cost: np.ndarray, lo: np.ndarray, hi: np.ndarray, m: int, open_end: bool, penalty: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """Optimal (rows, columns) path inside the band from (0, 0) to (n−1, m−1), or with
    ``open_end`` to the cell of the last row or last column with the least cost per
    unit of path weight (a symmetric2 path to (i, j) has weight i + j + 1). ``cost``
    is banded: ``cost[i, k]`` is the cell (i, lo[i] + k). Non-diagonal steps cost
    ``penalty`` more."""
    n, width = cost.shape
    step = np.zeros((n, width), dtype=np.int8)
    last_column = np.full(n, np.inf)  # D[i, m-1] where the band reaches the last column
    previous = np.full(m, np.inf)  # previous row's cumulative cost by column
    current = np.full(m, np.inf)
    for i in range(n):
        a, b = int(lo[i]), int(hi[i])
        w = b - a + 1
        c = cost[i, :w]
        if i == 0:
            best = np.full(w, np.inf)
            best[0] = c[0]
            choice = np.full(w, _DIAG, dtype=np.int8)
        else:
            up = previous[a : b + 1] + (c + penalty)
            diag = (previous[a - 1 : b] if a > 0 else np.r_[np.inf, previous[:b]]) + 2.0 * c
            choice = np.where(diag <= up, _DIAG, _UP).astype(np.int8)
            best = np.minimum(diag, up)
        # in-row recursion D[j] = min(best[j], D[j-1] + c[j] + penalty) as a running minimum
        cumulative = np.cumsum(c + penalty)
        shifted = best - cumulative
        running = np.minimum.accumulate(shifted)
        record = np.maximum.accumulate(np.where(shifted <= running, np.arange(w), 0))
        row = cumulative + running  # D[j] = min_k≤j best[k] + Σ_{k<l≤j} (c[l] + penalty)
        choice[record < np.arange(w)] = _LEFT
        step[i, :w] = choice
        if i > 0:
            previous[int(lo[i - 1]) : int(hi[i - 1]) + 1] = np.inf
        previous, current = current, previous
        previous[a : b + 1] = row
        if b == m - 1:
            last_column[i] = row[-1]
    # end cell
    i, j = n - 1, m - 1
    if open_end:
        columns = np.arange(lo[-1], hi[-1] + 1)
        row_score = previous[columns] / (n + columns)
        rows_end = np.flatnonzero(np.isfinite(last_column))
        col_score = last_column[rows_end] / (rows_end + m)
        if row_score.size and (not col_score.size or row_score.min() <= col_score.min()):
            j = int(columns[np.argmin(row_score)])
        elif col_score.size:
            i = int(rows_end[np.argmin(col_score)])
    if not np.isfinite(previous[j] if i == n - 1 else last_column[i]):
        raise TrajectoryError("no warping path inside the band")  # guarded by the band checks
    rows, cols = [], []
    while True:
        rows.append(i)
        cols.append(j)
        if i == 0 and j == 0:
            break
        move = step[i, j - lo[i]]
        if move == _DIAG:
            i, j = i - 1, j - 1
        elif move == _UP:
            i -= 1
        else:
            j -= 1
    return np.array(rows[::-1]), np.array(cols[::-1])


def _smooth_fixed_ends(values: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian smoothing that keeps both end values: the signal is extended by its
    point reflection about each end (odd extension), so a trend continues and the
    smoothed end equals the original end."""
    pad = min(int(np.ceil(4.0 * sigma)) + 1, values.size - 1)
    if pad < 1:
        return values.copy()
    head = 2.0 * values[0] - values[pad:0:-1]
    tail = 2.0 * values[-1] - values[-2 : -pad - 2 : -1]
    smooth = gaussian_filter1d(np.concatenate([head, values, tail]), sigma, mode="nearest")
    out = smooth[pad : pad + values.size]
    out[[0, -1]] = values[[0, -1]]
    return out


def _map_from_path(
    rows: np.ndarray, cols: np.ndarray, ignore: np.ndarray, ignore_ref: np.ndarray, rate_hz: float,
    smoothing_s: float, demo_end_s: float, ref_end_s: float | None,
) -> TimeMap:
    """The time map from a DTW path on the feature grid (see the module docstring)."""
    n = int(rows[-1]) + 1  # demo frames the path covers
    counted = ~ignore_ref[cols]  # path cells on weak reference frames say nothing about the row
    count = np.bincount(rows[counted], minlength=n)
    mean_col = np.bincount(rows[counted], weights=cols[counted], minlength=n) / np.maximum(count, 1)
    good = ~ignore[:n] & (count > 0)
    for end in (0, -1):  # the path's ends are matches
        if not good[end]:
            good[end] = True
            mean_col[end] = cols[end]
    index = np.arange(n)
    mean_col = np.interp(index, index[good], mean_col[good])
    line = index * (float(cols[-1]) / (n - 1))
    deviation = mean_col - line
    if smoothing_s > 0:
        deviation = _smooth_fixed_ends(deviation, smoothing_s * rate_hz)
    t_demo = index / rate_hz
    t_ref = (line + deviation) / rate_hz
    slope = t_ref[-1] / t_demo[-1]  # mean slope of the matched part
    if ref_end_s is not None:  # pinned ends: the last knot moves (< 1 frame) to both ends
        t_demo[-1], t_ref[-1] = demo_end_s, ref_end_s
    elif demo_end_s > t_demo[-1] + TIME_TOLERANCE_S:  # demo left after the path: continue the mean slope
        t_ref = np.r_[t_ref, t_ref[-1] + slope * (demo_end_s - t_demo[-1])]
        t_demo = np.r_[t_demo, demo_end_s]
    # strictly increasing: where the map would rise less than MIN_SLOPE_FRACTION of the mean
    # slope it rises by exactly that, until the original catches up (no lasting offset)
    floor = np.r_[0.0, np.cumsum(MIN_SLOPE_FRACTION * slope * np.diff(t_demo))]
    t_ref = floor + np.maximum.accumulate(t_ref - floor)
    if ref_end_s is not None:  # the floor may have lifted the end (by less than a frame)
        t_ref *= ref_end_s / t_ref[-1]
        t_ref[-1] = ref_end_s
    return TimeMap(t_demo, t_ref)


def dtw_time_map(
    demo: Demonstration,
    reference: Demonstration,
    *,
    band_s: float = DEFAULT_BAND_S,
    feature_rate_hz: float = DEFAULT_FEATURE_RATE_HZ,
    rotation_weight: float = DEFAULT_ROTATION_WEIGHT,
    smoothing_s: float = DEFAULT_SMOOTHING_S,
    features: str = DEFAULT_FEATURES,
    step_penalty: float = DEFAULT_STEP_PENALTY,
    open_end: bool = True,
) -> TimeMap:
    """The strictly increasing map from ``demo``'s clock to ``reference``'s, by
    band-limited DTW (method in the module docstring).

    ``band_s``: half-width of the Sakoe–Chiba band in reference seconds, around the
    straight line joining both starts and both ends; it must exceed the largest timing
    difference expected after a uniform tempo change. ``feature_rate_hz``: frame rate
    of the features. ``rotation_weight``: weight of the rotation features against the
    position features (0: position only). ``smoothing_s``: σ of the Gaussian smoothing
    of the path (0: none). ``features``: ``"both"`` (pose and velocity, default),
    ``"velocity"`` or ``"pose"``. ``step_penalty``: extra cost of a non-diagonal step in
    median in-band costs. ``open_end``: the path may end before either recording's end
    (default); ``False`` pins both ends together.
    """
    for what, d in (("demo", demo), ("reference", reference)):
        if not isinstance(d, Demonstration):
            raise TrajectoryError(f"{what} must be a Demonstration, got {type(d).__name__}")
    band_s = _check_positive(band_s, "band_s")
    rate = _check_positive(feature_rate_hz, "feature_rate_hz")
    rotation_weight = _check_positive(rotation_weight, "rotation_weight", allow_zero=True)
    smoothing_s = _check_positive(smoothing_s, "smoothing_s", allow_zero=True)
    step_penalty = _check_positive(step_penalty, "step_penalty", allow_zero=True)
    if features not in FEATURE_KINDS:
        raise TrajectoryError(f"features must be one of {FEATURE_KINDS}, got {features!r}")
    shortest = min(demo.duration_s, reference.duration_s)
    if band_s >= 0.5 * shortest:
        which = demo if demo.duration_s <= reference.duration_s else reference
        raise TrajectoryError(
            f"{which.name}: {which.duration_s:.3f} s is too short for a ±{band_s} s band (the band must be "
            "narrower than half of each recording, so that the alignment overlaps most of both); reduce band_s"
        )
    x, y, frames_d, frames_r = _features(demo, reference, rate, features, rotation_weight)
    n, m = x.shape[0], y.shape[0]
    band_frames = band_s * rate
    if band_frames < 1.0:
        raise TrajectoryError(
            f"band_s={band_s} s is narrower than one feature frame (1/{rate:g} Hz = {1 / rate:.4f} s): "
            "no warping path fits inside the band; widen band_s or raise feature_rate_hz"
        )
    lo, hi = _band(n, m, band_frames)
    if np.any(hi < lo) or np.any(lo[1:] > hi[:-1] + 1) or np.any(hi[1:] < lo[:-1]):
        raise TrajectoryError(
            f"{demo.name} ({demo.duration_s:.2f} s) and {reference.name} ({reference.duration_s:.2f} s): "
            f"no warping path fits inside the ±{band_s} s band; widen band_s"
        )
    width = int(np.max(hi - lo)) + 1
    cost = _band_cost(x, y, lo, width)
    inside = np.arange(width)[None] <= (hi - lo)[:, None]
    weak_cells = frames_d.weak[:, None] | frames_r.weak[np.minimum(lo[:, None] + np.arange(width), m - 1)]
    strong = inside & ~weak_cells
    typical = float(np.median(cost[strong])) if strong.any() else 1.0
    # a weak cell costs what a good match costs (the median over rows of the best strong
    # cell): crossing weak frames then favours no step over another and attracts no path
    best_per_row = np.where(strong, cost, np.inf).min(axis=1)
    best_per_row = best_per_row[np.isfinite(best_per_row)]
    cost[weak_cells] = float(np.median(best_per_row)) if best_per_row.size else typical
    rows, cols = _dtw_path(cost, lo, hi, m, bool(open_end), step_penalty * typical)
    activity = np.concatenate([frames_d.activity_m[~frames_d.weak], frames_r.activity_m[~frames_r.weak]])
    still = frames_d.activity_m < STILL_FRACTION * np.median(activity)
    ignore = frames_d.weak | still
    return _map_from_path(
        rows, cols, ignore, frames_r.weak, rate, smoothing_s, demo.duration_s,
        None if open_end else reference.duration_s,
    )


# ------------------------------------------------------------------------ re-timing
def retime(demo: Demonstration, time_map: TimeMap, reference: Demonstration, **metadata: Any) -> Demonstration:
    """``demo`` with every sample's time mapped to the reference clock by ``time_map``,
    trimmed to the reference's span [0, duration] (samples whose mapped time does not
    increase are dropped too). Poses and streams are kept per sample; audio, which
    cannot be warped, is dropped. ``metadata`` is added under ``"alignment"``.

    A :class:`Demonstration` always starts at t = 0: if the first kept sample maps
    after the reference's start (not so for maps from :func:`dtw_time_map`, which start
    at 0), ``t`` starts at 0 anyway and the shift is in ``time_offset_s`` and in
    ``metadata["alignment"]["start_ref_s"]``."""
    t_new = time_map(demo.t)
    t_new = np.where(np.abs(t_new) <= TIME_TOLERANCE_S, 0.0, t_new)
    t_new = np.where(np.abs(t_new - reference.duration_s) <= TIME_TOLERANCE_S, reference.duration_s, t_new)
    keep = (t_new >= 0.0) & (t_new <= reference.duration_s)
    keep &= np.r_[True, np.diff(t_new) > 0]  # a strictly increasing map keeps all: guard only
    index = np.flatnonzero(keep)
    if index.size < 2 or t_new[index[-1]] - t_new[index[0]] <= 0:
        raise TrajectoryError(f"{demo.name}: fewer than 2 samples fall inside the reference span after alignment")
    valid_kept = ~demo.missing[index]
    if not valid_kept.any():
        raise TrajectoryError(f"{demo.name}: every sample inside the reference span is missing after alignment")
    info = {
        "reference": reference.name,
        "max_shift_s": time_map.max_shift_s,
        "max_deviation_s": time_map.max_deviation_s,
        "time_scale": time_map.time_scale,
        "start_ref_s": float(t_new[index[0]]),
        "samples_trimmed": int(demo.n_samples - index.size),
        "audio_dropped": demo.audio is not None,
        "original_time_offset_s": demo.time_offset_s,
        **metadata,
    }
    kept = demo.take(index)
    try:
        return kept.replace(
            t_s=t_new[index],
            audio=None,
            metadata={**demo.metadata, "alignment": info},
            time_offset_s=reference.time_offset_s,
            name=f"{demo.name} (aligned to {reference.name})",
        )
    except PercussionGymError as exc:
        raise TrajectoryError(f"{demo.name}: aligned demonstration is invalid ({exc})") from None


def align_to_reference(
    demos: Demonstration | Sequence[Demonstration], reference: Demonstration, **kw: Any
) -> list[Demonstration]:
    """Each demonstration re-timed onto ``reference``'s clock (see :func:`retime`),
    with the map from :func:`dtw_time_map` (keyword arguments pass through). The
    reference itself (the same object) gets the identity map. Each result's
    ``metadata["alignment"]`` holds the map's statistics (``max_shift_s``: max
    |t_ref − t_demo|, ``max_deviation_s``, ``time_scale``) and the settings used
    (``band_s``, ``feature_rate_hz``, ``features``, ...).

    The path starts at both recordings' starts, so each result's first sample is at
    reference time 0 and its ``t`` is the reference's clock (``time_offset_s`` is the
    reference's). The results have irregular time steps; call ``resample`` for a grid.
    """
    demos = as_demo_list(demos)
    if not isinstance(reference, Demonstration):
        raise TrajectoryError(f"reference must be a Demonstration, got {type(reference).__name__}")
    defaults = {
        "band_s": DEFAULT_BAND_S,
        "feature_rate_hz": DEFAULT_FEATURE_RATE_HZ,
        "rotation_weight": DEFAULT_ROTATION_WEIGHT,
        "smoothing_s": DEFAULT_SMOOTHING_S,
        "features": DEFAULT_FEATURES,
        "step_penalty": DEFAULT_STEP_PENALTY,
        "open_end": True,
    }
    unknown = set(kw) - set(defaults)
    if unknown:
        raise TrajectoryError(f"align_to_reference: unknown keyword(s) {sorted(unknown)}; expected {sorted(defaults)}")
    settings = {**defaults, **kw}
    try:  # JSON-like values for the metadata
        settings = {k: bool(v) if k == "open_end" else str(v) if k == "features" else float(v) for k, v in settings.items()}
    except (TypeError, ValueError):
        raise TrajectoryError(f"align_to_reference: bad settings {kw!r}") from None
    out = []
    for demo in demos:
        if demo is reference:
            time_map = TimeMap.identity(reference.duration_s)
        else:
            time_map = dtw_time_map(demo, reference, **kw)
        out.append(retime(demo, time_map, reference, **settings))
    return out


__all__ = ["TimeMap", "align_to_reference", "dtw_time_map", "retime"]
