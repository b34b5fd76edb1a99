"""The Vicon CSV layout shared by the reader (:mod:`.vicon`) and the writer
(:mod:`.vicon_write`): section titles, column names, limits and the rotation conventions
(helical vectors or Euler angles, in RX, RY, RZ column order)."""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from percussion_gym.errors import DemonstrationError

TRAJECTORIES = "Trajectories"
OBJECT_SECTIONS = ("Objects", "Segments", "Model Outputs")
MARKER_COLUMNS = ("X", "Y", "Z")
ROTATION_COLUMNS = ("RX", "RY", "RZ")
TRANSLATION_COLUMNS = ("TX", "TY", "TZ")
POSE_COLUMNS = ROTATION_COLUMNS + TRANSLATION_COLUMNS
FRAME_COLUMNS = ("Frame", "Sub Frame")
HEADER_LINES = 5  # title, rate, names, column names, units
MAX_ABS_POSITION_M = 1e6  # anything farther is a damaged cell, and would overflow the fit
MAX_FRAME = 2**53  # frame numbers above this are not exact in float64
IDENTITY_XYZW = np.array([0.0, 0.0, 0.0, 1.0])


def _error(message: str) -> DemonstrationError:
    return DemonstrationError(message)


def _euler_sequence(rotation: Any) -> str | None:
    """None for ``"helical"``, else the scipy sequence of ``"euler_<seq>"``."""
    if isinstance(rotation, str) and rotation == "helical":
        return None
    seq = rotation[len("euler_") :] if isinstance(rotation, str) and rotation.startswith("euler_") else ""
    if len(seq) != 3 or not (set(seq) == set("xyz") or set(seq) == set("XYZ")):
        raise _error(
            f"rotation={rotation!r}: expected 'helical' or 'euler_<seq>' with <seq> a "
            "permutation of xyz (extrinsic) or XYZ (intrinsic), e.g. 'euler_xyz', 'euler_ZYX'"
        )
    return seq


def _rotation_from_angles(angles_rad: np.ndarray, seq: str | None) -> Rotation:
    """Rotations from (F, 3) angles in RX, RY, RZ order (each about its named axis)."""
    if seq is None:
        return Rotation.from_rotvec(angles_rad)
    order = ["xyz".index(axis.lower()) for axis in seq]
    return Rotation.from_euler(seq, angles_rad[:, order])


def _angles_from_rotation(rotation: Rotation, seq: str | None) -> np.ndarray:
    """Inverse of :func:`_rotation_from_angles`: (F, 3) angles in RX, RY, RZ order."""
    if seq is None:
        return rotation.as_rotvec()
    angles = np.empty((len(rotation), 3))
    angles[:, ["xyz".index(axis.lower()) for axis in seq]] = rotation.as_euler(seq)
    return angles
