"""Learn the feedforward policy's three gains (agents/feedforward_policy.py) with CMA-ES
over a pool of performances: evolution strategies as the learner, a policy of three
numbers that knows no performance, so that what it learns carries over.

Every generation draws ``--batch`` reset seeds (the suite env draws a train performance
and a fresh train seed state from each); the zero action and every candidate play the
same episodes (common random numbers), and a candidate's fitness is its mean paired
window gap closure, (S − S_zero) / max(S_ceiling − S_zero, 0.02) per episode, the
evaluation's measure. The answer is CMA-ES's mean (not the best noisy candidate). The
episodes run in ``--workers`` spawned processes, one env each (the context store,
``PERCUSSION_GYM_CONTEXT_CACHE``, makes their start cheap).

After every generation the whole search (optimiser, generator, curve) goes to
``DIR/search_state.pkl``; ``--resume`` continues it up to a larger ``--generations``
with the numbers an uninterrupted run gives. Writes ``DIR/feedforward.json`` (the gains,
env id and kwargs, the train performances, the budget and wall time; what
``agents/evaluate.py --feedforward`` plays) and ``DIR/curve.csv``. ``--init-gains FILE``
starts from another run's gains (fine-tuning a generalist on one performance).

Usage::

    PERCUSSION_GYM_CONTEXT_CACHE=runs/context_store_v6 python agents/train_feedforward.py \\
        --env-id PercussionGym/CaxixiSuite-v1 --generations 20 --batch 12 --out runs/feedforward
"""

from __future__ import annotations

import argparse
import csv
import pickle
import time
from pathlib import Path
from typing import Any

import numpy as np

from agents.env_making import make_env, parse_env_kwargs
from agents.episodes import run_episode
from agents.feedforward_policy import FeedforwardGains, feedforward_policy, load_gains, save_gains
from agents.generalist_policy import GeneralistGains, generalist_policy
from agents.policies import zero_policy

# the gain policies this search learns: name -> (gains class, policy maker, the file it writes)
FAMILIES = {"feedforward": (FeedforwardGains, feedforward_policy, "feedforward.json"),
            "generalist": (GeneralistGains, generalist_policy, "generalist.json")}

MIN_GAP = 0.02  # a per-episode gap below this is noise: the gap closure divides by at least this
STATE_FILE = "search_state.pkl"

_worker_env = None
_worker_family = "feedforward"


def _start_worker(env_id: str, env_kwargs: dict, family: str = "feedforward") -> None:
    global _worker_env, _worker_family
    _worker_env, _worker_family = make_env(env_id, env_kwargs), family


def _play(task: tuple[np.ndarray | None, int]) -> dict[str, Any]:
    """One episode on the worker's env: the zero action (``z`` None) or the gains ``z``."""
    z, reset_seed = task
    env = _worker_env
    gains_class, make_policy, _ = FAMILIES[_worker_family]
    policy = zero_policy(env) if z is None else make_policy(env, gains_class.from_units(z))
    record = run_episode(env, policy, reset_seed)
    record["demo"] = env.unwrapped.demo.name
    return record


def episode_gap_closure(record: dict, zero: dict) -> float:
    """Paired gap closure of one episode against the zero action's on the same state."""
    gap = max(zero["ceiling_similarity"] - zero["similarity"], MIN_GAP)
    return (record["similarity"] - zero["similarity"]) / gap


class Search:
    """The resumable state: CMA-ES, the generator of reset seeds, the curve, the budget."""

    def __init__(self, seed: int, sigma0: float, popsize: int | None, bound: float, x0=None,
                 family: str = "feedforward"):
        import cma

        self.family = family
        n_gains = len(FAMILIES[family][0].UNITS)
        options = {"seed": seed + 1, "bounds": [-bound, bound], "verbose": -9}
        if popsize:
            options["popsize"] = popsize
        self.es = cma.CMAEvolutionStrategy(
            np.zeros(n_gains) if x0 is None else np.clip(x0, -bound, bound), sigma0, options)
        self.rng = np.random.default_rng(seed)
        self.generation = 0
        self.episodes = 0
        self.wall_s = 0.0
        self.curve: list[dict[str, Any]] = []


def run_generation(search: Search, pool, batch: int) -> dict[str, Any]:
    """Ask, play (zero action and candidates on the same ``batch`` episodes), tell."""
    seeds = [int(s) for s in search.rng.integers(0, 2**31 - 1, size=batch)]
    candidates = search.es.ask()
    tasks = [(None, s) for s in seeds] + [(np.asarray(z), s) for z in candidates for s in seeds]
    records = pool.map(_play, tasks)
    zero, played = records[:batch], records[batch:]
    fitness = [float(np.mean([episode_gap_closure(played[c * batch + b], zero[b]) for b in range(batch)]))
               for c in range(len(candidates))]
    search.es.tell(candidates, [-f for f in fitness])
    search.generation += 1
    search.episodes += len(tasks)
    mean = FAMILIES[getattr(search, "family", "feedforward")][0].from_units(search.es.result.xfavorite)
    row = {"generation": search.generation, "episodes": search.episodes, "mean_fitness": float(np.mean(fitness)),
           "best_fitness": float(np.max(fitness)), "sigma": float(search.es.sigma),
           **{f"mean_{k}": v for k, v in vars(mean).items()},
           "performances": len({r["demo"] for r in zero})}
    search.curve.append(row)
    return row


def write_curve(path: Path, rows: list[dict]) -> None:
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env-id", default="PercussionGym/CaxixiSuite-v1")
    p.add_argument("--family", choices=sorted(FAMILIES), default="feedforward",
                   help="the gains learnt: feedforward (three stroke gains, v6-v9) or generalist (the "
                        "inversion's shares by the observed controller, and the strokes' scale; v11+)")
    p.add_argument("--env-kwargs", nargs="*", default=[], metavar="KEY=VALUE")
    p.add_argument("--generations", type=int, default=20, help="CMA-ES generations in all (more with --resume)")
    p.add_argument("--batch", type=int, default=12, help="episodes every candidate plays per generation")
    p.add_argument("--popsize", type=int, default=None, help="default: CMA-ES's (7 for three gains)")
    p.add_argument("--sigma0", type=float, default=0.5, help="initial step, in gain units (the family's UNITS)")
    p.add_argument("--bound", type=float, default=4.0, help="each gain within ±bound units")
    p.add_argument("--init-gains", type=Path, metavar="FILE.json",
                   help="start the search at these gains (fine-tuning a generalist on one performance)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--resume", action="store_true", help=f"continue the search in --out ({STATE_FILE})")
    return p


def main(argv: list[str] | None = None) -> dict[str, Any]:
    import multiprocessing as mp

    from agents.train_ppo import library_versions, trained_on

    args = build_parser().parse_args(argv)
    for name in ("generations", "batch", "workers"):
        if getattr(args, name) < 1:
            raise SystemExit(f"--{name} must be >= 1")
    env_kwargs = parse_env_kwargs(args.env_kwargs)
    env_kwargs = {**env_kwargs, "seed_states": env_kwargs.get("seed_states", "train")}
    if env_kwargs["seed_states"] != "train":
        raise SystemExit("training plays train seed states only (seed_states=train)")
    state_path = args.out / STATE_FILE
    gains_class, _, out_name = FAMILIES[args.family]
    config = {"env_id": args.env_id, "env_kwargs": env_kwargs, "batch": args.batch, "seed": args.seed}
    if args.family != "feedforward":  # a feedforward search's state, saved before families, still resumes
        config["family"] = args.family
    if args.resume:
        if not state_path.exists():
            raise SystemExit(f"--resume: no {STATE_FILE} in {args.out}")
        with state_path.open("rb") as f:
            saved = pickle.load(f)
        if saved["config"] != config:
            raise SystemExit(f"--resume: {args.out} was searched with {saved['config']}; pass the same arguments")
        search = saved["search"]
    else:
        if state_path.exists():
            raise SystemExit(f"{args.out} holds a search already: pass --resume or another --out")
        x0 = None
        if args.init_gains is not None:
            try:
                x0 = load_gains(args.init_gains, gains_class)[0].in_units()
            except ValueError as exc:
                raise SystemExit(f"--init-gains {exc}") from None
        search = Search(args.seed, args.sigma0, args.popsize, args.bound, x0, args.family)
    args.out.mkdir(parents=True, exist_ok=True)

    with mp.get_context("spawn").Pool(args.workers, _start_worker, (args.env_id, env_kwargs, args.family)) as pool:
        while search.generation < args.generations:
            start = time.time()
            row = run_generation(search, pool, args.batch)
            search.wall_s += time.time() - start
            gains_text = " ".join(f"{k[5:]} {v:+.4g}" for k, v in row.items() if k.startswith("mean_") and k != "mean_fitness")
            print(f"generation {row['generation']}: fitness mean {row['mean_fitness']:+.3f} best "
                  f"{row['best_fitness']:+.3f}; gains {gains_text} ({time.time() - start:.0f} s)", flush=True)
            tmp = state_path.with_suffix(".tmp")
            with tmp.open("wb") as f:
                pickle.dump({"config": config, "search": search}, f)
            tmp.replace(state_path)
            write_curve(args.out / "curve.csv", search.curve)

    gains = gains_class.from_units(search.es.result.xfavorite)
    info = {"env_id": args.env_id, "env_kwargs": env_kwargs, "learner": "cmaes", "family": args.family, "seed": args.seed,
            "initialised_from": None if args.init_gains is None else str(args.init_gains),
            "trained_on": trained_on(args.env_id, env_kwargs),
            "budget": {"generations": search.generation, "episodes": search.episodes, "batch": args.batch,
                       "popsize": int(search.es.popsize), "wall_time_s": round(search.wall_s, 1),
                       "workers": args.workers},
            "libraries": library_versions()}
    save_gains(args.out / out_name, gains, **info)
    return {"gains": vars(gains), **info}


if __name__ == "__main__":
    main()
