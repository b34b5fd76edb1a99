"""Writers of Vicon CSV exports (the layout :mod:`percussion_gym.demo.readers.vicon`
reads): Nexus marker trajectories and 6-DoF object poses, written atomically."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from percussion_gym.demo.readers.vicon_format import (
    FRAME_COLUMNS,
    IDENTITY_XYZW,
    MARKER_COLUMNS,
    POSE_COLUMNS,
    ROTATION_COLUMNS,
    TRAJECTORIES,
    _angles_from_rotation,
    _error,
    _euler_sequence,
)
from percussion_gym.demo.units import angle_factor, length_factor
from percussion_gym.fileio import atomic_output


def _check_rate(rate_hz: float, what: str) -> float:
    rate = float(rate_hz)
    if not (np.isfinite(rate) and rate > 0):
        raise _error(f"{what}: rate_hz must be positive and finite, got {rate_hz!r}")
    return rate


def _check_label(label: Any, what: str) -> str:
    if not isinstance(label, str) or not label.strip() or any(c in label for c in ",\r\n"):
        raise _error(f"{what}: name {label!r} must be a non-empty string without commas or line breaks")
    return label.strip()


def _fmt(value: float) -> str:
    """Shortest text that reads back to the same float."""
    return repr(float(value))


def _fmt_rate(rate: float) -> str:
    return str(int(rate)) if rate.is_integer() else _fmt(rate)


def _header(title: str, rate: float, names: list[str], columns: list[str], units: list[str]) -> list[str]:
    width = len(columns)
    name_cells = [""] * (2 + len(names) * width)
    for k, name in enumerate(names):
        name_cells[2 + k * width] = name
    return [
        title,
        _fmt_rate(rate),
        ",".join(name_cells),
        ",".join(list(FRAME_COLUMNS) + columns * len(names)),
        ",".join(["", ""] + units * len(names)),
    ]


def _data_lines(first_frame: int, blocks: list[np.ndarray]) -> list[str]:
    """Data rows from per-group (F, C) value blocks; NaN rows become empty cells."""
    n = blocks[0].shape[0]
    lines = []
    for f in range(n):
        cells = [str(first_frame + f), "0"]
        for block in blocks:
            row = block[f]
            cells += [""] * row.size if np.isnan(row).any() else [_fmt(v) for v in row]
        lines.append(",".join(cells))
    return lines


def _as_array(value: Any, shape_tail: tuple[int, ...], what: str) -> np.ndarray:
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise _error(f"{what}: expected numbers, got {type(value).__name__} ({exc})") from exc
    if array.ndim != 1 + len(shape_tail) or array.shape[1:] != shape_tail or array.shape[0] == 0:
        raise _error(f"{what}: expected an array of shape (frames, {', '.join(map(str, shape_tail))}), got {array.shape}")
    if np.isinf(array).any():
        raise _error(f"{what}: infinite value; use NaN for occluded frames")
    return array


def _same_length(arrays: list[np.ndarray], names: list[str], what: str) -> None:
    lengths = {a.shape[0] for a in arrays}
    if len(lengths) != 1:
        raise _error(f"{what}: all arrays need the same number of frames, got {dict(zip(names, (a.shape[0] for a in arrays)))}")


def _check_first_frame(first_frame: Any, what: str) -> int:
    if not isinstance(first_frame, (int, np.integer)) or isinstance(first_frame, bool):
        raise _error(f"{what}: first_frame must be an integer, got {first_frame!r}")
    return int(first_frame)


def _atomic_write(path: Path, text: str) -> Path:
    """Write ``text`` so that readers never see a half-written file."""
    with atomic_output(path) as handle:
        handle.write(text.encode("utf-8"))
    return path


def write_vicon_nexus_csv(
    path: str | os.PathLike[str],
    marker_positions_m: Mapping[str, Any],
    *,
    rate_hz: float,
    first_frame: int = 1,
    units: str = "mm",
) -> Path:
    """Write marker trajectories as a Vicon Nexus CSV (one ``Trajectories`` section).

    ``marker_positions_m``: ``"Subject:Marker"`` -> (F, 3) positions in metres, NaN
    where occluded (written as empty cells); values are written in ``units``.
    Frames are numbered from ``first_frame``. Useful to make test data.
    """
    what = f"write_vicon_nexus_csv({os.fspath(path)!r})"
    rate = _check_rate(rate_hz, what)
    to_m = length_factor(units, f"{what}: units")
    first_frame = _check_first_frame(first_frame, what)
    if not marker_positions_m:
        raise _error(f"{what}: no markers to write")
    names = [_check_label(n, what) for n in marker_positions_m]
    arrays = [_as_array(a, (3,), f"{what}: marker {n!r}") / to_m for n, a in zip(names, marker_positions_m.values())]
    _same_length(arrays, names, what)
    lines = _header(TRAJECTORIES, rate, names, list(MARKER_COLUMNS), [units] * 3)
    lines += _data_lines(first_frame, arrays)
    return _atomic_write(Path(path), "\n".join(lines) + "\n")


def write_vicon_object_csv(
    path: str | os.PathLike[str],
    poses: Mapping[str, tuple[Any, Any]],
    *,
    rate_hz: float,
    first_frame: int = 1,
    section: str = "Objects",
    rotation: str = "helical",
    angle_unit: str = "deg",
    units: str = "mm",
    column_order: Sequence[str] = POSE_COLUMNS,
) -> Path:
    """Write 6-DoF object poses as a Vicon object CSV (one section, e.g. ``Objects``).

    ``poses``: name -> (position (F, 3) metres, rotation as a scipy ``Rotation`` of
    length F or (F, 4) quaternions x y z w); a frame with NaN in either is written
    as occluded. ``rotation`` and ``angle_unit`` as for :func:`read_vicon_object_csv`;
    ``column_order`` is a permutation of RX, RY, RZ, TX, TY, TZ.
    """
    what = f"write_vicon_object_csv({os.fspath(path)!r})"
    rate = _check_rate(rate_hz, what)
    seq = _euler_sequence(rotation)
    to_rad = angle_factor(angle_unit, f"{what}: angle_unit")
    to_m = length_factor(units, f"{what}: units")
    first_frame = _check_first_frame(first_frame, what)
    title = _check_label(section, f"{what}: section")
    order = [str(c).upper() for c in column_order]
    if sorted(order) != sorted(POSE_COLUMNS):
        raise _error(f"{what}: column_order must be a permutation of {POSE_COLUMNS}, got {tuple(column_order)}")
    if not poses:
        raise _error(f"{what}: no objects to write")
    names = [_check_label(n, what) for n in poses]
    blocks = [_object_block(n, value, seq, to_rad, to_m, order, what) for n, value in zip(names, poses.values())]
    _same_length(blocks, names, what)
    units_row = [angle_unit if c in ROTATION_COLUMNS else units for c in order]
    lines = _header(title, rate, names, order, units_row) + _data_lines(first_frame, blocks)
    return _atomic_write(Path(path), "\n".join(lines) + "\n")


def _object_block(
    name: str, value: Any, seq: str | None, to_rad: float, to_m: float, order: list[str], what: str
) -> np.ndarray:
    """(F, 6) cells of one object in ``order``, NaN rows where occluded."""
    if not isinstance(value, (tuple, list)) or len(value) != 2:
        raise _error(f"{what}: object {name!r} must be (position_m, rotation)")
    position = _as_array(value[0], (3,), f"{what}: object {name!r} position")
    rotation = value[1]
    if isinstance(rotation, Rotation):
        quat = rotation.as_quat().reshape(-1, 4)
    else:
        quat = _as_array(rotation, (4,), f"{what}: object {name!r} rotation")
    if quat.shape[0] != position.shape[0]:
        raise _error(f"{what}: object {name!r} has {position.shape[0]} positions but {quat.shape[0]} rotations")
    occluded = np.isnan(position).any(axis=1) | np.isnan(quat).any(axis=1)
    norms = np.linalg.norm(np.where(occluded[:, None], IDENTITY_XYZW, quat), axis=1)
    if np.any(norms < 1e-9):
        raise _error(f"{what}: object {name!r} has a zero quaternion at frame {int(np.argmax(norms < 1e-9))}")
    angles = _angles_from_rotation(Rotation.from_quat(np.where(occluded[:, None], IDENTITY_XYZW, quat)), seq) / to_rad
    by_name = dict(zip(POSE_COLUMNS, np.concatenate([angles, position / to_m], axis=1).T))
    block = np.stack([by_name[c] for c in order], axis=1)
    block[occluded] = np.nan
    return block
