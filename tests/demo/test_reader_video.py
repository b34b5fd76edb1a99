"""Recording without a Vicon: a camera, an ArUco marker cube and an IMU, on synthetic takes."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

cv2 = pytest.importorskip("cv2")

from percussion_gym.demo.loading import load_demonstration  # noqa: E402
from percussion_gym.demo.readers.camera_calibration import CameraCalibration  # noqa: E402
from percussion_gym.demo.readers.marker_board import CUBE_FACES, MarkerBoard, cube_board  # noqa: E402
from percussion_gym.demo.readers.video import detect_poses, read_imu_csv  # noqa: E402
from percussion_gym.demo.synthetic_take import TakeSettings, render_checkerboards, render_take  # noqa: E402
from percussion_gym.errors import DemonstrationError  # noqa: E402

TAKE = TakeSettings(duration_s=2.5)  # the goal's camera, board and distance (1080p, 30 fps, 0.6 m, 50 mm markers)


def film(folder, settings: TakeSettings, seed: int):
    """(folder, truth): the take filmed into ``folder`` with its IMU, camera and board files."""
    truth = render_take(folder / "take.mp4", settings, seed=seed, imu=folder / "imu.csv")
    settings.camera().save(folder / "camera.yaml")
    settings.board().save(folder / "cube.json")
    return folder, truth


@pytest.fixture(scope="module")
def take(tmp_path_factory):
    return film(tmp_path_factory.mktemp("take"), TAKE, seed=1)


def errors(demo, truth) -> tuple[np.ndarray, np.ndarray]:
    """Position (mm) and orientation (deg) errors of ``demo``'s present samples against the truth."""
    t = demo.t + demo.time_offset_s
    ok = ~demo.missing
    position, rotation = truth.at(t[ok])
    d_position = 1e3 * np.linalg.norm(demo.position[ok] - position, axis=1)
    d_rotation = np.degrees((Rotation.from_quat(demo.quat_xyzw[ok]).inv() * rotation).magnitude())
    return d_position, d_rotation


def test_the_cube_board_has_outward_markers_and_round_trips(tmp_path):
    board = cube_board(0.06, 0.05)
    assert board.ids == [0, 1, 2, 3, 4]
    for marker, face in zip(board.ids, ("+z", "+x", "-x", "+y", "-y")):
        c = board.corners[marker]
        outward = np.cross(c[3] - c[0], c[1] - c[0])  # ArUco order seen from outside: TL, TR, BR, BL
        assert np.allclose(outward / np.linalg.norm(outward), CUBE_FACES[face][0])
        assert np.allclose(np.linalg.norm(c[1] - c[0]), 0.05) and np.allclose(c.mean(axis=0), 0.03 * np.array(CUBE_FACES[face][0]))
    back = MarkerBoard.load(board.save(tmp_path / "cube.json"))
    assert back.dictionary == board.dictionary and all(np.allclose(back.corners[k], board.corners[k]) for k in board.ids)


def test_the_cube_command_writes_the_board_and_faces_to_print(tmp_path, capsys):
    from percussion_gym.cli import main

    assert main(["cube", "--edge", "0.06", "--marker", "0.05", "--dpi", "300", "--out", str(tmp_path)]) == 0
    board = MarkerBoard.load(tmp_path / "cube.json")
    assert board.ids == [0, 1, 2, 3, 4]
    face = cv2.imread(str(tmp_path / "marker_2.png"), cv2.IMREAD_GRAYSCALE)
    assert face.shape == (round(0.06 / 0.0254 * 300),) * 2
    corners, ids, _ = cv2.aruco.ArucoDetector(board.aruco_dictionary()).detectMarkers(face)
    assert ids is not None and ids.ravel().tolist() == [2]
    side = np.linalg.norm(corners[0][0][1] - corners[0][0][0]) / 300 * 0.0254
    assert side == pytest.approx(0.05, rel=0.02)


@pytest.mark.parametrize("content, match", [
    ({"dictionary": "DICT_9X9_1", "markers": {"0": [[0, 0, 0]] * 4}}, "unknown ArUco dictionary"),
    ({"dictionary": "DICT_4X4_50", "markers": {"0": [[0, 0, 0]] * 3}}, "4 finite"),
    ({"markers": {}}, "needs \"dictionary\""),
])
def test_a_bad_board_file_is_a_clear_error(tmp_path, content, match):
    (tmp_path / "board.json").write_text(json.dumps(content))
    with pytest.raises(DemonstrationError, match=match):
        MarkerBoard.load(tmp_path / "board.json")


def test_the_camera_file_round_trips_as_opencv_writes_it(tmp_path):
    camera = TAKE.camera()
    for name in ("camera.yaml", "camera.json"):
        back = CameraCalibration.load(camera.save(tmp_path / name))
        assert np.allclose(back.camera_matrix, camera.camera_matrix) and np.allclose(back.distortion, camera.distortion)
        assert back.image_size == camera.image_size
    fs = cv2.FileStorage(str(tmp_path / "partial.yaml"), cv2.FILE_STORAGE_WRITE)
    fs.write("camera_matrix", camera.camera_matrix)
    fs.release()
    with pytest.raises(DemonstrationError, match="partial.yaml: no 'distortion_coefficients'"):
        CameraCalibration.load(tmp_path / "partial.yaml")


def test_calibrate_makes_an_opencv_file_from_checkerboard_photos(tmp_path, capsys):
    from percussion_gym.cli import main

    settings = replace(TAKE, width=1280, height=720, focal_px=900.0)
    photos = render_checkerboards(tmp_path / "photos", settings, n_images=8, seed=2)
    assert main(["calibrate", *map(str, photos), "--pattern", "9x6", "--square", "0.025",
                 "--out", str(tmp_path / "camera.yaml"), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert len(report["used"]) == 8 and report["rms_px"] < 0.3
    fitted = CameraCalibration.load(tmp_path / "camera.yaml")
    assert fitted.image_size == (1280, 720)
    assert fitted.camera_matrix[0, 0] == pytest.approx(900.0, rel=0.01)
    assert fitted.camera_matrix[:2, 2] == pytest.approx(settings.camera().camera_matrix[:2, 2], abs=2.0)
    # a wrong pattern finds nothing: a clear error naming the counts
    assert main(["calibrate", *map(str, photos[:4]), "--pattern", "7x7", "--square", "0.025",
                 "--out", str(tmp_path / "other.yaml")]) != 0
    assert "found in 0 of 4 images" in capsys.readouterr().err


def test_a_take_with_an_imu_meets_the_accuracy_goal(take):
    folder, truth = take
    demo = load_demonstration(folder / "take.mp4", camera=str(folder / "camera.yaml"), board=str(folder / "cube.json"),
                              imu=str(folder / "imu.csv"))
    assert demo.metadata["imu_offset_s"] == pytest.approx(TAKE.imu_offset_s, abs=0.005)
    assert demo.rate_hz == pytest.approx(TAKE.imu_rate_hz, rel=0.01)  # the IMU's rate by default
    assert (~demo.missing).mean() >= 0.95
    position, rotation = errors(demo, truth)
    assert np.percentile(position, 50) <= 3.2 and np.percentile(position, 99) <= 9.5
    assert np.percentile(rotation, 99) <= 0.5
    # the position is no worse than per-frame PnP's
    poses = detect_poses(folder / "take.mp4", TAKE.camera(), TAKE.board())
    true_position, _ = truth.at(poses.t_s[poses.detected])
    pnp = 1e3 * np.linalg.norm(poses.position_m[poses.detected] - true_position, axis=1)
    assert np.percentile(position, 50) <= 1.25 * np.percentile(pnp, 50)  # 1.007x on 20 s (camera_take.md)
    quality = demo.metadata["quality"]
    assert quality["detection_rate"] > 0.95 and quality["markers_per_frame"] >= 2
    assert quality["imu"]["offset_s"] == demo.metadata["imu_offset_s"]


def test_an_imu_dropout_is_read_from_the_camera_not_interpolated(take, tmp_path):
    """0.5 s of the IMU's stream lost mid-shake: there the camera's rotation is used (a cubic
    through its frames), and counted; the offset is fitted on what the IMU measured. Measured:
    rotation p99 0.48 deg (0.37 without the dropout; 9.7 interpolating the IMU across the gap;
    0.65 with the camera's frames slerped and the gap in the offset's fit, 1.6 ms off)."""
    folder, truth = take
    lines = (folder / "imu.csv").read_text().splitlines()
    lost = TAKE.imu_offset_s + 1.0, TAKE.imu_offset_s + 1.5
    kept = [lines[0]] + [line for line in lines[1:] if not lost[0] <= float(line.split(",")[0]) < lost[1]]
    (tmp_path / "imu.csv").write_text("\n".join(kept) + "\n")
    demo = load_demonstration(folder / "take.mp4", camera=str(folder / "camera.yaml"), board=str(folder / "cube.json"),
                              imu=str(tmp_path / "imu.csv"))
    dropouts = demo.metadata["quality"]["imu"]["dropouts"]
    assert dropouts["count"] == 1 and dropouts["longest_s"] == pytest.approx(0.5, abs=0.02)
    assert dropouts["samples_from_camera"] == pytest.approx(0.5 * TAKE.imu_rate_hz, abs=3)
    assert demo.metadata["imu_offset_s"] == pytest.approx(TAKE.imu_offset_s, abs=0.0005)
    _, rotation = errors(demo, truth)
    assert np.percentile(rotation, 99) <= 0.6


SHAKE = TakeSettings(duration_s=5.0, shake_hz=3.5, drift_rad=0.25, shake_start_s=-5.0, imu_offset_s=1000.0,
                     imu_span_s=(-2.0, 7.0))  # a steady 3.5 Hz shake; the IMU's clock counts from its power-on


@pytest.fixture(scope="module")
def shake_take(tmp_path_factory):
    return film(tmp_path_factory.mktemp("shake"), SHAKE, seed=3)


def test_a_periodic_shake_with_an_imu_clock_1000_s_ahead_meets_the_accuracy_goal(shake_take):
    folder, truth = shake_take
    demo = load_demonstration(folder / "take.mp4", camera=str(folder / "camera.yaml"), board=str(folder / "cube.json"),
                              imu=str(folder / "imu.csv"))
    assert demo.metadata["imu_offset_s"] == pytest.approx(1000.0, abs=0.005)
    imu = demo.metadata["quality"]["imu"]
    assert imu["offset_confidence"] >= 0.5 and imu["method"] == "rotation fit"
    assert len(imu["candidates"]) >= 2  # the half-period twins were judged, and lost
    assert all(abs(c["offset_s"] - 1000.0) > 0.1 for c in imu["candidates"][1:])
    position, rotation = errors(demo, truth)
    assert np.percentile(rotation, 99) <= 0.5
    poses = detect_poses(folder / "take.mp4", SHAKE.camera(), SHAKE.board())
    true_position, _ = truth.at(poses.t_s[poses.detected])
    pnp = 1e3 * np.linalg.norm(poses.position_m[poses.detected] - true_position, axis=1)
    assert np.percentile(position, 50) <= 1.25 * np.percentile(pnp, 50)  # 1.007x on 20 s (camera_take.md)


def test_a_given_imu_offset_is_used_as_given(shake_take):
    folder, _ = shake_take
    demo = load_demonstration(folder / "take.mp4", camera=str(folder / "camera.yaml"), board=str(folder / "cube.json"),
                              imu=str(folder / "imu.csv"), imu_offset_s="1000.0")  # as -o imu_offset_s=1000.0 gives it
    assert demo.metadata["imu_offset_s"] == 1000.0 and demo.metadata["quality"]["imu"]["method"] == "given"


def test_a_camera_take_without_its_board_names_the_fix(shake_take):
    folder, _ = shake_take
    with pytest.raises(DemonstrationError, match="needs board=.*percussion-gym cube writes cube.json"):
        load_demonstration(folder / "take.mp4", camera=str(folder / "camera.yaml"))
    with pytest.raises(DemonstrationError, match="imu_offset_s must be a number"):
        load_demonstration(folder / "take.mp4", camera=str(folder / "camera.yaml"), board=str(folder / "cube.json"),
                           imu=str(folder / "imu.csv"), imu_offset_s="soon")


def test_without_an_imu_the_camera_gives_poses_at_the_video_rate(take, capsys):
    from percussion_gym.cli import main

    folder, truth = take
    options = ["-o", f"camera={folder / 'camera.yaml'}", "-o", f"board={folder / 'cube.json'}"]
    assert main(["inspect", str(folder / "take.mp4"), *options, "--json", "--plot", str(folder / "take.png")]) == 0
    assert (folder / "take.png").read_bytes()[:4] == b"\x89PNG"
    summary = json.loads(capsys.readouterr().out)
    summary = summary[0] if isinstance(summary, list) else summary
    assert summary["rate_hz"] == pytest.approx(TAKE.fps, rel=0.01)
    assert summary["tracking_quality"]["detection_rate"] > 0.95 and "imu_offset_s" not in summary
    from percussion_gym.demo.plot import tracking_summary

    assert "markers per frame" in tracking_summary(summary["tracking_quality"])


def test_frames_without_markers_are_missing_samples(take, tmp_path):
    folder, _ = take
    capture = cv2.VideoCapture(str(folder / "take.mp4"))
    writer = cv2.VideoWriter(str(tmp_path / "blanked.mp4"), cv2.VideoWriter_fourcc(*"mp4v"), TAKE.fps,
                             (TAKE.width, TAKE.height))
    k = 0
    while True:
        ok, frame = capture.read()
        if not ok:
            break
        writer.write(np.full_like(frame, 90) if 30 <= k < 40 else frame)  # a third of a second unseen
        k += 1
    writer.release()
    demo = load_demonstration(tmp_path / "blanked.mp4", camera=TAKE.camera(), board=TAKE.board(), long_gaps="keep",
                              max_fill_s=0.05)
    assert demo.missing.sum() >= 8
    assert demo.metadata["quality"]["gaps"] == {"count": 1, "longest_s": pytest.approx(10 / TAKE.fps, rel=0.05)}


def test_damaged_takes_are_clear_errors(take, tmp_path):
    folder, _ = take
    board, camera = TAKE.board(), TAKE.camera()
    other = MarkerBoard("DICT_5X5_50", board.corners)
    with pytest.raises(DemonstrationError, match="no marker of the board .*DICT_5X5_50.*check the board"):
        detect_poses(folder / "take.mp4", camera, other)
    small = CameraCalibration(camera.camera_matrix, camera.distortion, (1280, 720))
    with pytest.raises(DemonstrationError, match="1920x1080.*1280x720"):
        detect_poses(folder / "take.mp4", small, board)
    data = (folder / "take.mp4").read_bytes()
    (tmp_path / "cut.mp4").write_bytes(data[: len(data) // 3])  # mp4v keeps its index at the end
    with pytest.raises(DemonstrationError, match="cut.mp4"):
        detect_poses(tmp_path / "cut.mp4", camera, board)
    with pytest.raises(DemonstrationError, match="no such video"):
        detect_poses(tmp_path / "none.mp4", camera, board)


@pytest.mark.parametrize("text, match", [("t_s,qx,qy,qz\n0,0,0,0\n", r"missing column\(s\) \['qw'\]"),
                                         ("t_s,qx,qy,qz,qw\n0,0,0,0,1\n1,0,0,x,1\n", "line 3: expected numbers")])
def test_a_bad_imu_file_is_a_clear_error(tmp_path, text, match):
    (tmp_path / "imu.csv").write_text(text)
    with pytest.raises(DemonstrationError, match=match):
        read_imu_csv(tmp_path / "imu.csv")


@pytest.mark.slow  # the default tier: the drift at pose level (test_imu_sync) and a filmed dropout (above)
def test_a_take_with_an_imu_dropout_and_clock_drift_reads_as_well_as_without_them(tmp_path):
    """Issue #47's goal: 10 s of a 3.5 Hz shake, the IMU's clock 300 ppm fast (3 ms over the
    take) and 0.5 s of its stream lost; measured: drift 282 ppm, rotation p99 0.33 deg against
    0.34 for the same take without either fault."""
    settings = replace(SHAKE, duration_s=10.0, imu_span_s=(-2.0, 12.0), imu_clock_ppm=300.0)
    folder, truth = film(tmp_path, settings, seed=3)
    lines = (folder / "imu.csv").read_text().splitlines()
    start = settings.imu_offset_s + (1 + 300e-6) * 4.0
    kept = [lines[0]] + [line for line in lines[1:] if not start <= float(line.split(",")[0]) < start + 0.5]
    (folder / "faulty.csv").write_text("\n".join(kept) + "\n")
    demo = load_demonstration(folder / "take.mp4", camera=str(folder / "camera.yaml"), board=str(folder / "cube.json"),
                              imu=str(folder / "faulty.csv"))
    assert demo.metadata["imu_drift_ppm"] == pytest.approx(300.0, abs=50.0)
    assert demo.metadata["imu_offset_s"] == pytest.approx(settings.imu_offset_s, abs=0.0005)
    assert demo.metadata["quality"]["imu"]["dropouts"]["count"] == 1
    _, rotation = errors(demo, truth)
    assert np.percentile(rotation, 99) <= 0.5
