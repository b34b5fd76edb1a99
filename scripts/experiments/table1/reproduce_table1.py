"""Reproduce the percussion paper's Table 1 (GP vs GMM, RMSE against the raw
measurements) on the three built-in performances, plus what the paper could not
measure: errors against the ground truth, the GMM's initialisation, an equal
parameter budget, the inducing spacing, kernel locality and a multi-demonstration
fit. Writes docs/results/table1.md and docs/results/figure5.png.

Run:  .venv/bin/python scripts/experiments/table1/reproduce_table1.py
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from percussion_gym.demo.loading import load_demonstration
from percussion_gym.demo.synthetic import BUILTIN_STYLES, retake
from percussion_gym.trajectory.compare import compare_models
from percussion_gym.trajectory.gp import GPTrajectory, _Basis, inducing_times
from percussion_gym.trajectory.metrics import model_errors
from percussion_gym.trajectory.plot import plot_fit

ROOT = Path(__file__).resolve().parents[3]
PAPER = {  # Table 1 of the paper: three recordings
    "gp_position_m": (0.006, 0.006, 0.007),
    "gmm_position_m": (0.0384, 0.083, 0.034),
    "gp_orientation_rad": (0.056, 0.053, 0.0522),
    "gmm_orientation_rad": (0.340, 0.793, 0.304),
}


def table1_section(reports: dict[str, dict]) -> list[str]:
    lines = [
        "## Table 1: RMSE against the raw measurements",
        "",
        "GP: 201 inducing points (every 0.1 s over 20 s), SE kernel, lengthscale chosen by held-out error. "
        "GMM: time-driven GMR with as many components as inducing points (the paper's budget), "
        "k-means++ initialisation (what a default GMM does; see below for the other init).",
        "",
        "| recording | GP position (m) | GMM position (m) | GMM/GP | GP orientation (rad) | GMM orientation (rad) | GMM/GP |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for k in range(3):
        lines.append(
            f"| paper, recording {k + 1} | {PAPER['gp_position_m'][k]:.4f} | {PAPER['gmm_position_m'][k]:.4f} | "
            f"{PAPER['gmm_position_m'][k] / PAPER['gp_position_m'][k]:.1f}× | {PAPER['gp_orientation_rad'][k]:.4f} | "
            f"{PAPER['gmm_orientation_rad'][k]:.3f} | {PAPER['gmm_orientation_rad'][k] / PAPER['gp_orientation_rad'][k]:.1f}× |"
        )
    for name, r in reports.items():
        gp, gmm = r["gp"], r["gmm"]
        lines.append(
            f"| ours, builtin:{name} | {gp['position_rmse_m']:.4f} | {gmm['position_rmse_m']:.4f} | "
            f"{r['gmm_over_gp_position']:.1f}× | {gp['orientation_rmse_rad']:.4f} | {gmm['orientation_rmse_rad']:.3f} | "
            f"{r['gmm_over_gp_orientation']:.1f}× |"
        )
    return lines + [""]


def detail_section(reports: dict[str, dict]) -> list[str]:
    lines = [
        "## Every model, against the measurements and against the ground truth",
        "",
        "The built-ins carry mocap noise of 1.0 mm RMS (3-D) and 0.5° = 0.0087 rad RMS; 'truth' is the noise-free motion.",
        "",
        "| recording | model | params | position (m) | orientation (rad) | position vs truth (m) | orientation vs truth (rad) | fit (s) |",
        "|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    labels = {"gp": "GP", "gmm": "GMM K=M, k-means", "gmm_other_init": "GMM K=M, time bins", "gmm_equal_params": "GMM equal params, k-means"}
    for name, r in reports.items():
        for key, label in labels.items():
            row = r[key]
            lines.append(
                f"| {name} | {label} | {row['n_params']} | {row['position_rmse_m']:.4f} | {row['orientation_rmse_rad']:.4f} | "
                f"{row['position_rmse_m_vs_truth']:.4f} | {row['orientation_rmse_rad_vs_truth']:.4f} | {row['fit_time_s']:.2f} |"
            )
    compression = next(iter(reports.values()))["compression"]
    lines += [
        "",
        f"Compression (GP parameters / raw pose values): {100 * compression:.2f} % (paper: ≈3.5 %).",
        "",
    ]
    return lines


def spacing_section(name: str) -> list[str]:
    measured = load_demonstration(f"builtin:{name}")
    truth = load_demonstration(f"builtin:{name}", truth=True)
    lines = [
        f"## Inducing spacing (builtin:{name})",
        "",
        "| inducing every (s) | parameters | position vs raw (m) | position vs truth (m) | orientation vs truth (rad) |",
        "|---:|---:|---:|---:|---:|",
    ]
    for dt in (0.2, 0.1, 0.075, 0.05, 0.033):
        gp = GPTrajectory(dt).fit(measured)
        raw, true = model_errors(gp, measured), model_errors(gp, truth)
        lines.append(
            f"| {dt} | {gp.n_params} | {raw.position_rmse_m:.4f} | {true.position_rmse_m:.4f} | {true.orientation_rmse_rad:.4f} |"
        )
    return lines + [""]


def locality_section() -> list[str]:
    z = inducing_times(0.0, 20.0, 0.1)
    t = np.linspace(0.0, 20.0, 6001)
    nearest = np.round(t / 0.1).astype(int)
    far = np.abs(np.arange(z.size)[None, :] - nearest[:, None]) >= 10  # ≥ 1 s away
    lines = [
        "## Kernel locality: how far does one inducing value reach?",
        "",
        "The refinement agent perturbs the inducing values of one window at a time; a value's influence "
        "on the pose 1 s or more away should be small. Max |Ã(t)ᵢⱼ| over pairs ≥ 1 s apart, and the Lebesgue "
        "constant max_t Σⱼ |Ã(t)ᵢⱼ| (how much a perturbation can be amplified):",
        "",
        "| kernel | lengthscale (s) | σ² | max weight ≥ 1 s away | Lebesgue constant |",
        "|---|---:|---:|---:|---:|",
    ]
    for kernel in ("se", "matern52"):
        for ell in (0.15, 0.25):
            a = _Basis(z, ell, kernel, 1e-6).regression_matrix(t)
            lines.append(f"| {kernel} | {ell} | 1e-6 | {np.abs(a[far]).max():.1e} | {np.abs(a).sum(axis=1).max():.2f} |")
    return lines + [""]


def multi_demo_section(name: str) -> list[str]:
    from percussion_gym.trajectory.motion_alignment import align_to_reference

    truth = load_demonstration(f"builtin:{name}", truth=True)
    takes = [retake(truth, seed) for seed in range(1, 5)]
    reference = takes[0]
    aligned = align_to_reference(takes[1:], reference)
    lines = [
        f"## Several demonstrations of one piece (builtin:{name})",
        "",
        "Four noisy takes (1 mm, 0.5°) of the same performance, each with its own smooth time warp "
        "(±50–150 ms, tempo ±2 %). The others are aligned to the first by band-limited DTW, then one GP is "
        "fitted over the pooled samples. Errors against the first take's noise-free poses:",
        "",
        "| fit | samples | position vs truth (m) | orientation vs truth (rad) |",
        "|---|---:|---:|---:|",
    ]
    truth_at_take = retake(truth, 1, noise=False)
    single = GPTrajectory().fit(reference)
    pooled = GPTrajectory().fit([reference, *aligned])
    unaligned = GPTrajectory().fit(takes)
    for label, gp, n in (
        ("one take", single, reference.valid.sum()),
        ("four takes, unaligned", unaligned, sum(d.valid.sum() for d in takes)),
        ("four takes, DTW-aligned", pooled, sum(d.valid.sum() for d in (reference, *aligned))),
    ):
        errors = model_errors(gp, truth_at_take)
        lines.append(f"| {label} | {n} | {errors.position_rmse_m:.4f} | {errors.orientation_rmse_rad:.4f} |")
    return lines + [""]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", default=str(ROOT / "docs" / "results"), help="output folder")
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    reports, figure_models = {}, None
    for name in BUILTIN_STYLES:
        measured = load_demonstration(f"builtin:{name}")
        comparison = compare_models([measured], truth=load_demonstration(f"builtin:{name}", truth=True))
        reports[name] = comparison.report
        print(f"{name}: GP {comparison.report['gp']['position_rmse_m']:.4f} m, GMM {comparison.report['gmm']['position_rmse_m']:.4f} m", flush=True)
        if figure_models is None:
            figure_models = (measured, {"GP": comparison.gp, "GMM (K = M, k-means)": comparison.gmms["gmm"], "GMM (K = M, time bins)": comparison.gmms["gmm_other_init"]})
    plot_fit(figure_models[0], figure_models[1], out / "figure5.png")
    lines = [
        "# Table 1 and Figure 5, reproduced",
        "",
        "Command: `.venv/bin/python scripts/experiments/table1/reproduce_table1.py` (writes this file and `figure5.png`). "
        "The paper's recordings are not public; ours are the three built-in synthetic performances "
        "(`percussion-gym inspect --list`), 20 s at 300 Hz with mocap-like noise and occlusion gaps.",
        "",
        *table1_section(reports),
        *detail_section(reports),
        *spacing_section("samba"),
        *locality_section(),
        *multi_demo_section("samba"),
        "![Figure 5: measured vs GP vs GMM](figure5.png)",
        "",
        f"Total run time {time.perf_counter() - start:.0f} s.",
        "",
    ]
    (out / "table1.md").write_text("\n".join(lines))
    print(f"wrote {out / 'table1.md'} and {out / 'figure5.png'}")


if __name__ == "__main__":
    main()
