"""The sound-equivalence test of other physics timesteps, full form (issue #37): every
built-in's human motion rendered on the target scene by the current physics (0.5 ms) and by
each candidate, over many seed states (percussion_gym.audio.equivalence). A null candidate,
the current physics from other seed states, shows what a pass looks like. With ``--robot``
the robot scene is tested too, on the newest env's zero-action program of each style.

    python scripts/experiments/timestep/sound_equivalence.py --out runs/timestep_equivalence
    python scripts/experiments/timestep/sound_equivalence.py --styles samba --states 6 --duration 5 --out runs/eq_quick

Prints one row per (scene, style, candidate) and writes ``equivalence.json`` to ``--out``.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402

import numpy as np  # noqa: E402

CURRENT_S = 0.0005
POSE_RATE_HZ = 4000.0  # the target's pose samples: finer than any candidate's step


def _row(scene: str, style: str, label: str, eq) -> str:
    d = eq.as_dict()
    cells = " | ".join(f"{v['across_mean']:.3f} vs {v['within_mean']:.3f} [{v['difference_ci'][0]:+.3f}, "
                       f"{v['difference_ci'][1]:+.3f}]{'' if v['passed'] else ' ✗'}" for v in d["terms"].values())
    return (f"| {scene} | {style} | {label} | {'pass' if d['passed'] else 'FAIL'} | {cells} | "
            f"{d['impacts_per_s'][0]:.0f} → {d['impacts_per_s'][1]:.0f} | "
            f"{1e3 * d['exchange_n'][0]:.2f} → {1e3 * d['exchange_n'][1]:.2f} | "
            f"{d['candidate_outside_samples']} | {d['speedup']:.2f}× |")


def main() -> int:
    from percussion_gym.audio.equivalence import EQUIVALENCE_TERMS, compare, render_states
    from percussion_gym.audio.render import target_poses
    from percussion_gym.demo.loading import load_demonstration
    from percussion_gym.fileio import prepare_out_dir, write_text_atomic
    from percussion_gym.sim.scene import robot_scene, target_scene

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--styles", nargs="+", default=["samba", "tilt", "eighths"])
    parser.add_argument("--states", type=int, default=12, help="seed states per physics")
    parser.add_argument("--duration", type=float, default=20.0, help="s of each motion")
    parser.add_argument("--timesteps", type=float, nargs="+", default=[0.00025, 0.001], help="candidate timesteps, s")
    parser.add_argument("--robot", action="store_true", help="also the robot scene (builds each style's env context)")
    parser.add_argument("--out", required=True)
    parser.add_argument("--overwrite", action="store_true")
    args = parser.parse_args()
    out = prepare_out_dir(args.out, overwrite=None if args.overwrite else False)

    seeds = list(range(args.states))
    others = [s + 1000 for s in seeds]
    print("| scene | style | candidate | result | " + " | ".join(f"{t}: across vs render to render [95 % of the difference]"
                                                             for t in EQUIVALENCE_TERMS)
          + " | impacts/s | exchange mN | outside | physics speed-up |")
    print("|" + "---|" * (8 + len(EQUIVALENCE_TERMS)))
    results = []
    for style in args.styles:
        demo = load_demonstration(f"builtin:{style}")
        t, poses = target_poses(demo, rate_hz=POSE_RATE_HZ)
        keep = t <= args.duration + 1e-9
        scenes = {"target": (lambda dt: target_scene(timestep_s=dt), {"poses": poses[keep]}, t[keep])}
        if args.robot:
            scenes["robot"] = _robot_case(style, args.duration, robot_scene)
        for scene, (build, reference, t_s) in scenes.items():
            current = render_states(build(CURRENT_S), t_s, seeds, **reference)
            candidates = [("0.5 ms, other seed states (null)", CURRENT_S, others)]
            candidates += [(f"{1e3 * dt:g} ms", dt, seeds) for dt in args.timesteps]
            for label, dt, states in candidates:
                eq = compare(current, render_states(build(dt), t_s, states, **reference), np.random.default_rng(0))
                print(_row(scene, style, label, eq), flush=True)
                results.append({"scene": scene, "style": style, "candidate": label, "timestep_s": dt, **eq.as_dict()})
    write_text_atomic(out / "equivalence.json", json.dumps({"states": args.states, "duration_s": args.duration,
                                                             "current_timestep_s": CURRENT_S, "results": results},
                                                            indent=1))
    return 0


def _robot_case(style: str, duration_s: float, robot_scene):
    """(model builder, reference, t) of the newest env's zero-action program of ``style``."""
    from percussion_gym.envs.versions import NEWEST
    from percussion_gym.reproduction.placement import mounting_of
    from scripts.common import zero_action_program

    context, program = zero_action_program(style)
    keep = program.t_s <= duration_s + 1e-9

    def build(dt):
        model = robot_scene(n_seeds=NEWEST.n_seeds, tool=mounting_of(NEWEST.placement).tool,
                            feedforward=NEWEST.tracking == "feedforward", timestep_s=dt)
        context.seat(model)
        return model

    return build, {"q_ref": program.q_rad[keep]}, program.t_s[keep]


if __name__ == "__main__":
    sys.exit(main())
