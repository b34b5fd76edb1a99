"""How much of the controller model's inversion sounds best, by controller: each window's
six inversion shares held at one value (the generalist with only its ``share`` gain), on a
few train seed states, the mean window similarity per share. This is what made v11 tell the
controller in the observation (envs/versions.py) and the generalist's shares a function of it.

    PYTHONPATH=. .venv/bin/python scripts/experiments/generalist/share_probe.py \\
        --demos builtin:samba/1000 builtin:tilt/1000 builtin:eighths/1000 \\
        --controllers servoj:125:0.05:1000 servoj:125:0.1:300 --shares 1 1.1 1.15 1.25 1.3 --states 3
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from agents.env_making import make_env
from agents.episodes import run_episodes
from agents.generalist_policy import GeneralistGains, generalist_policy
from percussion_gym.envs import WINDOW_ID
from percussion_gym.envs.seed_states import evaluation_states


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--demos", nargs="+", required=True)
    parser.add_argument("--controllers", nargs="+", required=True)
    parser.add_argument("--shares", nargs="+", type=float, required=True)
    parser.add_argument("--states", type=int, default=3, help="train seed states per cell")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    states = evaluation_states(args.states, args.seed, "train")
    rows = []
    for demo in args.demos:
        for controller in args.controllers:
            env = make_env(WINDOW_ID, {"demo": demo, "controller": controller, "seed_states": "train"})
            for share in args.shares:
                played = run_episodes(env, generalist_policy(env, GeneralistGains(share=share - 1.0)), args.states,
                                      args.seed, states)
                rows.append({"demo": demo, "controller": controller, "share": share,
                             "window_similarity": float(np.mean([r["similarity"] for r in played])),
                             "zero_action": float(np.mean([r["baseline_similarity"] for r in played])),
                             "ceiling": float(np.mean([r["ceiling_similarity"] for r in played])), "states": states})
                print(json.dumps(rows[-1]), flush=True)
            env.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
