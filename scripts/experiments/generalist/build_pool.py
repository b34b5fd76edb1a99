"""Build the generalist's performance contexts once, into the context store, so that every
training and evaluation process loads them (about 1.5 s each) instead of building them.

    PERCUSSION_GYM_CONTEXT_CACHE=runs/context_store \
        python scripts/experiments/generalist/build_pool.py --train 24 --test-performers 1000 1001 \
        --target-draws 4

Builds the suite env's train pool (``n_performances`` from ``suite_seed``, as
``PercussionGym/CaxixiSuite-v1`` draws it, on the newest window env) and the plain built-ins of the given test
performers in every style (the held-out set), each with its reference-state baselines.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import gymnasium as gym

import percussion_gym  # noqa: F401  (registers the ids)
from percussion_gym.demo.suite import draw_performances
from percussion_gym.demo.synthetic import BUILTIN_STYLES
from percussion_gym.envs import WINDOW_ID
from percussion_gym.envs.context_store import CACHE_VARIABLE
from percussion_gym.envs.seed_states import evaluation_target_seeds


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--train", type=int, default=24, help="train pool size (the suite env's n_performances)")
    p.add_argument("--suite-seed", type=int, default=0)
    p.add_argument("--test-performers", type=int, nargs="*", default=[1000, 1001])
    p.add_argument("--target-draws", type=int, default=0,
                   help="also build the test performances against evaluate.py's first N fresh target draws "
                        "(--seed 0), the draws an evaluation of them hears")
    args = p.parse_args(argv)
    if not os.environ.get(CACHE_VARIABLE):
        sys.exit(f"set {CACHE_VARIABLE}=DIR: without the store the contexts would be built and thrown away")
    jobs = [(q.spec, None) for q in draw_performances(args.train, "train", args.suite_seed)]
    tests = [f"builtin:{style}/{seed}" for seed in args.test_performers for style in sorted(BUILTIN_STYLES)]
    draws = [None, *evaluation_target_seeds(args.target_draws, 0)] if args.target_draws else [None]
    jobs += [(spec, draw) for spec in tests for draw in draws]
    for k, (spec, draw) in enumerate(jobs):
        start = time.perf_counter()
        env = gym.make(WINDOW_ID, demo=spec, **({} if draw is None else {"target_seed": draw}))
        env.reset(seed=0)
        env.close()
        heard = "" if draw is None else f" (target draw {draw})"
        print(f"[{k + 1}/{len(jobs)}] {spec}{heard}: {time.perf_counter() - start:.1f} s", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
