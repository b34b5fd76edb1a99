"""Where the performer's frame sits in the UR3's workspace, and how the caxixi is mounted
on the flange, chosen by what the limit stage would cut.

Only changes that keep the instrument's motion relative to gravity are allowed, so that
the target sound is untouched: a translation and a rotation about the vertical of the
performer's frame (:class:`~percussion_gym.robot.retarget.Placement`, free per piece),
and one rigid adapter between the flange and the instrument (:class:`Mounting`, chosen
once over the built-ins and the suite's train performers, so that a lab builds one
adapter). Both decide which joints carry the performer's fastest motion.

The objective (:func:`limit_cost`) is what the limit QP would have to take away from the
IK solution: per joint, the time-mean of the speed and acceleration ratios' excess over
1, plus a share of their peaks, a small reward for headroom, and penalties for losing
reach or nearing a singularity (:func:`~percussion_gym.robot.kinematics.reach_margin`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize
from scipy.spatial.transform import Rotation

from percussion_gym.errors import PercussionGymError, UnreachablePoseError
from percussion_gym.reproduction.chain import solve_joints
from percussion_gym.robot import ur3
from percussion_gym.robot.kinematics import reach_margin
from percussion_gym.robot.retarget import DEFAULT_HANDLE_M, DEFAULT_SHOULDER_IN_BASE_M, Placement, homogeneous

PLACEMENTS = ("default", "optimised")  # the env's ``placement`` setting
MIN_REACH_MARGIN = 0.1  # reach_margin()["overall"] below this is penalised (near a singularity or the reach's end)
SHIFT_BOUND_M = 0.3  # the performer's frame moves at most this far from the default along each axis
GRIP_BOUND_M = 0.05  # the adapter's grip point stays within this of the flange centre along each axis
OPTIMISER_STEP = 3  # samples: the search scores every 3rd pose (100 Hz at 300 Hz); reports use all
OPTIMISER_EVALUATIONS = 400  # cost evaluations per start of the placement search
YAW_STARTS_RAD = (0.0, 0.5 * math.pi, math.pi, -0.5 * math.pi)


@dataclass(frozen=True)
class Mounting:
    """The adapter between the flange and the caxixi: the instrument's orientation in the
    flange frame (a rotation vector, rad) and where the instrument's handle grip (0.12 m up
    its axis from the bottom centre) sits in the flange frame (m). The default (the
    env's early versions) grips the handle at the flange centre with the instrument's axis pointing back along
    the flange's z axis."""

    rotvec_rad: tuple[float, float, float] = (math.pi, 0.0, 0.0)
    grip_m: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        for name in ("rotvec_rad", "grip_m"):
            value = np.asarray(getattr(self, name), dtype=np.float64)
            if value.shape != (3,) or not np.all(np.isfinite(value)):
                raise PercussionGymError(f"Mounting.{name} must be 3 finite numbers, got {getattr(self, name)!r}")
            object.__setattr__(self, name, tuple(float(v) for v in value))

    @property
    def tool(self) -> np.ndarray:
        """Flange → instrument (4, 4): :class:`Placement`'s ``tool``, the sim's attachment."""
        rotation = Rotation.from_rotvec(self.rotvec_rad)
        return homogeneous(rotation, np.asarray(self.grip_m) - rotation.apply([0.0, 0.0, DEFAULT_HANDLE_M]))

    def as_dict(self) -> dict:
        """The adapter as a person builds it, and the UR controller's TCP."""
        tool = self.tool
        tcp = [*tool[:3, 3].tolist(), *Rotation.from_matrix(tool[:3, :3]).as_rotvec().tolist()]
        return {
            "instrument_rotvec_in_flange_rad": list(self.rotvec_rad),
            "instrument_rpy_in_flange_deg": Rotation.from_rotvec(self.rotvec_rad).as_euler("xyz", degrees=True).tolist(),
            "handle_grip_in_flange_m": list(self.grip_m),
            "tool_flange_to_instrument": tool.tolist(),
            "urscript_tcp": tcp,  # set_tcp(p[x, y, z, rx, ry, rz]): the instrument's bottom centre
        }


DEFAULT_MOUNTING = Mounting()
# Chosen once over the built-ins and train performers of every style by
# scripts/experiments/reach/choose_mounting.py (docs/results/reach.md)
OPTIMISED_MOUNTING = Mounting(rotvec_rad=(1.626, 0.736, 0.88), grip_m=(-0.004, -0.005, -0.022))
MOUNTINGS = {"default": DEFAULT_MOUNTING, "optimised": OPTIMISED_MOUNTING}


@dataclass(frozen=True)
class LimitCost:
    """What the limit stage would cut from the IK solution of a placed performance."""

    total: float  # the objective (lower is better)
    reachable_fraction: float
    peak_speed_ratio: np.ndarray  # (6,) max |q̇| / v_max per joint
    peak_accel_ratio: np.ndarray  # (6,) max |q̈| / a_max per joint
    mean_speed_excess: np.ndarray  # (6,) time-mean of max(0, ratio − 1)
    mean_accel_excess: np.ndarray
    reach_margin: float  # reach_margin()["overall"], min over samples

    def as_dict(self) -> dict:
        return {"cost": self.total, "reachable_fraction": self.reachable_fraction,
                "peak_speed_ratio": self.peak_speed_ratio.tolist(), "peak_accel_ratio": self.peak_accel_ratio.tolist(),
                "mean_speed_excess": self.mean_speed_excess.tolist(),
                "mean_accel_excess": self.mean_accel_excess.tolist(), "reach_margin": self.reach_margin}


def limit_cost(t_s: np.ndarray, position_m: np.ndarray, rotation: Rotation, placement: Placement,
               accel_limits_rad_s2: Sequence[float]) -> LimitCost:
    """The IK of the instrument poses (shoulder frame, on the uniform grid ``t_s``) under
    ``placement``, scored by what the limit stage would cut (see the module docstring)."""
    t = np.asarray(t_s, dtype=np.float64)
    dt = float(t[1] - t[0])
    _, ik = solve_joints(position_m, rotation, placement)
    reachable = float(ik.reachable.mean())
    nan6 = np.full(6, np.nan)
    if reachable < 1.0:  # worse than any reachable placement, and graded towards reach
        return LimitCost(100.0 + 100.0 * (1.0 - reachable), reachable, nan6, nan6, nan6, nan6, 0.0)
    q = ik.q
    speed = np.abs(np.diff(q, axis=0)) / (dt * ur3.MAX_JOINT_SPEED_RAD_S)
    accel = np.abs(np.diff(q, 2, axis=0)) / (dt * dt * np.asarray(accel_limits_rad_s2, dtype=np.float64))
    speed_excess, accel_excess = np.maximum(speed - 1.0, 0.0).mean(axis=0), np.maximum(accel - 1.0, 0.0).mean(axis=0)
    peak_speed, peak_accel = speed.max(axis=0), accel.max(axis=0)
    margin = float(reach_margin(q)["overall"])
    total = (speed_excess.sum() + accel_excess.sum()
             + 0.05 * (max(peak_speed.max() - 1.0, 0.0) + max(peak_accel.max() - 1.0, 0.0))
             + 0.01 * (peak_speed.max() + peak_accel.max())
             + 10.0 * max(MIN_REACH_MARGIN - margin, 0.0))
    return LimitCost(float(total), reachable, peak_speed, peak_accel, speed_excess, accel_excess, margin)


def _placed(x: np.ndarray, tool: np.ndarray) -> Placement:
    """A placement from search variables (dx, dy, dz m from the default shoulder, yaw rad)."""
    return Placement(tuple(np.asarray(DEFAULT_SHOULDER_IN_BASE_M) + x[:3]), float(x[3]), 1.0, tool)


def optimise_placement(t_s: np.ndarray, position_m: np.ndarray, rotation: Rotation, accel_limits_rad_s2,
                       mounting: Mounting = OPTIMISED_MOUNTING, *, starts_rad: Sequence[float] = YAW_STARTS_RAD,
                       evaluations: int = OPTIMISER_EVALUATIONS, step: int = OPTIMISER_STEP) -> tuple[Placement, dict]:
    """The placement (shift within ``SHIFT_BOUND_M`` of the default shoulder, any yaw) of
    the performer's frame that minimises :func:`limit_cost` with ``mounting``: Powell's
    method from each yaw in ``starts_rad`` on every ``step``-th pose, the best confirmed on
    all poses. Deterministic. Returns the placement and a report (the cost before and after)."""
    sub = slice(None, None, max(1, int(step)))
    t_sub, position_sub, rotation_sub = t_s[sub], position_m[sub], rotation[sub]
    tool = mounting.tool

    def cost(x: np.ndarray) -> float:
        return limit_cost(t_sub, position_sub, rotation_sub, _placed(x, tool), accel_limits_rad_s2).total

    bounds = [(-SHIFT_BOUND_M, SHIFT_BOUND_M)] * 3 + [(-2 * math.pi, 2 * math.pi)]
    best_x, best_cost = None, np.inf
    for yaw in starts_rad:
        x0 = np.array([0.0, 0.0, 0.0, float(yaw)])
        if cost(x0) >= 100.0:  # unreachable from this start: Powell has no slope to follow
            continue
        found = minimize(cost, x0, method="Powell", bounds=bounds,
                         options={"maxfev": int(evaluations), "xtol": 1e-3, "ftol": 1e-7})
        if found.fun < best_cost:
            best_x, best_cost = found.x, float(found.fun)
    if best_x is None:
        raise UnreachablePoseError("no start of the placement search keeps the performance within the UR3's reach; "
                                   "scale the motion down or give the placement explicitly")
    placement = _placed(best_x, tool)
    before = limit_cost(t_s, position_m, rotation, Placement(tool=tool), accel_limits_rad_s2)
    after = limit_cost(t_s, position_m, rotation, placement, accel_limits_rad_s2)
    return placement, {"placement": "optimised", "mounting": mounting.as_dict(), "search_cost": best_cost,
                       "default_shoulder": before.as_dict(), "optimised": after.as_dict()}


def place(name: str, t_s: np.ndarray, position_m: np.ndarray, rotation: Rotation, accel_limits_rad_s2) -> tuple[Placement, dict]:
    """The placement called ``name`` ("default": the fixed shoulder and the default
    mounting; "optimised": :func:`optimise_placement` with the optimised
    mounting) and its report."""
    if name == "default":
        placement = Placement()
        return placement, {"placement": "default", "mounting": DEFAULT_MOUNTING.as_dict(),
                           "cost": limit_cost(t_s, position_m, rotation, placement, accel_limits_rad_s2).as_dict()}
    if name == "optimised":
        return optimise_placement(t_s, position_m, rotation, accel_limits_rad_s2)
    raise PercussionGymError(f"placement must be one of {PLACEMENTS}, got {name!r}")


def mounting_named(tool: np.ndarray) -> dict:
    """:meth:`Mounting.as_dict` of the mounting a flange → instrument ``tool`` (4, 4) makes,
    with its name ("default", "optimised" or "custom")."""
    tool = np.asarray(tool, dtype=np.float64)
    rotation = Rotation.from_matrix(tool[:3, :3])
    mounting = Mounting(tuple(rotation.as_rotvec()), tuple(tool[:3, 3] + rotation.apply([0.0, 0.0, DEFAULT_HANDLE_M])))
    name = next((key for key, known in MOUNTINGS.items() if np.allclose(known.tool, tool, atol=1e-9)), "custom")
    return {"name": name, **mounting.as_dict()}


def mounting_of(name: str) -> Mounting:
    """The mounting that goes with placement ``name`` (the sim attaches the caxixi by it)."""
    if name not in MOUNTINGS:
        raise PercussionGymError(f"placement must be one of {PLACEMENTS}, got {name!r}")
    return MOUNTINGS[name]
