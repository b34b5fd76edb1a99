"""The ``inspect`` job: the built-ins' list, a demonstration's plots and its summary as the command prints it."""

from __future__ import annotations

from pathlib import Path
from typing import Any


def format_summary(summary: dict[str, Any]) -> str:
    ranges = ", ".join(f"{axis} [{lo:+.3f}, {hi:+.3f}]" for axis, (lo, hi) in zip("xyz", summary["position_range_m"]))
    gaps = summary["gaps"]
    lines = [
        f"{summary['name']}",
        f"  duration      {summary['duration_s']:.3f} s, {summary['n_samples']} samples at {summary['rate_hz']:.2f} Hz",
        f"  missing       {summary['n_missing']} samples in {len(gaps)} gap(s)"
        + ("".join(f"\n                [{a:.3f}, {b:.3f}] s" for a, b in gaps)),
        f"  filled gaps   {len(summary.get('gaps_filled', []))} (<= max gap)",
        f"  position (m)  {ranges}; farthest {summary['max_distance_from_origin_m']:.3f} m from the origin",
        f"  peaks         speed {summary['peak_speed_m_s']:.2f} m/s, acceleration "
        f"{summary['peak_acceleration_m_s2']:.1f} m/s^2, angular speed {summary['peak_angular_speed_rad_s']:.2f} rad/s",
        f"  streams       {', '.join(summary['streams']) or '-'}; audio {'yes' if summary['has_audio'] else 'no'}",
    ]
    return "\n".join(lines)


def builtin_list() -> str:
    """One line per built-in performance: its name and what it is."""
    from percussion_gym.demo.synthetic import BUILTIN_STYLES

    return "\n".join(f"builtin:{name:10s} {style.description}" for name, style in BUILTIN_STYLES.items())


def plot_segments(segments: list, path: Path) -> list[Path]:
    """Each segment's plot at ``path`` (several: ``STEM_K.png``); the paths written."""
    from percussion_gym.demo.plot import plot_demonstration

    paths = [path if len(segments) == 1 else path.with_name(f"{path.stem}_{k}{path.suffix}") for k in range(len(segments))]
    for segment, each in zip(segments, paths):
        plot_demonstration(segment, each)
    return paths
