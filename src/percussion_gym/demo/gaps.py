"""Gaps (runs of missing samples): find them, fill the short ones, keep or split the
long ones. Short occlusions are the normal case in motion capture."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from percussion_gym.demo.interpolation import interpolate_rotations, interpolate_vectors
from percussion_gym.errors import DemonstrationError

MIN_DURATION_S = 1.0  # s: the shortest demonstration (or stretch between long gaps) kept
DEFAULT_MAX_FILL_S = 0.05
LONG_GAP_POLICIES = ("keep", "split", "error")
# (these functions take any Demonstration; they import none, so that its methods can call them)


@dataclass(frozen=True)
class Gap:
    """A run of consecutive missing samples, ``start_s``/``end_s`` the times of the
    first and last missing sample, ``duration_s`` the time between the valid samples
    that bound it (what interpolation would have to bridge)."""

    start_index: int
    n_samples: int
    start_s: float
    end_s: float
    duration_s: float


def find_gaps(demo) -> list[Gap]:
    """Runs of consecutive missing samples. ``duration_s`` spans the bounding valid
    samples, or the recording's edge for a run at the start or end."""
    missing = demo.missing.astype(np.int8)
    edges = np.diff(np.concatenate([[0], missing, [0]]))
    starts = np.flatnonzero(edges == 1)
    stops = np.flatnonzero(edges == -1)  # one past the last missing sample
    t = demo.t
    gaps = []
    for start, stop in zip(starts, stops):
        before = t[start - 1] if start > 0 else t[0]
        after = t[stop] if stop < t.size else t[-1]
        gaps.append(Gap(int(start), int(stop - start), float(t[start]), float(t[stop - 1]), float(after - before)))
    return gaps


@dataclass
class GapReport:
    """What :func:`handle_gaps` did: filled, kept (or split at) and trimmed gaps as
    ``[start_s, end_s]`` pairs in the input's time, and dropped short segments."""

    filled: list[list[float]] = field(default_factory=list)
    long: list[list[float]] = field(default_factory=list)
    trimmed: list[list[float]] = field(default_factory=list)
    dropped_segments: list[list[float]] = field(default_factory=list)

    def as_dict(self) -> dict:
        return {
            "filled": self.filled,
            "long": self.long,
            "trimmed": self.trimmed,
            "dropped_segments": self.dropped_segments,
        }


def fill_short_gaps(
    demo, max_fill_s: float = DEFAULT_MAX_FILL_S, method: str = "cubic"
) -> tuple[object, list[Gap]]:
    """Interpolate interior gaps whose bridged duration is at most ``max_fill_s``
    (positions ``cubic``/``linear`` over the valid samples, rotations by SLERP or a
    rotation spline). Returns the new demonstration and the gaps filled."""
    if max_fill_s < 0:
        raise DemonstrationError(f"{demo.name}: max gap to fill must be >= 0 s, got {max_fill_s}")
    gaps = [
        g
        for g in find_gaps(demo)
        if g.start_index > 0 and g.start_index + g.n_samples < demo.n_samples and g.duration_s <= max_fill_s
    ]
    if not gaps:
        return demo, []
    fill = np.concatenate([np.arange(g.start_index, g.start_index + g.n_samples) for g in gaps])
    valid = demo.valid
    t_valid = demo.t[valid]
    position = demo.position.copy()
    quat = demo.quat_xyzw.copy()
    position[fill] = interpolate_vectors(t_valid, demo.position[valid], demo.t[fill], method)
    rotation_method = "spline" if method == "cubic" else "slerp"
    quat[fill] = interpolate_rotations(
        t_valid, Rotation.from_quat(demo.quat_xyzw[valid]), demo.t[fill], rotation_method
    ).as_quat()
    missing = demo.missing.copy()
    missing[fill] = False
    return demo.replace(position_m=position, rotation=quat, missing=missing), gaps


def handle_gaps(
    demo,
    max_fill_s: float = DEFAULT_MAX_FILL_S,
    long_gaps: str = "keep",
    method: str = "cubic",
) -> tuple[list, GapReport]:
    """Fill short gaps, trim missing samples at the edges, then treat the long gaps:
    ``keep`` them missing (one demonstration), ``split`` at them (segments shorter
    than 1 s are dropped and reported) or raise (``error``)."""
    if long_gaps not in LONG_GAP_POLICIES:
        raise DemonstrationError(f"long_gaps must be one of {LONG_GAP_POLICIES}, got {long_gaps!r}")
    report = GapReport()
    demo, filled = fill_short_gaps(demo, max_fill_s, method)
    report.filled = [[g.start_s, g.end_s] for g in filled]
    valid_index = np.flatnonzero(demo.valid)
    first, last = int(valid_index[0]), int(valid_index[-1])
    if first > 0:
        report.trimmed.append([0.0, float(demo.t[first - 1])])
    if last < demo.n_samples - 1:
        report.trimmed.append([float(demo.t[last + 1]), float(demo.t[-1])])
    long = [g for g in find_gaps(demo) if first < g.start_index <= last]
    report.long = [[g.start_s, g.end_s] for g in long]
    if long and long_gaps == "error":
        g = long[0]
        raise DemonstrationError(
            f"{demo.name}: {len(long)} gap(s) longer than {max_fill_s} s, the first from "
            f"{g.start_s:.3f} s to {g.end_s:.3f} s (samples {g.start_index}..{g.start_index + g.n_samples - 1})"
        )
    bounds = [(first, last + 1)]
    if long_gaps == "split":
        bounds = []
        start = first
        for g in long:
            bounds.append((start, g.start_index))
            start = g.start_index + g.n_samples
        bounds.append((start, last + 1))
    segments = []
    for start, stop in bounds:
        t0, t1 = float(demo.t[start]), float(demo.t[stop - 1])
        if t1 - t0 < MIN_DURATION_S:
            report.dropped_segments.append([t0, t1])
            continue
        segments.append(demo.take(np.arange(start, stop)))
    if not segments:
        raise DemonstrationError(
            f"{demo.name}: no stretch of at least {MIN_DURATION_S} s remains between gaps"
        )
    return segments, report
