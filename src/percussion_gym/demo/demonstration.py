"""The :class:`Demonstration`: a percussionist's instrument motion over time.

Conventions: time in seconds starting at 0, positions in metres in the shoulder
frame, rotations as scipy ``Rotation`` (quaternions scalar-last, x y z w). Samples
can be marked *missing* (occluded); they are stored as NaN (position and quaternion)
and every consumer must skip them (the ``rotation`` property shows them as identity,
because scipy's ``Rotation`` cannot hold NaN).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from percussion_gym.demo.gaps import MIN_DURATION_S, Gap
from percussion_gym.errors import DemonstrationError

UNIT_QUAT_TOLERANCE = 1e-3  # |‖q‖ - 1| allowed before a quaternion counts as non-unit


@dataclass(frozen=True)
class AudioClip:
    """Audio recorded with the demonstration. ``samples``: (n,) or (n, channels)
    float; ``rate_hz``: sample rate; ``offset_s``: demonstration time of sample 0."""

    samples: np.ndarray
    rate_hz: float
    offset_s: float = 0.0

    def __post_init__(self) -> None:
        samples = np.asarray(self.samples, dtype=np.float64)
        if samples.ndim not in (1, 2) or samples.shape[0] == 0:
            raise DemonstrationError(
                f"audio: expected samples of shape (n,) or (n, channels), got {samples.shape}"
            )
        if not np.all(np.isfinite(samples)):
            bad = int(np.flatnonzero(~np.isfinite(samples.reshape(samples.shape[0], -1)).any(1))[0])
            raise DemonstrationError(f"audio: non-finite sample at index {bad}")
        if not (np.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise DemonstrationError(f"audio: rate_hz must be positive, got {self.rate_hz}")
        object.__setattr__(self, "samples", samples)
        object.__setattr__(self, "rate_hz", float(self.rate_hz))
        object.__setattr__(self, "offset_s", float(self.offset_s))

    @property
    def duration_s(self) -> float:
        return self.samples.shape[0] / self.rate_hz


@dataclass(frozen=True)
class PoseStream:
    """A further tracked body (e.g. the hand) on the demonstration's time base."""

    position: np.ndarray  # (N, 3) m, NaN where missing
    quat_xyzw: np.ndarray  # (N, 4), NaN where missing
    missing: np.ndarray | None = None  # (N,) bool; None: nothing missing

    def __post_init__(self) -> None:
        if self.missing is None:
            object.__setattr__(self, "missing", np.zeros(len(self.position), dtype=bool))

    @property
    def rotation(self) -> Rotation:
        return Rotation.from_quat(_identity_where_missing(self.quat_xyzw, self.missing))


def _identity_where_missing(quat: np.ndarray, missing: np.ndarray) -> np.ndarray:
    filled = quat.copy()
    filled[missing] = (0.0, 0.0, 0.0, 1.0)
    return filled


def _as_quat_array(rotation: Any, n: int, what: str) -> np.ndarray:
    if isinstance(rotation, Rotation):
        quat = np.atleast_2d(rotation.as_quat())
    else:
        quat = np.asarray(rotation, dtype=np.float64)
    if quat.shape != (n, 4):
        raise DemonstrationError(
            f"{what}: expected {n} quaternions (x, y, z, w) of shape ({n}, 4), got {quat.shape}"
        )
    return quat.astype(np.float64, copy=True)


def _validated_pose(
    position: Any, rotation: Any, missing: Any, n: int, what: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Check shapes, finiteness and unit norms; return (position, quat, missing)."""
    position = np.array(position, dtype=np.float64)
    if position.shape != (n, 3):
        raise DemonstrationError(
            f"{what}: expected positions of shape ({n}, 3) to match {n} time stamps, "
            f"got {position.shape}"
        )
    quat = _as_quat_array(rotation, n, what)
    missing = np.zeros(n, dtype=bool) if missing is None else np.array(missing, dtype=bool)
    if missing.shape != (n,):
        raise DemonstrationError(f"{what}: missing mask must have shape ({n},), got {missing.shape}")
    valid = ~missing
    finite = np.isfinite(position).all(axis=1) & np.isfinite(quat).all(axis=1)
    bad = np.flatnonzero(valid & ~finite)
    if bad.size:
        raise DemonstrationError(
            f"{what}: non-finite pose at sample {bad[0]} ({bad.size} samples in all) that is "
            "not marked missing; mark occluded samples missing instead"
        )
    norms = np.linalg.norm(np.where(valid[:, None], quat, 1.0), axis=1)
    norms[missing] = 1.0
    bad = np.flatnonzero(np.abs(norms - 1.0) > UNIT_QUAT_TOLERANCE)
    if bad.size:
        raise DemonstrationError(
            f"{what}: quaternion at sample {bad[0]} has norm {norms[bad[0]]:.6g}, expected a "
            f"unit quaternion (|norm - 1| <= {UNIT_QUAT_TOLERANCE})"
        )
    quat[valid] /= norms[valid, None]
    position[missing] = np.nan
    quat[missing] = np.nan
    return position, quat, missing


class Demonstration:
    """A recorded (or synthetic) performance: the instrument's pose over time.

    Parameters
    ----------
    t_s : (N,) strictly increasing times in seconds. Stored shifted to start at 0;
        the shift is kept in ``time_offset_s``.
    position_m : (N, 3) instrument position in the shoulder frame, metres.
    rotation : scipy ``Rotation`` of length N, or (N, 4) quaternions x y z w.
    missing : optional (N,) bool, True where the sample was not measured.
    streams : optional further named pose streams, name -> (position, rotation[, missing]).
    audio : optional :class:`AudioClip`.
    name, metadata : free description; metadata must be JSON-like.
    """

    def __init__(
        self,
        t_s: Any,
        position_m: Any,
        rotation: Any,
        *,
        missing: Any = None,
        streams: Mapping[str, Any] | None = None,
        audio: AudioClip | None = None,
        name: str = "demonstration",
        metadata: Mapping[str, Any] | None = None,
        time_offset_s: float = 0.0,
    ) -> None:
        t = np.array(t_s, dtype=np.float64)
        if t.ndim != 1:
            raise DemonstrationError(f"{name}: time must be one-dimensional, got shape {t.shape}")
        n = t.shape[0]
        if n < 2:
            raise DemonstrationError(f"{name}: need at least 2 samples, got {n}")
        bad = np.flatnonzero(~np.isfinite(t))
        if bad.size:
            raise DemonstrationError(f"{name}: time stamp at sample {bad[0]} is not finite")
        steps = np.diff(t)
        bad = np.flatnonzero(steps <= 0)
        if bad.size:
            i = int(bad[0]) + 1
            kind = "duplicate" if steps[bad[0]] == 0 else "decreasing"
            raise DemonstrationError(
                f"{name}: {kind} time stamp at sample {i} ({t[i]!r} s after {t[i - 1]!r} s); "
                "expected strictly increasing time"
            )
        duration = t[-1] - t[0]
        if duration < MIN_DURATION_S:
            raise DemonstrationError(
                f"{name}: recording is {duration:.3f} s long, expected at least {MIN_DURATION_S} s"
            )
        self.position, self.quat_xyzw, self.missing = _validated_pose(
            position_m, rotation, missing, n, name
        )
        if self.missing.all():
            raise DemonstrationError(f"{name}: all {n} samples are marked missing")
        self.time_offset_s = float(time_offset_s) + float(t[0])
        self.t = t - t[0]
        self.streams: dict[str, PoseStream] = {}
        for stream_name, value in (streams or {}).items():
            self.streams[stream_name] = self._make_stream(stream_name, value, n, name)
        if audio is not None and not isinstance(audio, AudioClip):
            raise DemonstrationError(f"{name}: audio must be an AudioClip, got {type(audio).__name__}")
        self.audio = audio
        self.name = str(name)
        self.metadata: dict[str, Any] = dict(metadata or {})
        for array in (self.t, self.position, self.quat_xyzw, self.missing):
            array.setflags(write=False)

    @staticmethod
    def _make_stream(stream_name: str, value: Any, n: int, name: str) -> PoseStream:
        if isinstance(value, PoseStream):
            parts = (value.position, value.quat_xyzw, value.missing)
        elif isinstance(value, (tuple, list)) and len(value) in (2, 3):
            parts = tuple(value) + ((None,) if len(value) == 2 else ())
        else:
            raise DemonstrationError(
                f"{name}: stream {stream_name!r} must be a PoseStream or (position, rotation[, missing])"
            )
        position, quat, missing = _validated_pose(*parts, n, f"{name}: stream {stream_name!r}")
        return PoseStream(position, quat, missing)

    # ----------------------------------------------------------------- views
    @property
    def n_samples(self) -> int:
        return int(self.t.shape[0])

    @property
    def duration_s(self) -> float:
        return float(self.t[-1])

    @property
    def rate_hz(self) -> float:
        """Sample rate estimated from the median time step (robust to gaps)."""
        return float(np.round(1.0 / np.median(np.diff(self.t)), 6))

    @property
    def valid(self) -> np.ndarray:
        return ~self.missing

    @property
    def rotation(self) -> Rotation:
        """All N rotations; missing samples hold the identity (check ``missing``)."""
        return Rotation.from_quat(_identity_where_missing(self.quat_xyzw, self.missing))

    def __len__(self) -> int:
        return self.n_samples

    def __repr__(self) -> str:
        return (
            f"Demonstration(name={self.name!r}, n_samples={self.n_samples}, "
            f"duration_s={self.duration_s:.3f}, rate_hz={self.rate_hz:.1f}, "
            f"missing={int(self.missing.sum())}, streams={sorted(self.streams)})"
        )

    # ------------------------------------------------------------ derivation
    def replace(self, **changes: Any) -> Demonstration:
        """A copy with some constructor arguments changed (validated again)."""
        args: dict[str, Any] = dict(
            t_s=self.t,
            position_m=self.position,
            rotation=self.quat_xyzw,
            missing=self.missing,
            streams=self.streams,
            audio=self.audio,
            name=self.name,
            metadata=self.metadata,
            time_offset_s=self.time_offset_s,
        )
        args.update(changes)
        return Demonstration(**args)

    def take(self, index: np.ndarray, **changes: Any) -> Demonstration:
        """The samples at ``index`` (an integer array or boolean mask), re-zeroed in time."""
        index = np.asarray(index)
        streams = {
            k: PoseStream(s.position[index], s.quat_xyzw[index], s.missing[index])
            for k, s in self.streams.items()
        }
        t = self.t[index]
        audio = self.audio
        if audio is not None and t.size:
            audio = AudioClip(audio.samples, audio.rate_hz, audio.offset_s - float(t[0]))
        return self.replace(
            t_s=t,
            position_m=self.position[index],
            rotation=self.quat_xyzw[index],
            missing=self.missing[index],
            streams=streams,
            audio=audio,
            **changes,
        )

    def slice_time(self, start_s: float, end_s: float) -> Demonstration:
        """Samples with ``start_s <= t <= end_s`` as a new demonstration starting at 0."""
        if not end_s > start_s:
            raise DemonstrationError(f"{self.name}: slice end {end_s} s must be after start {start_s} s")
        mask = (self.t >= start_s) & (self.t <= end_s)
        return self.take(np.flatnonzero(mask))

    def gaps(self) -> list[Gap]:
        """Runs of missing samples, in time order."""
        from percussion_gym.demo.gaps import find_gaps

        return find_gaps(self)

    def resample(self, rate_hz: float, method: str = "linear") -> Demonstration:
        """The demonstration on a regular grid at ``rate_hz`` (positions linear or cubic,
        rotations by SLERP). Grid samples inside a gap stay missing."""
        from percussion_gym.demo.resample import resample_demonstration

        return resample_demonstration(self, rate_hz, method=method)

    def summary(self) -> dict[str, Any]:
        """Figures ``percussion-gym inspect`` reports (JSON-serialisable)."""
        from percussion_gym.demo.inspect import summarize

        return summarize(self)
