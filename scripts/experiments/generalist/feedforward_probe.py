"""Is there a correction that carries over between performances? A probe with three
one-parameter linear policies of the observation's own inducing values.

Each is the feedforward policy (agents/feedforward_policy.py) with one gain set: ``amp``
(stroke size × (1 + g)), ``lead`` (the motion g s earlier) or ``sharp`` (g × the second
differences of the inducing values added). None of them knows the performance,
so whatever gain one of them gives on every performance is a transferable correction,
and a generalist with a linear policy could find it. Paired with the zero action on
``--episodes`` test seed states (agents/evaluate.py's protocol, the env's own target).

    PYTHONPATH=. python scripts/experiments/generalist/feedforward_probe.py \\
        --demos builtin:samba/500 builtin:tilt/500 --policies amp:0.02 lead:0.002 --out probe.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from agents.env_making import parse_env_kwargs
from agents.evaluate import evaluate_policies
from agents.feedforward_policy import FeedforwardGains, feedforward_policy
from agents.policies import zero_policy
from percussion_gym.envs.seed_states import evaluation_states

KINDS = {"amp": "amp", "lead": "lead_s", "sharp": "sharp"}  # probe name -> FeedforwardGains field


def probe_maker(kind: str, gain: float):
    """A maker (env -> policy) of the one-gain feedforward policy ``kind``."""
    gains = FeedforwardGains(**{KINDS[kind]: gain})
    return lambda env: feedforward_policy(env, gains)


def parse_policy(text: str) -> tuple[str, str, float]:
    kind, _, gain = text.partition(":")
    try:
        if kind not in KINDS:
            raise ValueError(kind)
        return text, kind, float(gain)
    except ValueError:
        raise SystemExit(f"--policies {text!r}: expected KIND:GAIN, KIND one of {', '.join(KINDS)}") from None


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--env-id", default="PercussionGym/CaxixiRefine-v6")
    parser.add_argument("--demos", nargs="+", required=True)
    parser.add_argument("--policies", nargs="+", required=True, help="KIND:GAIN, e.g. amp:0.02 lead:-0.001")
    parser.add_argument("--env-kwargs", nargs="*", default=[], help="KEY=VALUE, e.g. action_scale=[0.002,0.01]")
    parser.add_argument("--episodes", type=int, default=8)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    policies = [parse_policy(p) for p in args.policies]
    makers = {"zero": zero_policy, **{name: probe_maker(kind, gain) for name, kind, gain in policies}}
    names = ["zero"] + [name for name, _, _ in policies]
    env_kwargs = parse_env_kwargs(args.env_kwargs)
    states = evaluation_states(args.episodes, args.seed, "test")
    out = {}
    for demo in args.demos:
        kwargs = {**env_kwargs, "demo": demo, "seed_states": "test"}
        results = evaluate_policies(args.env_id, kwargs, makers, names, states, args.seed)
        out[demo] = {name: {k: results[name].get(k) for k in
                            ("gap_closure", "gap_closure_ci95", "clip_gap_closure", "clip_gap_closure_ci95")}
                     for name in names[1:]}
        for name in names[1:]:
            r = out[demo][name]
            print(f"{demo:24s} {name:14s} G {r['gap_closure']} {r['gap_closure_ci95']}  clip {r['clip_gap_closure']}",
                  flush=True)
        args.out.write_text(json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    main()
