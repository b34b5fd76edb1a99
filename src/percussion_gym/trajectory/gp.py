"""The GP trajectory with inducing values: the percussion paper's representation.

Six independent GPs (position x, y, z in m; rotation vector relative to a reference
rotation in rad) share fixed inducing times Z every ``inducing_dt_s``. With inducing
values γ (M × 6) the prediction is the GP mean with a constant prior mean γ̄ (the
mean inducing value, per output),

    p(t) = γ̄ + k(t, Z) [K(Z, Z) + σ² I]⁻¹ (γ − γ̄)  =  Ã(t) γ,

the paper's p*(t) = k(t, Z)[K + σ²I]⁻¹γ applied to the deviations from γ̄: without
it a stationary kernel pulls a pose far from zero (0.35 m from the shoulder, or a
rotation vector of several turns) towards zero near the ends of the span. Since γ̄
is linear in γ, so is p: Ã(t) = A + (1 − A 1) 1ᵀ/M with A = k(t, Z)[K + σ²I]⁻¹.

Fitting γ to the measurements is linear least squares with one design matrix
Ã(t_samples) shared by all six outputs, optionally with the GP prior as a ridge,

    min ‖Ã γ − y‖² + λ' (γ − γ̄)ᵀ [K + σ² I]⁻¹ (γ − γ̄),

so that inducing intervals without samples stay defined. For fixed query times Ã(t)
is cached (as the banded kernel matrix k(t, Z), exact to 1e-16): predicting after a
perturbation of γ (the refinement agent's action) is one tiny M × M product and one
banded product, O(N · band) instead of O(N · M).
"""

from __future__ import annotations

import hashlib
import json
import os
from collections import OrderedDict
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from scipy import sparse
from scipy.linalg import cho_factor, cho_solve
from scipy.spatial.transform import Rotation

from percussion_gym.demo.demonstration import Demonstration
from percussion_gym.errors import TrajectoryError
from percussion_gym.fileio import atomic_output
from percussion_gym.trajectory.features import N_OUTPUTS, PoseSamples, pose_from_values, pose_samples
from percussion_gym.trajectory.kernels import KERNELS, banded_kernel_matrix, kernel_matrix

FORMAT_TAG = "percussion_gym GPTrajectory v1"
LENGTHSCALE_FACTORS = (1.0, 1.5, 2.0, 2.5, 3.0)  # × inducing_dt_s, candidates for the automatic choice
HOLDOUT_EVERY = 5  # automatic lengthscale: every 5th sample is held out
CACHE_SIZE = 8  # kernel matrices kept per model family (query grids × derivative orders)
DEFAULT_PRIOR_WEIGHT = 1e-6  # λ of the GP-prior ridge: just enough to keep empty intervals defined
# λ for the sound chain's fast fits (Matérn 5/2 every 0.025-0.05 s: the target's motion,
# the robot's GP; the env's newest version). At 1e-6 (its earlier versions) an occlusion
# gap longer than about two lengthscales was nearly unconstrained: the fit swung through it
# (builtin:samba/531's 0.1 s gap: 20 cm at 970 m/s²) and the hold-out choice of the
# lengthscale followed.
# 1e-4 came closest to the built-ins' noise-free motion on each of 30 train-range takes
# (docs/results/gp_gaps.md). Not the class default: on slow fits of large rotations (several
# turns, SE every 0.1 s) a ridge this strong biases the fit (tests/trajectory/test_gp.py).
GAP_PRIOR_WEIGHT = 1e-4


def inducing_times(t_min_s: float, t_max_s: float, inducing_dt_s: float) -> np.ndarray:
    """Evenly spaced times from ``t_min_s`` to ``t_max_s`` inclusive, spacing at most
    ``inducing_dt_s`` (20 s at 0.1 s gives 201 points)."""
    n_intervals = max(int(np.ceil((t_max_s - t_min_s) / inducing_dt_s - 1e-9)), 1)
    return np.linspace(t_min_s, t_max_s, n_intervals + 1)


class _Basis:
    """What a fitted GP shares with its perturbed copies: inducing times, kernel,
    W = [K(Z, Z) + σ² I]⁻¹ and the cache of banded kernel matrices k(t, Z)."""

    def __init__(self, z_s: np.ndarray, lengthscale_s: float, kernel: str, noise_var: float) -> None:
        self.z_s = z_s
        self.lengthscale_s = float(lengthscale_s)
        self.kernel = kernel
        self.noise_var = float(noise_var)
        self.kzz = kernel_matrix(z_s, z_s, lengthscale_s, kernel) + noise_var * np.eye(z_s.size)
        self.w = cho_solve(cho_factor(self.kzz, lower=True), np.eye(z_s.size))
        self.w = 0.5 * (self.w + self.w.T)
        self._cache: OrderedDict[tuple, sparse.csr_matrix] = OrderedDict()

    def kernel_at(self, t_s: np.ndarray, order: int = 0, cache: bool = True) -> sparse.csr_matrix:
        """∂ᵒk(t, Z)/∂tᵒ, banded (exact to 1e-16), cached per query grid."""
        # a content hash: Python's hash() of bytes differs per process, and a basis (with
        # its cache) travels between processes in the context store
        key = (t_s.size, t_s.dtype.str, hashlib.blake2b(np.ascontiguousarray(t_s).tobytes(), digest_size=16).digest(),
               order)
        if cache and key in self._cache:
            self._cache.move_to_end(key)
            return self._cache[key]
        k = banded_kernel_matrix(t_s, self.z_s, self.lengthscale_s, self.kernel, order)
        if cache:
            self._cache[key] = k
            while len(self._cache) > CACHE_SIZE:
                self._cache.popitem(last=False)
        return k

    def predict(self, t_s: np.ndarray, gamma: np.ndarray, order: int = 0, cache: bool = True,
                mean: np.ndarray | None = None) -> np.ndarray:
        """p⁽ᵒ⁾(t) = ∂ᵒk(t, Z) · W (γ − γ̄) (+ γ̄ for order 0): the M × M product is
        tiny, the banded one costs O(N · band). γ̄: ``mean`` or the mean of γ."""
        mean = gamma.mean(axis=0) if mean is None else mean
        values = self.kernel_at(t_s, order, cache) @ (self.w @ (gamma - mean))
        return values + mean if order == 0 else values

    def regression_matrix(self, t_s: np.ndarray, order: int = 0) -> np.ndarray:
        """The dense Ã⁽ᵒ⁾(t) with p⁽ᵒ⁾(t) = Ã⁽ᵒ⁾ γ: A = ∂ᵒk(t, Z) W, then
        Ã = A (I − 11ᵀ/M) + δ₀ 11ᵀ/M (the constant prior mean γ̄ has no derivative)."""
        a = kernel_matrix(t_s, self.z_s, self.lengthscale_s, self.kernel, order) @ self.w
        a += ((1.0 if order == 0 else 0.0) - a.sum(axis=1, keepdims=True)) / self.z_s.size
        return a


def _fit_values(basis: _Basis, samples: PoseSamples, prior_weight: float, rows=slice(None)) -> np.ndarray:
    """Least-squares inducing values γ (M × 6) with the GP-prior ridge.

    Solved for the kernel weights α = W γ, which avoids the N × M × M product with W:
    Ã γ = (Kₜ + u vᵀ) α with u = 1 − Kₜ W 1 and v = (K + σ²I) 1 / M, and the ridge is
    αᵀ Bᵀ W B α with B = (K + σ²I) − 1 vᵀ. Then γ = (K + σ²I) α. The ridge weight is
    λ' = λ · trace(KₜᵀKₜ) / M, so ``prior_weight`` does not depend on the sample count.
    """
    y = samples.y[rows]
    kt = banded_kernel_matrix(samples.t_s[rows], basis.z_s, basis.lengthscale_s, basis.kernel)
    kzz, m = basis.kzz, basis.z_s.size
    u = 1.0 - kt @ basis.w.sum(axis=1)
    v = kzz.sum(axis=1) / m
    ktu = kt.T @ u
    normal = (kt.T @ kt).toarray() + np.outer(ktu, v) + np.outer(v, ktu) + (u @ u) * np.outer(v, v)
    rhs = kt.T @ y + np.outer(v, u @ y)
    scale = np.trace(normal) / m
    if prior_weight > 0:
        b = kzz - np.outer(np.ones(m), v)
        normal += prior_weight * scale * (b.T @ basis.w @ b)
    normal[np.diag_indices_from(normal)] += 1e-13 * scale
    try:
        alpha = cho_solve(cho_factor(normal, lower=True), rhs)
    except np.linalg.LinAlgError:
        alpha = np.linalg.lstsq(kt.toarray() + np.outer(u, v), y, rcond=None)[0]
    return kzz @ alpha


class GPTrajectory:
    """Six GPs over time with inducing values: fit to a demonstration, predict poses.

    Parameters
    ----------
    inducing_dt_s : spacing of the inducing times (s); 0.1 s as in the paper.
    lengthscale_s : kernel lengthscale (s); ``None`` chooses among
        ``LENGTHSCALE_FACTORS × inducing_dt_s`` by the error on held-out samples
        (every 5th sample), then refits on all samples.
    kernel : ``"se"`` (squared exponential, default) or ``"matern52"``.
    noise_var : σ² added to K(Z, Z) (relative to unit kernel variance); conditions W,
        does not change a least-squares fit.
    prior_weight : λ of the GP-prior ridge (0 for pure least squares, which then
        refuses inducing intervals without samples); the fast fits of the sound chain
        bridge occlusion gaps with ``GAP_PRIOR_WEIGHT`` (why: its comment).
    """

    def __init__(
        self,
        inducing_dt_s: float = 0.1,
        lengthscale_s: float | None = None,
        *,
        kernel: str = "se",
        noise_var: float = 1e-6,
        prior_weight: float = DEFAULT_PRIOR_WEIGHT,
    ) -> None:
        self.inducing_dt_s = inducing_dt_s
        self.lengthscale_s = lengthscale_s
        self.kernel = kernel
        self.noise_var = noise_var
        self.prior_weight = prior_weight

    # ------------------------------------------------------------------ fit
    def _check_hyperparameters(self) -> None:
        if self.kernel not in KERNELS:
            raise TrajectoryError(f"kernel must be one of {KERNELS}, got {self.kernel!r}")
        for name in ("inducing_dt_s",) + (("lengthscale_s",) if self.lengthscale_s is not None else ()):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise TrajectoryError(f"{name} must be a positive number of seconds, got {value!r}")
        if not (self.noise_var >= 0 and self.prior_weight >= 0):
            raise TrajectoryError("noise_var and prior_weight must be >= 0")

    def fit(self, demos: Demonstration | Sequence[Demonstration], reference: Rotation | None = None) -> GPTrajectory:
        """Fit the inducing values to one demonstration, or to several already on one
        clock (pooled least squares). Missing samples are skipped. ``reference``:
        the rotation the rotation vectors are relative to (default: the mean)."""
        self._check_hyperparameters()
        samples = pose_samples(demos, reference)
        z = inducing_times(samples.t_min_s, samples.t_max_s, self.inducing_dt_s)
        if z.size < 3:
            raise TrajectoryError(
                f"need at least two inducing intervals of {self.inducing_dt_s} s; the demonstration spans "
                f"{samples.t_max_s - samples.t_min_s:.3f} s"
            )
        counts = np.bincount(np.clip(np.searchsorted(z, samples.t_s, side="right") - 1, 0, z.size - 2), minlength=z.size - 1)
        empty = np.flatnonzero(counts == 0)
        self.empty_intervals_ = [[float(z[i]), float(z[i + 1])] for i in empty]
        if empty.size and self.prior_weight == 0:
            a, b = self.empty_intervals_[0]
            raise TrajectoryError(
                f"{empty.size} inducing interval(s) hold no samples, the first [{a:.3f}, {b:.3f}] s; "
                "use prior_weight > 0 (the GP prior keeps them defined) or a larger inducing_dt_s"
            )
        scale = np.maximum(samples.y.std(axis=0), 1e-12)
        lengthscale = self.lengthscale_s
        if lengthscale is None:
            lengthscale, self.holdout_rmse_ = self._choose_lengthscale(samples, z, scale)
        basis = _Basis(z, lengthscale, self.kernel, self.noise_var)
        self._set_fitted(basis, _fit_values(basis, samples, self.prior_weight), samples.reference)
        self.n_samples_fit_ = int(samples.t_s.size)
        return self

    def _choose_lengthscale(self, samples, z, scale) -> tuple[float, dict]:
        held = np.zeros(samples.t_s.size, dtype=bool)
        held[::HOLDOUT_EVERY] = True
        errors = {}
        for factor in LENGTHSCALE_FACTORS:
            ell = factor * self.inducing_dt_s
            basis = _Basis(z, ell, self.kernel, self.noise_var)
            gamma = _fit_values(basis, samples, self.prior_weight, rows=~held)
            residual = (basis.predict(samples.t_s[held], gamma, cache=False) - samples.y[held]) / scale
            errors[ell] = float(np.sqrt(np.mean(residual**2)))
        return min(errors, key=errors.get), errors

    def _set_fitted(self, basis: _Basis, gamma: np.ndarray, reference: Rotation, prior_mean: np.ndarray | None = None) -> None:
        self._basis = basis
        self.prior_mean_ = np.array(np.mean(gamma, axis=0) if prior_mean is None else prior_mean, dtype=np.float64)
        self.inducing_times_ = basis.z_s
        self.inducing_values_ = np.array(gamma, dtype=np.float64)
        self.inducing_values_.setflags(write=False)
        self.reference_ = reference
        self.lengthscale_ = basis.lengthscale_s
        self.t_span_ = (float(basis.z_s[0]), float(basis.z_s[-1]))

    # -------------------------------------------------------------- predict
    def _fitted(self) -> _Basis:
        basis = getattr(self, "_basis", None)
        if basis is None:
            raise TrajectoryError("this GPTrajectory is not fitted yet: call fit() or load()")
        return basis

    def _query(self, t_s, extrapolate: bool) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t_s, dtype=np.float64))
        if t.ndim != 1:
            raise TrajectoryError(f"query times must be one-dimensional, got shape {t.shape}")
        bad = np.flatnonzero(~np.isfinite(t))
        if bad.size:
            raise TrajectoryError(f"query time {bad[0]} is not finite")
        lo, hi = self.t_span_
        outside = np.flatnonzero((t < lo - 1e-9) | (t > hi + 1e-9))
        if outside.size and not extrapolate:
            raise TrajectoryError(
                f"query time {t[outside[0]]:.6f} s (index {outside[0]}) is outside the fitted span "
                f"[{lo:.3f}, {hi:.3f}] s; pass extrapolate=True to predict there (it reverts to the mean inducing value)"
            )
        return t

    def predict_values(self, t_s, order: int = 0, *, extrapolate: bool = False) -> np.ndarray:
        """The six values (N, 6) or their ``order``-th time derivative (1: m/s and
        rad/s of the rotation vector; 2: m/s² and rad/s²), analytic."""
        basis = self._fitted()
        return basis.predict(self._query(t_s, extrapolate), self.inducing_values_, order, mean=self.prior_mean_)

    def predict(self, t_s, *, extrapolate: bool = False) -> tuple[np.ndarray, Rotation]:
        """Position (N, 3) in m and orientation (scipy Rotation) at ``t_s``."""
        return pose_from_values(self.predict_values(t_s, extrapolate=extrapolate), self.reference_)

    def velocity(self, t_s, *, extrapolate: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Linear velocity (N, 3) m/s and angular velocity (N, 3) rad/s in the
        shoulder frame, from the analytic derivative of the GP mean."""
        values = self.predict_values(t_s, extrapolate=extrapolate)
        rates = self.predict_values(t_s, 1, extrapolate=extrapolate)
        return rates[:, :3], angular_velocity(values[:, 3:], rates[:, 3:], self.reference_)

    # ------------------------------------------------------------ perturb
    def with_values(self, gamma, *, keep_prior_mean: bool = False) -> GPTrajectory:
        """A trajectory with inducing values ``gamma`` (M × 6) and the same
        hyperparameters, reference and cache: no refit. ``keep_prior_mean``: keep this
        model's constant prior mean γ̄ instead of the mean of ``gamma``, so that changing
        a few inducing values changes the poses only near them (the refinement env)."""
        basis = self._fitted()
        gamma = np.asarray(gamma, dtype=np.float64)
        if gamma.shape != self.inducing_values_.shape:
            raise TrajectoryError(f"inducing values must have shape {self.inducing_values_.shape}, got {gamma.shape}")
        bad = np.argwhere(~np.isfinite(gamma))
        if bad.size:
            raise TrajectoryError(f"inducing value at index {tuple(int(i) for i in bad[0])} is not finite")
        other = GPTrajectory(
            self.inducing_dt_s, self.lengthscale_s, kernel=self.kernel, noise_var=self.noise_var, prior_weight=self.prior_weight
        )
        other._set_fitted(basis, gamma, self.reference_, self.prior_mean_ if keep_prior_mean else None)
        return other

    @property
    def n_params(self) -> int:
        """Number of scalar parameters: M inducing values × 6 outputs."""
        return int(self.inducing_values_.size) if hasattr(self, "inducing_values_") else 0

    # ---------------------------------------------------------- save/load
    def save(self, path: str | os.PathLike) -> Path:
        """Write the fitted model as NPZ (atomically)."""
        self._fitted()
        hyper = dict(
            inducing_dt_s=self.inducing_dt_s,
            lengthscale_s=self.lengthscale_s,
            kernel=self.kernel,
            noise_var=self.noise_var,
            prior_weight=self.prior_weight,
        )
        path = Path(path)
        with atomic_output(path) as handle:
            np.savez(
                handle,
                format=np.array(FORMAT_TAG),
                hyperparameters_json=np.array(json.dumps(hyper)),
                inducing_times_s=self.inducing_times_,
                inducing_values=self.inducing_values_,
                prior_mean=self.prior_mean_,
                reference_quat_xyzw=self.reference_.as_quat(),
                lengthscale_s=np.array(self.lengthscale_),
            )
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> GPTrajectory:
        """Read a model written by :meth:`save`."""
        try:
            with np.load(path, allow_pickle=False) as archive:
                if str(archive["format"]) != FORMAT_TAG:
                    raise TrajectoryError(f"{path}: not a {FORMAT_TAG} file")
                hyper = json.loads(str(archive["hyperparameters_json"]))
                arrays = {k: archive[k] for k in ("inducing_times_s", "inducing_values", "reference_quat_xyzw", "lengthscale_s")}
                if "prior_mean" in archive:
                    arrays["prior_mean"] = archive["prior_mean"]
        except TrajectoryError:
            raise
        except Exception as exc:
            raise TrajectoryError(f"{path}: cannot read a GPTrajectory ({type(exc).__name__}: {exc})") from None
        model = cls(**hyper)
        basis = _Basis(arrays["inducing_times_s"], float(arrays["lengthscale_s"]), model.kernel, model.noise_var)
        prior_mean = arrays["prior_mean"] if "prior_mean" in arrays else None  # files before prior_mean: the values' mean
        model._set_fitted(basis, arrays["inducing_values"], Rotation.from_quat(arrays["reference_quat_xyzw"]), prior_mean)
        return model


def angular_velocity(rotvec: np.ndarray, rotvec_rate: np.ndarray, reference: Rotation) -> np.ndarray:
    """World-frame angular velocity ω (N, 3) of R = R_ref · exp(r) from r and ṙ:
    ω = R_ref · J_l(r) ṙ, with J_l the left Jacobian of SO(3)."""
    theta = np.linalg.norm(rotvec, axis=1)
    small = theta < 1e-8
    safe = np.where(small, 1.0, theta)
    a = np.where(small, 0.5, (1.0 - np.cos(safe)) / safe**2)
    b = np.where(small, 1.0 / 6.0, (safe - np.sin(safe)) / safe**3)
    cross = np.cross(rotvec, rotvec_rate)
    body = rotvec_rate + a[:, None] * cross + b[:, None] * np.cross(rotvec, cross)
    return reference.apply(body)


__all__ = ["GPTrajectory", "N_OUTPUTS", "inducing_times", "angular_velocity"]
