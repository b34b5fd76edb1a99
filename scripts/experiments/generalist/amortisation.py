"""The amortisation table: what a trained generalist buys on a performance it never heard.

Per test performance (plain built-ins of performers >= 1000), under agents/evaluate.py's
protocol (held-out seed states paired with the zero action, fresh target draws, 95 %
intervals):

* **zero-shot**: the generalist as it is, one pass (one episode) per refinement;
* **fine-tuned**: the generalist trained more on the performance (train seed states, the
  env's own target): PPO ``--finetune-steps`` window steps (``train_ppo.py --init-from``),
  the feedforward gains (``--feedforward``) ``--finetune-generations`` CMA-ES generations
  (``train_feedforward.py --init-gains``);
* **CMA-ES from scratch**: ``agents/cmaes.py`` on the full-mode env of the performance,
  given the simulated windows of the fine-tuning (one full episode = one clip of windows),
  its distribution mean evaluated like the rest (``evaluate.py --action``);
* the **zero action** (the baseline every G is paired with).

Wall-clock per performance: the context (GP fit, target renders; every method needs it,
reported apart), and each method's own time. Writes ``--out`` (JSON) and prints the rows.

    PERCUSSION_GYM_CONTEXT_CACHE=runs/context_store python scripts/experiments/generalist/amortisation.py \
        --model agents/pretrained/generalist --demos builtin:samba/1000 ... --out runs/amortisation.json
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from evaluate_suite import quiet, scores  # the sibling script

from agents import cmaes, evaluate, train_feedforward, train_ppo
from agents.env_making import make_env, parse_env_kwargs
from agents.episodes import run_episode
from agents.feedforward_policy import feedforward_policy, load_gains
from percussion_gym.envs import FULL_ID

CLIP_WINDOWS = 20  # one full-mode episode plays the clip's windows (the built-ins' 20 s)


def _slug(demo: str) -> str:
    """A folder name for a performance (builtin:samba/1000 -> builtin_samba_1000)."""
    return demo.replace(":", "_").replace("/", "_")


def _zero_shot_and_tuned(demo: str, args, run: dict, kwargs: list[str], protocol: list[str], work: Path, row: dict):
    """Zero-shot and fine-tuned rows of a PPO generalist (``--model``) or a feedforward one
    (``--feedforward``); returns the zero-shot report and the fine-tuning's simulated windows."""
    if args.feedforward is not None:
        plays, key, policies = ["--feedforward", str(args.feedforward)], args.feedforward.stem, "zero"
    else:
        plays, key, policies = ["--model", str(args.model)], "ppo", "zero,ppo"
    start = time.perf_counter()
    zero_shot = quiet(evaluate.main, [*plays, "--env-kwargs", f"demo={demo}", *kwargs, "--policies", policies,
                                       *protocol])
    row["zero_shot"] = scores(zero_shot["policies"][key]) | {"eval_s": time.perf_counter() - start}

    tuned_dir = work / f"finetune_{_slug(demo)}"
    if args.feedforward is not None:
        tuned = quiet(train_feedforward.main, ["--env-id", run["env_id"], "--env-kwargs", f"demo={demo}", *kwargs,
                                               "--init-gains", str(args.feedforward), "--generations",
                                               str(args.finetune_generations), "--batch", str(args.finetune_batch),
                                               "--workers", "1", "--seed", str(args.seed), "--out", str(tuned_dir)])
        windows = tuned["budget"]["episodes"] * CLIP_WINDOWS
        tuned_plays, budget = ["--feedforward", str(tuned_dir / "feedforward.json")], tuned["budget"]
        row_budget = {"episodes": budget["episodes"], "train_s": budget["wall_time_s"]}
    else:
        tuned = quiet(train_ppo.main, ["--env-id", run["env_id"], "--algo", run.get("algo", "ppo"), "--env-kwargs",
                                        f"demo={demo}", *kwargs, "--init-from", str(args.model), "--timesteps",
                                        str(args.finetune_steps), "--n-envs", "1", "--seed", str(args.seed), "--out",
                                        str(tuned_dir), "--checkpoint-freq", "0", "--eval-freq", "0", "--no-progress"])
        windows = args.finetune_steps
        tuned_plays = ["--model", str(tuned_dir)]
        row_budget = {"steps": args.finetune_steps, "train_s": tuned["wall_time_s"]}
    result = quiet(evaluate.main, [*tuned_plays, "--env-kwargs", f"demo={demo}", *kwargs, "--policies", policies,
                                    *protocol])
    row["fine_tuned"] = scores(result["policies"][key]) | row_budget
    return zero_shot, windows


def one_performance(demo: str, args, run: dict, work: Path) -> dict:
    protocol = ["--episodes", str(args.episodes), "--seed", str(args.seed), "--json"]
    if args.feedforward is not None:  # its file records the train split, which the evaluations replace
        trained = {k: v for k, v in evaluate.task_kwargs(run.get("env_kwargs", {})).items() if k != "seed_states"}
    else:
        trained = evaluate.trained_kwargs(args.model)
    kwargs = [f"{k}={json.dumps(v)}" for k, v in trained.items()]
    row: dict = {"demo": demo}

    start = time.perf_counter()  # the context (and the reference baselines) every method needs
    env = make_env(run["env_id"], {**parse_env_kwargs(kwargs), "demo": demo, "seed_states": "test"})
    env.reset(seed=args.seed)
    row["context_s"] = time.perf_counter() - start
    start = time.perf_counter()  # one refinement: load the policy, play the piece once
    if args.feedforward is not None:
        policy = feedforward_policy(env, load_gains(args.feedforward)[0])
    else:
        zip_path, stats, _ = evaluate.resolve_model(args.model)
        policy = evaluate.ppo_policy(env, zip_path, stats, "cpu")
    run_episode(env, policy, args.seed)
    row["zero_shot_refine_s"] = time.perf_counter() - start
    env.close()

    zero_shot, windows = _zero_shot_and_tuned(demo, args, run, kwargs, protocol, work, row)

    budget = max(1, windows // CLIP_WINDOWS)  # the fine-tuning's simulated windows, as full episodes
    search_dir = work / f"cmaes_{_slug(demo)}"
    start = time.perf_counter()
    quiet(cmaes.main, ["--env-id", FULL_ID, "--env-kwargs", f"demo={demo}", "--budget", str(budget), "--seed",
                        str(args.seed), "--methods", "cmaes", "--eval-episodes", "1", "--out", str(search_dir),
                        "--json"])
    search_s = time.perf_counter() - start
    result = quiet(evaluate.main, ["--env-id", FULL_ID, "--env-kwargs", f"demo={demo}", "--policies", "zero",
                                    "--action", str(search_dir / "best_action.npy"), *protocol])
    row["cmaes"] = scores(result["policies"]["best_action"]) | {"episodes": budget, "search_s": search_s}
    row["zero"] = {"similarity": zero_shot["policies"]["zero"]["similarity"]}
    return row


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--model", type=Path, help="a PPO generalist (run directory)")
    src.add_argument("--feedforward", type=Path, help="a feedforward generalist (train_feedforward's feedforward.json)")
    p.add_argument("--demos", nargs="+", required=True)
    p.add_argument("--episodes", type=int, default=8)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--finetune-steps", type=int, default=400, help="PPO: window steps of fine-tuning")
    p.add_argument("--finetune-generations", type=int, default=3, help="feedforward: CMA-ES generations")
    p.add_argument("--finetune-batch", type=int, default=4, help="feedforward: episodes per candidate")
    p.add_argument("--work", type=Path, default=Path("runs/amortisation"))
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args(argv)
    run = load_gains(args.feedforward)[1] if args.feedforward else json.loads((args.model / "run.json").read_text())
    rows = []
    for demo in args.demos:
        row = one_performance(demo, args, run, args.work)
        rows.append(row)
        print(json.dumps(row), flush=True)
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps({"model": str(args.feedforward or args.model), "episodes": args.episodes,
                                        "seed": args.seed, "finetune_steps": args.finetune_steps, "rows": rows},
                                       indent=2))
    return {"rows": rows}


if __name__ == "__main__":
    main()
