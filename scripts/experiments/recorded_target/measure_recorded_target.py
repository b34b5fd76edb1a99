"""How well the recorded-sound path works on stand-in recordings (docs/results/recorded_target.md).

For every built-in style, stand-ins (audio.standin: another seed state and instrument,
reverb, microphone colouring, hum, noise, gain, 48 kHz) at two clock offsets and two
signal-to-noise ratios, written as FLAC and MP3 and read back: the offset error of
``estimate_audio_offset`` against the K renders of the caxixi along the motion. Then, on
one stand-in per style, ``recorded_target_sound``: the calibration's spectrum error
before and after, and the robot's baseline program (the env's zero action on a test seed
state), a random shake and silence scored against the recording.

Run:  .venv/bin/python scripts/experiments/recorded_target/measure_recorded_target.py --out docs/results/recorded_target.md
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import tempfile  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from percussion_gym.audio.audio_offset import estimate_audio_offset  # noqa: E402
from percussion_gym.audio.render import render_target, target_poses  # noqa: E402
from percussion_gym.audio.standin import StandInSettings, write_standin  # noqa: E402
from percussion_gym.demo.loading import load_demonstration  # noqa: E402
from percussion_gym.demo.recording import read_recording  # noqa: E402
from percussion_gym.envs.performance import demo_context  # noqa: E402
from percussion_gym.envs.program import play  # noqa: E402
from percussion_gym.envs.seed_states import evaluation_states  # noqa: E402
from percussion_gym.jobs.listen import sound_settings  # noqa: E402
from percussion_gym.sim.scene import target_scene  # noqa: E402
from scripts.common import write_document  # noqa: E402

STYLES = ("samba", "tilt", "eighths")
OFFSETS_S = (0.137, 0.421)
SNRS_DB = (20.0, 30.0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", help="write the results page here")
    args = parser.parse_args()
    config = sound_settings()
    fit = config.context_kwargs()["target_fit"]
    offset_rows, target_rows = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for style in STYLES:
            demo = load_demonstration(f"builtin:{style}")
            poses, model, rng = target_poses(demo, fit=fit), target_scene(), np.random.default_rng(0)
            simulated = [render_target(demo, rng, model=model, fit=fit, poses=poses).audio for _ in range(config.n_target_renders)]
            for offset in OFFSETS_S:
                for snr in SNRS_DB:
                    for suffix in (".flac", ".mp3"):
                        path = write_standin(Path(tmp) / f"{style}{suffix}", demo, seed=11,
                                             settings=StandInSettings(audio_offset_s=offset, snr_db=snr))
                        estimate = estimate_audio_offset(read_recording(path).samples, simulated, 44100)
                        offset_rows.append((style, offset, snr, suffix[1:], 1e3 * (estimate.audio_offset_s - offset),
                                            estimate.confidence))
                        print(offset_rows[-1], flush=True)
            path = write_standin(Path(tmp) / f"{style}_target.flac", demo, seed=1)
            context = demo_context(demo, **config.context_kwargs(), target_audio=read_recording(path))
            target = context.target
            state = evaluation_states(1, 0, "test")[0]
            _, robot = play(context, config.robot_model(), context.gp, state, lead_in_s=config.lead_in_s, join=config.join,
                            accel_limit_scale=config.accel_limit_scale)
            errors = target.recording["calibration"]["report"]["spectrum_error_db"]
            target_rows.append((style, 1e3 * (target.recording["audio_offset_s"] - 0.3), errors["before_gains"],
                                errors["fitted"], target.score(robot.audio)[0], target.score(target.random.audio)[0],
                                target.score(0.0 * target.target.audio)[0], target.ceiling_similarity))
            print(target_rows[-1], flush=True)
    errors = np.abs([r[4] for r in offset_rows])
    lines = [
        "# A recorded sound as the target, on stand-in recordings",
        "",
        "Command: `.venv/bin/python scripts/experiments/recorded_target/measure_recorded_target.py --out "
        "docs/results/recorded_target.md` (one BLAS thread). Stand-ins (`percussion_gym/audio/standin.py`): the "
        "caxixi along the built-in's motion from another seed state, through another instrument (resonances "
        "1.12×, ring times 1.3×), a room (RT60 0.35 s, 25 % wet), a microphone (high-pass 150 Hz, +5 dB at 4 kHz), "
        "50 Hz hum with two harmonics at −45 dBFS, white noise at the SNR, +6 dB gain, recorded at 48 kHz from "
        "before the motion starts; written as FLAC or MP3 and read back with `read_recording`.",
        "",
        f"## Clock offset (`estimate_audio_offset`, against {config.n_target_renders} renders along the motion)",
        "",
        "| style | true offset (s) | SNR (dB) | file | error (ms) | confidence |",
        "|---|---:|---:|---|---:|---:|",
        *[f"| {s} | {o:.3f} | {n:.0f} | {f} | {e:+.2f} | {c:.2f} |" for s, o, n, f, e, c in offset_rows],
        "",
        f"Largest error {errors.max():.2f} ms (the goal: 5 ms), mean {errors.mean():.2f} ms.",
        "",
        "## The recording as the target (`recorded_target_sound`, the env's newest settings)",
        "",
        "Offset 0.3 s, SNR 25 dB, FLAC. Spectrum error: RMS dB difference of the long-term mel spectra "
        "(500 Hz–16 kHz) of the simulated impacts and the recording, with the default synthesis and after the "
        "calibration. Similarities against the recording (normalised: 0 at chance, 1 at the ceiling, the "
        "simulated caxixi carried along the very motion): the robot's baseline program on one test seed state, a "
        "random shake, silence, and a held-out simulated render (`ceiling_similarity`).",
        "",
        "| style | offset error (ms) | spectrum error default → calibrated (dB) | robot | random shake | silence | "
        "simulated render |",
        "|---|---:|---:|---:|---:|---:|---:|",
        *[f"| {s} | {e:+.2f} | {b:.1f} → {a:.1f} | {r:.3f} | {x:.3f} | {z:.3f} | {c:.3f} |"
          for s, e, b, a, r, x, z, c in target_rows],
        "",
    ]
    write_document(args.out, "\n".join(lines))


if __name__ == "__main__":
    main()
