"""Run the caxixi scenes window by window, recording what impact extraction needs.

:class:`ShakerSim` holds an ``MjModel`` from :mod:`percussion_gym.sim.scene` and its
``MjData``. ``reset`` places the seeds (random, settled, deterministic for a given
``numpy.random.Generator``) and sets the simulation time to 0; ``run_window`` plays
one window of a reference and carries the state (and the solver warm start) on to the
next window, so that consecutive windows equal one long window bit for bit.

Time convention
    The reference ``t_s`` is in simulation time (0 at the end of ``reset``). A window
    runs the physics steps k = k_now .. round(t_s[-1] / dt) - 1; step k starts at
    k * dt. ``t_s[0]`` must not be later than the current time. The reference is
    interpolated linearly (rotations: geodesically) inside the bracket of samples
    around each step time, so a reference cut into windows at sample times gives the
    same controls as the whole.

How the references reach the physics
    Robot scene: ctrl = [q_ref, qd_ref] (the UR3's servos, see sim.tracking); qd_ref
    defaults to the slope of q_ref between its samples. A scene with the torque
    feedforward motors (:mod:`percussion_gym.sim.feedforward`) also gets the
    reference's inverse dynamics at its samples, interpolated to the steps; its
    acceleration is a finite difference within the window (one-sided at the window's
    ends, so only without the feedforward is a window cut bit for bit the whole). Target scene: the mocap body
    ``caxixi_target`` follows the pose reference, played ``scene.weld_lead_s()`` ahead
    (extrapolated on the current sample interval) to cancel the weld's velocity lag; the
    free basket is pulled along by the weld. Both go through ``mujoco.rollout.rollout``
    (the target with ``control_spec = MOCAP_POS | MOCAP_QUAT``): no Python per step.

Recorded per physics step (state at the start of step k, world frame; from sensors)
    t_s (n,), seed_pos_m / seed_vel_m_s (n, S, 3), basket_pos_m (n, 3), basket_quat_wxyz
    (n, 4), basket_linvel_m_s (n, 3), basket_angvel_rad_s (n, 3) of the instrument
    frame (origin at the centre of the gourd bottom, z towards the handle). Robot scene:
    the window's torque use (max |tau| / limit, the fraction of steps at a limit).

Nothing raises mid-run: NaN/inf, MuJoCo warnings and seeds outside the basket's
bounding cylinder (+ ``escape_margin_m``) are reported in the result.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from percussion_gym.errors import TrajectoryError
from percussion_gym.sim.feedforward import InverseDynamics, feedforward_actuator_ids
from percussion_gym.sim.rollout import rollout_steps
from percussion_gym.sim.scene import scene_info, weld_lead_s
from percussion_gym.sim.tracking import sensor_columns, torque_use
from percussion_gym.sim.ur3_model import (
    TORQUE_SENSORS,
    import_mujoco,
    position_actuator_ids,
    qpos_indices,
    torque_limits_nm,
    velocity_actuator_ids,
)

ESCAPE_MARGIN_M = 0.005
_INSTABILITY_WARNINGS = ("mjWARN_BADQACC", "mjWARN_BADQPOS", "mjWARN_BADQVEL", "mjWARN_BADCTRL")


@dataclass(frozen=True)
class WindowRecord:
    """One simulated window. Arrays are float64, world frame, one row per physics step."""

    t_s: np.ndarray  # (n,) time at the start of each step, s
    seed_pos_m: np.ndarray  # (n, S, 3)
    seed_vel_m_s: np.ndarray  # (n, S, 3)
    basket_pos_m: np.ndarray  # (n, 3) instrument frame origin
    basket_quat_wxyz: np.ndarray  # (n, 4)
    basket_linvel_m_s: np.ndarray  # (n, 3)
    basket_angvel_rad_s: np.ndarray  # (n, 3)
    seed_outside: np.ndarray  # (n, S) bool: outside the bounding cylinder + margin
    n_outside_samples: int  # count of True in seed_outside
    n_escaped_seeds: int  # seeds outside at the last recorded step
    nonfinite: bool  # NaN/inf in the state or the recording
    unstable: bool  # nonfinite, MuJoCo reset after a divergence, or a bad-acceleration warning
    warnings: tuple[str, ...]  # MuJoCo warnings during the window (kinds with counts, messages)
    dt_s: float
    n_steps: int
    backend: str  # "rollout"
    wall_time_s: float
    realtime_factor: float  # simulated s per wall-clock s
    max_torque_ratio: float = math.nan  # robot: max |tau| / torque limit over joints and steps (NaN: no torque sensors)
    torque_saturated_fraction: float = math.nan  # robot: fraction of steps with some joint at its torque limit

    @property
    def ok(self) -> bool:
        return not self.unstable and self.n_outside_samples == 0


def _bracket(t_query: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    hi = np.clip(np.searchsorted(t, t_query, side="right"), 1, t.size - 1)
    lo = hi - 1
    u = (t_query - t[lo]) / (t[hi] - t[lo])
    return lo, hi, u


def _quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """(..., 4) w x y z (normalised here) → (..., 3, 3)."""
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def _poses_to_pos_quat(poses) -> tuple[np.ndarray, np.ndarray]:
    """(N, 4, 4) or (N, 7) [x y z qw qx qy qz] → positions (N, 3), quaternions (N, 4) wxyz."""
    from scipy.spatial.transform import Rotation

    p = np.asarray(poses, dtype=np.float64)
    if p.ndim == 3 and p.shape[1:] == (4, 4):
        xyzw = Rotation.from_matrix(p[:, :3, :3]).as_quat()
        return p[:, :3, 3].copy(), np.concatenate([xyzw[:, 3:], xyzw[:, :3]], axis=1)
    if p.ndim == 2 and p.shape[1] == 7:
        q = p[:, 3:] / np.linalg.norm(p[:, 3:], axis=1, keepdims=True)
        return p[:, :3].copy(), q
    raise TrajectoryError(f"poses must have shape (N, 4, 4) or (N, 7) [x y z qw qx qy qz], got {p.shape}")


def pose_controls(t_query: np.ndarray, t: np.ndarray, pos: np.ndarray, quat_wxyz: np.ndarray, lead_s: float = 0.0) -> np.ndarray:
    """Mocap controls (n, 7) [pos, quat wxyz] at ``t_query + lead_s``, interpolated (and
    for the lead extrapolated) on the sample interval that contains ``t_query``."""
    from scipy.spatial.transform import Rotation

    lo, hi, u = _bracket(t_query, t)
    u = u + lead_s / (t[hi] - t[lo])
    out = np.empty((t_query.size, 7))
    out[:, :3] = pos[lo] + u[:, None] * (pos[hi] - pos[lo])
    r_lo = Rotation.from_quat(np.roll(quat_wxyz[lo], -1, axis=1))
    r_hi = Rotation.from_quat(np.roll(quat_wxyz[hi], -1, axis=1))
    rel = (r_lo.inv() * r_hi).as_rotvec()
    xyzw = (r_lo * Rotation.from_rotvec(u[:, None] * rel)).as_quat()
    out[:, 3] = xyzw[:, 3]
    out[:, 4:] = xyzw[:, :3]
    return out


def joint_controls(t_query: np.ndarray, t: np.ndarray, q: np.ndarray, qd: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    lo, hi, u = _bracket(t_query, t)
    u = np.clip(u, 0.0, 1.0)[:, None]
    q_steps = q[lo] + u * (q[hi] - q[lo])
    if qd is None:
        qd_steps = (q[hi] - q[lo]) / (t[hi] - t[lo])[:, None]
    else:
        qd_steps = qd[lo] + u * (qd[hi] - qd[lo])
    return q_steps, qd_steps


class ShakerSim:
    """A caxixi scene (robot or target) with its state carried across windows."""

    def __init__(self, model, escape_margin_m: float = ESCAPE_MARGIN_M):
        mujoco = import_mujoco()
        self.model = model
        self.data = mujoco.MjData(model)
        self.info = scene_info(model)
        self.escape_margin_m = float(escape_margin_m)
        self.dt_s = float(model.opt.timestep)
        self._spec_state = mujoco.mjtState.mjSTATE_FULLPHYSICS
        if self.info.kind == "robot":
            self._qadr = qpos_indices(model)
            self._pos_act = position_actuator_ids(model)
            self._vel_act = velocity_actuator_ids(model)
            self._control_spec = mujoco.mjtState.mjSTATE_CTRL
            self._torque_cols = sensor_columns(model, TORQUE_SENSORS)
            self._feedforward_act = feedforward_actuator_ids(model)
            self._inverse = None if self._feedforward_act is None else InverseDynamics(model)
        else:
            self._control_spec = mujoco.mjtState.mjSTATE_MOCAP_POS | mujoco.mjtState.mjSTATE_MOCAP_QUAT
            self._torque_cols = None
        self._state: np.ndarray | None = None
        self._warmstart: np.ndarray | None = None
        self.step = 0  # physics steps since reset

    @property
    def time_s(self) -> float:
        return self.step * self.dt_s

    def reset(self, rng: np.random.Generator, start_q=None, start_pose=None, settle_s: float = 0.3) -> None:
        """Random seeds inside the basket, settled for ``settle_s`` with the basket at
        rest at ``start_q`` (robot, default the ``home`` keyframe) or ``start_pose``
        (target: 4×4 or [x y z qw qx qy qz], default the origin). Time becomes 0."""
        from percussion_gym.sim.scene import initial_seed_state

        settled = initial_seed_state(self.model, rng, start_q=start_q, start_pose=start_pose, settle_s=settle_s, data=self.data)
        self._state, self._warmstart = settled
        self.step = 0

    def place_seeds(self, pos_m, vel_m_s=None) -> None:
        """Overwrite the seeds' world positions (S, 3) and linear velocities (S, 3, default
        0) in the current state (orientation identity, angular velocity 0)."""
        mujoco = import_mujoco()
        if self._state is None:
            raise TrajectoryError("call reset() before place_seeds()")
        info = self.info
        pos = np.asarray(pos_m, dtype=np.float64).reshape(info.n_seeds, 3)
        vel = np.zeros_like(pos) if vel_m_s is None else np.asarray(vel_m_s, dtype=np.float64).reshape(info.n_seeds, 3)
        mujoco.mj_setState(self.model, self.data, self._state, self._spec_state)
        for i in range(info.n_seeds):
            a, v = info.seed_qpos[i], info.seed_dof[i]
            self.data.qpos[a : a + 3] = pos[i]
            self.data.qvel[v : v + 3] = vel[i]
            if info.seed_free:
                self.data.qpos[a + 3 : a + 7] = [1.0, 0.0, 0.0, 0.0]
                self.data.qvel[v + 3 : v + 6] = 0.0
        mujoco.mj_getState(self.model, self.data, self._state, self._spec_state)

    def state(self) -> np.ndarray:
        """Copy of the current full-physics state (time, qpos, qvel, act, ...)."""
        if self._state is None:
            raise TrajectoryError("call reset() before using the simulation")
        return self._state.copy()

    def run_window(self, t_s, q_ref=None, qd_ref=None, poses=None) -> WindowRecord:
        """Simulate from the current time to ``t_s[-1]`` following the reference:
        ``q_ref`` (N, 6) [+ ``qd_ref``] for the robot scene, ``poses`` for the target."""
        if self._state is None:
            raise TrajectoryError("call reset() before run_window()")
        t = np.asarray(t_s, dtype=np.float64)
        if t.ndim != 1 or t.size < 2 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
            raise TrajectoryError("t_s must be a finite, strictly increasing 1-D array of at least 2 times")
        dt = self.dt_s
        k0 = self.step
        k1 = round(t[-1] / dt)
        if t[0] > k0 * dt + 1e-9:
            raise TrajectoryError(f"the reference starts at {t[0]:.6f} s, after the current time {k0 * dt:.6f} s")
        if k1 <= k0:
            raise TrajectoryError(f"the reference ends at {t[-1]:.6f} s, not after the current time {k0 * dt:.6f} s")
        t_steps = dt * np.arange(k0, k1)
        if self.info.kind == "robot":
            if q_ref is None:
                raise TrajectoryError("the robot scene needs q_ref (N, 6)")
            q = np.asarray(q_ref, dtype=np.float64)
            qd = None if qd_ref is None else np.asarray(qd_ref, dtype=np.float64)
            for name, a in (("q_ref", q), ("qd_ref", qd)):
                if a is not None and (a.shape != (t.size, 6) or not np.all(np.isfinite(a))):
                    raise TrajectoryError(f"{name} must be finite with shape ({t.size}, 6), got {a.shape}")
            q_steps, qd_steps = joint_controls(t_steps, t, q, qd)
            control = np.zeros((t_steps.size, self.model.nu))
            control[:, self._pos_act] = q_steps
            control[:, self._vel_act] = qd_steps
            if self._inverse is not None:  # the reference's torque, fed forward
                tau = self._inverse.torques(t, q, qd if qd is not None else np.gradient(q, t, axis=0))
                control[:, self._feedforward_act] = joint_controls(t_steps, t, tau, None)[0]
        else:
            if poses is None:
                raise TrajectoryError("the target scene needs poses (N, 4, 4) or (N, 7)")
            pos, quat = _poses_to_pos_quat(poses)
            if pos.shape[0] != t.size or not (np.all(np.isfinite(pos)) and np.all(np.isfinite(quat))):
                raise TrajectoryError(f"poses must be finite and have {t.size} rows to match t_s")
            control = pose_controls(t_steps, t, pos, quat, weld_lead_s())
        return self._run(control, t_steps)

    def _run(self, control: np.ndarray, t_steps: np.ndarray) -> WindowRecord:
        mujoco = import_mujoco()
        model, data, info = self.model, self.data, self.info
        warnings = [name for name in dir(mujoco.mjtWarning) if name.startswith("mjWARN_")]
        before = {name: int(data.warning[int(getattr(mujoco.mjtWarning, name))].number) for name in warnings}
        messages: list[str] = []
        previous = mujoco.get_mju_user_warning()
        mujoco.set_mju_user_warning(messages.append)
        try:
            start = time.perf_counter()
            states, sens, warm = rollout_steps(model, data, self._state, control, self._control_spec, self._warmstart)
            wall = time.perf_counter() - start
        finally:
            mujoco.set_mju_user_warning(previous)
        warnings, unstable = [], False
        for name, count0 in before.items():
            count = int(data.warning[int(getattr(mujoco.mjtWarning, name))].number) - count0
            if count > 0:
                warnings.append(f"{name} ×{count}")
                unstable |= name in _INSTABILITY_WARNINGS
        warnings.extend(dict.fromkeys(messages))
        nonfinite = not (np.all(np.isfinite(states)) and np.all(np.isfinite(sens)))
        n = t_steps.size
        expected = self._state[0] + self.dt_s * np.arange(1, n + 1)
        if nonfinite or not np.allclose(states[:, 0], expected, rtol=0, atol=0.5 * self.dt_s):
            unstable = True
        self._state = states[-1].copy()
        self._warmstart = warm
        self.step += n

        seed_pos = sens[:, info.sensor_seed_pos]
        seed_vel = sens[:, info.sensor_seed_vel]
        bpos = sens[:, info.sensor_basket_pos]
        bquat = sens[:, info.sensor_basket_quat]
        outside = outside_basket(info, seed_pos, bpos, bquat, self.escape_margin_m)
        simulated = n * self.dt_s
        torque_ratio, saturated = math.nan, math.nan
        if self._torque_cols is not None:
            ratio_joint, saturated = torque_use(sens[:, self._torque_cols], torque_limits_nm(self.model))
            torque_ratio = float(np.max(ratio_joint))
        return WindowRecord(
            t_s=t_steps,
            seed_pos_m=seed_pos,
            seed_vel_m_s=seed_vel,
            basket_pos_m=bpos,
            basket_quat_wxyz=bquat,
            basket_linvel_m_s=sens[:, info.sensor_basket_linvel],
            basket_angvel_rad_s=sens[:, info.sensor_basket_angvel],
            seed_outside=outside,
            n_outside_samples=int(outside.sum()),
            n_escaped_seeds=int(outside[-1].sum()) if n else 0,
            nonfinite=bool(nonfinite),
            unstable=bool(unstable),
            warnings=tuple(warnings),
            dt_s=self.dt_s,
            n_steps=n,
            backend="rollout",
            wall_time_s=wall,
            realtime_factor=simulated / wall if wall > 0 else math.inf,
            max_torque_ratio=torque_ratio,
            torque_saturated_fraction=saturated,
        )


def outside_basket(info, seed_pos: np.ndarray, bpos: np.ndarray, bquat: np.ndarray,
                   margin_m: float = ESCAPE_MARGIN_M) -> np.ndarray:
    """(n, S) bool: seed centres (n, S, 3) outside the basket's bounding cylinder + margin
    (or not finite), given the instrument frame pose per step (``info``: scene.SceneInfo)."""
    rot = _quat_to_matrix(np.asarray(bquat, dtype=np.float64))  # (n, 3, 3) instrument -> world
    local = np.einsum("nji,nsj->nsi", rot, np.asarray(seed_pos) - np.asarray(bpos)[:, None, :])
    with np.errstate(invalid="ignore"):
        r = np.hypot(local[..., 0], local[..., 1])
        z = local[..., 2]
        out = (r > info.bound_radius_m + margin_m) | (z < info.bound_z_m[0] - margin_m) | (z > info.bound_z_m[1] + margin_m)
    return out | ~np.isfinite(local).all(axis=-1)
