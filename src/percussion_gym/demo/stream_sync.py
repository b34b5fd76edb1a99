"""Stream to stream: putting sensor streams with their own clocks and rates onto one timeline.

The exoskeleton paper records a displacement sensor at 800 Hz, an IMU at 200 Hz and
a camera at 30 Hz and joins them by time stamps and interpolation. Here each
:class:`TimedStream` carries its stamps in its own clock plus the offset that maps
them onto the common clock (``common = own + clock_offset_s``). Streams are
interpolated onto a regular grid at the chosen rate over their common overlap —
never extrapolated.

(Stream to stream. The project's four alignments, one module each: motion to motion
(:mod:`percussion_gym.trajectory.motion_alignment`), audio to motion
(:mod:`percussion_gym.audio.audio_offset`), stream to stream
(:mod:`percussion_gym.demo.stream_sync`) and IMU to camera
(:mod:`percussion_gym.demo.readers.imu_camera_sync`).)
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from percussion_gym.demo.interpolation import (
    ROTATION_METHODS,
    VECTOR_METHODS,
    interpolate_rotations,
    interpolate_vectors,
)
from percussion_gym.errors import SyncError


@dataclass(frozen=True)
class TimedStream:
    """One sensor's samples: ``values`` an (N, D) array (or (N,)) or a scipy
    ``Rotation`` of length N, stamped ``t_s`` in the sensor's own clock."""

    name: str
    t_s: Any
    values: Any
    clock_offset_s: float = 0.0

    @property
    def is_rotation(self) -> bool:
        return isinstance(self.values, Rotation)

    def common_times(self) -> np.ndarray:
        """Stamps on the common clock, validated."""
        t = np.asarray(self.t_s, dtype=np.float64)
        n = len(self.values)
        if t.ndim != 1 or t.size != n:
            raise SyncError(f"stream {self.name!r}: {t.size} time stamps for {n} samples")
        if t.size < 2:
            raise SyncError(f"stream {self.name!r}: needs at least 2 samples, got {t.size}")
        bad = np.flatnonzero(~np.isfinite(t))
        if bad.size:
            raise SyncError(f"stream {self.name!r}: time stamp {bad[0]} is not finite")
        bad = np.flatnonzero(np.diff(t) <= 0)
        if bad.size:
            raise SyncError(
                f"stream {self.name!r}: time stamp {bad[0] + 1} does not increase ({t[bad[0] + 1]!r} after {t[bad[0]]!r})"
            )
        if not np.isfinite(self.clock_offset_s):
            raise SyncError(f"stream {self.name!r}: clock offset must be finite, got {self.clock_offset_s}")
        return t + float(self.clock_offset_s)


@dataclass(frozen=True)
class SyncResult:
    """Streams on one regular timeline ``t_s`` (common clock) at ``rate_hz``."""

    t_s: np.ndarray
    rate_hz: float
    values: Mapping[str, Any]  # name -> (M, D) array or Rotation

    def __getitem__(self, name: str) -> Any:
        return self.values[name]


def common_overlap(streams: Sequence[TimedStream]) -> tuple[float, float]:
    """[start, end] on the common clock covered by every stream (SyncError if none)."""
    if not streams:
        raise SyncError("no streams to synchronise")
    spans = {s.name: s.common_times()[[0, -1]] for s in streams}
    start = max(span[0] for span in spans.values())
    end = min(span[1] for span in spans.values())
    if not end > start:
        listing = ", ".join(f"{k}: [{v[0]:.3f}, {v[1]:.3f}] s" for k, v in spans.items())
        raise SyncError(f"streams do not overlap in time after clock offsets ({listing})")
    return float(start), float(end)


def synchronize(
    streams: Sequence[TimedStream],
    rate_hz: float,
    *,
    vector_method: str = "linear",
    rotation_method: str = "slerp",
) -> SyncResult:
    """Interpolate every stream onto ``start + k / rate_hz`` inside the overlap.

    ``vector_method``: ``linear`` or ``cubic``; ``rotation_method``: ``slerp`` or
    ``spline`` (scipy's C2 ``RotationSpline``).
    """
    if vector_method not in VECTOR_METHODS:
        raise SyncError(f"vector_method must be one of {VECTOR_METHODS}, got {vector_method!r}")
    if rotation_method not in ROTATION_METHODS:
        raise SyncError(f"rotation_method must be one of {ROTATION_METHODS}, got {rotation_method!r}")
    if not (np.isfinite(rate_hz) and rate_hz > 0):
        raise SyncError(f"rate_hz must be positive, got {rate_hz}")
    names = [s.name for s in streams]
    if len(set(names)) != len(names):
        raise SyncError(f"stream names must be unique, got {names}")
    start, end = common_overlap(streams)
    n = int(np.floor((end - start) * rate_hz + 1e-9)) + 1
    grid = start + np.arange(n) / rate_hz
    grid = grid[grid <= end + 1e-12]
    values: dict[str, Any] = {}
    for stream in streams:
        t = stream.common_times()
        if stream.is_rotation:
            values[stream.name] = interpolate_rotations(t, stream.values, grid, rotation_method)
            continue
        data = np.asarray(stream.values, dtype=np.float64)
        flat = data.reshape(data.shape[0], -1)
        bad = np.flatnonzero(~np.isfinite(flat).all(axis=1))
        if bad.size:
            raise SyncError(f"stream {stream.name!r}: sample {bad[0]} is not finite")
        out = interpolate_vectors(t, flat, grid, vector_method)
        values[stream.name] = out.reshape((grid.size,) + data.shape[1:])
    return SyncResult(grid, float(rate_hz), values)


def demonstration_from_streams(
    position: TimedStream,
    rotation: TimedStream,
    rate_hz: float,
    *,
    extra: Sequence[TimedStream] = (),
    vector_method: str = "cubic",
    rotation_method: str = "slerp",
    name: str = "synchronised",
    metadata: Mapping[str, Any] | None = None,
):
    """A :class:`Demonstration` from a position stream (m) and a rotation stream,
    synchronised at ``rate_hz``. Returns ``(demo, SyncResult)``; further streams
    (e.g. a gripper's opening) are synchronised with them and found in the result."""
    from percussion_gym.demo.demonstration import Demonstration

    if not rotation.is_rotation:
        raise SyncError(f"stream {rotation.name!r} must hold a scipy Rotation")
    result = synchronize([position, rotation, *extra], rate_hz, vector_method=vector_method, rotation_method=rotation_method)
    info = dict(metadata or {})
    info.update({"synchronised_from": [s.name for s in (position, rotation, *extra)], "sync_start_s": float(result.t_s[0])})
    demo = Demonstration(result.t_s, result[position.name], result[rotation.name], name=name, metadata=info)
    return demo, result
