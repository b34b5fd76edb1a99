"""Learning curves of the refinement agents: similarity against simulated windows.

Reads ``curve.csv`` of PPO runs (agents/train_ppo.py: mean similarity per rollout) and of
CMA-ES runs (agents/cmaes.py: best-so-far and batch mean per evaluation, for CMA-ES and
random search). One full-mode evaluation simulates every window of the piece, so its
x-coordinate is evaluations × windows: both axes count the same simulation work.

``--gain`` plots PPO runs only, as each rollout's similarity minus the zero action's on
the same seed states (runs on different env versions then share one scale).

Run:  .venv/bin/python scripts/experiments/refinement/plot_refinement.py --ppo runs/ppo_samba_s0 --cmaes runs/cmaes_samba_s0 \\
          --windows 20 --baseline 0.642 --clip-baseline 0.670 --ceiling 0.967 --out docs/results/refinement_curve.png
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def read_csv(path: Path) -> list[dict[str, str]]:
    with path.open() as f:
        return list(csv.DictReader(f))


def main(argv: list[str] | None = None):
    """Draw and save the figure; returns it (for tests)."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--ppo", type=Path, nargs="*", default=[], help="PPO run directories")
    parser.add_argument("--cmaes", type=Path, nargs="*", default=[], help="cmaes.py output directories")
    parser.add_argument("--windows", type=int, default=20, help="windows per piece (full-mode step = this many)")
    parser.add_argument("--baseline", type=float, required=True, help="zero-action similarity (line)")
    parser.add_argument("--ceiling", type=float, required=True, help="target-vs-target similarity (line)")
    parser.add_argument("--clip-baseline", type=float, help="zero-action whole-clip similarity (the full-mode runs' baseline)")
    parser.add_argument("--ymin", type=float, default=0.0, help="lower end of the similarity axis")
    parser.add_argument("--labels", nargs="*", default=[], help="legend names of the PPO runs (default: folder names)")
    parser.add_argument("--gain", action="store_true", help="PPO only: similarity minus the zero action's (module doc)")
    parser.add_argument("--smooth", type=int, default=5, help="rollouts per moving mean")
    parser.add_argument("--xmin", type=float, help="first env step shown (to zoom on runs continued from a checkpoint)")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    if args.gain and args.cmaes:
        parser.error("--gain plots PPO runs only (CMA-ES rows have no per-rollout baseline)")
    if args.labels and len(args.labels) != len(args.ppo):
        parser.error(f"--labels: {len(args.labels)} names for {len(args.ppo)} PPO runs")
    fig, ax = plt.subplots(figsize=(11, 5))
    k = max(1, args.smooth)
    for i, run in enumerate(args.ppo):
        rows = read_csv(run / "curve.csv")
        name = args.labels[i] if args.labels else run.name
        x = np.array([float(r["env_steps"]) for r in rows])
        y = np.array([float(r["similarity"]) for r in rows])
        if args.gain:
            y = y - np.array([float(r["baseline_similarity"]) for r in rows])
        else:
            ax.plot(x, y, lw=1, alpha=0.5, label=f"PPO {name} (rollout mean)")
        if y.size >= k:
            ax.plot(x[k - 1:], np.convolve(y, np.ones(k) / k, mode="valid"), lw=2, label=f"PPO {name} ({k}-rollout mean)")
    for run in args.cmaes:
        rows = read_csv(run / "curve.csv")
        for method in sorted({r["method"] for r in rows}):
            part = [r for r in rows if r["method"] == method]
            x = np.array([float(r["env_steps"]) for r in part]) * args.windows
            ax.plot(x, [float(r["best_similarity"]) for r in part], lw=2, label=f"{method} best so far")
            ax.plot(x, [float(r["mean_similarity"]) for r in part], lw=0.8, alpha=0.5, label=f"{method} batch mean")
    if args.gain:
        ax.axhline(0.0, color="k", ls="--", lw=1, label="zero action")
        ax.axhline(args.ceiling - args.baseline, color="g", ls=":", lw=1.5,
                   label=f"ceiling − baseline {args.ceiling - args.baseline:.3f}")
        ax.axhline(0.5 * (args.ceiling - args.baseline), color="r", ls=":", lw=1, label="G = 0.5")
        ax.set_xlabel("env steps (simulated 1 s windows)")
        ax.set_ylabel("rollout similarity − zero action's")
        ax.legend(fontsize=8, loc="upper left")
        ax.set_title("PPO on builtin:samba: training rollouts' gain over the zero action", fontsize=10)
        return finish(fig, args.out, args.xmin)
    ax.axhline(args.baseline, color="k", ls="--", lw=1, label=f"baseline (zero action) {args.baseline:.3f}")
    if args.clip_baseline is not None:
        ax.axhline(args.clip_baseline, color="0.5", ls="-.", lw=1, label=f"full-mode baseline (whole clip) {args.clip_baseline:.3f}")
    ax.axhline(args.ceiling, color="g", ls=":", lw=1.5, label=f"ceiling (target vs target) {args.ceiling:.3f}")
    ax.set_xlabel("simulated 1 s windows (env steps in window mode)")
    ax.set_ylabel("sound similarity")
    ax.set_ylim(args.ymin, 1.0)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax.set_title("Refinement on builtin:samba (PPO: window mean; CMA-ES, random search: whole clip)", fontsize=10)
    return finish(fig, args.out, args.xmin)


def finish(fig, out: Path, xmin: float | None = None):
    if xmin is not None:
        fig.axes[0].set_xlim(left=xmin)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    print(f"wrote {out}")
    return fig


if __name__ == "__main__":
    main()
