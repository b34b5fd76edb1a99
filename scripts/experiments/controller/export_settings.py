"""Which servoj settings keep the sound (issue #49, step 5): the zero action (the baseline
program) of each built-in style played through the servoj model at every rate × lookahead
× gain of the grid, heard on held-out seed states, beside the ideal controller (v0-v9's
simulation) and the ceiling; each setting's model figures (vibrates, response peak, step
overshoot, low-frequency delay) and whether a command ran over a joint's speed limit.

The newest env version's settings (its target, robot GP, placement, limits, tracking); one
target draw (the env's default); ``--states`` test seed states per style, the same states
for every setting (paired). Rows go to ``--out`` as JSON lines, one per style and setting,
written as they finish: a rerun with ``--resume`` plays only the missing rows.

    .venv/bin/python scripts/experiments/controller/export_settings.py --states 16 \\
        --out runs/controller_settings.jsonl --markdown docs/results/controller_settings_table.md
    .venv/bin/python scripts/experiments/controller/export_settings.py --model-table   (the model's figures alone)
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from pathlib import Path

import numpy as np

from percussion_gym.fileio import write_text_atomic

STYLES = ("samba", "tilt", "eighths")
RATES_HZ = (125, 500)
LOOKAHEADS_S = (0.03, 0.05, 0.1, 0.2)
GAINS = (300, 1000, 2000)


def settings() -> list[str]:
    return ["ideal"] + [f"servoj:{r}:{t}:{g}" for r, t, g in itertools.product(RATES_HZ, LOOKAHEADS_S, GAINS)]


def mean_ci(values, seed: int = 0, n_boot: int = 2000) -> tuple[float, list[float]]:
    """The mean and its 95 % bootstrap interval over the states."""
    values = np.asarray(values, dtype=np.float64)
    boots = np.random.default_rng(seed).choice(values, size=(n_boot, values.size), replace=True).mean(axis=1)
    return float(values.mean()), [float(np.percentile(boots, 2.5)), float(np.percentile(boots, 97.5))]


def model_figures(spec: str) -> dict:
    from percussion_gym.sim import controller as c

    params = c.parse_controller(spec)
    if params is None:
        return {"vibrates": False, "peak_db": 0.0, "overshoot": 0.0, "delay_s": 0.0}
    return {"vibrates": c.vibrates(params), "peak_db": c.response_peak_db(params),
            "overshoot": c.step_overshoot(params), "delay_s": c.low_frequency_delay_s(params)}


def style_rows(style: str, specs: list[str], n_states: int, seed: int) -> list[dict]:
    """Every spec's row for ``style``: the context is built once, the episodes fork."""
    from percussion_gym.demo.loading import load_demonstration
    from percussion_gym.envs.performance import demo_context
    from percussion_gym.envs.program import play
    from percussion_gym.envs.seed_states import evaluation_states
    from percussion_gym.envs.versions import NEWEST
    from percussion_gym.parallel import fork_map

    context = demo_context(load_demonstration(f"builtin:{style}"), **NEWEST.context_kwargs())
    model = NEWEST.robot_model()
    states = [int(s) for s in evaluation_states(n_states, seed, "test")]
    jobs = [(spec, state) for spec in specs for state in states]

    def hear(k: int) -> dict:
        spec, state = jobs[k]
        _, sound = play(context, model, context.gp, state, **{**NEWEST.play_kwargs(), "controller": spec})
        return {"clip": sound.clip_similarity, "window": sound.window_similarity, "failed": sound.unstable,
                "torque": sound.max_torque_ratio}

    clock = time.perf_counter()
    heard = fork_map(hear, len(jobs))
    rows = []
    for spec in specs:
        mine = [h for (s, _), h in zip(jobs, heard) if s == spec]
        clip, clip_ci = mean_ci([h["clip"] for h in mine], seed)
        window, window_ci = mean_ci([h["window"] for h in mine], seed)
        rows.append({"style": style, "controller": spec, "states": len(mine), "clip": clip, "clip_ci95": clip_ci,
                     "window": window, "window_ci95": window_ci, "failed_states": int(sum(h["failed"] for h in mine)),
                     "max_torque_ratio": float(max(h["torque"] for h in mine)),
                     "ceiling_clip": float(context.target.ceiling_similarity),
                     "ceiling_window": float(np.mean([w.ceiling_similarity for w in context.target.windows])),
                     **model_figures(spec), "wall_s_per_setting": (time.perf_counter() - clock) / len(specs)})
    return rows


def model_table() -> str:
    """Every grid setting's model figures (no simulation: the model's z-transform and a step)."""
    from percussion_gym.sim import controller as c

    lines = ["| rate (Hz) | lookahead (s) | gain | vibrates | response peak (dB) | step overshoot | low-frequency delay (ms) |",
             "|---|---|---|---|---|---|---|"]
    for rate, lookahead, gain in itertools.product(RATES_HZ, LOOKAHEADS_S, GAINS):
        params = c.ServojParams(rate, lookahead, gain)
        if not c.is_stable(params):
            lines.append(f"| {rate} | {lookahead} | {gain} | unstable | - | - | - |")
            continue
        lines.append(f"| {rate} | {lookahead} | {gain} | {'yes' if c.vibrates(params) else 'no'} | "
                     f"{c.response_peak_db(params):.1f} | {100 * c.step_overshoot(params):.0f} % | "
                     f"{1e3 * c.low_frequency_delay_s(params):.0f} |")
    return "\n".join(lines) + "\n"


def markdown(rows: list[dict]) -> str:
    lines = ["| style | controller | window | clip | vibrates | delay (ms) | peak (dB) | overshoot | failed states |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['style']} | {r['controller']} | {r['window']:.3f} [{r['window_ci95'][0]:.3f}, "
                     f"{r['window_ci95'][1]:.3f}] | {r['clip']:.3f} [{r['clip_ci95'][0]:.3f}, {r['clip_ci95'][1]:.3f}] | "
                     f"{'yes' if r['vibrates'] else 'no'} | {1e3 * r['delay_s']:.0f} | {r['peak_db']:.1f} | "
                     f"{100 * r['overshoot']:.0f} % | {r['failed_states']} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--states", type=int, default=16)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--styles", nargs="+", default=list(STYLES))
    parser.add_argument("--out", type=Path, help="JSON lines, one row per style and setting")
    parser.add_argument("--model-table", action="store_true", help="print the grid's model figures only (no simulation)")
    parser.add_argument("--resume", action="store_true", help="keep the rows in --out and play the missing ones")
    parser.add_argument("--markdown", type=Path, help="write the table here")
    args = parser.parse_args(argv)
    if args.model_table:
        print(model_table(), end="")
        return 0
    if args.out is None:
        parser.error("--out is required (or --model-table)")
    if args.out.exists() and not args.resume:
        raise SystemExit(f"--out {args.out} exists: give --resume to go on with it")
    done = [json.loads(line) for line in args.out.read_text().splitlines() if line.strip()] if args.out.exists() else []
    have = {(r["style"], r["controller"]) for r in done}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    for style in args.styles:
        missing = [s for s in settings() if (style, s) not in have]
        if not missing:
            continue
        print(f"{style}: {len(missing)} settings x {args.states} states", file=sys.stderr, flush=True)
        rows = style_rows(style, missing, args.states, args.seed)
        done += rows  # the whole file again, atomically, after each style: a stopped run loses at most one style
        write_text_atomic(args.out, "".join(json.dumps(row) + "\n" for row in done))
    if args.markdown:
        order = {s: k for k, s in enumerate(settings())}
        done.sort(key=lambda r: (STYLES.index(r["style"]), order[r["controller"]]))
        write_text_atomic(args.markdown, markdown(done))
    return 0


if __name__ == "__main__":
    sys.exit(main())
