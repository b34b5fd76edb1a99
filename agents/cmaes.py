"""CMA-ES over the full-mode action vector, with a random-search control at the same budget.

Only for envs whose episodes are one step (``PercussionGym/CaxixiRefineFull-v5``):
one fitness evaluation = one ``reset(seed=s)`` + one ``step(x)`` on a fresh seed state
of the train split, fitness = -info["similarity"]. Reset seeds are drawn from a
generator seeded with ``--seed``, so each evaluation hears fresh noise (the optimiser
cannot overfit one seed state). The search starts at the zero action (the demonstration).

Bounds: the action box [-1, 1] is enforced with the ``cma`` package's own
``bounds`` option (its BoundTransform keeps every candidate inside the box);
candidates are additionally ``np.clip``-ed to the action space as a safeguard.

CMA-ES's answer is its distribution mean (``xfavorite``), not the best single
evaluation: under the seeds' noise the best of many noisy scores is mostly luck.
Random search draws uniform actions from the (seeded) action space and keeps the
best. Both stop when ``--budget`` env steps are spent (a last partial CMA-ES
generation is evaluated but not told). A one-step probe with the zero action,
used to check the episode length, is not counted in the budget. ``--snapshots``
keeps CMA-ES's mean at smaller budgets too, for curves at equal simulated windows.

``--per-window`` (what ``refine`` uses on v7): one CMA-ES per window over that window's
block of the action (v7's full-mode action is 10 bumps x 6 dofs per window, window by window),
all sampled together; each episode plays one candidate of every window's search and each
search is told its own window's similarity (``CaxixiRefine.last_window_similarities``). The
credit goes where the sound was made, and a 60-dim search gets about 18 generations in 300
episodes where one 1,200-dim search gets 12: on tilt/1000 clip G 0.27 [0.23, 0.31] against
0.11 (docs/results/reach.md). A window's sound also depends a little on the windows before it
(the seeds' state, the join), which each search hears as noise. ``--shared-state`` plays all
of a generation's episodes on one fresh seed state, so they are ranked on the same seeds.

A long search resumes: after every CMA-ES generation and random-search batch the
search's whole state (the optimiser, every random stream, the curve, the snapshots)
goes to ``DIR/search_state.pkl``. ``--resume`` continues from it, up to a ``--budget``
that may be larger than the first run's, with the numbers an uninterrupted run would
give; the other arguments must be the first run's. A partial last generation or batch
is evaluated but not saved, so a resumed run replays it in full. (On the full-mode
samba env the state is about 95 MB, mostly CMA-ES's 2,403² covariance and its
eigenbasis; it is written every generation, a fraction of a second.)

Writes ``DIR/curve.csv`` (method, env_steps, best_similarity, mean_similarity:
best so far and mean of the latest batch of ``popsize`` evaluations),
``DIR/best_action.npy`` (CMA-ES's mean), ``DIR/cmaes_mean_<N>.npy`` (snapshots),
``DIR/random_best_action.npy`` and ``DIR/result.json``. The answers are evaluated as
evaluate.py does: on ``--eval-episodes`` distinct test seed states drawn from
``--eval-seed`` (the same states as ``evaluate.py --seed`` with that value), each
paired with the zero action on the same states, G with 95 % intervals.

Usage::

    python agents/cmaes.py --env-id PercussionGym/CaxixiRefineFull-v5 \\
        --env-kwargs demo=builtin:samba --budget 750 --snapshots 250,500 --seed 0 \\
        --out runs/cmaes_samba --json
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import pickle
import time
from pathlib import Path
from typing import Any

import numpy as np

from agents.env_making import make_env, parse_env_kwargs
from agents.env_pools import make_pool, one_step_similarity
from agents.episodes import run_episodes
from agents.policies import constant_policy, zero_policy
from agents.reporting import emit, report
from agents.run_dirs import claim_run_dir, out_dir, remove_artefacts
from agents.scores import paired_summary
from percussion_gym.envs import FULL_ID
from percussion_gym.envs.seed_states import evaluation_states
from percussion_gym.fileio import atomic_output, save_atomically, write_text_atomic

METHODS = ("cmaes", "random_search")
ANSWERS = {  # what each method's answer (the action evaluated on the test states) is
    "cmaes": "CMA-ES distribution mean (xfavorite)",
    "random_search": "the best action found (one noisy evaluation each)",
}


class Evaluator:
    """Counts env steps; each evaluation is one fresh-seeded reset + step returning the
    similarity. With a ``pool`` (:class:`agents.env_pools.EnvPool`) a batch runs over its
    workers; the reset seeds are drawn here, in order, so the numbers do not depend on it."""

    def __init__(self, env, seed: int, pool=None, shared_state: bool = False):
        self.env = env
        self.rng = np.random.default_rng(seed)
        self.steps = 0
        self.pool = pool
        self.shared_state = shared_state  # one seed for a whole batch: its members are ranked on the same state
        low, high = env.action_space.low, env.action_space.high
        self.clip = lambda x: np.clip(np.asarray(x, dtype=np.float32), low, high)

    def __call__(self, action: np.ndarray) -> float:
        return self.many([action])[0]

    def many(self, actions, per_window: bool = False) -> list:
        """The similarities of a batch of actions, each on its own fresh seed (``shared_state``:
        all on one fresh seed); ``per_window``: each one's window similarities (arrays)."""
        if self.shared_state:
            seeds = [int(self.rng.integers(2**31 - 1))] * len(actions)
        else:
            seeds = [int(self.rng.integers(2**31 - 1)) for _ in actions]
        clipped = [self.clip(a) for a in actions]
        self.steps += len(clipped)
        if self.pool is None:
            return [one_step_similarity(self.env, s, a, per_window) for s, a in zip(seeds, clipped)]
        return self.pool.map(seeds, clipped, per_window)

    def state(self) -> dict[str, Any]:
        """Where the fitness stream is (for a resumable search)."""
        return {"steps": self.steps, "rng": self.rng.bit_generator.state}

    def restore(self, saved: dict[str, Any]) -> None:
        self.steps, self.rng.bit_generator.state = saved["steps"], saved["rng"]


class SearchState:
    """The resumable state of a search in ``path``: per method, what its loop needs to go on.

    ``config`` (every argument but the budget) must match the saved run's on resume.
    Writes are atomic (a temporary file of its own beside it, then ``os.replace``), so a
    process killed mid-write leaves the previous state and two processes never share one."""

    def __init__(self, path: Path, config: dict[str, Any], resume: bool):
        self.path, self.config, self.methods = path, config, {}
        if resume:
            if not path.is_file():
                raise SystemExit(f"--resume: no search state {path} (a run writes it after its first generation)")
            with path.open("rb") as fh:
                saved = pickle.load(fh)
            if saved["config"] != config:
                changed = sorted(k for k in set(config) | set(saved["config"])
                                 if saved["config"].get(k) != config.get(k))
                raise SystemExit(f"--resume: {path} was saved with other arguments ({', '.join(changed)}); "
                                 "only --budget, --snapshots and the evaluation's may change")
            self.methods = saved["methods"]

    def get(self, method: str) -> dict[str, Any] | None:
        return pickle.loads(self.methods[method]) if method in self.methods else None

    def save(self, method: str, state: dict[str, Any]) -> None:
        # pickled now: the loop goes on mutating the optimiser and the curve, and a later
        # save of the other method must not store their state after a partial generation
        self.methods[method] = pickle.dumps(state, protocol=pickle.HIGHEST_PROTOCOL)
        with atomic_output(self.path) as fh:
            pickle.dump({"config": self.config, "methods": self.methods}, fh, protocol=pickle.HIGHEST_PROTOCOL)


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


def run_cmaes(evaluate: Evaluator, dim: int, budget: int, sigma0: float, popsize: int | None, seed: int,
              snapshots: tuple[int, ...] = (), state: SearchState | None = None, on_generation=None,
              ) -> tuple[np.ndarray, float, list[tuple], int, dict[int, np.ndarray]]:
    """CMA-ES from the zero action until ``budget`` evaluations; returns its final mean,
    the best single evaluation's similarity, the curve, the popsize and the means at
    the first generation boundary at or past each of ``snapshots`` (env steps).
    With ``state``, it goes on from the saved generation and saves after each one
    (cma samples from numpy's global generator, so that is saved too). ``on_generation(steps,
    mean similarity)`` is called after each generation (progress)."""
    return _run_searches(evaluate, dim, 1, budget, sigma0, popsize, seed, snapshots, state, on_generation)


def run_windowed_cmaes(evaluate: Evaluator, n_windows: int, budget: int, sigma0: float, popsize: int | None,
                       seed: int, snapshots: tuple[int, ...] = (), state: SearchState | None = None,
                       on_generation=None, x0: np.ndarray | None = None,
                       ) -> tuple[np.ndarray, float, list[tuple], int, dict[int, np.ndarray]]:
    """One CMA-ES per window over that window's block of the action (a full-mode action whose
    coefficients are window by window, as v7's basis is), all sampled together: each episode
    plays one candidate of every window's search, and each window's search is told its own
    window's similarity. Credit goes where the sound was made, and a 60-dim search gets about
    18 generations in 300 episodes where one 1,200-dim search gets 12. Returns as
    :func:`run_cmaes` (the answer is the windows' means side by side; the best similarity is the
    best clip's). ``x0``: the whole action the searches start from (default the zero action)."""
    dim = int(np.prod(evaluate.env.action_space.shape))
    if dim % n_windows:
        raise SystemExit(f"the action's {dim} values do not split into {n_windows} windows")
    return _run_searches(evaluate, dim, n_windows, budget, sigma0, popsize, seed, snapshots, state, on_generation, x0)


def _run_searches(evaluate: Evaluator, dim: int, n_blocks: int, budget: int, sigma0: float, popsize: int | None,
                  seed: int, snapshots: tuple[int, ...], state: SearchState | None, on_generation, x0=None,
                  ) -> tuple[np.ndarray, float, list[tuple], int, dict[int, np.ndarray]]:
    """``n_blocks`` CMA-ES side by side over consecutive blocks of the action: one (told the
    similarity) for :func:`run_cmaes`, one per window (each told its window's) for
    :func:`run_windowed_cmaes`."""
    import cma

    per_window = n_blocks > 1
    saved = state.get("cmaes") if state else None
    if saved is None:
        opts = {"bounds": [-1.0, 1.0], "verbose": -9, "CMA_diagonal": False}
        if popsize:
            opts["popsize"] = popsize
        start = np.zeros((n_blocks, dim // n_blocks)) if x0 is None else np.asarray(x0, dtype=float).reshape(n_blocks, -1)
        searches = [cma.CMAEvolutionStrategy(start[i], sigma0, {**opts, "seed": seed + 1 + i}) for i in range(n_blocks)]
        best_sim, curve, kept = -np.inf, [], {}
    else:
        searches, best_sim, curve, kept = saved["es"], saved["best_sim"], saved["curve"], saved["kept"]
        searches = searches if isinstance(searches, list) else [searches]  # one search's state: its optimiser
        evaluate.restore(saved)
        np.random.set_state(saved["np_random"])
    size = searches[0].popsize
    pending = sorted(int(n) for n in snapshots if evaluate.steps < int(n) < budget and int(n) not in kept)

    def mean_action() -> np.ndarray:
        return np.concatenate([np.asarray(es.result.xfavorite, dtype=float) for es in searches])

    while evaluate.steps < budget:
        blocks = [es.ask() for es in searches]  # per search, size candidates
        n = min(size, budget - evaluate.steps)
        xs = [np.concatenate([candidates[k] for candidates in blocks]) for k in range(n)]
        scores = evaluate.many(xs, per_window=per_window)
        clips = [clip for clip, _ in scores] if per_window else scores
        fitness = [windows for _, windows in scores] if per_window else [[sim] for sim in scores]
        best_sim = max(best_sim, max(clips))
        curve.append(("cmaes", evaluate.steps, best_sim, float(np.mean(clips))))
        if on_generation is not None:
            on_generation(evaluate.steps, float(np.mean(clips)))
        if n == size:
            for b, es in enumerate(searches):
                es.tell(blocks[b], [-f[b] for f in fitness])
        while pending and evaluate.steps >= pending[0]:
            kept[pending.pop(0)] = mean_action()
        if state and n == size:
            state.save("cmaes", {**evaluate.state(), "es": searches if per_window else searches[0],
                                 "best_sim": best_sim, "curve": curve, "kept": kept,
                                 "np_random": np.random.get_state()})
    return mean_action(), best_sim, curve, size, kept


def run_random_search(evaluate: Evaluator, space, budget: int, batch: int,
                      state: SearchState | None = None) -> tuple[np.ndarray, float, list[tuple]]:
    """Uniform random actions until ``budget``; best kept; curve logged every ``batch``
    steps. With ``state``, it goes on from the saved batch and saves after each one."""
    saved = state.get("random_search") if state else None
    if saved is None:
        best_x, best_sim, curve = np.zeros(space.shape), -np.inf, []
    else:
        best_x, best_sim, curve = saved["best_x"], saved["best_sim"], saved["curve"]
        evaluate.restore(saved)
        space.np_random.bit_generator.state = saved["space_rng"]
    while evaluate.steps < budget:
        n = min(batch, budget - evaluate.steps)
        xs = [space.sample() for _ in range(n)]
        sims = evaluate.many(xs)
        i = int(np.argmax(sims))
        if sims[i] > best_sim:
            best_x, best_sim = np.asarray(xs[i], dtype=float), sims[i]
        curve.append(("random_search", evaluate.steps, best_sim, float(np.mean(sims))))
        if state and n == batch:
            state.save("random_search", {**evaluate.state(), "best_x": best_x, "best_sim": best_sim, "curve": curve,
                                         "space_rng": space.np_random.bit_generator.state})
    return best_x, best_sim, curve


def generation_line(budget: int, start: float):
    """A progress line per CMA-ES generation on stderr (the JSON report goes to stdout)."""
    import sys

    def line(steps: int, mean: float) -> None:
        print(f"  CMA-ES: {steps}/{budget} episodes, population mean similarity {mean:.3f}, "
              f"{time.time() - start:.0f} s", file=sys.stderr, flush=True)
    return line


def default_popsize(dim: int) -> int:
    """cma's default population size, 4 + floor(3 ln dim); random search logs in batches of it."""
    return 4 + int(3 * math.log(dim))


def choose_methods(text: str, no_random_search: bool) -> tuple[str, ...]:
    """Validate ``--methods`` (``--no-random-search`` drops random search)."""
    names = tuple(dict.fromkeys(n.strip() for n in text.split(",") if n.strip()))
    bad = [n for n in names if n not in METHODS]
    if bad or not names:
        raise SystemExit(f"--methods: unknown {bad or text!r}; choose from {','.join(METHODS)}")
    if no_random_search:
        names = tuple(n for n in names if n != "random_search")
    if not names:
        raise SystemExit("--no-random-search leaves no method to run")
    return names


def write_curve(path: Path, rows: list[tuple]) -> None:
    """The learning curves of both methods as CSV (atomically)."""
    text = io.StringIO(newline="")
    w = csv.writer(text)
    w.writerow(["method", "env_steps", "best_similarity", "mean_similarity"])
    for method, steps, best, mean in rows:
        w.writerow([method, steps, f"{best:.6f}", f"{mean:.6f}"])
    write_text_atomic(path, text.getvalue())


def search_artefacts(out: Path) -> list[str]:
    """What a search writes into ``out`` (a fresh search refuses a folder holding any)."""
    fixed = ["search_state.pkl", "result.json", "curve.csv", "best_action.npy", "random_best_action.npy"]
    return fixed + sorted(p.name for p in out.glob("cmaes_mean_*.npy"))


def save_action(path: Path, action: np.ndarray) -> None:
    """An answer as float32 ``.npy``, atomically."""
    save_atomically(path, lambda tmp: np.save(tmp, action.astype(np.float32)))


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env-id", default=FULL_ID)
    p.add_argument("--env-kwargs", nargs="*", default=[], metavar="KEY=VALUE")
    p.add_argument("--budget", type=int, default=400, help="env steps per method")
    p.add_argument("--sigma0", type=float, default=0.3)
    p.add_argument("--popsize", type=int, help="default: cma's 4 + 3 ln(dim)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--per-window", action="store_true",
                   help="one CMA-ES per window, each told its own window's similarity (actions with a window basis)")
    p.add_argument("--shared-state", action="store_true",
                   help="all of a generation's episodes on one fresh seed state (ranked on the same seeds)")
    p.add_argument("--snapshots", default="", help="comma list of env steps at which to keep CMA-ES's mean too")
    p.add_argument("--eval-episodes", type=int, default=16, help="distinct test seed states for the evaluation")
    p.add_argument("--eval-seed", type=int, default=0, help="draws the test states (as evaluate.py --seed)")
    p.add_argument("--methods", default="cmaes,random_search",
                   help="comma list of cmaes, random_search (each gets the whole --budget)")
    p.add_argument("--no-random-search", action="store_true", help="same as --methods cmaes")
    p.add_argument("--backend", choices=("serial", "process", "ray"), default="serial",
                   help="where a population's episodes run (the numbers are the serial ones for any choice)")
    p.add_argument("--workers", type=int, default=2, help="--backend process / ray: workers (default 2)")
    p.add_argument("--address", help="--backend ray: the Ray cluster to join (default: a local Ray)")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--resume", action="store_true",
                   help="continue from DIR/search_state.pkl (saved after every generation / batch) up to --budget")
    p.add_argument("--overwrite", action="store_true", help="replace the search --out holds (else a fresh one refuses)")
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
    try:
        snapshots = tuple(int(n) for n in args.snapshots.split(",") if n.strip())
    except ValueError:
        raise SystemExit(f"--snapshots: expected a comma list of env steps, got {args.snapshots!r}") from None
    methods = choose_methods(args.methods, args.no_random_search)
    env_kwargs = parse_env_kwargs(args.env_kwargs)
    if env_kwargs.get("seed_states", "train") != "train":
        raise SystemExit("--env-kwargs seed_states: the search runs on the train split (the evaluation on test)")
    out: Path = out_dir(args.out)
    replaced = claim_run_dir(out, search_artefacts(out), resume=args.resume, overwrite=args.overwrite, what="search")
    env = make_env(args.env_id, {**env_kwargs, "seed_states": "train"})
    test_env = make_env(args.env_id, {**env_kwargs, "seed_states": "test"})
    states = evaluation_states(args.eval_episodes, args.eval_seed, "test")
    config = {"env_id": args.env_id, "env_kwargs": env_kwargs, "sigma0": args.sigma0, "popsize": args.popsize,
              "seed": args.seed, "methods": list(methods),
              # only when set, so that a search saved before these options existed still resumes
              **{k: True for k in ("per_window", "shared_state") if getattr(args, k)}}
    state = SearchState(out / "search_state.pkl", config, args.resume)
    pool = make_pool(args.backend, args.env_id, {**env_kwargs, "seed_states": "train"}, args.workers, args.address)
    try:
        remove_artefacts(replaced)  # --overwrite: the old search goes once the new one is ready to write
        check_one_step(env, args.env_id, args.seed)
        dim = int(np.prod(env.action_space.shape))
        start = time.time()
        cma_x, cma_curve, kept, cma_eval = None, [], {}, None
        popsize = args.popsize or default_popsize(dim)
        if "cmaes" in methods:
            cma_eval = Evaluator(env, args.seed, pool, shared_state=args.shared_state)
            if args.per_window:
                cma_x, cma_sim, cma_curve, popsize, kept = run_windowed_cmaes(
                    cma_eval, env.unwrapped.n_windows, args.budget, args.sigma0, args.popsize, args.seed,
                    snapshots, state, on_generation=generation_line(args.budget, start))
            else:
                cma_x, cma_sim, cma_curve, popsize, kept = run_cmaes(cma_eval, dim, args.budget, args.sigma0,
                                                                     args.popsize, args.seed, snapshots, state,
                                                                     on_generation=generation_line(args.budget, start))
        rs_x, rs_curve, rs_eval = None, [], None
        if "random_search" in methods:
            space = env.action_space.__class__(env.action_space.low, env.action_space.high,
                                               dtype=env.action_space.dtype)
            space.seed(args.seed)
            rs_eval = Evaluator(env, args.seed, pool)  # same fitness seed stream as CMA-ES
            rs_x, rs_sim, rs_curve = run_random_search(rs_eval, space, args.budget, popsize, state)
        wall = time.time() - start

        shape = env.action_space.shape

        def played(action):
            return run_episodes(test_env, constant_policy(action.reshape(shape)), len(states), args.eval_seed, states)

        zero = run_episodes(test_env, zero_policy(test_env), len(states), args.eval_seed, states)
        policies = {"zero": paired_summary(zero, zero, args.eval_seed)}
        for steps, mean in sorted(kept.items()):
            policies[f"cmaes@{steps}"] = paired_summary(played(mean), zero, args.eval_seed, optimisation_env_steps=steps)
        if cma_x is not None:
            policies["cmaes"] = paired_summary(played(cma_x), zero, args.eval_seed,
                                               optimisation_env_steps=cma_eval.steps,
                                               optimisation_best_similarity=cma_sim)
        if rs_x is not None:
            policies["random_search"] = paired_summary(played(rs_x), zero, args.eval_seed,
                                                       optimisation_env_steps=rs_eval.steps,
                                                       optimisation_best_similarity=rs_sim)
    finally:
        env.close()
        test_env.close()
        if pool is not None:
            pool.close()

    out.mkdir(parents=True, exist_ok=True)
    write_curve(out / "curve.csv", cma_curve + rs_curve)
    if cma_x is not None:
        save_action(out / "best_action.npy", cma_x.reshape(shape))
    for steps, mean in kept.items():
        save_action(out / f"cmaes_mean_{steps}.npy", mean.reshape(shape))
    if rs_x is not None:
        save_action(out / "random_best_action.npy", rs_x.reshape(shape))
    result = report(args.env_id, env_kwargs, args.eval_episodes, policies, split="test", seed_states=states)
    result["search"] = {
        "methods": list(methods), "budget": args.budget, "sigma0": args.sigma0, "popsize": popsize, "seed": args.seed,
        "per_window": args.per_window, "shared_state": args.shared_state,
        "eval_seed": args.eval_seed, "split": "train", "answers": {name: ANSWERS[name] for name in methods},
        "bounds": "cma BoundTransform [-1, 1] + clip", "wall_time_s": round(wall, 3), "resumed": bool(args.resume),
        "backend": args.backend, "workers": 1 if args.backend == "serial" else args.workers,
    }
    write_text_atomic(out / "result.json", json.dumps(result, indent=2))
    emit(result, args.json)
    return result


if __name__ == "__main__":
    main()
