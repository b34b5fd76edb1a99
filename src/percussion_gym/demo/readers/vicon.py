"""Vicon CSV exports: Nexus marker trajectories and 6-DoF object/segment poses.

Both readers understand the sectioned layout Vicon Nexus and Vicon Tracker write.
A file holds one or more sections separated by blank lines; each section is::

    Trajectories                          <- section title (Devices, Segments, ...)
    300                                   <- frame rate, Hz
    ,,Caxixi:M1,,,Caxixi:M2,,,...         <- one name per group of columns
    Frame,Sub Frame,X,Y,Z,X,Y,Z,...       <- column names
    ,,mm,mm,mm,mm,mm,mm,...               <- units
    1,0,12.5,-3.25,880.0,...              <- data; empty cells = occluded
    ...
                                          <- a blank line (or end of file) ends it

Marker groups (``Trajectories``) have columns X, Y, Z; object groups (``Objects``,
``Segments``, ``Model Outputs``) have RX, RY, RZ, TX, TY, TZ, in any order within
the group (matched by name). Cells are split at commas without quoting, as Vicon
writes them. Column numbers in error messages are 1-based, as in a spreadsheet.

Time is ``(frame - first_frame) / rate``. Non-zero sub-frames (only device data at
a multiple of the camera rate has them) are rejected. Non-finite numbers (``nan``,
``inf``) are rejected too: Vicon marks occlusion with empty cells, nothing else.

Every problem with a file raises :class:`~percussion_gym.errors.DemonstrationError`
naming the file, the line and column, and what was expected.
"""

from __future__ import annotations

import codecs
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from percussion_gym.demo.demonstration import Demonstration
from percussion_gym.demo.frames import relative_pose
from percussion_gym.demo.readers.vicon_format import (
    FRAME_COLUMNS,
    HEADER_LINES,
    IDENTITY_XYZW,
    MARKER_COLUMNS,
    MAX_ABS_POSITION_M,
    MAX_FRAME,
    OBJECT_SECTIONS,
    POSE_COLUMNS,
    TRAJECTORIES,
    _error,
    _euler_sequence,
    _rotation_from_angles,
)
from percussion_gym.demo.rigid_body import MIN_MARKERS, fit_rigid_body
from percussion_gym.demo.units import angle_factor, length_factor
from percussion_gym.errors import DemonstrationError


# ---------------------------------------------------------------------- sections
@dataclass
class _Section:
    """One parsed section header plus its raw data lines (split on demand)."""

    path: str
    title: str
    line: int  # 1-based line number of the title
    rate_hz: float
    names: dict[str, tuple[int, int]]  # group name -> [first, end) column indices
    names_line: int
    columns: list[str]
    units: list[str]
    data: list[str]  # raw data lines
    data_line: int  # line number of data[0]

    @property
    def columns_line(self) -> int:
        return self.line + 3

    @property
    def units_line(self) -> int:
        return self.line + 4

    def where(self, line: int, column: int | None = None, label: str = "") -> str:
        """``path: line L, column C ('X' of 'Caxixi:M1')`` for error messages."""
        text = f"{self.path}: line {line}"
        if column is not None:
            text += f", column {column + 1}"
            if label:
                text += f" ({label})"
        return text

    def label(self, column: int) -> str:
        """Human name of a column: its column name and the group it belongs to."""
        for name, (first, end) in self.names.items():
            if first <= column < end:
                return f"{self.columns[column]!r} of {name!r}"
        return repr(self.columns[column]) if column < len(self.columns) else ""


def _short(cell: str) -> str:
    """A cell's repr, cut to a readable length for error messages."""
    cell = str(cell)
    return repr(cell if len(cell) <= 40 else cell[:37] + "...")


def _cells(line: str) -> list[str]:
    return [cell.strip() for cell in line.split(",")]


def _is_blank(line: str) -> bool:
    return not line.strip(" \t\r\n\f\v,")


def _read_text(path: Any) -> str:
    """The file's text: UTF-8 if it decodes, else Latin-1 (which always does), so
    that no decoding error escapes. NUL bytes become U+FFFD so they stay visible."""
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise _error(f"{path}: cannot read the file ({exc.strerror or exc})") from exc
    if data.startswith(codecs.BOM_UTF8):
        data = data[len(codecs.BOM_UTF8) :]
    if not data.strip():
        raise _error(f"{path}: the file is empty; expected a Vicon CSV export")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        text = data.decode("latin-1")
    return text.replace("\x00", "\ufffd")


def _split_lines(text: str) -> list[str]:
    """Physical lines (\\n or \\r\\n; a file using bare \\r only is split at \\r)."""
    if "\n" not in text and "\r" in text:
        return text.split("\r")
    return [line[:-1] if line.endswith("\r") else line for line in text.split("\n")]


def _blocks(lines: list[str]) -> list[tuple[int, list[str]]]:
    """Runs of non-blank lines as (1-based number of the first line, lines)."""
    blocks: list[tuple[int, list[str]]] = []
    current: list[str] = []
    for number, line in enumerate(lines, start=1):
        if _is_blank(line):
            if current:
                blocks.append((number - len(current), current))
                current = []
        else:
            current.append(line)
    if current:
        blocks.append((len(lines) - len(current) + 1, current))
    return blocks


def _title(block: tuple[int, list[str]]) -> str:
    return _cells(block[1][0])[0]


def _is_number(cell: str) -> bool:
    try:
        float(cell)
    except ValueError:
        return False
    return True


def _load_sections(path: Any, titles: Sequence[str], what: str) -> list[_Section]:
    """Parse the headers of every section titled one of ``titles``."""
    blocks = _blocks(_split_lines(_read_text(path)))
    if not blocks:
        raise _error(f"{path}: the file is empty (only blank lines); expected a Vicon CSV export")
    wanted = {t.casefold() for t in titles}
    found = [i for i, block in enumerate(blocks) if _title(block).casefold() in wanted]
    if not found:
        others = [_title(b) for b in blocks if not _is_number(_title(b))][:8]
        raise _error(
            f"{path}: no {what} section; expected a line reading "
            f"{' or '.join(repr(t) for t in titles)} followed by the frame rate "
            f"(section titles found: {others or 'none'})"
        )
    return [_parse_section(path, blocks, i) for i in found]


def _parse_section(path: Any, blocks: list[tuple[int, list[str]]], index: int) -> _Section:
    """Validate a section's five header lines and keep its data lines."""
    start, lines = blocks[index]
    title = _title(blocks[index])
    if len(lines) < HEADER_LINES + 1:
        raise _error(
            f"{path}: line {start + len(lines) - 1}: section {title!r} (line {start}) ends "
            "too early; expected a frame-rate line, a names line, a column-name line, "
            "a units line and at least one data row"
        )
    columns = _column_names(path, start + 3, _cells(lines[3]))
    n = len(columns)
    names_cells = _padded(path, start + 2, _cells(lines[2]), n, "names line")
    section = _Section(
        path=str(path),
        title=title,
        line=start,
        rate_hz=_rate_hz(path, start + 1, _cells(lines[1])),
        names={},
        names_line=start + 2,
        columns=columns,
        units=_padded(path, start + 4, _cells(lines[4]), n, "units line"),
        data=lines[HEADER_LINES:],
        data_line=start + HEADER_LINES,
    )
    section.names = _name_groups(section, names_cells)
    _check_no_resumed_data(path, blocks, index)
    return section


def _check_no_resumed_data(path: Any, blocks: list[tuple[int, list[str]]], index: int) -> None:
    """A blank line followed by more numeric rows is a damaged section, not its end."""
    if index + 1 < len(blocks):
        start, lines = blocks[index + 1]
        if _is_number(_title(blocks[index + 1])):
            raise _error(
                f"{path}: line {start - 1}: blank line inside the data of section "
                f"{_title(blocks[index])!r}; data rows resume at line {start}"
            )


def _rate_hz(path: Any, line: int, cells: list[str]) -> float:
    try:
        rate = float(cells[0])
    except ValueError:
        rate = float("nan")
    if not (np.isfinite(rate) and rate > 0):
        raise _error(f"{path}: line {line}, column 1: expected the frame rate in Hz, got {_short(cells[0])}")
    return rate


def _column_names(path: Any, line: int, cells: list[str]) -> list[str]:
    """The column-name row, trailing empty cells dropped; must start Frame, Sub Frame."""
    while cells and not cells[-1]:
        cells.pop()
    for column, expected in enumerate(FRAME_COLUMNS):
        got = cells[column] if column < len(cells) else ""
        if " ".join(got.split()).casefold() != expected.casefold():
            raise _error(
                f"{path}: line {line}, column {column + 1}: expected the column name "
                f"{expected!r}, got {_short(got)}"
            )
    if len(cells) == len(FRAME_COLUMNS):
        raise _error(f"{path}: line {line}: no data columns after 'Frame,Sub Frame'")
    return cells


def _padded(path: Any, line: int, cells: list[str], n: int, what: str) -> list[str]:
    """Cells fitted to ``n`` columns: trailing empties dropped or added."""
    extra = [i for i in range(n, len(cells)) if cells[i]]
    if extra:
        raise _error(
            f"{path}: line {line}, column {extra[0] + 1}: {what} has {len(cells)} cells but "
            f"the column-name row has {n}; got {_short(cells[extra[0]])} past the last column"
        )
    return (cells + [""] * n)[:n]


def _name_groups(section: _Section, cells: list[str]) -> dict[str, tuple[int, int]]:
    """Group name -> column range: each name covers the columns up to the next name."""
    starts = [(i, cell) for i, cell in enumerate(cells) if cell]
    if not starts:
        raise _error(f"{section.where(section.names_line)}: expected marker or object names, got none")
    if starts[0][0] < len(FRAME_COLUMNS):
        i, cell = starts[0]
        raise _error(
            f"{section.where(section.names_line, i)}: expected an empty cell above "
            f"{FRAME_COLUMNS[i]!r}, got {_short(cell)}"
        )
    groups: dict[str, tuple[int, int]] = {}
    for k, (i, name) in enumerate(starts):
        if name in groups:
            raise _error(f"{section.where(section.names_line, i)}: duplicate name {name!r}")
        groups[name] = (i, starts[k + 1][0] if k + 1 < len(starts) else len(cells))
    return groups


def _group_columns(section: _Section, name: str, expected: Sequence[str], what: str) -> list[int]:
    """Column indices of ``expected`` (matched by name) within the group ``name``."""
    first, end = section.names[name]
    found: dict[str, int] = {}
    for column in range(first, end):
        label = section.columns[column]
        key = label.upper()
        where = section.where(section.columns_line, column)
        if key not in expected:
            raise _error(
                f"{where}: expected one of {', '.join(expected)} for {what} {name!r}, got {_short(label)}"
            )
        if key in found:
            raise _error(f"{where}: second {key} column for {what} {name!r} (first in column {found[key] + 1})")
        found[key] = column
    absent = [e for e in expected if e not in found]
    if absent:
        raise _error(
            f"{section.where(section.columns_line)}: {what} {name!r} (columns {first + 1}-{end}) "
            f"has no {absent[0]} column; expected columns {', '.join(expected)}"
        )
    return [found[e] for e in expected]


def _has_columns(section: _Section, name: str, expected: Sequence[str]) -> bool:
    first, end = section.names[name]
    return sorted(c.upper() for c in section.columns[first:end]) == sorted(expected)


# ------------------------------------------------------------------------ cells
def _rows(section: _Section) -> list[list[str]]:
    """Data rows split into cells, each checked to have one cell per column."""
    n = len(section.columns)
    rows = []
    for offset, line in enumerate(section.data):
        cells = _cells(line)
        if len(cells) < n or any(cells[n:]):
            raise _error(
                f"{section.where(section.data_line + offset)}: expected {n} cells as in the "
                f"column-name row (line {section.columns_line}), got {len(cells)}"
            )
        rows.append(cells)
    return rows


def _numbers(section: _Section, rows: list[list[str]], columns: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """(values, empty) of the given columns, shape (F, C); every non-empty cell must
    be a finite number. Converted in one numpy pass, cells blamed one by one only on failure."""
    table = np.array([[row[c] for c in columns] for row in rows], dtype=str).reshape(len(rows), len(columns))
    empty = table == ""
    try:
        values = np.where(empty, "nan", table).astype(np.float64)
    except ValueError:
        _blame_cell(section, table, columns)
        raise  # unreachable: _blame_cell raises
    bad = np.argwhere(~empty & ~np.isfinite(values))
    if bad.size:
        f, k = bad[0]
        raise _error(
            f"{section.where(section.data_line + f, columns[k], section.label(columns[k]))}: "
            f"expected a finite number or an empty cell, got {_short(table[f, k])}"
        )
    return values, empty


def _blame_cell(section: _Section, table: np.ndarray, columns: list[int]) -> None:
    for (f, k), cell in np.ndenumerate(table):
        try:
            np.array([cell or "0"]).astype(np.float64)
        except ValueError:
            raise _error(
                f"{section.where(section.data_line + f, columns[k], section.label(columns[k]))}: "
                f"expected a number or an empty cell, got {_short(str(cell))}"
            ) from None
    raise _error(f"{section.path}: could not read the numbers of section {section.title!r}")


def _frames(section: _Section, rows: list[list[str]]) -> np.ndarray:
    """Frame numbers (F,), checked integral, strictly increasing, sub-frame 0."""
    values, empty = _numbers(section, rows, [0, 1])
    for f, k in np.argwhere(empty | (np.abs(values) > MAX_FRAME) | (values != np.round(values)))[:1]:
        raise _error(
            f"{section.where(section.data_line + f, int(k), repr(FRAME_COLUMNS[k]))}: "
            f"expected a whole {FRAME_COLUMNS[k].lower()} number, got {_short(rows[f][k])}"
        )
    for f in np.flatnonzero(values[:, 1] != 0)[:1]:
        raise _error(
            f"{section.where(section.data_line + f, 1, repr('Sub Frame'))}: sub-frame "
            f"{rows[f][1]!r}; expected 0 (sub-frames of device data are not supported)"
        )
    frames = values[:, 0]
    for f in np.flatnonzero(np.diff(frames) <= 0)[:1]:
        kind = "duplicate" if frames[f + 1] == frames[f] else "decreasing"
        raise _error(
            f"{section.where(section.data_line + f + 1, 0, repr('Frame'))}: {kind} frame number "
            f"{rows[f + 1][0]} after {rows[f][0]} (line {section.data_line + f}); "
            "expected strictly increasing frames"
        )
    return frames


def _times_s(section: _Section, frames: np.ndarray) -> np.ndarray:
    return (frames - frames[0]) / section.rate_hz


def _unit_factors(
    section: _Section, columns: list[int], override: str | None, convert: Callable[[str, str], float], kind: str
) -> tuple[np.ndarray, str]:
    """Per-column factors to SI from the units row (or ``override``), and the unit name(s)."""
    if override is not None:
        factor = convert(str(override), f"{section.path}: {kind} unit argument")
        return np.full(len(columns), factor), str(override)
    factors, names = [], []
    for column in columns:
        unit = section.units[column]
        where = section.where(section.units_line, column, section.label(column))
        if not unit:
            example = "mm" if kind == "length" else "deg"
            raise _error(f"{where}: no unit; expected a {kind} unit such as {example!r}, or pass the unit as an argument")
        factors.append(convert(unit, where))
        names.append(unit)
    return np.array(factors), ",".join(dict.fromkeys(names))


def _check_partial(section: _Section, empty: np.ndarray, columns: list[int], what: str) -> np.ndarray:
    """Per-frame occlusion of a group; a group half filled in is an error."""
    occluded = empty.all(axis=1)
    partial = np.flatnonzero(empty.any(axis=1) & ~occluded)
    if partial.size:
        f = int(partial[0])
        k = int(np.flatnonzero(empty[f])[0])
        raise _error(
            f"{section.where(section.data_line + f, columns[k], section.label(columns[k]))}: "
            f"empty cell while other columns of {what} are filled; expected all empty (occluded) or all numbers"
        )
    return occluded


def _check_range_m(section: _Section, position_m: np.ndarray, columns: list[int]) -> None:
    bad = np.argwhere(np.abs(position_m) > MAX_ABS_POSITION_M)
    if bad.size:
        f, k = bad[0][0], bad[0][-1]
        raise _error(
            f"{section.where(section.data_line + f, columns[k], section.label(columns[k]))}: "
            f"coordinate {position_m[tuple(bad[0])]:.3g} m; expected within ±{MAX_ABS_POSITION_M:g} m"
        )


# ----------------------------------------------------------------- nexus markers
def _subjects(section: _Section) -> dict[str, list[str]]:
    """Subject -> its marker names in file order (``Subject:Marker``; no colon: subject '')."""
    subjects: dict[str, list[str]] = {}
    for full in section.names:
        subject, colon, marker = full.partition(":")
        subjects.setdefault(subject if colon else "", []).append(marker if colon else full)
    return subjects


def _choose_subject(section: _Section, subjects: dict[str, list[str]], subject: str | None, exclude: str | None) -> str:
    if subject is not None:
        if subject not in subjects:
            raise _error(f"{section.path}: no subject {subject!r} in the Trajectories section; found {sorted(subjects)}")
        return subject
    candidates = [s for s in subjects if s and s != exclude] or [s for s in subjects if s != exclude]
    if len(candidates) != 1:
        raise _error(
            f"{section.path}: {len(candidates)} subjects in the Trajectories section "
            f"({', '.join(map(repr, candidates)) or 'none'}); pass subject= to choose one"
        )
    return candidates[0]


def _subject_markers(section: _Section, subjects: dict[str, list[str]], subject: str, markers: Sequence[str] | None) -> list[str]:
    """The chosen markers (names without the subject prefix), at least three."""
    available = subjects[subject]
    chosen = list(available) if markers is None else [m.removeprefix(f"{subject}:") for m in markers]
    for marker in chosen:
        if marker not in available:
            raise _error(f"{section.path}: subject {subject!r} has no marker {marker!r}; found {available}")
    if len(set(chosen)) != len(chosen):
        raise _error(f"{section.path}: marker listed twice for subject {subject!r}: {chosen}")
    if len(chosen) < MIN_MARKERS:
        raise _error(
            f"{section.path}: subject {subject!r} has {len(chosen)} marker(s) {chosen}; "
            f"a rigid-body pose needs at least {MIN_MARKERS}"
        )
    return chosen


def _full_name(subject: str, marker: str) -> str:
    return f"{subject}:{marker}" if subject else marker


def _marker_body_pose(
    section: _Section, rows: list[list[str]], subject: str, markers: list[str], units: str | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, str]:
    """Rigid-body pose (position m, quat xyzw, missing) of a subject's markers."""
    columns: list[int] = []
    for marker in markers:
        columns += _group_columns(section, _full_name(subject, marker), MARKER_COLUMNS, "marker")
    values, empty = _numbers(section, rows, columns)
    occluded = np.stack(
        [
            _check_partial(section, empty[:, 3 * k : 3 * k + 3], columns[3 * k : 3 * k + 3], f"marker {m!r}")
            for k, m in enumerate(markers)
        ],
        axis=1,
    )
    factors, unit = _unit_factors(section, columns, units, length_factor, "length")
    position_m = values * factors
    _check_range_m(section, position_m, columns)
    where = f"{section.path}: subject {subject!r}"
    if not (~occluded).all(axis=1).any():
        raise _error(
            f"{where}: no frame (lines {section.data_line}-{section.data_line + len(rows) - 1}) shows "
            f"all {len(markers)} markers {markers} at once, which the marker template needs; "
            "choose markers that are seen together with markers="
        )
    position_m = position_m.reshape(len(rows), len(markers), 3)
    try:
        position, matrices, missing = fit_rigid_body(position_m, ~occluded, where=where)
    except np.linalg.LinAlgError as exc:
        raise _error(f"{where}: the rigid-body fit failed ({exc})") from exc
    quat = np.tile(IDENTITY_XYZW, (len(rows), 1))
    if (~missing).any():
        quat[~missing] = Rotation.from_matrix(matrices[~missing]).as_quat()
    return position, quat, missing, unit


def read_vicon_nexus_csv(
    path: str | os.PathLike[str],
    *,
    subject: str | None = None,
    markers: Sequence[str] | None = None,
    reference_subject: str | None = None,
    reference_markers: Sequence[str] | None = None,
    units: str | None = None,
    name: str | None = None,
) -> Demonstration:
    """The instrument's pose from a Vicon Nexus marker export (``Trajectories`` section).

    The pose is the rigid-body fit (:func:`~percussion_gym.demo.rigid_body.fit_rigid_body`)
    of ``markers`` of ``subject`` (default: all its markers, in file order; the body
    frame follows from that order). ``subject`` may be omitted when the file has one
    subject besides ``reference_subject``. With ``reference_subject`` the pose is
    expressed in that body's frame (the paper's shoulder frame); a frame is missing
    when either body has fewer than three visible markers. ``units`` overrides the
    file's length unit. Marker names may be given with or without ``Subject:``.
    """
    section = _load_sections(path, (TRAJECTORIES,), "'Trajectories'")
    if len(section) > 1:
        raise _error(f"{path}: line {section[1].line}: second 'Trajectories' section (first at line {section[0].line})")
    section = section[0]
    subjects = _subjects(section)
    subject = _choose_subject(section, subjects, subject, reference_subject)
    chosen = _subject_markers(section, subjects, subject, markers)
    rows = _rows(section)
    t_s = _times_s(section, _frames(section, rows))
    position, quat, missing, unit = _marker_body_pose(section, rows, subject, chosen, units)
    reference_chosen = None
    if reference_subject is not None:
        if reference_subject == subject:
            raise _error(f"{path}: reference_subject {subject!r} is the instrument subject itself")
        _choose_subject(section, subjects, reference_subject, None)
        reference_chosen = _subject_markers(section, subjects, reference_subject, reference_markers)
        reference = _marker_body_pose(section, rows, reference_subject, reference_chosen, units)
        position, quat, missing = _relative(position, quat, missing, *reference[:3])
    metadata = {
        "format": "vicon-nexus-csv",
        "path": str(path),
        "subject": subject,
        "markers": chosen,
        "reference": reference_subject,
        "reference_markers": reference_chosen,
        "rate_hz": section.rate_hz,
        "length_unit": unit,
    }
    return _demonstration(path, t_s, position, quat, missing, name, metadata)


# ---------------------------------------------------------------- object poses
def _choose_object(path: Any, sections: list[_Section], object_name: str | None) -> tuple[_Section, str]:
    """The section and name of the requested object, or of the only 6-DoF one."""
    groups = [(s, n) for s in sections for n in s.names]
    if object_name is not None:
        for section, name in groups:
            if name == object_name:
                return section, name
        raise _error(f"{path}: no object {object_name!r}; found {[n for _, n in groups]}")
    poses = [(s, n) for s, n in groups if _has_columns(s, n, POSE_COLUMNS)]
    if len(poses) == 1:
        return poses[0]
    if not poses and len(groups) == 1:
        return groups[0]  # validated (and its missing column named) by _object_pose
    found = [n for _, n in (poses or groups)]
    raise _error(
        f"{path}: {len(poses)} objects with columns {', '.join(POSE_COLUMNS)} "
        f"(names found: {found}); pass object_name= to choose one"
    )


def _object_pose(
    section: _Section, rows: list[list[str]], name: str, seq: str | None, angle_unit: str | None, units: str | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, str, str]:
    """(position m, quat xyzw, missing, angle unit, length unit) of one object."""
    columns = _group_columns(section, name, POSE_COLUMNS, "object")
    values, empty = _numbers(section, rows, columns)
    missing = _check_partial(section, empty, columns, f"object {name!r}")
    if missing.all():
        raise _error(
            f"{section.path}: object {name!r} is occluded (empty cells) in every frame, "
            f"lines {section.data_line}-{section.data_line + len(rows) - 1}"
        )
    to_rad, angle_name = _unit_factors(section, columns[:3], angle_unit, angle_factor, "angle")
    to_m, length_name = _unit_factors(section, columns[3:], units, length_factor, "length")
    position = values[:, 3:] * to_m
    _check_range_m(section, position, columns[3:])
    position[missing] = np.nan
    quat = np.tile(IDENTITY_XYZW, (len(rows), 1))
    if (~missing).any():
        quat[~missing] = _rotation_from_angles(values[~missing, :3] * to_rad, seq).as_quat()
    return position, quat, missing, angle_name, length_name


def read_vicon_object_csv(
    path: str | os.PathLike[str],
    *,
    object_name: str | None = None,
    reference_object: str | None = None,
    rotation: str = "helical",
    angle_unit: str | None = None,
    units: str | None = None,
    name: str | None = None,
) -> Demonstration:
    """The instrument's pose from a 6-DoF export (Tracker ``Objects``, Nexus
    ``Segments`` or ``Model Outputs``): columns RX, RY, RZ, TX, TY, TZ per object.

    ``rotation="helical"``: RX, RY, RZ is a rotation vector (axis × angle, Vicon's
    helical angles). ``rotation="euler_<seq>"``: Euler angles in scipy's convention,
    lower-case ``xyz`` extrinsic, upper-case ``XYZ`` intrinsic, any permutation;
    each angle is read from the column named after its axis (RX is about x).
    Angle and length units come from the units row unless ``angle_unit`` / ``units``
    override them. ``object_name`` may be omitted when one object has pose columns.
    With ``reference_object`` (same section) the pose is relative to that object.
    """
    seq = _euler_sequence(rotation)
    sections = _load_sections(path, OBJECT_SECTIONS, "object ('Objects', 'Segments' or 'Model Outputs')")
    section, object_name = _choose_object(path, sections, object_name)
    rows = _rows(section)
    t_s = _times_s(section, _frames(section, rows))
    position, quat, missing, angle_name, length_name = _object_pose(section, rows, object_name, seq, angle_unit, units)
    if reference_object is not None:
        if reference_object not in section.names:
            raise _error(
                f"{path}: no reference object {reference_object!r} in section {section.title!r} "
                f"(line {section.line}); found {list(section.names)}"
            )
        if reference_object == object_name:
            raise _error(f"{path}: reference_object {object_name!r} is the instrument object itself")
        reference = _object_pose(section, rows, reference_object, seq, angle_unit, units)
        position, quat, missing = _relative(position, quat, missing, *reference[:3])
    metadata = {
        "format": "vicon-object-csv",
        "path": str(path),
        "section": section.title,
        "object": object_name,
        "reference": reference_object,
        "rotation": rotation,
        "rate_hz": section.rate_hz,
        "angle_unit": angle_name,
        "length_unit": length_name,
    }
    return _demonstration(path, t_s, position, quat, missing, name, metadata)


# ------------------------------------------------------------------- shared end
def _relative(position, quat, missing, reference_position, reference_quat, reference_missing):
    """Pose in the reference body's frame; missing where either body is."""
    missing = missing | reference_missing
    keep = ~missing[:, None]
    p_rel, r_rel = relative_pose(
        np.where(keep, position, 0.0),
        Rotation.from_quat(np.where(keep, quat, IDENTITY_XYZW)),
        np.where(keep, reference_position, 0.0),
        Rotation.from_quat(np.where(keep, reference_quat, IDENTITY_XYZW)),
    )
    p_rel[missing] = np.nan
    return p_rel, r_rel.as_quat(), missing


def _demonstration(path, t_s, position, quat, missing, name, metadata) -> Demonstration:
    """Build the Demonstration; its errors are re-raised with the file named."""
    try:
        return Demonstration(
            t_s, position, quat, missing=missing, name=name or Path(path).stem, metadata=metadata
        )
    except DemonstrationError as exc:
        if str(path) in str(exc):
            raise
        raise _error(f"{path}: {exc}") from exc
