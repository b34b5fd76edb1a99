"""Stationary kernels on time and their derivatives with respect to the first
argument (for the analytic velocity and acceleration of a GP mean).

Both have unit variance: the GP mean does not depend on the kernel's variance once
the inducing values are fitted by least squares.
"""

from __future__ import annotations

import numpy as np
from scipy import sparse

from percussion_gym.errors import TrajectoryError

KERNELS = ("se", "matern52")


def kernel_matrix(t_s: np.ndarray, z_s: np.ndarray, lengthscale_s: float, kernel: str = "se", order: int = 0) -> np.ndarray:
    """∂^order k(t, z) / ∂t^order for all pairs, shape (len(t), len(z)); order 0..2."""
    if kernel not in KERNELS:
        raise TrajectoryError(f"unknown kernel {kernel!r}; expected one of {KERNELS}")
    if order not in (0, 1, 2):
        raise TrajectoryError(f"kernel derivative order must be 0, 1 or 2, got {order}")
    d = np.subtract.outer(np.asarray(t_s, dtype=np.float64), np.asarray(z_s, dtype=np.float64))
    ell2 = lengthscale_s**2
    if kernel == "se":
        k = np.exp(-0.5 * d * d / ell2)
        if order == 0:
            return k
        if order == 1:
            return -d / ell2 * k
        return (d * d / ell2 - 1.0) / ell2 * k
    s = np.sqrt(5.0) * np.abs(d) / lengthscale_s
    e = np.exp(-s)
    if order == 0:
        return (1.0 + s + s * s / 3.0) * e
    if order == 1:
        return -(5.0 / 3.0) * d / ell2 * (1.0 + s) * e
    return -(5.0 / 3.0) / ell2 * (1.0 + s - s * s) * e


def support_radius(lengthscale_s: float, kernel: str = "se") -> float:
    """|t − z| (s) beyond which k and its first two derivatives are below 1e-16 of
    their peak: 9 ℓ for the squared exponential, 21 ℓ for Matérn 5/2."""
    return (9.0 if kernel == "se" else 21.0) * lengthscale_s


def banded_kernel_matrix(
    t_s: np.ndarray, z_s: np.ndarray, lengthscale_s: float, kernel: str = "se", order: int = 0
) -> sparse.csr_matrix:
    """:func:`kernel_matrix` as a sparse matrix that keeps, per row, the band of
    inducing times within :func:`support_radius` (``z_s`` increasing). Exact to 1e-16;
    a product with it costs O(N · band) instead of O(N · M)."""
    t = np.asarray(t_s, dtype=np.float64)
    z = np.asarray(z_s, dtype=np.float64)
    radius = support_radius(lengthscale_s, kernel)
    first = np.searchsorted(z, t - radius, side="left")
    last = np.searchsorted(z, t + radius, side="right")
    band = int(min(max((last - first).max(initial=1), 1), z.size))
    start = np.clip(first, 0, z.size - band)
    columns = start[:, None] + np.arange(band)
    d = t[:, None] - z[columns]
    values = kernel_matrix(d.ravel(), np.zeros(1), lengthscale_s, kernel, order).reshape(d.shape)
    indptr = np.arange(0, t.size * band + 1, band)
    return sparse.csr_matrix((values.ravel(), columns.ravel(), indptr), shape=(t.size, z.size))
