"""Uniform time stretching by the smallest factor that meets both limits."""

from __future__ import annotations

import numpy as np

from percussion_gym.robot.limits.arrays import _acceleration, _as_joints, _as_limit, _as_times, _segment_speeds
from percussion_gym.robot.ur3 import (
    DEFAULT_MAX_JOINT_ACCEL_RAD_S2,
    MAX_JOINT_SPEED_RAD_S,
)

# --------------------------------------------------------------------------- time scaling


def time_scale(t_s, q, v_max=MAX_JOINT_SPEED_RAD_S, a_max=DEFAULT_MAX_JOINT_ACCEL_RAD_S2) -> tuple[np.ndarray, np.ndarray]:
    """Uniform time scaling: ``t' = t_0 + s·(t − t_0)`` with the smallest ``s ≥ 1`` that
    meets both limits; ``q`` is unchanged (the path is kept, the rhythm slowed by s).

    Exact from the scaling law on the finite differences themselves: every time step is
    multiplied by ``s``, so every segment speed ``|Δq|/h`` is divided by ``s`` and every
    three-point acceleration by ``s²``, exactly, on any (also non-uniform) grid. Hence
    ``s = max(1, max segment speed / v_max, sqrt(max |q̈| / a_max))`` per joint, maximum
    over joints; segment speeds bound the central velocities of :func:`limit_ratios` too.
    Returns ``(t_new_s, q)`` (``q`` a copy).
    """
    t = _as_times(t_s, min_samples=3)
    x = _as_joints(q, t.size)
    v = _as_limit(v_max, x.shape[1], "v_max", "rad/s")
    a = _as_limit(a_max, x.shape[1], "a_max", "rad/s²")
    rv = float((_segment_speeds(t, x) / v).max())
    ra = float((np.abs(_acceleration(t, x)) / a).max())
    s = max(1.0, rv, float(np.sqrt(ra)))
    if s > 1.0:
        s *= 1.0 + 4 * np.finfo(float).eps  # rounding of s·h never tips a ratio over 1
    return t[0] + s * (t - t[0]), x.copy()
