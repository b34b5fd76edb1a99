"""Which GP makes the robot's sound baseline? Robot similarity to the human's sound for
inducing spacings and kernels, on the whole built-ins, against a random shake.

Run:  .venv/bin/python scripts/experiments/sound_baselines/compare_sound_baselines.py --out docs/results/sound_baselines.md
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402

import numpy as np  # noqa: E402

from percussion_gym.audio.render import render_robot  # noqa: E402
from percussion_gym.audio.target import TargetSound  # noqa: E402
from percussion_gym.demo.loading import load_demonstration  # noqa: E402
from percussion_gym.reproduction import ReproductionConfig, reproduce  # noqa: E402
from scripts.common import write_document  # noqa: E402

STYLES = ("samba", "eighths", "tilt")
CONFIGS = [(0.1, "se"), (0.1, "matern52"), (0.05, "se"), (0.05, "matern52")]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", help="write the table to this markdown file")
    args = parser.parse_args()
    results: dict[tuple, dict[str, str]] = {}
    chance = {}
    for style in STYLES:
        demo = load_demonstration(f"builtin:{style}")
        target = TargetSound.build(demo, np.random.default_rng(0))
        chance[style] = target.score(target.random.audio)[0]
        for dt, kernel in CONFIGS:
            reproduction = reproduce(demo, ReproductionConfig(kernel=kernel, inducing_dt_s=dt))
            robot = render_robot(reproduction.t_ref_s, reproduction.q_ref, np.random.default_rng(11))
            score = target.score(robot.audio)[0]
            results.setdefault((dt, kernel), {})[style] = f"{score:.3f} / {robot.events_per_s:.0f}"
            print(style, dt, kernel, results[(dt, kernel)][style], flush=True)
        results.setdefault(("target", ""), {})[style] = f"{target.target.events_per_s:.0f} impacts/s"
    lines = [
        "# Sound baseline: GP spacing and kernel",
        "",
        "Command: `.venv/bin/python scripts/experiments/sound_baselines/compare_sound_baselines.py --out docs/results/sound_baselines.md`. "
        "Whole 20 s built-ins, 6 seeds; robot similarity to the target / robot impacts per second.",
        "",
        "| GP | " + " | ".join(STYLES) + " |",
        "|---|" + "---:|" * len(STYLES),
    ]
    for (dt, kernel), row in results.items():
        label = "the human (target render)" if dt == "target" else f"{dt:g} s, {kernel}"
        lines.append(f"| {label} | " + " | ".join(row[s] for s in STYLES) + " |")
    lines.append("| random shake (chance) | " + " | ".join(f"{chance[s]:.3f}" for s in STYLES) + " |")
    write_document(args.out, "\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
