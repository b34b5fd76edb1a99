"""How the GP's prior ridge bridges occlusion gaps (docs/results/gp_gaps.md).

    python scripts/experiments/gp_gaps/measure_gp_gaps.py --out runs/gp_gaps.json

1. The sound chain's fit (Matérn 5/2 every 0.025 s) of train-range built-in and suite
   takes (performers < 1000) at several ridge weights, against the takes' noise-free
   motion (``truth=True``): RMS and worst position and rotation error, and the worst
   acceleration of the fitted instrument.
2. The target renders (the free caxixi along the fitted motion) of the performances
   whose seeds left the basket in v5, at v5's ridge (1e-6) and at v6's (1e-4): seeds
   lost, and the worst acceleration.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from percussion_gym.audio.render import TargetFit, render_poses, target_poses
from percussion_gym.demo.loading import load_demonstration
from percussion_gym.trajectory.gp import GPTrajectory

WEIGHTS = (1e-6, 3e-5, 1e-4, 3e-4, 1e-3)
TAKES = [f"{source}:{style}/{performer}" for source in ("builtin", "suite") for style in ("samba", "tilt", "eighths")
         for performer in (1, 2, 531, 632, 777)]
# the performances whose target renders lost seeds in v5 (check_renders.py on the generalist's
# context store); tilt/1001 is a test performer, measured here only as the failure's diagnosis
LOSING = ["suite:samba/531", "suite:tilt/632", "builtin:eighths/500", "builtin:tilt/1001"]
DT_S = 0.0005  # the physics step: accelerations on the grid the weld follows


def fit_errors(name: str, weight: float) -> dict:
    """The fit of ``name`` at ridge ``weight`` against its noise-free motion."""
    demo, truth = load_demonstration(name), load_demonstration(name, truth=True)
    valid_t = demo.t[demo.valid]
    t = truth.t[(truth.t >= valid_t[0]) & (truth.t <= valid_t[-1])]
    rows = np.searchsorted(truth.t, t)
    gp = GPTrajectory(0.025, kernel="matern52", prior_weight=weight).fit(demo)
    position, rotation = gp.predict(t)
    position_error = np.linalg.norm(position - truth.position[rows], axis=1)
    rotation_error = (rotation.inv() * truth.rotation[rows]).magnitude()
    grid = np.arange(t[0], t[-1], DT_S)
    accel = np.linalg.norm(np.gradient(np.gradient(gp.predict(grid)[0], DT_S, axis=0), DT_S, axis=0), axis=1)
    return {"position_rms_mm": 1e3 * float(np.sqrt(np.mean(position_error**2))),
            "position_max_mm": 1e3 * float(position_error.max()),
            "rotation_rms_deg": float(np.degrees(np.sqrt(np.mean(rotation_error**2)))),
            "rotation_max_deg": float(np.degrees(rotation_error.max())),
            "max_accel_m_s2": float(accel.max()), "lengthscale_s": float(gp.lengthscale_)}


def escapes(name: str, weight: float, draws: int) -> dict:
    """Seeds lost by ``draws`` target renders of ``name`` along the fit at ``weight``."""
    t, poses = target_poses(load_demonstration(name), fit=TargetFit("matern52", 0.025, weight))
    accel = np.linalg.norm(np.gradient(np.gradient(poses[:, :3], DT_S, axis=0), DT_S, axis=0), axis=1)
    lost = [render_poses(t, poses, np.random.default_rng(draw)).n_escaped_seeds for draw in range(draws)]
    return {"seeds_lost_per_render": lost, "max_accel_m_s2": float(accel.max())}


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--draws", type=int, default=3, help="target renders per losing performance and weight")
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args(argv)
    report = {"weights": list(WEIGHTS), "fits": {}, "renders": {}}
    for name in TAKES:
        report["fits"][name] = {str(w): fit_errors(name, w) for w in WEIGHTS}
        print(name, " ".join(f"{report['fits'][name][str(w)]['position_rms_mm']:.2f}" for w in WEIGHTS), flush=True)
    for figure in ("position_rms_mm", "rotation_rms_deg", "position_max_mm", "max_accel_m_s2"):
        table = np.array([[report["fits"][n][str(w)][figure] for w in WEIGHTS] for n in TAKES])
        report[f"median_{figure}"] = dict(zip(map(str, WEIGHTS), np.median(table, axis=0).tolist()))
        best = np.bincount(table.argmin(1), minlength=len(WEIGHTS))
        report[f"best_count_{figure}"] = dict(zip(map(str, WEIGHTS), best.tolist()))
        print(figure, "median", report[f"median_{figure}"], "best on", report[f"best_count_{figure}"], flush=True)
    for name in LOSING:
        report["renders"][name] = {str(w): escapes(name, w, args.draws) for w in (1e-6, 1e-4)}
        print(name, report["renders"][name], flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=1))
    return report


if __name__ == "__main__":
    main()
