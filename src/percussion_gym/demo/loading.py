"""One entry point for every demonstration source: ``builtin:NAME[/SEED]``,
``suite:STYLE/PERFORMER`` (:mod:`percussion_gym.demo.suite`), a file
path (format from the suffix and content, or given), or a Demonstration.

The gap policy runs here, after any reader: interior gaps up to ``max_fill_s``
(default 50 ms) are interpolated, missing samples at the ends are trimmed, and longer
gaps are kept as missing (``long_gaps="keep"``), split at (:func:`load_segments`)
or refused (``"error"``). What was done is in ``metadata["gap_report"]``.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

from percussion_gym.demo.demonstration import Demonstration
from percussion_gym.demo.gaps import DEFAULT_MAX_FILL_S, handle_gaps
from percussion_gym.errors import DemonstrationError

FORMATS = ("npz", "csv", "vicon-nexus", "vicon-object", "c3d", "rosbag", "video")
ROSBAG_SUFFIXES = (".bag", ".mcap", ".db3")


def _reader(fmt: str) -> Callable[..., Demonstration]:
    """The reader function of a format (imported lazily: optional extras)."""
    if fmt in ("npz", "csv"):
        from percussion_gym.demo.readers import native

        return native.read_npz if fmt == "npz" else native.read_csv
    if fmt in ("vicon-nexus", "vicon-object"):
        from percussion_gym.demo.readers import vicon

        return vicon.read_vicon_nexus_csv if fmt == "vicon-nexus" else vicon.read_vicon_object_csv
    if fmt == "c3d":
        from percussion_gym.demo.readers.c3d import read_c3d

        return read_c3d
    if fmt == "rosbag":
        from percussion_gym.demo.readers.rosbag import read_rosbag

        return read_rosbag
    if fmt == "video":
        from percussion_gym.demo.readers.video import read_video

        return read_video
    raise DemonstrationError(f"unknown format {fmt!r}; expected one of {FORMATS}")


def _sniff_csv(path: Path) -> str:
    """Tell our CSV from Vicon exports by their first lines."""
    try:
        with open(path, "rb") as handle:
            head = handle.read(4096).decode("utf-8", errors="replace")
    except OSError as exc:
        raise DemonstrationError(f"{path}: cannot be read ({exc.strerror})") from None
    first = [line.strip().strip(",").strip() for line in head.splitlines() if line.strip().strip(",")]
    if not first:
        raise DemonstrationError(f"{path}: file is empty")
    if first[0].startswith("#") or first[0].startswith("t_s"):
        return "csv"
    for line in first[:50]:
        if line == "Trajectories":
            return "vicon-nexus"
        if line in ("Objects", "Segments", "Model Outputs"):
            return "vicon-object"
    raise DemonstrationError(
        f"{path}: unrecognised CSV: expected the percussion_gym header ('# percussion_gym demonstration v1' "
        "or a 't_s,...' column row) or a Vicon export section ('Trajectories', 'Objects', 'Segments')"
    )


def detect_format(path: str | os.PathLike) -> str:
    """Format name of a recording from its suffix (and, for CSV, its first lines)."""
    path = Path(path)
    if not path.exists():
        raise DemonstrationError(f"{path}: file not found")
    suffix = path.suffix.lower()
    if path.is_dir() or suffix in ROSBAG_SUFFIXES:
        return "rosbag"
    if suffix == ".npz":
        return "npz"
    if suffix == ".c3d":
        return "c3d"
    if suffix in (".csv", ".txt"):
        return _sniff_csv(path)
    from percussion_gym.demo.readers.video import VIDEO_SUFFIXES

    if suffix in VIDEO_SUFFIXES:
        return "video"
    raise DemonstrationError(
        f"{path}: unknown file type {suffix!r}; expected .npz, .csv, .c3d, .bag, .mcap/.db3, a ROS 2 bag "
        f"folder or a video (.mp4, .avi, .mov, .mkv) (or pass format= one of {FORMATS})"
    )


def read_raw(source: Any, *, format: str | None = None, truth: bool = False, **options: Any) -> Demonstration:
    """The demonstration exactly as the source holds it (no gap policy)."""
    if isinstance(source, Demonstration):
        return source
    text = str(source)
    if text.startswith("builtin:"):
        from percussion_gym.demo.synthetic import load_builtin

        if options:
            raise DemonstrationError(f"{text}: built-in demonstrations take no reader options, got {sorted(options)}")
        return load_builtin(text, truth=truth)
    if text.startswith("suite:"):
        from percussion_gym.demo.suite import load_suite

        if options:
            raise DemonstrationError(f"{text}: suite performances take no reader options, got {sorted(options)}")
        return load_suite(text, truth=truth)
    fmt = format or detect_format(text)
    return _reader(fmt)(Path(text), **options)


def load_segments(
    source: Any,
    *,
    format: str | None = None,
    max_fill_s: float = DEFAULT_MAX_FILL_S,
    long_gaps: str = "split",
    truth: bool = False,
    **options: Any,
) -> list[Demonstration]:
    """Read ``source`` and apply the gap policy; with ``long_gaps="split"`` (the
    default here) every stretch between long gaps is its own demonstration. The options
    ``audio=FILE`` (a recording of the sound, :func:`percussion_gym.demo.recording.read_recording`)
    and ``audio_offset_s`` (audio time − motion time, default 0) attach a recording."""
    audio, audio_offset_s = options.pop("audio", None), options.pop("audio_offset_s", 0.0)
    raw = read_raw(source, format=format, truth=truth, **options)
    if audio is not None:
        from percussion_gym.demo.recording import attach, read_recording

        try:
            offset = float(audio_offset_s)
        except (TypeError, ValueError):
            raise DemonstrationError(f"audio_offset_s must be a number of seconds, got {audio_offset_s!r}") from None
        raw = attach(raw, read_recording(audio), offset)
    segments, report = handle_gaps(raw, max_fill_s=max_fill_s, long_gaps=long_gaps)
    for segment in segments:
        segment.metadata["gap_report"] = report.as_dict()
    return segments


def load_demonstration(
    source: Any,
    *,
    format: str | None = None,
    max_fill_s: float = DEFAULT_MAX_FILL_S,
    long_gaps: str = "keep",
    truth: bool = False,
    **options: Any,
) -> Demonstration:
    """Read one demonstration from ``source`` (path, ``builtin:NAME[/SEED]`` or a
    Demonstration) and apply the gap policy (``long_gaps``: ``keep`` or ``error``).
    ``truth=True`` gives a built-in's noise-free ground truth. Reader options (e.g.
    ``subject=``, ``reference_subject=``, ``topic=``) pass through."""
    if long_gaps == "split":
        raise DemonstrationError("long_gaps='split' gives several demonstrations: use load_segments()")
    (demo,) = load_segments(
        source, format=format, max_fill_s=max_fill_s, long_gaps=long_gaps, truth=truth, **options
    )
    return demo
