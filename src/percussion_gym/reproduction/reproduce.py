"""The baseline reproduction of a whole piece: demonstration → GP → retarget → IK →
filter/limits → (MuJoCo tracking check) → export. Used by ``percussion-gym reproduce``,
``listen`` and the ``demo`` job; the stages are :mod:`percussion_gym.reproduction.chain`'s.

Limit methods (:func:`~percussion_gym.reproduction.chain.apply_limits`):

* ``paper``: the percussion paper's chain: moving average over each joint, then
  removal of waypoints whose joint speed exceeds the limit (timing changes; the
  acceleration is not bounded). The kept waypoints are played by linear
  interpolation on the original time grid.
* ``qp`` (default): ours: the trajectory closest to the IK solution that meets the
  velocity and acceleration limits exactly, on the original time grid.
* ``timescale``: the IK solution slowed down uniformly until it meets the limits.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from percussion_gym.demo.demonstration import Demonstration
from percussion_gym.errors import UnreachablePoseError
from percussion_gym.reproduction.chain import apply_limits, bridge_unreachable, fit_gp, solve_joints
from percussion_gym.reproduction.config import ReproductionConfig
from percussion_gym.reproduction.placement import mounting_named, place
from percussion_gym.robot import limits, ur3
from percussion_gym.robot.joint_path import IKResult
from percussion_gym.robot.kinematics import fk, reach_margin
from percussion_gym.robot.retarget import Placement, auto_place
from percussion_gym.trajectory.gp import GPTrajectory


@dataclass
class Reproduction:
    """Everything the reproduction computed, and its report."""

    t_s: np.ndarray  # (N,) times of the IK solution (the demonstration's grid)
    q_ik: np.ndarray  # (N, 6) IK solution of the GP trajectory (bridged across unreachable samples), rad
    t_ref_s: np.ndarray  # (K,) times of the robot reference (stretched by timescale)
    q_ref: np.ndarray  # (K, 6) the reference the robot plays, rad
    targets: np.ndarray  # (N, 4, 4) flange targets in the base frame (some may be unreachable)
    placement: Placement
    gp: GPTrajectory
    ik: IKResult
    report: dict[str, Any] = field(default_factory=dict)


def _unreachable_ranges(t: np.ndarray, reachable: np.ndarray) -> list[list[float]]:
    edges = np.diff(np.concatenate([[0], (~reachable).astype(np.int8), [0]]))
    return [[float(t[a]), float(t[b - 1])] for a, b in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1))]


def _pose_deviation(q: np.ndarray, targets: np.ndarray, tool: np.ndarray) -> tuple[float, float]:
    """RMS instrument position (m) and orientation (rad) error of FK(q) vs targets."""
    actual = fk(q) @ tool
    wanted = targets @ tool
    position = np.linalg.norm(actual[:, :3, 3] - wanted[:, :3, 3], axis=1)
    angle = (Rotation.from_matrix(actual[:, :3, :3]) * Rotation.from_matrix(wanted[:, :3, :3]).inv()).magnitude()
    return float(np.sqrt(np.mean(position**2))), float(np.sqrt(np.mean(angle**2)))


def reproduce(demo: Demonstration, config: ReproductionConfig | None = None, *, gp: GPTrajectory | None = None) -> Reproduction:
    """Run the reproduction chain on ``demo`` (no simulation; see :func:`track_reproduction`)."""
    config = config or ReproductionConfig()
    gp = gp or fit_gp(demo, config)
    t = demo.t.copy()
    position, rotation = gp.predict(t)
    placement = config.placement or Placement()
    placement_report = {}
    if config.placement_search == "optimised":
        placement, placement_report = place("optimised", t, position, rotation, config.accel_limits)
    if config.auto_place:
        placement, _ = auto_place(position, rotation, tool=placement.tool, scale=placement.scale)
    targets, ik = solve_joints(position, rotation, placement)
    dropped = _unreachable_ranges(t, ik.reachable)
    if dropped and not config.allow_partial:
        raise UnreachablePoseError(
            f"{demo.name}: {int((~ik.reachable).sum())} samples are out of the UR3's reach, in "
            + ", ".join(f"[{a:.3f}, {b:.3f}] s" for a, b in dropped[:5])
            + ("..." if len(dropped) > 5 else "")
            + "; try auto placement, scale < 1, or allow partial reproduction"
        )
    keep = ik.reachable
    if not keep.any():
        raise UnreachablePoseError(f"{demo.name}: no sample of the performance is within the UR3's reach")
    t_ik, q_ik = t, bridge_unreachable(t, ik.q, keep)
    t_ref, q_ref, details = apply_limits(t_ik, q_ik, config)
    v_ratio, a_ratio = limits.limit_ratios(t_ref, q_ref, ur3.MAX_JOINT_SPEED_RAD_S, config.accel_limits)
    same_grid = t_ref.size == t_ik.size and np.allclose(t_ref, t_ik)
    q_compare = q_ref if same_grid else np.stack([np.interp(t_ik, t_ref, q_ref[:, j]) for j in range(6)], axis=1)
    pose_m, pose_rad = _pose_deviation(q_compare[keep], targets[keep], placement.tool)
    timing = limits.timing_distortion(t_ik, q_ik, t_ref, q_ref)
    report = {
        "demo": demo.name,
        "limits": config.limits,
        "n_samples": int(t.size),
        "reachable_fraction": float(keep.mean()),
        "unreachable_ranges_s": dropped,
        "placement": placement.as_dict(),
        **({"placement_search": placement_report} if placement_report else {}),
        "reach_margin": reach_margin(ik.q[keep]),
        "branch_switches": int(np.size(ik.branch_switches)),
        "max_velocity_ratio": float(v_ratio),
        "max_acceleration_ratio": float(a_ratio),
        "joint_rms_deviation_rad": float(limits.joint_rms_deviation(q_compare, q_ik)),
        "instrument_rms_deviation_m": pose_m,
        "instrument_rms_deviation_rad": pose_rad,
        "timing_shift_mean_s": float(timing.mean_abs_s),
        "timing_shift_max_s": float(timing.max_abs_s),
        "duration_s": float(t_ref[-1] - t_ref[0]),
        "accel_limits_rad_s2": config.accel_limits.tolist(),
        **details,
    }
    return Reproduction(t_ik, q_ik, t_ref, q_ref, targets, placement, gp, ik, report)


def track_reproduction(reproduction: Reproduction) -> dict[str, Any]:
    """Play the reference on the MuJoCo UR3; add the tracking figures to the report."""
    from percussion_gym.sim.tracking import track

    result = track(reproduction.t_ref_s, reproduction.q_ref)
    figures = {
        "tracking_rms_rad": result.rms_error_rad,
        "tracking_max_rad": result.max_error_rad,
        "pose_rms_m": result.rms_flange_position_error_m,
        "pose_rms_rad": result.rms_flange_rotation_error_rad,
        "max_torque_ratio": result.max_force_ratio,
        "sim_unstable": bool(result.unstable),
    }
    reproduction.report.update(figures)
    return figures


def export_reproduction(reproduction: Reproduction, out_dir, *, controller: str = "cb3") -> dict[str, str]:
    """Write the robot reference for a real UR3 into ``out_dir``: ``trajectory.csv``
    with its ``.json`` sidecar (limits, placement) and ``trajectory.script``."""
    from pathlib import Path

    from percussion_gym.robot.export import servoj_settings, write_joint_csv, write_urscript

    out = Path(out_dir)
    report = reproduction.report
    csv_path, sidecar = write_joint_csv(
        out / "trajectory.csv",
        reproduction.t_ref_s,
        reproduction.q_ref,
        sidecar={
            "demo": report.get("demo"),
            "limits": {
                "method": report.get("limits"),
                "max_speed_rad_s": ur3.MAX_JOINT_SPEED_RAD_S.tolist(),
                "max_accel_rad_s2": report.get("accel_limits_rad_s2"),
            },
            "base_transform": reproduction.placement.as_dict(),
            "mounting": mounting_named(reproduction.placement.tool),
            "urscript_controller": servoj_settings(controller).name(),  # what trajectory.script's servoj plays
        },
    )
    script = write_urscript(out / "trajectory.script", reproduction.t_ref_s, reproduction.q_ref, controller=controller,
                            tcp=mounting_named(reproduction.placement.tool)["urscript_tcp"])
    return {"csv": str(csv_path), "sidecar": str(sidecar), "urscript": str(script)}
