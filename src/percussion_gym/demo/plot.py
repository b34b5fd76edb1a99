"""PNG of a demonstration: the 3-D path and the six pose components over time."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from percussion_gym.fileio import atomic_output


def relative_rotation_vectors(demo) -> np.ndarray:
    """Rotation vectors (rad) relative to the first valid sample; NaN where missing."""
    rotation = demo.rotation
    first = int(np.flatnonzero(demo.valid)[0])
    rotvec = (rotation[first].inv() * rotation).as_rotvec()
    rotvec[demo.missing] = np.nan
    return rotvec


def plot_demonstration(demo, path: str | os.PathLike) -> Path:
    """Write a PNG summarising ``demo`` (missing samples leave visible breaks)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    position_cm = demo.position * 100.0
    rotvec_deg = np.degrees(relative_rotation_vectors(demo))
    figure = plt.figure(figsize=(15, 7.5), constrained_layout=True)
    grid = figure.add_gridspec(3, 3, width_ratios=[1.4, 1, 1])
    ax3d = figure.add_subplot(grid[:, 0], projection="3d")
    ok = demo.valid
    ax3d.scatter(*position_cm[ok].T, c=demo.t[ok], cmap="viridis", s=1.5, lw=0)
    ax3d.set_box_aspect(np.ptp(position_cm[ok], axis=0) + 1e-6)  # true proportions
    camera = demo.metadata.get("source") == "camera"  # poses in OpenCV's camera frame (demo.readers.video)
    axes = ("right", "down", "forward") if camera else ("forward", "left", "up")
    ax3d.set_xlabel(f"x (cm, {axes[0]})", labelpad=8)
    ax3d.set_ylabel(f"y (cm, {axes[1]})", labelpad=8)
    ax3d.set_zlabel(f"z (cm, {axes[2]})", labelpad=8)
    distance = np.linalg.norm(demo.position[ok], axis=1)
    ax3d.set_title(
        f"{demo.name}: instrument path (colour: time)\n"
        f"{distance.min():.2f}-{distance.max():.2f} m from the {'camera' if camera else 'shoulder'}"
    )
    labels = [("x", "cm"), ("y", "cm"), ("z", "cm"), ("rot x", "deg"), ("rot y", "deg"), ("rot z", "deg")]
    series = np.hstack([position_cm, rotvec_deg])
    for k, (label, unit) in enumerate(labels):
        ax = figure.add_subplot(grid[k % 3, 1 + k // 3])
        ax.plot(demo.t, series[:, k], lw=0.6)
        for gap in demo.gaps():
            ax.axvspan(gap.start_s, gap.end_s, color="tab:red", alpha=0.3, lw=0)
        ax.set_ylabel(f"{label} ({unit})")
        if k % 3 == 2:
            ax.set_xlabel("time (s)")
    title = (f"{demo.n_samples} samples at {demo.rate_hz:.0f} Hz, {demo.duration_s:.1f} s; "
             "rotation relative to the first sample; red: missing")
    quality = demo.metadata.get("quality")
    if quality:  # a camera take (demo.readers.video): how well it was tracked
        title += "\n" + tracking_summary(quality)
    figure.suptitle(title)
    path = Path(path)
    with atomic_output(path) as handle:
        figure.savefig(handle, format="png", dpi=110)
    plt.close(figure)
    return path


def tracking_summary(quality: dict) -> str:
    """One line of a camera take's tracking quality (``metadata["quality"]``)."""
    parts = [f"tracked in {100 * quality['detection_rate']:.1f} % of {quality['frames']} frames",
             f"{quality['markers_per_frame']:.1f} markers per frame",
             f"reprojection {quality['reprojection_px']['median']:.2f} px median",
             f"{quality['gaps']['count']} gaps (longest {quality['gaps']['longest_s']:.2f} s)"]
    if "imu" in quality:
        parts.append(f"IMU offset {1e3 * quality['imu']['offset_s']:+.1f} ms "
                     f"(confidence {quality['imu']['offset_confidence']:.2f})")
    return "; ".join(parts)
