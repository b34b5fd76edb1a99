"""Robustness to the controller (issue #49, step 6): per-piece CMA-ES searched with
``controller="randomized"`` (each episode draws a controller of the training pool), heard on
the three settings of the held-out region (sim.controller.RANDOMIZED_HELD_OUT), beside the
zero action, the model inversion for the export default (cb3: the model a user has without
calibrating) and the inversion for the held-out setting itself (an oracle that knows the
controller). 16 held-out test seed states, paired with the zero action; each program's limit
ratios (command speed, motion acceleration) and torque peak under the held-out setting.

The searched answer is played once on the export default (the program a user would be
handed), on the train seed state refine plays. Rows go to ``--out`` (JSON lines, rewritten
atomically) per style as it finishes; a rerun plays only the missing styles.

    D=docs/results/controller_refine
    .venv/bin/python scripts/experiments/controller/robustness.py --out $D/robustness_samba.jsonl --only samba &
    .venv/bin/python scripts/experiments/controller/robustness.py --out $D/robustness_tilt.jsonl --only tilt
    .venv/bin/python scripts/experiments/controller/robustness.py --table-only --out $D/robustness_samba.jsonl \\
        --rows $D/robustness_tilt.jsonl --markdown docs/results/controller_robustness_table.md
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from percussion_gym.fileio import write_text_atomic

STYLES = ("samba", "tilt", "eighths")
PERFORMER = 1000
NOMINAL = "servoj:125:0.05:1000"


def _program(env_id: str, kwargs: dict, action_of, seed: int, state: int):
    from agents.env_making import make_env

    env = make_env(env_id, kwargs)
    try:
        env.reset(seed=seed, options={"seed_state": int(state)})
        done = False
        while not done:
            _, _, terminated, truncated, info = env.step(action_of(env))
            done = terminated or truncated
        if info.get("controller_fault") or info.get("sim_unstable"):
            raise RuntimeError(f"the program faulted on {kwargs.get('controller')}")
        return env.unwrapped.played_program()
    finally:
        env.close()


def style_rows(style: str, budget: int, n_states: int, seed: int, say) -> list[dict]:
    from agents.cmaes import Evaluator, run_windowed_cmaes
    from agents.env_making import make_env
    from agents.refine import _limit_check, compare_on, hear, inversion_action
    from percussion_gym.demo.loading import load_demonstration
    from percussion_gym.envs import versioned_id
    from percussion_gym.envs.seed_states import evaluation_states
    from percussion_gym.envs.versions import VERSIONS
    from percussion_gym.sim.controller import RANDOMIZED_HELD_OUT

    demo = load_demonstration(f"builtin:{style}/{PERFORMER}")
    window_id, full_id = versioned_id("CaxixiRefine", 10), versioned_id("CaxixiRefineFull", 10)
    probe = make_env(window_id, {"demo": demo, "seed_states": "train"})
    state = int(probe.reset(seed=seed)[1]["seed_state"])  # the train state refine plays
    n_windows = probe.unwrapped.n_windows
    probe.close()
    search_env = make_env(full_id, {"demo": demo, "seed_states": "train", "controller": "randomized"})
    started = time.perf_counter()
    answer, *_ = run_windowed_cmaes(Evaluator(search_env, seed), n_windows, budget // n_windows, 0.3, None, seed,
                                    on_generation=lambda steps, mean: say(f"  {style}: {steps} episodes, mean {mean:.3f}"))
    search_env.close()
    search_s = time.perf_counter() - started
    answer = np.clip(answer, -1.0, 1.0).astype(np.float32)
    full_kwargs = {"demo": demo, "seed_states": "train", "controller": NOMINAL}
    programs = {"baseline": _program(window_id, {"demo": demo, "seed_states": "train", "controller": NOMINAL},
                                     lambda env: np.zeros(env.action_space.shape, np.float32), seed, state),
                "cmaes_randomized": _program(full_id, full_kwargs, lambda env: answer, seed, state),
                "inversion_nominal": _program(window_id, full_kwargs, inversion_action, seed, state)}
    rows = []
    states = evaluation_states(n_states, seed, "test")
    for spec in RANDOMIZED_HELD_OUT:
        kwargs = {"demo": demo, "seed_states": "test", "controller": spec}
        heard_programs = {**programs, "inversion_oracle": _program(window_id, {**kwargs, "seed_states": "train"},
                                                                    inversion_action, seed, state)}
        env = make_env(window_id, kwargs)
        try:
            heard = hear(env, heard_programs, states, say, show_progress=False)
            target = env.unwrapped.context.target
        finally:
            env.close()
        accel = VERSIONS[10].accel_limits_rad_s2
        for name in ("cmaes_randomized", "inversion_nominal", "inversion_oracle"):
            result = compare_on(target, {"baseline": heard["baseline"], "refined": heard[name]}, seed)
            checks = _limit_check(heard_programs[name], accel, True, "feedforward", spec)
            rows.append({"style": style, "performer": PERFORMER, "heard_on": spec, "program": name,
                         "budget": budget if name == "cmaes_randomized" else None, "search_s": search_s,
                         "seed_states": [int(s) for s in states],
                         **{k: result[k] for k in ("window_similarity_before", "window_similarity_after",
                                                   "window_ceiling_similarity", "window_gap_closure",
                                                   "window_gap_closure_ci95", "similarity_before", "similarity_after",
                                                   "gap_closure", "gap_closure_ci95", "window_similarity_per_state")},
                         "checks": {k: v for k, v in checks.items() if k != "sides"}})
            say(f"  {style} on {spec}: {name} window G {result['window_gap_closure']:.2f} "
                f"{result['window_gap_closure_ci95']}")
    return rows


def markdown(rows: list[dict]) -> str:
    def ci(x):
        return f"[{x[0]:.2f}, {x[1]:.2f}]" if x else "-"

    lines = ["| style / performer | heard on | zero window | program | window after | window G | clip G | "
             "limits (speed cmd / accel motion / torque) |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        c = r["checks"]
        lines.append(f"| {r['style']} / {r['performer']} | {r['heard_on']} | {r['window_similarity_before']:.3f} | "
                     f"{r['program']} | {r['window_similarity_after']:.3f} | {r['window_gap_closure']:.2f} "
                     f"{ci(r['window_gap_closure_ci95'])} | {r['gap_closure']:.2f} {ci(r['gap_closure_ci95'])} | "
                     f"{c['max_velocity_ratio']:.2f} / {c['max_acceleration_ratio']:.2f} / {c['max_torque_ratio']:.2f} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--markdown", type=Path)
    parser.add_argument("--only", nargs="+", default=list(STYLES), choices=STYLES)
    parser.add_argument("--budget", type=int, default=6000, help="CMA-ES: simulated windows")
    parser.add_argument("--states", type=int, default=16)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--table-only", action="store_true")
    parser.add_argument("--rows", type=Path, nargs="*", default=[], help="more rows files for the table")
    args = parser.parse_args(argv)
    rows = [json.loads(line) for line in args.out.read_text().splitlines() if line.strip()] if args.out.is_file() else []
    if not args.table_only:
        for style in args.only:
            if any(r["style"] == style for r in rows):
                continue
            print(f"[{time.strftime('%H:%M:%S')}] {style}", flush=True)
            rows += style_rows(style, args.budget, args.states, args.seed, lambda text: print(text, flush=True))
            write_text_atomic(args.out, "".join(json.dumps(r) + "\n" for r in rows))
    if args.markdown:
        more = [json.loads(line) for path in args.rows for line in path.read_text().splitlines() if line.strip()]
        write_text_atomic(args.markdown, markdown(rows + more))
    return 0


if __name__ == "__main__":
    sys.exit(main())
