"""The reproduction chain's stages: GP fit, IK of the predicted poses, bridging of
unreachable samples, joint limits, and the join of a re-solved stretch onto joints
already played. The only place outside ``robot/`` that calls the IK and the limit QP."""

from __future__ import annotations

import numpy as np

from percussion_gym.demo.demonstration import Demonstration
from percussion_gym.reproduction.config import ReproductionConfig
from percussion_gym.robot import limits, ur3
from percussion_gym.robot.joint_path import IKResult, solve_trajectory
from percussion_gym.robot.retarget import Placement, flange_targets
from percussion_gym.trajectory.gp import GPTrajectory


def fit_gp(demo: Demonstration, config: ReproductionConfig) -> GPTrajectory:
    """The GP trajectory of ``demo`` with the config's kernel, spacing, lengthscale and ridge."""
    return GPTrajectory(config.inducing_dt_s, config.lengthscale_s, kernel=config.kernel,
                        prior_weight=config.prior_weight).fit(demo)


def solve_joints(position: np.ndarray, rotation, placement: Placement, q_start=None) -> tuple[np.ndarray, IKResult]:
    """The flange targets (N, 4, 4) of instrument poses in the shoulder frame, and one
    continuous IK path through them (from ``q_start`` if given, for branch continuity)."""
    targets = flange_targets(position, rotation, placement)
    return targets, solve_trajectory(targets, q_start=q_start)


def bridge_unreachable(t: np.ndarray, q: np.ndarray, reachable: np.ndarray) -> np.ndarray:
    """Joint values across unreachable samples interpolated linearly from the
    reachable ones (held at the ends), so that partial reproduction keeps the timing."""
    if reachable.all():
        return q
    out = q.copy()
    for j in range(q.shape[1]):
        out[~reachable, j] = np.interp(t[~reachable], t[reachable], q[reachable, j])
    return out


def apply_limits(t: np.ndarray, q: np.ndarray, config: ReproductionConfig) -> tuple[np.ndarray, np.ndarray, dict]:
    """The chosen limit stage on a whole piece: (times, joint reference, details).

    ``qp``: the trajectory closest to the IK solution that meets the velocity and
    acceleration limits, on the same grid; ``timescale``: slowed down uniformly until it
    meets them; ``paper``: moving average, then removal of the waypoints faster than the
    speed limit, played by linear interpolation on the original grid."""
    v_max = ur3.MAX_JOINT_SPEED_RAD_S
    a_max = config.accel_limits
    if config.limits == "qp":
        return t, limits.enforce_limits_qp(t, q, v_max, a_max), {}
    if config.limits == "timescale":
        t_new, q_new = limits.time_scale(t, q, v_max, a_max)
        return t_new, q_new, {"time_scale": float((t_new[-1] - t_new[0]) / (t[-1] - t[0]))}
    smoothed = limits.moving_average(q, config.moving_average_window)
    t_kept, q_kept, removed = limits.remove_velocity_violations(t, smoothed, v_max)
    grid = t[t <= t_kept[-1]]
    played = np.stack([np.interp(grid, t_kept, q_kept[:, j]) for j in range(6)], axis=1)
    return grid, played, {"removed_waypoints": int(removed.size), "moving_average_window": config.moving_average_window}


def _joints_over_limits(path: np.ndarray, v: np.ndarray, a: np.ndarray, dt: float, first_step: int = 0) -> np.ndarray:
    """Which joints (columns of ``path``) have a step faster than ``v`` (from step
    ``first_step`` on) or a second difference beyond ``a``: the ones the QP must solve."""
    fast = (np.abs(np.diff(path, axis=0)[first_step:]) > v * dt).any(axis=0)
    return fast | (np.abs(np.diff(path, 2, axis=0)) > a * dt * dt).any(axis=0)


def limit_joints_over(t: np.ndarray, q: np.ndarray, accel_limits_rad_s2: np.ndarray) -> np.ndarray:
    """The QP limit stage on the joints that need it: the joints are independent and a
    joint already within its limits is its own optimum, so only the others are solved
    (usually the shoulder and the elbow; half the QP's time on samba's windows)."""
    v = np.asarray(ur3.MAX_JOINT_SPEED_RAD_S, dtype=np.float64)
    a = np.asarray(accel_limits_rad_s2, dtype=np.float64)
    dt = float(t[1] - t[0])
    over = _joints_over_limits(q, v, a, dt)
    out = q.copy()
    if over.any():
        out[:, over] = limits.enforce_limits_qp(t, q[:, over], v[over], a[over])
    return out


def limit_joints_from(t: np.ndarray, q: np.ndarray, q_start: np.ndarray, qd_start: np.ndarray,
                      accel_limits_rad_s2: np.ndarray) -> np.ndarray:
    """The QP limit stage on a stretch that continues a motion already played: the
    result starts at ``q_start`` moving at ``qd_start`` (its last step, rad/s; clipped to
    the speed limit, a rounding-sized change) and every step from there, the join's
    included, meets the speed and acceleration limits
    (:func:`~percussion_gym.robot.limits.enforce_limits_qp` with ``qd_start``). A joint
    whose reference already does is its own optimum; the others are solved."""
    v = np.asarray(ur3.MAX_JOINT_SPEED_RAD_S, dtype=np.float64)
    a = np.asarray(accel_limits_rad_s2, dtype=np.float64)
    dt = float(t[1] - t[0])
    q_start = np.asarray(q_start, dtype=np.float64)
    qd_start = np.clip(np.asarray(qd_start, dtype=np.float64), -v, v)
    out = np.vstack([q_start, q[1:]])
    padded = np.vstack([q_start - qd_start * dt, out])
    over = _joints_over_limits(padded, v, a, dt, first_step=1)  # the padded step is qd_start itself
    if over.any():
        out[:, over] = limits.enforce_limits_qp(t, q[:, over], v[over], a[over], q_start=q_start[over],
                                                qd_start=qd_start[over])
    return out


def hermite_join(t: np.ndarray, q: np.ndarray, t0: float, q0: np.ndarray, qd0: np.ndarray, blend_s: float) -> np.ndarray:
    """``q`` (N, 6) on ``t`` changed over [t0, t0 + blend_s] so that it starts at (q0, qd0)
    at t0 with continuous position and velocity, unchanged after the blend."""
    u = np.clip((t - t0) / blend_s, 0.0, 1.0)[:, None]
    dq = q0 - np.array([np.interp(t0, t, q[:, j]) for j in range(6)])
    qd_new = np.array([np.interp(t0, t, np.gradient(q[:, j], t)) for j in range(6)])
    dqd = qd0 - qd_new
    h00 = 2 * u**3 - 3 * u**2 + 1
    h10 = u**3 - 2 * u**2 + u
    return q + h00 * dq + h10 * blend_s * dqd
