"""Damaged and malformed camera, board, IMU and audio files: each gives one clear error naming
the file (a DemonstrationError or AudioError), never a traceback from inside a library."""

from __future__ import annotations

import numpy as np
import pytest

cv2 = pytest.importorskip("cv2")

from percussion_gym.demo.readers.camera_calibration import CameraCalibration  # noqa: E402
from percussion_gym.demo.readers.marker_board import MarkerBoard, cube_board  # noqa: E402
from percussion_gym.demo.readers.video import read_imu_csv  # noqa: E402
from percussion_gym.demo.recording import read_recording  # noqa: E402
from percussion_gym.demo.synthetic_take import TakeSettings  # noqa: E402
from percussion_gym.errors import AudioError, DemonstrationError  # noqa: E402

CLEAR = (DemonstrationError, AudioError)


def damaged(good: bytes, seed: int) -> list[tuple[str, bytes]]:
    """Versions of a good file: empty, garbage, cut off at several places, bytes flipped."""
    rng = np.random.default_rng(seed)
    out = [("empty", b""), ("garbage", bytes(rng.integers(0, 256, 300, dtype=np.uint8))), ("text", b"hello\n")]
    for fraction in (0.1, 0.35, 0.6, 0.9):
        out.append((f"cut at {fraction:.0%}", good[: int(len(good) * fraction)]))
    for k in range(3):
        flipped = bytearray(good)
        for i in rng.integers(0, len(good), 6):
            flipped[i] = int(rng.integers(32, 127))
        out.append((f"flipped {k}", bytes(flipped)))
    return out


def non_finite(good: bytes, seed: int) -> list[tuple[str, bytes, int, int]]:
    """Versions of a good CSV with one cell made nan, inf or -inf: (label, bytes, line, column)."""
    rng = np.random.default_rng(seed)
    lines = good.decode().splitlines()
    out = []
    for value in ("nan", "inf", "-inf", "NaN"):
        line, column = int(rng.integers(2, len(lines) + 1)), int(rng.integers(0, len(lines[0].split(","))))
        cells = lines[line - 1].split(",")
        cells[column] = value
        changed = lines[: line - 1] + [",".join(cells)] + lines[line:]
        out.append((f"{value} at line {line}, column {column}", ("\n".join(changed) + "\n").encode(), line, column))
    return out


def expect_clear(load, path, label: str) -> None:
    """``load(path)`` either loads (a damage that left a valid file) or raises one clear error naming ``path``."""
    try:
        load(path)
    except CLEAR as error:
        assert path.name in str(error), f"{label}: the error does not name the file: {error}"
    except Exception as error:  # noqa: BLE001 - the point of the test
        pytest.fail(f"{label}: {type(error).__name__} from inside a library: {error}")


def test_damaged_camera_files_give_clear_errors(tmp_path):
    good = TakeSettings().camera().save(tmp_path / "good.yaml").read_bytes()
    for k, (label, data) in enumerate(damaged(good, 0)):
        path = tmp_path / f"camera_{k}.yaml"
        path.write_bytes(data)
        expect_clear(CameraCalibration.load, path, label)


@pytest.mark.parametrize(("field", "value", "match"), [
    ("camera_matrix", "[1400.0, 0.0, 959.5, 0.0, 1400.0, 539.5, 0.0, 0.0, 1.0]",
     r"camera_matrix is a list, not an OpenCV matrix.*!!opencv-matrix"),
    ("camera_matrix", "1400.0", r"camera_matrix is a single value"),
    ("distortion_coefficients", "[-0.12, 0.06, 0.0004, -0.0003, 0.0]", r"distortion_coefficients is a list"),
])
def test_a_camera_matrix_in_the_wrong_form_names_the_file_the_field_and_the_form(tmp_path, field, value, match):
    good = TakeSettings().camera().save(tmp_path / "good.yaml").read_text()
    lines, out, skipping = good.splitlines(), [], False
    for line in lines:  # replace the field's block by a plain value
        if line.startswith(f"{field}:"):
            out.append(f"{field}: {value}")
            skipping = True
        elif skipping and line.startswith(" "):
            continue
        else:
            skipping = False
            out.append(line)
    path = tmp_path / "camera.yaml"
    path.write_text("\n".join(out) + "\n")
    with pytest.raises(DemonstrationError, match=match) as error:
        CameraCalibration.load(path)
    assert str(path) in str(error.value)


def test_damaged_board_files_give_clear_errors(tmp_path):
    good = cube_board(0.06, 0.05).save(tmp_path / "good.json").read_bytes()
    for k, (label, data) in enumerate(damaged(good, 1)):
        path = tmp_path / f"board_{k}.json"
        path.write_bytes(data)
        expect_clear(MarkerBoard.load, path, label)


IMU_ROWS = ["t_s,qx,qy,qz,qw,gx,gy,gz"] + [f"{0.005 * i:.3f},0,0,{np.sin(0.01 * i):.6f},{np.cos(0.01 * i):.6f},0,0,2"
                                        for i in range(60)]
IMU_CSV = ("\n".join(IMU_ROWS) + "\n").encode()


def test_damaged_imu_files_give_clear_errors(tmp_path):
    for k, (label, data) in enumerate(damaged(IMU_CSV, 2)):
        path = tmp_path / f"imu_{k}.csv"
        path.write_bytes(data)
        expect_clear(read_imu_csv, path, label)


@pytest.mark.parametrize("seed", range(6))
def test_a_non_finite_imu_time_or_quaternion_names_the_file_line_and_column(tmp_path, seed):
    header = IMU_ROWS[0].split(",")
    for k, (label, data, line, column) in enumerate(non_finite(IMU_CSV, seed)):
        path = tmp_path / f"imu_{k}.csv"
        path.write_bytes(data)
        if header[column] not in ("t_s", "qx", "qy", "qz", "qw"):  # the gyro columns are not read
            read_imu_csv(path)
            continue
        with pytest.raises(DemonstrationError) as error:
            read_imu_csv(path)
        assert f"{path}, line {line}, column {header[column]}: " in str(error.value), label
        assert "not a finite number" in str(error.value), label


def test_a_non_finite_frame_time_names_the_file_line_and_column(tmp_path):
    from percussion_gym.demo.readers.video import _frame_times

    good = ("t_s\n" + "".join(f"{i / 30:.6f}\n" for i in range(30))).encode()
    for k, (_, data, line, _) in enumerate(non_finite(good, 7)):
        path = tmp_path / f"frames_{k}.csv"
        path.write_bytes(data)
        with pytest.raises(DemonstrationError, match=rf"frames_{k}.csv, line {line}, column t_s: .* not a finite"):
            _frame_times(path)


def test_damaged_audio_files_give_clear_errors(tmp_path):
    pytest.importorskip("librosa")
    import soundfile as sf

    rng = np.random.default_rng(3)
    sf.write(tmp_path / "good.wav", (0.1 * rng.normal(size=4410)).astype(np.float32), 44100)
    good = (tmp_path / "good.wav").read_bytes()
    for k, (label, data) in enumerate(damaged(good, 3)):
        path = tmp_path / f"audio_{k}.wav"
        path.write_bytes(data)
        expect_clear(read_recording, path, label)
