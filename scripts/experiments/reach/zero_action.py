"""The reach table's zero-action rows (docs/results/reach.md): how each held-out performer
sounds when the UR3 plays the baseline program on v6 and on v7, and that program's
limit ratios and torque use.

Per performance and version: the zero action's episodes from ``--episodes`` test seed
states (drawn from ``--seed`` as agents/evaluate.py draws them), each heard against a
fresh target draw (``--targets`` draws, states spread over them as evaluate.py does),
window and clip similarity with 95 % bootstrap intervals over the states, the ceiling,
and the played program's max speed and acceleration ratios (the env's limits) and
torque peak. One JSON line per row, and a Markdown table with ``--markdown``.

    .venv/bin/python scripts/experiments/reach/zero_action.py --performances builtin:tilt/1000 \\
        --versions 6 7 --episodes 16 --targets 4 --json-out runs/reach_zero.jsonl
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from percussion_gym.envs import versioned_id
from percussion_gym.envs.seed_states import evaluation_states, evaluation_target_seeds
from percussion_gym.robot import limits, ur3

STYLES = ("samba", "tilt", "eighths")
PERFORMERS = (1000, 1001)


def mean_ci(values, rng, n_boot: int = 2000) -> tuple[float, list[float]]:
    values = np.asarray(values, dtype=np.float64)
    boots = rng.choice(values, size=(n_boot, values.size), replace=True).mean(axis=1)
    return float(values.mean()), [float(np.percentile(boots, 2.5)), float(np.percentile(boots, 97.5))]


def row(spec: str, version: int, episodes: int, targets: int, seed: int) -> dict:
    import gymnasium as gym

    clock = time.perf_counter()
    states = evaluation_states(episodes, seed, "test")
    target_seeds = evaluation_target_seeds(targets, seed)  # fresh draws, as agents/evaluate.py spreads states
    draws = [[] for _ in range(targets)]
    for k, state in enumerate(states):
        draws[k % targets].append(state)
    window, clip, ceiling, speed, accel, torque, saturated = [], [], [], [], [], [], []
    window_ceiling, played_states, played_draws = [], [], []
    for draw, chunk in enumerate(draws):
        env = gym.make(versioned_id("CaxixiRefine", version), demo=spec, seed_states="test", target_seed=target_seeds[draw],
                       disable_env_checker=True)
        raw = env.unwrapped
        a_max = raw.config.accel_limit_scale * np.asarray(ur3.PLAYING_ACCEL_LIMIT_RAD_S2)
        for state in chunk:
            env.reset(seed=seed, options={"seed_state": int(state)})
            done, sims, ceilings = False, [], []
            while not done:
                _, _, terminated, truncated, info = env.step(np.zeros(env.action_space.shape, np.float32))
                done = terminated or truncated
                sims.append(info["similarity"])
                ceilings.append(info["ceiling_similarity"])
                torque.append(info["max_torque_ratio"])
                saturated.append(info["torque_saturated_fraction"])
            window.append(float(np.mean(sims)))
            clip.append(float(info["clip_similarity"]))
            ceiling.append(float(info["clip_ceiling_similarity"]))
            window_ceiling.append(float(np.mean(ceilings)))
            played_states.append(int(state))
            played_draws.append(int(target_seeds[draw]))
            program = raw.played_program()
            v, a = limits.limit_ratios(program.t_s, program.q_rad, ur3.MAX_JOINT_SPEED_RAD_S, a_max)
            speed.append(v)
            accel.append(a)
        env.close()
    rng = np.random.default_rng(seed)
    w, w_ci = mean_ci(window, rng)
    c, c_ci = mean_ci(clip, rng)
    return {"performance": spec, "version": version, "episodes": episodes, "targets": targets,
            "window_similarity": w, "window_similarity_ci95": w_ci, "clip_similarity": c, "clip_similarity_ci95": c_ci,
            "clip_ceiling": float(np.mean(ceiling)), "max_velocity_ratio": float(max(speed)),
            "max_acceleration_ratio": float(max(accel)), "max_torque_ratio": float(max(torque)),
            "torque_saturated_fraction": float(np.mean(saturated)), "wall_time_s": time.perf_counter() - clock,
            # per state, in play order (paired across versions: scripts/experiments/reach/version_gain.py)
            "per_state": {"state": played_states, "target_seed": played_draws, "window": window, "clip": clip,
                          "window_ceiling": window_ceiling, "clip_ceiling": ceiling}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--performances", nargs="*",
                        default=[f"builtin:{s}/{p}" for s in STYLES for p in PERFORMERS])
    parser.add_argument("--versions", type=int, nargs="*", default=[6, 7])
    parser.add_argument("--episodes", type=int, default=16)
    parser.add_argument("--targets", type=int, default=4)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json-out", default=None, help="append one JSON line per row to this file")
    args = parser.parse_args()
    for spec in args.performances:
        for version in args.versions:
            result = row(spec, version, args.episodes, args.targets, args.seed)
            line = json.dumps(result)
            print(line, flush=True)
            if args.json_out:
                with open(args.json_out, "a") as handle:
                    handle.write(line + "\n")


if __name__ == "__main__":
    main()
