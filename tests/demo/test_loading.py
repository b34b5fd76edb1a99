import numpy as np
import pytest
from conftest import make_demo

from percussion_gym.demo.loading import detect_format, load_demonstration, load_segments
from percussion_gym.demo.readers.native import write_csv, write_npz
from percussion_gym.errors import DemonstrationError


def test_paths_dispatch_by_suffix_and_content(tmp_path):
    d = make_demo(duration_s=3.0, missing_ranges=[(1.0, 1.02), (2.0, 2.2)])
    npz = write_npz(d, tmp_path / "a.npz")
    csv = write_csv(d, tmp_path / "a.csv")
    assert detect_format(npz) == "npz" and detect_format(csv) == "csv"
    for path in (npz, csv, str(npz)):
        loaded = load_demonstration(path)
        report = loaded.metadata["gap_report"]
        assert len(report["filled"]) == 1 and len(report["long"]) == 1
        assert loaded.missing.sum() == 61  # the 0.2 s gap stays missing, the 20 ms one is filled


def test_split_gives_segments(tmp_path):
    d = make_demo(duration_s=3.0, missing_ranges=[(1.4, 1.6)])
    segments = load_segments(write_npz(d, tmp_path / "a.npz"))
    assert len(segments) == 2 and all(not s.missing.any() for s in segments)
    with pytest.raises(DemonstrationError, match="load_segments"):
        load_demonstration(tmp_path / "a.npz", long_gaps="split")


def test_demonstration_passes_through():
    d = make_demo()
    assert np.array_equal(load_demonstration(d).position, d.position)


@pytest.mark.parametrize(
    "name, content, message",
    [
        ("x.wav", b"RIFF", "unknown file type '.wav'"),
        ("x.csv", b"", "file is empty"),
        ("x.csv", b"a,b,c\n1,2,3\n", "unrecognised CSV"),
    ],
)
def test_unknown_or_unrecognised_files(tmp_path, name, content, message):
    path = tmp_path / name
    path.write_bytes(content)
    with pytest.raises(DemonstrationError, match=message):
        load_demonstration(path)


def test_missing_file_and_unknown_format(tmp_path):
    with pytest.raises(DemonstrationError, match="file not found"):
        load_demonstration(tmp_path / "absent.npz")
    write_npz(make_demo(), tmp_path / "a.npz")
    with pytest.raises(DemonstrationError, match="unknown format 'xls'"):
        load_demonstration(tmp_path / "a.npz", format="xls")
