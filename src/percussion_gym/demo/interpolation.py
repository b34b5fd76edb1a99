"""Interpolation of positions and rotations onto new times, never extrapolating.

Shared by resampling, gap filling, stream synchronisation and the readers that get
irregular time stamps (ROS bags).
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.spatial.transform import Rotation, RotationSpline, Slerp

from percussion_gym.errors import DemonstrationError

VECTOR_METHODS = ("linear", "cubic")
ROTATION_METHODS = ("slerp", "spline")
ON_SAMPLE_TOLERANCE_S = 1e-6  # stamps this close count as the same instant (epoch-scale stamps jitter ~100 ns)


def check_inside(t_known: np.ndarray, t_query: np.ndarray, what: str) -> None:
    """Raise unless every query time lies inside the known span (no extrapolation)."""
    if t_query.size and (t_query[0] < t_known[0] - 1e-12 or t_query[-1] > t_known[-1] + 1e-12):
        raise DemonstrationError(
            f"{what}: query times [{t_query[0]:.6f}, {t_query[-1]:.6f}] s leave the measured span "
            f"[{t_known[0]:.6f}, {t_known[-1]:.6f}] s; extrapolation is not done"
        )


def interpolate_vectors(
    t_known: np.ndarray, values: np.ndarray, t_query: np.ndarray, method: str = "linear"
) -> np.ndarray:
    """Values (N, D) known at increasing ``t_known``, evaluated at ``t_query``."""
    if method not in VECTOR_METHODS:
        raise DemonstrationError(f"unknown vector interpolation {method!r}; expected one of {VECTOR_METHODS}")
    check_inside(t_known, t_query, "vector interpolation")
    values = np.asarray(values, dtype=np.float64)
    if method == "cubic" and t_known.size >= 4:
        return CubicSpline(t_known, values, axis=0, bc_type="not-a-knot")(t_query)
    return np.stack([np.interp(t_query, t_known, column) for column in values.T], axis=1)


def interpolate_rotations(
    t_known: np.ndarray, rotations: Rotation, t_query: np.ndarray, method: str = "slerp"
) -> Rotation:
    """Rotations known at increasing ``t_known``, evaluated at ``t_query`` by SLERP
    (piecewise geodesic) or a C2 rotation spline."""
    if method not in ROTATION_METHODS:
        raise DemonstrationError(
            f"unknown rotation interpolation {method!r}; expected one of {ROTATION_METHODS}"
        )
    check_inside(t_known, t_query, "rotation interpolation")
    t_query = np.clip(t_query, t_known[0], t_known[-1])
    if method == "spline" and t_known.size >= 3:
        return RotationSpline(t_known, rotations)(t_query)
    return Slerp(t_known, rotations)(t_query)


def bridged(t_known: np.ndarray, t_query: np.ndarray, max_step_s: float) -> np.ndarray:
    """True where a query time lies between two known samples at most ``max_step_s``
    apart (or on a known sample): interpolation there bridges no real gap."""
    right = np.searchsorted(t_known, t_query, side="left")
    right = np.clip(right, 0, t_known.size - 1)
    left = np.clip(right - 1, 0, t_known.size - 1)
    on_sample = np.isclose(t_known[right], t_query, rtol=0, atol=ON_SAMPLE_TOLERANCE_S)
    inside = (t_query >= t_known[0] - 1e-12) & (t_query <= t_known[-1] + 1e-12)
    step = t_known[right] - t_known[left]
    return inside & (on_sample | (step <= max_step_s + 1e-12))
