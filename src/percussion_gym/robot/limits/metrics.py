"""Metrics for comparing limit stages: limit ratios, joint deviation, timing distortion,
resampling onto another clock."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from percussion_gym.errors import KinematicsError
from percussion_gym.robot.limits.arrays import _acceleration, _as_joints, _as_limit, _as_times, _central_velocity, _float_array
from percussion_gym.robot.ur3 import (
    DEFAULT_MAX_JOINT_ACCEL_RAD_S2,
    MAX_JOINT_SPEED_RAD_S,
)

# --------------------------------------------------------------------------- metrics


def limit_ratios(
    t_s, q, v_max=MAX_JOINT_SPEED_RAD_S, a_max=DEFAULT_MAX_JOINT_ACCEL_RAD_S2, *, per_joint: bool = False
):
    """``(max |q̇| / v_max, max |q̈| / a_max)`` over samples (and joints unless
    ``per_joint``, which returns two (J,) arrays). ``q̇``: central differences
    (``(q_{k+1} − q_{k−1})/2dt`` on a uniform grid, :func:`numpy.gradient` otherwise;
    one-sided at the ends); ``q̈``: three-point second differences at the interior
    samples (``Δ²q/dt²`` on a uniform grid) — see the module notes. A ratio ≤ 1 means
    the limit holds; for the QP's output both are ≤ 1 (central velocities average two
    bounded steps). Sampled at f_s, a sine ``A sin(ωt)`` gives
    ``A ω · sin(ωh)/(ωh) / v_max`` (h = 1/f_s) when a sample falls on a zero crossing.
    """
    t = _as_times(t_s, min_samples=3)
    x = _as_joints(q, t.size)
    v = _as_limit(v_max, x.shape[1], "v_max", "rad/s")
    a = _as_limit(a_max, x.shape[1], "a_max", "rad/s²")
    rv = np.abs(_central_velocity(t, x)).max(axis=0) / v
    ra = np.abs(_acceleration(t, x)).max(axis=0) / a
    if per_joint:
        return rv, ra
    return float(rv.max()), float(ra.max())


def joint_rms_deviation(q, q_ref, *, per_joint: bool = False):
    """Root-mean-square joint deviation ``sqrt(mean (q − q_ref)²)`` in rad, over all
    samples and joints (or per joint). Both arrays on the same time grid (see
    :func:`resample_trajectory` for one that is not)."""
    x = _as_joints(q, None)
    ref = _as_joints(q_ref, None, "q_ref")
    if x.shape != ref.shape:
        raise KinematicsError(f"q has shape {x.shape} but q_ref has {ref.shape}: resample onto one time grid first")
    sq = (x - ref) ** 2
    if per_joint:
        return np.sqrt(sq.mean(axis=0))
    return float(np.sqrt(sq.mean()))


def resample_trajectory(t_s, q, t_query_s) -> np.ndarray:
    """``q`` linearly interpolated at ``t_query_s`` (piecewise-linear motion between
    waypoints; held at the first/last waypoint outside ``t_s``: the robot waits)."""
    t = _as_times(t_s, min_samples=1)
    x = _as_joints(q, t.size)
    tq = _float_array(t_query_s, "t_query_s")
    if tq.ndim != 1 or not np.all(np.isfinite(tq)):
        raise KinematicsError(f"t_query_s must be a 1-D array of finite times, got shape {tq.shape}")
    return np.stack([np.interp(tq, t, x[:, j]) for j in range(x.shape[1])], axis=1)


@dataclass
class TimingDistortion:
    """How far the stroke reversals moved (see :func:`timing_distortion`)."""

    shifts_s: np.ndarray  # (B,) new − reference reversal time per beat, NaN where not found
    reference_times_s: np.ndarray  # (B,) the reference reversal each beat was attached to
    mean_abs_s: float  # mean |shift| over the beats found
    max_abs_s: float  # max |shift| over the beats found
    n_missing: int  # beats with no matching reversal within max_shift_s
    joint: int  # the joint whose reversals were used


DEFAULT_REVERSAL_THRESHOLD = 0.25  # timing_distortion: hysteresis, × the joint's 95th-percentile speed


def _reversals(t: np.ndarray, x: np.ndarray, threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """Stroke reversals of one joint: sign changes of its central velocity, with
    hysteresis. The velocity must swing from above ``+θ`` to below ``−θ`` (or back),
    θ = ``threshold`` × the trajectory's own 95th-percentile |q̇| — so noise and slow
    drift create no reversal, and a motion of reduced speed (limits!) keeps its own.
    The reversal time is the velocity zero crossing between the two swings (linear
    interpolation between samples; with several crossings there, from noise, the
    midpoint of the first and last). Returns (times, kind: +1 a maximum of the angle,
    −1 a minimum), sorted."""
    v = _central_velocity(t, x[:, None])[:, 0]
    theta = threshold * float(np.percentile(np.abs(v), 95))
    if theta <= 0.0:
        return np.zeros(0), np.zeros(0, dtype=int)
    strong = np.flatnonzero(np.abs(v) > theta)
    if strong.size < 2:
        return np.zeros(0), np.zeros(0, dtype=int)
    sign = np.sign(v[strong])
    flip = np.flatnonzero(sign[1:] != sign[:-1])  # strong[flip] old swing ends, strong[flip + 1] new one starts
    start, stop = strong[flip], strong[flip + 1]
    # zero crossings of v: between samples i and i + 1
    a, b = v[:-1], v[1:]
    cross = np.flatnonzero((a > 0) & (b <= 0) | (a < 0) & (b >= 0))
    with np.errstate(divide="ignore", invalid="ignore"):
        frac = np.where(a[cross] != b[cross], a[cross] / (a[cross] - b[cross]), 0.0)
    t_cross = t[cross] + frac * (t[cross + 1] - t[cross])
    first = np.searchsorted(cross, start)  # crossings with index in [start, stop)
    last = np.searchsorted(cross, stop) - 1
    times = 0.5 * (t_cross[first] + t_cross[last])
    kinds = np.where(sign[flip] > 0, 1, -1)
    return times, kinds


def timing_distortion(
    t_ref,
    q_ref,
    t_new,
    q_new,
    beat_times=None,
    *,
    joint: int | None = None,
    max_shift_s: float | None = None,
    threshold: float = DEFAULT_REVERSAL_THRESHOLD,
) -> TimingDistortion:
    """How far the beats move between a reference and a new joint trajectory.

    Definition: the seeds hit at the stroke reversals, where the shaking joint turns.
    ``joint`` (default: the *dominant* joint, the largest standard deviation of the
    reference's central velocity) is used on both trajectories. A reversal is a sign
    change of that joint's central velocity with hysteresis: the velocity swings from
    above +θ to below −θ (or back), θ = ``threshold`` (default 0.25) × the trajectory's
    own 95th-percentile speed — each trajectory its own, so a motion slowed by the limits
    keeps its reversals, while noise and slow drift create none. Its time is the
    velocity zero crossing between the swings (linear interpolation; central
    differences on each trajectory's own grid, which may be non-uniform: e.g. the kept
    waypoints of :func:`remove_velocity_violations`). Each beat time (default: every
    reversal of the reference) is attached to the reference reversal nearest to it; its
    match in the new trajectory is the reversal *of the same kind* (maximum ↔ maximum)
    nearest to that reference reversal within ``max_shift_s`` (default: the median
    interval between reference reversals, half a stroke period, so a beat cannot match
    the next stroke). Shift = ``t_new − t_ref`` of the matched reversals (positive:
    late); unmatched beats count in ``n_missing`` and are NaN in ``shifts_s``;
    ``mean_abs_s``/``max_abs_s`` are over the matched beats.
    """
    tr = _as_times(t_ref, "t_ref", min_samples=3)
    xr = _as_joints(q_ref, tr.size, "q_ref")
    tn = _as_times(t_new, "t_new", min_samples=3)
    xn = _as_joints(q_new, tn.size, "q_new")
    if xr.shape[1] != xn.shape[1]:
        raise KinematicsError(f"q_ref has {xr.shape[1]} joints but q_new has {xn.shape[1]}")
    if not (np.isfinite(threshold) and 0.0 < threshold < 1.0):
        raise KinematicsError(f"threshold must be in (0, 1), got {threshold}")
    if joint is None:
        joint = int(np.argmax(_central_velocity(tr, xr).std(axis=0)))
    elif not 0 <= joint < xr.shape[1]:
        raise KinematicsError(f"joint {joint} out of range for {xr.shape[1]} joints")
    ref_t, ref_d = _reversals(tr, xr[:, joint], threshold)
    if ref_t.size == 0:
        raise KinematicsError(f"the reference has no reversal on joint {joint}: nothing to time")
    new_t, new_d = _reversals(tn, xn[:, joint], threshold)
    if max_shift_s is None:
        max_shift_s = float(np.median(np.diff(ref_t))) if ref_t.size > 1 else float(tr[-1] - tr[0])
    elif not (np.isfinite(max_shift_s) and max_shift_s > 0):
        raise KinematicsError(f"max_shift_s must be finite and > 0, got {max_shift_s}")
    if beat_times is None:
        idx = np.arange(ref_t.size)
    else:
        beats = _float_array(beat_times, "beat_times").reshape(-1)
        if not np.all(np.isfinite(beats)):
            raise KinematicsError("beat_times must be finite times in seconds")
        idx = np.abs(beats[:, None] - ref_t[None, :]).argmin(axis=1)
    anchor_t, anchor_d = ref_t[idx], ref_d[idx]
    shifts = np.full(idx.size, np.nan)
    for d in (1, -1):
        cand = new_t[new_d == d]
        sel = np.flatnonzero(anchor_d == d)
        if cand.size == 0 or sel.size == 0:
            continue
        pos = np.clip(np.searchsorted(cand, anchor_t[sel]), 1, max(cand.size - 1, 1))
        left = cand[np.maximum(pos - 1, 0)]
        right = cand[np.minimum(pos, cand.size - 1)]
        dl, dr = left - anchor_t[sel], right - anchor_t[sel]
        best = np.where(np.abs(dl) <= np.abs(dr), dl, dr)
        shifts[sel] = np.where(np.abs(best) <= max_shift_s, best, np.nan)
    found = np.isfinite(shifts)
    mean_abs = float(np.abs(shifts[found]).mean()) if found.any() else float("nan")
    max_abs = float(np.abs(shifts[found]).max()) if found.any() else float("nan")
    return TimingDistortion(shifts, anchor_t, mean_abs, max_abs, int((~found).sum()), joint)
