"""Does the similarity still order ceiling > robot > random shake > silence on stand-ins
built from the new sound model? (issue #36)

For each built-in style, a stand-in recording of its own motion (audio.standin) whose
instrument is the grain, microphone and room model calibrated to a *train* real maracas
(``sound-calibrate``), then ``percussion-gym listen --audio`` on the newest env (its
recorded target fits the grain model), and the plain model's recorded target beside it
(v8's calibration: does it reach the stand-in at all?).

    python scripts/experiments/real_sound/ordering.py --calibration runs/real_sound/fluidr3_maracas_l.calibration.json \
        --out runs/real_sound_ordering [--overwrite]
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np


def main(argv=None) -> int:
    from percussion_gym.audio.recorded_target import recorded_target_sound
    from percussion_gym.audio.sound_calibration import SoundCalibration
    from percussion_gym.audio.standin import StandInSettings, write_standin
    from percussion_gym.cli import main as cli
    from percussion_gym.demo.loading import load_demonstration
    from percussion_gym.demo.recording import read_recording
    from percussion_gym.errors import AudioError
    from percussion_gym.fileio import prepare_out_dir, write_text_atomic

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calibration", required=True, help="a sound-calibrate JSON of a train recording")
    parser.add_argument("--out", required=True)
    parser.add_argument("--styles", nargs="+", default=["samba", "tilt", "eighths"])
    parser.add_argument("--seed", type=int, default=3, help="the stand-ins' seed state and noise")
    parser.add_argument("--overwrite", action="store_true")
    args = parser.parse_args(argv)
    out = prepare_out_dir(args.out, overwrite=args.overwrite)
    sound = SoundCalibration.load(args.calibration).sound
    rows = []
    for style in args.styles:
        demo = load_demonstration(f"builtin:{style}")
        path = write_standin(out / f"{style}_standin.wav", demo, seed=args.seed,
                             settings=StandInSettings(gain_db=-12.0), sound=sound)
        assert cli(["listen", f"builtin:{style}", "--audio", str(path), "--out", str(out / style)]) == 0
        report = json.loads((out / style / "listen.json").read_text())
        row = {"style": style, "ceiling": report["ceiling_similarity"], "robot": report["similarity"],
               "random_shake": report["random_motion_similarity"], "silence": report["silence_similarity"],
               "offset_confidence": report["offset_confidence"],
               "spectrum_error_db": report["calibration"]["report"]["spectrum_error_db"],
               "undefined_terms": report["recording"].get("undefined_terms", [])}
        row["ordered"] = row["ceiling"] > row["robot"] > row["random_shake"] > row["silence"]
        try:  # the plain model (v0-v8's calibration) on the same stand-in
            plain = recorded_target_sound(demo, read_recording(path), np.random.default_rng(0),
                                               calibration_model="plain", n_renders=8)
            row["plain"] = {"ceiling": plain.ceiling_similarity, "random_shake": plain.score(plain.random.audio)[0],
                            "spectrum_error_db": plain.recording["calibration"]["report"]["spectrum_error_db"]}
        except AudioError as error:
            row["plain"] = {"refused": str(error)}
        rows.append(row)
        print(json.dumps(row), flush=True)
    write_text_atomic(out / "ordering.json", json.dumps({"calibration": args.calibration, "rows": rows}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
