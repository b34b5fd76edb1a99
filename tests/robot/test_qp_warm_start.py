"""The limit QP's warm start (guessed active sets finished exactly before the interior
point) returns the very numbers of the cold solve, and falls back to it when a guess
does not verify or the optimum is not unambiguous."""

from __future__ import annotations

import numpy as np
import pytest

import percussion_gym.robot.limits.qp as qp_module
from percussion_gym.robot.limits import enforce_limits_qp
from percussion_gym.robot.ur3 import DEFAULT_MAX_JOINT_ACCEL_RAD_S2, MAX_JOINT_SPEED_RAD_S

V = np.asarray(MAX_JOINT_SPEED_RAD_S)
A = np.asarray(DEFAULT_MAX_JOINT_ACCEL_RAD_S2)
T = np.arange(391) / 300.0  # a refinement window: 1 s + 0.3 s look-ahead + the join


def window_case(seed: int, over: float, jump: float = 0.0):
    """A moving-start stretch like the refinement env's: a slow sine per joint within the
    limits, started on its own state, plus three short bumps (10 ms) whose accelerations
    exceed the limit up to ``over`` times, and a position ``jump`` (rad) at the join."""
    rng = np.random.default_rng(seed)
    n_j = int(rng.integers(1, 7))
    joints = rng.choice(6, n_j, replace=False)
    v, a = V[joints], A[joints]
    w = 2 * np.pi * rng.uniform(0.5, 2.0, n_j)
    phase = rng.uniform(0, 2 * np.pi, n_j)
    amp = 0.5 * a / w**2
    q = amp * np.sin(w * T[:, None] + phase)
    qd0 = np.clip(amp * w * np.cos(phase), -v, v)
    sigma = 0.01
    for _ in range(3):
        centre = rng.uniform(0.1, 1.2, n_j)
        bump = np.exp(-0.5 * ((T[:, None] - centre) / sigma) ** 2)
        q = q + rng.choice([-1.0, 1.0], n_j) * (over - 0.5) * a * sigma**2 * bump
    return q, v, a, q[0] - jump, qd0


def solve(case, warm_start: bool):
    q, v, a, q_start, qd0 = case
    return enforce_limits_qp(T, q, v, a, q_start=q_start, qd_start=qd0, return_info=True, warm_start=warm_start)


CASES = [window_case(seed, over) for seed in range(12) for over in (1.1, 1.4, 1.8)]


@pytest.mark.parametrize("case", CASES)
def test_warm_start_returns_the_cold_solve_bit_for_bit(case):
    q_warm, info_warm = solve(case, True)
    q_cold, info_cold = solve(case, False)
    assert np.array_equal(q_warm, q_cold)
    assert info_warm.exact.all() and info_cold.exact.all()
    assert np.array_equal(info_warm.n_active, info_cold.n_active)
    assert np.array_equal(info_warm.error_bound_rad, info_cold.error_bound_rad)
    assert info_warm.max_violation_rel.max() <= qp_module.QP_FEASIBILITY_RTOL


def test_warm_start_skips_the_interior_point_on_most_mild_cases():
    warm = np.array([solve(case, True)[1].iterations for case in CASES])
    cold = np.array([solve(case, False)[1].iterations for case in CASES])
    skipped = (warm == 1) & (cold > 1)  # solved without the interior point, which cold needed
    assert skipped.sum() >= len(CASES) // 3
    assert np.all(warm <= cold)  # the others: the interior point for the joints left


def test_far_over_references_take_the_interior_point_with_the_same_result():
    case = window_case(3, 1.4, jump=0.02)  # a join's jump: rows tens of times over
    q_warm, info = solve(case, True)
    assert info.iterations == solve(case, False)[1].iterations > 1
    assert np.array_equal(q_warm, solve(case, False)[0])


def test_a_guess_that_does_not_verify_falls_back_to_the_interior_point(monkeypatch):
    # no active-set iteration allowed: every guess fails, the interior point solves
    monkeypatch.setattr(qp_module, "_WARM_PIVOTS", 0)
    monkeypatch.setattr(qp_module._BandedQP.warm_finish, "__defaults__", (0,))
    for case in CASES[:9]:
        q_warm, info = solve(case, True)
        assert info.iterations > 1 and info.exact.all()
        assert np.array_equal(q_warm, solve(case, False)[0])


def test_warm_finish_rejects_wrong_and_ambiguous_guesses():
    q, v, a, q_start, qd0 = CASES[4]
    dt = T[1] - T[0]
    prefix = np.stack([q_start - qd0 * dt, q_start], axis=1) - q[0][:, None]
    qp = qp_module._BandedQP(q[1:].T - q[0][:, None], prefix, v * dt, a * dt * dt, moving=True)
    y_cold, _ = qp_module._BandedQP(q[1:].T - q[0][:, None], prefix, v * dt, a * dt * dt, moving=True,
                                    warm=False).solve()
    for j in range(qp.J):
        g_ref = qp.g_joint(j, qp.r[j])
        every = np.where(np.arange(g_ref.size) % 2 == 1, 1.0, 0.0)  # every acceleration row at +1
        assert qp.warm_finish(j, [every], max_iter=1) is None
        found = qp.warm_finish(j, [np.where(np.abs(g_ref) > 1.0, np.sign(g_ref), 0.0)], max_iter=25)
        if found is not None:
            assert np.array_equal(qp.repair(j, found[0]), y_cold[j])  # solve() ends with the repair
    # an ambiguous optimum (margin not met) is refused even though it verifies
    j = 0
    found = qp.warm_finish(j, [np.where(np.abs(qp.g_joint(j, qp.r[j])) > 1.0, np.sign(qp.g_joint(j, qp.r[j])), 0.0)],
                           max_iter=25)
    if found is not None:
        old = qp_module._WARM_MARGIN
        try:
            qp_module._WARM_MARGIN = 1.0  # no optimum is that far from its thresholds
            assert qp.warm_finish(j, [np.where(np.abs(qp.g_joint(j, qp.r[j])) > 1.0,
                                               np.sign(qp.g_joint(j, qp.r[j])), 0.0)], max_iter=25) is None
        finally:
            qp_module._WARM_MARGIN = old


def test_the_cached_band_equals_a_fresh_build():
    q, v, a, q_start, qd0 = CASES[7]
    dt = T[1] - T[0]
    prefix = np.stack([q_start - qd0 * dt, q_start], axis=1)
    qp_module._ggt_block.cache_clear()
    first = qp_module._BandedQP(q[1:].T, prefix, v * dt, a * dt * dt, moving=True).ggt
    again = qp_module._BandedQP(q[1:].T, prefix + 0.1, v * dt, a * dt * dt, moving=True).ggt
    assert qp_module._ggt_block.cache_info().hits >= q.shape[1]
    assert np.array_equal(first, again)
    with pytest.raises(ValueError):
        qp_module._ggt_block(q.shape[0] - 1, 2, 1.0, 1.0, 1.0)[0, 0] = 0.0  # read-only
