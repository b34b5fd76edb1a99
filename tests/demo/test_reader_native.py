import os

import numpy as np
import pytest
from conftest import analytic_pose, make_demo
from hypothesis import HealthCheck, given, settings
from mutations import damaged_bytes, damaged_text

from percussion_gym.demo.demonstration import AudioClip, Demonstration
from percussion_gym.demo.readers.native import read_csv, read_npz, write_csv, write_npz
from percussion_gym.errors import DemonstrationError


def rich_demo():
    d = make_demo(missing_ranges=[(0.5, 0.55)], name="shake", metadata={"performer": "A", "take": 3})
    position, rotation = analytic_pose(d.t)
    return d.replace(
        streams={"hand": (position + 0.1, rotation, d.missing)},
        audio=AudioClip(np.sin(np.arange(4410) / 10.0), 44100.0, 0.25),
    )


def assert_same(a: Demonstration, b: Demonstration, atol: float):
    np.testing.assert_allclose(a.t, b.t, atol=atol)
    np.testing.assert_array_equal(a.missing, b.missing)
    np.testing.assert_allclose(a.position, b.position, atol=atol, equal_nan=True)
    np.testing.assert_allclose(a.quat_xyzw, b.quat_xyzw, atol=atol, equal_nan=True)
    assert a.name == b.name and a.metadata == b.metadata
    assert sorted(a.streams) == sorted(b.streams)
    for k in a.streams:
        np.testing.assert_allclose(a.streams[k].position, b.streams[k].position, atol=atol, equal_nan=True)


def test_npz_round_trip_keeps_everything(tmp_path):
    d = rich_demo()
    back = read_npz(write_npz(d, tmp_path / "d.npz"))
    assert_same(d, back, atol=0)
    np.testing.assert_array_equal(back.audio.samples, d.audio.samples)
    assert back.audio.offset_s == 0.25 and back.audio.rate_hz == 44100.0


def test_csv_round_trip(tmp_path):
    d = rich_demo()
    back = read_csv(write_csv(d, tmp_path / "d.csv"))
    assert_same(d, back, atol=1e-7)
    assert back.audio is None  # CSV holds poses only (documented)


def test_csv_written_in_the_documented_layout(tmp_path):
    path = write_csv(make_demo(name="x"), tmp_path / "d.csv")
    lines = path.read_text().splitlines()
    assert lines[0] == "# percussion_gym demonstration v1"
    assert lines[3] == "t_s,x_m,y_m,z_m,qx,qy,qz,qw,missing"


def test_hand_written_minimal_csv(tmp_path):
    rows = ["t_s,x_m,y_m,z_m,qx,qy,qz,qw"] + [f"{k / 100},{k / 1000},0,0,0,0,0,1" for k in range(150)]
    (tmp_path / "m.csv").write_text("\n".join(rows) + "\n")
    d = read_csv(tmp_path / "m.csv")
    assert d.n_samples == 150 and d.rate_hz == pytest.approx(100.0) and d.name == "m"
    assert d.position[149, 0] == pytest.approx(0.149)


BAD_CSV = {
    "empty": ("", "file is empty"),
    "no columns": ("# percussion_gym demonstration v1\n", "no column-name row"),
    "misnamed": ("t_s,x,y,z,qx,qy,qz,qw\n0,0,0,0,0,0,0,1\n", r"missing column\(s\) \['x_m', 'y_m', 'z_m'\]"),
    "non-numeric": ("t_s,x_m,y_m,z_m,qx,qy,qz,qw\n0,0,abc,0,0,0,0,1\n", "line 2, column 'y_m': 'abc' is not a number"),
    "short row": ("t_s,x_m,y_m,z_m,qx,qy,qz,qw\n0,0,0,0,0,0,1\n", "line 2: expected 8 cells, got 7"),
    "empty cell": ("t_s,x_m,y_m,z_m,qx,qy,qz,qw\n0,0,,0,0,0,0,1\n1.5,0,0,0,0,0,0,1\n", "line 2, column 'y_m': empty"),
    "bad flag": ("t_s,x_m,y_m,z_m,qx,qy,qz,qw,missing\n0,0,0,0,0,0,0,1,2\n", "column 'missing': expected 0 or 1"),
    "duplicate time": ("t_s,x_m,y_m,z_m,qx,qy,qz,qw\n0,0,0,0,0,0,0,1\n0,0,0,0,0,0,0,1\n", "duplicate time stamp at sample 1"),
    "short": ("t_s,x_m,y_m,z_m,qx,qy,qz,qw\n0,0,0,0,0,0,0,1\n0.5,0,0,0,0,0,0,1\n", "expected at least 1.0 s"),
    "non-unit": ("t_s,x_m,y_m,z_m,qx,qy,qz,qw\n0,0,0,0,0,0,0,2\n1.5,0,0,0,0,0,0,1\n", "sample 0 has norm 2"),
    "all missing": ("t_s,x_m,y_m,z_m,qx,qy,qz,qw,missing\n0,,,,,,,,1\n1.5,,,,,,,,1\n", "all 2 samples are marked missing"),
    "bad json": ("# metadata: {oops\nt_s,x_m,y_m,z_m,qx,qy,qz,qw\n", "line 1: metadata is not valid JSON"),
}


@pytest.mark.parametrize("case", sorted(BAD_CSV))
def test_bad_csv_names_file_line_and_column(tmp_path, case):
    text, message = BAD_CSV[case]
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(DemonstrationError, match=message) as info:
        read_csv(path)
    assert str(path) in str(info.value)


def test_bad_npz_files(tmp_path):
    (tmp_path / "garbage.npz").write_bytes(b"not a zip")
    with pytest.raises(DemonstrationError, match="not a readable NPZ"):
        read_npz(tmp_path / "garbage.npz")
    np.savez(tmp_path / "other.npz", a=np.zeros(3))
    with pytest.raises(DemonstrationError, match="'format' is missing"):
        read_npz(tmp_path / "other.npz")
    with pytest.raises(DemonstrationError, match="file not found"):
        read_npz(tmp_path / "absent.npz")


def test_failed_write_leaves_nothing_behind(tmp_path, monkeypatch):
    def explode(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(np, "savez_compressed", explode)
    with pytest.raises(RuntimeError):
        write_npz(make_demo(), tmp_path / "d.npz")
    assert os.listdir(tmp_path) == []


def _valid_or_documented_error(reader, path):
    try:
        d = reader(path)
    except DemonstrationError:
        return
    assert isinstance(d, Demonstration) and np.isfinite(d.position[d.valid]).all()


def _written_bytes(writer, demo, file_name) -> bytes:
    """A valid file's bytes, to be damaged by the fuzz tests."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        return writer(demo, os.path.join(tmp, file_name)).read_bytes()


SMALL = make_demo(duration_s=1.2, rate_hz=30.0, missing_ranges=[(0.5, 0.55)])
SMALL = SMALL.replace(streams={"hand": analytic_pose(SMALL.t)}, audio=AudioClip(np.zeros(100), 100.0))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(blob=damaged_text(_written_bytes(write_csv, SMALL, "d.csv").decode()))
def test_damaged_csv_reads_or_raises_the_documented_error(tmp_path, blob):
    path = tmp_path / "damaged.csv"
    path.write_bytes(blob)
    _valid_or_documented_error(read_csv, path)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(blob=damaged_bytes(_written_bytes(write_npz, SMALL, "d.npz")))
def test_damaged_npz_reads_or_raises_the_documented_error(tmp_path, blob):
    path = tmp_path / "damaged.npz"
    path.write_bytes(blob)
    _valid_or_documented_error(read_npz, path)
