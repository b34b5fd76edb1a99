"""One continuous joint path for a timed pose sequence: the closed-form IK's branches
(:func:`percussion_gym.robot.kinematics.ik_all`) chained by nearest branch, with the
wrist singularity's q6 held, unwrapped within the joint ranges and checked by FK."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from percussion_gym.errors import KinematicsError, UnreachablePoseError
from percussion_gym.robot import ur3
from percussion_gym.robot.kinematics import (
    D6,
    WRIST_SINGULAR_EPS,
    _angle_234,
    _as_joints,
    _as_transforms,
    _frame4,
    _ik_core,
    _planar,
    conditioning,
    fk,
    wrap_angle,
)

__all__ = ["IKResult", "solve_trajectory"]

_TWO_PI = 2.0 * math.pi
_TIE_RAD2 = 1e-12  # squared joint distances closer than this are a tie (rad²)


@dataclass(frozen=True)
class IKResult:
    """One continuous joint path for a timed pose sequence (see :func:`solve_trajectory`).

    Attributes
    ----------
    q : (N, 6) joint angles, rad, unwrapped (continuous) and within the joint ranges;
        NaN at unreachable samples.
    branch : (N,) index into :data:`BRANCH_NAMES` of the chosen branch, −1 if unreachable.
    reachable : (N,) at least one branch reaches the pose.
    wrist_singular : (N,) the chosen branch is at the wrist singularity (q6 held).
    branch_switches : sample indices where the branch differs from the previous
        reachable sample's. Crossing a singularity changes the label continuously;
        anywhere else a switch is a jump in joint space: check ``max_joint_step_rad``.
    q6_jumps : sample indices inside a wrist-singular stretch where the held q6 could
        not be kept (holding it would take frame 4 out of reach): q6 and q2..q4 jump.
    range_wraps : (K, 2) int [sample, joint] where a joint had to jump by 2π to stay
        within its range (the path winds more than the range allows): a discontinuity.
    position_error_m, rotation_error_rad : (N,) |FK(q) − T| per sample (NaN where
        unreachable); rotation error is the geodesic angle.
    max_joint_step_rad : (6,) largest |Δq| between consecutive reachable samples.
    """

    q: np.ndarray
    branch: np.ndarray
    reachable: np.ndarray
    wrist_singular: np.ndarray
    branch_switches: np.ndarray
    q6_jumps: np.ndarray
    range_wraps: np.ndarray
    position_error_m: np.ndarray
    rotation_error_rad: np.ndarray
    max_joint_step_rad: np.ndarray

    @property
    def max_position_error_m(self) -> float:
        """Largest FK position error over reachable samples, m (0 if none)."""
        err = self.position_error_m[self.reachable]
        return float(err.max()) if err.size else 0.0

    @property
    def max_rotation_error_rad(self) -> float:
        """Largest FK rotation error (geodesic angle) over reachable samples, rad."""
        err = self.rotation_error_rad[self.reachable]
        return float(err.max()) if err.size else 0.0

    @property
    def all_reachable(self) -> bool:
        return bool(self.reachable.all())

    def unreachable_ranges(self, t) -> list[list[float]]:
        """Time ranges ``[[start_s, end_s], ...]`` of the runs of unreachable samples
        (times of the first and last unreachable sample of each run)."""
        t = np.asarray(t, dtype=np.float64)
        if t.shape != self.reachable.shape:
            raise KinematicsError(f"t must have shape {self.reachable.shape} (one time per pose), got {t.shape}")
        bad = (~self.reachable).astype(np.int8)
        edges = np.diff(np.concatenate([[0], bad, [0]]))
        starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
        return [[float(t[a]), float(t[b])] for a, b in zip(starts, stops)]

    def check_reachable(self, t=None) -> IKResult:
        """Return self, or raise :class:`UnreachablePoseError` naming the unreachable
        samples (and their time ranges when ``t`` is given)."""
        if self.all_reachable:
            return self
        bad = np.flatnonzero(~self.reachable)
        where = f"{bad.size} of {self.reachable.size} poses, first at sample {bad[0]}"
        if t is not None:
            ranges = self.unreachable_ranges(t)
            shown = ", ".join(f"[{a:.3f}, {b:.3f}] s" for a, b in ranges[:5])
            where += f"; time ranges {shown}{' ...' if len(ranges) > 5 else ''}"
        raise UnreachablePoseError(f"the UR3 cannot reach {where} (no IK branch within reach)")


def _check_ranges(joint_ranges) -> np.ndarray:
    ranges = np.asarray(joint_ranges, dtype=np.float64)
    if ranges.shape != (ur3.N_JOINTS, 2) or not np.isfinite(ranges).all():
        raise KinematicsError(f"joint_ranges must be a finite (6, 2) array of [lower, upper] rad, got {ranges.shape}")
    narrow = np.flatnonzero(ranges[:, 1] - ranges[:, 0] < _TWO_PI)
    if narrow.size:
        j = int(narrow[0])
        raise KinematicsError(
            f"joint_ranges of {ur3.JOINT_NAMES[j]} spans {ranges[j, 1] - ranges[j, 0]:.4g} rad; the solver needs "
            "at least 2π so that every angle has an equivalent within range"
        )
    return ranges


def _into_range(q: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Shift each angle by multiples of 2π into [lo, hi] (assumes hi − lo ≥ 2π)."""
    q = np.where(q > hi, q - _TWO_PI * np.ceil((q - hi) / _TWO_PI), q)
    return np.where(q < lo, q + _TWO_PI * np.ceil((lo - q) / _TWO_PI), q)


def _resolve_with_q6(T, cand, rows, branches, q6):
    """q2..q4 of the (sample, branch) entries re-solved for a given q6 (q1, q5 kept):
    (K, 3) and the entries' validity (K,)."""
    Ts = T[rows]
    q1, q5 = cand[rows, branches, 0], cand[rows, branches, 4]
    x6, y6, z6 = Ts[:, :3, 0], Ts[:, :3, 1], Ts[:, :3, 2]
    s1, c1 = np.sin(q1), np.cos(q1)
    p4, x4 = _frame4(Ts[:, :3, 3] - D6 * z6, x6, y6, z6, np.sin(q5), np.cos(q5), np.sin(q6), np.cos(q6))
    q2, q3, q4, ok = _planar(p4, _angle_234(x4, s1, c1), s1, c1)
    elbow = branches & 1
    pick = np.arange(rows.size)
    return np.stack([q2[pick, elbow], q3[pick, elbow], q4[pick, elbow]], axis=-1), ok


def _hold_singular_q6(T, cand, valid, singular, q6_seed):
    """Keep q6 through the wrist singularity, per branch: every run of consecutive
    singular samples of a branch takes the q6 of that branch's last non-singular
    sample (else ``q6_seed``, else its own first raw q6), and q2..q4 are re-solved for
    it. Where the held q6 leaves the branch's reach (frame 4's origin moves with q6),
    that sample keeps its raw solution and the rest of the run holds the raw q6 from
    there: a forced jump, returned as a (R, 8) mask. Modifies ``cand`` in place.
    Vectorised over all runs; one pass per forced jump within a run."""
    R = cand.shape[0]
    jumps = np.zeros_like(singular)
    branches, rows = np.nonzero(singular.T)  # branch-major, samples ascending
    if rows.size == 0:
        return jumps
    regular = valid & ~singular
    last = np.where(regular, np.arange(R)[:, None], -1)
    np.maximum.accumulate(last, axis=0, out=last)
    start = np.ones(rows.size, dtype=bool)
    start[1:] = (branches[1:] != branches[:-1]) | (rows[1:] != rows[:-1] + 1)
    run = np.cumsum(start) - 1
    first = np.flatnonzero(start)  # entry index of each run's first sample
    src = last[rows[first], branches[first]]
    raw_q6 = cand[rows, branches, 5].copy()
    seed = np.where(src >= 0, cand[np.maximum(src, 0), branches[first], 5], raw_q6[first] if q6_seed is None else q6_seed)
    q6 = seed[run]
    pending = np.arange(rows.size)
    while pending.size:
        new, ok = _resolve_with_q6(T, cand, rows[pending], branches[pending], q6[pending])
        # the first failure of each run: entries before it are accepted; it keeps its raw
        # solution; the entries after it are solved again holding its raw q6
        fail_runs, fail_at = np.unique(run[pending[~ok]], return_index=True)
        first_fail = np.full(run[-1] + 1, rows.size)
        first_fail[fail_runs] = pending[~ok][fail_at]
        limit = first_fail[run[pending]]
        accept = pending < limit
        entries = pending[accept]
        cand[rows[entries], branches[entries], 1:4] = wrap_angle(new[accept])
        cand[rows[entries], branches[entries], 5] = wrap_angle(q6[entries])
        failed = first_fail[fail_runs]
        jumps[rows[failed], branches[failed]] = True
        pending = pending[pending > limit]
        q6[pending] = raw_q6[first_fail[run[pending]]]
    return jumps


def _carry_branches(cand: np.ndarray, valid: np.ndarray, first: int) -> np.ndarray:
    """Branch per sample by continuity: sample k takes the valid branch b nearest to the
    previous sample's choice a, distance Σ_j wrap(q[k,b,j] − q[k-1,a,j])² (the squared
    joint distance after unwrapping each joint toward the previous value).

    Speculative blocks keep it vectorised: assuming the branch stays ``a`` over a
    block, the distances from ``q[k-1, a]`` to all 8 branches of every sample k in the
    block are one array operation; the block is accepted up to the first sample whose
    nearest branch is not ``a``, where the carry switches and a new (short, then
    doubling) block starts. Exactly the sequential argmin (ties within ``_TIE_RAD2``
    keep the current branch), at ~8×6 operations per sample.
    """
    R = cand.shape[0]
    chosen = np.empty(R, dtype=np.intp)
    chosen[0] = first
    filled = np.where(valid[..., None], cand, 0.0)
    penalty = np.where(valid, 0.0, np.inf)
    a, i, block = first, 0, 64
    while i < R - 1:
        stop = min(R - 1, i + block)
        prev = filled[i:stop, a, :]  # (n, 6): the carried branch at samples i .. stop-1
        d = np.abs(filled[i + 1 : stop + 1] - prev[:, None, :])  # (n, 8, 6) toward samples i+1 .. stop
        np.minimum(d, _TWO_PI - d, out=d)  # |wrap(Δ)| for Δ in (−2π, 2π)
        dist = np.einsum("kbj,kbj->kb", d, d) + penalty[i + 1 : stop + 1]
        best = dist.argmin(axis=-1)
        rows = np.arange(stop - i)
        # switch only for a strictly nearer branch: duplicates (e.g. both wrist bits at
        # q5 = 0, both elbow bits stretched) keep the current label
        moved = np.flatnonzero(dist[rows, a] > dist[rows, best] + _TIE_RAD2)
        if moved.size == 0:
            chosen[i + 1 : stop + 1] = a
            i, block = stop, min(4 * block, 4096)
            continue
        m = int(moved[0])
        chosen[i + 1 : i + 1 + m] = a
        a = int(best[m])
        chosen[i + 1 + m] = a
        i, block = i + 1 + m, 64
    return chosen


def _fit_ranges(path: np.ndarray, lo: np.ndarray, hi: np.ndarray, anchored: bool):
    """Put each joint's continuous path within [lo, hi]: by one 2π·k shift when the
    path fits (only if not ``anchored`` to q_start), else by 2π jumps where it would
    leave the range. Returns the path and the [sample, joint] jumps."""
    wraps = []
    for j in range(path.shape[1]):
        col = path[:, j]
        if col.min() >= lo[j] and col.max() <= hi[j]:
            continue
        if not anchored:
            k_lo = math.ceil((lo[j] - col.min()) / _TWO_PI)
            k_hi = math.floor((hi[j] - col.max()) / _TWO_PI)
            if k_lo <= k_hi:
                path[:, j] = col + _TWO_PI * min(max(0, k_lo), k_hi)
                continue
        values = col.tolist()
        offset = 0.0
        for i, v in enumerate(values):
            shifted = v + offset
            if shifted > hi[j] or shifted < lo[j]:
                step = -_TWO_PI if shifted > hi[j] else _TWO_PI
                while not lo[j] <= shifted <= hi[j]:
                    offset += step
                    shifted += step
                if i:
                    wraps.append((i, j))
            values[i] = shifted
        path[:, j] = values
    return path, np.array(wraps, dtype=np.intp).reshape(-1, 2)


def _rotation_angle(Ra: np.ndarray, Rb: np.ndarray) -> np.ndarray:
    """Geodesic angle between rotations, accurate near 0: ‖Ra − Rb‖_F = 2√2 |sin(θ/2)|."""
    chord = np.linalg.norm(Ra - Rb, axis=(-2, -1)) / (2.0 * math.sqrt(2.0))
    return 2.0 * np.arcsin(np.minimum(chord, 1.0))


def solve_trajectory(
    T,
    q_start=None,
    *,
    joint_ranges=ur3.JOINT_RANGES_RAD,
    wrist_eps: float = WRIST_SINGULAR_EPS,
) -> IKResult:
    """One continuous joint path for the timed flange poses T (N, 4, 4).

    1. :func:`ik_all` once for all samples (vectorised).
    2. Wrist singularity: every run of samples where a branch is flagged singular
       keeps the q6 of that branch's last non-singular sample (or q_start's q6, or
       the run's first raw q6) and q2..q4 are re-solved for it, so that the arm
       absorbs the rotation (q2+q3+q4 + q6 at q5 ≈ 0, q2+q3+q4 − q6 at q5 ≈ π, is what
       the pose fixes). Where holding would take frame 4 out of reach, q6 jumps to
       the raw solution and is held from there (``q6_jumps``).
    3. Branch choice by continuity: the first reachable sample takes the valid branch
       nearest to ``q_start`` or, without it, the one with the best
       :func:`conditioning` (|sin q5|·|sin q3|, ties to the lower index); every later
       reachable sample the valid branch nearest (Σ_j of the squared joint differences
       after unwrapping each joint toward the previous value) to the previous reachable
       sample's choice; exact ties keep the branch. Vectorised in speculative blocks
       (see ``_carry_branches``); the Python loop runs once per block.
    4. Unwrapping: each joint continues from the previous sample (from q_start for the
       first one); without q_start, each joint's path is shifted by one 2π·k (k nearest
       0) if needed to fit ``joint_ranges``; when it cannot fit, it jumps by 2π where
       it would leave its range (recorded in ``range_wraps``).
    5. FK of the result against T, per sample (``position_error_m``,
       ``rotation_error_rad``): the check that nothing is silently wrong.

    Unreachable samples (no valid branch) get NaN joints, branch −1 and
    ``reachable`` False; the path continues across them from the last reachable sample.
    """
    T = _as_transforms(T)
    if T.ndim != 3 or T.shape[0] == 0:
        raise KinematicsError(f"T must be a sequence of flange poses (N, 4, 4) with N ≥ 1, got {T.shape}")
    ranges = _check_ranges(joint_ranges)
    lo, hi = ranges[:, 0], ranges[:, 1]
    if q_start is not None:
        q_start = _as_joints(q_start, "q_start")
        if q_start.shape != (6,):
            raise KinematicsError(f"q_start must have shape (6,), got {q_start.shape}")
        outside = np.flatnonzero((q_start < lo) | (q_start > hi))
        if outside.size:
            j = int(outside[0])
            raise KinematicsError(
                f"q_start {ur3.JOINT_NAMES[j]} = {q_start[j]:.4g} rad is outside its range [{lo[j]:.4g}, {hi[j]:.4g}]"
            )

    N = T.shape[0]
    sol, valid, singular = _ik_core(T, float(wrist_eps))
    reachable = valid.any(axis=1)
    idx = np.flatnonzero(reachable)
    q_out = np.full((N, 6), np.nan)
    branch_out = np.full(N, -1, dtype=np.intp)
    singular_out = np.zeros(N, dtype=bool)
    pos_err = np.full(N, np.nan)
    rot_err = np.full(N, np.nan)
    if idx.size == 0:
        none = np.zeros(0, np.intp)
        return IKResult(q_out, branch_out, reachable, singular_out, none, none, none.reshape(0, 2), pos_err, rot_err,
                        np.zeros(6))

    if idx.size == N:  # everything reachable: no copies (sol is ours to modify)
        Tr, cand, ok, sing = T, sol, valid, singular
    else:
        Tr, cand, ok, sing = T[idx], sol[idx], valid[idx], singular[idx]
    q6_jump = np.zeros_like(sing)
    if sing.any():
        q6_jump = _hold_singular_q6(Tr, cand, ok, sing, None if q_start is None else float(wrap_angle(q_start[5])))

    # branch choice: first sample, then argmin carry
    if q_start is not None:
        d = wrap_angle(cand[0] - q_start)
        first_score = np.where(ok[0], (d * d).sum(axis=1), np.inf)
        b = int(np.argmin(first_score))
    else:
        score = np.where(ok[0], conditioning(np.where(ok[0, :, None], cand[0], 0.0)), -np.inf)
        b = int(np.argmax(score))
    branch = _carry_branches(cand, ok, b)
    path_w = cand[np.arange(idx.size), branch]  # wrapped (R, 6)

    # unwrap: continue every joint from the previous sample (and from q_start)
    start = path_w[0] if q_start is None else path_w[0] + _TWO_PI * np.round((q_start - path_w[0]) / _TWO_PI)
    steps = wrap_angle(np.diff(path_w, axis=0))
    path = start + np.concatenate([np.zeros((1, 6)), np.cumsum(steps, axis=0)])
    path = path_w + _TWO_PI * np.round((path - path_w) / _TWO_PI)  # exact multiples of 2π from the IK values
    path, wraps = _fit_ranges(path, lo, hi, anchored=q_start is not None)

    T_fk = fk(path)
    q_out[idx] = path
    branch_out[idx] = branch
    singular_out[idx] = sing[np.arange(idx.size), branch]
    pos_err[idx] = np.linalg.norm(T_fk[:, :3, 3] - Tr[:, :3, 3], axis=1)
    rot_err[idx] = _rotation_angle(T_fk[:, :3, :3], Tr[:, :3, :3])
    switches = idx[1:][branch[1:] != branch[:-1]]
    if wraps.size:
        wraps[:, 0] = idx[wraps[:, 0]]
    max_step = np.abs(np.diff(path, axis=0)).max(axis=0) if idx.size > 1 else np.zeros(6)
    jumps = idx[q6_jump[np.arange(idx.size), branch]]
    return IKResult(q_out, branch_out, reachable, singular_out, switches, jumps, wraps, pos_err, rot_err, max_step)
