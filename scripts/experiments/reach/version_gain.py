"""How much of one env version's gap another version's zero action closes
(docs/results/reach.md): the paired gap closure of version ``--to``'s zero action over version
``--from``'s, on the same held-out states and target draws, from zero_action.py's JSON lines.

G = (mean S_to − mean S_from) / (mean ceiling − mean S_from), window and clip, with the 95 %
two-level bootstrap interval of agents/evaluate.py (target draws, then states within each).
The ceiling is the target's, which no version setting here changes (the placement, joins and
servo act on the robot only), so both versions are heard against the same target.

    .venv/bin/python scripts/experiments/reach/version_gain.py --zero runs/reach_zero_pairs.jsonl --from 7 --to 8
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from agents.scores import paired_gap_closure_counted


def gains(rows: dict, performance: str, old: int, new: int, seed: int = 0) -> dict:
    """Window and clip G of ``new``'s zero action over ``old``'s gap for one performance."""
    a, b = rows[(performance, old)]["per_state"], rows[(performance, new)]["per_state"]
    if a["state"] != b["state"] or a["target_seed"] != b["target_seed"]:
        raise SystemExit(f"{performance}: v{old} and v{new} were not played on the same states and target draws")
    out = {"performance": performance, "from": old, "to": new, "states": len(a["state"])}
    for k, term in enumerate(("window", "clip")):
        g, ci, _ = paired_gap_closure_counted(b[term], a[term], a[f"{term}_ceiling"], seed + k, groups=a["target_seed"])
        out[term] = {"before": float(np.mean(a[term])), "after": float(np.mean(b[term])),
                     "ceiling": float(np.mean(a[f"{term}_ceiling"])), "g": g, "g_ci95": ci,
                     "better_on": int(sum(y > x for x, y in zip(a[term], b[term])))}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--zero", type=Path, required=True, help="zero_action.py's JSON lines (with per_state)")
    parser.add_argument("--from", dest="old", type=int, default=7)
    parser.add_argument("--to", dest="new", type=int, default=8)
    args = parser.parse_args()
    rows = {}
    for line in args.zero.read_text().splitlines():
        r = json.loads(line)
        if "per_state" in r:
            rows[(r["performance"], r["version"])] = r  # the last measurement of a row counts
    performances = sorted({p for p, v in rows if v == args.old and (p, args.new) in rows},
                          key=lambda p: (p.split("/")[0], p))
    print(f"| performance | window: v{args.old} → v{args.new} (ceiling) | window G [95 % CI] | "
          f"clip: v{args.old} → v{args.new} (ceiling) | clip G [95 % CI] | better on (clip) |")
    print("|---|---|---|---|---|---:|")
    for p in performances:
        r = gains(rows, p, args.old, args.new)
        cells = []
        for term in ("window", "clip"):
            t = r[term]
            g = "undefined" if t["g"] is None else f"{t['g']:.2f} [{t['g_ci95'][0]:.2f}, {t['g_ci95'][1]:.2f}]"
            cells.append(f"{t['before']:.3f} → {t['after']:.3f} ({t['ceiling']:.3f}) | {g}")
        print(f"| {p} | {cells[0]} | {cells[1]} | {r['clip']['better_on']} of {r['states']} |")


if __name__ == "__main__":
    main()
