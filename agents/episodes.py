"""Playing episodes by the env's *info contract*: every step's ``info`` carries
``similarity``, ``baseline_similarity``, ``ceiling_similarity`` and ``sim_unstable``; an
episode's score S is their mean over its steps."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from agents.policies import Policy

INFO_KEYS = ("similarity", "baseline_similarity", "ceiling_similarity", "sim_unstable")


# optional, on an episode's last step: the whole piece scored as one clip (full mode's scale)
CLIP_KEYS = ("clip_similarity", "clip_baseline_similarity", "clip_ceiling_similarity")


def contract_value(info: dict[str, Any], key: str) -> Any:
    """Read one info-contract key, failing clearly if the env does not provide it."""
    if key not in info:
        raise SystemExit(f"env info lacks {key!r}: the agents need {', '.join(INFO_KEYS)}")
    return info[key]


def run_episode(env: gym.Env, policy: Policy, seed: int | None, seed_state: int | None = None) -> dict[str, float]:
    """One episode from ``reset(seed=seed)`` (on the seeds' starting state ``seed_state``
    when given): step-mean similarity, baseline, ceiling, torque use."""
    options = None if seed_state is None else {"seed_state": int(seed_state)}
    obs, _ = env.reset(seed=seed, options=options)
    sims, bases, ceils, unstable = [], [], [], 0
    torque, saturated = [], []
    done = False
    while not done:
        obs, _reward, terminated, truncated, info = env.step(policy(obs))
        sims.append(float(contract_value(info, "similarity")))
        bases.append(float(contract_value(info, "baseline_similarity")))
        ceils.append(float(contract_value(info, "ceiling_similarity")))
        unstable += bool(contract_value(info, "sim_unstable"))
        torque.append(float(info.get("max_torque_ratio", math.nan)))
        saturated.append(float(info.get("torque_saturated_fraction", math.nan)))
        done = terminated or truncated
    record = {
        "similarity": float(np.mean(sims)),
        "baseline_similarity": float(np.mean(bases)),
        "ceiling_similarity": float(np.mean(ceils)),
        "steps": len(sims),
        "unstable_steps": unstable,
        "seed": seed,
        "seed_state": seed_state,
    }
    if all(math.isfinite(v) for v in torque + saturated):  # optional: how hard the motors worked
        record.update(max_torque_ratio=float(np.max(torque)), torque_saturated_fraction=float(np.mean(saturated)))
    record.update({key: float(info[key]) for key in CLIP_KEYS if key in info})  # optional: whole-clip scores
    return record


def run_episodes(env: gym.Env, policy: Policy, episodes: int, seed: int,
                 seed_states: Sequence[int] | None = None) -> list[dict[str, float]]:
    """``episodes`` episodes; episode i resets with seed ``seed + i`` (and, when given,
    on the seeds' starting state ``seed_states[i]``).

    Every policy evaluated with the same ``seed`` and ``seed_states`` hears the same
    seed states, so their scores are paired.
    """
    if seed_states is not None and len(seed_states) < episodes:
        raise ValueError(f"{episodes} episodes need as many seed states, got {len(seed_states)}")
    return [run_episode(env, policy, seed + i, None if seed_states is None else seed_states[i])
            for i in range(episodes)]
