"""The UR3's torque feedforward (v8): the motors, the inverse dynamics, and what they buy."""

from __future__ import annotations

import copy

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from percussion_gym.sim.feedforward import FEEDFORWARD_ACTUATORS, InverseDynamics, feedforward_actuator_ids  # noqa: E402
from percussion_gym.sim.runner import ShakerSim  # noqa: E402
from percussion_gym.sim.scene import BASKET_BODY, robot_scene  # noqa: E402
from percussion_gym.sim.tracking import track  # noqa: E402
from percussion_gym.sim.ur3_model import dof_indices, load_ur3, qpos_indices  # noqa: E402

HOME_Q = np.array([np.pi, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0])
# per joint (rad): a 4 Hz shake that keeps every joint below its torque limit
SHAKE_RAD = np.array([0.02, 0.02, 0.02, 0.12, 0.12, 0.12])


@pytest.fixture(scope="module")
def scenes():
    return robot_scene(n_seeds=0), robot_scene(n_seeds=0, feedforward=True)


def shake(duration_s: float = 1.5, rate_hz: float = 300.0, f_hz: float = 4.0):
    """(t, q, qd): every joint shaken at ``f_hz`` about the home pose, faded in over 0.3 s."""
    t = np.arange(0.0, duration_s, 1.0 / rate_hz)
    fade = np.minimum(t / 0.3, 1.0)[:, None]
    q = HOME_Q + SHAKE_RAD * fade * np.sin(2 * np.pi * f_hz * t)[:, None]
    return t, q, np.gradient(q, t, axis=0)


def test_only_the_feedforward_scene_has_the_torque_motors(scenes):
    plain, fed = scenes
    assert feedforward_actuator_ids(plain) is None and feedforward_actuator_ids(load_ur3()) is None
    ids = feedforward_actuator_ids(fed)
    assert fed.nu == plain.nu + 6 and [fed.actuator(i).name for i in ids] == list(FEEDFORWARD_ACTUATORS)
    # plain motors on the arm's joints: ctrl is N m, no servo term, no ctrl limit
    np.testing.assert_array_equal(fed.actuator_gainprm[ids, 0], 1.0)
    np.testing.assert_array_equal(fed.actuator_biasprm[ids], 0.0)
    np.testing.assert_array_equal(fed.actuator_biastype[ids], int(mujoco.mjtBias.mjBIAS_NONE))
    assert not fed.actuator_ctrllimited[ids].any()
    np.testing.assert_array_equal(fed.actuator_trnid[ids, 0], [fed.joint(j).id for j in range(6)])


def test_the_inverse_dynamics_torque_gives_the_reference_acceleration(scenes):
    """Applied to the arm with gravity off, the torque makes exactly the acceleration asked for."""
    _, fed = scenes
    inverse = InverseDynamics(fed)
    t, q, qd = shake()
    tau = inverse.torques(t, q, qd)
    qdd = np.gradient(qd, t, axis=0)
    model = copy.copy(inverse.model)  # the arm alone: no servo pulling towards ctrl
    model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_ACTUATION)
    data = mujoco.MjData(model)
    qadr, dadr = qpos_indices(model), dof_indices(model)
    for k in (60, 200, 350):
        data.qpos[qadr], data.qvel[dadr] = q[k], qd[k]
        data.qfrc_applied[dadr] = tau[k]
        mujoco.mj_forward(model, data)
        np.testing.assert_allclose(data.qacc[dadr], qdd[k], atol=1e-6 * (1 + np.abs(qdd[k]).max()))
    assert np.abs(tau).max() > 1.0  # a real load, not zeros


def test_the_feedforward_tracks_a_fast_shake_far_closer(scenes):
    plain, fed = scenes
    t, q, qd = shake()
    pd, ff = track(t, q, qd, model=plain), track(t, q, qd, model=fed)
    assert not pd.saturated and not ff.saturated and not ff.unstable
    assert ff.rms_error_rad < 0.2 * pd.rms_error_rad
    assert ff.rms_flange_position_error_m < 0.2 * pd.rms_flange_position_error_m


def test_the_torque_limits_still_hold_with_the_feedforward(scenes):
    """A shake far beyond the motors: the joints' actuatorfrcrange clamps the servo and the
    feedforward together, and the torque sensors say so."""
    _, fed = scenes
    t = np.arange(0.0, 0.6, 1.0 / 300.0)
    q = HOME_Q + 0.4 * np.sin(2 * np.pi * 6.0 * t)[:, None]
    result = track(t, q, model=fed)
    assert result.saturated and result.max_force_ratio == pytest.approx(1.0, abs=1e-6)


def test_the_window_runner_feeds_the_torque_forward(scenes):
    """ShakerSim on the feedforward scene: the caxixi follows the commanded path far closer."""
    t, q, qd = shake(duration_s=1.0)
    errors = []
    for model in scenes:
        sim = ShakerSim(model)
        sim.reset(np.random.default_rng(0), start_q=q[0])
        record = sim.run_window(t, q_ref=q, qd_ref=qd)
        data, body = mujoco.MjData(model), model.body(BASKET_BODY).id
        commanded = []
        for time_s in record.t_s[::20]:
            data.qpos[qpos_indices(model)] = [np.interp(time_s, t, q[:, j]) for j in range(6)]
            mujoco.mj_kinematics(model, data)
            commanded.append(data.xpos[body].copy())
        errors.append(np.sqrt(np.mean(np.sum((record.basket_pos_m[::20] - np.array(commanded)) ** 2, axis=1))))
    assert errors[1] < 0.3 * errors[0]
