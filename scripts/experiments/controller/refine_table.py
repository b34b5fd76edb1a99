"""Refinement against the controller (issue #49, step 6): per style x held-out performer
(1000, 1001) x controller (the export default cb3, URScript's default 0.1 / 300), the
zero action, the controller model's inversion and per-piece CMA-ES (6000 windows), each
heard by ``percussion-gym refine`` on 16 held-out test seed states, paired with the zero
action on the same states (95 % intervals); each program's limit ratios and torque peak.

Every run is one ``refine`` into ``--runs/NAME`` (its report.json); a row is appended to
``--out`` (JSON lines, rewritten atomically) when its run finishes, so that a rerun plays
only the missing runs (a run cut off leaves no report and is played again from its start).
Two processes side by side on the 2 cores (OPENBLAS_NUM_THREADS=1), e.g. the local search:

    D=docs/results/controller_refine
    .venv/bin/python scripts/experiments/controller/refine_table.py --out $D/local.jsonl --performers 1000 \\
        --controllers servoj:125:0.05:1000 --methods cmaes_local &
    .venv/bin/python scripts/experiments/controller/refine_table.py --out $D/local_300.jsonl --performers 1000 \\
        --controllers servoj:125:0.1:300 --methods cmaes_local
    .venv/bin/python scripts/experiments/controller/refine_table.py --table-only --out $D/inversion_1thread.jsonl \\
        --rows $D/inversion_300_1thread.jsonl $D/inversion.jsonl $D/inversion_300.jsonl $D/cmaes.jsonl \\
        $D/from_inversion_*.jsonl $D/local*.jsonl --markdown docs/results/controller_refine_table.md

(a cell's first row wins: the inversion heard at 1 BLAS thread, like the searches, where it was.)
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path

import numpy as np

from percussion_gym.fileio import write_text_atomic

STYLES = ("samba", "tilt", "eighths")
PERFORMERS = (1000, 1001)
CONTROLLERS = ("servoj:125:0.05:1000", "servoj:125:0.1:300")
# cmaes_from_inversion: CMA-ES started at the inversion's action with refine's first step and
# stream (0.3, a seed state per candidate); cmaes_local: refine's --cmaes-start inversion (0.05, a
# seed state per generation)
METHODS = ("inversion", "cmaes", "cmaes_from_inversion", "cmaes_local")
CMAES_START = {"inversion": "zero", "cmaes": "zero", "cmaes_from_inversion": "inversion_wide",
               "cmaes_local": "inversion"}  # agents.refine.CMAES_STARTS


def run_name(style: str, performer: int, controller: str, method: str) -> str:
    """The run's folder name (a controller file by its stem)."""
    if controller.endswith(".json"):
        controller = Path(controller).stem
    return f"{style}_{performer}_{controller.replace(':', '-')}_{method}"


def summary(report: dict, style: str, performer: int, controller: str, method: str, wall_s: float) -> dict:
    """What the table needs from a refine report (per-state similarities kept, for pairing)."""
    keep = ("similarity_before", "similarity_after", "ceiling_similarity", "gap_closure", "gap_closure_ci95",
            "window_similarity_before", "window_similarity_after", "window_ceiling_similarity", "window_gap_closure",
            "window_gap_closure_ci95", "similarity_per_state", "window_similarity_per_state", "seed_states",
            "verdict", "recommended", "warnings")
    checks = {name: {k: v for k, v in c.items() if k != "sides"} for name, c in report["checks"].items()}
    return {"style": style, "performer": performer, "controller": controller, "method": method,
            **{k: report[k] for k in keep}, "checks": checks, "budget": report.get("budget"),
            "method_details": report.get("method_details"), "provenance": report.get("provenance"), "wall_s": wall_s}


def read_rows(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()] if path.is_file() else []


def play(runs: Path, out: Path, methods, styles, n_states: int, budget: int, workers: int,
         performers=PERFORMERS, controllers=CONTROLLERS) -> None:
    from agents.refine import refine
    from percussion_gym.demo.loading import load_demonstration

    rows = read_rows(out)
    done = {(r["style"], r["performer"], r["controller"], r["method"]) for r in rows}
    for style in styles:
        for performer in performers:
            demo = load_demonstration(f"builtin:{style}/{performer}")
            for controller in controllers:
                for method in methods:
                    if (style, performer, controller, method) in done:
                        continue
                    name = run_name(style, performer, controller, method)
                    folder = runs / name
                    shutil.rmtree(folder, ignore_errors=True)  # a run cut off: played again from its start
                    print(f"[{time.strftime('%H:%M:%S')}] {name}", flush=True)
                    start = time.perf_counter()
                    search = method.startswith("cmaes")
                    report = refine(demo, folder, demo_source=f"builtin:{style}/{performer}",
                                    method="cmaes" if search else method, budget=budget if search else None,
                                    cmaes_start=CMAES_START[method],
                                    workers=workers, seed=0,
                                    n_states=n_states, env_overrides={"controller": controller},
                                    say=lambda text: None, show_progress=False)
                    rows.append(summary(report, style, performer, controller, method, time.perf_counter() - start))
                    write_text_atomic(out, "".join(json.dumps(r) + "\n" for r in rows))
                    print(f"  G window {report['window_gap_closure']:.3f} {report['window_gap_closure_ci95']}, "
                          f"clip {report['gap_closure']:.3f}, {time.perf_counter() - start:.0f} s", flush=True)


def paired(a: list[float], b: list[float], seed: int = 0) -> tuple[float, list[float]]:
    """The mean of a - b over the same states and its 95 % bootstrap interval."""
    d = np.asarray(a) - np.asarray(b)
    boots = np.random.default_rng(seed).choice(d, size=(2000, d.size)).mean(axis=1)
    return float(d.mean()), [float(np.percentile(boots, 2.5)), float(np.percentile(boots, 97.5))]


def markdown(rows: list[dict]) -> str:
    """One row per style, performer and controller: the zero action, then each method's window /
    clip similarity after, its window G, and (beside the inversion) its paired difference to it."""
    def ci(x):
        return f"[{x[0]:.2f}, {x[1]:.2f}]" if x else "-"

    def threads(r):
        blas = (r.get("provenance") or {}).get("blas_threads", {}).get("OPENBLAS_NUM_THREADS")
        return blas or "default"

    lines = ["| style / performer | controller | zero window / clip | method | window / clip after | window G | clip G | "
             "window - inversion's | limits (speed cmd / accel motion / torque) | BLAS threads |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    index = {}
    for r in rows:  # the first row naming a style, performer, controller and method
        index.setdefault((r["style"], r["performer"], r["controller"], r["method"]), r)
    for style in STYLES:
        for performer in PERFORMERS:
            for controller in CONTROLLERS:
                present = [index[(style, performer, controller, m)] for m in METHODS
                           if (style, performer, controller, m) in index]
                inv = index.get((style, performer, controller, "inversion"))
                for r in present:
                    diff = "-"
                    if inv is not None and r is not inv and inv["seed_states"] == r["seed_states"]:
                        d, d_ci = paired(r["window_similarity_per_state"]["after"], inv["window_similarity_per_state"]["after"])
                        diff = f"{d:+.3f} {ci(d_ci)}"
                    c = r["checks"]["refined"]
                    lines.append(f"| {style} / {performer} | {controller} | {r['window_similarity_before']:.3f} / "
                                 f"{r['similarity_before']:.3f} | {r['method']} | {r['window_similarity_after']:.3f} / "
                                 f"{r['similarity_after']:.3f} | {r['window_gap_closure']:.2f} "
                                 f"{ci(r['window_gap_closure_ci95'])} | "
                                 f"{r['gap_closure']:.2f} {ci(r['gap_closure_ci95'])} | {diff} | "
                                 f"{c['max_velocity_ratio']:.2f} / {c['max_acceleration_ratio']:.2f} / "
                                 f"{c.get('max_torque_ratio', float('nan')):.2f} | {threads(r)} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, required=True, help="the rows (JSON lines; a rerun plays the missing ones)")
    parser.add_argument("--runs", type=Path, default=Path("runs/controller_refine"), help="the refine folders")
    parser.add_argument("--markdown", type=Path, help="write the table here")
    parser.add_argument("--methods", nargs="+", default=list(METHODS[:2]), choices=METHODS)
    parser.add_argument("--only", nargs="+", default=list(STYLES), choices=STYLES, help="these styles")
    parser.add_argument("--performers", nargs="+", type=int, default=list(PERFORMERS))
    parser.add_argument("--controllers", nargs="+", default=list(CONTROLLERS),
                        help="servoj specs or controller files (default: the export default and 0.1 / 300)")
    parser.add_argument("--states", type=int, default=16)
    parser.add_argument("--budget", type=int, default=6000, help="CMA-ES: simulated windows")
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--table-only", action="store_true", help="only write the table from --out and --rows")
    parser.add_argument("--rows", type=Path, nargs="*", default=[], help="more rows files for the table")
    args = parser.parse_args(argv)
    if not args.table_only:
        play(args.runs, args.out, args.methods, args.only, args.states, args.budget, args.workers, args.performers,
             args.controllers)
    if args.markdown:
        rows = [row for path in [args.out, *args.rows] for row in read_rows(path)]
        write_text_atomic(args.markdown, markdown(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
