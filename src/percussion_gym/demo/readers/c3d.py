"""C3D marker recordings (Vicon Nexus, Qualisys, ...) -> :class:`Demonstration`.

The instrument is a rigid body carrying three or more markers; its pose per frame
comes from :func:`~percussion_gym.demo.rigid_body.fit_rigid_body` (origin at the
markers' centroid, x towards the first chosen marker, z normal to the first three).
A marker counts as occluded where its residual is negative or a coordinate is NaN;
a frame with fewer than three visible markers is missing. With
``reference_markers`` (e.g. the shoulder's) the instrument is expressed in the
reference body's frame.

Decoding is done by ezc3d (the ``c3d`` extra). ezc3d (1.7.2 tested) trusts the file:
a garbled parameter record (a negative dimension count, a CHAR parameter without
dimensions, an empty ``POINT:SCALE``...) makes it read out of bounds and kill the
interpreter with SIGSEGV, or loop for minutes allocating memory (a negative
``ROTATION:RATIO``). :func:`read_c3d` therefore first checks the layout in pure
Python (:func:`check_c3d_layout`): the header, every parameter record exactly as
ezc3d walks them, the parameters ezc3d indexes without checking, the per-frame loop
counts, and that the data section holds every frame. Only a file that passes
reaches ezc3d.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from percussion_gym.demo.demonstration import Demonstration
from percussion_gym.demo.frames import relative_pose
from percussion_gym.demo.rigid_body import MIN_MARKERS, fit_rigid_body
from percussion_gym.demo.units import length_factor
from percussion_gym.errors import DemonstrationError
from percussion_gym.fileio import temporary_beside

BLOCK_BYTES = 512
PROCESSORS = {84: "Intel", 85: "DEC"}  # 86 (MIPS) is not supported by ezc3d
CHAR, BYTE, INT, FLOAT = -1, 1, 2, 4
MAX_DIMENSIONS = 7
MAX_SUBFRAMES = 1000  # analog or rotation samples per frame; ezc3d loops over them even when empty
MAX_POSITION_M = 1e4  # coordinates beyond 10 km are damage, not motion
INSTALL_HINT = 'pip install "percussion-gym[c3d]"'


# ---------------------------------------------------------------- layout check
@dataclass
class _Param:
    kind: int  # CHAR, BYTE, INT or FLOAT
    dims: tuple[int, ...]
    raw: bytes


@dataclass
class C3dLayout:
    """What :func:`check_c3d_layout` found: enough to know ezc3d can read the file."""

    processor: str
    n_points: int
    n_frames: int
    first_frame: int
    point_rate_hz: float
    data_offset: int
    frame_bytes: int
    frames_wrapped: bool  # POINT:FRAMES above 32767, stored as a negative 16-bit number
    groups: dict[str, dict[str, _Param]] = field(repr=False, default_factory=dict)


def _int8(blob: bytes, pos: int) -> int:
    value = blob[pos]
    return value - 256 if value > 127 else value


def _uint16(blob: bytes, pos: int) -> int:
    return blob[pos] | (blob[pos + 1] << 8)


def _floats(raw: bytes, processor: str) -> np.ndarray:
    """32-bit floats as ezc3d decodes them (DEC: word-swapped, exponent offset by 1)."""
    data = np.frombuffer(raw, dtype=np.uint8).reshape(-1, 4)
    if processor == "DEC":
        data = data[:, [2, 3, 0, 1]].copy()
        data[:, 3] = np.where(data[:, 3] != 0, data[:, 3] - 1, 0)
    return data.reshape(-1).view("<f4").astype(np.float64)


def _decode(param: _Param, processor: str) -> np.ndarray:
    """Numeric parameter values, flat (BYTE and INT signed, as ezc3d reads them)."""
    if param.kind == FLOAT:
        return _floats(param.raw, processor)
    if param.kind == INT:
        return np.frombuffer(param.raw, dtype="<i2").astype(np.int64)
    return np.frombuffer(param.raw, dtype=np.int8).astype(np.int64)


def _check_header(blob: bytes, where: str) -> tuple[int, str]:
    """Parameter-section offset and processor type, from the 512-byte header."""
    if len(blob) == 0:
        raise DemonstrationError(f"{where}: file is empty; expected a C3D file")
    if len(blob) < BLOCK_BYTES + 4:
        raise DemonstrationError(
            f"{where}: {len(blob)} bytes is too short for a C3D file (512-byte header and a parameter section)"
        )
    if blob[1] != 0x50:
        raise DemonstrationError(f"{where}: not a C3D file (byte 2 is 0x{blob[1]:02x}, expected 0x50)")
    if blob[0] < 2:
        raise DemonstrationError(
            f"{where}: C3D header puts the parameter section at block {blob[0]}; expected block 2 or later"
        )
    start = (blob[0] - 1) * BLOCK_BYTES
    if len(blob) < start + 4:
        raise DemonstrationError(f"{where}: truncated C3D file: the parameter section (byte {start}) is missing")
    code = blob[start + 3]
    if code not in PROCESSORS:
        raise DemonstrationError(f"{where}: unsupported C3D processor type {code}; expected 84 (Intel) or 85 (DEC)")
    return start, PROCESSORS[code]


def _record_name(blob: bytes, pos: int, n_chars: int, end: int, where: str) -> str:
    if pos + n_chars + 2 > end:
        raise DemonstrationError(f"{where}: C3D parameter record at byte {pos - 2} runs past the parameter section")
    raw = blob[pos : pos + n_chars]
    if not all(0x20 <= b < 0x7F for b in raw):
        raise DemonstrationError(f"{where}: C3D parameter record at byte {pos - 2} has a malformed name {raw!r}")
    return raw.decode("ascii")


def _read_param_body(blob: bytes, pos: int, end: int, where: str) -> tuple[_Param, int]:
    """A parameter's type, dimensions and data from ``pos``; returns (param, end of data)."""
    if pos + 2 > end:
        raise DemonstrationError(f"{where}: C3D parameter at byte {pos} runs past the parameter section")
    kind, n_dims = _int8(blob, pos), _int8(blob, pos + 1)
    if kind not in (CHAR, BYTE, INT, FLOAT):
        raise DemonstrationError(
            f"{where}: C3D parameter at byte {pos} has unknown type {kind}; expected -1, 1, 2 or 4"
        )
    if not (0 <= n_dims <= MAX_DIMENSIONS) or (kind == CHAR and n_dims == 0):
        raise DemonstrationError(
            f"{where}: C3D parameter at byte {pos} has {n_dims} dimensions; expected 1 to {MAX_DIMENSIONS}"
        )
    if pos + 2 + n_dims > end:
        raise DemonstrationError(f"{where}: C3D parameter at byte {pos} runs past the parameter section")
    dims = tuple(blob[pos + 2 : pos + 2 + n_dims])
    n_bytes = int(np.prod(dims, dtype=np.int64)) * abs(kind)
    data_start = pos + 2 + n_dims
    if data_start + n_bytes + 1 > end:
        raise DemonstrationError(f"{where}: C3D parameter at byte {pos} runs past the parameter section")
    return _Param(kind, dims, blob[data_start : data_start + n_bytes]), data_start + n_bytes


def _read_record(blob: bytes, pos: int, end: int, where: str) -> tuple[int, str, _Param | None, int, int]:
    """One group or parameter record: (group id, name, param or None, next, record end)."""
    n_chars, group_id = abs(_int8(blob, pos)), _int8(blob, pos + 1)
    if group_id == 0:
        raise DemonstrationError(f"{where}: C3D parameter record at byte {pos} has group id 0")
    name = _record_name(blob, pos + 2, n_chars, end, where)
    offset_at = pos + 2 + n_chars
    offset = _uint16(blob, offset_at)
    param, body_end = None, offset_at + 2
    if group_id > 0:
        param, body_end = _read_param_body(blob, offset_at + 2, end, where)
    if body_end + 1 > end:
        raise DemonstrationError(f"{where}: C3D parameter record at byte {pos} runs past the parameter section")
    n_desc = _int8(blob, body_end)
    record_end = body_end + 1 + n_desc
    if n_desc < 0 or record_end > end:
        raise DemonstrationError(f"{where}: C3D parameter record {name!r} at byte {pos} has a bad description length")
    next_at = offset_at + offset if offset else 0
    if next_at and next_at != record_end:
        raise DemonstrationError(
            f"{where}: C3D parameter record {name!r} at byte {pos} points to the next record at byte {next_at}, "
            f"but ends at byte {record_end}"
        )
    return group_id, name, param, next_at, record_end


def _walk_parameters(blob: bytes, start: int, where: str) -> tuple[dict[str, dict[str, _Param]], int]:
    """Every group and parameter record, walked the way ezc3d walks them."""
    n_blocks = blob[start + 2]
    end = start + n_blocks * BLOCK_BYTES
    if n_blocks == 0 or end > len(blob):
        raise DemonstrationError(
            f"{where}: truncated C3D file: the header announces {n_blocks} parameter blocks at byte {start}, "
            f"the file has {len(blob)} bytes"
        )
    names: dict[int, str] = {}
    params: dict[tuple[int, str], _Param] = {}
    pos = start + 4
    while True:
        if pos + 2 > end:
            raise DemonstrationError(f"{where}: C3D parameter section has no end marker within its {n_blocks} blocks")
        if blob[pos] == 0:
            break
        group_id, name, param, next_at, pos = _read_record(blob, pos, end, where)
        _store_record(names, params, group_id, name, param, where)
        if not next_at:
            break
    return _grouped(names, params, where), pos


def _store_record(names, params, group_id, name, param, where) -> None:
    if param is None:
        if name in names.values() or -group_id in names:
            raise DemonstrationError(f"{where}: C3D parameter group {name!r} (id {-group_id}) is defined twice")
        names[-group_id] = name
    else:
        if (group_id, name) in params:
            raise DemonstrationError(f"{where}: C3D parameter {name!r} of group id {group_id} is defined twice")
        params[(group_id, name)] = param


def _grouped(names: dict[int, str], params: dict, where: str) -> dict[str, dict[str, _Param]]:
    groups: dict[str, dict[str, _Param]] = {name: {} for name in names.values()}
    for (group_id, name), param in params.items():
        if group_id not in names:
            raise DemonstrationError(f"{where}: C3D parameter {name!r} belongs to undefined group id {group_id}")
        groups[names[group_id]][name] = param
    return groups


def _first(groups, group: str, name: str, kinds: tuple[int, ...], processor: str, where: str) -> float | None:
    """First value of a numeric parameter ezc3d reads blindly; None when absent."""
    param = groups.get(group, {}).get(name)
    if param is None:
        return None
    values = _decode(param, processor) if param.kind in kinds else np.empty(0)
    if param.kind not in kinds or values.size == 0 or not np.isfinite(values[0]):
        raise DemonstrationError(f"{where}: C3D parameter {group}:{name} is empty, not finite or of the wrong type")
    return float(values[0])


def _count(groups, group: str, stem: str, kinds: tuple[int, ...], where: str) -> int:
    """Number of entries in ``stem``, ``stem2``, ``stem3``... (how C3D splits long lists)."""
    total, index = 0, 1
    while (param := groups.get(group, {}).get(stem if index == 1 else f"{stem}{index}")) is not None:
        if param.kind not in kinds:
            raise DemonstrationError(f"{where}: C3D parameter {group}:{stem} has the wrong type")
        dims = param.dims[1:] if param.kind == CHAR else param.dims
        if param.kind == CHAR and len(param.dims) == 1:
            dims = (1 if param.dims[0] else 0,)
        total += int(np.prod(dims, dtype=np.int64))
        index += 1
    return total


def _frame_count(blob: bytes, groups, processor: str, where: str) -> tuple[int, int, bool]:
    """(first frame, number of frames, whether POINT:FRAMES wrapped past 32767)."""
    first, last = _uint16(blob, 6), _uint16(blob, 8)
    if first != 0:
        first -= 1
        last = last - 1 if last != 0 else last
    frames = _first(groups, "POINT", "FRAMES", (BYTE, INT, FLOAT), processor, where)
    if frames is not None and abs(frames) >= 2**31:
        raise DemonstrationError(f"{where}: C3D parameter POINT:FRAMES = {frames:g} is implausible")
    frames = int(frames or 0)
    if frames > 0:
        return first, frames, False
    if frames < 0:
        if groups["POINT"]["FRAMES"].kind != INT:
            raise DemonstrationError(f"{where}: C3D parameter POINT:FRAMES is negative ({frames})")
        return first, frames + 65536, True  # a 16-bit count above 32767 stored signed
    if last + 1 < first:
        raise DemonstrationError(f"{where}: C3D header frame range {first + 1}..{last + 1} is inverted")
    return first, last - first + 1, False


def _analog_bytes(blob: bytes, groups, processor: str, point_rate_hz: float, where: str) -> int:
    """Bytes of analog data per frame, computed as ezc3d computes them."""
    used = _first(groups, "ANALOG", "USED", (BYTE, INT), processor, where) or 0.0
    rate = _first(groups, "ANALOG", "RATE", (FLOAT,), processor, where) or 0.0
    _first(groups, "ANALOG", "GEN_SCALE", (FLOAT,), processor, where)
    if used < 0 or not (0 <= rate <= 1e9):
        raise DemonstrationError(
            f"{where}: C3D parameters ANALOG:USED ({used:g}) or ANALOG:RATE ({rate:g}) are invalid"
        )
    per_frame = 1 if int(point_rate_hz) == 0 else int(rate / point_rate_hz)
    header_per_frame = _uint16(blob, 18)
    if per_frame != header_per_frame and header_per_frame == 1 and "SHADOW" in groups:
        per_frame = 1
    if per_frame > MAX_SUBFRAMES:
        raise DemonstrationError(f"{where}: C3D file claims {per_frame} analog samples per frame; implausible")
    if used == 0:
        return 0
    if per_frame == 0:
        raise DemonstrationError(f"{where}: C3D file has {used:g} analog channels but no analog samples per frame")
    if (
        _count(groups, "ANALOG", "SCALE", (FLOAT,), where) < used
        or _count(groups, "ANALOG", "OFFSET", (BYTE, INT), where) < used
    ):
        raise DemonstrationError(
            f"{where}: C3D parameters ANALOG:SCALE/OFFSET list fewer than the {used:g} analog channels"
        )
    header_scale = _floats(blob[12:16], processor)[0]
    return int(used) * per_frame * (4 if header_scale < 0 else 2)


def _check_rotations(blob: bytes, groups, processor: str, n_frames: int, where: str) -> None:
    """The optional ROTATION group: its parameters and that its data are complete."""
    if "ROTATION" not in groups:
        return
    start = _first(groups, "ROTATION", "DATA_START", (BYTE, INT), processor, where)
    used = _first(groups, "ROTATION", "USED", (BYTE, INT), processor, where)
    ratio = _first(groups, "ROTATION", "RATIO", (BYTE, INT), processor, where)
    if (
        start is None
        or used is None
        or ratio is None
        or start < 2
        or not (0 <= used <= 10_000 and 0 <= ratio <= MAX_SUBFRAMES)
    ):
        raise DemonstrationError(f"{where}: C3D ROTATION group is incomplete or invalid (DATA_START, USED, RATIO)")
    needed = (int(start) - 1) * BLOCK_BYTES + n_frames * int(ratio) * int(used) * 17 * 4
    if needed > len(blob):
        raise DemonstrationError(
            f"{where}: truncated C3D file: rotation data need {needed} bytes, file has {len(blob)}"
        )


def check_c3d_layout(blob: bytes, where: str = "C3D file") -> C3dLayout:
    """Check that ``blob`` is a complete, well-formed C3D file that ezc3d can read
    safely; raise :class:`DemonstrationError` naming ``where`` otherwise."""
    start, processor = _check_header(blob, where)
    groups, params_end = _walk_parameters(blob, start, where)
    if "POINT" not in groups:
        raise DemonstrationError(f"{where}: C3D file has no POINT parameter group")
    used = _first(groups, "POINT", "USED", (BYTE, INT), processor, where)
    rate = _first(groups, "POINT", "RATE", (FLOAT,), processor, where)
    scale = _first(groups, "POINT", "SCALE", (FLOAT,), processor, where)
    scale = -1.0 if scale is None else scale
    if not used or used < 0:
        raise DemonstrationError(f"{where}: C3D file holds no 3D points (POINT:USED = {used})")
    if rate is None or not 0 < rate <= 1e6:
        raise DemonstrationError(f"{where}: C3D parameter POINT:RATE is {rate}; expected a positive frame rate in Hz")
    if scale == 0:
        raise DemonstrationError(f"{where}: C3D parameter POINT:SCALE is 0")
    if _count(groups, "POINT", "LABELS", (CHAR,), where) < used:
        raise DemonstrationError(f"{where}: C3D parameter POINT:LABELS names fewer than the {used:g} points")
    first, n_frames, wrapped = _frame_count(blob, groups, processor, where)
    frame_bytes = int(used) * (16 if scale < 0 else 8) + _analog_bytes(blob, groups, processor, rate, where)
    data_block = _uint16(blob, 16)
    data_offset = (data_block - 1) * BLOCK_BYTES
    if data_block < 2 or data_offset < params_end:
        raise DemonstrationError(
            f"{where}: C3D header puts the data at block {data_block}, inside the header or parameters"
        )
    needed = data_offset + n_frames * frame_bytes
    if n_frames == 0 or needed > len(blob):
        raise DemonstrationError(
            f"{where}: truncated C3D file: {n_frames} frames of {frame_bytes} bytes from byte {data_offset} "
            f"need {needed} bytes, the file has {len(blob)}"
        )
    _check_rotations(blob, groups, processor, n_frames, where)
    return C3dLayout(processor, int(used), n_frames, first, rate, data_offset, frame_bytes, wrapped, groups)


# ---------------------------------------------------------------- reading
def _import_ezc3d() -> Any:
    try:
        import ezc3d
    except ImportError:
        raise DemonstrationError(f"reading C3D files needs ezc3d: {INSTALL_HINT}") from None
    return ezc3d


def _check_version(ezc3d: Any, layout: C3dLayout, path: Path) -> None:
    """ezc3d 1.5 (its source; 1.6 untested) takes a wrapped POINT:FRAMES for ~2**64
    frames, which with a ROTATION group indexes past its frame list (a crash);
    1.7.2 reads such files correctly."""
    version = tuple(int(p) for p in str(getattr(ezc3d, "__version__", "0")).split(".")[:2] if p.isdigit())
    if layout.frames_wrapped and "ROTATION" in layout.groups and version < (1, 7):
        raise DemonstrationError(
            f"{path}: this C3D file has {layout.n_frames} frames (more than 32767) and rotation data; "
            f"reading it safely needs ezc3d >= 1.7 (installed: {getattr(ezc3d, '__version__', '?')})"
        )


def _read_bytes(path: Path) -> bytes:
    try:
        return path.read_bytes()
    except FileNotFoundError:
        raise DemonstrationError(f"{path}: file not found") from None
    except OSError as exc:
        raise DemonstrationError(f"{path}: cannot be read ({exc.strerror or exc})") from None


def _open_ezc3d(ezc3d: Any, path: Path) -> Any:
    try:
        return ezc3d.c3d(str(path))
    except Exception as exc:  # noqa: BLE001 -- ezc3d raises RuntimeError, IOError, ValueError...
        raise DemonstrationError(f"{path}: ezc3d cannot read the C3D file: {exc}") from None


def _point_strings(parameters: Mapping, stem: str) -> list[str]:
    """``POINT:stem`` joined with ``stem2``, ``stem3``... as ezc3d gives them."""
    point = parameters["POINT"]
    values, index = [], 1
    while (key := stem if index == 1 else f"{stem}{index}") in point:
        values.extend(str(v).strip() for v in point[key]["value"])
        index += 1
    return values


@dataclass
class _MarkerTable:
    labels: list[str]
    xyz: np.ndarray  # (F, K, 3) in the file's unit, NaN where occluded
    visible: np.ndarray  # (F, K)
    rate_hz: float
    units: str
    first_frame: int


def _marker_table(c3d: Any, layout: C3dLayout, path: Path) -> _MarkerTable:
    """Labels, coordinates and visibility from an ezc3d object."""
    try:
        parameters = c3d["parameters"]
        labels = _point_strings(parameters, "LABELS")[: layout.n_points]
        units = (_point_strings(parameters, "UNITS") or [""])[0]
        rate_hz = float(np.asarray(parameters["POINT"]["RATE"]["value"], dtype=float).reshape(-1)[0])
        points = np.asarray(c3d["data"]["points"], dtype=np.float64)
        residuals = np.asarray(c3d["data"]["meta_points"]["residuals"], dtype=np.float64)
    except Exception as exc:  # noqa: BLE001 - unexpected ezc3d output is a bad file
        raise DemonstrationError(f"{path}: unexpected C3D content from ezc3d: {exc}") from None
    n = layout.n_frames
    if (
        points.ndim != 3
        or points.shape[1] != len(labels)
        or points.shape[2] < n
        or residuals.shape[1:] != points.shape[1:]
    ):
        raise DemonstrationError(
            f"{path}: ezc3d returned points of shape {points.shape} for {len(labels)} labels and {n} frames"
        )
    xyz = np.transpose(points[:3, :, :n], (2, 1, 0))
    visible = (residuals[0, :, :n].T >= 0) & np.isfinite(xyz).all(axis=2)
    return _MarkerTable(labels, xyz, visible, rate_hz, units, layout.first_frame)


def _subject_of(label: str) -> str | None:
    return label.split(":", 1)[0] if ":" in label else None


def _find_label(labels: list[str], wanted: str, subject: str | None, path: Path) -> int:
    """Index of a marker given as ``Subject:Marker`` or, unambiguously, ``Marker``."""
    candidates = [wanted] if subject is None else [f"{subject}:{wanted}", wanted]
    for candidate in candidates:
        if candidate in labels:
            return labels.index(candidate)
    matches = [i for i, label in enumerate(labels) if label.split(":", 1)[-1] == wanted]
    if len(matches) == 1:
        return matches[0]
    if len(matches) > 1:
        raise DemonstrationError(
            f"{path}: marker {wanted!r} is ambiguous: {[labels[i] for i in matches]}; give the full 'Subject:Marker' label"
        )
    raise DemonstrationError(f"{path}: no marker labelled {wanted!r}; the file has {labels}")


def _subject_markers(labels: list[str], subject: str, path: Path) -> list[int]:
    chosen = [i for i, label in enumerate(labels) if _subject_of(label) == subject]
    if not chosen:
        subjects = sorted({s for s in map(_subject_of, labels) if s})
        raise DemonstrationError(
            f"{path}: no markers of subject {subject!r}; subjects in the file: {subjects}, labels: {labels}"
        )
    return chosen


def _default_markers(labels: list[str], exclude: list[int], path: Path) -> list[int]:
    """Without markers=/subject=: the one subject left (or every unprefixed label)."""
    rest = [i for i in range(len(labels)) if i not in exclude]
    subjects = sorted({s for s in (_subject_of(labels[i]) for i in rest) if s})
    if len(subjects) > 1:
        raise DemonstrationError(
            f"{path}: the file has several subjects {subjects}; pass subject= or markers= to choose the instrument"
        )
    if subjects:
        return [i for i in rest if _subject_of(labels[i]) == subjects[0]]
    return rest


def _select(labels, markers, subject, path: Path, exclude=()) -> list[int]:
    """Indices of the chosen markers (at least three, no repeats)."""
    if isinstance(markers, str):
        raise DemonstrationError(f"{path}: markers= must be a list of labels, got the string {markers!r}")
    if markers is not None:
        chosen = [_find_label(labels, str(m), subject, path) for m in markers]
    elif subject is not None:
        chosen = _subject_markers(labels, subject, path)
    else:
        chosen = _default_markers(labels, list(exclude), path)
    if len(set(chosen)) != len(chosen):
        raise DemonstrationError(f"{path}: a marker is listed twice in {[labels[i] for i in chosen]}")
    if len(chosen) < MIN_MARKERS:
        raise DemonstrationError(
            f"{path}: a rigid-body pose needs at least {MIN_MARKERS} markers, got {[labels[i] for i in chosen]}; "
            f"the file has {labels}"
        )
    return chosen


def _select_reference(labels, reference_markers, path: Path) -> list[int] | None:
    """``reference_markers``: a list of labels or the name of a subject."""
    if reference_markers is None:
        return None
    if isinstance(reference_markers, str):
        return _select(labels, None, reference_markers, path)
    return _select(labels, list(reference_markers), None, path)


def _body_pose(
    table: _MarkerTable, index: list[int], factor_m: float, path: Path
) -> tuple[np.ndarray, Rotation, np.ndarray]:
    """Pose (metres) of the body carried by the markers ``index``, with its missing mask."""
    xyz = table.xyz[:, index] * factor_m
    visible = table.visible[:, index]
    bad = np.argwhere(visible & (np.abs(xyz) > MAX_POSITION_M).any(axis=2))
    if bad.size:
        frame, k = bad[0]
        raise DemonstrationError(
            f"{path}: marker {table.labels[index[k]]!r} at frame {frame} is {np.abs(xyz[frame, k]).max():.3g} m "
            f"from the origin; expected coordinates within {MAX_POSITION_M:g} m (check units)"
        )
    names = [table.labels[i] for i in index]
    position, matrices, missing = fit_rigid_body(xyz, visible, where=f"{path}: markers {names}")
    return position, Rotation.from_matrix(matrices), missing


def read_c3d(
    path: str | os.PathLike,
    *,
    markers: Sequence[str] | None = None,
    subject: str | None = None,
    reference_markers: Sequence[str] | str | None = None,
    units: str | None = None,
    name: str | None = None,
) -> Demonstration:
    """Instrument pose from a C3D file's markers (see the module docstring).

    ``markers``: labels of the instrument's markers (``Subject:Marker``, or just
    ``Marker`` when unambiguous or with ``subject``); ``subject``: take every marker
    of that subject; neither: the file's only subject. ``reference_markers``: labels
    (or a subject name) of a reference body. ``units`` overrides ``POINT:UNITS``.
    """
    path = Path(path)
    ezc3d = _import_ezc3d()
    layout = check_c3d_layout(_read_bytes(path), str(path))
    _check_version(ezc3d, layout, path)
    table = _marker_table(_open_ezc3d(ezc3d, path), layout, path)
    unit = units if units is not None else table.units
    if not unit.strip():
        raise DemonstrationError(f"{path}: C3D parameter POINT:UNITS is empty; pass units= (e.g. 'mm')")
    factor_m = length_factor(unit, f"{path}: POINT:UNITS" if units is None else f"{path}: units=")
    reference = _select_reference(table.labels, reference_markers, path)
    chosen = _select(table.labels, markers, subject, path, exclude=reference or ())
    shared = sorted(set(chosen) & set(reference or ()))
    if shared:
        raise DemonstrationError(
            f"{path}: markers {[table.labels[i] for i in shared]} are in both the instrument and the reference"
        )
    position, rotation, missing = _body_pose(table, chosen, factor_m, path)
    if reference is not None:
        ref_position, ref_rotation, ref_missing = _body_pose(table, reference, factor_m, path)
        position, rotation = relative_pose(position, rotation, np.nan_to_num(ref_position), ref_rotation)
        missing = missing | ref_missing
    t_s = (table.first_frame + np.arange(layout.n_frames)) / table.rate_hz
    metadata = {
        "source": str(path),
        "format": "c3d",
        "markers": [table.labels[i] for i in chosen],
        "reference_markers": None if reference is None else [table.labels[i] for i in reference],
        "units": unit,
        "rate_hz": table.rate_hz,
    }
    return _construct(path, t_s, position, rotation.as_quat(), missing, name or path.stem, metadata)


def _construct(path, t_s, position, quat, missing, name, metadata) -> Demonstration:
    """The Demonstration, with the file name in any validation error."""
    try:
        return Demonstration(t_s, position, quat, missing=missing, name=name, metadata=metadata)
    except DemonstrationError as exc:
        if str(path) in str(exc):
            raise
        raise DemonstrationError(f"{path}: {exc}") from None


# ---------------------------------------------------------------- writing
def _frame_rate(rate_hz_or_t_s: Any, n_frames: int, path: Path) -> tuple[float, int]:
    """(rate, first frame index) from a rate or from regular time stamps."""
    value = np.asarray(rate_hz_or_t_s, dtype=np.float64)
    if value.ndim == 0:
        rate, first = float(value), 0
    else:
        if value.shape != (n_frames,) or n_frames < 2:
            raise DemonstrationError(f"{path}: expected {n_frames} time stamps (at least 2), got shape {value.shape}")
        steps = np.diff(value)
        rate = float(1.0 / np.median(steps)) if np.all(steps > 0) else float("nan")
        if not np.isfinite(rate) or np.max(np.abs(steps * rate - 1.0)) > 1e-6:
            raise DemonstrationError(
                f"{path}: C3D needs regularly spaced time stamps; got steps {steps.min():g}..{steps.max():g} s"
            )
        first = round(value[0] * rate)
        if first < 0 or abs(value[0] * rate - first) > 1e-6:
            raise DemonstrationError(f"{path}: the first time stamp {value[0]!r} s is not a whole frame at {rate:g} Hz")
    if not (np.isfinite(rate) and rate > 0):
        raise DemonstrationError(f"{path}: frame rate must be a positive number of Hz, got {rate}")
    return rate, first


def _marker_array(markers_m: Mapping[str, Any], factor_m: float, path: Path) -> tuple[list[str], np.ndarray]:
    """Labels and (4, K, F) points in the file unit, NaN where occluded."""
    if not markers_m:
        raise DemonstrationError(f"{path}: no markers to write")
    labels = [str(label) for label in markers_m]
    arrays = [np.asarray(v, dtype=np.float64) for v in markers_m.values()]
    n = arrays[0].shape[0] if arrays[0].ndim == 2 else -1
    for label, array in zip(labels, arrays):
        if array.shape != (n, 3) or n < 1:
            raise DemonstrationError(f"{path}: marker {label!r} must have shape ({max(n, 1)}, 3), got {array.shape}")
        if np.isinf(array).any():
            raise DemonstrationError(f"{path}: marker {label!r} has infinite coordinates; use NaN for occluded frames")
    points = np.ones((4, len(labels), n))
    points[:3] = np.transpose(np.stack(arrays), (2, 0, 1)) / factor_m
    return labels, points


def write_c3d(
    path: str | os.PathLike,
    rate_hz_or_t_s: Any,
    markers_m: Mapping[str, Any],
    *,
    units: str = "mm",
) -> Path:
    """Write markers (label -> (F, 3) positions in metres, a row of NaN where the
    marker is occluded) as a float C3D file in ``units``; atomically: nothing is
    left at ``path`` on failure. ``rate_hz_or_t_s``: the frame rate, or F regular
    time stamps in seconds (the first a whole frame). Returns the path."""
    path = Path(path)
    ezc3d = _import_ezc3d()
    labels, points = _marker_array(markers_m, length_factor(units, f"{path}: units="), path)
    rate, first = _frame_rate(rate_hz_or_t_s, points.shape[2], path)
    occluded = ~np.isfinite(points[:3]).all(axis=0)  # (K, F)
    points[:3, occluded] = 0.0
    c3d = ezc3d.c3d()
    c3d["parameters"]["POINT"]["RATE"]["value"] = [rate]
    c3d["parameters"]["POINT"]["LABELS"]["value"] = labels
    c3d["parameters"]["POINT"]["UNITS"]["value"] = [units]
    c3d["header"]["points"]["first_frame"] = first
    c3d["data"]["points"] = points
    c3d["data"]["meta_points"]["residuals"] = np.where(occluded, -1.0, 0.0)[None]
    with temporary_beside(path, "out.c3d") as tmp:
        try:
            c3d.write(str(tmp))
        except Exception as exc:  # noqa: BLE001 - report any ezc3d failure as ours
            raise DemonstrationError(f"{path}: ezc3d cannot write the C3D file: {exc}") from None
        os.replace(tmp, path)
    return path
