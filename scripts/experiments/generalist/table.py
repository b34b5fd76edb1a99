"""Markdown rows from evaluate_suite.py reports: one row per report, G [95 % CI] per performance.

    python scripts/experiments/generalist/table.py runs/generalist/val_*.json
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def cell(g, ci) -> str:
    if g is None:
        return "–"
    return f"{g:+.2f} [{ci[0]:+.2f}, {ci[1]:+.2f}]" if ci else f"{g:+.2f}"


def main(paths: list[str]) -> None:
    reports = [json.loads(Path(p).read_text()) for p in paths]
    demos = list(reports[0]["performances"])
    print("| policy | " + " | ".join(demos) + " | mean window G | mean clip G |")
    print("|---|" + "---:|" * (len(demos) + 2))
    for path, report in zip(paths, reports):
        row = [cell(report["performances"][d]["gap_closure"], report["performances"][d]["gap_closure_ci95"])
               if d in report["performances"] else "–" for d in demos]
        print(f"| {Path(path).stem} | " + " | ".join(row) +
              f" | {report['mean_gap_closure']:+.3f} | {report['mean_clip_gap_closure']:+.3f} |")


if __name__ == "__main__":
    main(sys.argv[1:])
