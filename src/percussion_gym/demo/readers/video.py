"""A demonstration filmed without a Vicon: a camera, an ArUco marker object, and an IMU.

The exoskeleton paper's set-up (shared/seeds/001_…): a marker cube on the instrument,
filmed by a calibrated camera, gives the position; an AHRS IMU at about 200 Hz gives the
orientation; the two clocks and rates are reconciled from the data.

1. **Frames**: decoded by OpenCV, timed by the container (or a ``frames.csv`` of
   ``t_s`` per frame).
2. **Markers**: ``cv2.aruco.ArucoDetector`` with sub-pixel corner refinement; markers
   not on the board are ignored.
3. **Pose per frame**: all visible markers' corners together (PnP, SQPnP, then
   Levenberg-Marquardt refinement on the inliers of a RANSAC pass); a frame is rejected
   (a missing sample) when its RMS reprojection error exceeds ``max_reprojection_px``
   or, with a single marker seen (a planar target, where PnP has two mirror solutions),
   when its orientation flips by more than ``max_flip_deg`` from the previous frame.
4. **IMU** (``imu=``: CSV ``t_s,qx,qy,qz,qw`` [+ ``gx,gy,gz``], IMU world <- IMU, on the
   IMU's clock, any epoch): the clock offset from the data, jointly with the IMU's mounting
   (IMU <- object) and the IMU world's orientation in the camera frame
   (:mod:`.imu_sync`: the speed correlation's peaks over every lag, each judged by how well
   one constant world and mounting carry the IMU's rotations onto the camera's, so that a
   periodic shake's half- and whole-period twins are told apart or, when they cannot be,
   the reader asks for ``imu_offset_s=`` instead of guessing; ``sync="tap"`` uses a sync tap
   at the start): ``metadata["imu_offset_s"]`` = IMU clock time − video time of the same
   instant. The output carries the
   IMU's orientation (its rate and precision) and the camera's position, interpolated
   (cubic) between detected frames, missing across gaps longer than ``max_gap_s``. Where
   the IMU's stream drops out (a gap of more than ``IMU_DROPOUT_SAMPLES`` periods) the
   rotation is the camera's (a cubic rotation spline through its frames), never the IMU's
   interpolated across what it did not measure; the offset's fit leaves those frames out.

``metadata["quality"]``: detection rate, markers per frame, reprojection error, IMU
offset and its confidence, the IMU's dropouts (and the samples the camera filled), the gaps.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from percussion_gym.demo.demonstration import Demonstration
from percussion_gym.demo.readers.camera_calibration import CameraCalibration, import_cv2
from percussion_gym.demo.readers.imu_camera_sync import IMU_DROPOUT_SAMPLES, estimate_imu_offset, fit_at_offset
from percussion_gym.demo.readers.marker_board import MarkerBoard
from percussion_gym.errors import DemonstrationError

VIDEO_SUFFIXES = (".mp4", ".avi", ".mov", ".mkv", ".m4v", ".webm")


@dataclass(frozen=True)
class FramePoses:
    """The camera's view of the object, frame by frame (NaN where not detected)."""

    t_s: np.ndarray  # (F,) video time
    position_m: np.ndarray  # (F, 3) object origin, camera frame
    quat_xyzw: np.ndarray  # (F, 4) camera <- object
    detected: np.ndarray  # (F,) bool
    markers: np.ndarray  # (F,) markers seen
    reprojection_px: np.ndarray  # (F,) RMS, NaN where not detected


def _frame_times(frames_csv: str | Path | None) -> np.ndarray | None:
    """The frame times of a ``frames.csv`` (column ``t_s``), or None without one."""
    if frames_csv is None:
        return None
    try:
        with open(frames_csv, newline="") as handle:
            rows = list(csv.reader(handle))
    except OSError as error:
        raise DemonstrationError(f"{frames_csv}: cannot be read ({error.strerror})") from None
    if not rows or rows[0][:1] != ["t_s"]:
        raise DemonstrationError(f"{frames_csv}: expected a 't_s' column of frame times")
    try:
        times = np.array([float(r[0]) for r in rows[1:]])
    except (ValueError, IndexError):
        raise DemonstrationError(f"{frames_csv}: a frame time is not a number") from None
    require_finite(times[:, None], ["t_s"], frames_csv)
    return times


def require_finite(values: np.ndarray, columns: list[str], path, first_line: int = 2) -> None:
    """A clear error at the first non-finite value (NaN, inf) of a CSV's ``values`` (one row a
    line from ``first_line``): these formats mark nothing missing, so such a value is damage."""
    bad = np.argwhere(~np.isfinite(values))
    if bad.size:
        row, column = (int(i) for i in bad[0])
        raise DemonstrationError(f"{path}, line {row + first_line}, column {columns[column]}: "
                                 f"{values[row, column]} is not a finite number")


def detect_poses(video: str | Path, camera: CameraCalibration, board: MarkerBoard, *, frames: str | Path | None = None,
                 max_reprojection_px: float = 3.0, max_flip_deg: float = 60.0) -> FramePoses:
    """Steps 1-3 of the module docstring: the object's pose in every frame of ``video``."""
    cv2 = import_cv2()
    path = Path(video)
    if not path.is_file():
        raise DemonstrationError(f"{path}: no such video file")
    capture = cv2.VideoCapture(str(path))
    if not capture.isOpened():
        raise DemonstrationError(f"{path}: OpenCV cannot decode it as a video")
    size = (int(capture.get(cv2.CAP_PROP_FRAME_WIDTH)), int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT)))
    if size != camera.image_size:
        raise DemonstrationError(f"{path}: frames are {size[0]}x{size[1]}, the camera calibration is for "
                                 f"{camera.image_size[0]}x{camera.image_size[1]}: calibrate at the video's resolution")
    given = _frame_times(frames)
    parameters = cv2.aruco.DetectorParameters()
    parameters.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    detector = cv2.aruco.ArucoDetector(board.aruco_dictionary(), parameters)
    k, dist = camera.camera_matrix, camera.distortion
    times, positions, quats, counts, errors = [], [], [], [], []
    previous = None
    while True:
        ok, frame = capture.read()
        if not ok:
            break
        times.append(capture.get(cv2.CAP_PROP_POS_MSEC) / 1e3)
        gray = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY) if frame.ndim == 3 else frame
        corners, ids, _ = detector.detectMarkers(gray)
        seen = [] if ids is None else [(int(i), c.reshape(4, 2)) for i, c in zip(ids.ravel(), corners)
                                       if int(i) in board.corners]
        pose = _solve(seen, board, k, dist, max_reprojection_px) if seen else None
        if pose is not None and len(seen) == 1 and previous is not None:
            turn = np.degrees((Rotation.from_quat(previous).inv() * Rotation.from_quat(pose[1])).magnitude())
            if turn > max_flip_deg:
                pose = None  # a planar target's mirror solution
        counts.append(len(seen))
        if pose is None:
            positions.append(np.full(3, np.nan))
            quats.append(np.full(4, np.nan))
            errors.append(np.nan)
        else:
            positions.append(pose[0])
            quats.append(pose[1])
            errors.append(pose[2])
            previous = pose[1]
    capture.release()
    if not times:
        raise DemonstrationError(f"{path}: the video has no frames (truncated or empty)")
    t = np.asarray(times)
    if given is not None:
        if given.size != t.size:
            raise DemonstrationError(f"{frames}: {given.size} frame times for {t.size} frames of {path}")
        t = given
    detected = np.isfinite(np.asarray(errors))
    if not detected.any():
        raise DemonstrationError(f"{path}: no marker of the board ({board.dictionary}, ids {board.ids}) was found in "
                                 f"any of its {t.size} frames: check the board file's dictionary and ids")
    return FramePoses(t - t[0], np.asarray(positions), np.asarray(quats), detected, np.asarray(counts),
                      np.asarray(errors))


def _solve(seen, board: MarkerBoard, k, dist, max_reprojection_px: float):
    """(position, quat xyzw, RMS px) of the object from the seen markers, or None. A marker
    whose corners fit much worse than the others' (seen edge-on, its corners pulled by the
    neighbouring face) is left out and the pose solved again."""
    pose = _solve_markers(seen, board, k, dist, max_reprojection_px)
    if pose is None or len(seen) < 3:
        return None if pose is None else pose[:3]
    per_marker = pose[3]
    worst = int(np.argmax(per_marker))
    if per_marker[worst] > max(OUTLIER_MARKER_PX, 2.0 * float(np.median(per_marker))):
        again = _solve_markers([m for j, m in enumerate(seen) if j != worst], board, k, dist, max_reprojection_px)
        if again is not None:
            return again[:3]
    return pose[:3]


OUTLIER_MARKER_PX = 0.75  # a marker's RMS corner error above this (and twice the others') is left out


def _solve_markers(seen, board: MarkerBoard, k, dist, max_reprojection_px: float):
    """(position, quat xyzw, RMS px, per-marker RMS px) from ``seen`` markers, or None."""
    cv2 = import_cv2()
    object_points = np.concatenate([board.corners[i] for i, _ in seen]).astype(np.float64)
    image_points = np.concatenate([c for _, c in seen]).astype(np.float64)
    if len(seen) == 1:  # a square: IPPE's two solutions, the better one
        ok, rvec, tvec = cv2.solvePnP(object_points, image_points, k, dist, flags=cv2.SOLVEPNP_IPPE)
        inliers = np.arange(4)
    else:
        ok, rvec, tvec, inliers = cv2.solvePnPRansac(object_points, image_points, k, dist, flags=cv2.SOLVEPNP_SQPNP,
                                                      reprojectionError=1.5, iterationsCount=50)
        inliers = np.arange(len(object_points)) if inliers is None else inliers.ravel()
    if not ok or inliers.size < 4:
        return None
    rvec, tvec = cv2.solvePnPRefineLM(object_points[inliers], image_points[inliers], k, dist, rvec, tvec)
    projected, _ = cv2.projectPoints(object_points, rvec, tvec, k, dist)
    squared = np.sum((projected.reshape(-1, 2) - image_points) ** 2, axis=1)
    rms = float(np.sqrt(np.mean(squared[inliers])))
    if not np.isfinite(rms) or rms > max_reprojection_px or tvec[2, 0] <= 0:
        return None
    per_marker = np.sqrt(squared.reshape(-1, 4).mean(axis=1))
    return tvec.ravel(), Rotation.from_rotvec(rvec.ravel()).as_quat(), rms, per_marker


def read_imu_csv(path: str | Path) -> tuple[np.ndarray, Rotation]:
    """(IMU clock times, IMU world <- IMU) from ``t_s,qx,qy,qz,qw[,gx,gy,gz...]``."""
    path = Path(path)
    try:
        with open(path, newline="", encoding="utf-8") as handle:
            rows = list(csv.reader(handle))
    except OSError as error:
        raise DemonstrationError(f"{path}: cannot be read ({error.strerror})") from None
    except (UnicodeDecodeError, csv.Error) as error:
        raise DemonstrationError(f"{path}: not a text CSV file ({error}); expected t_s,qx,qy,qz,qw (+ gx,gy,gz)") \
            from None
    if not rows:
        raise DemonstrationError(f"{path}: empty IMU file")
    header = [c.strip() for c in rows[0]]
    need = ["t_s", "qx", "qy", "qz", "qw"]
    missing = [c for c in need if c not in header]
    if missing:
        raise DemonstrationError(f"{path}: missing column(s) {missing}; expected t_s,qx,qy,qz,qw (+ gx,gy,gz)")
    index = [header.index(c) for c in need]
    values = np.empty((len(rows) - 1, 5))
    for line, row in enumerate(rows[1:], start=2):
        try:
            values[line - 2] = [float(row[i]) for i in index]
        except (ValueError, IndexError):
            raise DemonstrationError(f"{path}, line {line}: expected numbers in t_s,qx,qy,qz,qw") from None
    require_finite(values, need, path)
    if values.shape[0] < 10 or np.any(np.diff(values[:, 0]) <= 0):
        raise DemonstrationError(f"{path}: need at least 10 IMU samples with strictly increasing t_s")
    norms = np.linalg.norm(values[:, 1:], axis=1)
    if np.any(norms < 0.5):
        bad = int(np.flatnonzero(norms < 0.5)[0])
        raise DemonstrationError(f"{path}, line {bad + 2}: the quaternion is not a rotation (norm {norms[bad]:.3f})")
    return values[:, 0], Rotation.from_quat(values[:, 1:])


def _number(name: str, value) -> float | None:
    """A reader option as a float (options may come as text, ``-o KEY=VALUE``), None kept."""
    if value is None or (isinstance(value, str) and value.strip().lower() in ("", "none")):
        return None
    try:
        return float(value)
    except (TypeError, ValueError):
        raise DemonstrationError(f"{name} must be a number, got {value!r}") from None


def read_video(video: str | Path, *, camera: str | Path | CameraCalibration | None = None,
               board: str | Path | MarkerBoard | None = None, imu: str | Path | None = None,
               frames: str | Path | None = None, rate_hz: float | None = None, max_gap_s: float = 0.1,
               imu_offset_s: float | None = None, max_imu_offset_s: float | None = None, sync: str | None = None,
               name: str | None = None) -> Demonstration:
    """A demonstration from a filmed take (module docstring): poses in the camera frame,
    at the IMU's rate with an IMU (``rate_hz`` to choose), else at the video's.
    ``imu_offset_s``: the IMU's clock offset, when known (no search); ``max_imu_offset_s``:
    a bound on it (None: any epoch); ``sync="tap"``: the take starts with a sync tap."""
    if camera is None or board is None:
        missing = " and ".join(n for n, v in (("camera=", camera), ("board=", board)) if v is None)
        raise DemonstrationError(
            f"{video}: a camera take needs {missing}: the camera's calibration (percussion-gym calibrate "
            "writes camera.yaml) and the marker board on the instrument (percussion-gym cube writes cube.json); "
            "on the CLI: -o camera=camera.yaml -o board=cube.json")
    rate_hz, max_gap_s = _number("rate_hz", rate_hz), float(_number("max_gap_s", max_gap_s))
    imu_offset_s, max_imu_offset_s = _number("imu_offset_s", imu_offset_s), _number("max_imu_offset_s", max_imu_offset_s)
    sync = None if sync in (None, "", "none") else sync
    if rate_hz is not None and not rate_hz > 0:
        raise DemonstrationError(f"rate_hz must be a positive rate (Hz), got {rate_hz}")
    camera = camera if isinstance(camera, CameraCalibration) else CameraCalibration.load(camera)
    board = board if isinstance(board, MarkerBoard) else MarkerBoard.load(board)
    path = Path(video)
    poses = detect_poses(path, camera, board, frames=frames)
    quality = {"frames": int(poses.t_s.size), "detection_rate": float(poses.detected.mean()),
               "markers_per_frame": float(poses.markers.mean()),
               "reprojection_px": {"median": float(np.nanmedian(poses.reprojection_px)),
                                   "p95": float(np.nanpercentile(poses.reprojection_px, 95))}}
    metadata = {"source": "camera", "video": str(path), "board": board.dictionary}
    t_d, p_d = poses.t_s[poses.detected], poses.position_m[poses.detected]
    if imu is None:
        t_out = poses.t_s if rate_hz is None else np.arange(0.0, poses.t_s[-1], 1.0 / rate_hz)
        rotation = Slerp(t_d, Rotation.from_quat(poses.quat_xyzw[poses.detected]))(np.clip(t_out, t_d[0], t_d[-1]))
    else:
        imu_t, imu_rotation = read_imu_csv(imu)
        camera_rotation = Rotation.from_quat(poses.quat_xyzw[poses.detected])
        if imu_offset_s is not None:
            found = fit_at_offset(t_d, camera_rotation, imu_t, imu_rotation, imu_offset_s)
        else:
            found = estimate_imu_offset(t_d, camera_rotation, imu_t, imu_rotation, sync=sync,
                                        max_offset_s=max_imu_offset_s)
        offset, world, mount, scale = found.offset_s, found.world, found.mount, 1.0 + 1e-6 * found.drift_ppm
        rate = 1.0 / float(np.median(np.diff(imu_t))) if rate_hz is None else float(rate_hz)
        start, stop = max((imu_t[0] - offset) / scale, t_d[0]), min((imu_t[-1] - offset) / scale, t_d[-1])
        t_out = start + np.arange(int(np.floor((stop - start) * rate)) + 1) / rate
        rotation = world * Slerp(imu_t, imu_rotation)(np.clip(found.imu_time(t_out), imu_t[0], imu_t[-1])) * mount
        rotation, dropouts = _camera_across_imu_dropouts(rotation, t_out, found.imu_time(t_out), imu_t, t_d,
                                                         camera_rotation)
        metadata.update({"imu": str(imu), "imu_offset_s": float(offset), "imu_drift_ppm": float(found.drift_ppm),
                         "imu_world_rotvec": world.as_rotvec().tolist(),
                         "imu_mount_rotvec": mount.as_rotvec().tolist()})
        quality["imu"] = {**found.report(), "rate_hz": float(rate), "dropouts": dropouts}
    from scipy.interpolate import CubicSpline

    spline = CubicSpline(t_d, p_d, axis=0)
    position = spline(np.clip(t_out, t_d[0], t_d[-1]))
    # missing: outside the detected span or across a camera gap longer than max_gap_s
    after = np.searchsorted(t_d, t_out, side="left")
    before = np.clip(after - 1, 0, t_d.size - 1)
    after = np.clip(after, 0, t_d.size - 1)
    near = np.minimum(np.abs(t_out - t_d[before]), np.abs(t_d[after] - t_out)) < 1e-9
    gap = (t_d[after] - t_d[before]) > max_gap_s
    missing = (gap & ~near) | (t_out < t_d[0]) | (t_out > t_d[-1])
    quality["gaps"] = _gaps(poses)
    metadata["quality"] = quality
    return Demonstration(t_out, position, rotation, missing=missing, name=name or path.stem, metadata=metadata)


def _camera_across_imu_dropouts(rotation: Rotation, t_out: np.ndarray, t_imu_out: np.ndarray, imu_t: np.ndarray,
                                t_camera: np.ndarray, camera_rotation: Rotation) -> tuple[Rotation, dict]:
    """``rotation`` (the IMU's, at ``t_out``) with the camera's own rotation wherever the IMU's
    stream has a dropout (a gap of more than ``IMU_DROPOUT_SAMPLES`` periods): what the IMU
    never measured is not interpolated across. The report: the dropouts and the samples filled."""
    period = float(np.median(np.diff(imu_t)))
    after = np.clip(np.searchsorted(imu_t, t_imu_out), 1, imu_t.size - 1)
    dropped = (imu_t[after] - imu_t[after - 1]) > IMU_DROPOUT_SAMPLES * period
    gaps = np.diff(imu_t)[np.diff(imu_t) > IMU_DROPOUT_SAMPLES * period]
    report = {"count": int(gaps.size), "longest_s": float(gaps.max()) if gaps.size else 0.0,
              "samples_from_camera": int(dropped.sum())}
    if not dropped.any():
        return rotation, report
    from scipy.spatial.transform import RotationSpline

    quat = rotation.as_quat()  # a cubic through the camera's frames: a fast turn curves between two frames
    quat[dropped] = RotationSpline(t_camera, camera_rotation)(np.clip(t_out[dropped], t_camera[0], t_camera[-1])).as_quat()
    return Rotation.from_quat(quat), report


def _gaps(poses: FramePoses) -> dict:
    """Runs of undetected frames: how many and the longest (s)."""
    lost = ~poses.detected
    edges = np.diff(np.concatenate([[0], lost.astype(int), [0]]))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    dt = float(np.median(np.diff(poses.t_s))) if poses.t_s.size > 1 else 0.0
    return {"count": int(starts.size), "longest_s": float(((stops - starts).max() if starts.size else 0) * dt)}
