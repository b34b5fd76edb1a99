"""UR3 closed-form kinematics: FK against hand-computed poses, IK round trips on every
branch (generic, near the wrist and elbow singularities, near ±π), branch order and
distinctness, unreachable poses, trajectory IK (unwrapping, singularity crossing,
unreachable segments, joint ranges) and input errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from percussion_gym.errors import PercussionGymError, UnreachablePoseError
from percussion_gym.robot import ur3
from percussion_gym.robot.joint_path import solve_trajectory
from percussion_gym.robot.kinematics import (
    BRANCH_NAMES,
    KinematicsError,
    conditioning,
    fk,
    fk_frames,
    ik_all,
    jacobian,
    manipulability,
    reach_margin,
    wrap_angle,
)

D1, D4, D5, D6 = 0.1519, 0.11235, 0.08535, 0.0819
A2, A3 = -0.24365, -0.21325
POS_TOL_M = 1e-9
ROT_TOL_RAD = 1e-9


def rotation_angle(Ra, Rb):
    """Geodesic angle between rotation matrices (accurate near 0)."""
    chord = np.linalg.norm(Ra - Rb, axis=(-2, -1)) / (2 * math.sqrt(2))
    return 2 * np.arcsin(np.minimum(chord, 1.0))


def round_trip_errors(T, q, valid):
    """Position and rotation error of FK(q) against T for every valid branch."""
    Tf = fk(np.where(valid[..., None], q, 0.0))
    pos = np.linalg.norm(Tf[..., :3, 3] - T[:, None, :3, 3], axis=-1)
    rot = rotation_angle(Tf[..., :3, :3], T[:, None, :3, :3])
    return np.where(valid, pos, 0.0), np.where(valid, rot, 0.0)


def random_joints(rng, n):
    """Uniform joints plus the hard cases: wrist singularity (q5 ≈ 1e-7 and exactly
    0/π), elbow singularity (q3 ≈ 0 stretched, exactly 0), joints near ±π."""
    q = rng.uniform(-math.pi, math.pi, (n, 6))
    k = n // 8
    q[:k, 4] = rng.choice([-1.0, 1.0], k) * 10.0 ** rng.uniform(-8, -6.5, k)  # around 1e-7
    q[k : 2 * k, 4] = rng.choice([0.0, math.pi, -math.pi], k)
    q[2 * k : 3 * k, 2] = rng.choice([-1.0, 1.0], k) * 10.0 ** rng.uniform(-9, -5, k)
    q[3 * k : 4 * k, 2] = 0.0
    near_pi = rng.choice([-1.0, 1.0], (k, 6)) * (math.pi - 10.0 ** rng.uniform(-12, -6, (k, 6)))
    q[4 * k : 5 * k, [0, 1, 3, 5]] = near_pi[:, [0, 1, 3, 5]]  # q3, q5 near π are the singular cases above
    q[5 * k : 6 * k] = near_pi  # all six: folded elbow and wrist singular at once
    return q


def smooth_path(t, rng, amplitude, offset):
    """Sum of three random-phase sinusoids per joint around ``offset``."""
    q = np.tile(np.asarray(offset, dtype=float), (t.size, 1))
    for j in range(6):
        for f in (0.05, 0.13, 0.31):
            q[:, j] += amplitude[j] * np.sin(2 * np.pi * f * t + rng.uniform(0, 2 * np.pi))
    return q


# ---------------------------------------------------------------------------- constants


def test_ur3_constants():
    assert ur3.JOINT_NAMES == ("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3")
    np.testing.assert_array_equal(ur3.DH_D_M, [D1, 0, 0, D4, D5, D6])
    np.testing.assert_array_equal(ur3.DH_A_M, [0, A2, A3, 0, 0, 0])
    np.testing.assert_allclose(ur3.DH_ALPHA_RAD, [math.pi / 2, 0, 0, math.pi / 2, -math.pi / 2, 0])
    np.testing.assert_allclose(ur3.MAX_JOINT_SPEED_RAD_S, [math.pi] * 3 + [2 * math.pi] * 3)
    np.testing.assert_allclose(ur3.JOINT_RANGES_RAD, [[-2 * math.pi, 2 * math.pi]] * 6)
    np.testing.assert_allclose(ur3.DEFAULT_MAX_JOINT_ACCEL_RAD_S2, 5.0)
    with pytest.raises(ValueError):
        ur3.DH_D_M[0] = 1.0  # read-only


# --------------------------------------------------------------------------------- FK


def test_fk_at_zero_matches_hand_computation():
    # q = 0: x1 = x0, z1 = −y0; the arm lies along x0 (a2 + a3), d4 and d6 go along −y0,
    # d5 along −z0; flange axes x6 = x0, y6 = z0, z6 = −y0.
    T = fk(np.zeros(6))
    np.testing.assert_allclose(T[:3, 3], [A2 + A3, -(D4 + D6), D1 - D5], atol=1e-15)
    np.testing.assert_allclose(T[:3, 3], [-0.4569, -0.19425, 0.06655], atol=1e-15)
    np.testing.assert_allclose(T[:3, :3], [[1, 0, 0], [0, 0, -1], [0, 1, 0]], atol=1e-15)
    np.testing.assert_array_equal(T[3], [0, 0, 0, 1])


def test_fk_textbook_configurations():
    # arm straight up: q2 = −π/2 turns the links onto +z, q4 = −π/2 brings wrist 2's axis vertical
    T = fk([0, -math.pi / 2, 0, -math.pi / 2, 0, 0])
    np.testing.assert_allclose(T[:3, 3], [0, -(D4 + D6), D1 - A2 - A3 + D5], atol=1e-15)
    assert T[2, 3] == pytest.approx(0.69415, abs=1e-15)
    np.testing.assert_allclose(T[:3, :3], [[-1, 0, 0], [0, 0, -1], [0, -1, 0]], atol=1e-15)
    # base turned by π/2: the q = 0 pose rotated about z
    T = fk([math.pi / 2, 0, 0, 0, 0, 0])
    np.testing.assert_allclose(T[:3, 3], [D4 + D6, A2 + A3, D1 - D5], atol=1e-15)
    # elbow at π/2: the forearm turns onto −z (a3 < 0) at the end of the upper arm, and
    # wrist 2's axis points along +x, so d5 goes along +x
    T = fk([0, 0, math.pi / 2, 0, 0, 0])
    np.testing.assert_allclose(T[:3, 3], [A2 + D5, -(D4 + D6), D1 + A3], atol=1e-15)


def test_fk_vectorised_shapes_and_frames():
    rng = np.random.default_rng(0)
    q = rng.uniform(-3, 3, (3, 4, 6))
    T = fk(q)
    assert T.shape == (3, 4, 4, 4)
    np.testing.assert_allclose(T[1, 2], fk(q[1, 2]), atol=1e-15)
    frames = fk_frames(q[0])
    assert frames.shape == (4, 7, 4, 4)
    np.testing.assert_allclose(frames[:, 0], np.broadcast_to(np.eye(4), (4, 4, 4)))
    np.testing.assert_allclose(frames[:, 6], T[0], atol=1e-15)
    # frame 5's origin is the wrist centre p6 − d6 z6
    np.testing.assert_allclose(frames[:, 5, :3, 3], T[0, :, :3, 3] - D6 * T[0, :, :3, 2], atol=1e-15)


def test_fk_matches_peer_library_if_installed():
    peer = pytest.importorskip("ur_analytic_ik")
    rng = np.random.default_rng(1)
    for q in rng.uniform(-math.pi, math.pi, (20, 6)):
        np.testing.assert_allclose(fk(q), peer.ur3.forward_kinematics(*q), atol=1e-12)


def test_jacobian_matches_finite_differences_and_closed_form_determinant():
    rng = np.random.default_rng(2)
    q = rng.uniform(-3, 3, (5, 6))
    J = jacobian(q)
    h = 1e-6
    for j in range(6):
        dq = np.zeros(6)
        dq[j] = h
        Tp, Tm = fk(q + dq), fk(q - dq)
        v = (Tp[:, :3, 3] - Tm[:, :3, 3]) / (2 * h)
        dR = (Tp[:, :3, :3] - Tm[:, :3, :3]) / (2 * h) @ np.swapaxes(fk(q)[:, :3, :3], 1, 2)
        w = np.stack([dR[:, 2, 1], dR[:, 0, 2], dR[:, 1, 0]], axis=1)
        np.testing.assert_allclose(J[:, :3, j], v, atol=1e-8)
        np.testing.assert_allclose(J[:, 3:, j], w, atol=1e-8)
    q2, q3, q4, q5 = q[:, 1], q[:, 2], q[:, 3], q[:, 4]
    closed = np.abs(A2 * A3 * np.sin(q3) * np.sin(q5) * (A2 * np.cos(q2) + A3 * np.cos(q2 + q3) + D5 * np.sin(q2 + q3 + q4)))
    np.testing.assert_allclose(manipulability(q), closed, rtol=1e-9, atol=1e-15)


# --------------------------------------------------------------------------------- IK


def test_ik_round_trip_every_branch_including_singular_and_near_pi():
    rng = np.random.default_rng(3)
    q = random_joints(rng, 4000)
    T = fk(q)
    sol, valid, singular = ik_all(T)
    assert sol.shape == (4000, 8, 6) and valid.shape == singular.shape == (4000, 8)
    assert valid.any(axis=1).all(), "a pose made by FK must be reachable"
    assert np.isfinite(sol[valid]).all() and np.isnan(sol[~valid]).all()
    assert (sol[valid] > -math.pi).all() and (sol[valid] <= math.pi).all()
    pos, rot = round_trip_errors(T, sol, valid)
    assert pos.max() <= POS_TOL_M
    assert rot.max() <= ROT_TOL_RAD
    # the wrist-singular cases are flagged (q5 ≈ 1e-7 and exactly 0 / π)
    k = 4000 // 8
    assert singular[:k].any(axis=1).all() and singular[k : 2 * k].any(axis=1).all()


def test_ik_round_trip_on_arbitrary_poses_in_and_out_of_reach():
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(13)
    n = 3000
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = Rotation.random(n, random_state=rng).as_matrix()
    T[:, :3, 3] = rng.uniform(-0.65, 0.65, (n, 3))
    sol, valid, _ = ik_all(T)
    assert 0.05 < valid.any(axis=1).mean() < 0.95  # both reachable and unreachable poses
    pos, rot = round_trip_errors(T, sol, valid)
    assert pos.max() <= POS_TOL_M and rot.max() <= ROT_TOL_RAD
    # a pose whose wrist centre is beyond the arm's reach is flagged in every branch
    p5 = T[:, :3, 3] - D6 * T[:, :3, 2]
    far = np.linalg.norm(p5 - [0, 0, D1], axis=1) > math.hypot(abs(A2) + abs(A3) + D5, D4) + 1e-6
    assert far.sum() > 100 and not valid[far].any()


def test_original_joints_are_among_the_branches():
    rng = np.random.default_rng(4)
    q = random_joints(rng, 4000)
    T = fk(q)
    sol, _, _ = ik_all(T)
    dist = np.nanmin(np.abs(wrap_angle(sol - q[:, None, :])).max(axis=-1), axis=1)
    k = 4000 // 8
    exact_singular = slice(k, 2 * k)  # q5 = 0 or π exactly: q6 is free, the original need not come back
    rest = np.ones(4000, dtype=bool)
    rest[exact_singular] = False
    near_singular = np.zeros(4000, dtype=bool)
    near_singular[: k] = True  # q5 ≈ 1e-7: q4, q6 carry ~1e-16 / sin q5
    near_singular[2 * k : 4 * k] = True  # q3 ≈ 0: acos near 1 resolves q3 to ~1e-8
    rest[5 * k : 6 * k] = False  # q5 = π − δ with δ down to 1e-12: q6 carries ~1e-16 / δ
    assert dist[rest & ~near_singular].max() < 1e-9
    # near a singularity the joints are ill-conditioned: rounding (~1e-16) is amplified by
    # 1/sin q5 or 1/sin q3, and by both where a random pose is near both (1e-6 seen)
    assert dist[rest & near_singular].max() < 1e-5


def test_eight_distinct_branches_for_generic_poses_in_documented_order():
    rng = np.random.default_rng(5)
    q = rng.uniform(-math.pi, math.pi, (3000, 6))
    T = fk(q)
    sol, valid, singular = ik_all(T)
    generic = valid.all(axis=1) & (np.abs(np.sin(q[:, 4])) > 0.05) & (np.abs(np.sin(q[:, 2])) > 0.05)
    assert generic.sum() > 200
    s = sol[generic]
    pair = np.abs(wrap_angle(s[:, :, None, :] - s[:, None, :, :])).max(axis=-1)
    off_diagonal = ~np.eye(8, dtype=bool)
    assert pair[:, off_diagonal].min() > 1e-6
    assert not singular[generic].any()
    # bits: k = 4·shoulder + 2·wrist + elbow
    assert len(BRANCH_NAMES) == 8 and BRANCH_NAMES[0] == "shoulder+ wrist+ elbow+"
    for k in range(8):
        shoulder, wrist, elbow = k >> 2, (k >> 1) & 1, k & 1
        assert (np.sin(s[:, k, 4]) >= 0).all() == (wrist == 0)
        assert (s[:, k, 2] >= 0).all() == (elbow == 0)
        assert BRANCH_NAMES[k] == f"shoulder{'+-'[shoulder]} wrist{'+-'[wrist]} elbow{'+-'[elbow]}"
    # shoulder bits: q1 = φ + asin(d4/r) and φ + π − asin(d4/r)
    p5 = T[generic, :3, 3] - D6 * T[generic, :3, 2]
    phi = np.arctan2(p5[:, 1], p5[:, 0])
    alpha = np.arcsin(D4 / np.hypot(p5[:, 0], p5[:, 1]))
    np.testing.assert_allclose(wrap_angle(s[:, 0, 0] - phi - alpha), 0, atol=1e-12)
    np.testing.assert_allclose(wrap_angle(s[:, 4, 0] - phi - math.pi + alpha), 0, atol=1e-12)


def test_wrist_singularity_returns_complete_solutions():
    rng = np.random.default_rng(6)
    q = rng.uniform(-2, 2, (200, 6))
    q[:, 4] = rng.choice([0.0, math.pi], 200)
    T = fk(q)
    sol, valid, singular = ik_all(T)
    sing_rows = singular.any(axis=1)
    assert sing_rows.all()
    assert np.isfinite(sol[valid]).all()
    pos, rot = round_trip_errors(T, sol, valid)
    assert pos.max() <= POS_TOL_M and rot.max() <= ROT_TOL_RAD
    # both wrist bits give the same solution at the exact singularity (of that shoulder branch)
    for shoulder in (0, 4):
        for elbow in (0, 1):
            a, b = sol[:, shoulder + elbow], sol[:, shoulder + 2 + elbow]
            both = singular[:, shoulder + elbow] & singular[:, shoulder + 2 + elbow]
            assert both.sum() >= 50
            assert np.abs(wrap_angle(a[both] - b[both])).max() < 1e-9


def test_single_pose_and_batched_shapes():
    q = np.array([0.3, -1.2, 1.5, -0.8, 1.3, 0.2])
    sol, valid, singular = ik_all(fk(q))
    assert sol.shape == (8, 6) and valid.shape == (8,) and singular.shape == (8,)
    sol2, _, _ = ik_all(fk(np.tile(q, (2, 3, 1))))
    assert sol2.shape == (2, 3, 8, 6)
    np.testing.assert_array_equal(sol2[1, 2], sol)


def test_unreachable_poses_flagged_in_every_branch():
    T = np.tile(np.eye(4), (4, 1, 1))
    T[0, :3, 3] = [2.0, 0.0, 0.0]  # far beyond the 0.5 m reach
    T[1, :3, 3] = [0.0, 0.0, 1.5]  # far above
    T[2, :3, 3] = [0.0, 0.0, 0.3]  # wrist centre on the base axis: r < d4, no shoulder solution
    T[3, :3, 3] = [0.3, -0.1, 0.2]  # reachable control
    sol, valid, _ = ik_all(T)
    assert not valid[:3].any()
    assert np.isnan(sol[:3]).all()
    assert valid[3].any()


def test_ik_matches_peer_library_if_installed():
    peer = pytest.importorskip("ur_analytic_ik")
    rng = np.random.default_rng(7)
    q = rng.uniform(-math.pi, math.pi, (100, 6))
    T = fk(q)
    sol, valid, _ = ik_all(T)
    for i in range(q.shape[0]):
        theirs = np.array(peer.ur3.inverse_kinematics(np.ascontiguousarray(T[i])))
        ours = sol[i, valid[i]]
        assert len(theirs) == len(ours)
        d = np.abs(wrap_angle(ours[:, None, :] - theirs[None, :, :])).max(axis=-1)
        assert d.min(axis=1).max() < 1e-6


# ------------------------------------------------------------------------------ errors


def test_input_errors_name_the_sample():
    T = np.tile(fk(np.zeros(6)), (5, 1, 1))
    T[3, 0, 3] = np.nan
    with pytest.raises(KinematicsError, match="sample 3"):
        ik_all(T)
    with pytest.raises(KinematicsError, match="sample 3"):
        solve_trajectory(T)
    with pytest.raises(KinematicsError, match=r"\(\.\.\., 4, 4\)"):
        ik_all(np.zeros((5, 3, 4)))
    bent = np.tile(np.eye(4), (3, 1, 1))
    bent[1, :3, :3] *= 1.1
    with pytest.raises(KinematicsError, match="sample 1 is not a rigid transform"):
        ik_all(bent)
    mirrored = np.tile(np.eye(4), (3, 1, 1))
    mirrored[2, 2, 2] = -1.0
    with pytest.raises(KinematicsError, match="sample 2"):
        ik_all(mirrored)
    q = np.zeros((4, 6))
    q[2, 1] = np.inf
    with pytest.raises(KinematicsError, match="sample 2"):
        fk(q)
    with pytest.raises(KinematicsError, match=r"\(\.\.\., 6\)"):
        fk(np.zeros(5))
    with pytest.raises(KinematicsError, match="N ≥ 1"):
        solve_trajectory(fk(np.zeros(6)))
    good = np.tile(fk(np.zeros(6)), (2, 1, 1))
    with pytest.raises(KinematicsError, match="q_start must have shape"):
        solve_trajectory(good, np.zeros(5))
    with pytest.raises(KinematicsError, match="outside its range"):
        solve_trajectory(good, [7.0, 0, 0, 0, 0, 0])
    with pytest.raises(KinematicsError, match="at least 2π"):
        solve_trajectory(good, joint_ranges=[[-3, 3]] * 6)
    err = KinematicsError("x")
    assert isinstance(err, PercussionGymError) and isinstance(err, ValueError)


# ------------------------------------------------------------------------- trajectory


def test_trajectory_recovers_a_smooth_path_that_needs_unwrapping():
    t = np.linspace(0.0, 20.0, 6001)
    rng = np.random.default_rng(8)
    q = smooth_path(t, rng, [0.3, 0.2, 0.2, 0.4, 0.2, 1.8], [0.3, -1.2, 1.5, -0.8, 1.3, 0.2])
    assert np.ptp(q[:, 5]) > 2 * math.pi  # wrist 3 winds more than a turn
    T = fk(q)
    # from the true start shifted by 2π on the shoulder lift: the solver must follow q_start
    shift = np.array([0, 2 * math.pi, 0, 0, 0, 0])
    res = solve_trajectory(T, q[0] + shift)
    assert res.all_reachable and res.branch_switches.size == 0 and res.range_wraps.size == 0
    np.testing.assert_allclose(res.q, q + shift, atol=1e-9)
    assert res.max_position_error_m <= POS_TOL_M and res.max_rotation_error_rad <= ROT_TOL_RAD
    # without q_start: a continuous path equal to one IK branch, mod 2π·k per joint
    res = solve_trajectory(T)
    assert res.all_reachable and res.max_position_error_m <= POS_TOL_M
    ranges = ur3.JOINT_RANGES_RAD
    assert (res.q >= ranges[:, 0]).all() and (res.q <= ranges[:, 1]).all()
    if res.branch_switches.size == 0:
        true_step = np.abs(np.diff(q, axis=0)).max()
        assert np.abs(np.diff(res.q, axis=0)).max() < 20 * true_step
    sol, _, _ = ik_all(T)
    np.testing.assert_allclose(wrap_angle(res.q - sol[np.arange(t.size), res.branch]), 0, atol=1e-9)
    # the original's branch from its own start: the same path up to 2π·k per joint
    res0 = solve_trajectory(T, q[0])
    offset = res0.q - q
    np.testing.assert_allclose(offset - offset[0], 0, atol=1e-9)
    np.testing.assert_allclose(wrap_angle(offset[0]), 0, atol=1e-9)


def test_trajectory_through_the_wrist_singularity_stays_continuous():
    t = np.linspace(0.0, 10.0, 3001)
    rng = np.random.default_rng(9)
    q = smooth_path(t, rng, [0.2, 0.1, 0.1, 0.3, 0.0, 0.5], [0.3, -1.2, 1.5, -0.8, 0.0, 0.2])
    q[:, 4] = 0.5 - t / 10.0  # crosses q5 = 0 at t = 5 s, exactly on sample 1500
    T = fk(q)
    res = solve_trajectory(T, q[0])
    assert res.all_reachable
    assert res.wrist_singular[1500] and res.wrist_singular.sum() <= 3
    true_step = np.abs(np.diff(q, axis=0)).max(axis=0)
    assert (res.max_joint_step_rad <= 3 * true_step + 1e-12).all()
    # the path is the original, except at the singular sample where q6 was held
    err = np.abs(res.q - q).max(axis=1)
    assert np.delete(err, np.flatnonzero(res.wrist_singular)).max() < 1e-9
    assert err.max() < 5 * true_step.max()
    assert res.max_position_error_m <= POS_TOL_M and res.max_rotation_error_rad <= ROT_TOL_RAD
    # the crossing changes the wrist bit of the branch label, continuously
    assert res.branch_switches.size >= 1
    assert ((res.branch[res.branch_switches] ^ res.branch[res.branch_switches - 1]) == 2).all()


def test_trajectory_staying_at_the_wrist_singularity_keeps_q6():
    t = np.linspace(0.0, 4.0, 1201)
    rng = np.random.default_rng(10)
    q = smooth_path(t, rng, [0.2, 0.1, 0.1, 0.3, 0.0, 0.1], [0.3, -1.2, 1.5, -0.8, 0.0, 0.2])
    T = fk(q)  # q5 ≡ 0: only q4 + q6 is determined by the pose
    res = solve_trajectory(T, q[0])
    assert res.all_reachable and res.wrist_singular.all() and res.q6_jumps.size == 0
    np.testing.assert_allclose(res.q[:, 5], q[0, 5], atol=1e-12)  # q6 held
    # at q5 = 0 the pose fixes q2 + q3 + q4 + q6 (the rotation about the aligned axes)
    total = res.q[:, 1:4].sum(axis=1) + res.q[:, 5]
    np.testing.assert_allclose(wrap_angle(total - q[:, 1:4].sum(axis=1) - q[:, 5]), 0, atol=1e-9)
    assert res.max_position_error_m <= POS_TOL_M and res.max_rotation_error_rad <= ROT_TOL_RAD
    assert res.max_joint_step_rad.max() < 5 * np.abs(np.diff(q, axis=0)).max()
    assert res.branch_switches.size == 0  # duplicate wrist labels do not flicker


def test_unreachable_segment_reported_as_time_range():
    t = np.linspace(0.0, 3.0, 901)
    rng = np.random.default_rng(11)
    q = smooth_path(t, rng, [0.2, 0.1, 0.1, 0.3, 0.2, 0.5], [0.3, -1.2, 1.5, -0.8, 1.3, 0.2])
    T = fk(q)
    gap = (t >= 1.0) & (t <= 1.5)
    T[gap, :3, 3] *= 3.0  # pushed out of reach
    res = solve_trajectory(T, q[0])
    np.testing.assert_array_equal(res.reachable, ~gap)
    assert np.isnan(res.q[gap]).all() and (res.branch[gap] == -1).all()
    assert res.unreachable_ranges(t) == [[pytest.approx(1.0), pytest.approx(1.5)]]
    np.testing.assert_allclose(res.q[~gap], q[~gap], atol=1e-9)  # the path resumes on the same branch
    assert np.isnan(res.position_error_m[gap]).all() and res.max_position_error_m <= POS_TOL_M
    with pytest.raises(UnreachablePoseError, match=r"first at sample 300.*\[1\.000, 1\.500\] s"):
        res.check_reachable(t)
    assert solve_trajectory(fk(q)).check_reachable(t).all_reachable
    with pytest.raises(KinematicsError, match="one time per pose"):
        res.unreachable_ranges(t[:-1])
    far = np.eye(4)
    far[0, 3] = 3.0
    nowhere = solve_trajectory(np.tile(far, (4, 1, 1)))
    assert not nowhere.reachable.any() and np.isnan(nowhere.q).all()
    assert nowhere.unreachable_ranges(np.arange(4.0)) == [[0.0, 3.0]]


def test_joint_ranges_respected_by_a_2pi_shift_or_a_reported_wrap():
    t = np.linspace(0.0, 10.0, 3001)
    q = np.tile([0.3, -1.2, 1.5, -0.8, 1.3, 0.0], (t.size, 1))
    q[:, 5] = 3.0 + 0.6 * t  # wrist 3 winds from 3 to 9 rad: starting at 3 it would leave 2π
    res = solve_trajectory(fk(q))
    assert res.range_wraps.size == 0
    np.testing.assert_allclose(res.q[:, 5], q[:, 5] - 2 * math.pi, atol=1e-9)  # one 2π shift
    assert res.q[:, 5].min() >= -2 * math.pi and res.q[:, 5].max() <= 2 * math.pi
    q[:, 5] = 1.4 * t  # 14 rad of winding cannot fit in 4π: 2π jumps, reported
    res = solve_trajectory(fk(q), q[0])
    assert res.range_wraps.shape[0] >= 1 and (res.range_wraps[:, 1] == 5).all()
    assert res.q[:, 5].min() >= -2 * math.pi and res.q[:, 5].max() <= 2 * math.pi
    np.testing.assert_allclose(wrap_angle(res.q[:, 5] - q[:, 5]), 0, atol=1e-9)
    assert res.max_position_error_m <= POS_TOL_M


def test_trajectory_on_6000_poses_is_continuous_and_exact():
    """A whole 20 s piece at 300 Hz (its speed: scripts/benchmarks/bench_robot.py)."""
    t = np.linspace(0.0, 20.0, 6000)
    rng = np.random.default_rng(12)
    T = fk(smooth_path(t, rng, [0.3, 0.2, 0.2, 0.4, 0.2, 1.8], [0.3, -1.2, 1.5, -0.8, 1.3, 0.2]))
    result = solve_trajectory(T)
    assert result.all_reachable and result.max_position_error_m < 1e-9
    assert result.max_joint_step_rad.max() < 0.05  # one branch, no jump


# ------------------------------------------------------------------------------ margins


def test_reach_margin_terms():
    q = np.array([[0.3, -1.2, math.pi / 2, -0.8, math.pi / 2, 0.2], [0.3, -1.2, 0.0, -0.8, 0.1, 0.2]])
    per = reach_margin(q, per_sample=True)
    assert set(per) == {"wrist", "elbow", "reach_m", "shoulder_m", "overall"}
    np.testing.assert_allclose(per["wrist"], [1.0, math.sin(0.1)])
    np.testing.assert_allclose(per["elbow"], [1.0, 0.0], atol=1e-15)
    rho = math.sqrt(A2**2 + A3**2)  # q3 = π/2
    np.testing.assert_allclose(per["reach_m"], [min(rho - 0.0304, 0.4569 - rho), 0.0], atol=1e-12)
    # the shoulder term is the wrist centre's distance from the plane of z0 and z1
    p5 = fk_frames(q)[:, 5, :3, 3]
    x1 = np.stack([np.cos(q[:, 0]), np.sin(q[:, 0]), np.zeros(2)], axis=1)
    np.testing.assert_allclose(per["shoulder_m"], np.abs((p5 * x1).sum(axis=1)), atol=1e-12)
    total = reach_margin(np.vstack([q, np.full((1, 6), np.nan)]))  # NaN rows are ignored
    assert total["elbow"] == pytest.approx(0.0, abs=1e-15) and total["wrist"] == pytest.approx(math.sin(0.1))
    assert total["overall"] == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(conditioning(q), [1.0, 0.0], atol=1e-15)
