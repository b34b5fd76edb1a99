"""Placement of the performer's frame and the caxixi's mounting, chosen by what the limit
stage would cut (reproduction.placement, env v7)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from percussion_gym.demo.synthetic import perform
from percussion_gym.errors import PercussionGymError
from percussion_gym.reproduction.placement import (
    DEFAULT_MOUNTING,
    OPTIMISED_MOUNTING,
    Mounting,
    limit_cost,
    mounting_named,
    optimise_placement,
    place,
)
from percussion_gym.robot import ur3
from percussion_gym.robot.joint_path import solve_trajectory
from percussion_gym.robot.kinematics import fk
from percussion_gym.robot.retarget import Placement, default_tool, flange_targets, invert

ACCEL = 1.5 * np.asarray(ur3.PLAYING_ACCEL_LIMIT_RAD_S2)
TILT = perform("tilt", 0, duration_s=4.0).truth  # the performer's true motion: fast turns


def test_the_default_mounting_is_the_old_tool():
    np.testing.assert_allclose(DEFAULT_MOUNTING.tool, default_tool(), atol=1e-15)
    assert mounting_named(default_tool())["name"] == "default"
    assert mounting_named(OPTIMISED_MOUNTING.tool)["name"] == "optimised"


def test_a_mounting_grips_the_handle_where_it_says():
    mounting = Mounting(tuple(Rotation.from_euler("xyz", [30, -50, 120], degrees=True).as_rotvec()), (0.01, -0.02, 0.03))
    tool = mounting.tool
    handle_in_flange = tool[:3, :3] @ np.array([0.0, 0.0, 0.12]) + tool[:3, 3]  # the instrument's handle point
    np.testing.assert_allclose(handle_in_flange, [0.01, -0.02, 0.03], atol=1e-15)
    described = mounting.as_dict()
    tcp = np.asarray(described["urscript_tcp"])
    np.testing.assert_allclose(Rotation.from_rotvec(tcp[3:]).as_matrix(), tool[:3, :3], atol=1e-12)
    np.testing.assert_allclose(tcp[:3], tool[:3, 3])
    back = mounting_named(tool)
    np.testing.assert_allclose(back["handle_grip_in_flange_m"], mounting.grip_m, atol=1e-12)
    assert back["name"] == "custom"


def test_bad_mountings_and_names_are_clear_errors():
    with pytest.raises(PercussionGymError, match="grip_m"):
        Mounting(grip_m=(0.0, np.nan, 0.0))
    with pytest.raises(PercussionGymError, match="placement must be one of"):
        place("nearest", TILT.t, TILT.position, TILT.rotation, ACCEL)


def test_the_cost_counts_what_the_limit_stage_would_cut():
    slow = perform("tilt", 0, duration_s=4.0).truth
    t, position, rotation = slow.t, slow.position, slow.rotation
    fast_t = t / 2.0  # the same motion twice as fast: four times the accelerations
    base = limit_cost(t, position, rotation, Placement(), ACCEL)
    faster = limit_cost(fast_t, position, rotation, Placement(), ACCEL)
    assert faster.total > base.total
    np.testing.assert_allclose(faster.peak_speed_ratio, 2 * base.peak_speed_ratio, rtol=1e-9)
    np.testing.assert_allclose(faster.peak_accel_ratio, 4 * base.peak_accel_ratio, rtol=1e-9)
    far = Placement(shoulder_in_base_m=(2.0, 0.0, 0.35))  # out of reach
    assert limit_cost(t, position, rotation, far, ACCEL).total >= 100.0


def test_the_optimised_placement_and_mounting_cut_less_and_keep_the_motion():
    t, position, rotation = TILT.t, TILT.position, TILT.rotation
    before = limit_cost(t, position, rotation, Placement(), ACCEL)
    placement, report = optimise_placement(t, position, rotation, ACCEL)
    after = limit_cost(t, position, rotation, placement, ACCEL)
    assert after.total < 0.5 * before.total and after.peak_accel_ratio.max() < before.peak_accel_ratio.max()
    assert report["optimised"]["cost"] == pytest.approx(after.total)
    # the instrument moves as the performer moved it, up to a shift and a turn about the vertical
    q = solve_trajectory(flange_targets(position, rotation, placement)).q
    instrument = invert(placement.base_from_shoulder) @ fk(q) @ placement.tool
    np.testing.assert_allclose(instrument[:, :3, 3], position, atol=1e-6)
    gravity_in_instrument = np.einsum("nji,j->ni", instrument[:, :3, :3], [0.0, 0.0, -1.0])
    np.testing.assert_allclose(gravity_in_instrument, rotation.inv().apply([0.0, 0.0, -1.0]), atol=1e-6)
    assert placement.base_from_shoulder[2, 2] == pytest.approx(1.0)  # only a turn about the vertical


def test_the_placement_search_is_deterministic():
    t, position, rotation = TILT.t[::2], TILT.position[::2], TILT.rotation[::2]
    first, _ = optimise_placement(t, position, rotation, ACCEL, evaluations=60)
    again, _ = optimise_placement(t, position, rotation, ACCEL, evaluations=60)
    assert first.shoulder_in_base_m == again.shoulder_in_base_m and first.yaw_rad == again.yaw_rad
