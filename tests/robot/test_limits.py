"""Joint-trajectory reproduction stages: the paper's moving average and waypoint
removal, our timing-preserving QP, uniform time scaling, and the comparison metrics."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize, nnls

from percussion_gym.errors import KinematicsError, PercussionGymError
from percussion_gym.robot.limits import (
    enforce_limits_qp,
    joint_rms_deviation,
    limit_ratios,
    moving_average,
    remove_velocity_violations,
    resample_trajectory,
    time_scale,
    timing_distortion,
)
from percussion_gym.robot.ur3 import (
    DEFAULT_MAX_JOINT_ACCEL_RAD_S2,
    MAX_JOINT_SPEED_RAD_S,
)

RATE_HZ = 300.0
V_UR3 = np.asarray(MAX_JOINT_SPEED_RAD_S)
A_UR3 = np.asarray(DEFAULT_MAX_JOINT_ACCEL_RAD_S2)


def grid(n: int, rate_hz: float = RATE_HZ) -> np.ndarray:
    return np.arange(n) / rate_hz


def shake(t: np.ndarray, over: float, n_joints: int = 6, f_hz: float = 3.0) -> np.ndarray:
    """3 Hz shake per joint, peak speed = over × the UR3 speed limit, distinct phases."""
    omega = 2 * np.pi * f_hz
    amplitude = over * V_UR3[:n_joints] / omega
    return amplitude * np.sin(omega * t[:, None] + np.linspace(0, np.pi, n_joints))


def assert_within_limits(t, q, v, a, tol=1e-9, q_start=None):
    """The QP's guarantee, tested the way a caller would: forward and second
    differences on the uniform grid, absolute tolerance in rad."""
    dt = (t[-1] - t[0]) / (t.size - 1)
    v = np.broadcast_to(v, (q.shape[1],))
    a = np.broadcast_to(a, (q.shape[1],))
    assert np.all(np.abs(np.diff(q, axis=0)) <= v * dt + tol)
    assert np.all(np.abs(np.diff(q, n=2, axis=0)) <= a * dt * dt + tol)
    if q_start is not None:
        assert np.array_equal(q[0], q_start)
        assert np.all(np.abs(q[1] - q_start) <= a * dt * dt + tol)  # from rest at q_start


# --------------------------------------------------------------------------- moving average


def test_moving_average_reproduces_constants_and_lines_everywhere():
    t = grid(200)
    const = np.full((200, 6), 0.7)
    line = -0.3 + 1.7 * t[:, None] * np.arange(1, 7)
    for window in (1, 3, 15, 199):
        np.testing.assert_allclose(moving_average(const, window), const, rtol=0, atol=1e-14)
        # shrinking symmetric windows at the ends: the line is kept at the ends too
        np.testing.assert_allclose(moving_average(line, window), line, rtol=0, atol=1e-12)
    out = moving_average(line + np.sin(40 * t)[:, None], 15)
    assert out.shape == line.shape
    np.testing.assert_array_equal(out[[0, -1]], (line + np.sin(40 * t)[:, None])[[0, -1]])  # end samples kept


def test_moving_average_frequency_response_is_the_zero_phase_boxcar():
    n, window = 3000, 31
    t = grid(n)
    half = window // 2
    for f_hz in (0.5, 3.0, 7.0, RATE_HZ / window, 2 * RATE_HZ / window):
        x = np.sin(2 * np.pi * f_hz * t + 0.3)[:, None]
        gain = np.sin(np.pi * f_hz * window / RATE_HZ) / (window * np.sin(np.pi * f_hz / RATE_HZ))
        interior = slice(half, n - half)
        np.testing.assert_allclose(moving_average(x, window)[interior], gain * x[interior], rtol=0, atol=1e-12)
    # the documented figure: a 3 Hz shake at 300 Hz through 31 samples keeps ~85 %
    assert np.sin(np.pi * 3 * 31 / 300) / (31 * np.sin(np.pi * 3 / 300)) == pytest.approx(0.849, abs=1e-3)
    # first zero at f_s / W: annihilated in the interior
    x = np.sin(2 * np.pi * (RATE_HZ / window) * t)[:, None]
    assert np.abs(moving_average(x, window)[half:-half]).max() < 1e-12


@pytest.mark.parametrize("window", [0, 2, -3, 4.0, 1001, True])
def test_moving_average_rejects_bad_windows(window):
    with pytest.raises(PercussionGymError, match="window"):
        moving_average(np.zeros((1000, 6)), window)


# --------------------------------------------------------------------------- waypoint removal


def test_removal_leaves_no_violating_pair_among_kept_waypoints():
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.002, 0.006, 800))  # non-uniform times are allowed here
    q = np.cumsum(rng.normal(0, 0.02, (800, 6)), axis=0)
    t_kept, q_kept, removed = remove_velocity_violations(t, q, V_UR3)
    assert removed.size > 0 and t_kept[0] == t[0]
    kept = np.setdiff1d(np.arange(t.size), removed)
    np.testing.assert_array_equal(t_kept, t[kept])
    np.testing.assert_array_equal(q_kept, q[kept])
    speeds = np.abs(np.diff(q_kept, axis=0)) / np.diff(t_kept)[:, None]
    assert np.all(np.abs(np.diff(q_kept, axis=0)) <= V_UR3 * np.diff(t_kept)[:, None])
    assert speeds.max() <= V_UR3.max() * (1 + 1e-12)
    # the greedy rule: each removed waypoint violates the limit from the last kept one
    for i in removed[:50]:
        p = kept[kept < i].max()
        assert np.any(np.abs(q[i] - q[p]) > V_UR3 * (t[i] - t[p]))


def test_removal_removes_spikes_and_keeps_a_trajectory_within_limits():
    t = grid(600)
    q = shake(t, over=0.5)
    t_kept, q_kept, removed = remove_velocity_violations(t, q, V_UR3)
    assert removed.size == 0 and np.array_equal(q_kept, q) and np.array_equal(t_kept, t)
    spiky = q.copy()
    spikes = np.array([50, 51, 300, 480])
    spiky[spikes, 2] += 0.4  # 0.4 rad in 3.3 ms: 120 rad/s
    _, _, removed = remove_velocity_violations(t, spiky, V_UR3)
    np.testing.assert_array_equal(removed, spikes)


def test_removal_keeps_original_times_and_loses_shape_and_acceleration():
    # The paper's rule on a 3 Hz shake 1.5× over the speed limit, one joint: kept waypoints
    # sit on the original curve at their original times; between them the robot follows
    # chords: the amplitude drops, reversals move, accelerations are not bounded at all.
    t = grid(3000)
    q = shake(t, over=1.5, n_joints=1)
    t_kept, q_kept, removed = remove_velocity_violations(t, moving_average(q, 15), V_UR3[:1])
    assert 0.5 < removed.size / t.size < 0.95
    executed = resample_trajectory(t_kept, q_kept, t)
    speed_ratio, accel_ratio = limit_ratios(t, executed, V_UR3[:1], A_UR3[:1])
    assert speed_ratio <= 1.0 + 1e-9  # chords within the speed limit...
    assert accel_ratio > 10.0  # ...joined by kinks
    shifts = timing_distortion(t, q, t, executed)
    assert shifts.n_missing == 0 and shifts.mean_abs_s > 2e-3  # beats move by milliseconds


# --------------------------------------------------------------------------- the QP


def adversarial_references(n: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(42)
    t = grid(n)
    step = np.where(np.arange(n)[:, None] >= n // 2, np.linspace(0.2, 1.5, 6), 0.0)
    spikes = np.zeros((n, 6))
    spikes[rng.integers(1, n - 1, 12), rng.integers(0, 6, 12)] = rng.normal(0, 2.0, 12)
    return {
        "step": step,
        "spikes": spikes,
        "white noise, 10 rad": 10.0 * rng.standard_normal((n, 6)),
        "sinusoid 30x over": shake(t, over=30.0, f_hz=5.0),
        "shake + noise": shake(t, over=1.5) + 0.01 * rng.standard_normal((n, 6)),
    }


@pytest.mark.parametrize("name", list(adversarial_references(8)))
@pytest.mark.parametrize("with_start", [False, True])
def test_qp_meets_both_limits_exactly_on_adversarial_references(name, with_start):
    n = 900
    t = grid(n)
    q_ref = adversarial_references(n)[name]
    v = V_UR3 * np.array([1, 1, 1, 0.5, 1, 2])  # per-joint limits
    a = np.array([5.0, 5.0, 10.0, 20.0, 40.0, 5.0])
    q_start = np.linspace(-0.5, 0.5, 6) if with_start else None
    q, info = enforce_limits_qp(t, q_ref, v, a, q_start=q_start, return_info=True)
    assert q.shape == q_ref.shape and q.dtype == np.float64
    assert_within_limits(t, q, v, a, tol=1e-9, q_start=q_start)
    assert np.all(info.max_violation_rel <= 1e-12)  # relative to each limit, as returned
    assert np.all(info.error_bound_rad[info.exact] == 0.0)


def test_qp_returns_a_reference_within_limits_unchanged():
    t = grid(2000)
    inside = 0.3 + shake(t, over=0.2, f_hz=0.5) * 0.02
    np.testing.assert_array_equal(enforce_limits_qp(t, inside, V_UR3, A_UR3), inside)
    # touching the speed limit exactly (a ramp at v): unchanged to rounding
    ramp = (V_UR3 * t[:, None]) + 0.1
    q = enforce_limits_qp(t, ramp, V_UR3, A_UR3)
    assert np.abs(q - ramp).max() < 1e-9
    assert_within_limits(t, q, V_UR3, A_UR3, tol=1e-12)


def _generic_qp(r: np.ndarray, c1: float, c2: float) -> np.ndarray:
    """The same QP by scipy's general SLSQP with explicit inequality rows."""
    n = r.size
    d1 = np.diff(np.eye(n), axis=0)
    d2 = np.diff(np.eye(n), n=2, axis=0)
    g = np.vstack([d1, -d1, d2, -d2])
    h = np.concatenate([np.full(2 * (n - 1), c1), np.full(2 * (n - 2), c2)])
    res = minimize(
        lambda x: 0.5 * np.sum((x - r) ** 2),
        np.full(n, r.mean()),
        jac=lambda x: x - r,
        method="SLSQP",
        constraints=[{"type": "ineq", "fun": lambda x: h - g @ x, "jac": lambda x: -g}],
        options={"maxiter": 500, "ftol": 1e-16},
    )
    assert np.all(g @ res.x <= h + 1e-9)
    return res.x


def test_qp_matches_a_generic_solver_on_small_instances():
    n, rate = 60, 100.0
    t = grid(n, rate)
    v, a = 2.0, 40.0
    rng = np.random.default_rng(3)
    refs = {
        "step": np.where(np.arange(n) >= 30, 0.3, 0.0),
        "noise": 0.05 * rng.standard_normal(n),
        "spike": np.where(np.arange(n) == 20, 0.2, 0.0),
        "sine": 0.2 * np.sin(2 * np.pi * 6 * t),
    }
    stacked = np.stack(list(refs.values()), axis=1)
    q, info = enforce_limits_qp(t, stacked, v, a, return_info=True)
    assert info.exact.all()
    for j, r in enumerate(refs.values()):
        expected = _generic_qp(r, v / rate, a / rate**2)
        np.testing.assert_allclose(q[:, j], expected, rtol=0, atol=1e-6)


def test_qp_on_a_degenerate_instance_still_matches_the_generic_solver():
    # White noise 10 rad on 60 samples at 300 Hz with the UR3 limits: more limits are
    # active than the motion has samples (dependent rows), the exact finish cannot verify
    # its multipliers, and the interior-point iterate is returned — still the optimum.
    n = 60
    t = grid(n)
    r = 10 * np.random.default_rng(16).standard_normal(n)
    q, info = enforce_limits_qp(t, r[:, None], np.pi, 5.0, return_info=True)
    assert_within_limits(t, q, np.pi, 5.0)
    expected = _generic_qp(r, np.pi / RATE_HZ, 5.0 / RATE_HZ**2)
    np.testing.assert_allclose(q[:, 0], expected, rtol=0, atol=1e-6)
    assert info.exact[0] or info.error_bound_rad[0] > 0


def test_qp_optimum_satisfies_the_kkt_conditions_on_a_larger_instance():
    # Independent optimality certificate: q feasible and r − q in the cone of the active
    # constraint normals (non-negative least squares with zero residual) ⇒ q optimal.
    n = 400
    t = grid(n)
    rng = np.random.default_rng(7)
    r = shake(t, over=2.0, n_joints=1)[:, 0] + 0.02 * rng.standard_normal(n)
    v, a = float(V_UR3[0]), 60.0
    q = enforce_limits_qp(t, r[:, None], v, a)[:, 0]
    c1, c2 = v / RATE_HZ, a / RATE_HZ**2
    d1 = np.diff(np.eye(n), axis=0)
    d2 = np.diff(np.eye(n), n=2, axis=0)
    rows, values = [], []
    for d, c in ((d1, c1), (d2, c2)):
        g = d @ q
        for sign in (1.0, -1.0):
            near = sign * g >= c * (1 - 1e-8)
            rows.append(sign * d[near])
            values.append(np.full(near.sum(), c))
    normals = np.vstack(rows)
    assert normals.shape[0] > 50
    _, residual = nnls(normals.T, r - q, maxiter=50 * normals.shape[0])
    assert residual < 1e-8 * max(1.0, np.linalg.norm(r - q))


def _rate_limiter(q_ref: np.ndarray, c1: np.ndarray, c2: np.ndarray) -> np.ndarray:
    """A simple feasible alternative: track the reference, clamping the change of the
    step to ±c2, then the step to ±c1 (the previous step is within ±c1, so the second
    clamp moves the step towards it and keeps the first bound)."""
    x = np.empty_like(q_ref)
    x[0] = q_ref[0]
    step = np.zeros(q_ref.shape[1])
    for k in range(1, q_ref.shape[0]):
        wanted = q_ref[k] - x[k - 1]
        step = np.clip(step + np.clip(wanted - step, -c2, c2), -c1, c1)
        x[k] = x[k - 1] + step
    return x


def test_qp_is_at_least_as_close_as_simple_alternatives():
    n = 1200
    t = grid(n)
    rng = np.random.default_rng(11)
    taper = np.sin(np.pi * t / t[-1])[:, None] ** 2  # quiet ends: the moving average cannot smooth there
    q_ref = taper * (shake(t, over=1.5) + 0.001 * rng.standard_normal((n, 6)))
    v, a = V_UR3, np.full(6, 60.0)
    dt = 1 / RATE_HZ
    best = joint_rms_deviation(enforce_limits_qp(t, q_ref, v, a), q_ref, per_joint=True)

    def feasible(x):
        return np.all(np.abs(np.diff(x, axis=0)) <= v * dt + 1e-12) and np.all(np.abs(np.diff(x, n=2, axis=0)) <= a * dt * dt + 1e-12)

    clipped = _rate_limiter(q_ref, v * dt, a * dt * dt)
    ratio = np.maximum(np.abs(np.diff(q_ref, axis=0)).max(axis=0) / (v * dt), np.abs(np.diff(q_ref, n=2, axis=0)).max(axis=0) / (a * dt * dt))
    shrunk = q_ref[0] + (q_ref - q_ref[0]) / (ratio * (1 + 1e-12))  # the rows are linear: feasible
    window = next(w for w in range(3, n, 2) if feasible(moving_average(q_ref, w)))
    smoothed = moving_average(q_ref, window)
    for alternative in (clipped, shrunk, smoothed):
        assert feasible(alternative)  # optimality: the QP must beat every feasible trajectory
        assert np.all(best <= joint_rms_deviation(alternative, q_ref, per_joint=True) + 1e-12)
    # time scaling meets the limits on its own clock; on the reference clock it drifts away
    t_slow, q_slow = time_scale(t, q_ref, v, a)
    slowed = resample_trajectory(t_slow, q_slow, t)
    assert np.all(best <= joint_rms_deviation(slowed, q_ref, per_joint=True))


def test_qp_start_state_is_at_rest_at_q_start():
    t = grid(600)
    q_ref = shake(t, over=1.2) + 0.3
    q_start = np.zeros(6)
    q = enforce_limits_qp(t, q_ref, V_UR3, A_UR3, q_start=q_start)
    assert_within_limits(t, q, V_UR3, A_UR3, q_start=q_start)
    # it does not lag forever: the start constraint only costs near the start
    free = enforce_limits_qp(t, q_ref, V_UR3, A_UR3)
    assert np.abs(q[300:] - free[300:]).max() < 0.05


def _generic_qp_from(r: np.ndarray, x_before: float, x0: float, c1: float, c2: float) -> np.ndarray:
    """SLSQP on the QP with x_0 = x0 fixed and a virtual sample x_{-1} = x_before."""
    n = r.size - 1
    p_fixed = np.array([x_before, x0])

    def padded(y):
        return np.concatenate([p_fixed, y])

    def rows(y):
        p = padded(y)
        return np.concatenate([np.diff(p)[1:] / c1, np.diff(p, 2) / c2])

    res = minimize(lambda y: 0.5 * np.sum((y - r[1:]) ** 2), np.full(n, x0), jac=lambda y: y - r[1:], method="SLSQP",
                   constraints=[{"type": "ineq", "fun": lambda y: 1.0 - rows(y)},
                                {"type": "ineq", "fun": lambda y: 1.0 + rows(y)}],
                   options={"maxiter": 500, "ftol": 1e-16})
    return np.concatenate([[x0], res.x])


def test_qp_from_a_moving_start_meets_the_limits_across_the_join_and_is_optimal():
    n, rate = 60, 100.0
    t = grid(n, rate)
    v, a = 2.0, 40.0
    dt = 1.0 / rate
    rng = np.random.default_rng(5)
    refs = np.stack([0.2 * np.sin(2 * np.pi * 6 * t), 0.05 * rng.standard_normal(n), np.full(n, 0.3),
                     -0.4 * t], axis=1)
    q0 = np.array([0.1, 0.0, -0.05, 0.0])
    qd0 = np.array([v, -v, 0.9 * v, 0.5])  # at the speed limit, against the reference, ...
    q, info = enforce_limits_qp(t, refs, v, a, q_start=q0, qd_start=qd0, return_info=True)
    assert info.exact.all()
    padded = np.vstack([q0 - qd0 * dt, q])
    assert np.array_equal(q[0], q0)
    assert np.all(np.abs(np.diff(padded, axis=0)) <= v * dt * (1 + 1e-9))
    assert np.all(np.abs(np.diff(padded, n=2, axis=0)) <= a * dt * dt * (1 + 1e-9))  # the join's rows too
    for j in range(refs.shape[1]):
        expected = _generic_qp_from(refs[:, j], q0[j] - qd0[j] * dt, q0[j], v * dt, a * dt * dt)
        np.testing.assert_allclose(q[:, j], expected, rtol=0, atol=1e-6)


def test_qp_from_a_moving_start_on_many_random_shakes():
    t = grid(360)
    v, a = V_UR3, 75.0 * np.ones(6)
    dt = t[1] - t[0]
    rng = np.random.default_rng(11)
    for _ in range(20):
        ref = shake(t, over=rng.uniform(0.3, 3.0), f_hz=rng.uniform(2.0, 5.0)) + rng.normal(0, 0.3, 6)
        q0, qd0 = rng.normal(0, 0.3, 6), rng.uniform(-1, 1, 6) * v
        q = enforce_limits_qp(t, ref, v, a, q_start=q0, qd_start=qd0)
        padded = np.vstack([q0 - qd0 * dt, q])
        assert np.abs(np.diff(padded, axis=0)).max(axis=0).max() <= (v * dt).max()
        assert np.all(np.abs(np.diff(padded, axis=0)) <= v * dt * (1 + 1e-12))
        assert np.all(np.abs(np.diff(padded, n=2, axis=0)) <= a * dt * dt * (1 + 1e-12))


def test_qp_at_rest_start_is_unchanged_by_a_zero_start_speed():
    t = grid(300)
    q_ref = shake(t, over=1.5) + 0.2
    q0 = np.full(6, 0.1)
    np.testing.assert_array_equal(enforce_limits_qp(t, q_ref, V_UR3, A_UR3, q_start=q0),
                                  enforce_limits_qp(t, q_ref, V_UR3, A_UR3, q_start=q0, qd_start=np.zeros(6)))


def test_qp_rejects_a_start_speed_beyond_the_limit_or_without_a_start():
    t = grid(100)
    q = shake(t, over=2.0)
    with pytest.raises(PercussionGymError, match=r"qd_start\[2\].*speed limit"):
        enforce_limits_qp(t, q, V_UR3, A_UR3, q_start=np.zeros(6), qd_start=[0, 0, 4.0, 0, 0, 0])
    with pytest.raises(PercussionGymError, match="qd_start needs q_start"):
        enforce_limits_qp(t, q, V_UR3, A_UR3, qd_start=np.zeros(6))
    with pytest.raises(PercussionGymError, match="qd_start"):
        enforce_limits_qp(t, q, V_UR3, A_UR3, q_start=np.zeros(6), qd_start=np.zeros(5))


def test_qp_solves_6000_samples_by_6_joints_exactly():
    """A whole 20 s piece at 300 Hz (its speed: scripts/benchmarks/bench_limits.py)."""
    t = grid(6000)
    q_ref = shake(t, over=1.5) + 0.001 * np.random.default_rng(0).standard_normal((6000, 6))
    q, info = enforce_limits_qp(t, q_ref, V_UR3, A_UR3, return_info=True)
    assert info.exact.all()
    assert_within_limits(t, q, V_UR3, A_UR3)


def test_qp_rejects_non_uniform_times_and_bad_start():
    t = grid(100)
    q = shake(t, over=2.0)
    bent = t.copy()
    bent[50:] += 0.001
    with pytest.raises(PercussionGymError, match="uniformly spaced"):
        enforce_limits_qp(bent, q)
    with pytest.raises(PercussionGymError, match="q_start"):
        enforce_limits_qp(t, q, q_start=np.zeros(5))
    with pytest.raises(PercussionGymError, match="q_start"):
        enforce_limits_qp(t, q, q_start=[0, 0, np.nan, 0, 0, 0])
    with pytest.raises(PercussionGymError, match="at least 3"):
        enforce_limits_qp(t[:2], q[:2])


# --------------------------------------------------------------------------- time scaling


def test_time_scale_meets_the_limits_with_the_smallest_factor_and_keeps_q():
    t = grid(1500) + 2.0
    q = shake(t, over=1.7)
    t_new, q_new = time_scale(t, q, V_UR3, A_UR3)
    np.testing.assert_array_equal(q_new, q)
    assert t_new[0] == t[0]
    factor = (t_new[-1] - t_new[0]) / (t[-1] - t[0])
    np.testing.assert_allclose(t_new, t[0] + factor * (t - t[0]), rtol=0, atol=1e-9)
    speed, accel = limit_ratios(t_new, q_new, V_UR3, A_UR3)
    assert speed <= 1.0 + 1e-12 and accel <= 1.0 + 1e-12
    assert max(speed, accel) == pytest.approx(1.0, abs=1e-9)  # smallest factor: one limit is tight
    # the scaling law: ratios fall as 1/s and 1/s²
    _, accel0 = limit_ratios(t, q, V_UR3, A_UR3)
    assert accel == pytest.approx(accel0 / factor**2, rel=1e-9)
    # within the limits: unchanged
    t_same, _ = time_scale(t, 0.001 * q, V_UR3, A_UR3)
    np.testing.assert_array_equal(t_same, t)


def test_time_scale_on_a_non_uniform_grid():
    rng = np.random.default_rng(5)
    t = np.cumsum(rng.uniform(0.002, 0.005, 900))
    q = shake(t, over=2.5)
    t_new, q_new = time_scale(t, q, V_UR3, 20.0)
    speed, accel = limit_ratios(t_new, q_new, V_UR3, 20.0)
    assert speed <= 1.0 + 1e-12 and accel <= 1.0 + 1e-12


# --------------------------------------------------------------------------- metrics


def test_limit_ratios_of_a_sampled_sine_are_known():
    amplitude, f_hz = 0.4, 3.0
    omega, h = 2 * np.pi * f_hz, 1 / RATE_HZ
    t = grid(601)  # t = 0 is a zero crossing, t = 1/12 s a peak (sample 25)
    q = amplitude * np.sin(omega * t)[:, None]
    speed, accel = limit_ratios(t, q, np.pi, 5.0)
    assert speed == pytest.approx(amplitude * omega * np.sin(omega * h) / (omega * h) / np.pi, rel=1e-12)
    sinc_half = np.sin(omega * h / 2) / (omega * h / 2)
    assert accel == pytest.approx(amplitude * omega**2 * sinc_half**2 / 5.0, rel=1e-12)
    per_joint = limit_ratios(t, np.hstack([q, 2 * q]), [np.pi, np.pi], 5.0, per_joint=True)
    np.testing.assert_allclose(per_joint[0], [speed, 2 * speed], rtol=1e-12)


def test_joint_rms_deviation_and_resampling():
    q = np.zeros((100, 6))
    assert joint_rms_deviation(q + 0.01, q) == pytest.approx(0.01, rel=1e-12)
    np.testing.assert_allclose(joint_rms_deviation(q + np.arange(6), q, per_joint=True), np.arange(6), rtol=1e-12)
    with pytest.raises(PercussionGymError, match="resample"):
        joint_rms_deviation(q[:50], q)
    out = resample_trajectory([0.0, 1.0], [[0.0], [2.0]], [-1.0, 0.25, 3.0])
    np.testing.assert_allclose(out[:, 0], [0.0, 0.5, 2.0])  # held at the ends


def test_timing_distortion_is_zero_for_identical_and_the_delay_for_a_delayed_copy():
    t = grid(3000)
    q = shake(t, over=1.0) + 0.02 * np.sin(2 * np.pi * 0.25 * t)[:, None]
    same = timing_distortion(t, q, t, q)
    assert same.n_missing == 0 and same.max_abs_s == 0.0 and same.shifts_s.size >= 50
    # delayed by a whole number of samples: exact
    delayed = shake(t - 0.02, over=1.0) + 0.02 * np.sin(2 * np.pi * 0.25 * (t - 0.02))[:, None]
    late = timing_distortion(t, q, t, delayed)
    interior = np.isfinite(late.shifts_s)
    assert late.n_missing <= 1  # the first reversal has no delayed copy inside the window
    np.testing.assert_allclose(late.shifts_s[interior], 0.02, atol=1e-3)
    assert late.mean_abs_s == pytest.approx(0.02, abs=2e-4)
    # a sub-sample delay on a clean sine, and given beat times
    clean = np.sin(2 * np.pi * 3 * t)[:, None]
    shifted = np.sin(2 * np.pi * 3 * (t - 0.0012345))[:, None]
    beats = np.array([1.0, 2.0, 5.0])
    td = timing_distortion(t, clean, t, shifted, beats)
    assert td.shifts_s.size == 3 and td.n_missing == 0
    np.testing.assert_allclose(td.shifts_s, 0.0012345, atol=1e-5)
    # a trajectory that stopped moving has lost its beats
    still = timing_distortion(t, clean, t, np.zeros_like(clean))
    assert still.n_missing == still.shifts_s.size and np.isnan(still.mean_abs_s)


def test_timing_distortion_on_the_uneven_grid_of_kept_waypoints():
    t = grid(3000)
    q = shake(t, over=1.0, n_joints=1)
    keep = np.sort(np.random.default_rng(1).choice(t.size, 1500, replace=False))
    td = timing_distortion(t, q, t[keep], q[keep])
    assert td.n_missing == 0 and td.max_abs_s < 2e-3


# --------------------------------------------------------------------------- bad inputs


CALLS = {
    "enforce_limits_qp": lambda t, q, v, a: enforce_limits_qp(t, q, v, a),
    "time_scale": lambda t, q, v, a: time_scale(t, q, v, a),
    "limit_ratios": lambda t, q, v, a: limit_ratios(t, q, v, a),
    "remove_velocity_violations": lambda t, q, v, a: remove_velocity_violations(t, q, v),
}


@pytest.mark.parametrize(
    "case, match",
    [
        ("nan_q", "must be finite"),
        ("nan_t", "must be finite"),
        ("one_d_q", "2-D"),
        ("length", "samples but the times"),
        ("decreasing_t", "strictly increasing"),
        ("repeated_t", "strictly increasing"),
        ("zero_v", "v_max for joint 2"),
        ("negative_a", "a_max"),
        ("nan_v", "v_max"),
        ("limit_shape", "one value per joint"),
        ("text", "real numbers"),
    ],
)
@pytest.mark.parametrize("function", list(CALLS))
def test_bad_inputs_raise_clear_errors(case, match, function):
    t = grid(50)
    q = shake(t, over=2.0)
    v, a = V_UR3, A_UR3
    if case == "nan_q":
        q[10, 3] = np.nan
    elif case == "nan_t":
        t[5] = np.nan
    elif case == "one_d_q":
        q = q[:, 0]
    elif case == "length":
        q = q[:-1]
    elif case == "decreasing_t":
        t = t[::-1].copy()
    elif case == "repeated_t":
        t[7] = t[6]
    elif case == "zero_v":
        v = np.where(np.arange(6) == 2, 0.0, V_UR3)
    elif case == "negative_a":
        a = -5.0
        if function == "remove_velocity_violations":  # takes no acceleration limit
            CALLS[function](t, q, v, a)
            return
    elif case == "nan_v":
        v = np.nan
    elif case == "limit_shape":
        v = np.ones(4)
    elif case == "text":
        q = [["a"] * 6] * 50
    with pytest.raises(KinematicsError, match=match) as caught:
        CALLS[function](t, q, v, a)
    assert isinstance(caught.value, PercussionGymError) and isinstance(caught.value, ValueError)
