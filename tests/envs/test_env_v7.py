"""Env v7 (and v8 and v9, which keep it): the optimised placement and mounting, windows joined
within the limits, the per-window action basis; v8's torque feedforward. Played on v9, the
newest with the ideal controller (v10's commands: tests/envs/test_env_controller.py)."""

from __future__ import annotations

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")
pytest.importorskip("mujoco")

from percussion_gym.demo.synthetic import perform  # noqa: E402
from percussion_gym.envs import FULL_ID, WINDOW_ID, versioned_id  # noqa: E402
from percussion_gym.envs.versions import LATEST, VERSIONS  # noqa: E402
from percussion_gym.envs.caxixi_refine import CaxixiRefineEnv  # noqa: E402
from percussion_gym.reproduction.placement import OPTIMISED_MOUNTING  # noqa: E402
from percussion_gym.robot import limits, ur3  # noqa: E402

TILT = perform("tilt", 0, duration_s=3.0).measured  # 3 windows of 1 s, with a fast turn
QUICK = {"n_reference_states": 2, "n_target_renders": 2}


def _program_ratios(env):
    program = env.unwrapped.played_program()
    a_max = env.unwrapped.config.accel_limit_scale * np.asarray(ur3.PLAYING_ACCEL_LIMIT_RAD_S2)
    padded = np.vstack([program.q_start_rad, program.q_rad])  # from rest at the start
    return limits.limit_ratios(program.t_s, program.q_rad, ur3.MAX_JOINT_SPEED_RAD_S, a_max), padded, a_max, program


def _episode(env, actions):
    env.reset(seed=0)
    for a in actions:
        _, _, terminated, truncated, info = env.step(a)
        if terminated or truncated:
            return info
    raise AssertionError("the episode did not end")


@pytest.fixture(scope="module")
def v7():
    return gym.make(versioned_id("CaxixiRefine", 9), demo=TILT, **QUICK)


def test_the_newest_ids_are_the_latest_and_the_older_name_their_settings():
    assert WINDOW_ID.endswith(f"-v{LATEST}") and FULL_ID.endswith(f"-v{LATEST}") and LATEST == 11
    assert gym.spec(versioned_id("CaxixiRefine", 7)).kwargs == {"mode": "window", "tracking": "pd", "calibration_model": "plain",
                                                                 "controller": "ideal", "inversion_scale": None,
                                                                 "observe_controller": False}
    spec = gym.spec(versioned_id("CaxixiRefine", 6))
    assert spec.kwargs["placement"] == "default" and spec.kwargs["join"] == "hermite"
    assert spec.kwargs["action_basis"] is None and spec.kwargs["dofs"] == "position"


def test_every_program_v7_plays_meets_the_limits_joins_included(v7):
    rng = np.random.default_rng(3)
    actions = [rng.uniform(-1, 1, v7.action_space.shape).astype(np.float32) for _ in range(3)]
    for episode in ([np.zeros(v7.action_space.shape, np.float32)] * 3, actions):
        info = _episode(v7, episode)
        assert not info["sim_unstable"]
        (v_ratio, a_ratio), padded, a_max, program = _program_ratios(v7)
        assert v_ratio <= 1 + 1e-9 and a_ratio <= 1 + 1e-9
        dt = program.t_s[1] - program.t_s[0]
        # from rest at the start, and every step including each window's first
        assert np.all(np.abs(np.diff(padded, axis=0)) <= ur3.MAX_JOINT_SPEED_RAD_S * dt * (1 + 1e-9))
        assert np.all(np.abs(np.diff(np.vstack([program.q_start_rad, padded]), 2, axis=0)) <= a_max * dt * dt * (1 + 1e-9))


def test_the_context_is_placed_and_the_caxixi_mounted_by_the_optimised_adapter(v7):
    context = v7.unwrapped.context
    assert context.placement_report["placement"] == "optimised"
    np.testing.assert_allclose(context.placement.tool, OPTIMISED_MOUNTING.tool)
    report = context.placement_report
    assert report["optimised"]["cost"] <= report["default_shoulder"]["cost"]
    # the sim's caxixi hangs from the flange by the same transform
    import mujoco

    model = v7.unwrapped.model
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    flange = data.body("tool")
    basket = next(i for i in range(model.nbody) if model.body(i).name.startswith("caxixi"))
    flange_r = flange.xmat.reshape(3, 3)
    in_flange = flange_r.T @ (data.xpos[basket] - flange.xpos)
    np.testing.assert_allclose(in_flange, OPTIMISED_MOUNTING.tool[:3, 3], atol=1e-9)


def test_the_action_weighs_smooth_bumps_per_window_in_both_modes():
    window = CaxixiRefineEnv(demo=TILT, config=VERSIONS[9], **QUICK)
    assert window.action_space.shape == (10 * 6,)
    full = CaxixiRefineEnv(demo=TILT, mode="full", config=VERSIONS[9], **QUICK)
    n = full.context.n_windows
    assert full.action_space.shape == (n * 10 * 6,)
    basis = full._basis
    rows = full.context.window_inducing
    for i in range(n):  # a window's coefficients move only that window's inducing values
        block = basis[:, i * 10 : (i + 1) * 10]
        outside = np.setdiff1d(np.arange(basis.shape[0]), rows[i])
        assert np.all(block[outside] == 0) and np.allclose(block[rows[i]].sum(axis=1), 1.0)
    full.close()
    window.close()


def test_the_robot_is_seated_so_that_the_world_is_the_performers_frame(v7):
    """The caxixi moves through the simulated world as the target's free caxixi does (a
    turn of the world about the vertical changes MuJoCo's friction cones, so the sound)."""
    import mujoco
    from scipy.spatial.transform import Rotation

    raw = v7.unwrapped
    raw.reset(seed=0)
    model, data = raw.model, mujoco.MjData(raw.model)
    joints = raw._performance.sim._qadr
    data.qpos[joints] = raw._performance.q_start
    mujoco.mj_forward(model, data)
    basket = model.body("caxixi_basket").id
    position, rotation = raw.context.gp.predict(raw.context.demo.t[:1])
    np.testing.assert_allclose(data.xpos[basket], position[0], atol=1e-6)
    world = Rotation.from_matrix(data.xmat[basket].reshape(3, 3))
    assert (world * rotation[0].inv()).magnitude() < 1e-6
    # the default placement (v6) leaves the base where it was compiled
    v6 = CaxixiRefineEnv(demo=TILT, placement="default", join="hermite", **QUICK)
    v6.reset(seed=0)
    np.testing.assert_array_equal(v6.model.body("base").pos if hasattr(v6.model.body("base"), "pos") else
                                  v6.model.body_pos[v6.model.body("base").id], [0.0, 0.0, 0.0])
    v6.close()


def test_v8_feeds_the_torque_forward_and_v7_does_not(v7):
    from percussion_gym.sim.feedforward import feedforward_actuator_ids

    assert v7.unwrapped.config.tracking == "feedforward" and feedforward_actuator_ids(v7.unwrapped.model) is not None
    older = CaxixiRefineEnv(demo=TILT, tracking="pd", **QUICK)
    assert feedforward_actuator_ids(older.model) is None
    with pytest.raises(ValueError, match="tracking must be one of"):
        CaxixiRefineEnv(demo=TILT, tracking="computed-torque", **QUICK)
