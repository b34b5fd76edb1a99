"""Benchmark a target's build, side by side in one run: the renders of one target
sound (``TargetSound.build``: the first, second and third render, the random motion,
then renders 2 … K) each refitting the demonstration's GP (as before) against one GP
fit shared by all renders (ours). The fit has no randomness, so both give the same
bytes (checked here too).

Run:  .venv/bin/python scripts/benchmarks/bench_target.py --out docs/benchmarks.md
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # one core, as the figures state

import argparse  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from percussion_gym.audio.render import TARGET_FIT_MATERN, render_random_motion, render_target, target_poses  # noqa: E402
from percussion_gym.demo.loading import load_demonstration  # noqa: E402
from percussion_gym.sim.scene import target_scene  # noqa: E402
from scripts.common import median_time, write_section  # noqa: E402

HEADING = "## Target build"


def renders(demo, n_renders: int, shared_fit: bool) -> tuple[float, list[np.ndarray]]:
    """Wall time (s) and audio of the 3 + 1 + (K − 1) renders of one target, in build's order."""
    rng, model = np.random.default_rng(0), target_scene()
    start = time.perf_counter()
    options = {"model": model, "fit": TARGET_FIT_MATERN}
    if shared_fit:
        options["poses"] = target_poses(demo, fit=TARGET_FIT_MATERN)
    audio = [render_target(demo, rng, **options).audio for _ in range(3)]
    audio.append(render_random_motion(demo, rng, **options).audio)
    audio += [render_target(demo, rng, **options).audio for _ in range(n_renders - 1)]
    return time.perf_counter() - start, audio


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--demo", default="builtin:samba")
    parser.add_argument("--seconds", type=float, default=5.0, help="the first N s of the demo (s)")
    parser.add_argument("--renders", type=int, default=8, help="K, the env's n_target_renders")
    parser.add_argument("--repeat", type=int, default=2)
    parser.add_argument("--out", help="replace the target-build section of this markdown file")
    args = parser.parse_args()
    demo = load_demonstration(args.demo)
    demo = demo.slice_time(float(demo.t[0]), float(demo.t[0]) + args.seconds)
    fit_s = median_time(lambda: target_poses(demo, fit=TARGET_FIT_MATERN), args.repeat)
    times = {True: [], False: []}
    reference = None  # the per-render fits' audio, which the shared fit must reproduce
    for _ in range(args.repeat):  # alternate, so that a busy spell on this shared machine hits both
        for shared in (False, True):
            seconds, audio = renders(demo, args.renders, shared)
            times[shared].append(seconds)
            if shared:
                assert all(np.array_equal(a, b) for a, b in zip(audio, reference)), "shared fit changed the sound"
            else:
                reference = audio
    naive, ours = min(times[False]), min(times[True])
    n = 3 + args.renders
    text = (f"{HEADING} (`scripts/benchmarks/bench_target.py`)\n\n"
            f"Command: `.venv/bin/python scripts/benchmarks/bench_target.py --out docs/benchmarks.md` (one BLAS thread; "
            f"best of {args.repeat}, alternating). The {n} renders of one {args.renders}-render target of "
            f"{args.demo}'s first {args.seconds:g} s (what `TargetSound.build` plays):\n\n"
            "| method | time (s) | vs ours |\n|---|---:|---:|\n"
            f"| one GP fit for all renders (ours) | {ours:.2f} | 1.00× |\n"
            f"| a GP fit per render (before) | {naive:.2f} | {naive / ours:.2f}× |\n\n"
            f"One GP fit of the demonstration: {fit_s:.2f} s (median); the two give the same bytes.\n")
    write_section(args.out, HEADING, text)


if __name__ == "__main__":
    main()
