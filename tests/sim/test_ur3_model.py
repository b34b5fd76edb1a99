"""The MuJoCo UR3 (assets/ur3_mjcf/ur3.xml) and joint-reference tracking."""

from __future__ import annotations

import math

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from percussion_gym.errors import PercussionGymError
from percussion_gym.sim import tracking
from percussion_gym.sim.tracking import track
from percussion_gym.sim.ur3_model import (
    ARM_JOINTS,
    dof_indices,
    flange_pose,
    flange_poses,
    load_ur3,
    position_actuator_ids,
    qpos_indices,
    velocity_actuator_ids,
)

# UR3 (CB3) tables, written out here so the test does not lean on the package's constants.
DH_D = [0.1519, 0.0, 0.0, 0.11235, 0.08535, 0.0819]
DH_A = [0.0, -0.24365, -0.21325, 0.0, 0.0, 0.0]
DH_ALPHA = [math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0]
LINK_MASSES = {
    "shoulder_link": 2.0,
    "upper_arm_link": 3.42,
    "forearm_link": 1.26,
    "wrist_1_link": 0.8,
    "wrist_2_link": 0.8,
    "wrist_3_link": 0.35,
}
BASE_MASS = 2.0
TORQUE_LIMITS = [56.0, 56.0, 28.0, 12.0, 12.0, 12.0]
SPEED_LIMITS = np.array([math.pi] * 3 + [2 * math.pi] * 3)
# A pose whose +-1.8 rad wrist swings stay clear of self-collision, with the upper
# arm tilted so that gravity loads the shoulder and elbow.
CENTRE = np.array([math.pi, -2.0, 1.0, -1.57, 0.0, 0.0])


def dh_fk(q: np.ndarray) -> np.ndarray:
    """Standard DH: T_i = Rz(θ_i) Tz(d_i) Tx(a_i) Rx(α_i); flange = frame 6."""
    pose = np.eye(4)
    for theta, d, a, alpha in zip(q, DH_D, DH_A, DH_ALPHA):
        ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
        pose = pose @ np.array(
            [
                [ct, -st * ca, st * sa, a * ct],
                [st, ct * ca, -ct * sa, a * st],
                [0.0, sa, ca, d],
                [0.0, 0.0, 0.0, 1.0],
            ]
        )
    return pose


def rotation_angle(r_a: np.ndarray, r_b: np.ndarray) -> float:
    chord = np.linalg.norm(r_a - r_b) / (2 * math.sqrt(2))
    return 2 * math.asin(min(1.0, chord))


def sinusoid_reference(duration_s=5.0, rate_hz=125.0, f_hz=0.45, speed_fraction=0.8):
    """q_i = centre_i + A_i sin(2π f t + φ_i), peak speed = speed_fraction × limit."""
    t = np.arange(0.0, duration_s, 1.0 / rate_hz)
    omega = 2 * math.pi * f_hz
    amplitude = speed_fraction * SPEED_LIMITS / omega  # rad
    phase = 0.7 * np.arange(6)
    q = CENTRE + amplitude * np.sin(omega * t[:, None] + phase)
    qd = amplitude * omega * np.cos(omega * t[:, None] + phase)
    assert np.max(amplitude * omega**2) <= 15.0  # rad/s², the brief's acceleration bound
    return t, q, qd


@pytest.fixture(scope="module")
def model():
    return load_ur3()


@pytest.fixture(scope="module")
def sine_tracked(model):
    t, q, qd = sinusoid_reference()
    return t, q, qd, track(t, q, qd, model=model)


def test_models_load(model):
    assert model.nq == 6 and model.nv == 6 and model.nu == 12
    assert [model.joint(i).name for i in range(model.njnt)] == list(ARM_JOINTS)
    np.testing.assert_array_equal(qpos_indices(model), np.arange(6))
    np.testing.assert_array_equal(dof_indices(model), np.arange(6))
    np.testing.assert_array_equal(position_actuator_ids(model), np.arange(6))
    np.testing.assert_array_equal(velocity_actuator_ids(model), np.arange(6, 12))
    for name in ("flange", "tool"):
        assert model.site(name).bodyid >= 0
    assert model.body("tool").parentid == model.body("wrist_3_link").id
    assert model.opt.timestep == pytest.approx(0.0005)
    scene = load_ur3(scene=True)
    assert scene.nu == 12 and scene.camera("front").id >= 0 and scene.geom("floor").id >= 0


def test_flange_site_is_dh_frame_6(model):
    rng = np.random.default_rng(7)
    q = rng.uniform(-2 * math.pi, 2 * math.pi, size=(200, 6))
    q[0] = 0.0
    poses = flange_poses(model, q)
    for qi, pose in zip(q, poses):
        expected = dh_fk(qi)
        assert np.max(np.abs(pose[:3, 3] - expected[:3, 3])) < 1e-9
        assert rotation_angle(pose[:3, :3], expected[:3, :3]) < 1e-9
    # the tool placeholder sits on the flange; flange_pose reads a live MjData
    data = mujoco.MjData(model)
    data.qpos[:] = q[5]
    mujoco.mj_kinematics(model, data)
    np.testing.assert_allclose(flange_pose(model, data), poses[5], atol=1e-12)
    np.testing.assert_allclose(flange_pose(model, data, site="tool"), poses[5], atol=1e-12)
    # the scene does not move the robot
    np.testing.assert_allclose(flange_poses(load_ur3(scene=True), q[:5]), poses[:5], atol=1e-12)


def test_masses(model):
    for name, mass in LINK_MASSES.items():
        assert model.body(name).mass[0] == pytest.approx(mass, abs=1e-12)
    assert model.body("base").mass[0] == pytest.approx(BASE_MASS, abs=1e-12)
    assert model.body_mass.sum() == pytest.approx(BASE_MASS + sum(LINK_MASSES.values()), abs=1e-9)
    for name in LINK_MASSES:
        inertia = model.body(name).inertia
        assert np.all(inertia > 0) and np.all(inertia < 0.1)  # kg m², plausible for a 10 kg arm
        assert model.body_gravcomp[model.body(name).id] == 1.0


def test_ranges_and_force_limits(model):
    np.testing.assert_allclose(model.jnt_range, [[-2 * math.pi, 2 * math.pi]] * 6, atol=1e-12)
    assert model.jnt_limited.all()
    np.testing.assert_allclose(model.jnt_actfrcrange, np.stack([-np.array(TORQUE_LIMITS), TORQUE_LIMITS], 1))
    assert model.jnt_actfrclimited.all() and model.jnt_actgravcomp.all()
    velocity = velocity_actuator_ids(model)
    np.testing.assert_allclose(model.actuator_ctrlrange[velocity, 1], SPEED_LIMITS, atol=1e-12)
    position = position_actuator_ids(model)
    np.testing.assert_allclose(model.actuator_ctrlrange[position], model.jnt_range, atol=1e-12)


def test_feedforward_tracks_within_10_mrad(sine_tracked):
    _, q, _, result = sine_tracked
    assert not result.unstable and not result.saturated and result.max_contacts == 0
    assert result.reference_in_range and result.max_reference_speed_ratio <= 0.8 + 1e-9
    assert result.backend == "rollout"
    assert result.rms_error_rad <= 0.010
    assert np.all(result.rms_error_per_joint_rad <= 0.010)
    assert result.max_force_ratio < 1.0
    assert result.q_sim_rad.shape == q.shape and result.error_rad.shape == q.shape
    assert result.max_flange_position_error_m < 0.01 and result.max_flange_rotation_error_rad < 0.03
    assert result.sim_seconds_per_wall_second > 0


def test_finite_difference_velocity_matches_given(model, sine_tracked):
    t, q, _, given = sine_tracked
    estimated = track(t, q, model=model)
    assert abs(estimated.rms_error_rad - given.rms_error_rad) < 2e-4


def test_rollout_and_loop_agree(model):
    t, q, qd = sinusoid_reference(duration_s=0.5)
    a = track(t, q, qd, model=model, backend="rollout")
    b = track(t, q, qd, model=model, backend="loop")
    assert a.backend == "rollout" and b.backend == "loop"
    np.testing.assert_allclose(a.q_sim_rad, b.q_sim_rad, atol=1e-12)
    np.testing.assert_allclose(a.torque_nm, b.torque_nm, atol=1e-9)


def test_without_velocity_feedforward_lags(model, sine_tracked):
    t, q, _, with_ff = sine_tracked
    plain_pd = track(t, q, np.zeros_like(q), model=model)
    assert plain_pd.rms_error_rad > 0.02
    assert plain_pd.rms_error_rad > 10 * with_ff.rms_error_rad
    assert np.all(plain_pd.rms_error_per_joint_rad > 3 * with_ff.rms_error_per_joint_rad)


@pytest.mark.parametrize(
    "pose",
    [
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],  # stretched out horizontally: the largest gravity load
        [math.pi, -2.0, 1.0, -1.57, 0.0, 0.0],
        [0.5, -0.7, -1.2, 2.0, 1.0, -0.3],
    ],
)
def test_gravity_compensation_holds_static_pose(model, pose):
    t = np.linspace(0.0, 2.0, 201)
    q = np.tile(pose, (t.size, 1))
    result = track(t, q, model=model)
    assert result.max_error_rad <= 0.001
    assert not result.saturated and not result.unstable


def test_gravity_compensation_is_what_holds_the_arm(model):
    t = np.linspace(0.0, 2.0, 201)
    q = np.zeros((t.size, 6))
    no_gravcomp = load_ur3()
    no_gravcomp.body_gravcomp[:] = 0.0
    sagging = track(t, q, model=no_gravcomp)
    assert sagging.max_error_per_joint_rad[1] > 0.002  # the shoulder sags by kp-limited mrad


def test_absurd_step_is_reported_not_raised(model):
    t = np.arange(0.0, 1.5, 0.008)
    q = np.tile(CENTRE, (t.size, 1))
    q[:, 0] = -5.0
    q[t >= 0.5, 0] = 5.0  # a 10 rad step of the base joint
    result = track(t, q, model=model)
    assert result.saturated and result.max_force_ratio == pytest.approx(1.0, abs=1e-9)
    assert result.max_force_ratio_per_joint[0] == pytest.approx(1.0, abs=1e-9)
    assert result.max_reference_speed_ratio > 1.0
    assert result.max_error_rad > 1.0
    assert not result.unstable and np.all(np.isfinite(result.q_sim_rad))
    assert "saturated" in result.summary()


def test_divergence_is_flagged(model, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    stiff = load_ur3()
    stiff.actuator_gainprm[:6, 0] *= 1e4
    stiff.actuator_biasprm[:6, 1] *= 1e4
    stiff.jnt_actfrclimited[:] = 0
    stiff.opt.integrator = mujoco.mjtIntegrator.mjINT_EULER
    t = np.arange(0.0, 0.5, 0.01)
    q = np.tile(CENTRE, (t.size, 1))
    q[t >= 0.2, 0] += 1.0
    result = track(t, q, model=stiff, sim_dt_s=0.01)
    assert result.unstable
    assert any("BADQACC" in w for w in result.warnings)
    assert any("unstable" in w for w in result.warnings)  # MuJoCo's message, captured
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
    assert stiff.opt.timestep == pytest.approx(0.0005)  # the caller's model is not modified


@pytest.mark.parametrize("where", ["q_ref", "qd_ref", "t_s"])
def test_non_finite_reference_raises_before_simulating(model, monkeypatch, where):
    from mujoco import rollout

    def forbidden(*args, **kwargs):
        raise AssertionError("simulated a bad reference")

    monkeypatch.setattr(rollout, "rollout", forbidden)
    monkeypatch.setattr(mujoco, "mj_step", forbidden)
    t = np.linspace(0.0, 1.0, 11)
    q = np.tile(CENTRE, (t.size, 1))
    qd = np.zeros_like(q)
    {"q_ref": q, "qd_ref": qd, "t_s": t[:, None]}[where][4, 0] = np.nan
    with pytest.raises(PercussionGymError, match=rf"{where} is not finite at sample 4"):
        track(t, q, qd, model=model)


def test_malformed_reference_raises(model):
    t = np.linspace(0.0, 1.0, 11)
    q = np.zeros((t.size, 6))
    with pytest.raises(PercussionGymError, match="shape"):
        track(t, q[:, :5], model=model)
    with pytest.raises(PercussionGymError, match="increase strictly"):
        track(t[::-1], q, model=model)
    with pytest.raises(PercussionGymError, match="sim_dt_s"):
        track(t, q, model=model, sim_dt_s=-1.0)
    assert tracking.TrackingResult is not None


def test_torque_use_reports_peak_ratio_and_saturated_steps():
    from percussion_gym.sim.tracking import torque_use

    limits = np.array([10.0, 10.0, 5.0, 2.0, 2.0, np.inf])
    torque = np.zeros((4, 6))
    torque[1, 0] = -8.0  # 0.8 of the limit, not saturated
    torque[2, 2] = 5.0  # at the limit
    torque[3, 5] = 1e3  # unlimited joint: never a ratio
    ratio, saturated = torque_use(torque, limits)
    np.testing.assert_allclose(ratio, [0.8, 0.0, 1.0, 0.0, 0.0, 0.0])
    assert saturated == 0.25
