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

import copy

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


def invert(controller: ServojController, reference_q: np.ndarray, accel_limits_rad_s2, speed_limits_rad_s,
           follow: str = "motion") -> np.ndarray:
    """The commands (N, 6) for the next N cycles of ``controller`` (left unchanged) whose
    motion after each cycle comes closest to ``reference_q`` (N, 6), within the limits (module
    docstring). ``follow="commands"``: the commands closest to ``reference_q`` as commands whose
    motion keeps the limits (a command stream projected onto them)."""
    if follow not in ("motion", "commands"):
        raise PercussionGymError(f"follow must be 'motion' or 'commands', got {follow!r}")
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
        P, q, A, b, n_zero = _joint_qp(controller, j, r[:, j], v[j], a_max[j], follow)
        cones = [clarabel.ZeroConeT(n_zero), clarabel.NonnegativeConeT(A.shape[0] - n_zero)]
        solution = clarabel.DefaultSolver(P, q, A, b, cones, settings).solve()
        if str(solution.status) not in ("Solved", "AlmostSolved"):
            raise PercussionGymError(f"model inversion: joint {j}'s QP is {solution.status} "
                                     "(the limits leave no command that follows the reference)")
        out[:, j] = np.asarray(solution.x)[: r.shape[0]]
    return out


def _joint_qp(controller: ServojController, j: int, r: np.ndarray, v: float, a_max: float, follow: str = "motion"):
    """Joint ``j``'s QP in Clarabel's form (½xᵀPx + qᵀx, Ax + s = b, s in the zero cone for
    the first ``n_zero`` rows, nonnegative after), sparse and banded: x = (c_0..c_(N−1),
    a_0..a_(N−1), q_1..q_N, q̇_1..q̇_N, e_0..e_(N−1)), the model's recursion (controller._run) as equalities,
    its delay lines' present contents (the joints already read, the commands in transport) as constants."""
    import scipy.sparse as sparse

    p = controller.params
    n, h = r.size, p.period_s
    K, T, lag, m = p.stiffness[j], p.model_lookahead_s[j], int(p.loop_cycles[j]), p.command_cycles
    C, A_, Q, D, E = 0, n, 2 * n, 3 * n, 4 * n  # where each block of x starts (q_k, q̇_k for k >= 1 at Q + k - 1, D + k - 1)
    k = np.arange(n)
    ring_q = lambda offset: controller._seen_q[(controller._now + offset) % controller._depth, j]  # noqa: E731
    ring_qd = lambda offset: controller._seen_qd[(controller._now + offset) % controller._depth, j]  # noqa: E731
    rows, cols, vals = [], [], []

    def put(row, col, val) -> None:
        row, col = np.broadcast_arrays(np.asarray(row), np.asarray(col))
        rows.append(row.ravel()), cols.append(col.ravel())
        vals.append(np.broadcast_to(np.asarray(val, dtype=np.float64), row.shape).ravel())

    # rows 2k, 2k + 1: q_(k+1) = q_k + h q̇_k + h²/2 a_k;  q̇_(k+1) = q̇_k + h a_k (q_0, q̇_0: the present reading)
    later = k[1:]
    put(2 * k, Q + k, 1.0), put(2 * k, A_ + k, -0.5 * h * h), put(2 * later, Q + later - 1, -1.0)
    put(2 * later, D + later - 1, -h)
    put(2 * k + 1, D + k, 1.0), put(2 * k + 1, A_ + k, -h), put(2 * later + 1, D + later - 1, -1.0)
    rhs_dynamics = np.zeros(2 * n)
    rhs_dynamics[0], rhs_dynamics[1] = float(ring_q(0)) + h * float(ring_qd(0)), float(ring_qd(0))
    # rows 2n + k: a_k = K (c_(k-m) - q_(k-lag) - T q̇_(k-lag)), the joints read before now and the
    # commands still in transport as constants
    row = 2 * n + k
    put(row, A_ + k, 1.0)
    seen = k - lag >= 1
    put(row[seen], Q + k[seen] - lag - 1, K), put(row[seen], D + k[seen] - lag - 1, K * T)
    q_const = np.where(seen, 0.0, [float(ring_q(i)) if i <= 0 else 0.0 for i in k - lag])
    d_const = np.where(seen, 0.0, [float(ring_qd(i)) if i <= 0 else 0.0 for i in k - lag])
    sent = k - m >= 0
    put(row[sent], C + k[sent] - m, -K)
    queued = controller._in_transport
    command_const = np.array([0.0 if i >= m else float(queued[i][j]) for i in k])
    rhs_accel = K * command_const - K * q_const - K * T * d_const
    n_zero = 3 * n
    # rows 3n + 5k ... + 4: |c_k - c_(k-1)| <= v h (c_(-1): the last command sent);  |a_k| <= a_max + e_k, e_k >= 0
    previous = float(controller.last_command()[j])
    base = n_zero + 5 * k
    put(base, C + k, 1.0), put(base[1:], C + later - 1, -1.0)
    put(base + 1, C + k, -1.0), put(base[1:] + 1, C + later - 1, 1.0)
    put(base + 2, A_ + k, 1.0), put(base + 2, E + k, -1.0)
    put(base + 3, A_ + k, -1.0), put(base + 3, E + k, -1.0)
    put(base + 4, E + k, -1.0)
    first_step = np.zeros(n)
    first_step[0] = previous
    rhs_limits = np.column_stack([v * h + first_step, v * h - first_step, np.full(n, a_max), np.full(n, a_max),
                                  np.zeros(n)]).ravel()
    rhs = np.concatenate([rhs_dynamics, rhs_accel, rhs_limits])
    row = rhs.size
    rows, cols, vals = np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
    A = sparse.csc_matrix((vals, (rows, cols)), shape=(row, 5 * n))
    # the objective: sum (q_k - r_k)^2 + rho sum (c_k - c_(k-1))^2 (c_(-1) the last command sent)
    diff = sparse.diags([np.ones(n), -np.ones(n - 1)], [0, -1], shape=(n, n), format="csc")
    first = np.zeros(n)
    first[0] = previous
    on_commands = follow == "commands"  # the tracking term on the commands, not the motion
    P = sparse.block_diag([2.0 * SMOOTH_WEIGHT * (diff.T @ diff) + (2.0 * sparse.identity(n) if on_commands else 0.0),
                           sparse.csc_matrix((n, n)), sparse.csc_matrix((n, n)) if on_commands else 2.0 * sparse.identity(n),
                           sparse.csc_matrix((2 * n, 2 * n))], format="csc")
    q = np.concatenate([-2.0 * SMOOTH_WEIGHT * (diff.T @ first) - (2.0 * r if on_commands else 0.0), np.zeros(n),
                        np.zeros(n) if on_commands else -2.0 * r, np.zeros(n), np.full(n, ACCEL_EXCESS_WEIGHT)])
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


def motion_within_limits(controller: ServojController, commands: np.ndarray, accel_limits_rad_s2) -> bool:
    """Whether the motion ``commands`` (N, 6) make from ``controller``'s state (left unchanged)
    keeps every joint's acceleration within its limit."""
    played = copy.deepcopy(controller)
    _, _, accels = played._run(np.asarray(commands, dtype=np.float64))
    return bool(np.all(np.abs(accels) <= np.asarray(accel_limits_rad_s2, dtype=np.float64)))
