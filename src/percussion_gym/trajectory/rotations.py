"""Orientation as a continuous vector: rotation vectors relative to a reference
rotation, unwrapped across ±π so that a GP (or GMR) can model each component.

``R(t) = R_ref · exp([r(t)]×)``: ``r`` is the rotation vector of ``R_ref⁻¹ R(t)``.
scipy returns ``|r| ≤ π``; a rotation that keeps turning would jump there. Every
vector ``r̂ (|r| + 2πn)`` (any integer n) is the same rotation, so each sample takes
the equivalent closest to its predecessor: ``n = round((r̂·prev − |r|) / 2π)``, a
free search over n, not only ±1.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

JUMP_RAD = np.pi / 2  # rotation vectors all shorter than this cannot wrap


def reference_rotation(rotation: Rotation, valid: np.ndarray | None = None) -> Rotation:
    """The chordal mean of the (valid) rotations: the frame the rotation vectors are
    measured in, so that they stay small for ordinary playing."""
    return (rotation if valid is None else rotation[np.flatnonzero(valid)]).mean()


def _unwrap_sequential(raw: np.ndarray) -> np.ndarray:
    """Per-sample closed-form choice of n against the previous unwrapped vector
    (plain floats: a few µs per sample)."""
    out = raw.tolist()
    px, py, pz = out[0]
    two_pi = 2.0 * math.pi
    for i in range(1, len(out)):
        x, y, z = out[i]
        angle = math.sqrt(x * x + y * y + z * z)
        if angle > 1e-12:
            ax, ay, az = x / angle, y / angle, z / angle
        else:  # the identity: any axis; take the previous vector's direction
            norm = math.sqrt(px * px + py * py + pz * pz) or 1.0
            ax, ay, az = px / norm, py / norm, pz / norm
        n = round((ax * px + ay * py + az * pz - angle) / two_pi)
        magnitude = angle + two_pi * n
        px, py, pz = ax * magnitude, ay * magnitude, az * magnitude
        out[i] = [px, py, pz]
    return np.array(out)


def unwrap_rotvec(raw: np.ndarray) -> np.ndarray:
    """Continuous rotation vectors (N, 3) from scipy's wrapped ones.

    Each sample takes the equivalent r̂(|r| + 2πn) closest to its unwrapped
    predecessor. Rotations that stay within ±π/2 of the reference with small steps
    (ordinary playing, measured relative to the mean) cannot wrap and are returned
    unchanged without the per-sample loop.
    """
    raw = np.asarray(raw, dtype=np.float64)
    if raw.shape[0] < 2:
        return raw.copy()
    if np.linalg.norm(raw, axis=1).max() < JUMP_RAD:
        return raw.copy()
    return _unwrap_sequential(raw)


def relative_rotvec(rotation: Rotation, reference: Rotation) -> np.ndarray:
    """Unwrapped rotation vectors of ``reference⁻¹ · rotation`` (N, 3), rad."""
    return unwrap_rotvec((reference.inv() * rotation).as_rotvec())


def from_relative_rotvec(rotvec: np.ndarray, reference: Rotation) -> Rotation:
    """Inverse of :func:`relative_rotvec`: ``reference · exp(rotvec)``."""
    return reference * Rotation.from_rotvec(rotvec)


def geodesic_angle(a: Rotation, b: Rotation) -> np.ndarray:
    """Angle (rad) of the rotation taking ``b`` to ``a``, per sample, in [0, π]."""
    return (a * b.inv()).magnitude()
