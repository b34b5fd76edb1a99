"""Choose the default seed count: sound quality against simulation speed.

For each seed count, on the first ``--seconds`` of each built-in:

* quality: the raw similarity terms between two target renders that differ only in the
  seeds' initial state (the ceiling). A low ceiling means the sound is dominated by the
  seeds' chaos, which makes the reward noisy; more seeds average it out;
* distinctness: the raw rhythm/tempo terms between the target and the same style at
  another performer seed (a different performance); a useful sound keeps these well
  below the ceiling;
* speed: the real-time factor of the robot scene on the baseline reproduction and of
  the target scene (one core).

Run:  .venv/bin/python scripts/experiments/seed_count/choose_seed_count.py --out docs/results/seed_count.md
(rewrites the table; the "Choice" paragraph below it in that file is written by hand)
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # one core, as the figures state

import argparse  # noqa: E402
import platform  # noqa: E402

import numpy as np  # noqa: E402

from percussion_gym.audio.features import compute_features  # noqa: E402
from percussion_gym.audio.render import render_robot, render_target  # noqa: E402
from percussion_gym.audio.similarity import raw_terms  # noqa: E402
from percussion_gym.audio.synthesis import RATE  # noqa: E402
from percussion_gym.demo.loading import load_demonstration  # noqa: E402
from percussion_gym.reproduction import reproduce  # noqa: E402
from percussion_gym.sim.scene import DEFAULT_N_SEEDS, robot_scene, target_scene  # noqa: E402
from scripts.common import write_document  # noqa: E402

STYLES = ("samba", "tilt")


def measure(n_seeds: int, seconds: float) -> dict[str, float]:
    rows = []
    target_model, robot_model = target_scene(n_seeds=n_seeds), robot_scene(n_seeds=n_seeds)
    for style in STYLES:
        demo = load_demonstration(f"builtin:{style}").slice_time(0.0, seconds)
        other = load_demonstration(f"builtin:{style}/1").slice_time(0.0, seconds)
        first = render_target(demo, np.random.default_rng(0), model=target_model)
        second = render_target(demo, np.random.default_rng(1), model=target_model)
        different = render_target(other, np.random.default_rng(0), model=target_model)
        reproduction = reproduce(demo)
        robot = render_robot(reproduction.t_ref_s, reproduction.q_ref, np.random.default_rng(0), model=robot_model)
        f1, f2, f3 = (compute_features(r.audio, RATE) for r in (first, second, different))
        ceiling, apart = raw_terms(f1, f2), raw_terms(f1, f3)
        rows.append({
            "ceiling_rhythm": ceiling["rhythm"], "ceiling_tempo": ceiling["tempo"], "ceiling_timbre": ceiling["timbre"],
            "other_rhythm": apart["rhythm"], "events_per_s": first.events_per_s,
            "target_rtf": first.realtime_factor, "robot_rtf": robot.realtime_factor,
            "escaped": first.n_escaped_seeds + second.n_escaped_seeds + robot.n_escaped_seeds,
        })
    return {key: float(np.mean([row[key] for row in rows])) if key != "escaped" else sum(r[key] for r in rows) for key in rows[0]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--counts", type=int, nargs="+", default=[2, 4, 6, 8, 10, 16])
    parser.add_argument("--seconds", type=float, default=8.0)
    parser.add_argument("--out", help="write the table to this markdown file")
    args = parser.parse_args()
    lines = [
        "# Seed count: sound quality against speed",
        "",
        f"Command: `.venv/bin/python scripts/experiments/seed_count/choose_seed_count.py --out docs/results/seed_count.md` "
        f"(Python {platform.python_version()}, {platform.machine()}, one BLAS thread). "
        f"Means over builtin:{' and builtin:'.join(STYLES)}, first {args.seconds:g} s. "
        f"Default now: {DEFAULT_N_SEEDS} seeds.",
        "",
        "Ceiling = raw terms between two target renders from different seed states (1 = identical). "
        "Other = raw rhythm against another performance of the same style (performer seed 1). "
        "RTF = simulated s per wall-clock s.",
        "",
        "| seeds | ceiling rhythm | ceiling tempo | ceiling timbre | other rhythm | impacts/s | target RTF | robot RTF | escaped |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for n in args.counts:
        m = measure(n, args.seconds)
        lines.append(
            f"| {n} | {m['ceiling_rhythm']:.3f} | {m['ceiling_tempo']:.3f} | {m['ceiling_timbre']:.3f} | {m['other_rhythm']:.3f} "
            f"| {m['events_per_s']:.0f} | {m['target_rtf']:.1f} | {m['robot_rtf']:.1f} | {m['escaped']} |"
        )
        print(lines[-1], flush=True)
    write_document(args.out, "\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
