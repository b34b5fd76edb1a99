"""The IMU's clock offset on periodic shakes: error and confidence per shake frequency, clock
offset and drift (pose level: the camera's rotations with 0.3 deg of PnP-like noise per axis,
no video rendered; the IMU records from 3 s before the 10 s video to 3 s after it).

    python scripts/experiments/sync/imu_offsets.py --out docs/results/imu_sync.md
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from percussion_gym.demo.readers.imu_camera_sync import estimate_imu_offset
from percussion_gym.demo.synthetic_take import TakeSettings, pose_level_take
from percussion_gym.errors import DemonstrationError

CASES = {  # name: settings
    "drift 0.25 rad, shaking throughout": {"drift_rad": 0.25, "shake_start_s": -5.0},
    "no drift, shaking starts at 1 s": {"drift_rad": 0.0, "shake_start_s": 1.0},
    "no drift, shaking throughout (truly ambiguous)": {"drift_rad": 0.0, "shake_start_s": -5.0},
    "no drift, held still, a sync tap at 0.5 s, shaking from 1 s": {"drift_rad": 0.0, "shake_start_s": 1.0, "tap_at_s": 0.5},
}


HEADER = """# The IMU's clock on periodic shakes (issue #35)

Command: `.venv/bin/python scripts/experiments/sync/imu_offsets.py --out docs/results/imu_sync.md`
(one core, about 3 minutes). Each take: 10 s of a sinusoidal turn of 0.3 rad about one axis of
the instrument at the given frequency (`TakeSettings.shake_hz`), the camera's rotations at 30 fps
with 0.3° of PnP-like noise per axis (no video rendered: the filmed take is in
[camera_take.md](camera_take.md) and tests/demo/test_reader_video.py), an IMU at 200 Hz with
0.05° noise recording from 3 s before the video to 3 s after it, on a clock the given amount
ahead. The reader's method: `percussion_gym/demo/readers/imu_camera_sync.py`. Residual: the RMS
rotation left after the world and mounting fit at the chosen offset (the camera's noise alone
is 0.52°); runner-up: the next candidate offset, relative to the truth, and its residual.
Confidence = 1 − (residual / runner-up's)²; below 0.5 the reader asks for the offset.

"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, help="write the results page here (default: print the table)")
    args = parser.parse_args()
    rows = ["| take | shake (Hz) | IMU clock ahead (s) | offset error (ms) | confidence | residual (deg) | runner-up |",
            "|---|---:|---:|---:|---:|---:|---|"]

    def say(line: str) -> None:
        rows.append(line)
        print(line, flush=True)

    for line in rows:
        print(line)
    with tempfile.TemporaryDirectory() as folder:
        for name, extra in CASES.items():
            for hz in (1.0, 3.5, 8.0):
                for clock in (0.1, 7.0, 1000.0, 3600.0):
                    s = TakeSettings(duration_s=10.0, imu_span_s=(-3.0, 13.0), shake_hz=hz, imu_offset_s=clock, **extra)
                    t, camera, imu_t, imu_rotation = pose_level_take(s, Path(folder) / "imu.csv")
                    try:
                        found = estimate_imu_offset(t, camera, imu_t, imu_rotation,
                                                    sync="tap" if "tap_at_s" in extra else None)
                    except DemonstrationError as error:
                        confidence = str(error).split("confidence ")[1].split(")")[0]
                        say(f"| {name} | {hz:g} | {clock:g} | asks for the offset | {confidence} | | |")
                        continue
                    runner = (f"{found.candidates[1][0] - clock:+.3f} s ({found.candidates[1][1]:.2f} deg)"
                              if len(found.candidates) > 1 else "none (the tap)")
                    say(f"| {name} | {hz:g} | {clock:g} | {1e3 * (found.offset_s - clock):+.2f} | "
                        f"{found.confidence:.2f} | {found.residual_deg:.2f} | {runner} |")
    if args.out is not None:
        from percussion_gym.fileio import write_text_atomic

        write_text_atomic(args.out, HEADER + "\n".join(rows) + "\n")


if __name__ == "__main__":
    main()
