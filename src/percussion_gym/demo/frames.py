"""Expressing one tracked body relative to another (the instrument in the shoulder
frame, as the percussion paper records it)."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def relative_pose(
    position: np.ndarray,
    rotation: Rotation,
    reference_position: np.ndarray,
    reference_rotation: Rotation,
) -> tuple[np.ndarray, Rotation]:
    """Pose of a body in the reference body's frame:
    p_rel = R_ref⁻¹ (p − p_ref), R_rel = R_ref⁻¹ R (all arrays of equal length)."""
    inverse = reference_rotation.inv()
    return inverse.apply(np.asarray(position) - np.asarray(reference_position)), inverse * rotation
