"""ROS bags with pose topics -> :class:`Demonstration`.

Reads ROS 1 ``.bag`` files, ROS 2 bag folders and bare ROS 2 ``.mcap``/``.db3``
files through ``rosbags.highlevel.AnyReader`` (the ``rosbag`` extra). The instrument
topic carries ``geometry_msgs/msg/TransformStamped`` (as ``vicon_bridge`` publishes
on ``vicon/<subject>/<segment>``) or ``geometry_msgs/msg/PoseStamped``; times come
from ``header.stamp``, sorted (bag order is receive order, which may differ).

A motion-capture bridge publishes nothing while the body is occluded, so the samples
are put on a regular grid at the stream's nominal rate (``rate_hz``, or one over the
median stamp step): grid points between two messages more than 1.5 nominal steps
apart are missing. A ``reference_topic`` (the shoulder) is interpolated onto that
grid, never extrapolated, and the instrument is expressed in its frame.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from percussion_gym.demo.demonstration import Demonstration
from percussion_gym.demo.frames import relative_pose
from percussion_gym.demo.resample import interpolate_pose_on, regular_grid
from percussion_gym.errors import DemonstrationError
from percussion_gym.fileio import temporary_beside

TRANSFORM = "geometry_msgs/msg/TransformStamped"
POSE = "geometry_msgs/msg/PoseStamped"
POSE_TYPES = (TRANSFORM, POSE)
MAX_STEP_FACTOR = 1.5  # a gap is more than this many nominal steps between messages
MAX_POSITION_M = 1e4
UNIT_QUAT_TOLERANCE = 1e-3
MAX_GRID_PER_MESSAGE = 50  # grid samples per message beyond which the stamps are damage
INSTALL_HINT = 'pip install "percussion-gym[rosbag]"'


@dataclass
class _Stream:
    """One topic's messages, sorted by header stamp (invalid ones flagged)."""

    topic: str
    stamp_ns: np.ndarray  # (N,) int64
    position_m: np.ndarray  # (N, 3)
    quat_xyzw: np.ndarray  # (N, 4)
    valid: np.ndarray  # (N,) bool: finite, non-zero quaternion
    n_messages: int


# ---------------------------------------------------------------- reading
def _import_anyreader() -> Any:
    try:
        from rosbags.highlevel import AnyReader
    except ImportError:
        raise DemonstrationError(f"reading ROS bags needs rosbags: {INSTALL_HINT}") from None
    return AnyReader


def _check_path(path: Path) -> None:
    if not path.exists():
        raise DemonstrationError(f"{path}: file not found")
    if path.is_dir():
        if not (path / "metadata.yaml").is_file():
            raise DemonstrationError(f"{path}: not a ROS 2 bag folder (no metadata.yaml)")
    elif path.suffix not in (".bag", ".mcap", ".db3"):
        raise DemonstrationError(
            f"{path}: unknown ROS bag type {path.suffix!r}; expected a ROS 1 .bag file, "
            "a ROS 2 bag folder or a .mcap/.db3 file"
        )
    elif path.stat().st_size == 0:
        raise DemonstrationError(f"{path}: file is empty")


def _resolve_topic(topics: Mapping[str, str | None], wanted: str, path: Path, what: str) -> str:
    """The bag's name for ``wanted`` (a leading '/' is optional)."""
    for candidate in (wanted, "/" + wanted.lstrip("/"), wanted.lstrip("/")):
        if candidate in topics:
            return candidate
    pose_topics = sorted(t for t, kind in topics.items() if kind in POSE_TYPES)
    raise DemonstrationError(
        f"{path}: no {what} topic {wanted!r}; pose topics in the bag: {pose_topics}, all topics: {sorted(topics)}"
    )


def _choose_topic(topics: Mapping[str, str | None], topic: str | None, path: Path) -> str:
    """The instrument topic: the one given, or the bag's only pose topic."""
    if topic is not None:
        return _resolve_topic(topics, topic, path, "instrument")
    pose_topics = sorted(t for t, kind in topics.items() if kind in POSE_TYPES)
    if len(pose_topics) == 1:
        return pose_topics[0]
    if not pose_topics:
        raise DemonstrationError(
            f"{path}: no pose topic ({' or '.join(POSE_TYPES)}) in the bag; topics: "
            f"{ {t: k for t, k in sorted(topics.items())} }"
        )
    raise DemonstrationError(f"{path}: several pose topics {pose_topics}; pass topic= to choose the instrument")


def _check_type(topics: Mapping[str, str | None], topic: str, path: Path) -> None:
    if topics[topic] not in POSE_TYPES:
        raise DemonstrationError(f"{path}: topic {topic!r} carries {topics[topic]}; expected {' or '.join(POSE_TYPES)}")


def _stamp_ns(stamp: Any) -> int:
    """Nanoseconds of a header stamp (ROS 2 ``sec``/``nanosec``, ROS 1 ``secs``/``nsecs``)."""
    sec = stamp.sec if hasattr(stamp, "sec") else stamp.secs
    nsec = stamp.nanosec if hasattr(stamp, "nanosec") else stamp.nsecs
    return int(sec) * 1_000_000_000 + int(nsec)


def _pose_fields(msg: Any, msgtype: str) -> tuple[int, tuple[float, ...], tuple[float, ...]]:
    """(stamp ns, position, quaternion x y z w) of one message."""
    if msgtype == TRANSFORM:
        p, q = msg.transform.translation, msg.transform.rotation
    else:
        p, q = msg.pose.position, msg.pose.orientation
    return _stamp_ns(msg.header.stamp), tuple(map(float, (p.x, p.y, p.z))), tuple(map(float, (q.x, q.y, q.z, q.w)))


def _collect(reader: Any, wanted: list[str]) -> dict[str, list]:
    """Raw (stamp, position, quaternion) per wanted topic, in bag order."""
    rows: dict[str, list] = {topic: [] for topic in wanted}
    connections = [c for c in reader.connections if c.topic in rows]
    for connection, _, raw in reader.messages(connections=connections):
        msg = reader.deserialize(raw, connection.msgtype)
        rows[connection.topic].append(_pose_fields(msg, connection.msgtype))
    return rows


def _read_rows(
    path: Path, topic: str | None, reference_topic: str | None
) -> tuple[dict[str, list], str, str | None, dict]:
    """Open the bag, pick the topics, read their messages."""
    AnyReader = _import_anyreader()
    _check_path(path)
    try:
        with AnyReader([path]) as reader:
            topics = {name: info.msgtype for name, info in reader.topics.items()}
            chosen = _choose_topic(topics, topic, path)
            reference = None if reference_topic is None else _resolve_topic(topics, reference_topic, path, "reference")
            wanted = [chosen] + ([reference] if reference and reference != chosen else [])
            for name in wanted:
                _check_type(topics, name, path)
            rows = _collect(reader, wanted)
            info = {"ros_version": 2 if reader.is2 else 1, "msgtype": topics[chosen]}
    except DemonstrationError:
        raise
    except Exception as exc:  # noqa: BLE001 -- rosbags, sqlite3, struct, yaml... all mean "damaged bag"
        raise DemonstrationError(f"{path}: cannot read the ROS bag: {type(exc).__name__}: {exc}") from None
    return rows, chosen, reference, info


def _stream(rows: list, topic: str, path: Path) -> _Stream:
    """Sort one topic's messages by header stamp; refuse repeated stamps and bad values."""
    where = f"{path}: topic {topic!r}"
    if len(rows) < 2:
        raise DemonstrationError(f"{where} has {len(rows)} message(s); expected at least 2")
    stamps = np.array([r[0] for r in rows], dtype=np.int64)
    position = np.array([r[1] for r in rows], dtype=np.float64)
    quat = np.array([r[2] for r in rows], dtype=np.float64)
    order = np.argsort(stamps, kind="stable")
    same = np.flatnonzero(np.diff(stamps[order]) == 0)
    if same.size:
        i, j = sorted(order[same[0] : same[0] + 2])
        raise DemonstrationError(
            f"{where}: messages {i} and {j} have the same header stamp {stamps[i] / 1e9:.9f} s; "
            "expected distinct time stamps"
        )
    with np.errstate(over="ignore", invalid="ignore"):
        norm = np.linalg.norm(quat, axis=1)
        valid = np.isfinite(position).all(axis=1) & np.isfinite(quat).all(axis=1) & (norm > 1e-6)
        _check_values(position, norm, valid, where)
    return _Stream(topic, stamps[order], position[order], quat[order], valid[order], len(rows))


def _check_values(position: np.ndarray, norm: np.ndarray, valid: np.ndarray, where: str) -> None:
    """Non-unit quaternions and absurd positions are damage, not occlusion."""
    bad = np.flatnonzero(valid & (np.abs(norm - 1.0) > UNIT_QUAT_TOLERANCE))
    if bad.size:
        raise DemonstrationError(
            f"{where}: message {bad[0]} has a quaternion of norm {norm[bad[0]]:.6g}; expected a unit quaternion"
        )
    bad = np.flatnonzero(valid & (np.abs(np.where(valid[:, None], position, 0.0)) > MAX_POSITION_M).any(axis=1))
    if bad.size:
        raise DemonstrationError(
            f"{where}: message {bad[0]} puts the body {np.abs(position[bad[0]]).max():.3g} m from the origin; "
            f"expected positions within {MAX_POSITION_M:g} m"
        )


def _seconds(stream: _Stream, zero_ns: int) -> np.ndarray:
    return (stream.stamp_ns - zero_ns) / 1e9


def _nominal_rate_hz(t_s: np.ndarray) -> float:
    """Rate from the median stamp step, refined to the whole number of such steps
    the stream spans (so stamp jitter does not bend the grid)."""
    step = float(np.median(np.diff(t_s)))
    span = float(t_s[-1] - t_s[0])
    n_steps = round(span / step)
    return n_steps / span if n_steps >= 1 else 1.0 / step


def _valid_times(stream: _Stream, zero_ns: int, path: Path) -> np.ndarray:
    t_s = _seconds(stream, zero_ns)[stream.valid]
    if t_s.size < 2:
        raise DemonstrationError(
            f"{path}: topic {stream.topic!r} has {t_s.size} valid message(s) of {stream.n_messages}; expected at least 2"
        )
    return t_s


def _grid(duration_s: float, rate_hz: float, stream: _Stream, path: Path) -> np.ndarray:
    """The regular time grid, refused when it would dwarf the messages (damaged stamps)."""
    n_grid = duration_s * rate_hz
    if n_grid > MAX_GRID_PER_MESSAGE * stream.n_messages + 1000:
        raise DemonstrationError(
            f"{path}: topic {stream.topic!r}: {stream.n_messages} messages span {duration_s:.6g} s, "
            f"{n_grid:.3g} samples at {rate_hz:.6g} Hz; the header stamps look damaged"
        )
    return regular_grid(duration_s, rate_hz)


def _on_grid(
    stream: _Stream, t_grid: np.ndarray, zero_ns: int, rate_hz: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pose at the grid times; missing where the stream has a gap or no data."""
    return interpolate_pose_on(
        _seconds(stream, zero_ns),
        stream.position_m,
        stream.quat_xyzw,
        stream.valid,
        t_grid,
        "linear",
        MAX_STEP_FACTOR / rate_hz,
    )


def _relative_to(position, quat, missing, ref_position, ref_quat, ref_missing):
    """Instrument in the reference frame; missing where either is."""
    missing = missing | ref_missing
    ref_quat = np.where(missing[:, None], (0.0, 0.0, 0.0, 1.0), ref_quat)
    own_quat = np.where(missing[:, None], (0.0, 0.0, 0.0, 1.0), quat)
    rel_position, rel_rotation = relative_pose(
        np.nan_to_num(position), Rotation.from_quat(own_quat), np.nan_to_num(ref_position), Rotation.from_quat(ref_quat)
    )
    return rel_position, rel_rotation.as_quat(), missing


def read_rosbag(
    path: str | os.PathLike,
    *,
    topic: str | None = None,
    reference_topic: str | None = None,
    rate_hz: float | None = None,
    name: str | None = None,
) -> Demonstration:
    """Instrument pose from a ROS bag's pose topic (see the module docstring).

    ``topic``: the instrument topic (default: the bag's only pose topic);
    ``reference_topic``: a body to express it in; ``rate_hz``: the instrument
    stream's nominal rate, which is the grid's rate and sets the gap threshold
    (1.5 / rate_hz); default: estimated from the median stamp step.
    """
    path = Path(path)
    if rate_hz is not None and not (np.isfinite(rate_hz) and rate_hz > 0):
        raise DemonstrationError(f"{path}: rate_hz must be a positive number of Hz, got {rate_hz}")
    rows, chosen, reference, info = _read_rows(path, topic, reference_topic)
    if reference == chosen:
        raise DemonstrationError(f"{path}: the reference topic {reference!r} is the instrument topic")
    stream = _stream(rows[chosen], chosen, path)
    zero_ns = int(stream.stamp_ns[stream.valid][0]) if stream.valid.any() else int(stream.stamp_ns[0])
    t_valid = _valid_times(stream, zero_ns, path)
    rate = _nominal_rate_hz(t_valid) if rate_hz is None else float(rate_hz)
    t_grid = _grid(t_valid[-1], rate, stream, path)
    position, quat, missing = _on_grid(stream, t_grid, zero_ns, rate)
    if reference is not None:
        ref = _stream(rows[reference], reference, path)
        ref_rate = _nominal_rate_hz(_valid_times(ref, zero_ns, path))
        position, quat, missing = _relative_to(position, quat, missing, *_on_grid(ref, t_grid, zero_ns, ref_rate))
    metadata = {
        "source": str(path),
        "format": "rosbag",
        "topic": chosen,
        "reference_topic": reference,
        "rate_hz": rate,
        "n_messages": stream.n_messages,
        **info,
    }
    return _construct(path, t_grid, position, quat, missing, name or path.stem, metadata, zero_ns / 1e9)


def _construct(path, t_s, position, quat, missing, name, metadata, offset_s) -> Demonstration:
    """The Demonstration, with the file name in any validation error."""
    try:
        return Demonstration(t_s, position, quat, missing=missing, name=name, metadata=metadata, time_offset_s=offset_s)
    except DemonstrationError as exc:
        if str(path) in str(exc):
            raise
        raise DemonstrationError(f"{path}: {exc}") from None


# ---------------------------------------------------------------- writing
def _msgtype_name(msgtype: str) -> str:
    for full in POSE_TYPES:
        if msgtype in (full, full.rsplit("/", 1)[-1], full.replace("/msg/", "/")):
            return full
    raise DemonstrationError(f"unknown pose message type {msgtype!r}; expected 'TransformStamped' or 'PoseStamped'")


def _samples(path: Path, topic: str, t_s: Any, position_m: Any, quat_xyzw: Any, receive_t_s: Any = None) -> list:
    """(receive ns, stamp ns, position, quaternion) per published row (rows with NaN are skipped)."""
    t = np.asarray(t_s, dtype=np.float64).reshape(-1)
    position = np.asarray(position_m, dtype=np.float64)
    quat = np.asarray(quat_xyzw, dtype=np.float64)
    receive = t if receive_t_s is None else np.asarray(receive_t_s, dtype=np.float64).reshape(-1)
    n = t.size
    if position.shape != (n, 3) or quat.shape != (n, 4) or receive.shape != (n,):
        raise DemonstrationError(
            f"{path}: topic {topic!r}: expected {n} positions (n, 3), quaternions (n, 4) and receive times, "
            f"got {position.shape}, {quat.shape}, {receive.shape}"
        )
    if not (np.isfinite(t).all() and np.isfinite(receive).all() and (t >= 0).all() and (receive >= 0).all()):
        raise DemonstrationError(f"{path}: topic {topic!r}: time stamps must be finite and non-negative seconds")
    published = np.isfinite(position).all(axis=1) & np.isfinite(quat).all(axis=1)
    stamp_ns = np.round(t * 1e9).astype(np.int64)
    receive_ns = np.round(receive * 1e9).astype(np.int64)
    return [(int(receive_ns[i]), int(stamp_ns[i]), position[i], quat[i]) for i in np.flatnonzero(published)]


def _message(
    typestore: Any, msgtype: str, stamp_ns: int, position, quat, frame_id: str, child: str, seq: int, ros1: bool
):
    """A TransformStamped or PoseStamped message object."""
    types = typestore.types
    stamp = types["builtin_interfaces/msg/Time"](sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000)
    header_args = {"seq": seq} if ros1 else {}
    header = types["std_msgs/msg/Header"](**header_args, stamp=stamp, frame_id=frame_id)
    q = types["geometry_msgs/msg/Quaternion"](x=float(quat[0]), y=float(quat[1]), z=float(quat[2]), w=float(quat[3]))
    if msgtype == TRANSFORM:
        v = types["geometry_msgs/msg/Vector3"](x=float(position[0]), y=float(position[1]), z=float(position[2]))
        transform = types["geometry_msgs/msg/Transform"](translation=v, rotation=q)
        return types[TRANSFORM](header=header, child_frame_id=child, transform=transform)
    p = types["geometry_msgs/msg/Point"](x=float(position[0]), y=float(position[1]), z=float(position[2]))
    return types[POSE](header=header, pose=types["geometry_msgs/msg/Pose"](position=p, orientation=q))


def _open_writer(target: Path, version: int, storage: str) -> tuple[Any, Any, bool]:
    """(rosbags writer, typestore, is ROS 1) for the temporary target."""
    from rosbags.typesys import Stores, get_typestore

    if version == 1:
        from rosbags.rosbag1 import Writer

        return Writer(target), get_typestore(Stores.ROS1_NOETIC), True
    from rosbags.rosbag2 import StoragePlugin, Writer

    plugin = {"sqlite3": StoragePlugin.SQLITE3, "mcap": StoragePlugin.MCAP}[storage]
    return (
        Writer(target, version=Writer.VERSION_LATEST, storage_plugin=plugin),
        get_typestore(Stores.ROS2_HUMBLE),
        False,
    )


def _check_destination(path: Path, version: int, storage: str) -> None:
    if version not in (1, 2):
        raise DemonstrationError(f"{path}: ROS bag version must be 1 or 2, got {version!r}")
    if storage not in ("sqlite3", "mcap"):
        raise DemonstrationError(f"{path}: ROS 2 storage must be 'sqlite3' or 'mcap', got {storage!r}")
    if version == 1 and path.suffix != ".bag":
        raise DemonstrationError(f"{path}: a ROS 1 bag must be named *.bag")
    if version == 2 and path.exists():
        raise DemonstrationError(f"{path}: exists already; a ROS 2 bag folder is never overwritten")


def _write_all(writer, typestore, ros1: bool, msgtype: str, streams: dict, frame_id: str, child_frame_id) -> None:
    """Write every topic's messages in receive-time order."""
    serialize = typestore.serialize_ros1 if ros1 else typestore.serialize_cdr
    with writer:
        connections = {topic: writer.add_connection(topic, msgtype, typestore=typestore) for topic in streams}
        queue = sorted((row[0], topic, seq, row) for topic, rows in streams.items() for seq, row in enumerate(rows))
        for receive_ns, topic, seq, (_, stamp_ns, position, quat) in queue:
            child = child_frame_id if child_frame_id is not None else topic.strip("/")
            msg = _message(typestore, msgtype, stamp_ns, position, quat, frame_id, child, seq, ros1)
            writer.write(connections[topic], receive_ns, serialize(msg, msgtype))


def write_rosbag(
    path: str | os.PathLike,
    topic: str,
    t_s: Any,
    position_m: Any,
    quat_xyzw: Any,
    *,
    msgtype: str = "TransformStamped",
    version: int = 1,
    frame_id: str = "world",
    child_frame_id: str | None = None,
    extra_topics: Mapping[str, tuple[Any, Any, Any]] | None = None,
    receive_t_s: Any = None,
    storage: str = "sqlite3",
) -> Path:
    """Write pose messages (``TransformStamped`` or ``PoseStamped``) on ``topic`` as a
    ROS 1 ``.bag`` (``version=1``) or a ROS 2 bag folder (``version=2``, ``storage``
    ``"sqlite3"`` or ``"mcap"``). ``t_s``: header stamps in seconds; rows with NaN are
    not published (an occluded body). ``extra_topics``: further topics, name ->
    ``(t_s, position_m, quat_xyzw)``. ``receive_t_s``: bag (receive) times of the
    main topic, default the stamps. Atomic: nothing is left at ``path`` on failure."""
    path = Path(path)
    full_type = _msgtype_name(msgtype)
    _check_destination(path, version, storage)
    streams = {topic: _samples(path, topic, t_s, position_m, quat_xyzw, receive_t_s)}
    for name, (t, p, q) in (extra_topics or {}).items():
        streams[name] = _samples(path, name, t, p, q)
    try:
        import rosbags  # noqa: F401
    except ImportError:
        raise DemonstrationError(f"writing ROS bags needs rosbags: {INSTALL_HINT}") from None
    with temporary_beside(path) as target:
        try:
            writer, typestore, ros1 = _open_writer(target, version, storage)
            _write_all(writer, typestore, ros1, full_type, streams, frame_id, child_frame_id)
        except DemonstrationError:
            raise
        except Exception as exc:  # noqa: BLE001 - report any rosbags failure as ours
            raise DemonstrationError(f"{path}: cannot write the ROS bag: {type(exc).__name__}: {exc}") from None
        os.replace(target, path)
    return path
