"""The GMM/GMR baseline: EM recovers a known mixture, GMR reproduces a smooth curve,
log-likelihood history, determinism, both initialisations on a built-in demo (and
the DESIGN's claim that time-bin init beats k-means init), parameter counting,
degenerate initial sets, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from percussion_gym.demo.demonstration import Demonstration
from percussion_gym.demo.loading import load_demonstration
from percussion_gym.errors import TrajectoryError
from percussion_gym.trajectory.features import PoseSamples
from percussion_gym.trajectory.gmm import PARAMS_PER_COMPONENT, GMMTrajectory
from percussion_gym.trajectory.rotations import geodesic_angle

GP_VALUES = 201 * 6  # inducing values of the paper's GP (20 s at 0.1 s, six outputs)


# ------------------------------------------------------------------ helpers
def rmse_against(model: GMMTrajectory, reference: Demonstration, mask: np.ndarray | None = None) -> tuple[float, float]:
    """(position RMSE m — sqrt of the mean squared 3-D error norm —, geodesic angle RMSE rad)."""
    ok = reference.valid if mask is None else mask & reference.valid
    position, rotation = model.predict(reference.t[ok])
    pos = float(np.sqrt(np.mean(np.sum((position - reference.position[ok]) ** 2, axis=1))))
    angle = geodesic_angle(rotation, Rotation.from_quat(reference.quat_xyzw[ok]))
    return pos, float(np.sqrt(np.mean(angle**2)))


def smooth_pose(t: np.ndarray) -> tuple[np.ndarray, Rotation]:
    position = np.stack(
        [0.3 + 0.1 * np.sin(0.5 * t), -0.1 + 0.05 * np.cos(0.3 * t), 0.02 * np.sin(0.4 * t + 1.0)], axis=1
    )
    rotvec = np.stack([0.2 * np.sin(0.5 * t), 0.1 * np.cos(0.25 * t), 0.05 * np.sin(0.35 * t)], axis=1)
    return position, Rotation.from_rotvec(rotvec)


def smooth_demo(missing: np.ndarray | None = None, rate_hz: float = 100.0, duration_s: float = 20.0) -> Demonstration:
    t = np.arange(int(round(duration_s * rate_hz)) + 1) / rate_hz
    position, rotation = smooth_pose(t)
    noise = np.random.default_rng(1).normal(0.0, 1e-4, position.shape)
    return Demonstration(t, position + noise, rotation, missing=missing, name="smooth")


TRUE_WEIGHTS = np.array([0.4, 0.3, 0.3])
TRUE_MEANS = np.array(
    [
        [2.0, 0.5, -1.0, 0.0, 0.2, 1.0, -0.5],
        [5.0, -1.0, 1.5, 0.8, -0.6, 0.0, 0.5],
        [8.0, 1.5, 0.0, -1.2, 0.9, -1.0, 0.0],
    ]
)


def true_covariances() -> np.ndarray:
    rng = np.random.default_rng(7)
    covs = []
    for _ in range(3):
        a = rng.normal(0.0, 0.25, (7, 7))
        cov = a @ a.T + 0.05 * np.eye(7)
        cov[0, :] *= 2.0  # a wider spread in time than in the values
        cov[:, 0] *= 2.0
        covs.append(cov)
    return np.array(covs)


@pytest.fixture(scope="module")
def mixture_samples() -> PoseSamples:
    rng = np.random.default_rng(3)
    covs = true_covariances()
    counts = (TRUE_WEIGHTS * 3000).astype(int)
    x = np.vstack([rng.multivariate_normal(m, c, size=n) for m, c, n in zip(TRUE_MEANS, covs, counts)])
    x = x[rng.permutation(x.shape[0])]
    return PoseSamples(x[:, 0], x[:, 1:], Rotation.identity(), float(x[:, 0].min()), float(x[:, 0].max()))


# ------------------------------------------------------------ EM correctness
@pytest.mark.parametrize("init", ["kmeans", "time_bins"])
def test_recovers_known_mixture(mixture_samples: PoseSamples, init: str) -> None:
    model = GMMTrajectory(3, init=init, tol=1e-8, max_iter=500).fit_samples(mixture_samples)
    assert model.converged_
    order = np.argsort(model.means_[:, 0])
    np.testing.assert_allclose(model.weights_[order], TRUE_WEIGHTS, atol=0.02)
    np.testing.assert_allclose(model.means_[order], TRUE_MEANS, atol=0.1)
    covs = true_covariances()
    for k, j in enumerate(order):
        rel = np.linalg.norm(model.covariances_[j] - covs[k]) / np.linalg.norm(covs[k])
        assert rel < 0.15, (k, rel)


def test_fitted_parameters_are_valid(mixture_samples: PoseSamples) -> None:
    model = GMMTrajectory(3, init="kmeans").fit_samples(mixture_samples)
    assert model.weights_.shape == (3,) and model.means_.shape == (3, 7) and model.covariances_.shape == (3, 7, 7)
    assert np.isclose(model.weights_.sum(), 1.0) and (model.weights_ > 0).all()
    np.testing.assert_allclose(model.covariances_, np.swapaxes(model.covariances_, 1, 2), atol=1e-12)
    assert (np.linalg.eigvalsh(model.covariances_) > 0).all()
    assert model.n_samples_ == mixture_samples.t_s.size
    assert model.log_likelihood_ == model.log_likelihood_history_[-1]
    assert model.log_likelihood_history_.size == model.n_iter_ + 1
    # the stored (original-unit) parameters reproduce the data's overall mean
    np.testing.assert_allclose(model.weights_ @ model.means_, model.x_offset_, atol=1e-8)


def test_log_likelihood_history_non_decreasing(mixture_samples: PoseSamples) -> None:
    # tol=0: run until the log-likelihood stops changing at all (or max_iter)
    model = GMMTrajectory(3, init="kmeans", tol=0.0, max_iter=200).fit_samples(mixture_samples)
    history = model.log_likelihood_history_
    assert history.size == model.n_iter_ + 1 >= 4
    assert np.all(np.diff(history) >= -1e-10 * max(1.0, abs(history[-1])))
    assert history[-1] > history[0]
    # many components on a real demo: still monotone (reg_covar well below the variances)
    many = GMMTrajectory(24, init="kmeans", tol=1e-7, max_iter=150).fit(load_demonstration("builtin:tilt"))
    assert many.n_iter_ > 20
    assert np.all(np.diff(many.log_likelihood_history_) >= -1e-9 * abs(many.log_likelihood_))


def test_gmr_reproduces_smooth_curve() -> None:
    demo = smooth_demo()
    model = GMMTrajectory(8).fit(demo)
    t = np.linspace(0.0, 20.0, 777)
    position, rotation = model.predict(t)
    true_position, true_rotation = smooth_pose(t)
    pos = np.sqrt(np.mean(np.sum((position - true_position) ** 2, axis=1)))
    ang = np.sqrt(np.mean(geodesic_angle(rotation, true_rotation) ** 2))
    assert pos < 0.008, pos  # 0.1 m amplitude; measured ≈ 0.0044 m
    assert ang < 0.015, ang  # 0.2 rad amplitude; measured ≈ 0.0087 rad
    # more components, smaller error
    finer = GMMTrajectory(16).fit(demo)
    p16, _ = finer.predict(t)
    assert np.sqrt(np.mean(np.sum((p16 - true_position) ** 2, axis=1))) < pos


def test_gmr_is_eq_13_mixture_of_conditional_means() -> None:
    model = GMMTrajectory(5, init="kmeans").fit(smooth_demo())
    t = np.array([0.0, 3.3, 10.0, 19.9])
    h = model.responsibilities(t)
    np.testing.assert_allclose(h.sum(axis=1), 1.0)
    mu, cov = model.means_, model.covariances_
    expected = np.zeros((t.size, 6))
    for k in range(5):  # the textbook formula, one component at a time
        cond = mu[k, 1:][None, :] + np.outer(t - mu[k, 0], cov[k, 1:, 0] / cov[k, 0, 0])
        expected += h[:, [k]] * cond
    np.testing.assert_allclose(model.predict_values(t), expected, rtol=1e-9, atol=1e-12)
    # the weights themselves: πₖ N(t; μₜ, Σₜₜ), normalised
    dens = model.weights_ * np.exp(-0.5 * (t[:, None] - mu[:, 0]) ** 2 / cov[:, 0, 0]) / np.sqrt(cov[:, 0, 0])
    np.testing.assert_allclose(h, dens / dens.sum(axis=1, keepdims=True), rtol=1e-9, atol=1e-300)


def test_predictions_are_valid_poses_even_far_away() -> None:
    model = GMMTrajectory(6).fit(smooth_demo())
    t = np.array([-1e300, -1e6, -50.0, 0.0, 7.5, 20.0, 1e3, 1e300])
    values = model.predict_values(t)
    assert values.shape == (t.size, 6) and not np.isnan(values).any()
    h = model.responsibilities(t)
    assert np.isfinite(h).all() and np.allclose(h.sum(axis=1), 1.0)
    position, rotation = model.predict(t[1:-1])
    assert position.shape == (6, 3) and len(rotation) == 6 and np.isfinite(position).all()
    np.testing.assert_allclose(np.linalg.norm(rotation.as_quat(), axis=1), 1.0)
    # scalars and lists are accepted
    p1, r1 = model.predict(3.0)
    assert p1.shape == (1, 3) and len(r1) == 1
    assert model.predict_values([1.0, 2.0]).shape == (2, 6)


def test_determinism() -> None:
    demo = smooth_demo()
    a = GMMTrajectory(12, init="kmeans", seed=5).fit(demo)
    b = GMMTrajectory(12, init="kmeans", seed=5).fit(demo)
    for name in ("weights_", "means_", "covariances_", "log_likelihood_history_"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert a.n_iter_ == b.n_iter_
    c = GMMTrajectory(12, init="kmeans", seed=6).fit(demo)
    assert not np.array_equal(a.means_, c.means_)
    d = GMMTrajectory(12, init="time_bins", seed=1).fit(demo)
    e = GMMTrajectory(12, init="time_bins", seed=2).fit(demo)  # no randomness at all
    assert np.array_equal(d.covariances_, e.covariances_)


def test_sklearn_estimator_shape() -> None:
    model = GMMTrajectory(4, init="kmeans", max_iter=7, tol=1e-3, reg_covar=1e-5, seed=3)
    assert (model.n_components, model.init, model.max_iter, model.tol, model.reg_covar, model.seed) == (
        4, "kmeans", 7, 1e-3, 1e-5, 3
    )
    assert not [name for name in vars(model) if name.endswith("_")]
    assert model.fit(smooth_demo()) is model
    assert model.n_iter_ <= 7 and isinstance(model.converged_, bool)


def test_pooled_demonstrations() -> None:
    a = smooth_demo()
    b = a.replace(position_m=a.position + 0.002)
    model = GMMTrajectory(8).fit([a, b])
    assert model.n_samples_ == 2 * a.n_samples
    single = GMMTrajectory(8).fit(a)
    shift = model.predict_values(a.t)[:, :3] - single.predict_values(a.t)[:, :3]
    assert abs(np.median(shift) - 0.001) < 5e-4  # the pooled fit runs between the two


# ---------------------------------------------------- degenerate initial sets
def test_empty_time_bins_inside_a_gap() -> None:
    t = np.arange(2001) / 100.0
    missing = (t > 6.0) & (t < 9.0)  # 3 s without samples: several empty bins
    demo = smooth_demo(missing=missing)
    model = GMMTrajectory(40).fit(demo)
    values = model.predict_values(t)
    assert np.isfinite(values).all()
    pos, _ = rmse_against(model, demo)
    assert pos < 0.005


@pytest.mark.parametrize("init", ["kmeans", "time_bins"])
def test_as_many_components_as_samples(init: str) -> None:
    demo = smooth_demo(rate_hz=30.0, duration_s=2.0)  # 61 samples
    model = GMMTrajectory(demo.n_samples, init=init, max_iter=5).fit(demo)
    assert model.weights_.shape == (61,)
    assert np.isfinite(model.predict_values(demo.t)).all()


def test_kmeans_with_duplicate_points() -> None:
    t = np.linspace(0.0, 1.0, 200)
    y = np.zeros((200, 6))
    y[100:] = 1.0  # only two distinct values per output; many coincident centres possible
    samples = PoseSamples(np.round(t, 1), y, Rotation.identity(), 0.0, 1.0)
    model = GMMTrajectory(30, init="kmeans", max_iter=10).fit_samples(samples)
    assert np.isfinite(model.means_).all() and np.isclose(model.weights_.sum(), 1.0)


# ------------------------------------------------------------- parameters
def test_n_params_and_budget_are_consistent() -> None:
    assert PARAMS_PER_COMPONENT == 1 + 7 + 28
    assert GMMTrajectory(201).n_params == 201 * 36
    assert GMMTrajectory.components_for_budget(GP_VALUES) == 33
    for budget in range(36, 8000, 13):
        k = GMMTrajectory.components_for_budget(budget)
        assert GMMTrajectory(k).n_params <= budget < GMMTrajectory(k + 1).n_params
    with pytest.raises(TrajectoryError, match="budget"):
        GMMTrajectory.components_for_budget(35)


# ------------------------------------------------------------- bad input
def test_bad_input() -> None:
    demo = smooth_demo(rate_hz=30.0, duration_s=2.0)
    for k in (0, -1, 2.5, True, "3"):
        with pytest.raises(TrajectoryError, match="n_components"):
            GMMTrajectory(k).fit(demo)
    with pytest.raises(TrajectoryError, match="exceeds the 61 valid samples"):
        GMMTrajectory(62).fit(demo)
    with pytest.raises(TrajectoryError, match="unknown init 'random'"):
        GMMTrajectory(3, init="random").fit(demo)
    for name, value in (("max_iter", 0), ("tol", -1.0), ("reg_covar", float("nan"))):
        with pytest.raises(TrajectoryError, match=name):
            GMMTrajectory(3, **{name: value}).fit(demo)
    with pytest.raises(TrajectoryError, match="before fit"):
        GMMTrajectory(3).predict([0.0])
    with pytest.raises(TrajectoryError, match="Demonstration"):
        GMMTrajectory(3).fit([])
    model = GMMTrajectory(3).fit(demo)
    for bad in ([0.0, np.nan], [np.inf], [[0.0, 1.0]]):
        with pytest.raises(TrajectoryError, match="not finite|one-dimensional"):
            model.predict(bad)
    with pytest.raises(TrajectoryError):
        GMMTrajectory(3).fit_samples(PoseSamples(np.zeros(4), np.zeros((4, 5)), Rotation.identity(), 0.0, 0.0))
    assert issubclass(TrajectoryError, ValueError)


# ------------------------------------------------ the built-in demonstration
@pytest.fixture(scope="module")
def samba() -> tuple[Demonstration, Demonstration]:
    return load_demonstration("builtin:samba"), load_demonstration("builtin:samba", truth=True)


@pytest.fixture(scope="module")
def samba_fits(samba) -> dict[tuple[int, str], GMMTrajectory]:
    demo, _ = samba
    k_equal = GMMTrajectory.components_for_budget(GP_VALUES)
    return {
        (k, init): GMMTrajectory(k, init=init).fit(demo)
        for k in (201, k_equal)
        for init in ("time_bins", "kmeans")
    }


def test_both_inits_fit_the_builtin_demo(samba, samba_fits) -> None:
    demo, truth = samba
    for (k, init), model in samba_fits.items():
        assert model.means_.shape == (k, 7)
        assert np.all(np.diff(model.log_likelihood_history_) >= -1e-9 * abs(model.log_likelihood_)), (k, init)
        position, rotation = model.predict(demo.t)
        assert np.isfinite(position).all()
        np.testing.assert_allclose(np.linalg.norm(rotation.as_quat(), axis=1), 1.0)
        pos, ang = rmse_against(model, demo)
        assert pos < 0.03 and ang < 0.15, (k, init, pos, ang)  # measured ≤ 0.0214 m, 0.108 rad
        pos_truth, _ = rmse_against(model, truth)
        assert pos_truth < 0.03


def test_time_bins_beat_kmeans_on_the_builtin_demo(samba, samba_fits) -> None:
    """DESIGN: time-bin init is far better than k-means init. True with K = 201
    (measured ≈ 0.0028 m vs 0.021 m, 0.015 vs 0.105 rad); at the equal-parameter
    K = 33 both over-smooth and the gap shrinks to a few per cent (0.0209 vs 0.0214 m)."""
    demo, truth = samba
    tb_pos, tb_ang = rmse_against(samba_fits[201, "time_bins"], demo)
    km_pos, km_ang = rmse_against(samba_fits[201, "kmeans"], demo)
    assert tb_pos < 0.006 and tb_ang < 0.03
    assert tb_pos < km_pos / 4 and tb_ang < km_ang / 4
    assert rmse_against(samba_fits[201, "time_bins"], truth)[0] < 0.006
    eq_tb, _ = rmse_against(samba_fits[33, "time_bins"], demo)
    eq_km, _ = rmse_against(samba_fits[33, "kmeans"], demo)
    assert eq_tb <= 1.15 * eq_km  # not clearly worse (measured 0.98x; EM's local optimum moves with the BLAS)
    assert eq_tb > 3 * tb_pos  # equal parameters: far fewer components, far coarser
