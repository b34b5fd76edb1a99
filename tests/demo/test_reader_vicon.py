"""Vicon CSV readers: marker trajectories (Nexus) and 6-DoF objects (Tracker/Nexus).

Fixtures are built here from a known analytic rigid-body motion, written with the
module's writers in the published layout, plus hand-written literal files so the
writer is not the only thing the reader agrees with.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from mutations import damaged_text
from scipy.spatial.transform import Rotation

from percussion_gym.demo.demonstration import Demonstration
from percussion_gym.demo.readers import vicon
from percussion_gym.demo.readers.vicon import read_vicon_nexus_csv, read_vicon_object_csv
from percussion_gym.demo.readers.vicon_write import write_vicon_nexus_csv, write_vicon_object_csv
from percussion_gym.errors import DemonstrationError

RATE_HZ = 300.0
# Marker layouts in their body frames (m). Each has its centroid at the origin, the
# first marker on +x and the first three markers' plane normal on +z, so the frame
# fit_rigid_body defines from them is exactly the frame they are given in.
CAXIXI_M = {
    "M1": (0.060, 0.0, 0.0),
    "M2": (-0.030, 0.050, -0.010),
    "M3": (-0.030, -0.050, -0.010),
    "M4": (0.0, 0.0, 0.020),
}
SHOULDER_M = {"S1": (0.080, 0.0, 0.0), "S2": (-0.040, 0.060, 0.0), "S3": (-0.040, -0.060, 0.0)}


def times_s(duration_s: float = 2.0, rate_hz: float = RATE_HZ) -> np.ndarray:
    return np.arange(int(round(duration_s * rate_hz)) + 1) / rate_hz


def caxixi_pose(t: np.ndarray) -> tuple[np.ndarray, Rotation]:
    """A shake: 3 cm at 3 Hz plus slower drift, wrist rotation on all three axes."""
    position = np.stack(
        [0.4 + 0.03 * np.sin(2 * np.pi * 3 * t), 0.1 + 0.02 * np.cos(2 * np.pi * 0.5 * t), 1.2 + 0.01 * np.sin(2 * np.pi * 1.5 * t)],
        axis=1,
    )
    rotvec = np.stack([0.3 * np.sin(2 * np.pi * 2 * t), 0.2 * np.cos(2 * np.pi * 0.7 * t), 0.4 * t], axis=1)
    return position, Rotation.from_rotvec(rotvec)


def shoulder_pose(t: np.ndarray) -> tuple[np.ndarray, Rotation]:
    """The performer's shoulder sways slowly and turns a little."""
    position = np.stack([0.1 + 0.0 * t, -0.2 + 0.01 * t, 1.4 + 0.005 * np.sin(2 * np.pi * 0.4 * t)], axis=1)
    rotvec = np.stack([0.05 * np.sin(2 * np.pi * 0.3 * t), 0.1 + 0.0 * t, 0.6 + 0.1 * np.sin(2 * np.pi * 0.2 * t)], axis=1)
    return position, Rotation.from_rotvec(rotvec)


def markers_of(subject: str, layout: dict, pose: tuple[np.ndarray, Rotation]) -> dict[str, np.ndarray]:
    position, rotation = pose
    return {f"{subject}:{m}": position + rotation.apply(np.array(xyz)) for m, xyz in layout.items()}


def all_markers(t: np.ndarray) -> dict[str, np.ndarray]:
    return {**markers_of("Caxixi", CAXIXI_M, caxixi_pose(t)), **markers_of("Shoulder", SHOULDER_M, shoulder_pose(t))}


def angle_error_rad(a: Rotation, b: Rotation) -> np.ndarray:
    return (a.inv() * b).magnitude()


def assert_pose(d: Demonstration, position: np.ndarray, rotation: Rotation, valid=None, atol_m=1e-6, atol_rad=1e-6):
    valid = d.valid if valid is None else valid
    np.testing.assert_array_equal(d.valid, valid)
    np.testing.assert_allclose(d.position[valid], position[valid], atol=atol_m, rtol=0)
    assert angle_error_rad(d.rotation[valid], rotation[valid]).max() < atol_rad


def nexus_file(tmp_path: Path, markers=None, t=None, name="take.csv", **kwargs) -> Path:
    t = times_s() if t is None else t
    return write_vicon_nexus_csv(tmp_path / name, all_markers(t) if markers is None else markers, rate_hz=RATE_HZ, **kwargs)


# ------------------------------------------------------------------- nexus: poses
def test_nexus_pose_matches_the_analytic_motion(tmp_path):
    t = times_s()
    d = read_vicon_nexus_csv(nexus_file(tmp_path), subject="Caxixi")
    position, rotation = caxixi_pose(t)
    assert len(d) == t.size and d.missing.sum() == 0
    np.testing.assert_allclose(d.t, t, atol=1e-12)
    assert d.rate_hz == pytest.approx(RATE_HZ)
    assert_pose(d, position, rotation)
    assert d.name == "take"
    assert d.metadata == {
        "format": "vicon-nexus-csv",
        "path": str(tmp_path / "take.csv"),
        "subject": "Caxixi",
        "markers": ["M1", "M2", "M3", "M4"],
        "reference": None,
        "reference_markers": None,
        "rate_hz": RATE_HZ,
        "length_unit": "mm",
    }


def test_nexus_single_subject_is_chosen_without_asking(tmp_path):
    t = times_s()
    path = nexus_file(tmp_path, markers=markers_of("Caxixi", CAXIXI_M, caxixi_pose(t)), name="one.csv")
    d = read_vicon_nexus_csv(path, name="custom")
    assert d.metadata["subject"] == "Caxixi" and d.name == "custom"
    assert_pose(d, *caxixi_pose(t))


def test_nexus_several_subjects_need_a_choice(tmp_path):
    with pytest.raises(DemonstrationError, match=r"take\.csv.*'Caxixi', 'Shoulder'.*subject="):
        read_vicon_nexus_csv(nexus_file(tmp_path))


def test_nexus_subject_is_the_one_left_besides_the_reference(tmp_path):
    d = read_vicon_nexus_csv(nexus_file(tmp_path), reference_subject="Shoulder")
    assert d.metadata["subject"] == "Caxixi" and d.metadata["reference"] == "Shoulder"


def test_nexus_unknown_subject_and_marker_are_named(tmp_path):
    path = nexus_file(tmp_path)
    with pytest.raises(DemonstrationError, match=r"take\.csv.*no subject 'Guiro'.*Caxixi"):
        read_vicon_nexus_csv(path, subject="Guiro")
    with pytest.raises(DemonstrationError, match=r"take\.csv.*no marker 'M9'"):
        read_vicon_nexus_csv(path, subject="Caxixi", markers=["M1", "M2", "M9"])


def test_nexus_marker_subset_with_or_without_prefix(tmp_path):
    t = times_s()
    path = nexus_file(tmp_path)
    d = read_vicon_nexus_csv(path, subject="Caxixi", markers=["M1", "Caxixi:M2", "M3"])
    assert d.metadata["markers"] == ["M1", "M2", "M3"]
    position, rotation = caxixi_pose(t)
    # The subset's frame sits at the three markers' centroid, axes fixed to the body.
    centroid = np.mean([CAXIXI_M[m] for m in ("M1", "M2", "M3")], axis=0)
    np.testing.assert_allclose(d.position, position + rotation.apply(centroid), atol=1e-6)
    motion_read = d.rotation * d.rotation[0].inv()
    motion_true = rotation * rotation[0].inv()
    assert angle_error_rad(motion_read, motion_true).max() < 1e-6


@pytest.mark.parametrize("unit", ["mm", "m", "cm"])
def test_nexus_file_units_are_converted_to_metres(tmp_path, unit):
    t = times_s()
    d = read_vicon_nexus_csv(nexus_file(tmp_path, units=unit), subject="Caxixi")
    assert d.metadata["length_unit"] == unit
    assert_pose(d, *caxixi_pose(t))


@pytest.mark.parametrize("override, scale", [("cm", 10.0), ("m", 1000.0), ("mm", 1.0)])
def test_nexus_units_argument_overrides_the_file(tmp_path, override, scale):
    t = times_s()
    d = read_vicon_nexus_csv(nexus_file(tmp_path, units="mm"), subject="Caxixi", units=override)
    position, rotation = caxixi_pose(t)
    np.testing.assert_allclose(d.position, position * scale, atol=1e-6 * scale)
    assert angle_error_rad(d.rotation, rotation).max() < 1e-6
    assert d.metadata["length_unit"] == override


def test_nexus_occluded_marker_still_gives_the_pose_with_three_left(tmp_path):
    t = times_s()
    markers = all_markers(t)
    markers["Caxixi:M2"][100:200] = np.nan  # three remain: pose still measured
    markers["Caxixi:M1"][300:320] = np.nan
    markers["Caxixi:M3"][310:330] = np.nan  # 310..319: only two remain -> missing
    d = read_vicon_nexus_csv(nexus_file(tmp_path, markers=markers), subject="Caxixi")
    valid = np.ones(t.size, dtype=bool)
    valid[310:320] = False
    assert_pose(d, *caxixi_pose(t), valid=valid)
    assert np.isnan(d.position[310:320]).all()


def test_nexus_reference_subject_gives_the_shoulder_frame_pose(tmp_path):
    t = times_s()
    markers = all_markers(t)
    markers["Shoulder:S1"][50:60] = np.nan  # shoulder has only three markers: missing
    d = read_vicon_nexus_csv(nexus_file(tmp_path, markers=markers), subject="Caxixi", reference_subject="Shoulder")
    p, r = caxixi_pose(t)
    p_ref, r_ref = shoulder_pose(t)
    valid = np.ones(t.size, dtype=bool)
    valid[50:60] = False
    assert_pose(d, r_ref.inv().apply(p - p_ref), r_ref.inv() * r, valid=valid)
    assert d.metadata["reference_markers"] == ["S1", "S2", "S3"]


def test_nexus_frames_may_start_anywhere_and_skip(tmp_path):
    t = times_s()
    path = nexus_file(tmp_path, first_frame=1000)
    lines = path.read_text().splitlines(keepends=True)
    del lines[5 + 40 : 5 + 50]  # an export with frames 1040..1049 left out
    path.write_text("".join(lines))
    d = read_vicon_nexus_csv(path, subject="Caxixi")
    keep = np.r_[0:40, 50 : t.size]
    np.testing.assert_allclose(d.t, t[keep], atol=1e-12)
    assert_pose(d, caxixi_pose(t)[0][keep], caxixi_pose(t)[1][keep])


def test_nexus_other_sections_before_and_after_are_skipped(tmp_path):
    t = times_s()
    path = nexus_file(tmp_path, markers=markers_of("Caxixi", CAXIXI_M, caxixi_pose(t)))
    devices = "Devices\n1000\n,,Mic - Voltage\nFrame,Sub Frame,V\n,,V\n1,0,0.5\n1,1,0.25\n\n"
    segments = "\nSegments\n300\n,,Caxixi:Body,,,,,\nFrame,Sub Frame,RX,RY,RZ,TX,TY,TZ\n,,deg,deg,deg,mm,mm,mm\n1,0,1,2,3,4,5,6\n"
    path.write_text(devices + path.read_text() + segments)
    assert_pose(read_vicon_nexus_csv(path), *caxixi_pose(t))


def test_nexus_writer_uses_the_published_layout(tmp_path):
    t = times_s(1.0, 100.0)
    markers = markers_of("Caxixi", CAXIXI_M, caxixi_pose(t))
    markers["Caxixi:M2"][3] = np.nan
    lines = write_vicon_nexus_csv(tmp_path / "w.csv", markers, rate_hz=100).read_text().splitlines()
    assert lines[:2] == ["Trajectories", "100"]
    assert lines[2] == ",,Caxixi:M1,,,Caxixi:M2,,,Caxixi:M3,,,Caxixi:M4,,"
    assert lines[3] == "Frame,Sub Frame" + ",X,Y,Z" * 4
    assert lines[4] == ",," + ",".join(["mm"] * 12)
    assert lines[5].startswith("1,0,")
    assert lines[8].split(",")[5:8] == ["", "", ""]  # frame 4: M2 occluded
    assert float(lines[5].split(",")[2]) == pytest.approx(markers["Caxixi:M1"][0, 0] * 1000)
    assert len(lines) == 5 + t.size


# A hand-written export: a Devices section first, CRLF line endings, frames from 1,
# marker M3 occluded at frame 51. M1..M3 sit around (x0, 0, 1000) mm with x0 = 2 mm
# per frame, in a layout whose body frame is the world frame.
LITERAL_NEXUS_HEADER = (
    "Devices\r\n"
    "1000\r\n"
    ",,Force Plate 1 - Force,,\r\n"
    "Frame,Sub Frame,Fx,Fy,Fz\r\n"
    ",,N,N,N\r\n"
    "1,0,0.1,0.2,0.3\r\n"
    "1,1,0.1,0.2,0.3\r\n"
    "\r\n"
    "Trajectories\r\n"
    "100\r\n"
    ",,Caxixi:M1,,,Caxixi:M2,,,Caxixi:M3,,\r\n"
    "Frame,Sub Frame,X,Y,Z,X,Y,Z,X,Y,Z\r\n"
    ",,mm,mm,mm,mm,mm,mm,mm,mm,mm\r\n"
)


def literal_nexus_text() -> str:
    rows = []
    for k in range(101):
        x0 = 2.0 * k
        m3 = "," * 2 if k == 50 else f"{x0 - 30:.3f},-50.000,1000.000"
        rows.append(f"{k + 1},0,{x0 + 60:.3f},0.000,1000.000,{x0 - 30:.3f},50.000,1000.000,{m3}\r\n")
    return LITERAL_NEXUS_HEADER + "".join(rows) + "\r\n"


def test_nexus_hand_written_literal_file(tmp_path):
    path = tmp_path / "literal.csv"
    path.write_bytes(literal_nexus_text().encode())
    d = read_vicon_nexus_csv(path)
    assert len(d) == 101 and d.duration_s == pytest.approx(1.0) and d.metadata["rate_hz"] == 100.0
    assert np.flatnonzero(d.missing).tolist() == [50]
    k = np.arange(101)
    expected = np.stack([0.002 * k, 0 * k, 1.0 + 0 * k], axis=1)
    np.testing.assert_allclose(d.position[d.valid], expected[d.valid], atol=1e-9)
    assert d.rotation[d.valid].magnitude().max() < 1e-9


# ------------------------------------------------------------------ object poses
def object_poses(t):
    return {"Caxixi": caxixi_pose(t), "Shoulder": shoulder_pose(t)}


@pytest.mark.parametrize(
    "rotation, angle_unit",
    [("helical", "deg"), ("helical", "rad"), ("euler_xyz", "deg"), ("euler_ZYX", "rad"), ("euler_yzx", "deg")],
)
def test_object_pose_matches_truth(tmp_path, rotation, angle_unit):
    t = times_s()
    path = write_vicon_object_csv(
        tmp_path / "obj.csv", object_poses(t), rate_hz=RATE_HZ, rotation=rotation, angle_unit=angle_unit
    )
    d = read_vicon_object_csv(path, object_name="Caxixi", rotation=rotation)
    assert_pose(d, *caxixi_pose(t))
    np.testing.assert_allclose(d.t, t, atol=1e-12)
    assert d.metadata["angle_unit"] == angle_unit and d.metadata["rotation"] == rotation
    assert d.metadata["format"] == "vicon-object-csv" and d.metadata["section"] == "Objects"


def test_object_columns_are_matched_by_name(tmp_path):
    t = times_s()
    order = ("TZ", "RY", "TX", "RX", "TY", "RZ")
    path = write_vicon_object_csv(tmp_path / "o.csv", object_poses(t), rate_hz=RATE_HZ, column_order=order, section="Segments")
    assert path.read_text().splitlines()[3] == "Frame,Sub Frame," + ",".join(order * 2)
    d = read_vicon_object_csv(path, object_name="Caxixi")
    assert_pose(d, *caxixi_pose(t))
    assert d.metadata["section"] == "Segments"


def test_object_reference_gives_relative_pose_and_occlusion(tmp_path):
    t = times_s()
    poses = object_poses(t)
    poses["Caxixi"][0][20:30] = np.nan
    poses["Shoulder"][0][100:105] = np.nan
    path = write_vicon_object_csv(tmp_path / "o.csv", poses, rate_hz=RATE_HZ)
    d = read_vicon_object_csv(path, object_name="Caxixi", reference_object="Shoulder")
    p, r = caxixi_pose(t)
    p_ref, r_ref = shoulder_pose(t)
    valid = np.ones(t.size, dtype=bool)
    valid[20:30] = valid[100:105] = False
    assert_pose(d, r_ref.inv().apply(p - p_ref), r_ref.inv() * r, valid=valid)


def test_object_units_and_angle_unit_overrides(tmp_path):
    t = times_s()
    path = write_vicon_object_csv(tmp_path / "o.csv", {"Caxixi": caxixi_pose(t)}, rate_hz=RATE_HZ, angle_unit="rad", units="m")
    d = read_vicon_object_csv(path)  # the only object is chosen
    assert_pose(d, *caxixi_pose(t))
    d = read_vicon_object_csv(path, angle_unit="deg", units="mm")
    position, rotation = caxixi_pose(t)
    np.testing.assert_allclose(d.position, position / 1000, atol=1e-9)
    expected = Rotation.from_rotvec(rotation.as_rotvec() * np.pi / 180)
    assert angle_error_rad(d.rotation, expected).max() < 1e-9


def test_object_several_objects_need_a_choice(tmp_path):
    path = write_vicon_object_csv(tmp_path / "o.csv", object_poses(times_s()), rate_hz=RATE_HZ)
    with pytest.raises(DemonstrationError, match=r"o\.csv.*'Caxixi', 'Shoulder'.*object_name="):
        read_vicon_object_csv(path)
    with pytest.raises(DemonstrationError, match=r"o\.csv.*no object 'Guiro'"):
        read_vicon_object_csv(path, object_name="Guiro")
    with pytest.raises(DemonstrationError, match=r"o\.csv.*no reference object 'Hip'"):
        read_vicon_object_csv(path, object_name="Caxixi", reference_object="Hip")


@pytest.mark.parametrize("bad", ["euler", "euler_xyx", "euler_xYz", "quaternion", 3])
def test_object_rotation_argument_is_checked(tmp_path, bad):
    path = write_vicon_object_csv(tmp_path / "o.csv", object_poses(times_s()), rate_hz=RATE_HZ)
    with pytest.raises(DemonstrationError, match="helical"):
        read_vicon_object_csv(path, object_name="Caxixi", rotation=bad)


LITERAL_OBJECTS_HEADER = (
    "Objects\n"
    "100\n"
    ",,Wand,,,,,\n"
    "Frame,Sub Frame,RX,RY,RZ,TX,TY,TZ\n"
    ",,deg,deg,deg,mm,mm,mm\n"
)


def test_object_hand_written_literal_file(tmp_path):
    # The wand turns 0.5 deg per frame about z and moves 1 mm per frame along x.
    rows = [f"{k + 1},0,0,0,{0.5 * k:g},{k},20,300" for k in range(120)]
    rows[7] = "8,0,,,,,,"  # occluded
    path = tmp_path / "wand.csv"
    path.write_text(LITERAL_OBJECTS_HEADER + "\n".join(rows) + "\n")
    for rotation in ("helical", "euler_xyz", "euler_ZYX"):
        d = read_vicon_object_csv(path, rotation=rotation)
        k = np.arange(120)
        assert np.flatnonzero(d.missing).tolist() == [7]
        expected_p = np.stack([k / 1000, 0.02 + 0 * k, 0.3 + 0 * k], axis=1)
        expected_r = Rotation.from_euler("z", np.radians(0.5 * k)[:, None])
        assert_pose(d, expected_p, expected_r, atol_m=1e-12, atol_rad=1e-9)


# -------------------------------------------------------------------- bad input
def small_nexus_text() -> str:
    """A valid 1.5 s, 100 Hz file, instrument plus shoulder, some occlusion."""
    t = times_s(1.5, 100.0)
    markers = all_markers(t)
    markers["Caxixi:M4"][10:20] = np.nan
    with tempfile.TemporaryDirectory() as folder:
        return write_vicon_nexus_csv(Path(folder) / "s.csv", markers, rate_hz=100).read_text()


def small_object_text() -> str:
    t = times_s(1.5, 100.0)
    poses = object_poses(t)
    poses["Caxixi"][0][10:20] = np.nan
    with tempfile.TemporaryDirectory() as folder:
        return write_vicon_object_csv(Path(folder) / "o.csv", poses, rate_hz=100).read_text()


NEXUS_TEXT = small_nexus_text()
OBJECT_TEXT = small_object_text()


def edit_line(text: str, line: int, change) -> str:
    """Apply ``change`` to the cells of 1-based ``line``."""
    lines = text.split("\n")
    cells = lines[line - 1].split(",")
    change(cells)
    lines[line - 1] = ",".join(cells)
    return "\n".join(lines)


def set_cell(line: int, column: int, value: str):
    def change(cells):
        cells[column - 1] = value

    return lambda text: edit_line(text, line, change)


def drop_cell(line: int, column: int):
    return lambda text: edit_line(text, line, lambda cells: cells.pop(column - 1))


def lines_op(op):
    def apply(text):
        lines = text.split("\n")
        op(lines)
        return "\n".join(lines)

    return apply


def blank_markers(lines):
    for i in range(5, len(lines) - 1):
        cells = lines[i].split(",")
        cells[2:8] = [""] * 6  # hide M1 and M2 everywhere
        lines[i] = ",".join(cells)


# (damage to NEXUS_TEXT, regex the message must match besides the file name)
NEXUS_DAMAGE = {
    "empty": (lambda text: "", "empty"),
    "only commas": (lambda text: ",,,\n\n", "empty"),
    "no section": (set_cell(1, 1, "Trajectorie"), "no 'Trajectories' section"),
    "header only": (lambda text: "\n".join(text.split("\n")[:5]), "ends too early"),
    "rate": (set_cell(2, 1, "fast"), "line 2, column 1: expected the frame rate"),
    "frame column": (set_cell(4, 1, "Frames"), "line 4, column 1: expected the column name 'Frame'"),
    "misnamed column": (set_cell(4, 5, "W"), r"line 4, column 5: expected one of X, Y, Z for marker 'Caxixi:M1'"),
    "no Z column": (lambda text: text.replace(",,Caxixi:M2,", ",Caxixi:M2,,", 1), "has no Z column"),
    "duplicate name": (set_cell(3, 6, "Caxixi:M1"), "line 3, column 6: duplicate name"),
    "non-numeric": (set_cell(9, 4, "abc"), r"line 9, column 4 \('Y' of 'Caxixi:M1'\): expected a number.*'abc'"),
    "garbage bytes": (set_cell(9, 4, "1\x00\xff"), r"line 9, column 4"),
    "nan": (set_cell(9, 3, "nan"), r"line 9, column 3 .*finite"),
    "inf": (set_cell(9, 3, "1e400"), r"line 9, column 3 .*finite"),
    "half a marker": (set_cell(9, 3, ""), r"line 9, column 3 .*other columns of marker 'M1'"),
    "frame not integer": (set_cell(9, 1, "4.5"), r"line 9, column 1 .*whole frame"),
    "frame empty": (set_cell(9, 1, ""), r"line 9, column 1 .*whole frame"),
    "sub frame": (set_cell(9, 2, "1"), r"line 9, column 2 .*sub-frame"),
    "duplicate frame": (lines_op(lambda lines: lines.insert(9, lines[8])), r"line 10, column 1 .*duplicate frame number 4"),
    "decreasing frame": (set_cell(9, 1, "2"), r"line 9, column 1 .*decreasing frame number 2 after 3"),
    "short row": (drop_cell(9, 5), r"line 9: expected 23 cells .*got 22"),
    "long row": (lines_op(lambda lines: lines.__setitem__(8, lines[8] + ",7")), r"line 9: expected 23 cells .*got 24"),
    "blank line in data": (lines_op(lambda lines: lines.insert(20, "")), r"line 21: blank line inside the data .*line 22"),
    "unknown unit": (set_cell(5, 4, "furlong"), r"line 5, column 4 \('Y' of 'Caxixi:M1'\): unknown length unit 'furlong'"),
    "no unit": (set_cell(5, 4, ""), r"line 5, column 4 .*no unit"),
    "too short": (lambda text: "\n".join(text.split("\n")[:80]) + "\n", r"0\.740 s long, expected at least 1"),
    "all missing": (lines_op(blank_markers), r"subject .Caxixi.: no frame \(lines 6-156\) shows all 4 markers"),
    "second section": (lambda text: text + "\n" + text, "second 'Trajectories' section"),
}


@pytest.mark.parametrize("case", sorted(NEXUS_DAMAGE))
def test_nexus_bad_input_raises_naming_file_and_place(tmp_path, case):
    damage, message = NEXUS_DAMAGE[case]
    path = tmp_path / f"bad-{case.replace(' ', '_')}.csv"
    path.write_bytes(damage(NEXUS_TEXT).encode("latin-1"))
    with pytest.raises(DemonstrationError, match=message) as info:
        read_vicon_nexus_csv(path, subject="Caxixi", reference_subject="Shoulder")
    assert str(path) in str(info.value)


def test_nexus_fewer_than_three_markers(tmp_path):
    t = times_s()
    markers = {k: v for k, v in all_markers(t).items() if k in ("Caxixi:M1", "Caxixi:M2", "Shoulder:S1")}
    path = nexus_file(tmp_path, markers=markers, name="two.csv")
    with pytest.raises(DemonstrationError, match=r"two\.csv: subject 'Caxixi' has 2 marker.*at least 3"):
        read_vicon_nexus_csv(path, subject="Caxixi")
    with pytest.raises(DemonstrationError, match=r"ok\.csv: subject .Caxixi. has 2 marker.*at least 3"):
        read_vicon_nexus_csv(nexus_file(tmp_path, name="ok.csv"), subject="Caxixi", markers=["M1", "M2"])


def test_missing_file_and_bad_units_argument(tmp_path):
    with pytest.raises(DemonstrationError, match=r"nothere\.csv: cannot read"):
        read_vicon_nexus_csv(tmp_path / "nothere.csv")
    path = tmp_path / "s.csv"
    path.write_text(NEXUS_TEXT)
    with pytest.raises(DemonstrationError, match=r"s\.csv: length unit argument: unknown length unit 'parsec'"):
        read_vicon_nexus_csv(path, subject="Caxixi", units="parsec")


OBJECT_DAMAGE = {
    "empty": (lambda text: "", "empty"),
    "no section": (set_cell(1, 1, "Trajectories"), "no object .* section"),
    "no TX": (set_cell(4, 6, "QX"), r"line 4, column 6: expected one of RX, RY, RZ, TX, TY, TZ for object 'Caxixi'"),
    "two RX": (set_cell(4, 6, "RX"), r"line 4, column 6: second RX column"),
    "no TZ (group short)": (lambda text: text.replace(",,,,,Shoulder", ",,,,Shoulder,", 1), "has no TZ column"),
    "non-numeric": (set_cell(7, 5, "x"), r"line 7, column 5 \('RZ' of 'Caxixi'\)"),
    "angle unit": (set_cell(5, 3, "grad"), r"line 5, column 3 .*unknown angle unit 'grad'"),
    "length unit": (set_cell(5, 7, "furlong"), r"line 5, column 7 .*unknown length unit 'furlong'"),
    "duplicate frame": (lines_op(lambda lines: lines.insert(9, lines[8])), "duplicate frame"),
    "wrong cells": (drop_cell(8, 3), r"line 8: expected 14 cells"),
    "too short": (lambda text: "\n".join(text.split("\n")[:60]) + "\n", "expected at least 1"),
    "all missing": (
        lines_op(lambda lines: [lines.__setitem__(i, ",".join(lines[i].split(",")[:2] + [""] * 12)) for i in range(5, len(lines) - 1)]),
        r"object .Caxixi. is occluded \(empty cells\) in every frame, lines 6-156",
    ),
}


@pytest.mark.parametrize("case", sorted(OBJECT_DAMAGE))
def test_object_bad_input_raises_naming_file_and_place(tmp_path, case):
    damage, message = OBJECT_DAMAGE[case]
    path = tmp_path / f"bad-{case.replace(' ', '_')}.csv"
    path.write_bytes(damage(OBJECT_TEXT).encode("latin-1"))
    with pytest.raises(DemonstrationError, match=message) as info:
        read_vicon_object_csv(path, object_name="Caxixi", reference_object="Shoulder")
    assert str(path) in str(info.value)


def test_object_missing_tx_found_when_only_one_object(tmp_path):
    text = LITERAL_OBJECTS_HEADER.replace("TX", "QX") + "1,0,0,0,0,0,0,0\n"
    path = tmp_path / "qx.csv"
    path.write_text(text)
    with pytest.raises(DemonstrationError, match=r"qx\.csv: line 4, column 6: expected one of .*TX.*'QX'"):
        read_vicon_object_csv(path)


# ----------------------------------------------------------------------- fuzzing
def read_or_reject(reader, data: bytes, **kwargs) -> None:
    """A damaged file reads into a sane Demonstration or raises DemonstrationError."""
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "damaged.csv"
        path.write_bytes(data)
        try:
            d = reader(path, **kwargs)
        except DemonstrationError as exc:
            assert str(path) in str(exc) or "argument" in str(exc)
            return
    assert isinstance(d, Demonstration) and len(d) > 0
    assert np.isfinite(d.position[d.valid]).all() and np.isfinite(d.quat_xyzw[d.valid]).all()


FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


@FUZZ
@given(data=damaged_text(NEXUS_TEXT))
def test_damaged_nexus_file_reads_or_raises_demonstration_error(data):
    read_or_reject(read_vicon_nexus_csv, data, subject="Caxixi", reference_subject="Shoulder")
    read_or_reject(read_vicon_nexus_csv, data)
    read_or_reject(read_vicon_object_csv, data)


@FUZZ
@given(data=damaged_text(OBJECT_TEXT))
def test_damaged_object_file_reads_or_raises_demonstration_error(data):
    read_or_reject(read_vicon_object_csv, data, object_name="Caxixi", reference_object="Shoulder")
    read_or_reject(read_vicon_object_csv, data, rotation="euler_xyz")
    read_or_reject(read_vicon_nexus_csv, data)


def test_undamaged_fuzz_seeds_read(tmp_path):
    (tmp_path / "n.csv").write_text(NEXUS_TEXT)
    (tmp_path / "o.csv").write_text(OBJECT_TEXT)
    assert read_vicon_nexus_csv(tmp_path / "n.csv", subject="Caxixi", reference_subject="Shoulder").missing.sum() == 0
    assert read_vicon_object_csv(tmp_path / "o.csv", object_name="Caxixi", reference_object="Shoulder").missing.sum() == 10


# ----------------------------------------------------------------------- writers
def leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


@pytest.mark.parametrize(
    "call",
    [
        lambda p: write_vicon_nexus_csv(p, {"S:M1": np.zeros((10, 3)), "S:M2": np.zeros((10, 2))}, rate_hz=100),
        lambda p: write_vicon_nexus_csv(p, {"S:M1": np.zeros((10, 3)), "S:M2": np.zeros((9, 3))}, rate_hz=100),
        lambda p: write_vicon_nexus_csv(p, {"S:M1": np.full((10, 3), np.inf)}, rate_hz=100),
        lambda p: write_vicon_nexus_csv(p, {"S,M1": np.zeros((10, 3))}, rate_hz=100),
        lambda p: write_vicon_nexus_csv(p, {"S:M1": np.zeros((10, 3))}, rate_hz=0),
        lambda p: write_vicon_nexus_csv(p, {"S:M1": np.zeros((10, 3))}, rate_hz=100, units="yd"),
        lambda p: write_vicon_object_csv(p, {"W": (np.zeros((10, 3)), np.zeros((10, 3)))}, rate_hz=100),
        lambda p: write_vicon_object_csv(p, {"W": (np.zeros((10, 3)), Rotation.identity(9))}, rate_hz=100),
        lambda p: write_vicon_object_csv(p, {"W": (np.zeros((10, 3)), Rotation.identity(10))}, rate_hz=100, column_order=("RX",)),
        lambda p: write_vicon_object_csv(p, {"W": (np.zeros((10, 3)), Rotation.identity(10))}, rate_hz=100, rotation="euler"),
    ],
)
def test_writer_refusing_input_leaves_no_file(tmp_path, call):
    with pytest.raises(DemonstrationError):
        call(tmp_path / "out.csv")
    assert leftovers(tmp_path) == []


def test_writer_failing_halfway_leaves_old_file_and_no_temp(tmp_path, monkeypatch):
    path = tmp_path / "out.csv"
    path.write_text("previous")

    def broken_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(vicon.os, "replace", broken_replace)
    with pytest.raises(OSError, match="disk full"):
        write_vicon_nexus_csv(path, all_markers(times_s(1.0, 100.0)), rate_hz=100)
    assert leftovers(tmp_path) == ["out.csv"] and path.read_text() == "previous"


def test_writer_overwrites_atomically(tmp_path):
    path = tmp_path / "out.csv"
    path.write_text("previous")
    write_vicon_object_csv(path, object_poses(times_s(1.0, 100.0)), rate_hz=100)
    assert leftovers(tmp_path) == ["out.csv"] and path.read_text().startswith("Objects\n100\n,,Caxixi,,,,,,Shoulder,")
    assert os.stat(path).st_size > 1000
