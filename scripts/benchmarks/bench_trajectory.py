"""Benchmark: GP prediction of 6000 poses × 6 DoF from 200 inducing points, three
ways in one run, plus the fit time.

  cached   : Ã(t) cached per query grid, prediction = one matrix product (ours)
  direct   : the paper's equation as written, kernel built and solved every call
  sklearn  : scikit-learn GaussianProcessRegressor.predict with the same kernel,
             conditioned on the inducing values (the peer), if installed

Run:  .venv/bin/python scripts/benchmarks/bench_trajectory.py [--out docs/benchmarks.md]
Figures are medians of repeated runs; ratios are measured side by side.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # one core, as the figures state; set before numpy loads

import argparse
import platform

import numpy as np
from scipy.linalg import cho_factor, cho_solve

from percussion_gym.demo.loading import load_demonstration
from percussion_gym.trajectory.gp import GPTrajectory
from percussion_gym.trajectory.kernels import kernel_matrix
from scripts.common import median_time, write_section

N_QUERY = 6000


def direct_prediction(gp: GPTrajectory, t: np.ndarray) -> np.ndarray:
    """p(t) = γ̄ + k(t, Z) [K(Z, Z) + σ²I]⁻¹ (γ − γ̄), everything rebuilt per call."""
    z, gamma = gp.inducing_times_, gp.inducing_values_
    kzz = kernel_matrix(z, z, gp.lengthscale_, gp.kernel) + gp.noise_var * np.eye(z.size)
    mean = gamma.mean(axis=0)
    return mean + kernel_matrix(t, z, gp.lengthscale_, gp.kernel) @ cho_solve(cho_factor(kzz), gamma - mean)


def sklearn_predictor(gp: GPTrajectory):
    """A fitted scikit-learn GP with the same kernel on (Z, γ), or None."""
    try:
        from sklearn.gaussian_process import GaussianProcessRegressor
        from sklearn.gaussian_process.kernels import RBF, Matern
    except ImportError:
        return None
    kernel = RBF(gp.lengthscale_, "fixed") if gp.kernel == "se" else Matern(gp.lengthscale_, "fixed", nu=2.5)
    peer = GaussianProcessRegressor(kernel, alpha=gp.noise_var, optimizer=None, normalize_y=False)
    mean = gp.inducing_values_.mean(axis=0)
    peer.fit(gp.inducing_times_[:, None], gp.inducing_values_ - mean)
    return lambda t: peer.predict(t[:, None]) + mean


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeat", type=int, default=50)
    parser.add_argument("--out", help="append the results as a markdown section to this file")
    args = parser.parse_args()

    demo = load_demonstration("builtin:samba")
    gp = GPTrajectory(lengthscale_s=0.15).fit(demo)
    t = np.linspace(0.0, demo.duration_s, N_QUERY)
    gp.predict_values(t)  # fills the cache for this grid
    moved = gp.with_values(gp.inducing_values_ + 0.001)

    results = {
        "cached (ours)": median_time(lambda: moved.predict_values(t), args.repeat),
        "direct formula": median_time(lambda: direct_prediction(moved, t), max(args.repeat // 5, 5)),
    }
    peer = sklearn_predictor(moved)
    if peer is not None:
        np.testing.assert_allclose(peer(t), moved.predict_values(t), atol=1e-6)
        results["scikit-learn GPR.predict"] = median_time(lambda: peer(t), max(args.repeat // 5, 5))
    np.testing.assert_allclose(direct_prediction(moved, t), moved.predict_values(t), atol=1e-8)
    fit_fixed = median_time(lambda: GPTrajectory(lengthscale_s=0.15).fit(demo), 5)
    fit_auto = median_time(lambda: GPTrajectory().fit(demo), 3)

    cached = results["cached (ours)"]
    lines = [
        "## GP trajectory (`scripts/benchmarks/bench_trajectory.py`)",
        "",
        f"Command: `.venv/bin/python scripts/benchmarks/bench_trajectory.py --out docs/benchmarks.md` "
        f"({platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"BLAS threads: {os.environ['OPENBLAS_NUM_THREADS']}); medians.",
        "",
        f"Predict {N_QUERY} poses × 6 DoF from {gp.inducing_times_.size} inducing points (samba, SE kernel):",
        "",
        "| method | time (ms) | vs cached |",
        "|---|---:|---:|",
    ]
    for name, seconds in results.items():
        lines.append(f"| {name} | {seconds * 1e3:.3f} | {seconds / cached:.1f}× |")
    lines += [
        f"| paper (reported, GPflow) | 80 | {0.080 / cached:.0f}× |",
        "",
        f"Fit of {demo.valid.sum()} samples: {fit_fixed * 1e3:.0f} ms with the lengthscale given, "
        f"{fit_auto * 1e3:.0f} ms choosing it by held-out error (5 candidates + final fit).",
        "",
    ]
    write_section(args.out, "## GP trajectory", "\n".join(lines))


if __name__ == "__main__":
    main()
