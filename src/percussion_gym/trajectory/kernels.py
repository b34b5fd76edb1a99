"""Stationary kernels on time and their derivatives with respect to the first
argument (for the analytic velocity and acceleration of a GP mean).

Both have unit variance: the GP mean does not depend on the kernel's variance once
the inducing values are fitted by least squares.
"""

from __future__ import annotations

import numpy as np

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
