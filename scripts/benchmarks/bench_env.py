"""Benchmark the refinement env: steps per second in window mode (default config, one
process) and each stage's share of a step; optionally a soak that checks memory growth.

Run:  .venv/bin/python scripts/benchmarks/bench_env.py --episodes 3 --out docs/benchmarks.md
      .venv/bin/python scripts/benchmarks/bench_env.py --soak 2000     (memory growth over 2000 steps)
      .venv/bin/python scripts/benchmarks/bench_env.py --baselines --episodes 4 --out docs/benchmarks.md
                        (the zero-action baseline from the reference states vs each episode's own
                         state: steps/s with resets, the two envs alternating episode by episode)
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # one core, as the figures state

import argparse  # noqa: E402
import time  # noqa: E402
from collections import defaultdict  # noqa: E402

import numpy as np  # noqa: E402

from percussion_gym.envs.caxixi_refine import CaxixiRefineEnv  # noqa: E402
from scripts.common import write_section  # noqa: E402

STAGES = ("prediction", "ik", "limits", "simulation", "impacts", "synthesis", "features")


def rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--demo", default="builtin:samba")
    parser.add_argument("--episodes", type=int, default=3)
    parser.add_argument("--n-seeds", type=int, default=None, help="seeds in the caxixi (default: the env's)")
    parser.add_argument("--soak", type=int, default=0, help="run this many random-action steps and report RSS growth")
    parser.add_argument("--baselines", action="store_true",
                        help="compare baseline='reference' with baseline='state' (fresh train states, resets counted)")
    parser.add_argument("--out", help="replace the env section of this markdown file")
    args = parser.parse_args()
    if args.baselines:
        compare_baselines(args)
        return
    start = time.perf_counter()
    env = CaxixiRefineEnv(demo=args.demo, **({} if args.n_seeds is None else {"n_seeds": args.n_seeds}))
    build_s = time.perf_counter() - start
    rng = np.random.default_rng(0)
    if args.soak:
        env.reset(seed=0)
        rss = []
        for k in range(args.soak):
            _, _, term, trunc, _ = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
            if term or trunc:
                env.reset()
            if k % 100 == 0:
                rss.append(rss_mb())
        text = (f"## Refinement env soak (`scripts/benchmarks/bench_env.py --soak`)\n\n"
                f"Command: `.venv/bin/python scripts/benchmarks/bench_env.py --soak {args.soak} --out docs/benchmarks.md`: "
                f"{args.soak} random-action steps on `{args.demo}` with resets (8 seed states). "
                f"RSS {rss[0]:.0f} MB after the first step, {rss[-1]:.0f} MB at the end "
                f"(growth {rss[-1] - rss[0]:.1f} MB; target < 50 MB); every 100 steps: {[round(r) for r in rss]} MB.\n")
        write_section(args.out, "## Refinement env soak", text)
        return
    stage_s, steps, step_s, reset_s = defaultdict(float), 0, 0.0, []
    for episode in range(args.episodes):
        t0 = time.perf_counter()
        env.reset(seed=episode)
        reset_s.append(time.perf_counter() - t0)
        before = dict(env._performance.timings_s)
        done = False
        t0 = time.perf_counter()
        while not done:
            _, _, term, trunc, _ = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
            steps += 1
            done = term or trunc
        step_s += time.perf_counter() - t0
        for stage, value in env._performance.timings_s.items():
            stage_s[stage] += value - before.get(stage, 0.0)
    per_step = step_s / steps
    lines = [
        "## Refinement env (`scripts/benchmarks/bench_env.py`)",
        "",
        f"Command: `.venv/bin/python scripts/benchmarks/bench_env.py --episodes {args.episodes} --out docs/benchmarks.md` "
        f"(one process, one BLAS thread); `CaxixiRefineEnv(demo=\"{args.demo}\")`, window mode, default config "
        f"(6 seeds, 1 s windows), random actions.",
        "",
        f"**{1.0 / per_step:.1f} env steps/s** ({per_step * 1e3:.0f} ms per step, {steps} steps; target ≥ 10). "
        f"First construction (GP fit + target sound: four 20 s renders) {build_s:.1f} s; "
        f"reset {min(reset_s):.2f}–{max(reset_s):.2f} s (the first reset of a seed state also plays its baseline).",
        "",
        "| stage | ms per step | share |",
        "|---|---:|---:|",
    ]
    for stage in STAGES:
        ms = stage_s[stage] / steps * 1e3
        lines.append(f"| {stage} | {ms:.1f} | {ms / (per_step * 1e3):.0%} |")
    other = per_step * 1e3 - sum(stage_s[s] for s in STAGES) / steps * 1e3
    lines.append(f"| env bookkeeping (observation, GP copy, info) | {other:.1f} | {other / (per_step * 1e3):.0%} |")
    write_section(args.out, "## Refinement env", "\n".join(lines) + "\n")


def compare_baselines(args) -> None:
    """Steps/s, resets included, of the two baseline sources on the same fresh train
    states; the envs alternate episode by episode so that the machine's load hits both."""
    envs = {name: CaxixiRefineEnv(demo=args.demo, baseline=name) for name in ("reference", "state")}
    rng = np.random.default_rng(0)
    wall, steps = defaultdict(float), defaultdict(int)
    first = {}
    for name, env in envs.items():  # the first reset builds the context (and the reference baselines)
        t0 = time.perf_counter()
        env.reset(seed=10_000)
        first[name] = time.perf_counter() - t0
    for episode in range(args.episodes):
        for name, env in envs.items():
            t0 = time.perf_counter()
            env.reset(seed=episode)
            done = False
            while not done:
                _, _, term, trunc, _ = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
                steps[name] += 1
                done = term or trunc
            wall[name] += time.perf_counter() - t0
    rate = {name: steps[name] / wall[name] for name in envs}
    text = "\n".join([
        "## Zero-action baseline: reference states vs each episode's own state (`scripts/benchmarks/bench_env.py --baselines`)",
        "",
        f"Command: `.venv/bin/python scripts/benchmarks/bench_env.py --baselines --episodes {args.episodes} --out docs/benchmarks.md` "
        f"(one process, one BLAS thread, `{args.demo}`, random actions, a fresh train seed state every episode, "
        f"resets counted, the two envs alternating episode by episode).",
        "",
        "| `baseline=` | env steps/s | first reset (s) |",
        "|---|---:|---:|",
        *(f"| `{name}` | {rate[name]:.1f} | {first[name]:.1f} |" for name in envs),
        "",
        f"The per-state baseline plays one more episode per new state: {rate['state'] / rate['reference']:.2f}× the "
        "reference's steps/s. v5 uses the reference (8 fixed train states, played once per demonstration).",
        "",
    ])
    write_section(args.out, "## Zero-action baseline: reference states", text)
    print(text)


if __name__ == "__main__":
    main()
