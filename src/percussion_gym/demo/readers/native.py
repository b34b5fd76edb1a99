"""The project's own demonstration formats: NPZ (everything, including audio) and
CSV (poses and metadata; audio is not stored).

CSV layout (one header block of ``#`` lines, then a column-name row, then data)::

    # percussion_gym demonstration v1
    # name: samba/0 (measured)
    # metadata: {"source": "synthetic"}
    t_s,x_m,y_m,z_m,qx,qy,qz,qw,missing
    0.000000000,0.35,-0.15,-0.2,0,0,0,1,0
    0.003333333,,,,,,,,1

Quaternions are scalar-last (x, y, z, w), positions in metres in the shoulder
frame. ``missing`` is 0/1; a missing row may leave its pose cells empty. Each
further pose stream adds the same nine columns prefixed ``NAME.`` (``hand.x_m``...).
The ``#`` lines and the ``missing`` column are optional when reading.
"""

from __future__ import annotations

import io
import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from percussion_gym.demo.demonstration import AudioClip, Demonstration
from percussion_gym.errors import DemonstrationError
from percussion_gym.fileio import atomic_output

FORMAT_TAG = "percussion_gym demonstration v1"
POSE_COLUMNS = ("x_m", "y_m", "z_m", "qx", "qy", "qz", "qw")
REQUIRED_COLUMNS = ("t_s",) + POSE_COLUMNS


# -------------------------------------------------------------------- CSV
def write_csv(demo: Demonstration, path: str | os.PathLike) -> Path:
    """Write ``demo`` as the documented CSV (atomically)."""
    path = Path(path)
    header = [f"# {FORMAT_TAG}", f"# name: {demo.name}", f"# metadata: {json.dumps(demo.metadata)}"]
    names = ["t_s", *POSE_COLUMNS, "missing"]
    blocks = [demo.t[:, None], demo.position, demo.quat_xyzw, demo.missing[:, None]]
    for stream_name, stream in demo.streams.items():
        names += [f"{stream_name}.{c}" for c in (*POSE_COLUMNS, "missing")]
        blocks += [stream.position, stream.quat_xyzw, stream.missing[:, None]]
    table = np.hstack([np.asarray(b, dtype=np.float64) for b in blocks])
    text = io.StringIO()
    text.write("\n".join(header) + "\n" + ",".join(names) + "\n")
    for row in table:
        text.write(",".join("" if np.isnan(v) else repr(float(v)) for v in row) + "\n")
    with atomic_output(path) as handle:
        handle.write(text.getvalue().encode("utf-8"))
    return path


def _parse_header(lines: list[str], path: Path) -> tuple[str | None, dict[str, Any], int]:
    """Name, metadata and the index of the column-name line."""
    name, metadata = None, {}
    i = 0
    while i < len(lines) and lines[i].startswith("#"):
        body = lines[i][1:].strip()
        if body.startswith("name:"):
            name = body[len("name:") :].strip()
        elif body.startswith("metadata:"):
            try:
                metadata = json.loads(body[len("metadata:") :])
            except ValueError as exc:
                raise DemonstrationError(f"{path}: line {i + 1}: metadata is not valid JSON ({exc})") from None
            if not isinstance(metadata, dict):
                raise DemonstrationError(f"{path}: line {i + 1}: metadata must be a JSON object")
        i += 1
    return name, metadata, i


def _parse_cells(rows: list[list[str]], columns: list[str], first_line: int, path: Path) -> np.ndarray:
    """Numeric table from text cells; empty cells become NaN. Errors name line and column."""
    table = np.full((len(rows), len(columns)), np.nan)
    for r, cells in enumerate(rows):
        if len(cells) != len(columns):
            raise DemonstrationError(
                f"{path}: line {first_line + r}: expected {len(columns)} cells, got {len(cells)}"
            )
        for c, cell in enumerate(cells):
            cell = cell.strip()
            if not cell:
                continue
            try:
                table[r, c] = float(cell)
            except ValueError:
                raise DemonstrationError(
                    f"{path}: line {first_line + r}, column {columns[c]!r}: {cell[:20]!r} is not a number"
                ) from None
    return table


def _pose_from_table(table, index, prefix, path, first_line):
    """(position, quat, missing) of one stream; empty pose cells need missing=1."""
    cols = [index[prefix + c] for c in POSE_COLUMNS]
    pose = table[:, cols]
    if prefix + "missing" in index:
        flag = table[:, index[prefix + "missing"]]
        bad = np.flatnonzero(~np.isin(flag, (0.0, 1.0)))
        if bad.size:
            raise DemonstrationError(
                f"{path}: line {first_line + bad[0]}, column {prefix + 'missing'!r}: expected 0 or 1"
            )
        missing = flag == 1.0
    else:
        missing = np.zeros(table.shape[0], dtype=bool)
    bad = np.flatnonzero(~missing & ~np.isfinite(pose).all(axis=1))
    if bad.size:
        col = POSE_COLUMNS[int(np.flatnonzero(~np.isfinite(pose[bad[0]]))[0])]
        raise DemonstrationError(
            f"{path}: line {first_line + bad[0]}, column {prefix + col!r}: empty or non-finite value "
            "in a sample not marked missing"
        )
    return pose[:, :3], pose[:, 3:], missing


def read_csv(path: str | os.PathLike, *, name: str | None = None) -> Demonstration:
    """Read the documented CSV into a :class:`Demonstration`."""
    path = Path(path)
    text = _read_text(path)
    lines = [line for line in text.splitlines()]
    file_name, metadata, header_at = _parse_header(lines, path)
    if header_at >= len(lines) or not lines[header_at].strip():
        raise DemonstrationError(f"{path}: no column-name row; expected {','.join(REQUIRED_COLUMNS)},...")
    columns = [c.strip() for c in lines[header_at].split(",")]
    index = {c: i for i, c in enumerate(columns)}
    if len(index) != len(columns):
        dup = next(c for c in columns if columns.count(c) > 1)
        raise DemonstrationError(f"{path}: line {header_at + 1}: column {dup!r} appears twice")
    absent = [c for c in REQUIRED_COLUMNS if c not in index]
    if absent:
        raise DemonstrationError(
            f"{path}: line {header_at + 1}: missing column(s) {absent}; expected {','.join(REQUIRED_COLUMNS)}[,missing]"
        )
    rows = [line.split(",") for line in lines[header_at + 1 :] if line.strip()]
    if not rows:
        raise DemonstrationError(f"{path}: no data rows after the column-name row")
    first_line = header_at + 2
    table = _parse_cells(rows, columns, first_line, path)
    t = table[:, index["t_s"]]
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        raise DemonstrationError(f"{path}: line {first_line + bad[0]}, column 't_s': missing or non-finite time")
    position, quat, missing = _pose_from_table(table, index, "", path, first_line)
    prefixes = sorted({c.split(".", 1)[0] for c in columns if "." in c})
    streams = {}
    for prefix in prefixes:
        absent = [prefix + "." + c for c in POSE_COLUMNS if prefix + "." + c not in index]
        if absent:
            raise DemonstrationError(f"{path}: line {header_at + 1}: stream {prefix!r} lacks column(s) {absent}")
        streams[prefix] = _pose_from_table(table, index, prefix + ".", path, first_line)
    return _construct(path, t, position, quat, missing, streams, None, name or file_name or path.stem, metadata)


# -------------------------------------------------------------------- NPZ
def write_npz(demo: Demonstration, path: str | os.PathLike) -> Path:
    """Write ``demo`` (poses, streams, audio, metadata) as NPZ (atomically)."""
    path = Path(path)
    arrays: dict[str, np.ndarray] = {
        "format": np.array(FORMAT_TAG),
        "name": np.array(demo.name),
        "metadata_json": np.array(json.dumps(demo.metadata)),
        "t_s": demo.t,
        "position_m": demo.position,
        "quat_xyzw": demo.quat_xyzw,
        "missing": demo.missing,
        "time_offset_s": np.array(demo.time_offset_s),
    }
    for stream_name, stream in demo.streams.items():
        arrays[f"stream/{stream_name}/position_m"] = stream.position
        arrays[f"stream/{stream_name}/quat_xyzw"] = stream.quat_xyzw
        arrays[f"stream/{stream_name}/missing"] = stream.missing
    if demo.audio is not None:
        arrays["audio_samples"] = demo.audio.samples
        arrays["audio_rate_hz"] = np.array(demo.audio.rate_hz)
        arrays["audio_offset_s"] = np.array(demo.audio.offset_s)
    with atomic_output(path) as handle:
        np.savez_compressed(handle, **arrays)
    return path


def _npz_array(archive, key: str, path: Path, shape_tail: tuple | None = None) -> np.ndarray:
    if key not in archive.files:
        raise DemonstrationError(f"{path}: array {key!r} is missing; expected a percussion_gym NPZ")
    try:
        value = archive[key]
    except Exception as exc:  # zlib/zip/format errors from a damaged member
        raise DemonstrationError(f"{path}: array {key!r} cannot be read ({type(exc).__name__}: {exc})") from None
    if shape_tail is not None and (value.ndim != 1 + len(shape_tail) or value.shape[1:] != shape_tail):
        raise DemonstrationError(f"{path}: array {key!r} has shape {value.shape}, expected (N, {shape_tail})")
    if value.dtype.kind not in "fiub" and key not in ("format", "name", "metadata_json"):
        raise DemonstrationError(f"{path}: array {key!r} has dtype {value.dtype}, expected numbers")
    return value


def read_npz(path: str | os.PathLike, *, name: str | None = None) -> Demonstration:
    """Read a demonstration written by :func:`write_npz`."""
    path = Path(path)
    try:
        archive = np.load(path, allow_pickle=False)
    except FileNotFoundError:
        raise DemonstrationError(f"{path}: file not found") from None
    except Exception as exc:  # a damaged archive surfaces as many zipfile/zlib/numpy errors
        raise DemonstrationError(f"{path}: not a readable NPZ file ({type(exc).__name__}: {exc})") from None
    if not isinstance(archive, np.lib.npyio.NpzFile):
        raise DemonstrationError(f"{path}: holds a single array, expected a percussion_gym NPZ archive")
    with archive:
        tag = str(_npz_array(archive, "format", path))
        if tag != FORMAT_TAG:
            raise DemonstrationError(f"{path}: format tag {tag!r}, expected {FORMAT_TAG!r}")
        try:
            metadata = json.loads(str(_npz_array(archive, "metadata_json", path)))
        except ValueError:
            raise DemonstrationError(f"{path}: 'metadata_json' is not valid JSON") from None
        t = _npz_array(archive, "t_s", path, ())
        position = _npz_array(archive, "position_m", path, (3,))
        quat = _npz_array(archive, "quat_xyzw", path, (4,))
        missing = _npz_array(archive, "missing", path, ())
        streams = {}
        for key in archive.files:
            if key.startswith("stream/") and key.endswith("/position_m"):
                stream = key[len("stream/") : -len("/position_m")]
                streams[stream] = tuple(
                    _npz_array(archive, f"stream/{stream}/{part}", path, tail)
                    for part, tail in (("position_m", (3,)), ("quat_xyzw", (4,)), ("missing", ()))
                )
        audio = None
        if "audio_samples" in archive.files:
            audio = (
                _npz_array(archive, "audio_samples", path),
                float(_npz_array(archive, "audio_rate_hz", path)),
                float(_npz_array(archive, "audio_offset_s", path)),
            )
        offset = float(_npz_array(archive, "time_offset_s", path)) if "time_offset_s" in archive.files else 0.0
        stored_name = str(_npz_array(archive, "name", path)) if "name" in archive.files else path.stem
    return _construct(path, t, position, quat, missing, streams, audio, name or stored_name, metadata, offset)


# ---------------------------------------------------------------- shared
def _read_text(path: Path) -> str:
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise DemonstrationError(f"{path}: file not found") from None
    except OSError as exc:
        raise DemonstrationError(f"{path}: cannot be read ({exc.strerror})") from None
    if not data.strip():
        raise DemonstrationError(f"{path}: file is empty")
    return data.decode("utf-8", errors="replace")


def _construct(path, t, position, quat, missing, streams, audio, name, metadata, offset=0.0) -> Demonstration:
    """Build the Demonstration, prefixing the file name to validation errors."""
    try:
        clip = AudioClip(*audio) if audio is not None else None
        return Demonstration(
            t,
            position,
            quat,
            missing=missing,
            streams=streams,
            audio=clip,
            name=name,
            metadata=metadata,
            time_offset_s=offset,
        )
    except DemonstrationError as exc:
        raise DemonstrationError(f"{path}: {exc}") from None
