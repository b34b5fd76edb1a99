"""The percussion paper's limit handling: a moving-average filter, then removal of the
waypoints that violate the joint speed limit."""

from __future__ import annotations

import numpy as np

from percussion_gym.errors import KinematicsError
from percussion_gym.robot.limits.arrays import _as_joints, _as_limit, _as_times
from percussion_gym.robot.ur3 import (
    MAX_JOINT_SPEED_RAD_S,
)

# --------------------------------------------------------------------------- the paper's filter


def moving_average(q, window: int) -> np.ndarray:
    """The paper's moving-average filter: per joint, the mean of ``window`` samples
    centred on each sample (``window`` odd, in samples).

    Ends: *shrinking symmetric windows*. Sample ``k`` averages ``q[k−h_k : k+h_k+1]``
    with ``h_k = min((window − 1)/2, k, N−1−k)``, so the output has the input's length,
    is not shifted in time, keeps both end samples, and reproduces constants and
    straight lines exactly everywhere (a symmetric mean of a line is the line). In the
    interior the filter is the boxcar, whose frequency response is real (zero phase)::

        H(f) = sin(π f W / f_s) / (W sin(π f / f_s)),   W = window, f_s = sample rate

    (first zero at f_s / W; at a 3 Hz shake sampled at 300 Hz, W = 31 passes 85 %).
    Vectorised with one cumulative sum (taken about the first sample to limit rounding).
    """
    x = _as_joints(q, None)
    if isinstance(window, bool) or not isinstance(window, (int, np.integer)):
        raise KinematicsError(f"window must be an odd number of samples (int), got {window!r}")
    window = int(window)
    if window < 1 or window % 2 == 0:
        raise KinematicsError(f"window must be an odd number of samples ≥ 1, got {window}")
    n = x.shape[0]
    if window > n:
        raise KinematicsError(f"window of {window} samples is longer than the trajectory ({n} samples)")
    if window == 1:
        return x.copy()
    k = np.arange(n)
    half = np.minimum((window - 1) // 2, np.minimum(k, n - 1 - k))
    centred = x - x[0]
    csum = np.concatenate([np.zeros((1, x.shape[1])), np.cumsum(centred, axis=0)])
    out = x[0] + (csum[k + half + 1] - csum[k - half]) / (2 * half + 1)[:, None]
    out[[0, -1]] = x[[0, -1]]  # one-sample windows: exactly the samples (no cumsum rounding)
    return out


# --------------------------------------------------------------------------- the paper's waypoint removal


def remove_velocity_violations(t_s, q, v_max=MAX_JOINT_SPEED_RAD_S) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The paper's last step: remove waypoints that violate the joint speed limit.

    Rule (greedy, forward, in one pass): the first waypoint is kept; each following
    waypoint ``i`` is compared with the *last kept* waypoint ``p`` and removed if, for
    any joint, ``|q_i − q_p| > v_max · (t_i − t_p)``, i.e. its finite-difference speed
    to the previous kept waypoint exceeds the limit; otherwise it is kept and becomes
    ``p``. Later waypoints are thus tested against the same ``p`` until one is reachable.

    Guarantee: every pair of consecutive *kept* waypoints satisfies the speed limit
    (by construction; ties at the limit are kept). Nothing more: the kept waypoints keep
    their original times, so the robot, interpolating between them, covers a chord of
    the original curve in the time of the removed stretch — slower than the original
    there, with the shape between them lost (amplitude cut at the fastest parts);
    interpolating splines may overshoot the segment speeds, and accelerations are not
    bounded at all (the chords meet at kinks). If no waypoint after some ``p`` is
    reachable, all of them are removed and the trajectory ends early at ``t_s[p]``.

    Returns ``(t_kept_s, q_kept, removed)``: the kept times and configurations and the
    (sorted) indices of the removed waypoints. Vectorised per run of kept waypoints:
    the Python loop runs once per removal event, not per sample.
    """
    t = _as_times(t_s, min_samples=1)
    x = _as_joints(q, t.size)
    v = _as_limit(v_max, x.shape[1], "v_max", "rad/s")
    n = t.size
    step_ok = np.all(np.abs(np.diff(x, axis=0)) <= v * np.diff(t)[:, None], axis=1)  # pair (i, i+1) within limits
    bad_steps = np.flatnonzero(~step_ok)
    keep = np.zeros(n, dtype=bool)
    last = 0
    chunk = 64
    while True:
        # run of consecutive acceptable steps from `last`: all kept
        j = np.searchsorted(bad_steps, last)
        run_end = int(bad_steps[j]) if j < bad_steps.size else n - 1
        keep[last : run_end + 1] = True
        last = run_end
        if last >= n - 1:
            break
        # step (last, last+1) violates: find the first later waypoint reachable from `last`
        start = last + 1
        nxt = -1
        while start < n:
            stop = min(n, start + chunk)
            cand = np.arange(start, stop)
            ok = np.all(np.abs(x[cand] - x[last]) <= v * (t[cand] - t[last])[:, None], axis=1)
            if ok.any():
                nxt = int(cand[np.argmax(ok)])
                break
            start = stop
        if nxt < 0:
            break
        keep[nxt] = True
        last = nxt
        if last >= n - 1:
            break
    return t[keep].copy(), x[keep].copy(), np.flatnonzero(~keep)
