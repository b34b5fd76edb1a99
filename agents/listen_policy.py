"""Listen to a trained policy: the zero action (the baseline) and the policy on the same
held-out seed states; writes baseline.wav, refined.wav, target.wav (the target's first
render) and a spectrogram/onset comparison PNG for the first state, and prints the mean
similarity terms of both. With ``--states N`` both play N distinct test states (drawn
from ``--seed`` as in evaluate.py) and the whole-clip scores are means with the paired
gain's 95 % interval. For a built-in demo (``builtin:NAME[/SEED]``) it also scores the
clips against the performer's true sound: the caxixi along the synthetic performance's
noise-free motion, which no recording-based target matches exactly
(docs/results/sound_gap.md), rendered from its own random stream (``--truth-seed``),
independent of the env's target renders.

Usage::

    python agents/listen_policy.py --model agents/pretrained/ppo_samba --seed 0 --states 16 \\
        --out docs/results/listen_refined
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from agents.env_making import make_env, parse_env_kwargs
from agents.evaluate import ppo_policy, resolve_model
from agents.run_dirs import out_dir
from agents.scores import paired_difference
from percussion_gym.envs import WINDOW_ID
from percussion_gym.envs.seed_states import evaluation_states

# the true sound's renders draw their seed states from this stream; the env's target
# draws from default_rng(target_seed = 0): the two must not share their seed states
TRUTH_SEED = 0x7E57


def episode(env, act, seed: int, seed_state: int):
    """Audio (float32) and the mean similarity terms of one episode on ``seed_state``."""
    obs, _ = env.reset(seed=seed, options={"seed_state": seed_state})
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


def true_sound_target(spec: str, n_seeds: int, truth_seed: int = TRUTH_SEED):
    """The target sound of built-in ``spec``'s noise-free motion, from its own random stream."""
    from percussion_gym.audio.render import TARGET_FIT_MATERN
    from percussion_gym.audio.target import TargetSound
    from percussion_gym.demo.synthetic import load_builtin

    return TargetSound.build(load_builtin(spec, truth=True), np.random.default_rng(truth_seed), n_seeds=n_seeds,
                             fit=TARGET_FIT_MATERN)


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--model", type=Path, required=True, help="run directory or model zip")
    p.add_argument("--env-id", default=None, help=f"default: the run's, else {WINDOW_ID}")
    p.add_argument("--env-kwargs", nargs="*", default=None, metavar="KEY=VALUE", help="default: the run's")
    p.add_argument("--seed", type=int, default=0, help="draws the test seed states (as evaluate.py --seed)")
    p.add_argument("--states", type=int, default=1, help="distinct test seed states to play (default 1)")
    p.add_argument("--truth-seed", type=int, default=TRUTH_SEED, help="the true sound's random stream")
    p.add_argument("--out", type=Path, required=True, help="output folder (new or empty, unless --overwrite)")
    p.add_argument("--overwrite", action="store_true", help="write into a folder that holds an earlier listen")
    args = p.parse_args(argv)
    if args.states < 1:
        raise SystemExit("--states must be >= 1")
    out_dir(args.out, overwrite=args.overwrite)
    from percussion_gym.audio.compare_plot import plot_comparison
    from percussion_gym.audio.features import compute_features
    from percussion_gym.audio.synthesis import RATE, write_wav

    zip_path, stats, run_json = resolve_model(args.model)
    run = json.loads(run_json.read_text()) if run_json else {}
    env_id = args.env_id or run.get("env_id", WINDOW_ID)
    kwargs = parse_env_kwargs(args.env_kwargs) if args.env_kwargs is not None else run.get("env_kwargs", {})
    kwargs = {**kwargs, "seed_states": "test"}
    if isinstance(kwargs.get("target_seed"), list):  # a run trained against a pool of target draws:
        kwargs["target_seed"] = kwargs["target_seed"][0]  # listen against one of them, as every clip is scored
    env = make_env(env_id, kwargs)
    policy = ppo_policy(env, zip_path, stats, "cpu")
    zero = np.zeros(env.action_space.shape, np.float32)
    states = evaluation_states(args.states, args.seed)
    target_sound = env.unwrapped.context.target
    demo = kwargs.get("demo", "builtin:samba")
    truth = None
    if isinstance(demo, str) and demo.startswith("builtin:"):
        truth = true_sound_target(demo, env.unwrapped.config.n_seeds, args.truth_seed)
    played = []  # per state: (baseline audio, sim, terms), (refined audio, sim, terms)
    for i, state in enumerate(states):
        played.append((episode(env, lambda obs: zero, args.seed + i, state), episode(env, policy, args.seed + i, state)))
    (base_audio, _, base_terms), (ref_audio, _, ref_terms) = played[0]
    target = target_sound.target.audio[: base_audio.size]
    args.out.mkdir(parents=True, exist_ok=True)
    for name, audio in (("target.wav", target), ("baseline.wav", base_audio), ("refined.wav", ref_audio)):
        write_wav(args.out / name, audio, RATE)
    plot_comparison({name: (audio, compute_features(audio, RATE)) for name, audio in
                     (("target (human motion)", target), ("baseline (zero action)", base_audio), ("refined (PPO)", ref_audio))},
                    args.out / "comparison.png")
    clips = {"target": target, "baseline": base_audio, "refined": ref_audio}
    clip_scores = {k: target_sound.score(a) for k, a in clips.items()}

    def scored(sound) -> dict:
        """Mean whole-clip similarity of baseline and refined over the states, and the paired gain."""
        base = [sound.score(b[0])[0] for b, _ in played]
        ref = [sound.score(r[0])[0] for _, r in played]
        gain, ci = paired_difference(ref, base, args.seed)
        return {"baseline": float(np.mean(base)), "refined": float(np.mean(ref)), "gain": gain, "gain_ci95": ci,
                "target": float(sound.score(target)[0])}

    result = {"env_id": env_id, "env_kwargs": kwargs, "seed": args.seed, "split": "test",
              "seed_states": [int(s) for s in states],
              "baseline": {"similarity": float(np.mean([b[1] for b, _ in played])), "terms": base_terms,
                           "rms_db": compute_features(base_audio, RATE).rms_db},
              "refined": {"similarity": float(np.mean([r[1] for _, r in played])), "terms": ref_terms,
                          "rms_db": compute_features(ref_audio, RATE).rms_db},
              "target_rms_db": compute_features(target, RATE).rms_db,
              "clip_similarity": {k: float(score) for k, (score, _) in clip_scores.items()},
              "clip_against_target": scored(target_sound),
              # the whole clip's terms (first state): a window-mean gain need not show in them (global tempo, rhythm)
              "clip_terms": {k: {t: float(v) for t, v in terms.items()} for k, (_, terms) in clip_scores.items()
                             if k != "target"}}
    if truth is not None:
        result["true_sound_similarity"] = {k: float(truth.score(a)[0]) for k, a in clips.items()}
        result["clip_against_true_sound"] = {**scored(truth), "truth_seed": args.truth_seed}
    (args.out / "listen.json").write_text(json.dumps(result, indent=2))
    print(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    sys.exit(0 if main() else 1)
