"""The GMM/GMR baseline: a Gaussian mixture over [t, six pose values], queried by
time-driven Gaussian mixture regression (the exoskeleton paper, eqs 1-13).

Model. Each valid sample is a point x = [t, y₁..y₆] (t in s, position in m, rotation
vector relative to ``reference_`` in rad, see :mod:`percussion_gym.trajectory.features`).
A mixture of K full-covariance Gaussians, p(x) = Σₖ πₖ N(x; μₖ, Σₖ), is fitted by EM.

Standardisation. EM runs on z = (x − ``x_offset_``) / ``x_scale_`` (per-dimension mean
and standard deviation of the training data; a constant dimension gets scale 1), so
that seconds, metres and radians are commensurate. ``reg_covar`` is added to the
diagonal of every covariance *in these standardised units*. The stored ``means_`` and
``covariances_`` are converted back to the original units; ``log_likelihood_`` and
``log_likelihood_history_`` are mean log densities per sample in the original units
(they differ from the standardised ones by the constant Σ log ``x_scale_``).

EM. E-step: log πₖ + log N(z; μₖ, Σₖ) through a batched Cholesky factor of all K
covariances and the expanded Mahalanobis form, which makes it one matrix product of
the samples' sufficient statistics [zᵢzⱼ, z, 1] (N × 36) with per-component
coefficients; responsibilities by log-sum-exp. Samples go in cache-sized blocks
(``BLOCK_ROWS``) that directly accumulate the next M-step's moments γᵀ[zᵢzⱼ, z, 1].
M-step: eqs 4-6 in moment form, Σₖ = Σₙ γₙₖ zₙzₙᵀ / Nₖ − μₖμₖᵀ (the data are
standardised, so the cancellation is harmless). No Python loop over single samples
or over components. EM stops when the mean standardised log-likelihood L changes by
at most ``tol`` · max(|L|, 1) (a relative change, guarded near 0) or after
``max_iter`` iterations; the stored parameters are always those whose
log-likelihood is the last entry of the history. Exact EM never lowers the
log-likelihood; adding ``reg_covar`` makes each M-step maximise a slightly different
function, so where it dominates a component's smallest variance (noise-free,
near-deterministic outputs) late iterations can lose ~1e-5 nats per sample. On
mocap data (1 mm noise) the history is non-decreasing.

Initialisation (``init``), both giving initial parameters through one weighted M-step:

* ``"time_bins"``: K equal-width bins over the span of the sample times; component k
  starts from the mean and covariance of the samples in bin k.
* ``"kmeans"``: k-means++ seeding on the standardised joint data [t, y] (randomness
  only from ``np.random.default_rng(seed)``), at most ``KMEANS_ITER`` Lloyd iterations,
  then one-hot responsibilities from the hard assignments. A cluster that falls empty
  during Lloyd is re-seeded at the sample farthest from its current centre.

Too-small initial sets: a component whose bin or cluster holds fewer than
``MIN_INIT_SAMPLES`` (= 8, enough for a full-rank 7 × 7 covariance; fewer if the data
have fewer samples) samples — an empty bin inside an occlusion gap, a singleton
cluster — starts instead from the ``MIN_INIT_SAMPLES`` samples nearest to its centre
(the bin centre in time; the cluster centre in the standardised joint space). Those
samples keep their other component too, so no sample is dropped and nothing crashes.

GMR (eqs 9, 11, 13). For query time t: hₖ(t) ∝ πₖ N(t; μₜ,ₖ, Σₜₜ,ₖ), computed in log
space and normalised by log-sum-exp (times far from every component still give finite
weights; standardised times beyond ±1e100 are clipped so squares cannot overflow); the
prediction is Σₖ hₖ(t) [μ_y,ₖ + Σ_yt,ₖ Σₜₜ,ₖ⁻¹ (t − μₜ,ₖ)]. Outside the data span this
extrapolates linearly along the widest component (ordinary GMR behaviour).

Parameter count. ``n_params`` counts every stored scalar: K weights (all K, the
sum-to-one constraint is not subtracted) + 7K means + 28K distinct covariance
entries = 36K. :meth:`GMMTrajectory.components_for_budget` uses the same count, so a
GP with 201 × 6 = 1206 inducing values compares with K = 33 (1188 scalars).
"""

from __future__ import annotations

import numbers
from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from percussion_gym.demo.demonstration import Demonstration
from percussion_gym.errors import TrajectoryError
from percussion_gym.trajectory.features import N_OUTPUTS, PoseSamples, pose_from_values, pose_samples

N_DIMS = 1 + N_OUTPUTS  # joint space [t, y1..y6]
PARAMS_PER_COMPONENT = 1 + N_DIMS + N_DIMS * (N_DIMS + 1) // 2  # weight + mean + covariance = 36
INITS = ("time_bins", "kmeans")
KMEANS_ITER = 10  # Lloyd iterations after k-means++ seeding (fewer if assignments settle)
MIN_INIT_SAMPLES = N_DIMS + 1  # smallest initial set of a component (full-rank covariance)
_LOG_2PI = float(np.log(2.0 * np.pi))
_EPS_NK = 10.0 * np.finfo(np.float64).eps  # added to component masses Nₖ (empty components)
BLOCK_ROWS = 1024  # samples / query times per block of the (block, K) arrays (cache-sized)
_MAX_ABS_U = 1e100  # GMR clips standardised query times here (no overflow when squaring)


# --------------------------------------------------------------------- numerics
def _cholesky(cov: np.ndarray, reg_covar: float) -> np.ndarray:
    """Lower Cholesky factors of a (K, D, D) stack; TrajectoryError if not SPD."""
    try:
        return np.linalg.cholesky(cov)
    except np.linalg.LinAlgError:
        bad = [k for k in range(cov.shape[0]) if np.linalg.eigvalsh(cov[k])[0] <= 0]
        raise TrajectoryError(
            f"GMM: covariance of component(s) {bad[:10]} is not positive definite "
            f"(degenerate data); increase reg_covar (now {reg_covar:g})"
        ) from None


_IU = np.triu_indices(N_DIMS)  # the 28 distinct (i, j), i <= j, of a symmetric 7 x 7 matrix
_N_PAIRS = _IU[0].size


def _features(z: np.ndarray) -> np.ndarray:
    """(N, 28 + 7 + 1): zᵢzⱼ (i ≤ j), z, 1 — the sufficient statistics of a Gaussian.

    Both EM steps are one matrix product with this array: the E-step's
    log πₖ N(zₙ; μₖ, Σₖ) is linear in it (expanded Mahalanobis form
    zᵀPz − 2 μᵀPz + μᵀPμ, P = Σ⁻¹) and the M-step's moments are its
    responsibility-weighted sums. The expansion adds a rounding error of about
    eps · |z|² · ‖P‖ ≤ eps · 50 / reg_covar in standardised units (~1e-8 nats per
    sample for the default reg_covar), far below any tolerance used here.
    """
    return np.hstack([z[:, _IU[0]] * z[:, _IU[1]], z, np.ones((z.shape[0], 1))])


def _log_normalise(log_joint: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Row-wise log-sum-exp and the normalised probabilities exp(a − lse(a)),
    in place on ``log_joint``. Terms below e⁻⁷⁰⁰ of a row's largest are set to exactly
    0 (they cannot change the sum, and exp of them would be slow subnormals)."""
    top = log_joint.max(axis=1, keepdims=True)
    log_joint -= top
    keep = log_joint > -700.0
    prob = np.zeros_like(log_joint)
    np.exp(log_joint, out=prob, where=keep)
    total = prob.sum(axis=1, keepdims=True)
    prob /= total
    return (np.log(total) + top)[:, 0], prob


def _m_step(moments: np.ndarray, reg_covar: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Weights, means and regularised covariances (eqs 4-6) from the (K, 36)
    weighted sums Σₙ γₙₖ [zᵢzⱼ, z, 1] (responsibilities γ; for initialisation any
    non-negative sample weights)."""
    d = N_DIMS
    nk = moments[:, -1] + _EPS_NK
    weights = nk / nk.sum()
    means = moments[:, _N_PAIRS:_N_PAIRS + d] / nk[:, None]
    second = np.empty((moments.shape[0], d, d))
    second[:, _IU[0], _IU[1]] = moments[:, :_N_PAIRS]
    second[:, _IU[1], _IU[0]] = moments[:, :_N_PAIRS]
    cov = second / nk[:, None, None] - means[:, :, None] * means[:, None, :]
    cov[:, np.arange(d), np.arange(d)] += reg_covar
    return weights, means, cov


def _e_step(
    features: np.ndarray, weights: np.ndarray, means: np.ndarray, cov: np.ndarray, reg_covar: float
) -> tuple[float, np.ndarray]:
    """(mean log-likelihood per sample, the next M-step's moments γᵀ features (K, 36)).

    Samples are taken in blocks of ``BLOCK_ROWS`` so that the (block, K) arrays stay
    in cache; the full (N, K) responsibilities are never stored."""
    d = N_DIMS
    chol = _cholesky(cov, reg_covar)
    inv_chol = np.linalg.inv(chol)  # (K, D, D), L⁻¹
    precision = np.swapaxes(inv_chol, 1, 2) @ inv_chol  # L⁻ᵀ L⁻¹ = Σ⁻¹
    p_mu = np.einsum("kij,kj->ki", precision, means)
    log_det_half = np.log(np.diagonal(chol, axis1=1, axis2=2)).sum(axis=1)  # ½ log|Σ|
    pair = np.where(_IU[0] == _IU[1], -0.5, -1.0)  # off-diagonal pairs appear twice in zᵀPz
    coef = np.empty((means.shape[0], features.shape[1]))
    coef[:, :_N_PAIRS] = 0.5 * (precision[:, _IU[0], _IU[1]] + precision[:, _IU[1], _IU[0]]) * pair
    coef[:, _N_PAIRS:_N_PAIRS + d] = p_mu
    coef[:, -1] = (
        -0.5 * np.einsum("ki,ki->k", means, p_mu)
        - log_det_half
        - 0.5 * d * _LOG_2PI
        + np.log(np.maximum(weights, np.finfo(np.float64).tiny))
    )
    coef_t = np.ascontiguousarray(coef.T)
    moments = np.zeros_like(coef)
    total = 0.0
    for start in range(0, features.shape[0], BLOCK_ROWS):
        block = features[start:start + BLOCK_ROWS]
        log_norm, resp = _log_normalise(block @ coef_t)
        total += float(log_norm.sum())
        moments += resp.T @ block
    return total / features.shape[0], moments


# --------------------------------------------------------------- initialisation
def _with_min_samples(members: np.ndarray, distances: np.ndarray, min_samples: int) -> np.ndarray:
    """(N, K) 0/1 membership; columns with fewer than ``min_samples`` members are
    replaced by the ``min_samples`` samples of smallest ``distances`` (N, K) to that
    component's centre."""
    small = np.flatnonzero(members.sum(axis=0) < min_samples)
    if small.size:
        nearest = np.argpartition(distances[:, small], min_samples - 1, axis=0)[:min_samples]  # (m, S)
        members[:, small] = 0.0
        members[nearest, small[None, :]] = 1.0
    return members


def _init_time_bins(z: np.ndarray, k: int, min_samples: int) -> np.ndarray:
    t = z[:, 0]
    t0, t1 = float(t.min()), float(t.max())
    width = (t1 - t0) / k
    if width > 0:
        index = np.clip(np.floor((t - t0) / width).astype(np.int64), 0, k - 1)
    else:  # a single distinct time: every sample in the first bin, the rest borrow
        index = np.zeros(t.size, dtype=np.int64)
    members = np.zeros((t.size, k))
    members[np.arange(t.size), index] = 1.0
    centres = t0 + (np.arange(k) + 0.5) * width
    return _with_min_samples(members, np.abs(t[:, None] - centres[None, :]), min_samples)


def _squared_distances(z: np.ndarray, centres: np.ndarray) -> np.ndarray:
    d2 = (z * z).sum(axis=1)[:, None] - 2.0 * (z @ centres.T) + (centres * centres).sum(axis=1)[None, :]
    return np.maximum(d2, 0.0)


def _kmeans_plus_plus(z: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
    """Plain k-means++ seeding: the first centre uniformly, then each next one with
    probability ∝ squared distance to the nearest chosen centre."""
    n = z.shape[0]
    chosen = np.empty(k, dtype=np.int64)
    chosen[0] = rng.integers(n)
    closest = ((z - z[chosen[0]]) ** 2).sum(axis=1)
    for i in range(1, k):
        total = closest.sum()
        if total > 0:
            pick = int(np.searchsorted(np.cumsum(closest), rng.random() * total, side="right"))
            pick = min(pick, n - 1)
        else:  # every sample coincides with a centre: any unchosen sample
            pick = int(rng.choice(np.setdiff1d(np.arange(n), chosen[:i])))
        chosen[i] = pick
        closest = np.minimum(closest, ((z - z[pick]) ** 2).sum(axis=1))
    return z[chosen].copy()


def _init_kmeans(z: np.ndarray, k: int, min_samples: int, rng: np.random.Generator) -> np.ndarray:
    n, d = z.shape
    centres = _kmeans_plus_plus(z, k, rng)
    labels = None
    for _ in range(KMEANS_ITER):
        d2 = _squared_distances(z, centres)
        new_labels = d2.argmin(axis=1)
        if labels is not None and np.array_equal(new_labels, labels):
            break
        labels = new_labels
        counts = np.bincount(labels, minlength=k)
        sums = np.stack([np.bincount(labels, weights=z[:, j], minlength=k) for j in range(d)], axis=1)
        empty = np.flatnonzero(counts == 0)
        nonempty = counts > 0
        centres[nonempty] = sums[nonempty] / counts[nonempty, None]
        if empty.size:  # re-seed at the samples farthest from their own centres
            own = d2[np.arange(n), labels]
            far = np.argsort(-own, kind="stable")[: empty.size]
            centres[empty] = z[far]
    d2 = _squared_distances(z, centres)
    labels = d2.argmin(axis=1)
    members = np.zeros((n, k))
    members[np.arange(n), labels] = 1.0
    return _with_min_samples(members, d2, min_samples)


# ------------------------------------------------------------------- the model
def _check_int(name: str, value: Any, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < minimum:
        raise TrajectoryError(f"GMM: {name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _check_nonneg(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not np.isfinite(value) or value < 0:
        raise TrajectoryError(f"GMM: {name} must be a finite number >= 0, got {value!r}")
    return float(value)


class GMMTrajectory:
    """Gaussian mixture over [t, six pose values] with time-driven GMR.

    Parameters (hyperparameters only, validated by :meth:`fit`)
    ----------
    n_components : K, the number of Gaussians (1 ≤ K ≤ number of valid samples).
    init : ``"time_bins"`` (K equal time bins) or ``"kmeans"`` (k-means++ + Lloyd).
    max_iter : maximum number of EM iterations after initialisation.
    tol : stop when the mean standardised log-likelihood changes by ≤ tol·max(|L|, 1).
    reg_covar : added to every covariance diagonal, in standardised units.
    seed : seed of ``np.random.default_rng`` (used by ``"kmeans"`` only).

    Fitted attributes: ``weights_`` (K,), ``means_`` (K, 7), ``covariances_``
    (K, 7, 7) over [t s, x y z m, rotation vector rad] in original units;
    ``reference_`` (Rotation of the rotation vectors); ``x_offset_``/``x_scale_``
    (7,) the standardisation; ``n_iter_``; ``converged_``; ``log_likelihood_`` and
    ``log_likelihood_history_`` (initial parameters first); ``n_samples_``;
    ``t_span_`` (first, last sample time).
    """

    def __init__(
        self,
        n_components: int = 201,
        *,
        init: str = "time_bins",
        max_iter: int = 100,
        tol: float = 1e-4,
        reg_covar: float = 1e-6,
        seed: int | None = 0,
    ) -> None:
        self.n_components = n_components
        self.init = init
        self.max_iter = max_iter
        self.tol = tol
        self.reg_covar = reg_covar
        self.seed = seed

    def __repr__(self) -> str:
        return (
            f"GMMTrajectory(n_components={self.n_components!r}, init={self.init!r}, "
            f"max_iter={self.max_iter!r}, tol={self.tol!r}, reg_covar={self.reg_covar!r}, seed={self.seed!r})"
        )

    # ------------------------------------------------------------ parameters
    @property
    def n_params(self) -> int:
        """Scalars of the model: 36 per component (1 weight + 7 means + 28 covariance
        entries); all K weights are counted."""
        return _check_int("n_components", self.n_components, 1) * PARAMS_PER_COMPONENT

    @staticmethod
    def components_for_budget(n_params: int) -> int:
        """The largest K whose ``n_params`` (36 K) does not exceed ``n_params``."""
        budget = _check_int("parameter budget", n_params, PARAMS_PER_COMPONENT)
        return budget // PARAMS_PER_COMPONENT

    # ------------------------------------------------------------------- fit
    def fit(self, demos: Demonstration | Sequence[Demonstration]) -> GMMTrajectory:
        """Fit the mixture to the pooled valid samples of ``demos`` (one
        Demonstration or a list already aligned in time). Returns ``self``."""
        self._check_hyperparameters()
        return self.fit_samples(pose_samples(demos))

    def _check_hyperparameters(self) -> tuple[int, int, float, float]:
        k = _check_int("n_components", self.n_components, 1)
        if not isinstance(self.init, str) or self.init not in INITS:
            raise TrajectoryError(f"GMM: unknown init {self.init!r}; expected one of {', '.join(INITS)}")
        max_iter = _check_int("max_iter", self.max_iter, 1)
        return k, max_iter, _check_nonneg("tol", self.tol), _check_nonneg("reg_covar", self.reg_covar)

    def fit_samples(self, samples: PoseSamples) -> GMMTrajectory:
        """Fit to already extracted :class:`PoseSamples` (times, six values, reference
        rotation; times need not be sorted). :meth:`fit` is ``fit_samples(pose_samples(demos))``."""
        k, max_iter, tol, reg = self._check_hyperparameters()
        t = np.asarray(samples.t_s, dtype=np.float64).reshape(-1)
        y = np.asarray(samples.y, dtype=np.float64)
        if y.shape != (t.size, N_OUTPUTS):
            raise TrajectoryError(f"GMM: expected values of shape ({t.size}, {N_OUTPUTS}), got {y.shape}")
        if not (np.isfinite(t).all() and np.isfinite(y).all()):
            raise TrajectoryError("GMM: training times and values must be finite")
        x = np.column_stack([t, y])
        n = x.shape[0]
        if k > n:
            raise TrajectoryError(f"GMM: n_components={k} exceeds the {n} valid samples to fit")

        offset = x.mean(axis=0)
        scale = x.std(axis=0)
        scale[~(scale > 0)] = 1.0
        z = (x - offset) / scale
        min_samples = min(n, MIN_INIT_SAMPLES)
        if self.init == "time_bins":
            members = _init_time_bins(z, k, min_samples)
        else:
            members = _init_kmeans(z, k, min_samples, np.random.default_rng(self.seed))

        features = _features(z)
        weights, means, cov = _m_step(members.T @ features, reg)
        log_lik, moments = _e_step(features, weights, means, cov, reg)
        history = [log_lik]
        converged = False
        n_iter = 0
        for n_iter in range(1, max_iter + 1):  # noqa: B007  (n_iter is reported after the loop)
            weights, means, cov = _m_step(moments, reg)
            new_log_lik, moments = _e_step(features, weights, means, cov, reg)
            history.append(new_log_lik)
            change = abs(new_log_lik - log_lik)
            log_lik = new_log_lik
            if change <= tol * max(abs(history[-2]), 1.0):
                converged = True
                break

        log_jacobian = float(np.log(scale).sum())
        self.x_offset_ = offset
        self.x_scale_ = scale
        self.weights_ = weights
        self.means_ = means * scale[None, :] + offset[None, :]
        self.covariances_ = cov * (scale[:, None] * scale[None, :])[None, :, :]
        self.reference_ = samples.reference
        self.n_iter_ = n_iter
        self.converged_ = converged
        self.log_likelihood_history_ = np.asarray(history) - log_jacobian
        self.log_likelihood_ = float(self.log_likelihood_history_[-1])
        self.n_samples_ = n
        self.t_span_ = (float(t.min()), float(t.max()))
        self._prepare_regression()
        return self

    def _prepare_regression(self) -> None:
        """Per-component constants of GMR: standardised time mean and 1/std, the
        log prior log πₖ − log σₜ,ₖ, and the conditional mean as an affine function
        of t, μ_y,ₖ + Σ_yt,ₖ Σₜₜ,ₖ⁻¹ (t − μₜ,ₖ) = interceptₖ + slopeₖ t."""
        s_t, o_t = self.x_scale_[0], self.x_offset_[0]
        var_t = self.covariances_[:, 0, 0] / s_t**2  # standardised Σₜₜ
        self._mu_t = (self.means_[:, 0] - o_t) / s_t
        self._inv_sd_t = 1.0 / np.sqrt(var_t)
        self._log_prior = np.log(np.maximum(self.weights_, np.finfo(np.float64).tiny)) - 0.5 * np.log(var_t)
        slope = self.covariances_[:, 1:, 0] / self.covariances_[:, 0, 0][:, None]  # (K, 6) per second
        intercept = self.means_[:, 1:] - slope * self.means_[:, :1]
        self._affine = np.hstack([intercept, slope])  # (K, 12)

    # --------------------------------------------------------------- predict
    def _query_times(self, t_s: Any) -> np.ndarray:
        if not hasattr(self, "means_"):
            raise TrajectoryError("GMM: predict called before fit; call fit(demos) first")
        t = np.atleast_1d(np.asarray(t_s, dtype=np.float64))
        if t.ndim != 1:
            raise TrajectoryError(f"GMM: query times must be one-dimensional, got shape {t.shape}")
        bad = np.flatnonzero(~np.isfinite(t))
        if bad.size:
            raise TrajectoryError(f"GMM: query time at index {bad[0]} is not finite ({t[bad[0]]!r})")
        return t

    def _weights(self, t: np.ndarray) -> np.ndarray:
        # clipping u (standardised time, data within a few units of 0) keeps the
        # squared distances finite for absurdly far times; it changes nothing nearer
        u = np.clip((t - self.x_offset_[0]) / self.x_scale_[0], -_MAX_ABS_U, _MAX_ABS_U)
        log_h = u[:, None] - self._mu_t[None, :]
        log_h *= self._inv_sd_t[None, :]
        np.square(log_h, out=log_h)
        log_h *= -0.5
        log_h += self._log_prior[None, :]
        return _log_normalise(log_h)[1]

    def responsibilities(self, t_s: Any) -> np.ndarray:
        """GMR weights hₖ(t), (N, K), each row summing to 1 (eq 11)."""
        return self._weights(self._query_times(t_s))

    def predict_values(self, t_s: Any) -> np.ndarray:
        """GMR mean of the six values (N, 6) at times ``t_s`` (eq 13)."""
        t = self._query_times(t_s)
        out = np.empty((t.size, N_OUTPUTS))
        for start in range(0, t.size, BLOCK_ROWS):  # blocks of query times, cache-sized
            tb = t[start:start + BLOCK_ROWS]
            mixed = self._weights(tb) @ self._affine  # (B, 12): Σ hₖ interceptₖ, Σ hₖ slopeₖ
            out[start:start + BLOCK_ROWS] = mixed[:, :N_OUTPUTS] + tb[:, None] * mixed[:, N_OUTPUTS:]
        return out

    def predict(self, t_s: Any) -> tuple[np.ndarray, Rotation]:
        """GMR mean pose at ``t_s``: positions (N, 3) m and a Rotation of length N."""
        return pose_from_values(self.predict_values(t_s), self.reference_)
