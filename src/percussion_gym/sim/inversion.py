"""Model inversion of the servoj controller: the commands that make the model's joints
follow a reference, within the limits a UR checks and the arm can carry.

The servoj model (:mod:`percussion_gym.sim.controller`) is linear in its commands: from
its present state, the joints after each of the next N cycles are ``m = f + G c`` (``f``
the motion with every command 0, ``G`` the impulse response as a lower-triangular
Toeplitz matrix), and so are its accelerations. Per joint, one small QP:

    min_c  ‖f + G c − r‖² + ρ ‖Δc‖² + w Σ e_k
    s.t.   |c_k − c_(k−1)| ≤ v_max · h        (the command's speed: a UR's protective stop)
           |a_k| ≤ a_max + e_k,  e_k ≥ 0       (the motion's acceleration: the arm's torque headroom)

(``e``: an excess the exact penalty ``w`` keeps at 0 wherever the limit can hold at all; a
state that already carries a joint too fast for it, e.g. after an extrapolated blend, gets the
least excess rather than no answer.)

``r``: the reference at the cycles (the program the ideal controller would play), ``Δc``
from the last command sent, ``ρ`` a small smoothing weight. Solved with Clarabel (an
interior-point conic solver). This is the non-learning answer to the controller's lag
and smoothing, the baseline a learnt refinement must beat.
"""

from __future__ import annotations

import numpy as np

from percussion_gym.errors import PercussionGymError
from percussion_gym.sim.controller import N_JOINTS, ServojController

LIMIT_MARGIN = 0.98  # the QP keeps this fraction of each limit (the solver meets its rows to ~1e-8)
SMOOTH_WEIGHT = 1e-6  # ρ: x ‖Δc‖² (rad²) beside the tracking error, a tie-break in flat directions
# an acceleration over the limit costs this per rad/s² (an exact penalty: far above the tracking
# term's multipliers, so the limit holds wherever it can; where the state already carries the
# joint too fast for it, the least excess is taken instead of no answer)
ACCEL_EXCESS_WEIGHT = 1e2
OBJECTIVE_SCALE = 1e6  # the objective in mrad²: the solver's absolute gap tolerance (1e-8) is then 1e-7 rad


def invert(controller: ServojController, reference_q: np.ndarray, accel_limits_rad_s2, speed_limits_rad_s) -> np.ndarray:
    """The commands (N, 6) for the next N cycles of ``controller`` (left unchanged) whose
    motion after each cycle comes closest to ``reference_q`` (N, 6), within the limits (module docstring)."""
    try:
        import clarabel
    except ImportError:
        raise PercussionGymError("model inversion needs Clarabel: pip install 'percussion-gym[env]' (or clarabel)") from None
    r = np.asarray(reference_q, dtype=np.float64)
    if r.ndim != 2 or r.shape[1] != N_JOINTS or r.shape[0] < 1 or not np.all(np.isfinite(r)):
        raise PercussionGymError(f"the reference must be finite, shaped (N, {N_JOINTS}), got {r.shape}")
    v = LIMIT_MARGIN * np.broadcast_to(np.asarray(speed_limits_rad_s, dtype=np.float64), (N_JOINTS,))
    a_max = LIMIT_MARGIN * np.broadcast_to(np.asarray(accel_limits_rad_s2, dtype=np.float64), (N_JOINTS,))
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    out = np.empty(r.shape)
    for j in range(N_JOINTS):
        P, q, A, b, n_zero = _joint_qp(controller, j, r[:, j], v[j], a_max[j])
        cones = [clarabel.ZeroConeT(n_zero), clarabel.NonnegativeConeT(A.shape[0] - n_zero)]
        solution = clarabel.DefaultSolver(P, q, A, b, cones, settings).solve()
        if str(solution.status) not in ("Solved", "AlmostSolved"):
            raise PercussionGymError(f"model inversion: joint {j}'s QP is {solution.status} "
                                     "(the limits leave no command that follows the reference)")
        out[:, j] = np.asarray(solution.x)[: r.shape[0]]
    return out


def _joint_qp(controller: ServojController, j: int, r: np.ndarray, v: float, a_max: float):
    """Joint ``j``'s QP in Clarabel's form (½xᵀPx + qᵀx, Ax + s = b, s in the zero cone for
    the first ``n_zero`` rows, nonnegative after), sparse and banded: x = (c_0..c_(N−1),
    a_0..a_(N−1), q_1..q_N, q̇_1..q̇_N, e_0..e_(N−1)), the model's recursion (controller._run) as equalities,
    its delay lines' present contents (the joints already read, the commands in transport) as constants."""
    import scipy.sparse as sparse

    p = controller.params
    n, h = r.size, p.period_s
    K, T, lag, m = p.stiffness[j], p.model_lookahead_s[j], int(p.loop_cycles[j]), p.command_cycles
    C, A_, Q, D, E = 0, n, 2 * n, 3 * n, 4 * n  # where each block of x starts (q_k, q̇_k for k >= 1 at Q + k - 1, D + k - 1)
    rows, cols, vals, rhs = [], [], [], []

    def put(row: int, entries) -> None:
        for col, val in entries:
            rows.append(row), cols.append(col), vals.append(val)

    def state(k: int, which: str):
        """q_k or q̇_k as ([(col, coefficient)], constant): a variable for k >= 1, else the
        joint read k cycles before the present (its ring of readings)."""
        if k >= 1:
            return [((Q if which == "q" else D) + k - 1, 1.0)], 0.0
        ring = controller._seen_q if which == "q" else controller._seen_qd
        return [], float(ring[(controller._now + k) % controller._depth, j])

    row = 0
    for k in range(n):  # q_(k+1) = q_k + h q̇_k + h²/2 a_k;  q̇_(k+1) = q̇_k + h a_k
        (qk, q_const), (dk, d_const) = state(k, "q"), state(k, "qd")
        put(row, [(Q + k, 1.0), (A_ + k, -0.5 * h * h)] + [(c, -v_) for c, v_ in qk] + [(c, -h * v_) for c, v_ in dk])
        rhs.append(q_const + h * d_const)
        put(row + 1, [(D + k, 1.0), (A_ + k, -h)] + [(c, -v_) for c, v_ in dk])
        rhs.append(d_const)
        row += 2
    queued = controller._in_transport
    for k in range(n):  # a_k = K (c_(k-m) - q_(k-lag) - T q̇_(k-lag))
        (qk, q_const), (dk, d_const) = state(k - lag, "q"), state(k - lag, "qd")
        entries = [(A_ + k, 1.0)] + [(c, K * v_) for c, v_ in qk] + [(c, K * T * v_) for c, v_ in dk]
        command_const = 0.0
        if k - m >= 0:
            entries.append((C + k - m, -K))
        else:
            command_const = float(queued[k][j])
        put(row, entries)
        rhs.append(K * command_const - K * q_const - K * T * d_const)
        row += 1
    n_zero = row
    previous = float(controller.last_command()[j])
    for k in range(n):  # |c_k - c_(k-1)| <= v h;  |a_k| <= a_max
        before = [] if k == 0 else [(C + k - 1, -1.0)]
        const = previous if k == 0 else 0.0
        put(row, [(C + k, 1.0)] + before)
        rhs.append(v * h + const)
        put(row + 1, [(C + k, -1.0)] + [(c, -v_) for c, v_ in before])
        rhs.append(v * h - const)
        put(row + 2, [(A_ + k, 1.0), (E + k, -1.0)])
        rhs.append(a_max)
        put(row + 3, [(A_ + k, -1.0), (E + k, -1.0)])
        rhs.append(a_max)
        put(row + 4, [(E + k, -1.0)])
        rhs.append(0.0)
        row += 5
    A = sparse.csc_matrix((vals, (rows, cols)), shape=(row, 5 * n))
    # the objective: sum (q_k - r_k)^2 + rho sum (c_k - c_(k-1))^2 (c_(-1) the last command sent)
    diff = sparse.diags([np.ones(n), -np.ones(n - 1)], [0, -1], shape=(n, n), format="csc")
    first = np.zeros(n)
    first[0] = previous
    P = sparse.block_diag([2.0 * SMOOTH_WEIGHT * (diff.T @ diff), sparse.csc_matrix((n, n)),
                           2.0 * sparse.identity(n), sparse.csc_matrix((2 * n, 2 * n))], format="csc")
    q = np.concatenate([-2.0 * SMOOTH_WEIGHT * (diff.T @ first), np.zeros(n), -2.0 * r, np.zeros(n),
                        np.full(n, ACCEL_EXCESS_WEIGHT)])
    return sparse.triu(OBJECTIVE_SCALE * P, format="csc"), OBJECTIVE_SCALE * q, A, np.asarray(rhs), n_zero


def rate_limited(commands: np.ndarray, previous, max_step) -> np.ndarray:
    """``commands`` (N, 6) with each step from the one before (the first from ``previous``)
    held within ±``max_step`` (6,) rad: the commands as close as a speed limit lets them follow."""
    out = np.array(commands, dtype=np.float64)
    last = np.asarray(previous, dtype=np.float64).copy()
    step = np.asarray(max_step, dtype=np.float64)
    for k in range(out.shape[0]):
        last = last + np.clip(out[k] - last, -step, step)
        out[k] = last
    return out
