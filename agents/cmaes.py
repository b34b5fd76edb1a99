"""CMA-ES over the full-mode action vector, with a random-search control at the same budget.

Only for envs whose episodes are one step (``PercussionGym/CaxixiRefineFull-v4``):
one fitness evaluation = one ``reset(seed=s)`` + one ``step(x)``, fitness =
-info["similarity"]. Reset seeds are drawn from a generator seeded with
``--seed``, so each evaluation hears fresh noise (the optimiser cannot overfit
one seed state). The search starts at the zero action (the demonstration).

Bounds: the action box [-1, 1] is enforced with the ``cma`` package's own
``bounds`` option (its BoundTransform keeps every candidate inside the box);
candidates are additionally ``np.clip``-ed to the action space as a safeguard.

Random search draws uniform actions from the (seeded) action space and keeps the
best. Both stop when ``--budget`` env steps are spent (a last partial CMA-ES
generation is evaluated but not told). A one-step probe with the zero action,
used to check the episode length, is not counted in the budget.

Writes ``DIR/curve.csv`` (method, env_steps, best_similarity, mean_similarity:
best so far and mean of the latest batch of ``popsize`` evaluations),
``DIR/best_action.npy`` (CMA-ES), ``DIR/random_best_action.npy`` and
``DIR/result.json``. Both best actions (and the zero action) are re-evaluated
on ``--eval-episodes`` fresh seeds (``--eval-seed + i``) and reported in the
shared evaluate.py JSON shape.

Usage::

    python agents/cmaes.py --env-id PercussionGym/CaxixiRefineFull-v4 \\
        --env-kwargs demo=builtin:samba --budget 400 --sigma0 0.3 --seed 0 \\
        --out runs/cmaes_samba --json
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
from percussion_gym.envs import FULL_ID
from common import (
    constant_policy,
    contract_value,
    emit,
    make_env,
    parse_env_kwargs,
    report,
    run_episodes,
    summarise,
    zero_policy,
)


class Evaluator:
    """Counts env steps; each call is one fresh-seeded reset + step returning the similarity."""

    def __init__(self, env, seed: int):
        self.env = env
        self.rng = np.random.default_rng(seed)
        self.steps = 0
        low, high = env.action_space.low, env.action_space.high
        self.clip = lambda x: np.clip(np.asarray(x, dtype=np.float32), low, high)

    def __call__(self, action: np.ndarray) -> float:
        self.env.reset(seed=int(self.rng.integers(2**31 - 1)))
        info = self.env.step(self.clip(action))[4]
        self.steps += 1
        sim = float(contract_value(info, "similarity"))
        return sim if math.isfinite(sim) else 0.0


def check_one_step(env, env_id: str, seed: int) -> None:
    """Refuse envs whose episodes last more than one step (window mode)."""
    env.reset(seed=seed)
    zero = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)
    _, _, terminated, truncated, _ = env.step(zero)
    if not (terminated or truncated):
        raise SystemExit(
            f"--env-id {env_id}: episodes last more than one step; cmaes.py optimises one "
            "full-mode action per episode (use e.g. PercussionGym/CaxixiRefineFull-v4)"
        )


def run_cmaes(evaluate: Evaluator, dim: int, budget: int, sigma0: float,
              popsize: int | None, seed: int) -> tuple[np.ndarray, float, list[tuple], int]:
    """CMA-ES from the zero action until ``budget`` evaluations; returns best x, sim, curve, popsize."""
    import cma

    opts = {"bounds": [-1.0, 1.0], "seed": seed + 1, "verbose": -9, "CMA_diagonal": False}
    if popsize:
        opts["popsize"] = popsize
    es = cma.CMAEvolutionStrategy(np.zeros(dim), sigma0, opts)
    best_x, best_sim, curve = np.zeros(dim), -np.inf, []
    while evaluate.steps < budget:
        xs = es.ask()
        xs = xs[: budget - evaluate.steps]
        sims = [evaluate(x) for x in xs]
        i = int(np.argmax(sims))
        if sims[i] > best_sim:
            best_x, best_sim = np.asarray(xs[i], dtype=float), sims[i]
        curve.append(("cmaes", evaluate.steps, best_sim, float(np.mean(sims))))
        if len(xs) == es.popsize:
            es.tell(xs, [-s for s in sims])
    return best_x, best_sim, curve, es.popsize


def run_random_search(evaluate: Evaluator, space, budget: int,
                      batch: int) -> tuple[np.ndarray, float, list[tuple]]:
    """Uniform random actions until ``budget``; best kept; curve logged every ``batch`` steps."""
    best_x, best_sim, curve = np.zeros(space.shape), -np.inf, []
    while evaluate.steps < budget:
        n = min(batch, budget - evaluate.steps)
        xs = [space.sample() for _ in range(n)]
        sims = [evaluate(x) for x in xs]
        i = int(np.argmax(sims))
        if sims[i] > best_sim:
            best_x, best_sim = np.asarray(xs[i], dtype=float), sims[i]
        curve.append(("random_search", evaluate.steps, best_sim, float(np.mean(sims))))
    return best_x, best_sim, curve


def write_curve(path: Path, rows: list[tuple]) -> None:
    """The learning curves of both methods as CSV."""
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["method", "env_steps", "best_similarity", "mean_similarity"])
        for method, steps, best, mean in rows:
            w.writerow([method, steps, f"{best:.6f}", f"{mean:.6f}"])


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env-id", default=FULL_ID)
    p.add_argument("--env-kwargs", nargs="*", default=[], metavar="KEY=VALUE")
    p.add_argument("--budget", type=int, default=400, help="env steps per method")
    p.add_argument("--sigma0", type=float, default=0.3)
    p.add_argument("--popsize", type=int, help="default: cma's 4 + 3 ln(dim)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--eval-episodes", type=int, default=10)
    p.add_argument("--eval-seed", type=int, help="first re-evaluation seed; default --seed + 100000")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--json", action="store_true", help="print the JSON report (table to stderr)")
    return p


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Run CMA-ES and random search, write DIR, print and return the report."""
    args = build_parser().parse_args(argv)
    if args.budget < 1:
        raise SystemExit("--budget must be >= 1")
    if args.sigma0 <= 0:
        raise SystemExit("--sigma0 must be > 0")
    if args.popsize is not None and args.popsize < 2:
        raise SystemExit("--popsize must be >= 2")
    env_kwargs = parse_env_kwargs(args.env_kwargs)
    env = make_env(args.env_id, env_kwargs)
    out: Path = args.out
    try:
        check_one_step(env, args.env_id, args.seed)
        dim = int(np.prod(env.action_space.shape))
        start = time.time()
        cma_eval = Evaluator(env, args.seed)
        cma_x, cma_sim, cma_curve, popsize = run_cmaes(cma_eval, dim, args.budget, args.sigma0,
                                                       args.popsize, args.seed)
        space = env.action_space.__class__(env.action_space.low, env.action_space.high,
                                           dtype=env.action_space.dtype)
        space.seed(args.seed)
        rs_eval = Evaluator(env, args.seed)  # same fitness seed stream as CMA-ES
        rs_x, rs_sim, rs_curve = run_random_search(rs_eval, space, args.budget, popsize)
        wall = time.time() - start

        eval_seed = args.eval_seed if args.eval_seed is not None else args.seed + 100_000
        shape = env.action_space.shape
        policies = {
            "zero": summarise(run_episodes(env, zero_policy(env), args.eval_episodes, eval_seed)),
            "cmaes": summarise(
                run_episodes(env, constant_policy(cma_x.reshape(shape)), args.eval_episodes, eval_seed),
                optimisation_env_steps=cma_eval.steps, optimisation_best_similarity=cma_sim),
            "random_search": summarise(
                run_episodes(env, constant_policy(rs_x.reshape(shape)), args.eval_episodes, eval_seed),
                optimisation_env_steps=rs_eval.steps, optimisation_best_similarity=rs_sim),
        }
    finally:
        env.close()

    out.mkdir(parents=True, exist_ok=True)
    write_curve(out / "curve.csv", cma_curve + rs_curve)
    np.save(out / "best_action.npy", cma_x.reshape(shape).astype(np.float32))
    np.save(out / "random_best_action.npy", rs_x.reshape(shape).astype(np.float32))
    result = report(args.env_id, env_kwargs, args.eval_episodes, policies)
    result["search"] = {
        "budget": args.budget, "sigma0": args.sigma0, "popsize": popsize, "seed": args.seed,
        "eval_seed": eval_seed, "bounds": "cma BoundTransform [-1, 1] + clip", "wall_time_s": round(wall, 3),
    }
    (out / "result.json").write_text(json.dumps(result, indent=2))
    emit(result, args.json)
    return result


if __name__ == "__main__":
    main()
