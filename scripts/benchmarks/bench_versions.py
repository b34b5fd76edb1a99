"""Window steps of two env versions side by side (one process, one core): what a version's
change costs per step. The versions' episodes alternate, so that the machine's load falls on
both alike; each gets one warm-up step first (its context and baselines), then ``--episodes``
episodes of small random actions.

Run:  .venv/bin/python scripts/benchmarks/bench_versions.py --versions 7 8 --episodes 4 --out docs/benchmarks.md
      .venv/bin/python scripts/benchmarks/bench_versions.py --versions 9 9 --controller servoj:500:0.03:2000 \
          --out docs/benchmarks.md   (the second one plays that controller: what the controller model costs)
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # one core, as the figures state

import argparse  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402

import numpy as np  # noqa: E402

from scripts.common import write_section  # noqa: E402

HEADING = "## Env versions side by side (`scripts/benchmarks/bench_versions.py`)"
CONTROLLER_HEADING = "## What the controller model costs (`scripts/benchmarks/bench_versions.py --controller`)"


def main() -> None:
    import gymnasium as gym

    import percussion_gym  # noqa: F401  (registers the ids)
    from percussion_gym.envs import versioned_id

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--versions", type=int, nargs=2, default=[7, 8])
    parser.add_argument("--demo", default="builtin:samba")
    parser.add_argument("--episodes", type=int, default=4)
    parser.add_argument("--controller", help="the second version plays this controller (sim.controller's spec)")
    parser.add_argument("--out", help="replace this section of this markdown file")
    args = parser.parse_args()
    if args.controller and args.versions[0] != args.versions[1]:
        parser.error("--controller compares one version with and without the controller: give --versions N N")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # an older id on purpose
        names = [f"v{v}" for v in args.versions]
        kwargs = [{}, {"controller": args.controller} if args.controller else {}]
        if args.controller:
            names[1] = f"v{args.versions[1]} + {args.controller}"
        envs = {name: gym.make(versioned_id("CaxixiRefine", v), demo=args.demo, disable_env_checker=True, **kw)
                for name, v, kw in zip(names, args.versions, kwargs)}
    for env in envs.values():
        env.reset(seed=0)
        env.step(np.zeros(env.action_space.shape, np.float32))
    per_step = {v: [] for v in envs}
    stages = {v: {} for v in envs}
    rng = np.random.default_rng(0)
    for episode in range(args.episodes):
        for v, env in envs.items():
            env.reset(seed=episode)
            done, steps, start = False, 0, time.perf_counter()
            while not done:
                action = rng.uniform(-0.3, 0.3, env.action_space.shape).astype(np.float32)
                _, _, terminated, truncated, _ = env.step(action)
                steps += 1
                done = terminated or truncated
            per_step[v].append((time.perf_counter() - start) / steps)
            perf = env.unwrapped._performance
            for stage, seconds in perf.timings_s.items():
                stages[v].setdefault(stage, []).append(seconds / steps)
    old, new = names
    command = f"--versions {args.versions[0]} {args.versions[1]}"
    command += f" --controller {args.controller}" if args.controller else ""
    lines = [CONTROLLER_HEADING if args.controller else HEADING, "",
             f"`{args.demo}`, window mode, {args.episodes} episodes each, alternating, small random actions; "
             "one BLAS thread, one process. Command: `.venv/bin/python scripts/benchmarks/bench_versions.py "
             f"{command} --episodes {args.episodes} --out docs/benchmarks.md`.", "",
             "| version | ms per window step (median) | steps/s | " + " | ".join(sorted(stages[new])) + " (ms) |",
             "|---|---:|---:|" + "---:|" * len(stages[new])]
    for v in names:
        median = float(np.median(per_step[v]))
        cells = " | ".join(f"{1e3 * float(np.median(stages[v].get(s, [0.0]))):.1f}" for s in sorted(stages[new]))
        lines.append(f"| {v} | {1e3 * median:.1f} | {1 / median:.1f} | {cells} |")
    ratio = float(np.median(per_step[new]) / np.median(per_step[old]))
    lines += ["", f"{new} / {old} time per step: **{ratio:.3f}** (same run)."]
    write_section(args.out, lines[0], "\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
