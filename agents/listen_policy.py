"""Listen to a trained policy: one episode with the zero action (the baseline) and one
with the policy, on the same seed state; writes baseline.wav, refined.wav, target.wav
(the target's first render) and a spectrogram/onset comparison PNG, and prints the mean
similarity terms of both. For a built-in demo (``builtin:NAME[/SEED]``) it also scores
the three whole clips against the performer's true sound: the caxixi along the
synthetic performance's noise-free motion, which no recording-based target matches
exactly (docs/results/sound_gap.md).

Usage::

    python agents/listen_policy.py --model agents/pretrained/ppo_samba --seed 0 --out docs/results/listen_refined
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from percussion_gym.envs import WINDOW_ID
from common import make_env, parse_env_kwargs
from evaluate import ppo_policy, resolve_model


def episode(env, act, seed: int):
    """Audio (float32) and the mean similarity terms of one episode."""
    obs, _ = env.reset(seed=seed)
    parts, terms, sims = [], [], []
    done = False
    while not done:
        obs, _, terminated, truncated, info = env.step(act(obs))
        parts.append(env.unwrapped.last_audio)
        terms.append(info["terms"])
        sims.append(info["similarity"])
        done = terminated or truncated
    mean_terms = {k: float(np.mean([t[k] for t in terms])) for k in terms[0]}
    return np.concatenate(parts), float(np.mean(sims)), mean_terms


def true_sound_scores(spec: str, clips: dict[str, np.ndarray], n_seeds: int) -> dict[str, float]:
    """Whole-clip similarity of each clip to the true sound of built-in ``spec``."""
    from percussion_gym.audio.render import TARGET_FIT_MATERN
    from percussion_gym.audio.target import TargetSound
    from percussion_gym.demo.synthetic import load_builtin

    truth = TargetSound.build(load_builtin(spec, truth=True), np.random.default_rng(0), n_seeds=n_seeds,
                              fit=TARGET_FIT_MATERN)
    return {name: float(truth.score(audio)[0]) for name, audio in clips.items()}


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--model", type=Path, required=True, help="run directory or model zip")
    p.add_argument("--env-id", default=None, help=f"default: the run's, else {WINDOW_ID}")
    p.add_argument("--env-kwargs", nargs="*", default=None, metavar="KEY=VALUE", help="default: the run's")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args(argv)
    from percussion_gym.audio.compare_plot import plot_comparison
    from percussion_gym.audio.features import compute_features
    from percussion_gym.audio.synthesis import RATE, write_wav

    zip_path, stats, run_json = resolve_model(args.model)
    run = json.loads(run_json.read_text()) if run_json else {}
    env_id = args.env_id or run.get("env_id", WINDOW_ID)
    kwargs = parse_env_kwargs(args.env_kwargs) if args.env_kwargs is not None else run.get("env_kwargs", {})
    env = make_env(env_id, kwargs)
    policy = ppo_policy(env, zip_path, stats, "cpu")
    zero = np.zeros(env.action_space.shape, np.float32)
    base_audio, base_sim, base_terms = episode(env, lambda obs: zero, args.seed)
    ref_audio, ref_sim, ref_terms = episode(env, policy, args.seed)
    target = env.unwrapped.context.target.target.audio[: base_audio.size]
    args.out.mkdir(parents=True, exist_ok=True)
    for name, audio in (("target.wav", target), ("baseline.wav", base_audio), ("refined.wav", ref_audio)):
        write_wav(args.out / name, audio, RATE)
    plot_comparison({name: (audio, compute_features(audio, RATE)) for name, audio in
                     (("target (human motion)", target), ("baseline (zero action)", base_audio), ("refined (PPO)", ref_audio))},
                    args.out / "comparison.png")
    clips = {"target": target, "baseline": base_audio, "refined": ref_audio}
    clip_scores = {k: env.unwrapped.context.target.score(a) for k, a in clips.items()}
    result = {"env_id": env_id, "env_kwargs": kwargs, "seed": args.seed,
              "baseline": {"similarity": base_sim, "terms": base_terms, "rms_db": compute_features(base_audio, RATE).rms_db},
              "refined": {"similarity": ref_sim, "terms": ref_terms, "rms_db": compute_features(ref_audio, RATE).rms_db},
              "target_rms_db": compute_features(target, RATE).rms_db,
              "clip_similarity": {k: float(score) for k, (score, _) in clip_scores.items()},
              # the whole clip's terms: a window-mean gain need not show in them (global tempo, rhythm)
              "clip_terms": {k: {t: float(v) for t, v in terms.items()} for k, (_, terms) in clip_scores.items()
                             if k != "target"}}
    demo = kwargs.get("demo", "builtin:samba")
    if isinstance(demo, str) and demo.startswith("builtin:"):
        result["true_sound_similarity"] = true_sound_scores(demo, clips, env.unwrapped.n_seeds)
    (args.out / "listen.json").write_text(json.dumps(result, indent=2))
    print(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    sys.exit(0 if main() else 1)
