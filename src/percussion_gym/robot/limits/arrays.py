"""Input checks and finite differences shared by the limit stages and metrics."""

from __future__ import annotations

import numpy as np

from percussion_gym.errors import KinematicsError

UNIFORM_DT_RTOL = 1e-6  # enforce_limits_qp: largest relative spread of the time steps accepted as uniform


# --------------------------------------------------------------------------- validation


def _float_array(value, name: str) -> np.ndarray:
    try:
        return np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise KinematicsError(f"{name} must be an array of real numbers: {exc}") from None


def _as_times(t_s, name: str = "t_s", min_samples: int = 2) -> np.ndarray:
    t = _float_array(t_s, name)
    if t.ndim != 1:
        raise KinematicsError(f"{name} must be a 1-D array of times in seconds, got shape {t.shape}")
    if t.size < min_samples:
        raise KinematicsError(f"{name} needs at least {min_samples} samples, got {t.size}")
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        raise KinematicsError(f"{name}[{bad[0]}] is {t[bad[0]]}: times must be finite")
    steps = np.diff(t)
    bad = np.flatnonzero(steps <= 0)
    if bad.size:
        i = bad[0]
        raise KinematicsError(
            f"{name} must be strictly increasing: {name}[{i + 1}] = {t[i + 1]!r} s follows {name}[{i}] = {t[i]!r} s"
        )
    return t


def _as_joints(q, n_samples: int | None, name: str = "q", min_samples: int = 1) -> np.ndarray:
    x = _float_array(q, name)
    if x.ndim != 2:
        raise KinematicsError(f"{name} must be a 2-D array (samples, joints) in radians, got shape {x.shape}")
    if n_samples is not None and x.shape[0] != n_samples:
        raise KinematicsError(f"{name} has {x.shape[0]} samples but the times have {n_samples}")
    if x.shape[0] < min_samples or x.shape[1] < 1:
        raise KinematicsError(f"{name} needs at least {min_samples} samples and one joint, got shape {x.shape}")
    bad = np.argwhere(~np.isfinite(x))
    if bad.size:
        k, j = bad[0]
        raise KinematicsError(f"{name}[{k}, {j}] (sample {k}, joint {j}) is {x[k, j]}: joint angles must be finite")
    return x


def _as_limit(value, n_joints: int, name: str, unit: str) -> np.ndarray:
    limit = _float_array(value, name)
    if limit.ndim > 1 or (limit.ndim == 1 and limit.size not in (1, n_joints)):
        raise KinematicsError(f"{name} must be a scalar or one value per joint ({n_joints}), got shape {limit.shape} ({unit})")
    limit = np.broadcast_to(limit.reshape(-1), (n_joints,)).copy()
    bad = np.flatnonzero(~(np.isfinite(limit) & (limit > 0)))
    if bad.size:
        j = bad[0]
        raise KinematicsError(
            f"{name} for joint {j} is {limit[j]} {unit}: limits must be finite and > 0 (no motion is possible otherwise)"
        )
    return limit


def _uniform_dt(t: np.ndarray) -> float:
    """The mean step of a grid uniform to ``UNIFORM_DT_RTOL``, else a KinematicsError."""
    steps = np.diff(t)
    dt = (t[-1] - t[0]) / (t.size - 1)
    spread = np.abs(steps - dt).max() / dt
    if spread > UNIFORM_DT_RTOL:
        k = int(np.argmax(np.abs(steps - dt)))
        raise KinematicsError(
            f"t_s must be uniformly spaced for enforce_limits_qp: step {k} is {steps[k]!r} s, mean step {dt!r} s "
            f"(relative spread {spread:.2g} > {UNIFORM_DT_RTOL:g}); resample first, e.g. with resample_trajectory"
        )
    return float(dt)


# --------------------------------------------------------------------------- finite differences


def _segment_speeds(t: np.ndarray, q: np.ndarray) -> np.ndarray:
    """|q_{k+1} − q_k| / h_k, shape (N−1, J) (h_k = the mean step on a uniform grid)."""
    if _is_uniform(t):
        return np.abs(np.diff(q, axis=0)) / ((t[-1] - t[0]) / (t.size - 1))
    return np.abs(np.diff(q, axis=0)) / np.diff(t)[:, None]


def _is_uniform(t: np.ndarray) -> bool:
    steps = np.diff(t)
    dt = (t[-1] - t[0]) / (t.size - 1)
    return bool(np.abs(steps - dt).max() <= UNIFORM_DT_RTOL * dt)


def _central_velocity(t: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Central differences (one-sided at the ends). On a uniform grid with the mean step
    (so rounding of large times does not enter), else :func:`numpy.gradient`."""
    if _is_uniform(t):
        dt = (t[-1] - t[0]) / (t.size - 1)
        v = np.empty_like(q)
        v[1:-1] = (q[2:] - q[:-2]) / (2.0 * dt)
        v[0] = (q[1] - q[0]) / dt
        v[-1] = (q[-1] - q[-2]) / dt
        return v
    return np.gradient(q, t, axis=0, edge_order=1)


def _acceleration(t: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Three-point second derivative at the interior samples, shape (N−2, J): Δ²q/dt² on
    a uniform grid (mean step), the non-uniform three-point formula otherwise."""
    if _is_uniform(t):
        dt = (t[-1] - t[0]) / (t.size - 1)
        return np.diff(q, n=2, axis=0) / (dt * dt)
    h = np.diff(t)
    slope = np.diff(q, axis=0) / h[:, None]
    return 2.0 * np.diff(slope, axis=0) / (h[1:] + h[:-1])[:, None]
