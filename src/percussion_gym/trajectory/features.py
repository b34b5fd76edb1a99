"""Training data of a trajectory model: the six pose values per valid sample.

Both the GP and the GMM model the same six functions of time: position x, y, z (m)
and the unwrapped rotation vector (rad) relative to a reference rotation. Several
demonstrations (already aligned to one clock) are pooled by concatenation.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from percussion_gym.demo.demonstration import Demonstration
from percussion_gym.errors import TrajectoryError
from percussion_gym.trajectory.rotations import from_relative_rotvec, reference_rotation, relative_rotvec

N_OUTPUTS = 6
OUTPUT_NAMES = ("x_m", "y_m", "z_m", "rx_rad", "ry_rad", "rz_rad")


@dataclass(frozen=True)
class PoseSamples:
    """Valid samples of one or more demonstrations: times ``t_s`` (N,), values
    ``y`` (N, 6), the ``reference`` rotation of the rotation vectors, and the span
    [t_min_s, t_max_s] the demonstrations cover."""

    t_s: np.ndarray
    y: np.ndarray
    reference: Rotation
    t_min_s: float
    t_max_s: float


def as_demo_list(demos: Demonstration | Sequence[Demonstration]) -> list[Demonstration]:
    """One demonstration or a non-empty sequence of them, as a list."""
    if isinstance(demos, Demonstration):
        return [demos]
    demos = list(demos)
    if not demos or not all(isinstance(d, Demonstration) for d in demos):
        raise TrajectoryError("expected a Demonstration or a non-empty list of Demonstrations")
    return demos


def pose_samples(demos: Demonstration | Sequence[Demonstration], reference: Rotation | None = None) -> PoseSamples:
    """Stack the valid samples of ``demos``. The reference rotation defaults to the
    mean of all valid rotations; each demonstration is unwrapped on its own."""
    demos = as_demo_list(demos)
    for d in demos:
        if not d.valid.any():
            raise TrajectoryError(f"{d.name}: every sample is missing; nothing to fit")
    if reference is None:
        reference = reference_rotation(Rotation.from_quat(np.concatenate([d.quat_xyzw[d.valid] for d in demos])))
    times, values = [], []
    for d in demos:
        ok = d.valid
        rotvec = relative_rotvec(Rotation.from_quat(d.quat_xyzw[ok]), reference)
        times.append(d.t[ok])
        values.append(np.hstack([d.position[ok], rotvec]))
    t = np.concatenate(times)
    return PoseSamples(t, np.vstack(values), reference, float(min(d.t[0] for d in demos)), float(max(d.t[-1] for d in demos)))


def pose_from_values(values: np.ndarray, reference: Rotation) -> tuple[np.ndarray, Rotation]:
    """(position (N, 3), Rotation) from six values per row."""
    values = np.asarray(values, dtype=np.float64)
    return values[:, :3], from_relative_rotvec(values[:, 3:], reference)
