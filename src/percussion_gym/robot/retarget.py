"""Retargeting: from the percussionist's shoulder frame to the UR3's base frame.

The demonstration gives the instrument's pose in the shoulder frame (x forward, y
left, z up). The robot holds the instrument by its handle on the tool flange, so

    T_base_flange(t) = T_base_shoulder · S(scale) · T_shoulder_instrument(t) · T_instrument_flange

with ``T_base_shoulder`` the placement of the shoulder in the robot base frame (a
rotation about the vertical and an offset), ``S`` an optional uniform scaling of the
motion about the performance's mean position, and ``T_instrument_flange`` the inverse
of the tool transform (flange → instrument).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from percussion_gym.errors import PercussionGymError, UnreachablePoseError

# The instrument frame: origin at the centre of the gourd bottom, z from the bottom to
# the handle. The flange grips the handle 0.12 m up the axis, pointing down the axis.
DEFAULT_HANDLE_M = 0.12
DEFAULT_SHOULDER_IN_BASE_M = (0.0, 0.0, 0.35)


def homogeneous(rotation: Rotation, position: np.ndarray) -> np.ndarray:
    """(N, 4, 4) transforms from rotations and positions (N, 3) (or a single one)."""
    matrices = rotation.as_matrix()
    out = np.zeros(matrices.shape[:-2] + (4, 4))
    out[..., :3, :3] = matrices
    out[..., :3, 3] = np.asarray(position, dtype=np.float64)
    out[..., 3, 3] = 1.0
    return out


def default_tool(handle_m: float = DEFAULT_HANDLE_M) -> np.ndarray:
    """Flange → instrument: the instrument's bottom ``handle_m`` out along the flange
    z axis, its axis (bottom → handle) pointing back at the flange (180° about x)."""
    return homogeneous(Rotation.from_rotvec([np.pi, 0.0, 0.0]), np.array([0.0, 0.0, handle_m]))


def invert(transform: np.ndarray) -> np.ndarray:
    """Inverse of rigid transforms (..., 4, 4)."""
    out = np.zeros_like(transform)
    rotation_t = np.swapaxes(transform[..., :3, :3], -1, -2)
    out[..., :3, :3] = rotation_t
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", rotation_t, transform[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


@dataclass(frozen=True)
class Placement:
    """Where the percussionist's shoulder sits in the robot base frame and how the
    instrument is held. ``yaw_rad`` turns the shoulder frame about the vertical."""

    shoulder_in_base_m: Sequence[float] = DEFAULT_SHOULDER_IN_BASE_M
    yaw_rad: float = 0.0
    scale: float = 1.0
    tool: np.ndarray = field(default_factory=default_tool)

    def __post_init__(self) -> None:
        offset = np.asarray(self.shoulder_in_base_m, dtype=np.float64)
        if offset.shape != (3,) or not np.all(np.isfinite(offset)):
            raise PercussionGymError(f"shoulder_in_base_m must be 3 finite numbers (m), got {self.shoulder_in_base_m!r}")
        if not (np.isfinite(self.scale) and self.scale > 0):
            raise PercussionGymError(f"scale must be positive, got {self.scale!r}")
        tool = np.asarray(self.tool, dtype=np.float64)
        if tool.shape != (4, 4) or not np.allclose(tool[3], [0, 0, 0, 1]):
            raise PercussionGymError("tool must be a 4×4 homogeneous transform (flange → instrument)")
        object.__setattr__(self, "shoulder_in_base_m", tuple(float(v) for v in offset))
        object.__setattr__(self, "tool", tool)

    @property
    def base_from_shoulder(self) -> np.ndarray:
        return homogeneous(Rotation.from_rotvec([0.0, 0.0, self.yaw_rad]), np.asarray(self.shoulder_in_base_m))

    def as_dict(self) -> dict:
        return {
            "shoulder_in_base_m": list(self.shoulder_in_base_m),
            "yaw_rad": self.yaw_rad,
            "scale": self.scale,
            "tool_flange_to_instrument": self.tool.tolist(),
        }


def flange_targets(position_m: np.ndarray, rotation: Rotation, placement: Placement) -> np.ndarray:
    """T_base_flange (N, 4, 4) for instrument poses in the shoulder frame."""
    position = np.asarray(position_m, dtype=np.float64)
    if position.ndim != 2 or position.shape[1] != 3 or len(rotation) != position.shape[0]:
        raise PercussionGymError(f"expected N positions (N, 3) and N rotations, got {position.shape} and {len(rotation)}")
    bad = np.flatnonzero(~np.isfinite(position).all(axis=1))
    if bad.size:
        raise PercussionGymError(f"instrument position at sample {bad[0]} is not finite")
    if placement.scale != 1.0:
        centre = position.mean(axis=0)
        position = centre + placement.scale * (position - centre)
    instrument = homogeneous(rotation, position)
    return placement.base_from_shoulder @ instrument @ invert(placement.tool)


def reachability(position_m, rotation, placement: Placement, *, step: int = 1):
    """IK of the (sub-sampled) performance under ``placement``: (IKResult, margin dict)."""
    from percussion_gym.robot.joint_path import solve_trajectory
    from percussion_gym.robot.kinematics import reach_margin

    targets = flange_targets(position_m[::step], rotation[::step], placement)
    result = solve_trajectory(targets)
    q = result.q[result.reachable]
    margin = reach_margin(q) if q.size else {}
    return result, margin


def auto_place(
    position_m: np.ndarray,
    rotation: Rotation,
    *,
    tool: np.ndarray | None = None,
    scale: float = 1.0,
    offsets_m: Sequence[float] = (-0.1, -0.05, 0.0, 0.05, 0.1),
    yaws_rad: Sequence[float] = (0.0,),
    sample_step: int = 30,
) -> tuple[Placement, dict]:
    """The placement around the default that keeps the whole performance reachable
    with the largest margin (the smallest of the reach-margin terms). Candidates: the
    default shoulder position shifted by every combination of ``offsets_m`` in x, y
    and z, and every yaw. Evaluated on every ``sample_step``-th pose (10 Hz at 300 Hz),
    then confirmed on all poses. Returns the placement and its margin report."""
    tool = default_tool() if tool is None else tool
    base = np.asarray(DEFAULT_SHOULDER_IN_BASE_M)
    best, best_score, best_margin = None, -np.inf, {}
    for yaw in yaws_rad:
        for dx in offsets_m:
            for dy in offsets_m:
                for dz in offsets_m:
                    placement = Placement(tuple(base + (dx, dy, dz)), yaw, scale, tool)
                    result, margin = reachability(position_m, rotation, placement, step=sample_step)
                    if not result.reachable.all():
                        continue
                    score = margin["overall"]
                    if score > best_score:
                        best, best_score, best_margin = placement, score, margin
    if best is None:
        raise UnreachablePoseError(
            "no candidate placement keeps the whole performance reachable; scale the motion down "
            "(scale < 1) or give the placement explicitly"
        )
    result, margin = reachability(position_m, rotation, best)
    if not result.reachable.all():
        best_margin = {**margin, "note": "unreachable samples between the sub-sampled poses"}
    return best, margin if result.reachable.all() else best_margin
