"""Benchmark: the demonstration stage's two costs that tests used to time, measured here instead.

  generation : a built-in synthetic performance (20 s of motion-capture take with its
               noise-free truth), against the performance's own duration (real time)
  alignment  : DTW time map between two 20 s samba performers, band-limited (ours, the
               default Sakoe–Chiba band) against the same DTW with the widest band it
               allows (0.45 × the take: nearly the naive, unbanded method), side by side

Run:  .venv/bin/python scripts/benchmarks/bench_demo.py [--out docs/benchmarks.md]
Figures are medians of repeated runs; ratios are measured side by side.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # one core, as the figures state; set before numpy loads

import argparse
import platform

from percussion_gym.demo.synthetic import perform
from percussion_gym.trajectory.motion_alignment import DEFAULT_BAND_S, dtw_time_map
from scripts.common import median_time, write_section


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--out", help="replace this section of the markdown file")
    args = parser.parse_args()

    seeds = iter(range(100, 100 + 10 * args.repeat))  # a new performer every call: nothing cached
    generation_s = median_time(lambda: perform("samba", next(seeds)), args.repeat)
    duration_s = perform("samba", 0).measured.duration_s

    reference, other = perform("samba", 0).measured, perform("samba", 1).measured
    banded_s = median_time(lambda: dtw_time_map(other, reference), args.repeat)
    wide = 0.45 * reference.duration_s  # the widest band dtw_time_map allows (< half the take)
    unbanded_s = median_time(lambda: dtw_time_map(other, reference, band_s=wide), max(1, args.repeat // 2))

    lines = [
        "## Demonstrations: generation and alignment (`scripts/benchmarks/bench_demo.py`)",
        "",
        f"Command: `.venv/bin/python scripts/benchmarks/bench_demo.py --out docs/benchmarks.md` "
        f"({platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"BLAS threads: {os.environ['OPENBLAS_NUM_THREADS']}); medians.",
        "",
        "| what | time (ms) | ratio |",
        "|---|---:|---:|",
        f"| a built-in samba performance, {duration_s:.0f} s of take and truth | {generation_s * 1e3:.0f} | "
        f"{duration_s / generation_s:.0f}× faster than real time |",
        f"| DTW time map, two {duration_s:.0f} s performers, band ±{DEFAULT_BAND_S:g} s (ours) | "
        f"{banded_s * 1e3:.0f} | 1× |",
        f"| the same DTW, band ±{wide:.0f} s (the widest allowed: nearly unbanded) | {unbanded_s * 1e3:.0f} | "
        f"{unbanded_s / banded_s:.1f}× slower |",
        "",
    ]
    write_section(args.out, "## Demonstrations: generation and alignment", "\n".join(lines))


if __name__ == "__main__":
    main()
