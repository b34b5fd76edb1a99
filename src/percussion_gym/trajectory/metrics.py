"""Fit metrics as the percussion paper's Table 1 reports them: position RMSE (m) of
the 3-D error vector and orientation RMSE as the geodesic angle (rad), plus maxima,
over the valid samples of a reference demonstration."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Protocol

import numpy as np
from scipy.spatial.transform import Rotation

from percussion_gym.demo.demonstration import Demonstration
from percussion_gym.trajectory.rotations import geodesic_angle


class PoseModel(Protocol):
    def predict(self, t_s) -> tuple[np.ndarray, Rotation]: ...


@dataclass(frozen=True)
class FitErrors:
    position_rmse_m: float
    position_max_m: float
    orientation_rmse_rad: float
    orientation_max_rad: float
    n_samples: int

    def as_dict(self) -> dict:
        return asdict(self)


def pose_errors(position: np.ndarray, rotation: Rotation, reference: Demonstration) -> FitErrors:
    """Errors of predicted poses at ``reference.t`` against its valid samples."""
    ok = np.flatnonzero(reference.valid)
    distance = np.linalg.norm(position[ok] - reference.position[ok], axis=1)
    angle = geodesic_angle(rotation[ok], reference.rotation[ok])
    return FitErrors(
        float(np.sqrt(np.mean(distance**2))),
        float(distance.max()),
        float(np.sqrt(np.mean(angle**2))),
        float(angle.max()),
        int(ok.size),
    )


def model_errors(model: PoseModel, reference: Demonstration) -> FitErrors:
    """Errors of ``model.predict`` at the reference's times (valid samples only)."""
    position, rotation = model.predict(reference.t)
    return pose_errors(position, rotation, reference)
