"""C3D reader: fixtures written with write_c3d from an analytic rigid-body motion."""

from __future__ import annotations

import os
import struct
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from scipy.spatial.transform import Rotation

pytest.importorskip("ezc3d")

from conftest import analytic_pose
from mutations import damaged_bytes

from percussion_gym.demo.demonstration import Demonstration
from percussion_gym.demo.readers.c3d import check_c3d_layout, read_c3d, write_c3d
from percussion_gym.errors import DemonstrationError

RATE_HZ = 200.0
# Marker layout in the body frame (m): centroid 0, the first marker on +x, the first
# three spanning a plane whose normal (after removing its x part) is +z -- so the body
# frame rigid_body.py defines from this layout is exactly this frame.
BODY_M = np.array([[0.09, 0.0, 0.0], [-0.03, 0.06, -0.015], [-0.03, -0.06, -0.015], [-0.03, 0.0, 0.03]])
SHOULDER_M = np.array([[0.08, 0.0, 0.0], [-0.04, 0.05, -0.01], [-0.04, -0.05, -0.01], [0.0, 0.0, 0.02]])


def times(duration_s: float = 2.5, rate_hz: float = RATE_HZ) -> np.ndarray:
    return np.arange(round(duration_s * rate_hz) + 1) / rate_hz


def shoulder_pose(t: np.ndarray) -> tuple[np.ndarray, Rotation]:
    position = np.stack([0.1 + 0.01 * np.sin(t), 0.2 + 0.02 * np.cos(0.7 * t), 0.5 + 0.0 * t], axis=1)
    return position, Rotation.from_rotvec(np.stack([0.05 * t, 0.3 + 0.1 * np.sin(t), -0.2 + 0 * t], axis=1))


def marker_tracks(prefix: str, layout: np.ndarray, position: np.ndarray, rotation: Rotation) -> dict:
    return {
        f"{prefix}:M{k + 1}": position + rotation.apply(np.tile(b, (len(position), 1))) for k, b in enumerate(layout)
    }


def instrument_markers(t: np.ndarray) -> dict:
    position, rotation = analytic_pose(t)
    return marker_tracks("Shaker", BODY_M, position, rotation)


def angle_error_rad(a: Rotation, b: Rotation) -> np.ndarray:
    return (a.inv() * b).magnitude()


def assert_matches_truth(demo: Demonstration, t: np.ndarray, position: np.ndarray, rotation: Rotation) -> None:
    ok = demo.valid
    assert np.max(np.abs(demo.position[ok] - position[ok])) < 1e-6
    assert np.max(angle_error_rad(demo.rotation[ok], rotation[ok])) < 1e-6


@pytest.fixture
def shaker_file(tmp_path):
    t = times()
    return write_c3d(tmp_path / "shaker.c3d", RATE_HZ, instrument_markers(t)), t


# ---------------------------------------------------------------- motion
def test_recovers_the_analytic_motion(shaker_file):
    path, t = shaker_file
    demo = read_c3d(path)
    assert demo.n_samples == t.size and demo.rate_hz == pytest.approx(RATE_HZ)
    assert not demo.missing.any()
    assert_matches_truth(demo, t, *analytic_pose(t))
    assert demo.name == "shaker"
    assert demo.metadata["markers"] == ["Shaker:M1", "Shaker:M2", "Shaker:M3", "Shaker:M4"]
    assert demo.metadata["units"] == "mm" and demo.metadata["format"] == "c3d"


def test_time_stamps_keep_the_first_frame_as_offset(tmp_path):
    t = times(2.0, 100.0) + 1.5
    path = write_c3d(tmp_path / "late.c3d", t, instrument_markers(t))
    demo = read_c3d(path)
    assert demo.time_offset_s == pytest.approx(1.5)
    assert demo.t[1] == pytest.approx(0.01)


def test_explicit_markers_with_and_without_the_subject_prefix(shaker_file):
    path, t = shaker_file
    full = read_c3d(path, markers=["Shaker:M1", "Shaker:M2", "Shaker:M3"])
    short = read_c3d(path, markers=["M1", "M2", "M3"], subject="Shaker")
    bare = read_c3d(path, markers=["M1", "M2", "M3"])
    np.testing.assert_allclose(full.position, short.position)
    np.testing.assert_allclose(full.position, bare.position)
    # a 3-marker body has its own frame: its origin is the three markers' centroid
    np.testing.assert_allclose(
        full.position, analytic_pose(t)[0] + analytic_pose(t)[1].apply(BODY_M[:3].mean(0)), atol=1e-6
    )


def test_reference_body_gives_the_motion_relative_to_it(tmp_path):
    t = times()
    relative_position, relative_rotation = analytic_pose(t)
    ref_position, ref_rotation = shoulder_pose(t)
    lab_position = ref_position + ref_rotation.apply(relative_position)
    lab_rotation = ref_rotation * relative_rotation
    markers = marker_tracks("Shaker", BODY_M, lab_position, lab_rotation)
    markers.update(marker_tracks("Shoulder", SHOULDER_M, ref_position, ref_rotation))
    path = write_c3d(tmp_path / "both.c3d", RATE_HZ, markers)
    for reference in ("Shoulder", ["Shoulder:M1", "Shoulder:M2", "Shoulder:M3", "Shoulder:M4"]):
        demo = read_c3d(path, reference_markers=reference)
        assert demo.metadata["markers"][0] == "Shaker:M1"
        assert_matches_truth(demo, t, relative_position, relative_rotation)
    with pytest.raises(DemonstrationError, match="several subjects"):
        read_c3d(path)
    assert_matches_truth(read_c3d(path, subject="Shaker"), t, lab_position, lab_rotation)


def test_reference_occlusion_makes_the_sample_missing(tmp_path):
    t = times()
    markers = instrument_markers(t)
    ref = marker_tracks("Shoulder", SHOULDER_M, *shoulder_pose(t))
    for label in ("Shoulder:M1", "Shoulder:M2"):
        ref[label][50:60] = np.nan
    markers.update(ref)
    path = write_c3d(tmp_path / "r.c3d", RATE_HZ, markers)
    demo = read_c3d(path, subject="Shaker", reference_markers="Shoulder")
    assert np.flatnonzero(demo.missing).tolist() == list(range(50, 60))


def test_more_than_32767_frames(tmp_path):
    """POINT:FRAMES is a signed 16-bit parameter: long recordings store it wrapped."""
    t = times(33000 / 300.0 - 1 / 300.0, 300.0)
    layout = BODY_M[:3]
    position, rotation = analytic_pose(t)
    path = write_c3d(tmp_path / "long.c3d", 300.0, marker_tracks("Shaker", layout, position, rotation))
    assert check_c3d_layout(path.read_bytes()).frames_wrapped
    demo = read_c3d(path)
    assert demo.n_samples == 33000 and demo.duration_s == pytest.approx(32999 / 300.0)


def test_analog_channels_are_skipped(tmp_path):
    """A file with analog data (10 samples per frame) written by ezc3d itself."""
    import ezc3d

    t = times(1.5, 100.0)
    markers = instrument_markers(t)
    c3d = ezc3d.c3d()
    c3d["parameters"]["POINT"]["RATE"]["value"] = [100.0]
    c3d["parameters"]["POINT"]["LABELS"]["value"] = list(markers)
    c3d["parameters"]["POINT"]["UNITS"]["value"] = ["m"]
    points = np.ones((4, len(markers), t.size))
    points[:3] = np.transpose(np.stack(list(markers.values())), (2, 0, 1))
    c3d["data"]["points"] = points
    c3d["parameters"]["ANALOG"]["RATE"]["value"] = [1000.0]
    c3d["parameters"]["ANALOG"]["LABELS"]["value"] = ["emg1", "emg2"]
    c3d["data"]["analogs"] = np.zeros((1, 2, 10 * t.size))
    c3d.write(str(tmp_path / "analog.c3d"))
    layout = check_c3d_layout((tmp_path / "analog.c3d").read_bytes())
    assert layout.frame_bytes == len(markers) * 16 + 2 * 10 * 4
    assert_matches_truth(read_c3d(tmp_path / "analog.c3d"), t, *analytic_pose(t))


def _to_dec(raw: bytes) -> bytes:
    """IEEE little-endian floats as DEC (VAX F) floats."""
    a = np.frombuffer(raw, np.uint8).reshape(-1, 4).astype(int)
    nonzero = np.frombuffer(raw, "<f4") != 0
    return np.stack([a[:, 2], np.where(nonzero, a[:, 3] + 1, 0), a[:, 0], a[:, 1]], axis=1).astype(np.uint8).tobytes()


def test_dec_processor_files_read_like_intel(shaker_file):
    """Convert an Intel file to DEC (processor byte, every float) and read it again."""
    path, t = shaker_file
    blob = path.read_bytes()
    layout = check_c3d_layout(blob)
    dec = bytearray(blob)
    dec[512 + 3] = 85
    for at in (12, 20):  # header scale and rate
        dec[at : at + 4] = _to_dec(blob[at : at + 4])
    done: set[int] = set()
    for group in layout.groups.values():  # in file order
        for param in group.values():
            if param.kind == 4 and param.raw:
                at = blob.index(param.raw, max(done, default=512) + 1)
                dec[at : at + len(param.raw)] = _to_dec(param.raw)
                done.add(at)
    end = layout.data_offset + layout.n_frames * layout.frame_bytes
    dec[layout.data_offset : end] = _to_dec(blob[layout.data_offset : end])
    path.write_bytes(bytes(dec))
    assert check_c3d_layout(bytes(dec)).processor == "DEC"
    demo = read_c3d(path)
    assert demo.rate_hz == pytest.approx(RATE_HZ)
    assert_matches_truth(demo, t, *analytic_pose(t))


# ---------------------------------------------------------------- occlusion
def test_one_hidden_marker_is_skipped_two_make_the_frame_missing(tmp_path):
    t = times()
    markers = instrument_markers(t)
    markers["Shaker:M4"][20:40] = np.nan
    markers["Shaker:M1"][100:130] = np.nan
    markers["Shaker:M2"][110:120] = np.nan
    demo = read_c3d(write_c3d(tmp_path / "occ.c3d", RATE_HZ, markers))
    assert np.flatnonzero(demo.missing).tolist() == list(range(110, 120))
    assert_matches_truth(demo, t, *analytic_pose(t))


def test_negative_residual_hides_a_marker_whatever_its_coordinates(shaker_file):
    path, t = shaker_file
    blob = bytearray(path.read_bytes())
    layout = check_c3d_layout(bytes(blob))
    for frame in range(30, 60):
        at = layout.data_offset + frame * layout.frame_bytes + 1 * 16  # marker M2
        blob[at : at + 16] = struct.pack("<4f", 900.0, -900.0, 900.0, -1.0)  # garbage, residual -1
    path.write_bytes(bytes(blob))
    demo = read_c3d(path)
    assert not demo.missing.any()
    assert_matches_truth(demo, t, *analytic_pose(t))


# ---------------------------------------------------------------- units
def test_units_from_the_file_and_the_override(tmp_path):
    t = times(1.5, 100.0)
    markers = instrument_markers(t)
    in_m = read_c3d(write_c3d(tmp_path / "m.c3d", 100.0, markers, units="m"))
    in_mm = read_c3d(write_c3d(tmp_path / "mm.c3d", 100.0, markers, units="mm"))
    np.testing.assert_allclose(in_m.position, in_mm.position, atol=1e-6)
    as_cm = read_c3d(tmp_path / "mm.c3d", units="cm")  # the mm numbers taken as cm
    np.testing.assert_allclose(as_cm.position, 10 * in_mm.position, rtol=1e-6)
    assert as_cm.metadata["units"] == "cm"
    with pytest.raises(DemonstrationError, match="furlong"):
        read_c3d(tmp_path / "mm.c3d", units="furlong")


def test_unknown_or_empty_units_in_the_file_are_refused(tmp_path):
    path = write_c3d(tmp_path / "u.c3d", 100.0, instrument_markers(times(1.5, 100.0)))
    blob = path.read_bytes()
    start = blob.index(b"UNITS", 512)
    odd = blob[:start] + blob[start:].replace(b"mm", b"qq", 1)
    path.write_bytes(odd)
    with pytest.raises(DemonstrationError, match=r"u\.c3d.*'qq'"):
        read_c3d(path)
    assert read_c3d(path, units="mm").n_samples == 151
    path.write_bytes(blob[:start] + blob[start:].replace(b"mm", b"  ", 1))
    with pytest.raises(DemonstrationError, match="POINT:UNITS is empty"):
        read_c3d(path)


# ---------------------------------------------------------------- bad input
def test_marker_choice_errors_name_the_labels(shaker_file):
    path, _ = shaker_file
    with pytest.raises(DemonstrationError, match=r"no marker labelled 'Nose'.*Shaker:M1"):
        read_c3d(path, markers=["Shaker:M1", "Nose", "Shaker:M3"])
    with pytest.raises(DemonstrationError, match=r"at least 3 markers.*Shaker:M1"):
        read_c3d(path, markers=["Shaker:M1", "Shaker:M2"])
    with pytest.raises(DemonstrationError, match=r"no markers of subject 'Drum'.*Shaker"):
        read_c3d(path, subject="Drum")
    with pytest.raises(DemonstrationError, match="listed twice"):
        read_c3d(path, markers=["M1", "M2", "M1"])
    with pytest.raises(DemonstrationError, match=r"\['Shaker:M1', 'Shaker:M2'\] are in both"):
        read_c3d(path, markers=["M1", "M2", "M3"], reference_markers=["M1", "M4", "M2"])


@pytest.mark.parametrize(
    "content, message",
    [
        (b"", "empty"),
        (b"time,x,y,z\n0,1,2,3\n", "too short|not a C3D"),
        (bytes(range(256)) * 8, "not a C3D"),
    ],
)
def test_empty_and_garbage_files(tmp_path, content, message):
    path = tmp_path / "bad.c3d"
    path.write_bytes(content)
    with pytest.raises(DemonstrationError, match=message) as info:
        read_c3d(path)
    assert "bad.c3d" in str(info.value)


def test_missing_file(tmp_path):
    with pytest.raises(DemonstrationError, match="not found"):
        read_c3d(tmp_path / "nowhere.c3d")


def test_truncated_file_is_refused_before_ezc3d(shaker_file):
    path, _ = shaker_file
    blob = path.read_bytes()
    for size in (100, 600, 1500, len(blob) - 10):
        path.write_bytes(blob[:size])
        with pytest.raises(DemonstrationError, match="shaker.c3d.*(truncated|too short|parameter section)"):
            read_c3d(path)


def _param_type_at(blob: bytes, name: bytes) -> int:
    """Byte offset of the type field of the first parameter called ``name``."""
    at = blob.index(name, 512)
    return at + len(name) + 2


@pytest.mark.parametrize(
    "patch",
    [
        lambda b, i: b[: i + 1] + b"\xd4" + b[i + 2 :],  # negative dimension count (ezc3d: SIGSEGV)
        lambda b, i: b[:i] + b"\xff\xfe" + b[i:],  # CHAR type, negative dimensions (SIGSEGV)
        lambda b, i: b[:i] + b"\x07" + b[i + 1 :],  # unknown type
    ],
)
def test_records_that_crash_ezc3d_raise_instead(shaker_file, patch):
    path, _ = shaker_file
    blob = path.read_bytes()
    path.write_bytes(patch(blob, _param_type_at(blob, b"UNITS")))
    with pytest.raises(DemonstrationError, match="shaker.c3d: C3D parameter"):
        read_c3d(path)


def test_all_frames_missing_or_too_short(tmp_path):
    t = times(2.0, 100.0)
    markers = instrument_markers(t)
    for label in ("Shaker:M1", "Shaker:M2"):
        markers[label][:] = np.nan
    with pytest.raises(DemonstrationError, match="hidden.c3d"):
        read_c3d(write_c3d(tmp_path / "hidden.c3d", 100.0, markers))
    short = times(0.5, 100.0)
    with pytest.raises(DemonstrationError, match=r"short\.c3d.*at least 1"):
        read_c3d(write_c3d(tmp_path / "short.c3d", 100.0, instrument_markers(short)))


def test_missing_ezc3d_names_the_extra(shaker_file, monkeypatch):
    monkeypatch.setitem(sys.modules, "ezc3d", None)
    with pytest.raises(DemonstrationError, match=r'pip install "percussion-gym\[c3d\]"'):
        read_c3d(shaker_file[0])


# ---------------------------------------------------------------- writer
def test_writer_is_atomic(tmp_path):
    t = times(1.5, 100.0)
    path = write_c3d(tmp_path / "keep.c3d", 100.0, instrument_markers(t))
    before = path.read_bytes()
    bad = instrument_markers(t)
    bad["Shaker:M2"] = bad["Shaker:M2"][:-1]
    with pytest.raises(DemonstrationError, match="Shaker:M2"):
        write_c3d(path, 100.0, bad)
    with pytest.raises(DemonstrationError, match="furlong"):
        write_c3d(path, 100.0, instrument_markers(t), units="furlong")
    with pytest.raises(DemonstrationError, match="regularly spaced"):
        write_c3d(path, np.r_[t[:-1], t[-1] + 0.5], instrument_markers(t))
    assert path.read_bytes() == before
    assert sorted(os.listdir(tmp_path)) == ["keep.c3d"]


# ---------------------------------------------------------------- damage
def _valid_blob() -> bytes:
    import tempfile

    t = times(1.2, 100.0)
    markers = instrument_markers(t)
    markers["Shaker:M4"][10:20] = np.nan
    with tempfile.TemporaryDirectory() as folder:
        return write_c3d(os.path.join(folder, "v.c3d"), 100.0, markers).read_bytes()


VALID_BLOB = _valid_blob()


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(blob=damaged_bytes(VALID_BLOB))
def test_damaged_c3d_reads_or_raises_the_documented_error(tmp_path, blob):
    path = tmp_path / "damaged.c3d"
    path.write_bytes(blob)
    try:
        demo = read_c3d(path)
    except DemonstrationError as exc:
        assert "damaged.c3d" in str(exc)
    else:
        assert isinstance(demo, Demonstration)


def test_damaged_files_never_kill_the_interpreter(tmp_path):
    """Damage that makes bare ezc3d segfault, read in a child process."""
    blob = VALID_BLOB
    at = _param_type_at(blob, b"UNITS")
    path = tmp_path / "crash.c3d"
    path.write_bytes(blob[: at + 1] + b"\xd4" + blob[at + 2 :])
    code = (
        "import sys\nfrom percussion_gym.demo.readers.c3d import read_c3d\n"
        "from percussion_gym.errors import DemonstrationError\n"
        "try:\n    read_c3d(sys.argv[1])\nexcept DemonstrationError:\n    print('refused')\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code, str(path)], capture_output=True, text=True, timeout=60, check=False
    )
    assert done.returncode == 0 and done.stdout.strip() == "refused", done.stderr
