"""The ``sound-calibrate`` job: the synthesis fitted to a recording of the instrument
alone (:func:`percussion_gym.audio.grain_fit.calibrate_instrument`), written to one file,
and its text."""

from __future__ import annotations

from pathlib import Path

from percussion_gym.errors import PercussionGymError


def _file_out(out: Path, example: str) -> Path:
    if out.is_dir():
        raise PercussionGymError(f"--out {out}: is a folder; give the calibration file's path, e.g. {example}")
    return out


def calibrate_sound(recording_path, out: Path, *, overwrite: bool = False, seed: int = 0, evaluations: int = 160) -> dict:
    """The synthesis fitted to a recording of the instrument alone
    (:func:`percussion_gym.audio.grain_fit.calibrate_instrument`), saved to ``out`` (an
    existing file only with ``overwrite``); the report."""
    from percussion_gym.audio.grain_fit import calibrate_instrument
    from percussion_gym.demo.recording import read_recording

    if _file_out(out, "calibration.json").exists() and not overwrite:
        raise PercussionGymError(f"--out {out} exists: give --overwrite to replace it, or another path")
    recording = read_recording(recording_path)
    calibration = calibrate_instrument(recording.samples, recording.rate, path=str(recording_path), seed=seed,
                                       max_evaluations=evaluations, source_rate=recording.source_rate)
    out.parent.mkdir(parents=True, exist_ok=True)
    calibration.save(out)
    return {**calibration.report, "file": str(out)}


def format_sound_calibration(report: dict, recording) -> str:
    """The spectrum errors (default, fitted, held out) and the texture figures of ``report``
    (with its ``file``), for the recording ``recording``."""
    error = report["spectrum_error_db"]
    texture = report["texture"]
    held = report["held_out"]
    judged = (f"{error['held_out']:.2f} dB on the held-out {held['held_out_s'][0]:.2f}-{held['held_out_s'][1]:.2f} s"
              if held["split_s"] is not None else f"no held-out figure ({held['reason']})")
    lines = [f"calibrated the synthesis to {recording}: long-term spectrum error {error['before']:.1f} dB "
             f"(default synthesis) -> {error['fitted']:.2f} dB fitted (in sample), {judged} "
             f"({error['source_only']:.1f} dB without the microphone's colouring); wrote {report['file']}"]
    for name in ("quiet_frame_fraction", "grain_rate_hz", "ridge_height_db"):
        lines.append(f"  {name}: recording {texture['recording'][name]:.3f}, default {texture['before'][name]:.3f}, "
                     f"fitted {texture['fitted'][name]:.3f}")
    return "\n".join(lines)
