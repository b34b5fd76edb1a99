"""Exported programs played on the twin and heard through several microphones: the similarity
and its four terms per program and microphone (docs/results/playing.md, "What the twin's
microphone takes away"). Play k of every program and microphone draws the same seeds.

    PERCUSSION_GYM_CONTEXT_CACHE=runs/context_store_v11 OPENBLAS_NUM_THREADS=1 PYTHONPATH=. .venv/bin/python \\
        scripts/experiments/playing/twin_hearing.py --demo builtin:samba/1001 --plays 3 \\
        --twin-sound docs/results/playing/twin_sound.json \\
        --programs runs/playing/samba_1001_surface/programs/recalibrated_trajectory.csv \\
        --out docs/results/playing/twin_hearing.json
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

CONTROLLER = "scripts/experiments/playing/twin_in_loop.py"


def microphones(twin_sound: str) -> dict[str, dict]:
    """The microphones compared: the project's synthesis bare, with the twin's room tone and
    latency, and the twin's own sound (open_robot's options)."""
    return {"synthesis, silent, no latency": {"twin_noise_dbfs": None, "twin_latency_s": 0.0},
            "synthesis, -80 dBFS room tone, 50 ms latency": {},
            "the twin's sound": {"twin_sound": twin_sound}}


def hear_programs(demo: str, programs: list[str], twin_sound: str, plays: int) -> list[dict]:
    import gymnasium as gym

    import percussion_gym.envs  # noqa: F401
    from percussion_gym.jobs.play import heard, open_robot
    from percussion_gym.playing.program_file import read_program

    env = gym.make("PercussionGym/CaxixiRefine-v11", demo=demo)
    target = env.unwrapped.context.target
    env.close()
    rows = []
    for path in programs:
        program = read_program(path)
        for name, options in microphones(twin_sound).items():
            arm = open_robot(f"twin:{CONTROLLER}", **options)
            scores = []
            for k in range(plays):
                arm.plays = k
                scores.append(heard(arm.play(program), program, target)["score"])
            terms = {t: float(np.mean([s["terms"][t] for s in scores])) for t in scores[0]["terms"]}
            rows.append({"program": path, "microphone": name, "plays": plays,
                         "similarity": float(np.mean([s["similarity"] for s in scores])),
                         "per_play": [s["similarity"] for s in scores], "terms": terms})
            print(f"{Path(path).stem:>28s} | {name:44s} | {rows[-1]['similarity']:.3f} | "
                  + " ".join(f"{t} {v:.2f}" for t, v in terms.items()), flush=True)
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--demo", required=True)
    parser.add_argument("--programs", nargs="+", required=True, help="exported CSVs (with their sidecars)")
    parser.add_argument("--twin-sound", required=True)
    parser.add_argument("--plays", type=int, default=3)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--overwrite", action="store_true", help="replace an --out that exists")
    args = parser.parse_args(argv)
    if args.out.exists() and not args.overwrite:
        raise SystemExit(f"{args.out} exists: pass --overwrite to replace it")
    from percussion_gym.fileio import write_text_atomic

    rows = hear_programs(args.demo, args.programs, args.twin_sound, args.plays)
    write_text_atomic(args.out, json.dumps({"demo": args.demo, "controller": CONTROLLER, "rows": rows}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
