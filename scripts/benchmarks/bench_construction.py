"""First env construction, serial against forked (``percussion_gym.parallel``), side by side.

The time from nothing to the first observation: ``gym.make`` of the newest window id on a
demo (the target's 3 + 1 + (K − 1) renders, the GP fits) and its first ``reset`` (the
reference states' zero-action episodes), each in a fresh process so that no cache helps.
``serial`` runs with ``PERCUSSION_GYM_WORKERS=1``; ``forked`` with the default (one worker
per core). They take turns, ``--repeat`` times each, so that the shared machine's drift
hits both alike; the figure is each one's median. The first observation's bytes must be
the same in both (checked): the parallel build gives the serial build's numbers.

Run:  .venv/bin/python scripts/benchmarks/bench_construction.py --out docs/benchmarks.md
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

from scripts.common import replace_section

HEADING = "## First env construction"
MODES = {"serial": "1", "forked": None}  # PERCUSSION_GYM_WORKERS

CHILD = """
import hashlib, json, sys, time
start = time.perf_counter()
import gymnasium as gym
import percussion_gym
from percussion_gym.envs import WINDOW_ID
imported = time.perf_counter()
env = gym.make(WINDOW_ID, demo=sys.argv[1])
made = time.perf_counter()
obs, _ = env.reset(seed=0)
done = time.perf_counter()
print(json.dumps({"import_s": imported - start, "make_s": made - imported, "reset_s": done - made,
                  "obs": hashlib.sha256(obs.tobytes()).hexdigest()}))
"""


def construct(demo: str, workers: str | None) -> dict:
    """One fresh process's timings (s) and first-observation digest."""
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    env.pop("PERCUSSION_GYM_WORKERS", None)
    if workers is not None:
        env["PERCUSSION_GYM_WORKERS"] = workers
    out = subprocess.run([sys.executable, "-c", CHILD, demo], env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--demo", default="builtin:samba")
    parser.add_argument("--repeat", type=int, default=3, help="constructions per mode (they take turns)")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    parser.add_argument("--out", help="replace this section of the markdown file")
    args = parser.parse_args(argv)
    runs: dict[str, list[dict]] = {mode: [] for mode in MODES}
    for k in range(args.repeat):
        for mode, workers in MODES.items():
            runs[mode].append(construct(args.demo, workers))
            print(f"  {mode} {k + 1}/{args.repeat}: {runs[mode][-1]['make_s'] + runs[mode][-1]['reset_s']:.1f} s",
                  file=sys.stderr, flush=True)
    digests = {run["obs"] for mode in runs for run in runs[mode]}
    if len(digests) != 1:
        raise SystemExit(f"the first observation differs between runs: {sorted(digests)}")
    median = {mode: {part: statistics.median(run[part] for run in runs[mode]) for part in ("make_s", "reset_s")}
              for mode in MODES}
    for mode in MODES:
        median[mode]["total_s"] = statistics.median(run["make_s"] + run["reset_s"] for run in runs[mode])
    result = {"demo": args.demo, "cpus": os.cpu_count(), "repeat": args.repeat, "median_s": median,
              "speedup": {part: median["serial"][part] / median["forked"][part] for part in ("make_s", "reset_s", "total_s")},
              "same_observation": True}
    if args.json:
        print(json.dumps(result, indent=2))
    lines = [f"{HEADING} (`scripts/benchmarks/bench_construction.py`)", "",
             f"Command: `.venv/bin/python scripts/benchmarks/bench_construction.py --out docs/benchmarks.md` "
             f"({args.demo}, the newest window id, one BLAS thread per process, {os.cpu_count()} cores; "
             f"a fresh process per construction, the two modes in turns, median of {args.repeat}). "
             "`gym.make` builds the target (3 + 1 + 7 renders of 20 s, two GP fits); the first `reset` plays "
             "the 8 reference states' zero-action episodes:", "",
             "| stage | serial (s) | forked (s) | speed-up |", "|---|---:|---:|---:|"]
    for part, name in (("make_s", "`gym.make`"), ("reset_s", "first `reset`"), ("total_s", "to the first observation")):
        lines.append(f"| {name} | {median['serial'][part]:.1f} | {median['forked'][part]:.1f} | "
                     f"{result['speedup'][part]:.2f}× |")
    lines += ["", "The first observation is byte-identical in every run (checked)."]
    text = "\n".join(lines) + "\n"
    print(text, file=sys.stderr if args.json else sys.stdout)  # with --json, stdout holds only the JSON
    if args.out:
        replace_section(Path(args.out), HEADING, text)
    return result


if __name__ == "__main__":
    main()
