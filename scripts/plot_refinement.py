"""Learning curves of the refinement agents: similarity against simulated windows.

Reads ``curve.csv`` of PPO runs (agents/train_ppo.py: mean similarity per rollout) and of
CMA-ES runs (agents/cmaes.py: best-so-far and batch mean per evaluation, for CMA-ES and
random search). One full-mode evaluation simulates every window of the piece, so its
x-coordinate is evaluations × windows: both axes count the same simulation work.

Run:  .venv/bin/python scripts/plot_refinement.py --ppo runs/ppo_samba_s0 --cmaes runs/cmaes_samba_s0 \\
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--ppo", type=Path, nargs="*", default=[], help="PPO run directories")
    parser.add_argument("--cmaes", type=Path, nargs="*", default=[], help="cmaes.py output directories")
    parser.add_argument("--windows", type=int, default=20, help="windows per piece (full-mode step = this many)")
    parser.add_argument("--baseline", type=float, required=True, help="zero-action similarity (line)")
    parser.add_argument("--ceiling", type=float, required=True, help="target-vs-target similarity (line)")
    parser.add_argument("--clip-baseline", type=float, help="zero-action whole-clip similarity (the full-mode runs' baseline)")
    parser.add_argument("--ymin", type=float, default=0.0, help="lower end of the similarity axis")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    fig, ax = plt.subplots(figsize=(11, 5))
    for run in args.ppo:
        rows = read_csv(run / "curve.csv")
        x = np.array([float(r["env_steps"]) for r in rows])
        y = np.array([float(r["similarity"]) for r in rows])
        ax.plot(x, y, lw=1, alpha=0.5, label=f"PPO {run.name} (rollout mean)")
        if y.size >= 5:
            k = 5
            ax.plot(x[k - 1:], np.convolve(y, np.ones(k) / k, mode="valid"), lw=2, label=f"PPO {run.name} (5-rollout mean)")
    for run in args.cmaes:
        rows = read_csv(run / "curve.csv")
        for method in sorted({r["method"] for r in rows}):
            part = [r for r in rows if r["method"] == method]
            x = np.array([float(r["env_steps"]) for r in part]) * args.windows
            ax.plot(x, [float(r["best_similarity"]) for r in part], lw=2, label=f"{method} best so far")
            ax.plot(x, [float(r["mean_similarity"]) for r in part], lw=0.8, alpha=0.5, label=f"{method} batch mean")
    ax.axhline(args.baseline, color="k", ls="--", lw=1, label=f"baseline (zero action) {args.baseline:.3f}")
    if args.clip_baseline is not None:
        ax.axhline(args.clip_baseline, color="0.5", ls="-.", lw=1, label=f"full-mode baseline (whole clip) {args.clip_baseline:.3f}")
    ax.axhline(args.ceiling, color="g", ls=":", lw=1.5, label=f"ceiling (target vs target) {args.ceiling:.3f}")
    ax.set_xlabel("simulated 1 s windows (env steps in window mode)")
    ax.set_ylabel("sound similarity")
    ax.set_ylim(args.ymin, 1.0)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax.set_title("Refinement on builtin:samba (PPO: window mean; CMA-ES, random search: whole clip)", fontsize=10)
    fig.tight_layout()
    fig.savefig(args.out, dpi=120)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
