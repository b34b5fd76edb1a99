"""How much of a window-mode advantage is noise from the seeds' chaos, per discount.

Plays the zero action from every seed state of the env's pool and takes, for every
window, the spread of its similarity across the states: the reward noise that no
action controls. With a value function that knows the window but not the seeds'
state (the chaos is not observable), the GAE advantage of window i carries the noise
sum_k (gamma lambda)^k eps_{i+k}; its spread across states is measured here for each
(gamma, lambda). gamma 0 leaves only the window's own noise.

Run:  .venv/bin/python scripts/experiments/reward_noise/reward_noise.py --env-id PercussionGym/CaxixiRefine-v3 \\
          PercussionGym/CaxixiRefine-v2 --env-kwargs demo=builtin:samba --out docs/results/reward_noise.md
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from agents.env_making import make_env, parse_env_kwargs  # noqa: E402
from percussion_gym.envs import WINDOW_ID  # noqa: E402
from percussion_gym.envs.performance import baseline  # noqa: E402
from scripts.common import write_document  # noqa: E402

DISCOUNTS = ((0.0, 0.9), (0.5, 0.9), (0.93, 0.9), (0.99, 0.95))  # (gamma, gae_lambda); 0.93/0.9 is v2's


def zero_action_rewards(env) -> np.ndarray:
    """(seed states, windows) similarity of the zero action."""
    raw = env.unwrapped
    return np.array([[w.similarity for w in baseline(raw.context, raw.model, s, lead_in_s=raw.config.lead_in_s,
                                                     accel_limit_scale=raw.config.accel_limit_scale).windows]
                     for s in range(raw.config.n_seed_states)])


def advantage_noise(rewards: np.ndarray, gamma: float, lam: float) -> float:
    """RMS over windows of the across-state std of sum_k (gamma lam)^k eps_{i+k}."""
    eps = rewards - rewards.mean(axis=0)
    n = eps.shape[1]
    weights = (gamma * lam) ** np.arange(n)
    noise = np.array([eps[:, i:] @ weights[: n - i] for i in range(n)]).T  # (states, windows)
    return float(np.sqrt(np.mean(noise.std(axis=0) ** 2)))


def section(env_id: str, env_kwargs: list[str]) -> list[str]:
    """The markdown section of one env id."""
    env = make_env(env_id, parse_env_kwargs(env_kwargs))
    if env.unwrapped.mode != "window":
        raise SystemExit(f"{env_id}: reward noise is measured in window mode")
    rewards = zero_action_rewards(env)
    env.close()
    spread = rewards.std(axis=0)
    lines = [f"## {env_id} ({' '.join(env_kwargs)})", "",
             f"Zero action from each of the {rewards.shape[0]} seed states, {rewards.shape[1]} windows. "
             f"Window similarity: mean {rewards.mean():.3f}; its std across seed states per window: "
             f"mean {spread.mean():.3f}, max {spread.max():.3f}. An episode's mean similarity: "
             f"std {rewards.mean(axis=1).std():.3f} across states.", "",
             "| gamma | gae_lambda | advantage noise (similarity units) | × the window's own |",
             "|---:|---:|---:|---:|"]
    own = advantage_noise(rewards, 0.0, 0.0)
    for gamma, lam in DISCOUNTS:
        noise = advantage_noise(rewards, gamma, lam)
        lines.append(f"| {gamma} | {lam} | {noise:.3f} | {noise / own:.2f} |")
    return lines + [""]


def main(argv: list[str] | None = None) -> str:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env-id", nargs="+", default=[WINDOW_ID])
    p.add_argument("--env-kwargs", nargs="*", default=["demo=builtin:samba"], metavar="KEY=VALUE")
    p.add_argument("--out", type=Path, help="write the tables here (markdown)")
    args = p.parse_args(argv)
    lines = ["# Reward noise from the seeds' chaos", "", __doc__.split("\n\n")[1].replace("\n", " "), ""]
    for env_id in args.env_id:
        lines += section(env_id, args.env_kwargs)
    lines += [f"Command: `.venv/bin/python scripts/experiments/reward_noise/reward_noise.py --env-id {' '.join(args.env_id)} "
              f"--env-kwargs {' '.join(args.env_kwargs)}" + (f" --out {args.out}`" if args.out else "`"), ""]
    text = "\n".join(lines)
    write_document(args.out, text)
    return text


if __name__ == "__main__":
    main()
