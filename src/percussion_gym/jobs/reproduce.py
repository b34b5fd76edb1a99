"""The ``reproduce`` job: fit → retarget → IK → filter → limits → tracking check →
export, and its text."""

from __future__ import annotations

import json
from pathlib import Path

from percussion_gym.fileio import write_text_atomic


def run_reproduce(demo, out: Path, config, *, track: bool = True, controller: str = "cb3", say=print) -> dict:
    """Reproduce ``demo`` with the :class:`~percussion_gym.reproduction.ReproductionConfig`
    ``config``, check its tracking in MuJoCo (``track``), export the programs for the
    ``controller`` ("cb3" or "e-series") and reproduction.json into ``out``; the report."""
    from percussion_gym.reproduction import export_reproduction, reproduce, track_reproduction

    say(f"[1/3] reproducing {demo.name} (limits: {config.limits})")
    result = reproduce(demo, config)
    if track:
        say("[2/3] tracking check in MuJoCo")
        track_reproduction(result)
    say("[3/3] exporting")
    report = {**result.report, "files": export_reproduction(result, out, controller=controller)}
    write_text_atomic(out / "reproduction.json", json.dumps(report, indent=2))
    return report


def format_reproduction(r: dict) -> str:
    lines = [
        f"{r['demo']}: limits {r['limits']}, reachable {100 * r['reachable_fraction']:.1f} %, reach margin "
        f"{r['reach_margin']['overall']:.2f} (wrist |sin q5| {r['reach_margin']['wrist']:.2f}, elbow |sin q3| "
        f"{r['reach_margin']['elbow']:.2f}, {100 * r['reach_margin']['reach_m']:.0f} cm from the reach limit)",
        f"  max |q̇|/limit {r['max_velocity_ratio']:.3f}, max |q̈|/limit {r['max_acceleration_ratio']:.3f}",
        f"  deviation from the IK solution: joints {r['joint_rms_deviation_rad']:.4f} rad RMS, instrument "
        f"{1e3 * r['instrument_rms_deviation_m']:.1f} mm / {r['instrument_rms_deviation_rad']:.4f} rad RMS",
        f"  beats moved by {1e3 * r['timing_shift_mean_s']:.1f} ms on average (max {1e3 * r['timing_shift_max_s']:.1f} ms)",
    ]
    if "tracking_rms_rad" in r:
        lines.append(
            f"  MuJoCo tracking: {1e3 * r['tracking_rms_rad']:.2f} mrad RMS (max {1e3 * r['tracking_max_rad']:.2f}), "
            f"flange {1e3 * r['pose_rms_m']:.2f} mm / {1e3 * r['pose_rms_rad']:.2f} mrad RMS"
        )
    lines.append("  files: " + ", ".join(r["files"].values()))
    return "\n".join(lines)
