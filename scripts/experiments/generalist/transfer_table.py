"""The generalist's transfer table (issue #50): on the test performers of every style, under
several controllers, the zero action, the model's inversion and the generalist zero-shot,
heard on the same held-out seed states; per-piece CMA-ES beside them from its rows.

The protocol is agents/evaluate.py's: ``--episodes`` test seed states (from ``--seed``),
spread over 4 fresh target draws, each policy paired with the zero action state by state,
window and clip G with two-level bootstrap intervals; the generalist's gain over the
inversion is a paired difference in window similarity on the same states. The inversion is
the generalist with no gains (share 1 on every joint), so the two differ only in what was learnt.

Each cell (performance x controller x BLAS thread count) is one JSON row of every episode's
scores, the file rewritten atomically as each cell finishes; a rerun plays only the policies
a cell lacks (``--policies``: the zero action and the inversion need no generalist, so they
can be heard while it trains; the zero action's first episode is replayed with each later
column, and must give the row's numbers). ``--markdown`` writes the table from the rows, with the per-piece
CMA-ES rows of ``--cmaes-rows`` (refine's, on the same 16 test states against each
performance's own target) and its wall time.

    CELLS="--demos builtin:eighths/1000 builtin:eighths/1001 builtin:samba/1000 builtin:samba/1001 \\
        builtin:tilt/1000 builtin:tilt/1001 --controllers cb3 servoj:125:0.1:300 servoj:125:0.065:500 \\
        servoj:125:0.085:850 docs/results/generalist/calibrated_in_loop.json"
    PERCUSSION_GYM_CONTEXT_CACHE=runs/context_store_v11 OPENBLAS_NUM_THREADS=1 PYTHONPATH=. \\
        .venv/bin/python scripts/experiments/generalist/transfer_table.py $CELLS --policies zero,inversion \\
        --out docs/results/generalist/transfer.jsonl
    ... transfer_table.py $CELLS --policies generalist --generalist agents/pretrained/generalist/generalist.json \\
        --out docs/results/generalist/transfer.jsonl \\
        --cmaes-rows docs/results/controller_refine/local*.jsonl --markdown docs/results/generalist_transfer_table.md
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from agents.evaluate import gains_maker, play_job
from agents.generalist_policy import GeneralistGains, load_generalist
from agents.policies import zero_policy
from agents.reporting import provenance
from agents.scores import paired_difference, paired_gap_closure
from percussion_gym.envs import WINDOW_ID
from percussion_gym.envs.seed_states import evaluation_states, evaluation_target_seeds
from percussion_gym.envs.versions import controller_name
from percussion_gym.fileio import write_text_atomic

POLICIES = ("zero", "inversion", "generalist")
N_TARGETS = 4
# one reference state for the observation's zero-action slices, which none of these policies
# reads (their actions, so every score, are the same with 8): 8x fewer baseline episodes per draw
EVAL_KWARGS = {"n_reference_states": 1}
RECORD_KEYS = ("similarity", "clip_similarity", "ceiling_similarity", "clip_ceiling_similarity", "target_seed",
               "seed_state", "unstable_steps")


def play(generalist: Path | None, demo: str, controller: str, policies: list[str], episodes: int,
         seed: int) -> dict[str, list[dict]]:
    """``policies`` on one performance under one controller, every one on the same test states
    and target draws: each episode's scores (a policy listed as ``"zero:first"``: the zero
    action on the first episode only, as ``"zero"``, a check that a later column hears what the row did)."""
    makers = {"zero": zero_policy, "inversion": gains_maker(Path("(no gains)"), GeneralistGains())}
    if "generalist" in policies:
        makers["generalist"] = gains_maker(generalist, load_generalist(generalist)[0])
    states = evaluation_states(episodes, seed, "test")
    targets = evaluation_target_seeds(min(N_TARGETS, episodes), seed)
    kwargs = {"demo": demo, "controller": controller, "seed_states": "test", **EVAL_KWARGS}
    names = [p for p in policies if p != "zero:first"]
    records: dict[str, list] = {name: [None] * episodes for name in names}
    for w, target in enumerate(targets):
        jobs = [(i, seed + i, states[i]) for i in range(w, episodes, len(targets))]
        played, _ = play_job(WINDOW_ID, kwargs, makers, names, jobs, target)
        if "zero:first" in policies and w == 0:
            played["zero:first"] = play_job(WINDOW_ID, kwargs, makers, ["zero"], jobs[:1], target)[0]["zero"]
        for name, by_index in played.items():
            for i, record in by_index.items():
                records.setdefault(name, [None] * episodes)[i] = {k: record[k] for k in RECORD_KEYS}
    return records


def summary(row: dict) -> dict:
    """Window and clip G (paired with the zero action, two-level intervals) per policy played,
    and the generalist's paired gain over the inversion in window similarity."""
    records, seed = row["records"], row["seed"]
    zero = records["zero"]
    groups = [r["target_seed"] for r in zero]
    out = {"zero_window_similarity": float(np.mean([r["similarity"] for r in zero])),
           "window_ceiling": float(np.mean([r["ceiling_similarity"] for r in zero]))}
    for name in POLICIES[1:]:
        if name not in records:
            continue
        mine = records[name]
        assert [r["seed_state"] for r in mine] == [r["seed_state"] for r in zero]  # paired, state by state
        for scale, key, ceiling in (("window", "similarity", "ceiling_similarity"),
                                    ("clip", "clip_similarity", "clip_ceiling_similarity")):
            out[f"{name}_{scale}_g"] = paired_gap_closure([r[key] for r in mine], [r[key] for r in zero],
                                                          [r[ceiling] for r in mine], seed, groups)
        out[f"{name}_window_similarity"] = float(np.mean([r["similarity"] for r in mine]))
    if "generalist" in records:
        out["generalist_minus_inversion"] = paired_difference([r["similarity"] for r in records["generalist"]],
                                                              [r["similarity"] for r in records["inversion"]],
                                                              seed, groups)
    return out


def program_seconds(generalist: Path, demo: str, controller: str) -> float:
    """Wall time of the generalist making one program (one episode: the window env playing its
    actions), the performance's context already built: what a user waits beyond that."""
    from agents.env_making import make_env
    from agents.episodes import run_episode
    from agents.generalist_policy import generalist_policy

    env = make_env(WINDOW_ID, {"demo": demo, "controller": controller, "seed_states": "train", **EVAL_KWARGS})
    policy = generalist_policy(env, load_generalist(generalist)[0])
    env.reset(seed=0)  # the zero action's baselines, built once per performance and controller
    clock = time.perf_counter()
    run_episode(env, policy, 0)
    env.close()
    return time.perf_counter() - clock


def find_row(rows: list[dict], key: tuple) -> dict | None:
    return next((r for r in rows if (r["demo"], r["controller_spec"], r["blas_threads"], r["episodes"], r["seed"])
                 == key), None)


def update_row(path: Path, key: tuple, fields: dict, records: dict) -> dict:
    """Merge ``fields`` and ``records`` (policy -> episodes) into the row of ``key`` (made if new),
    the file read and rewritten atomically under a lock, so that two processes filling other
    columns of the same file lose nothing."""
    import fcntl

    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path.with_name(path.name + ".lock"), "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        rows = read_rows([path])
        row = find_row(rows, key)
        if row is None:
            row = {"records": {}}
            rows.append(row)
        row.update(fields)
        row["records"].update(records)
        write_text_atomic(path, "".join(json.dumps(r) + "\n" for r in rows))
    return row


def read_rows(paths) -> list[dict]:
    rows = []
    for path in paths:
        if Path(path).exists():
            rows += [json.loads(line) for line in Path(path).read_text().splitlines() if line.strip()]
    return rows


def _g(pair) -> str:
    g, ci = pair if pair else (None, None)
    if g is None:
        return "–"
    return f"{g:.2f} [{ci[0]:.2f}, {ci[1]:.2f}]" if ci else f"{g:.2f}"


def markdown(rows: list[dict], cmaes_rows: list[dict]) -> str:
    cmaes = {}
    for r in cmaes_rows:  # refine's rows: the first of a cell wins
        if r.get("method") == "cmaes_local":
            cmaes.setdefault((f"builtin:{r['style']}/{r['performer']}", r["controller"]), r)
    lines = ["| performance | controller | BLAS threads | zero (window S) | inversion: window G | generalist: window G | "
             "generalist: clip G | generalist − inversion (window S) | per-piece CMA-ES: window G | "
             "generalist s / CMA-ES s |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if "generalist" not in r["records"]:
            continue
        s = summary(r)
        d, ci = s["generalist_minus_inversion"]
        search = cmaes.get((r["demo"], r["controller"])) or cmaes.get((r["demo"], r["controller_spec"]))
        search_g = "–" if search is None else _g((search["window_gap_closure"], search["window_gap_closure_ci95"]))
        times = f"{r['program_s']:.1f}" + ("" if search is None else f" / {search['wall_s']:.0f}")
        name = r["controller"] if len(r["controller"]) < 40 else Path(r["controller_spec"]).name
        lines.append(f"| {r['demo']} | {name} | {r['blas_threads']} | {s['zero_window_similarity']:.3f} | "
                     f"{_g(s['inversion_window_g'])} | {_g(s['generalist_window_g'])} | {_g(s['generalist_clip_g'])} | "
                     f"{d:+.3f}" + (f" [{ci[0]:+.3f}, {ci[1]:+.3f}]" if ci else "") + f" | {search_g} | {times} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--generalist", type=Path, help="the generalist.json to play")
    parser.add_argument("--policies", default=",".join(POLICIES),
                        help="which to play now (zero and inversion first, the generalist's column later)")
    parser.add_argument("--demos", nargs="*", default=[])
    parser.add_argument("--controllers", nargs="*", default=[])
    parser.add_argument("--episodes", type=int, default=16)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, required=True, help="the rows (JSON lines), rewritten cell by cell")
    parser.add_argument("--overwrite", action="store_true", help="start --out again")
    parser.add_argument("--cmaes-rows", nargs="*", default=[], help="refine's per-piece CMA-ES rows")
    parser.add_argument("--markdown", type=Path, help="write the table from --out's rows")
    parser.add_argument("--existing-cells", action="store_true",
                        help="play only cells that have a row already (another process filling the first columns)")
    args = parser.parse_args(argv)
    policies = [p for p in POLICIES if p in args.policies.split(",")]
    if "generalist" in policies and args.generalist is None and args.demos and args.controllers:
        raise SystemExit("--policies generalist needs --generalist FILE")
    if args.overwrite and args.out.exists():
        args.out.unlink()
    threads = os.environ.get("OPENBLAS_NUM_THREADS")
    for demo in args.demos:
        for controller in args.controllers:
            key = (demo, controller, threads, args.episodes, args.seed)
            row = find_row(read_rows([args.out]), key)
            wanted = [p for p in policies if row is None or p not in row["records"]]
            if row is None and args.existing_cells:
                print(f"{demo} {controller[:40]}: no row yet (--existing-cells), skipped", flush=True)
                continue
            if "zero" not in wanted and row is None:
                wanted = ["zero", *wanted]
            if not wanted:
                continue
            played = play(args.generalist, demo, controller, wanted if "zero" in wanted else ["zero:first", *wanted],
                          args.episodes, args.seed)
            check = played.pop("zero:first", [None])[0]
            if check is not None and check != row["records"]["zero"][0]:
                raise SystemExit(f"{demo} under {controller}: the zero action plays other numbers than the row's; "
                                 "another machine or thread count? (--overwrite to start again)")
            fields = {"demo": demo, "controller": controller_name(controller), "controller_spec": controller,
                      "blas_threads": threads, "episodes": args.episodes, "seed": args.seed, "provenance": provenance()}
            if "generalist" in wanted:
                fields.update(generalist=str(args.generalist), gains=vars(load_generalist(args.generalist)[0]),
                              program_s=program_seconds(args.generalist, demo, controller))
            row = update_row(args.out, key, fields, played)
            s = summary(row)
            print(f"{demo} {row['controller'][:40]}: window G inversion {_g(s.get('inversion_window_g'))}, "
                  f"generalist {_g(s.get('generalist_window_g'))}", flush=True)
    if args.markdown:
        write_text_atomic(args.markdown, markdown(read_rows([args.out]), read_rows(args.cmaes_rows)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
