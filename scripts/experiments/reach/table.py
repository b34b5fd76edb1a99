"""The reach table (docs/results/reach.md) from the measurements' files: the zero action's
rows (zero_action.py's JSON lines) and per-piece CMA-ES (``percussion-gym refine ... --method
cmaes --json`` reports, one folder per performance; one table per env version, read from
each report's settings: ``--env-version 6`` gives the v6 column).

    .venv/bin/python scripts/experiments/reach/table.py --zero runs/reach_zero.jsonl --refine runs/reach runs/reach_v6
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def ci(values) -> str:
    return "—" if not values else f"[{values[0]:.2f}, {values[1]:.2f}]"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--zero", type=Path, help="zero_action.py's JSON lines (the zero-action table)")
    parser.add_argument("--refine", type=Path, nargs="*", default=[], help="folders of refine report folders")
    args = parser.parse_args()
    if args.zero is not None:
        zero_table(args.zero)
    reports = [json.loads((folder / "report.json").read_text()) for parent in args.refine
               for folder in sorted(parent.iterdir()) if (folder / "report.json").is_file()]
    for version in sorted({r["settings"]["env_id"].rsplit("-", 1)[1] for r in reports}):
        print()
        refine_table([r for r in reports if r["settings"]["env_id"].endswith("-" + version)], version)


def zero_table(path: Path) -> None:
    """The zero action per env version found in ``path``: sound and the program's limits,
    per performance."""
    rows = {}
    for line in path.read_text().splitlines():
        r = json.loads(line)
        rows[(r["performance"], r["version"])] = r  # the last measurement of a row counts
    performances = sorted({p for p, _ in rows}, key=lambda p: (p.split("/")[0], p))
    versions = sorted({v for _, v in rows})
    print("| performance | " + " | ".join(f"zero action v{v}: window / clip" for v in versions) + " | ceiling (clip) | "
          + " | ".join(f"v{v} program: speed / accel / torque" for v in versions) + " |")
    print("|---|" + "---|" * len(versions) + "---:|" + "---|" * len(versions))
    for p in performances:
        cells, limits = [], []
        for v in versions:
            r = rows.get((p, v))
            cells.append("—" if r is None else f"{r['window_similarity']:.3f} {ci(r['window_similarity_ci95'])} / "
                                               f"{r['clip_similarity']:.3f} {ci(r['clip_similarity_ci95'])}")
            limits.append("—" if r is None else f"{r['max_velocity_ratio']:.3f} / {r['max_acceleration_ratio']:.3f} / "
                                                f"{r['max_torque_ratio']:.2f}")
        ceiling = next(rows[(p, v)]["clip_ceiling"] for v in reversed(versions) if (p, v) in rows)
        print(f"| {p} | " + " | ".join(cells) + f" | {ceiling:.3f} | " + " | ".join(limits) + " |")


def refine_table(reports: list[dict], version: str) -> None:
    """Per-piece CMA-ES on one env version: G, similarities, the refined program's limits."""
    print(f"| performance | CMA-ES 6000 windows, {version}: window G [95 % CI] | window before → after (ceiling) | "
          "clip G [95 % CI] | clip before → after (ceiling) | better on | refined program: speed / accel / torque "
          "peak / saturated | recommended | wall time |")
    print("|---|---|---|---|---|---:|---|---|---:|")
    for r in reports:
        c = r["checks"]["refined"]
        if "window_ceiling_similarity" not in r:  # reports written before refine named it: from G's definition
            b, a, g_window = r["window_similarity_before"], r["window_similarity_after"], r["window_gap_closure"]
            r["window_ceiling_similarity"] = b + (a - b) / g_window if g_window else float("nan")
        g_w = "undefined" if r["window_gap_closure"] is None else f"{r['window_gap_closure']:.2f}"
        g = "undefined" if r["gap_closure"] is None else f"{r['gap_closure']:.2f}"
        print(f"| {r['demo']} | {g_w} {ci(r['window_gap_closure_ci95'])} | {r['window_similarity_before']:.3f} → "
              f"{r['window_similarity_after']:.3f} ({r['window_ceiling_similarity']:.3f}) | {g} {ci(r['gap_closure_ci95'])} | "
              f"{r['similarity_before']:.3f} → {r['similarity_after']:.3f} ({r['ceiling_similarity']:.3f}) | "
              f"{r['after_better_on']} of {r['n_states']} | "
              f"{c['max_velocity_ratio']:.3f} / {c['max_acceleration_ratio']:.3f} / "
              f"{c.get('max_torque_ratio', float('nan')):.2f} / {c.get('torque_saturated_fraction', float('nan')):.4f} | "
              f"{r['recommended']} | {r['wall_time_s']:.0f} s |")


if __name__ == "__main__":
    main()
