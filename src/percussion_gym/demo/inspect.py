"""The figures ``percussion-gym inspect`` reports about a demonstration."""

from __future__ import annotations

from typing import Any

import numpy as np

DERIVATIVE_WINDOW_S = 0.05  # Savitzky-Golay window (s): measured on the built-ins, 25 ms let 1 mm noise
# double the acceleration peak; 50 ms keeps the peaks of the smoothed motion within ~20 %


def valid_runs(valid: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) index ranges of consecutive valid samples."""
    edges = np.diff(np.concatenate([[0], valid.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)))


def smoothed_derivative(demo, values: np.ndarray, order: int) -> np.ndarray:
    """``order``-th time derivative by a Savitzky-Golay filter (quadratic/cubic over
    ``DERIVATIVE_WINDOW_S``) on each valid run; NaN on missing samples and short runs."""
    from scipy.signal import savgol_filter

    dt = 1.0 / demo.rate_hz
    window = max(5, int(round(DERIVATIVE_WINDOW_S / dt)) | 1)
    out = np.full(values.shape, np.nan)
    for start, stop in valid_runs(demo.valid):
        if stop - start >= window:
            out[start:stop] = savgol_filter(values[start:stop], window, 3, deriv=order, delta=dt, axis=0)
    return out


def motion_peaks(demo) -> dict[str, float]:
    """Peak linear speed (m/s), acceleration (m/s²) and angular speed (rad/s),
    estimated with a short Savitzky-Golay filter so that mocap noise does not
    dominate the derivatives."""
    from percussion_gym.demo.plot import relative_rotation_vectors

    velocity = smoothed_derivative(demo, np.nan_to_num(demo.position), 1)
    accel = smoothed_derivative(demo, np.nan_to_num(demo.position), 2)
    angular = smoothed_derivative(demo, np.nan_to_num(relative_rotation_vectors(demo)), 1)

    def peak(x: np.ndarray) -> float:
        norms = np.linalg.norm(x, axis=1)
        norms = norms[np.isfinite(norms)]
        return float(norms.max()) if norms.size else float("nan")

    return {
        "peak_speed_m_s": peak(velocity),
        "peak_acceleration_m_s2": peak(accel),
        "peak_angular_speed_rad_s": peak(angular),
    }


def summarize(demo) -> dict[str, Any]:
    """JSON-serialisable summary: duration, rate, samples, gaps, ranges, peaks."""
    valid = demo.position[demo.valid]
    gaps = demo.gaps()
    summary: dict[str, Any] = {
        "name": demo.name,
        "duration_s": demo.duration_s,
        "rate_hz": demo.rate_hz,
        "n_samples": demo.n_samples,
        "n_missing": int(demo.missing.sum()),
        "gaps": [[g.start_s, g.end_s] for g in gaps],
        "position_range_m": [[float(lo), float(hi)] for lo, hi in zip(valid.min(axis=0), valid.max(axis=0))],
        "max_distance_from_origin_m": float(np.linalg.norm(valid, axis=1).max()),
        "streams": sorted(demo.streams),
        "has_audio": demo.audio is not None,
    }
    summary.update(motion_peaks(demo))
    if "gap_report" in demo.metadata:
        summary["gaps_filled"] = demo.metadata["gap_report"]["filled"]
        summary["gaps_trimmed"] = demo.metadata["gap_report"]["trimmed"]
    if "quality" in demo.metadata:  # a camera take's tracking quality (demo.readers.video)
        summary["tracking_quality"] = demo.metadata["quality"]
    if "imu_offset_s" in demo.metadata:
        summary["imu_offset_s"] = demo.metadata["imu_offset_s"]
    return summary
