"""Evaluate a policy on several performances with the protocol of agents/evaluate.py
(held-out seed states, paired with the zero action, fresh target draws, 95 % intervals),
one performance at a time, and write one JSON report.

    python scripts/experiments/generalist/evaluate_suite.py --model runs/gen_ppo_basis8 \
        --demos builtin:samba/1000 builtin:tilt/1000 builtin:eighths/1000 --episodes 8 --out R.json

The demos given are the set: performers >= 1000 are the test set (never for choosing a
model); train-range performers outside the training pool are the validation set.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import time
from pathlib import Path

import numpy as np

from agents import evaluate
from percussion_gym.envs import SUITE_ID

SCORE_KEYS = ("similarity", "baseline_similarity", "ceiling_similarity", "gap_closure", "gap_closure_ci95",
              "clip_gap_closure", "clip_gap_closure_ci95", "saturates_more_than_zero")


def scores(entry: dict) -> dict:
    """The figures of one policy's evaluate.py entry that the suite reports keep."""
    return {k: entry.get(k) for k in SCORE_KEYS}


def quiet(function, argv):
    """``function(argv)`` with its stdout (a --json report) swallowed: the caller keeps the returned report."""
    with contextlib.redirect_stdout(io.StringIO()):
        return function(argv)


def model_kwargs(args) -> list[str]:
    """The model's training env kwargs but its pool (evaluate.trained_kwargs), as KEY=VALUE."""
    if not (args.model or args.pretrained):
        return []
    path = Path(args.model) if args.model else evaluate.PRETRAINED_DIR / args.pretrained
    return [f"{k}={json.dumps(v)}" for k, v in evaluate.trained_kwargs(path).items()]


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--model", help="run directory or model .zip (none: the zero action only)")
    p.add_argument("--pretrained", help="agents/pretrained/NAME instead of --model")
    p.add_argument("--feedforward", help="a feedforward policy (train_feedforward.py's feedforward.json) instead")
    p.add_argument("--demos", nargs="+", required=True)
    p.add_argument("--episodes", type=int, default=8)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--targets", type=int, default=4)
    p.add_argument("--split", default="test", choices=("test", "train"))
    p.add_argument("--env-kwargs", nargs="*", default=[], help="added to demo=...")
    p.add_argument("--env-id", help="default: the model's run.json (needed for a checkpoint of a running run)")
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args(argv)
    source = ["--model", args.model] if args.model else ["--pretrained", args.pretrained] if args.pretrained else \
        ["--env-id", args.env_id or SUITE_ID]
    if args.feedforward:
        source += ["--feedforward", args.feedforward]
    zero_only = not (args.model or args.pretrained)
    key = Path(args.feedforward).stem if args.feedforward else "zero" if zero_only else "ppo"
    if args.env_id and not zero_only:
        source += ["--env-id", args.env_id]
    report = {"model": args.model or args.pretrained or args.feedforward, "episodes": args.episodes, "seed": args.seed,
              "targets": args.targets, "split": args.split, "performances": {}}
    task_kwargs = model_kwargs(args)
    for demo in args.demos:
        start = time.perf_counter()
        result = quiet(evaluate.main, [*source, "--env-kwargs", f"demo={demo}", *task_kwargs, *args.env_kwargs,
                                       "--episodes", str(args.episodes), "--seed", str(args.seed),
                                       "--targets", str(args.targets), "--split", args.split,
                                       "--policies", "zero" if zero_only else "zero,ppo", "--json"])
        entry = result["policies"][key]
        report["performances"][demo] = scores(entry) | {"wall_s": time.perf_counter() - start}
        g = entry.get("gap_closure")
        print(f"{demo}: G {g} {entry.get('gap_closure_ci95')} clip {entry.get('clip_gap_closure')} "
              f"({time.perf_counter() - start:.0f} s)", flush=True)
    gs = [e["gap_closure"] for e in report["performances"].values() if e["gap_closure"] is not None]
    clips = [e["clip_gap_closure"] for e in report["performances"].values() if e["clip_gap_closure"] is not None]
    report["mean_gap_closure"] = float(np.mean(gs)) if gs else None
    report["mean_clip_gap_closure"] = float(np.mean(clips)) if clips else None
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2))
    print(f"mean G {report['mean_gap_closure']}, clip {report['mean_clip_gap_closure']}")
    return report


if __name__ == "__main__":
    main()
