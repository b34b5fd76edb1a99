"""Calibrate the synthesis on every shipped real shaker recording (issue #36), train and held out.

For each recording in tests/data/real_shakers/ (manifest.json), ``sound-calibrate``'s fit
(:func:`percussion_gym.audio.grain_fit.calibrate_instrument`) with its spectrum errors
and texture figures; a figure of the long-term spectra (recording, default synthesis,
fitted model); and, for listening, each recording beside the fitted model's generic shake
and the default synthesis's, as WAVs in ``--out``.

    python scripts/experiments/real_sound/calibrate_all.py --out runs/real_sound \
        --plot docs/results/real_sound_spectra.png [--overwrite]
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[3]
DATA = ROOT / "tests" / "data" / "real_shakers"


def main(argv=None) -> int:
    from percussion_gym.audio.features import compute_features
    from percussion_gym.audio.grain_fit import SHAKE_S, after_ramp, calibrate_instrument, shake_impacts
    from percussion_gym.audio.sound_calibration import spectrum_db
    from percussion_gym.audio.synthesis import synthesize, write_wav
    from percussion_gym.audio.texture import FIGURES
    from percussion_gym.demo.recording import read_recording
    from percussion_gym.fileio import prepare_out_dir, write_text_atomic

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True)
    parser.add_argument("--plot", help="PNG of the long-term spectra")
    parser.add_argument("--overwrite", action="store_true")
    parser.add_argument("--evaluations", type=int, default=160)
    args = parser.parse_args(argv)
    out = prepare_out_dir(args.out, overwrite=args.overwrite)
    manifest = json.loads((DATA / "manifest.json").read_text())["recordings"]
    events = shake_impacts()
    centres = compute_features(np.zeros(2048, np.float32), 44100, fmin=500, fmax=16000, max_lag_s=0).mel_centres_hz
    rows, spectra = [], []
    for entry in manifest:
        recording = read_recording(DATA / entry["file"])
        calibration = calibrate_instrument(recording.samples, recording.rate, path=entry["file"],
                                           max_evaluations=args.evaluations)
        stem = Path(entry["file"]).stem
        calibration.save(out / f"{stem}.calibration.json")
        fitted = synthesize(events[0], SHAKE_S, calibration.sound, np.random.default_rng(0))
        default = synthesize(events[0], SHAKE_S, replace(calibration.sound.__class__()), np.random.default_rng(0))
        write_wav(out / f"{stem}.recording.wav", recording.samples)
        write_wav(out / f"{stem}.fitted_shake.wav", after_ramp(fitted) / max(1e-9, float(np.abs(fitted).max())) * 0.5)
        write_wav(out / f"{stem}.default_shake.wav", after_ramp(default) / max(1e-9, float(np.abs(default).max())) * 0.5)
        report = calibration.report
        rows.append({"file": entry["file"], "split": entry["split"], **{f"error_{k}_db": v for k, v in
                                                                         report["spectrum_error_db"].items()},
                     "texture": report["texture"], "eq_db": report["eq"]["db"], "grain": report["grain"],
                     "room": report["room"], "decay_slope_alpha": report["decay_slope_alpha"],
                     "contact_time_scale": report["contact_time_scale"], "scales": calibration.scales})
        spectra.append((entry["file"], spectrum_db(recording.samples), spectrum_db(after_ramp(default)),
                        spectrum_db(after_ramp(fitted))))
        print(f"{entry['file']:28s} {entry['split']:9s} before {report['spectrum_error_db']['before']:5.1f} dB  "
              f"source only {report['spectrum_error_db']['source_only']:5.1f}  fitted "
              f"{report['spectrum_error_db']['fitted']:4.2f} dB  texture " + " ".join(
                  f"{f} {report['texture']['recording'][f]:.2f}->{report['texture']['fitted'][f]:.2f}" for f in FIGURES),
              flush=True)
    spread = {f: [min(r["texture"]["recording"][f] for r in rows), max(r["texture"]["recording"][f] for r in rows)]
              for f in FIGURES}
    for r in rows:  # within the real recordings' spread, widened by the fitted model's own render-to-render sd
        fitted, sd = r["texture"]["fitted"], r["texture"]["fitted_sd"]
        r["fitted_texture_within_real_spread"] = {f: spread[f][0] <= fitted[f] <= spread[f][1] for f in FIGURES}
        r["fitted_texture_within_real_spread_and_sd"] = {f: spread[f][0] - sd[f] <= fitted[f] <= spread[f][1] + sd[f]
                                                         for f in FIGURES}
    write_text_atomic(out / "results.json", json.dumps({"recordings": rows, "real_texture_spread": spread}, indent=2))
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from percussion_gym.fileio import atomic_output

        fig, axes = plt.subplots(2, 3, figsize=(13, 6.5), sharex=True)
        for ax, (name, rec, dflt, fit), row in zip(axes.T.ravel(), spectra, rows):
            top = rec.max()
            ax.semilogx(centres, rec - top, "k", lw=2, label="recording")
            ax.semilogx(centres, dflt - dflt.max(), color="0.6", label=f"default ({row['error_before_db']:.1f} dB)")
            ax.semilogx(centres, fit - fit.max(), "C3", label=f"fitted ({row['error_fitted_db']:.1f} dB)")
            ax.set_title(f"{name} ({row['split']})", fontsize=9)
            ax.set_ylim(-60, 5)
            ax.legend(fontsize=7, loc="lower right")
            ax.grid(alpha=0.3, which="both")
        for ax in axes[-1]:
            ax.set_xlabel("Hz")
        for ax in axes[:, 0]:
            ax.set_ylabel("long-term mel spectrum, dB re peak")
        fig.suptitle("Real shaker recordings (FluidR3 GM) and the synthesis calibrated to each (sound-calibrate)")
        fig.tight_layout()
        with atomic_output(args.plot) as handle:
            fig.savefig(handle, format="png", dpi=90)
        plt.close(fig)
    return 0


if __name__ == "__main__":
    sys.exit(main())
