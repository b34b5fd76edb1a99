"""The limit QP's constraint rows, banded: G0 (first differences over v·dt, second over
a·dt², interleaved by position so that G0 G0ᵀ has bandwidth 4) and its transpose, their
rounding level, the exact feasibility repairs, and LAPACK's banded Cholesky
(:mod:`percussion_gym.robot.limits.qp` solves with them)."""

from __future__ import annotations

import functools

import numpy as np
import scipy.sparse as sp
from scipy.linalg import LinAlgError
from scipy.linalg.lapack import dpbtrf, dpbtrs


def _g_rows(p: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """Scaled constraint rows of padded trajectories p (…, P), interleaved by position:
    row 2i = (p_{i+1} − p_i)/c1, row 2i+1 = (p_i − 2p_{i+1} + p_{i+2})/c2."""
    out = np.empty(p.shape[:-1] + (2 * p.shape[-1] - 3,))
    out[..., 0::2] = np.diff(p, axis=-1)
    out[..., 1::2] = np.diff(p, n=2, axis=-1)
    return out / scale


def _gt_rows(lam: np.ndarray, scale: np.ndarray, k: int) -> np.ndarray:
    """Transpose of :func:`_g_rows` applied to row values, restricted to the variables."""
    v = lam / scale
    v1, v2 = v[..., 0::2], v[..., 1::2]
    out = np.zeros(v.shape[:-1] + (v1.shape[-1] + 1,))
    out[..., 1:] += v1
    out[..., :-1] -= v1
    out[..., 2:] += v2
    out[..., 1:-1] -= 2.0 * v2
    out[..., :-2] += v2
    return out[..., k:]


_BAND = 4  # bandwidth of G0 G0ᵀ with the rows interleaved by position


def _row_noise(big: float, scale: np.ndarray) -> np.ndarray:
    """Rounding level of computed rows (relative to their limits) for values up to
    ``big`` in magnitude: each value carries up to an ulp, and a row sums its stencil
    (|coefficients| 2 for a first, 4 for a second difference), doubled for safety."""
    stencil = np.empty(scale.shape[-1])
    stencil[0::2], stencil[1::2] = 4.0, 8.0
    return 1e-14 + stencil * np.finfo(float).eps * max(big, 1e-300) / scale


def _shrink_into_limits(p: np.ndarray, scale: np.ndarray, centre: float) -> np.ndarray:
    """Exact feasibility repair of one padded joint trajectory ``p``: when the largest
    limit ratio ρ = max|G0 p| exceeds 1, shrink the motion about the constant
    ``centre`` (the start pose when one is fixed, so the prefix stays put): the constant
    meets every row with zero and the rows are linear, so the shrunk motion has every
    ratio (old ratio)/ρ ≤ 1; the move is (1 − 1/ρ)·|p − centre|, rounding-sized when
    the violations are. An extra shrink of the rounding level absorbs the rounding of
    the shrink itself (doubled if that was not enough)."""
    noise = _row_noise(float(np.abs(p).max()), scale)
    boost = 1.0
    for _ in range(60):
        ratios = np.abs(_g_rows(p, scale))
        ratio = ratios.max()
        if ratio <= 1.0:
            return p
        # only rows that can end within their own rounding of the limit need a margin
        if not np.isfinite(ratio):
            break
        near = ratios / ratio + noise >= 1.0
        margin = float(noise[near].max() if near.any() else noise.max()) * boost
        p = centre + (p - centre) * ((1.0 / ratio) * (1.0 - margin))
        boost *= 2.0
    return np.full_like(p, centre)  # pragma: no cover - the constant meets every limit


def _braking_path(prefix: np.ndarray, n: int, c2: np.ndarray) -> np.ndarray:
    """(J, n) samples after a moving ``prefix`` (J, 2) that slow its last step down by half
    the acceleration limit per step (``c2`` = a·dt²) until at rest: strictly inside every
    row that involves them when the prefix's own step is within its speed limit."""
    step = prefix[:, 1] - prefix[:, 0]
    k = np.arange(1, n + 1)
    size = np.maximum(np.abs(step)[:, None] - 0.5 * c2[:, None] * k, 0.0)
    return prefix[:, 1:2] + np.cumsum(np.sign(step)[:, None] * size, axis=1)


def _shrink_towards(p: np.ndarray, base: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """Exact feasibility repair of one padded trajectory ``p`` towards ``base``, a
    trajectory with the same fixed prefix that is strictly inside every row (the braking
    path): rows are linear, so ``base + θ (p − base)`` meets row i for every θ up to
    (±1 − g_i(base)) / (g_i(p) − g_i(base)); the smallest such θ, less a rounding margin
    doubled until it holds, is taken. The move is rounding-sized when the violations are."""
    g_base = _g_rows(base, scale)
    noise = _row_noise(float(max(np.abs(p).max(), np.abs(base).max())), scale)
    margin = 1.0
    for _ in range(60):
        g = _g_rows(p, scale)
        over = np.abs(g) > 1.0
        if not over.any():
            return p
        bound = np.sign(g[over]) * (1.0 - noise[over] * margin)
        theta = float(np.min((bound - g_base[over]) / (g[over] - g_base[over])))
        p = base + (p - base) * max(theta, 0.0)
        margin *= 2.0
    return base  # pragma: no cover - the base meets every row


def _band_cholesky(ab_lower: np.ndarray) -> np.ndarray:
    """LAPACK dpbtrf on lower band storage (ab[d, i] = A[i + d, i])."""
    factor, status = dpbtrf(ab_lower, lower=1)
    if status != 0:
        raise LinAlgError(f"banded matrix not positive definite (dpbtrf info {status})")
    return factor


def _band_solve(factor: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    x, status = dpbtrs(factor, rhs, lower=1)
    if status != 0:  # pragma: no cover - only for malformed arguments
        raise LinAlgError(f"dpbtrs info {status}")
    return x


@functools.lru_cache(maxsize=256)
def _ggt_block(n: int, k: int, s0: float, c1: float, c2: float) -> np.ndarray:
    """One joint's block of :meth:`_BandedQP._ggt_band` (lower band storage (5, mm)) for
    ``n`` variables after a prefix of ``k`` samples, rows scaled by ``s0`` (row 0),
    ``c1`` (other first differences) and ``c2`` (second differences). Read-only (cached)."""
    P = n + k
    mm = 2 * P - 3
    scale = np.empty(mm)
    scale[0::2], scale[1::2], scale[0] = c1, c2, s0
    i = np.arange(P - 2)
    rows = np.concatenate([2 * np.arange(P - 1)] * 2 + [2 * i + 1] * 3)
    pidx = np.concatenate([np.arange(P - 1), np.arange(1, P), i, i + 1, i + 2])
    vals = np.concatenate(
        [np.full(P - 1, -1.0), np.full(P - 1, 1.0), np.ones(i.size), np.full(i.size, -2.0), np.ones(i.size)]
    ) / scale[rows]
    use = pidx >= k
    G = sp.csr_matrix((vals[use], (rows[use], pidx[use] - k)), shape=(mm, n))
    M = (G @ G.T).todia()
    block = np.zeros((_BAND + 1, mm))
    for off, diag in zip(M.offsets, M.data):
        if 0 <= off <= _BAND:
            # dia storage: data[., col] = M[col − off, col]; lower band: ab[off, i] = M[i + off, i]
            block[off, : mm - off] = diag[off:]
        elif off > _BAND and np.any(diag):  # pragma: no cover - structural invariant
            raise AssertionError("G0 G0ᵀ wider than its band")
    block.flags.writeable = False
    return block
