"""Accuracy and speed of the camera + IMU reader on the goal's synthetic take (docs/results/camera_take.md).

A 20 s take at 1080p and 30 fps (demo.synthetic_take: the samba performer's motion, a 60 mm
cube with 50 mm markers at 0.6 m, lens distortion, blur, noise, MP4) with a 200 Hz IMU on
its own clock (offset 137 ms), frame and mounting. Per-frame PnP (the camera alone, at the
video rate) against the reader with the IMU (at the IMU's rate), both against the true
motion; the read time on one core (one BLAS / OpenCV thread), best of ``--repeat``.

Run:  .venv/bin/python scripts/experiments/camera_take/measure_camera_take.py --out docs/results/camera_take.md
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

from percussion_gym.demo.loading import load_demonstration  # noqa: E402
from percussion_gym.demo.readers.video import detect_poses  # noqa: E402
from percussion_gym.demo.synthetic_take import TakeSettings, render_take  # noqa: E402
from scripts.common import write_document  # noqa: E402


def percentiles(values: np.ndarray) -> str:
    return " / ".join(f"{np.percentile(values, q):.2f}" for q in (50, 95, 99))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", help="write the results page here")
    parser.add_argument("--repeat", type=int, default=2)
    args = parser.parse_args()
    import cv2

    cv2.setNumThreads(1)
    settings = TakeSettings()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        truth = render_take(folder / "take.mp4", settings, seed=1, imu=folder / "imu.csv")
        settings.camera().save(folder / "camera.yaml")
        settings.board().save(folder / "cube.json")
        options = {"camera": str(folder / "camera.yaml"), "board": str(folder / "cube.json"), "imu": str(folder / "imu.csv")}
        seconds = []
        for _ in range(args.repeat):
            start = time.perf_counter()
            demo = load_demonstration(folder / "take.mp4", **options)
            seconds.append(time.perf_counter() - start)
        poses = detect_poses(folder / "take.mp4", settings.camera(), settings.board())
    d = poses.detected
    position, rotation = truth.at(poses.t_s[d])
    pnp_position = 1e3 * np.linalg.norm(poses.position_m[d] - position, axis=1)
    pnp_rotation = np.degrees((Rotation.from_quat(poses.quat_xyzw[d]).inv() * rotation).magnitude())
    t = demo.t + demo.time_offset_s
    ok = ~demo.missing
    position, rotation = truth.at(t[ok])
    fused_position = 1e3 * np.linalg.norm(demo.position[ok] - position, axis=1)
    fused_rotation = np.degrees((Rotation.from_quat(demo.quat_xyzw[ok]).inv() * rotation).magnitude())
    quality = demo.metadata["quality"]
    offset_error_ms = 1e3 * (demo.metadata["imu_offset_s"] - settings.imu_offset_s)
    lines = [
        "# Recording without a Vicon: camera + ArUco cube + IMU, on a synthetic take",
        "",
        "Command: `.venv/bin/python scripts/experiments/camera_take/measure_camera_take.py --out "
        "docs/results/camera_take.md`. The take (`percussion_gym/demo/synthetic_take.py`): the samba performer's "
        f"instrument motion for {settings.duration_s:g} s, a {1e3 * settings.edge_m:.0f} mm cube with "
        f"{1e3 * settings.marker_m:.0f} mm markers on five faces at {settings.distance_m} m, {settings.width}x"
        f"{settings.height} at {settings.fps:g} fps, focal {settings.focal_px:g} px with lens distortion "
        f"{list(settings.distortion)}, blur σ {settings.blur_sigma_px} px, noise σ {settings.noise_std} grey levels, "
        f"MP4 (mp4v); an IMU at {settings.imu_rate_hz:g} Hz on its own clock ({1e3 * settings.imu_offset_s:.0f} ms "
        f"ahead), world frame and mounting, {settings.imu_noise_deg}° orientation noise.",
        "",
        "| | samples | position p50 / p95 / p99 (mm) | orientation p50 / p95 / p99 (°) |",
        "|---|---:|---:|---:|",
        f"| per-frame PnP (camera alone, {settings.fps:g} Hz) | {d.sum()} | {percentiles(pnp_position)} | "
        f"{percentiles(pnp_rotation)} |",
        f"| the reader with the IMU ({demo.rate_hz:.0f} Hz) | {ok.sum()} | {percentiles(fused_position)} | "
        f"{percentiles(fused_rotation)} |",
        "",
        f"IMU clock offset: {demo.metadata['imu_offset_s']:.4f} s (error {offset_error_ms:+.2f} ms, confidence "
        f"{quality['imu']['offset_confidence']:.2f}, residual {quality['imu']['residual_deg']:.2f}° after the world "
        f"and mounting fit; the runner-up {runner_up(quality['imu'], settings.imu_offset_s)}; periodic shakes at "
        "other clocks: [imu_sync.md](imu_sync.md)). "
        f"Coverage {100 * ok.mean():.1f} % of the output samples; detection in {100 * quality['detection_rate']:.1f} % "
        f"of the frames, {quality['markers_per_frame']:.2f} markers per frame, reprojection "
        f"{quality['reprojection_px']['median']:.2f} px median ({quality['reprojection_px']['p95']:.2f} p95).",
        "",
        f"Read time (decode, detect, PnP, IMU alignment and fusion), one core: {min(seconds):.1f} s for the "
        f"{settings.duration_s:g} s take (best of {args.repeat}; the goal: under 20 s).",
        "",
    ]
    write_document(args.out, "\n".join(lines))


def runner_up(imu: dict, true_offset_s: float) -> str:
    """The second candidate offset, relative to the truth, and its residual."""
    if len(imu["candidates"]) < 2:
        return "none"
    second = imu["candidates"][1]
    return f"{1e3 * (second['offset_s'] - true_offset_s):+.0f} ms away at {second['residual_deg']:.2f}°"


if __name__ == "__main__":
    main()
