"""Caxixi scenes (robot on the flange, free target) and the window runner."""

from __future__ import annotations

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from percussion_gym.sim.events import BOTTOM, SEED, TOP, WALL
from percussion_gym.sim.runner import ShakerSim, outside_basket
from percussion_gym.sim.scene import (
    DEFAULT_N_SEEDS,
    initial_seed_state,
    robot_scene,
    scene_info,
    seed_collisions_enabled,
    set_seed_collisions,
    target_scene,
)

HOME_Q = np.array([np.pi, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0])


@pytest.fixture(scope="module")
def target_model():
    return target_scene()


@pytest.fixture(scope="module")
def robot_model():
    return robot_scene()


def shake_poses(t: np.ndarray, amplitude_m: float = 0.03, freq_hz: float = 4.0, tilt_rad: float = 0.0) -> np.ndarray:
    """[x y z qw qx qy qz]: ±amplitude along x at freq, a third of it along z, optional tilt about y."""
    poses = np.zeros((t.size, 7))
    phase = 2 * np.pi * freq_hz * t
    poses[:, 0] = amplitude_m * np.sin(phase)
    poses[:, 2] = amplitude_m / 3 * np.sin(phase)
    half = 0.5 * tilt_rad * np.sin(phase)
    poses[:, 3] = np.cos(half)
    poses[:, 5] = np.sin(half)
    return poses


def wrist_shake(t: np.ndarray) -> np.ndarray:
    q = np.tile(HOME_Q, (t.size, 1))
    q[:, 0] += 0.1 * np.sin(2 * np.pi * 4 * t)
    q[:, 3] += 0.3 * np.sin(2 * np.pi * 4 * t)
    return q


def test_scenes_compile_with_seeds_basket_and_bits(target_model, robot_model):
    for model, kind in ((target_model, "target"), (robot_model, "robot")):
        info = scene_info(model)
        assert info.kind == kind
        assert info.n_seeds == DEFAULT_N_SEEDS
        assert not info.seed_free  # default: slide joints
        assert model.opt.timestep == pytest.approx(0.0005)
        assert model.body_gravcomp[info.basket_body] == 1.0
        surfaces = info.geom_surface
        assert np.sum(surfaces == WALL) >= 16 and np.sum(surfaces == BOTTOM) == 1 and np.sum(surfaces == TOP) == 1
        assert np.all(surfaces[info.seed_geom] == SEED)
        # seeds hit the basket, never each other (default) nor the robot
        assert not seed_collisions_enabled(model)
        seed_ct, seed_ca = model.geom_contype[info.seed_geom[0]], model.geom_conaffinity[info.seed_geom[0]]
        for g in range(model.ngeom):
            if surfaces[g] in (WALL, BOTTOM, TOP):
                assert (model.geom_contype[g] & seed_ca) or (seed_ct & model.geom_conaffinity[g])
            elif surfaces[g] < 0:
                assert not (model.geom_contype[g] & seed_ca) and not (seed_ct & model.geom_conaffinity[g])
        # realistic seeds: 2-3 mm radius, 0.05-0.2 g
        assert 0.002 <= info.seed_radius_m <= 0.003
        assert 5e-5 <= model.body_mass[info.seed_body[0]] <= 2e-4
    # the caxixi hangs 0.12 m below the flange in the robot scene, axis pointing back up at it
    info = scene_info(robot_model)
    data = mujoco.MjData(robot_model)
    data.qpos[:6] = HOME_Q
    mujoco.mj_kinematics(robot_model, data)
    flange = mujoco.mj_name2id(robot_model, mujoco.mjtObj.mjOBJ_SITE, "flange")
    offset = data.site_xpos[flange] - data.site_xpos[info.basket_site]
    np.testing.assert_allclose(offset, 0.12 * data.site_xmat[info.basket_site].reshape(3, 3)[:, 2], atol=1e-9)


def test_seed_collision_toggle():
    model = target_scene(n_seeds=2)
    sim = ShakerSim(model)
    sim.reset(np.random.default_rng(0), settle_s=0.0)
    sim.place_seeds([[0.0, 0.0, 0.02], [0.0, 0.0, 0.0245]])  # overlapping by 0.5 mm, clear of the basket
    data = sim.data
    mujoco.mj_setState(model, data, sim.state(), mujoco.mjtState.mjSTATE_FULLPHYSICS)
    mujoco.mj_forward(model, data)
    assert data.ncon == 0
    set_seed_collisions(model, True)
    assert seed_collisions_enabled(model)
    mujoco.mj_forward(model, data)
    assert data.ncon == 1
    set_seed_collisions(model, False)
    mujoco.mj_forward(model, data)
    assert data.ncon == 0
    assert seed_collisions_enabled(target_scene(n_seeds=2, seed_collisions=True))


def test_initial_seeds_inside_and_deterministic(target_model):
    info = scene_info(target_model)
    a = initial_seed_state(target_model, np.random.default_rng(7))
    b = initial_seed_state(target_model, np.random.default_rng(7))
    c = initial_seed_state(target_model, np.random.default_rng(8))
    assert np.array_equal(a.state, b.state) and np.array_equal(a.warmstart, b.warmstart)
    assert not np.array_equal(a.state, c.state)
    assert a.state[0] == 0.0
    pos = np.stack([a.state[1 + info.seed_qpos[i] : 1 + info.seed_qpos[i] + 3] for i in range(info.n_seeds)])
    # dropped from at most half the basket height and settling: low, inside the wall
    assert np.all(pos[:, 2] > info.floor_z_m + info.seed_radius_m - 1e-3)
    assert np.all(pos[:, 2] < 0.5 * info.ceiling_z_m)
    assert np.all(np.hypot(pos[:, 0], pos[:, 1]) < info.inner_radius_bottom_m)


@pytest.mark.parametrize("seed_joint", ["slide", "free"])
def test_vigorous_shaking_keeps_seeds_inside(seed_joint, target_model):
    sim = ShakerSim(target_model if seed_joint == "slide" else target_scene(seed_joint="free"))
    sim.reset(np.random.default_rng(1))
    t = np.arange(0, 2001) / 1000.0
    poses = shake_poses(t, amplitude_m=0.03, freq_hz=4.0, tilt_rad=0.6)
    rec = sim.run_window(t, poses=poses)
    assert not rec.unstable and not rec.nonfinite and rec.warnings == ()
    assert rec.n_outside_samples == 0 and rec.n_escaped_seeds == 0
    assert rec.seed_pos_m.shape == (4000, DEFAULT_N_SEEDS, 3)
    # the seeds really fly (4 Hz, 3 cm: peak 1.9 g) and the basket follows the reference
    assert np.max(np.abs(rec.seed_vel_m_s)) > 0.5
    reference = shake_poses(rec.t_s, 0.03, 4.0, 0.6)[:, :3]
    assert np.max(np.linalg.norm(rec.basket_pos_m - reference, axis=1)) < 2e-3
    steady = rec.t_s > 0.5  # after the start-up transient (the reference starts at full speed)
    assert np.max(np.abs(rec.basket_linvel_m_s[steady, 0])) == pytest.approx(0.03 * 2 * np.pi * 4, rel=0.05)


@pytest.mark.parametrize("seed_joint", ["slide", "free"])
def test_drop_restitution_on_the_bottom(seed_joint):
    model = target_scene(n_seeds=1, seed_joint=seed_joint)
    info = scene_info(model)
    sim = ShakerSim(model)
    sim.reset(np.random.default_rng(0), settle_s=0.0)
    sim.place_seeds([[0.0, 0.0, info.floor_z_m + info.seed_radius_m + 0.05]])
    t = np.array([0.0, 0.3])
    rec = sim.run_window(t, poses=np.tile([0, 0, 0, 1.0, 0, 0, 0], (2, 1)))
    vz = rec.seed_vel_m_s[:, 0, 2]
    first = int(np.argmin(vz))  # just before the first impact
    v_in = -vz[first]
    assert v_in == pytest.approx(np.sqrt(2 * 9.81 * 0.05), rel=0.02)
    v_out = np.max(vz[first : first + 40])
    restitution = v_out / v_in
    assert 0.3 <= restitution <= 0.7, restitution
    assert 0.4 <= restitution <= 0.6  # the tuning target


def test_same_seed_same_arrays(target_model):
    t = np.arange(0, 501) / 1000.0
    poses = shake_poses(t)
    records = []
    for _ in range(2):
        sim = ShakerSim(target_model)
        sim.reset(np.random.default_rng(3))
        records.append(sim.run_window(t, poses=poses))
    for name in ("seed_pos_m", "seed_vel_m_s", "basket_pos_m", "basket_quat_wxyz", "basket_linvel_m_s", "basket_angvel_rad_s"):
        assert np.array_equal(getattr(records[0], name), getattr(records[1], name)), name


@pytest.mark.parametrize("kind", ["target", "robot"])
def test_windows_continue_the_state(kind, target_model, robot_model):
    model = target_model if kind == "target" else robot_model
    t = np.arange(0, 1001) / 1000.0
    ref = {"poses": shake_poses(t)} if kind == "target" else {"q_ref": wrist_shake(t)}

    def window(sim, sl):
        return sim.run_window(t[sl], **{k: v[sl] for k, v in ref.items()})

    whole = ShakerSim(model)
    whole.reset(np.random.default_rng(5))
    one = window(whole, slice(None))
    split = ShakerSim(model)
    split.reset(np.random.default_rng(5))
    first, second = window(split, slice(0, 501)), window(split, slice(500, None))
    assert first.n_steps + second.n_steps == one.n_steps == 2000
    assert np.array_equal(np.concatenate([first.t_s, second.t_s]), one.t_s)
    for name in ("seed_pos_m", "seed_vel_m_s", "basket_pos_m", "basket_quat_wxyz", "basket_linvel_m_s"):
        joined = np.concatenate([getattr(first, name), getattr(second, name)])
        np.testing.assert_allclose(joined, getattr(one, name), rtol=0, atol=1e-12, err_msg=name)
    np.testing.assert_allclose(split.state(), whole.state(), rtol=0, atol=1e-12)


@pytest.mark.parametrize("seed_joint", ["slide", "free"])
def test_robot_scene_window_keeps_seeds_inside(seed_joint, robot_model):
    sim = ShakerSim(robot_model if seed_joint == "slide" else robot_scene(seed_joint="free"))
    sim.reset(np.random.default_rng(2), start_q=HOME_Q)
    t = np.arange(0, 1001) / 1000.0
    rec = sim.run_window(t, q_ref=wrist_shake(t))
    assert not rec.unstable and rec.n_outside_samples == 0
    assert np.max(np.abs(rec.seed_vel_m_s)) > 0.3
    assert np.max(np.linalg.norm(rec.basket_linvel_m_s, axis=1)) > 0.5
    inside = ~outside_basket(sim.info, rec.seed_pos_m, rec.basket_pos_m, rec.basket_quat_wxyz, 0.0)
    assert inside.all()
    # a reference that starts after the current time is refused
    from percussion_gym.errors import TrajectoryError

    with pytest.raises(TrajectoryError):
        sim.run_window(t + 5.0, q_ref=wrist_shake(t))


def test_escape_is_flagged_not_raised():
    model = target_scene(n_seeds=2)
    sim = ShakerSim(model)
    sim.reset(np.random.default_rng(0), settle_s=0.0)
    sim.place_seeds([[0.0, 0.0, 0.03], [0.5, 0.0, 0.03]])  # the second starts outside
    rec = sim.run_window(np.array([0.0, 0.05]), poses=np.tile([0, 0, 0, 1.0, 0, 0, 0], (2, 1)))
    assert rec.n_escaped_seeds == 1 and rec.n_outside_samples == rec.n_steps
    assert not rec.ok


@pytest.mark.parametrize("seed_collisions", [False, True])
def test_realtime_factor(seed_collisions, capsys):
    results = {}
    for kind in ("robot", "target"):
        model = (robot_scene if kind == "robot" else target_scene)(seed_collisions=seed_collisions)
        sim = ShakerSim(model)
        sim.reset(np.random.default_rng(4))
        t = np.arange(0, 1001) / 1000.0
        rec = sim.run_window(t, q_ref=wrist_shake(t)) if kind == "robot" else sim.run_window(t, poses=shake_poses(t))
        assert not rec.unstable
        results[kind] = rec.realtime_factor
    with capsys.disabled():
        print(
            f"\n[caxixi] {DEFAULT_N_SEEDS} seeds, seed-seed {'on' if seed_collisions else 'off'}: "
            f"robot {results['robot']:.1f}x, target {results['target']:.1f}x real time"
        )
    assert results["robot"] > 1.0  # the goal is >= 10x (measured ~14x here); loose against slow CI machines
