"""Play a timed joint reference on the MuJoCo UR3 and measure how well it is tracked.

``track(t_s, q_ref)`` starts the arm on the reference's first state
(``qpos = q_ref[0]``, ``qvel = qd_ref[0]``), feeds the whole reference to the joint
servos of ``ur3.xml`` (``ctrl = [q_ref, qd_ref]``: PD on the error, reference velocity
fed forward, gravity compensated; a scene with the torque feedforward motors of
:mod:`percussion_gym.sim.feedforward` also gets the reference's inverse dynamics) and reports joint and flange errors, actuator
effort against the torque limits, and whether the simulation stayed sane.

How the reference reaches the physics steps
    ``q_ref`` is interpolated linearly to every physics step. ``qd_ref``, when not
    given, is the reference's own derivative by second-order finite differences
    (``numpy.gradient`` on the sample times, which may be irregular), also
    interpolated linearly. Controls are computed for the whole window up front and the
    physics runs in C through ``mujoco.rollout`` (no Python per physics step);
    ``backend="loop"`` runs the same thing as one tight ``mj_step`` loop for
    comparison. The simulated joint angles are recorded at every physics step and
    interpolated linearly to the reference sample times.

Flange errors compare MuJoCo's own forward kinematics of the reference
(``qpos = q_ref``, ``mj_kinematics``, site ``flange``) with that of the simulated
joints, so they do not depend on the analytic kinematics module.

Nothing here raises on a bad *simulation*: divergence (NaN/inf, MuJoCo's
bad-acceleration reset), saturation and contacts are reported as flags. A bad
*reference* (wrong shapes, NaN, times not increasing) raises
:class:`~percussion_gym.errors.TrajectoryError` before anything is simulated.
MuJoCo's warning messages are collected into the result during the run (a
process-wide handler, restored afterwards), instead of going to stdout and
``MUJOCO_LOG.TXT``.

Gravity compensation comes from the model (``gravcomp`` bodies and
``actuatorgravcomp`` joints in ``ur3.xml``): a model without it is played as it is.
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass

import numpy as np

from percussion_gym.errors import TrajectoryError
from percussion_gym.sim.feedforward import InverseDynamics, feedforward_actuator_ids
from percussion_gym.sim.ur3_model import (
    ARM_JOINTS,
    CONTACT_SENSOR,
    TORQUE_SENSORS,
    dof_indices,
    flange_poses,
    import_mujoco,
    joint_ids,
    load_ur3,
    position_actuator_ids,
    qpos_indices,
    speed_limits_rad_s,
    torque_limits_nm,
    velocity_actuator_ids,
)

SATURATION_TOLERANCE = 1e-6  # |tau| / limit above 1 - this counts as saturated
_INSTABILITY_WARNINGS = ("mjWARN_BADQACC", "mjWARN_BADQPOS", "mjWARN_BADQVEL", "mjWARN_BADCTRL")


@dataclass(frozen=True)
class TrackingResult:
    """Outcome of :func:`track`. Arrays are float64; errors are ``simulated - reference``."""

    t_s: np.ndarray  # (N,) reference sample times, s
    q_ref_rad: np.ndarray  # (N, 6) reference joint angles, rad
    q_sim_rad: np.ndarray  # (N, 6) simulated joint angles at t_s, rad
    qd_sim_rad_s: np.ndarray  # (N, 6) simulated joint speeds at t_s, rad/s
    error_rad: np.ndarray  # (N, 6) q_sim - q_ref, rad
    rms_error_rad: float  # over all samples and joints, rad
    max_error_rad: float  # max |error| over samples and joints, rad
    rms_error_per_joint_rad: np.ndarray  # (6,) rad
    max_error_per_joint_rad: np.ndarray  # (6,) rad
    flange_position_error_m: np.ndarray  # (N,) |p_sim - p_ref|, m
    flange_rotation_error_rad: np.ndarray  # (N,) geodesic angle between R_sim and R_ref, rad
    rms_flange_position_error_m: float
    max_flange_position_error_m: float
    rms_flange_rotation_error_rad: float
    max_flange_rotation_error_rad: float
    # (n_steps, 6) total actuator torque per joint during each physics step, N·m (NaN if the model has no torque sensors)
    torque_nm: np.ndarray
    max_force_ratio: float  # max |tau| / torque limit over steps and joints (1 = at the limit)
    max_force_ratio_per_joint: np.ndarray  # (6,)
    saturated: bool  # some joint hit its torque limit
    saturated_fraction: float  # fraction of physics steps with at least one joint at its limit
    max_reference_speed_ratio: float  # max |qd_ref| / speed limit (> 1: the velocity feedforward was clipped)
    reference_in_range: bool  # q_ref within the joint ranges
    max_contacts: int  # most contacts involving the robot in one step (-1: model has no contact sensor)
    unstable: bool  # NaN/inf state, or MuJoCo flagged bad accelerations and reset
    warnings: tuple[str, ...]  # MuJoCo warnings during the run: kinds with counts, then MuJoCo's messages
    sim_dt_s: float  # physics timestep, s
    n_steps: int  # physics steps simulated
    backend: str  # "rollout" or "loop"
    wall_time_s: float  # wall-clock time of the physics run alone, s
    sim_seconds_per_wall_second: float = math.nan

    @property
    def ok(self) -> bool:
        """Stable, unsaturated and without contacts."""
        return not self.unstable and not self.saturated and self.max_contacts <= 0

    def summary(self) -> str:
        """A few human-readable lines."""
        per_joint = ", ".join(f"{1e3 * e:.2f}" for e in self.rms_error_per_joint_rad)
        lines = [
            (
                f"joint error RMS {1e3 * self.rms_error_rad:.3f} mrad (per joint {per_joint}), "
                f"max {1e3 * self.max_error_rad:.3f} mrad"
            ),
            (
                f"flange error RMS {1e3 * self.rms_flange_position_error_m:.3f} mm / "
                f"{1e3 * self.rms_flange_rotation_error_rad:.3f} mrad, max "
                f"{1e3 * self.max_flange_position_error_m:.3f} mm / "
                f"{1e3 * self.max_flange_rotation_error_rad:.3f} mrad"
            ),
            f"max torque / limit {self.max_force_ratio:.3f}"
            + (f" (saturated {100 * self.saturated_fraction:.1f} % of steps)" if self.saturated else ""),
            (
                f"{self.n_steps} steps of {1e3 * self.sim_dt_s:g} ms by {self.backend}: "
                f"{self.sim_seconds_per_wall_second:.1f} simulated s per wall s"
            ),
        ]
        if self.max_reference_speed_ratio > 1:
            lines.append(f"reference speed up to {self.max_reference_speed_ratio:.2f} × the limit (clipped)")
        if not self.reference_in_range:
            lines.append("reference leaves the joint ranges")
        if self.max_contacts > 0:
            lines.append(f"contacts: up to {self.max_contacts}")
        if self.unstable:
            lines.append("UNSTABLE: " + ("; ".join(self.warnings) or "non-finite state"))
        return "\n".join(lines)


def _check_reference(t_s, q_ref, qd_ref) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    try:
        t = np.asarray(t_s, dtype=np.float64)
        q = np.asarray(q_ref, dtype=np.float64)
        qd = None if qd_ref is None else np.asarray(qd_ref, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise TrajectoryError(f"joint reference is not numeric: {exc}") from exc
    if t.ndim != 1 or t.size < 2:
        raise TrajectoryError(f"t_s must be a 1-D array of at least 2 times, got shape {t.shape}")
    n_joints = len(ARM_JOINTS)
    for name, array in (("q_ref", q), ("qd_ref", qd)):
        if array is None:
            continue
        if array.shape != (t.size, n_joints):
            raise TrajectoryError(f"{name} must have shape ({t.size}, {n_joints}) to match t_s, got {array.shape}")
    for name, array in (("t_s", t), ("q_ref", q), ("qd_ref", qd)):
        if array is None:
            continue
        bad = np.argwhere(~np.isfinite(array))
        if bad.size:
            index = tuple(int(i) for i in bad[0])
            where = f"sample {index[0]}" + (f", joint {ARM_JOINTS[index[1]]}" if len(index) > 1 else "")
            raise TrajectoryError(
                f"{name} is not finite at {where} ({bad.shape[0]} bad value(s), first {float(array[index])}); "
                "the joint reference must be finite everywhere"
            )
    steps = np.diff(t)
    if np.any(steps <= 0):
        i = int(np.argmax(steps <= 0))
        raise TrajectoryError(
            f"t_s must increase strictly: t_s[{i}] = {t[i]!r} s, t_s[{i + 1}] = {t[i + 1]!r} s"
        )
    return t, q, qd


def _interp_rows(t_query: np.ndarray, t: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Linear interpolation of every column of ``values`` (len(t), k) at ``t_query`` (held at the ends)."""
    tq = np.clip(t_query, t[0], t[-1])
    hi = np.clip(np.searchsorted(t, tq, side="right"), 1, t.size - 1)
    lo = hi - 1
    w = ((tq - t[lo]) / (t[hi] - t[lo]))[:, None]
    return values[lo] * (1.0 - w) + values[hi] * w


def _geodesic_angle(r_a: np.ndarray, r_b: np.ndarray) -> np.ndarray:
    """Rotation angle of R_aᵀ R_b for stacks of rotation matrices (robust near 0)."""
    chord = np.linalg.norm(r_a - r_b, axis=(-2, -1)) / (2.0 * math.sqrt(2.0))
    return 2.0 * np.arcsin(np.clip(chord, 0.0, 1.0))


def sensor_columns(model, names: tuple[str, ...]) -> np.ndarray | None:
    """``sensordata`` columns of the named scalar sensors, or None if one is missing."""
    mujoco = import_mujoco()
    columns = []
    for name in names:
        sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, name)
        if sid < 0:
            return None
        columns.append(int(model.sensor_adr[sid]))
    return np.array(columns, dtype=np.intp)


def torque_use(torque_nm: np.ndarray, limits_nm: np.ndarray) -> tuple[np.ndarray, float]:
    """Effort against the torque limits: per joint the max ``|tau| / limit`` over the
    steps (6,), and the fraction of steps with some joint at its limit (the actuators
    clamp there, so the joint no longer follows its reference)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.abs(torque_nm) / limits_nm
    ratio_joint = np.max(np.where(np.isfinite(ratio), ratio, 0.0), axis=0, initial=0.0)
    at_limit = np.any(ratio >= 1.0 - SATURATION_TOLERANCE, axis=1)
    return ratio_joint, float(np.mean(at_limit)) if at_limit.size else 0.0


def track(
    t_s,
    q_ref,
    qd_ref=None,
    *,
    model=None,
    sim_dt_s: float | None = None,
    backend: str = "auto",
) -> TrackingResult:
    """Simulate the UR3 following ``q_ref(t_s)`` and report the tracking quality.

    Args:
        t_s: (N,) strictly increasing sample times, s (any origin; irregular spacing is fine).
        q_ref: (N, 6) joint reference, rad, UR joint order.
        qd_ref: (N, 6) reference joint velocities, rad/s; default: finite differences of q_ref.
        model: an ``MjModel`` with the UR3's joints, actuators (and optionally its
            torque/contact sensors); default :func:`load_ur3`. Not modified.
        sim_dt_s: physics timestep, s; default the model's (0.5 ms for ``ur3.xml``).
        backend: ``"rollout"`` (mujoco.rollout, no Python per step), ``"loop"`` (one
            ``mj_step`` loop) or ``"auto"`` (rollout when available).

    Raises:
        TrajectoryError: malformed reference (shapes, NaN/inf, non-increasing times)
            or bad arguments; the simulation outcome itself is only reported.
    """
    mujoco = import_mujoco()
    t, q, qd = _check_reference(t_s, q_ref, qd_ref)
    if backend not in ("auto", "rollout", "loop"):
        raise TrajectoryError(f"backend must be 'auto', 'rollout' or 'loop', got {backend!r}")
    if model is None:
        model = load_ur3()
    if sim_dt_s is not None:
        if not (np.isfinite(sim_dt_s) and sim_dt_s > 0):
            raise TrajectoryError(f"sim_dt_s must be a positive number of seconds, got {sim_dt_s!r}")
        if float(sim_dt_s) != model.opt.timestep:
            model = copy.copy(model)
            model.opt.timestep = float(sim_dt_s)
    dt = float(model.opt.timestep)

    if qd is None:
        qd = np.gradient(q, t, axis=0, edge_order=2 if t.size > 2 else 1)

    qadr, dadr = qpos_indices(model), dof_indices(model)
    pos_act, vel_act = position_actuator_ids(model), velocity_actuator_ids(model)

    # Controls for every physics step k (applied from t_k to t_k + dt).
    duration_s = t[-1] - t[0]
    n_steps = max(1, math.ceil(duration_s / dt - 1e-9))
    t_steps = t[0] + dt * np.arange(n_steps)
    ctrl = np.zeros((n_steps, model.nu))
    ctrl[:, pos_act] = _interp_rows(t_steps, t, q)
    ctrl[:, vel_act] = _interp_rows(t_steps, t, qd)
    feedforward_act = feedforward_actuator_ids(model)
    if feedforward_act is not None:  # a scene with the motors: the reference's torque, fed forward
        ctrl[:, feedforward_act] = _interp_rows(t_steps, t, InverseDynamics(model).torques(t, q, qd))

    data = mujoco.MjData(model)
    mujoco.mj_resetData(model, data)
    data.qpos[qadr] = q[0]
    data.qvel[dadr] = qd[0]
    data.ctrl[:] = ctrl[0]
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    initial_state = np.empty(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, data, initial_state, spec)
    qpos_col = 1 + qadr  # full-physics state: [time, qpos, qvel, act, ...]
    qvel_col = 1 + model.nq + dadr

    use_rollout = backend == "rollout"
    if backend == "auto":
        try:
            from mujoco import rollout as _rollout  # noqa: F401

            use_rollout = True
        except ImportError:  # pragma: no cover - very old MuJoCo
            use_rollout = False
    # Route MuJoCo's warnings to a list for the run (otherwise they go to stdout and
    # MUJOCO_LOG.TXT in the working directory). The handler is process-wide.
    messages: list[str] = []
    previous_handler = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(messages.append)
    try:
        start = time.perf_counter()
        if use_rollout:
            from mujoco import rollout

            states, sensordata = rollout.rollout(model, data, initial_state, ctrl[None])
            states, sensordata = states[0], sensordata[0]
        else:
            states = np.empty((n_steps, initial_state.size))
            sensordata = np.empty((n_steps, model.nsensordata))
            for k in range(n_steps):
                data.ctrl[:] = ctrl[k]
                mujoco.mj_step(model, data)
                mujoco.mj_getState(model, data, states[k], spec)
                sensordata[k] = data.sensordata
        wall_s = time.perf_counter() - start
    finally:
        mujoco.set_mju_user_warning(previous_handler)

    # Health of the run.
    warnings = []
    unstable = False
    for name in dir(mujoco.mjtWarning):
        if not name.startswith("mjWARN_"):
            continue
        count = int(data.warning[int(getattr(mujoco.mjtWarning, name))].number)
        if count:
            warnings.append(f"{name} ×{count}")
            unstable |= name in _INSTABILITY_WARNINGS
    warnings.extend(dict.fromkeys(messages))  # MuJoCo's own texts, each once
    expected_time = initial_state[0] + dt * np.arange(1, n_steps + 1)
    if not np.all(np.isfinite(states)) or not np.allclose(states[:, 0], expected_time, rtol=0, atol=0.5 * dt):
        unstable = True  # non-finite values, or MuJoCo reset the state after a divergence

    # Joint angles at the reference samples.
    t_phys = t[0] + dt * np.arange(n_steps + 1)
    q_phys = np.vstack([q[0], states[:, qpos_col]])
    qd_phys = np.vstack([qd[0], states[:, qvel_col]])
    q_sim = _interp_rows(t, t_phys, q_phys)
    qd_sim = _interp_rows(t, t_phys, qd_phys)
    error = q_sim - q
    with np.errstate(invalid="ignore"):
        rms_joint = np.sqrt(np.mean(error**2, axis=0))
        max_joint = np.max(np.abs(error), axis=0)

    # Flange pose errors by MuJoCo's own forward kinematics.
    pos_err = np.full(t.size, np.nan)
    rot_err = np.full(t.size, np.nan)
    finite = np.all(np.isfinite(q_sim), axis=1)
    if finite.any():
        pose_ref = flange_poses(model, q[finite])
        pose_sim = flange_poses(model, q_sim[finite])
        pos_err[finite] = np.linalg.norm(pose_sim[:, :3, 3] - pose_ref[:, :3, 3], axis=1)
        rot_err[finite] = _geodesic_angle(pose_ref[:, :3, :3], pose_sim[:, :3, :3])

    # Effort against the torque limits.
    torque_cols = sensor_columns(model, TORQUE_SENSORS)
    if torque_cols is not None:
        torque = sensordata[:, torque_cols]
        ratio_joint, saturated_fraction = torque_use(torque, torque_limits_nm(model))
    else:
        torque = np.full((n_steps, len(ARM_JOINTS)), np.nan)
        ratio_joint = np.full(len(ARM_JOINTS), np.nan)
        saturated_fraction = math.nan
    contact_cols = sensor_columns(model, (CONTACT_SENSOR,))
    max_contacts = -1 if contact_cols is None else int(np.nanmax(sensordata[:, contact_cols[0]], initial=0))

    jid = joint_ids(model)
    lower, upper = model.jnt_range[jid, 0], model.jnt_range[jid, 1]
    limited = model.jnt_limited[jid].astype(bool)
    in_range = bool(np.all(~limited | ((q >= lower - 1e-12) & (q <= upper + 1e-12))))
    speed_ratio = float(np.max(np.abs(qd) / speed_limits_rad_s(model)))

    def _stat(values, fn):
        return float(fn(values)) if np.all(np.isfinite(values)) else math.nan

    simulated_s = n_steps * dt
    return TrackingResult(
        t_s=t,
        q_ref_rad=q,
        q_sim_rad=q_sim,
        qd_sim_rad_s=qd_sim,
        error_rad=error,
        rms_error_rad=_stat(error, lambda e: np.sqrt(np.mean(e**2))),
        max_error_rad=_stat(error, lambda e: np.max(np.abs(e))),
        rms_error_per_joint_rad=rms_joint,
        max_error_per_joint_rad=max_joint,
        flange_position_error_m=pos_err,
        flange_rotation_error_rad=rot_err,
        rms_flange_position_error_m=_stat(pos_err, lambda e: np.sqrt(np.mean(e**2))),
        max_flange_position_error_m=_stat(pos_err, np.max),
        rms_flange_rotation_error_rad=_stat(rot_err, lambda e: np.sqrt(np.mean(e**2))),
        max_flange_rotation_error_rad=_stat(rot_err, np.max),
        torque_nm=torque,
        max_force_ratio=float(np.max(ratio_joint)),
        max_force_ratio_per_joint=ratio_joint,
        saturated=bool(saturated_fraction > 0),
        saturated_fraction=saturated_fraction,
        max_reference_speed_ratio=speed_ratio,
        reference_in_range=in_range,
        max_contacts=max_contacts,
        unstable=bool(unstable),
        warnings=tuple(warnings),
        sim_dt_s=dt,
        n_steps=n_steps,
        backend="rollout" if use_rollout else "loop",
        wall_time_s=wall_s,
        sim_seconds_per_wall_second=simulated_s / wall_s if wall_s > 0 else math.inf,
    )
