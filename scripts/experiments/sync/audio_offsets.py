"""The recording's clock offset on steady rhythms: is a beat earlier or later ever chosen?

For each built-in style, stand-in recordings (another seed state, another instrument, room,
microphone, noise) start ``--lead`` seconds before the motion, untrimmed (0.5 s of room
after it) and trimmed to the take (ending with the motion); the offset is estimated against
3 renders of the caxixi along the motion. Prints one JSON line per case: the error, the
confidence and the candidate peaks (the beat's twins).

    python scripts/experiments/sync/audio_offsets.py --styles eighths samba tilt --seeds 9 10
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from percussion_gym.audio.audio_offset import estimate_audio_offset
from percussion_gym.audio.render import TARGET_FIT_MATERN, render_target, target_poses
from percussion_gym.audio.standin import StandInSettings, standin_recording
from percussion_gym.audio.synthesis import RATE
from percussion_gym.demo.synthetic import perform
from percussion_gym.sim.scene import target_scene


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--styles", nargs="+", default=["eighths", "samba", "tilt"])
    p.add_argument("--seeds", nargs="+", type=int, default=[9])
    p.add_argument("--lead", type=float, default=0.283)
    p.add_argument("--duration", type=float, default=20.0)
    args = p.parse_args()
    for style in args.styles:
        demo = perform(style, 0, duration_s=args.duration).measured
        poses, model, rng = target_poses(demo, fit=TARGET_FIT_MATERN), target_scene(), np.random.default_rng(0)
        renders = [render_target(demo, rng, model=model, fit=TARGET_FIT_MATERN, poses=poses).audio for _ in range(3)]
        for seed in args.seeds:
            for tail in (0.5, 0.0):
                settings = StandInSettings(audio_offset_s=args.lead, tail_s=tail, rate=RATE)
                heard = standin_recording(demo, np.random.default_rng(seed), settings)
                found = estimate_audio_offset(heard, renders, RATE)
                print(json.dumps({"style": style, "seed": seed, "trimmed": tail == 0.0,
                                  "error_ms": round(1e3 * (found.audio_offset_s - args.lead), 2),
                                  "confidence": round(found.confidence, 3),
                                  "candidates": [[round(lag - args.lead, 3), round(c, 3)] for lag, c in found.candidates]}),
                      flush=True)


if __name__ == "__main__":
    main()
