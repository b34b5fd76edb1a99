"""Resampling a demonstration onto a regular time grid."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from percussion_gym.demo.interpolation import bridged, interpolate_rotations, interpolate_vectors
from percussion_gym.errors import DemonstrationError


def regular_grid(duration_s: float, rate_hz: float) -> np.ndarray:
    """Times 0, 1/rate, ... up to ``duration_s`` (inclusive within rounding)."""
    if not (np.isfinite(rate_hz) and rate_hz > 0):
        raise DemonstrationError(f"rate must be a positive number of Hz, got {rate_hz}")
    n = int(np.floor(duration_s * rate_hz + 1e-9)) + 1
    return np.arange(n) / rate_hz


def interpolate_pose_on(
    t: np.ndarray,
    position: np.ndarray,
    quat: np.ndarray,
    valid: np.ndarray,
    t_query: np.ndarray,
    method: str,
    max_step_s: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pose at ``t_query`` from the valid samples; a query bridging more than
    ``max_step_s`` between valid samples is returned missing."""
    if not valid.any():
        return np.full((t_query.size, 3), np.nan), np.full((t_query.size, 4), np.nan), np.ones(t_query.size, bool)
    t_valid = t[valid]
    inside = (t_query >= t_valid[0]) & (t_query <= t_valid[-1])
    ok = bridged(t_valid, t_query, max_step_s) & inside
    position_out = np.full((t_query.size, 3), np.nan)
    quat_out = np.full((t_query.size, 4), np.nan)
    if ok.any():
        position_out[ok] = interpolate_vectors(t_valid, position[valid], t_query[ok], method)
        rotation_method = "spline" if method == "cubic" else "slerp"
        quat_out[ok] = interpolate_rotations(
            t_valid, Rotation.from_quat(quat[valid]), t_query[ok], rotation_method
        ).as_quat()
    return position_out, quat_out, ~ok


def resample_demonstration(demo, rate_hz: float, method: str = "linear"):
    """The demonstration (and its extra streams) on a regular grid at ``rate_hz``."""
    t_new = regular_grid(demo.duration_s, rate_hz)
    max_step = 1.5 / demo.rate_hz  # bridge one ordinary sample step, never a gap
    position, quat, missing = interpolate_pose_on(
        demo.t, demo.position, demo.quat_xyzw, demo.valid, t_new, method, max_step
    )
    streams = {}
    for name, s in demo.streams.items():
        streams[name] = interpolate_pose_on(demo.t, s.position, s.quat_xyzw, ~s.missing, t_new, method, max_step)
    return demo.replace(t_s=t_new, position_m=position, rotation=quat, missing=missing, streams=streams)
