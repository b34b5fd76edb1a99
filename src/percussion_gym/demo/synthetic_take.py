"""Synthetic camera + IMU takes: a known motion filmed as the exoskeleton paper records it.

The built-in performer's instrument motion carries a marker cube
(:func:`~percussion_gym.demo.readers.marker_board.cube_board`) in front of a camera with
known intrinsics and lens distortion: every frame draws the faces that look at the
camera (white faces, the ArUco markers warped onto them, far faces first), distorts the
image as the lens would, blurs it and adds sensor noise; the frames are encoded as MP4.
An IMU on the instrument reports its orientation in its own world frame, through its own
mounting, at its own rate and on its own clock (``imu_offset_s`` = IMU clock time −
video time of the same instant), with noise, written as ``t_s,qx,qy,qz,qw,gx,gy,gz``.
The truth (object poses in the camera frame at every frame, the IMU's rotations) comes
back for the tests and the accuracy table.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from percussion_gym.demo.readers.camera_calibration import CameraCalibration, import_cv2
from percussion_gym.demo.readers.marker_board import MarkerBoard, cube_board


@dataclass(frozen=True)
class TakeSettings:
    """A synthetic take (module docstring); defaults: the accuracy goal's take."""

    width: int = 1920
    height: int = 1080
    fps: float = 30.0
    duration_s: float = 20.0
    style: str = "samba"
    performer: int = 0
    distance_m: float = 0.6
    edge_m: float = 0.06
    marker_m: float = 0.05
    focal_px: float = 1400.0
    distortion: tuple[float, ...] = (-0.12, 0.06, 0.0004, -0.0003, 0.0)
    blur_sigma_px: float = 0.8
    noise_std: float = 3.0  # grey levels
    face_px: int = 240  # texture resolution of a cube face
    imu_rate_hz: float = 200.0
    imu_offset_s: float = 0.137
    imu_noise_deg: float = 0.05
    gyro_noise_rad_s: float = 0.01
    imu_world_rotvec: tuple[float, float, float] = (0.4, -1.1, 0.3)  # camera <- IMU world
    imu_mount_rotvec: tuple[float, float, float] = (0.2, 0.15, -0.5)  # IMU <- object
    dictionary: str = "DICT_4X4_50"
    # a periodic shake instead of the performer (None: the performer): a sinusoidal turn about
    # one axis of the object at shake_hz, shake_rad in amplitude, from shake_start_s on
    shake_hz: float | None = None
    shake_rad: float = 0.3
    shake_start_s: float = 0.0
    drift_rad: float = 0.0  # slow turns about the other two axes (periods 5.3 s and 7.1 s) under the shake
    tap_at_s: float | None = None  # a sharp tap at this time: a 0.5 rad turn within about 30 ms, then still
    imu_span_s: tuple[float, float] | None = None  # the IMU records over this video-time span (default: the video's)
    imu_clock_ppm: float = 0.0  # the IMU's clock runs this fast: its time = imu_offset_s + (1 + ppm 1e-6) video time

    def camera(self) -> CameraCalibration:
        k = np.array([[self.focal_px, 0, self.width / 2 - 0.5], [0, self.focal_px, self.height / 2 - 0.5], [0, 0, 1]])
        return CameraCalibration(k, np.array(self.distortion), (self.width, self.height))

    def board(self) -> MarkerBoard:
        return cube_board(self.edge_m, self.marker_m, dictionary=self.dictionary)


@dataclass
class TakeTruth:
    """What the synthetic take shows: per frame, the object's pose in the camera frame."""

    t_s: np.ndarray  # (F,) frame times, video clock
    position_m: np.ndarray  # (F, 3) object origin in the camera frame
    rotation: Rotation  # (F,) camera <- object
    imu_world: Rotation = field(default=None)  # camera <- IMU world
    imu_mount: Rotation = field(default=None)  # IMU <- object
    settings: TakeSettings = field(default=None)

    def at(self, t_s: np.ndarray) -> tuple[np.ndarray, Rotation]:
        """Position and rotation at any video times ``t_s`` (the motion itself, not frames)."""
        return take_motion(self.settings, np.asarray(t_s, dtype=float))


def take_motion(settings: TakeSettings, t_s: np.ndarray) -> tuple[np.ndarray, Rotation]:
    """The object's pose in the camera frame at ``t_s``: the built-in performer's instrument
    motion about its mean, at ``distance_m`` in front of the camera, turned so that three
    faces look at it."""
    if settings.shake_hz is not None:
        return shake_motion(settings, t_s)
    from percussion_gym.demo.synthetic import perform

    demo = perform(settings.style, settings.performer, duration_s=settings.duration_s + 1.0).truth
    position = np.column_stack([np.interp(t_s, demo.t, demo.position[:, k]) for k in range(3)])
    rotation = Slerp(demo.t, Rotation.from_quat(demo.quat_xyzw))(np.clip(t_s, demo.t[0], demo.t[-1]))
    mean = rotation.mean()
    # the cube faces the camera (its +z toward -z of the camera), turned 35 deg about x and y
    facing = Rotation.from_euler("xyz", [180 + 35, 35, 0], degrees=True)
    return (position - position.mean(axis=0)) @ facing.as_matrix().T + [0, 0, settings.distance_m], \
        facing * mean.inv() * rotation


def shake_motion(settings: TakeSettings, t_s: np.ndarray) -> tuple[np.ndarray, Rotation]:
    """A periodic shake in front of the camera (``TakeSettings.shake_hz``): a sinusoidal turn
    about the object's x axis and a 15 mm stroke, ramped in over 0.3 s from ``shake_start_s``,
    with ``drift_rad`` slow turns about y and z and a slow 20 mm sway, and an optional tap."""
    t = np.asarray(t_s, dtype=float)
    ramp = np.clip((t - settings.shake_start_s) / 0.3, 0.0, 1.0)
    phase = 2 * np.pi * settings.shake_hz * np.maximum(t - settings.shake_start_s, 0.0)
    angles = np.zeros((t.size, 3))
    angles[:, 0] = settings.shake_rad * ramp * np.sin(phase)
    angles[:, 1] = settings.drift_rad * np.sin(2 * np.pi * t / 5.3 + 0.4)
    angles[:, 2] = settings.drift_rad * np.sin(2 * np.pi * t / 7.1 + 1.9)
    if settings.tap_at_s is not None:
        angles[:, 2] += 0.25 * (1.0 + np.tanh((t - settings.tap_at_s) / 0.008))  # turned 0.5 rad, and stopped
    motion = Rotation.from_rotvec(angles[:, 1:2] * [0, 1, 0]) * Rotation.from_rotvec(angles[:, 2:3] * [0, 0, 1]) \
        * Rotation.from_rotvec(angles[:, 0:1] * [1, 0, 0])
    position = np.zeros((t.size, 3))
    position[:, 1] = 0.015 * ramp * np.sin(phase)
    position[:, 0] = 0.02 * np.sin(2 * np.pi * t / 6.1) * (settings.drift_rad > 0)
    facing = Rotation.from_euler("xyz", [180 + 35, 35, 0], degrees=True)
    return position @ facing.as_matrix().T + [0, 0, settings.distance_m], facing * motion


def _face_texture(board: MarkerBoard, marker: int, settings: TakeSettings) -> np.ndarray:
    """A white face with the marker centred on it (uint8, about ``face_px`` square): the
    marker drawn at a whole number of pixels per bit cell, the face sized to match."""
    cv2 = import_cv2()
    cells = board.aruco_dictionary().markerSize + 2  # the bits and the black border
    per_cell = max(1, int(round(settings.face_px * settings.marker_m / settings.edge_m / cells)))
    side = cells * per_cell
    n = int(round(side * settings.edge_m / settings.marker_m))
    n += (n - side) % 2  # the same margin on both sides
    face = np.full((n, n), 255, np.uint8)
    start = (n - side) // 2
    face[start : start + side, start : start + side] = cv2.aruco.generateImageMarker(board.aruco_dictionary(), marker, side)
    return face


def _distortion_maps(camera: CameraCalibration) -> tuple[np.ndarray, np.ndarray]:
    """For every pixel of the distorted image, where it lies in the ideal pinhole image."""
    cv2 = import_cv2()
    w, h = camera.image_size
    grid = np.stack(np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32)), axis=-1)
    ideal = cv2.undistortPoints(grid.reshape(-1, 1, 2), camera.camera_matrix, camera.distortion, P=camera.camera_matrix)
    ideal = ideal.reshape(h, w, 2)
    return ideal[..., 0].copy(), ideal[..., 1].copy()


def render_take(video: str | Path, settings: TakeSettings = TakeSettings(), *, seed: int = 0,
                imu: str | Path | None = None) -> TakeTruth:
    """Film the take into ``video`` (MP4) and, with ``imu``, write the IMU's CSV; returns the truth."""
    cv2 = import_cv2()
    rng = np.random.default_rng(seed)
    camera, board = settings.camera(), settings.board()
    n = int(round(settings.duration_s * settings.fps))
    t = np.arange(n) / settings.fps
    position, rotation = take_motion(settings, t)
    textures = {m: _face_texture(board, m, settings) for m in board.ids}
    face_corners = {}
    for m, corners in board.corners.items():  # the face around each marker: its square scaled to the edge
        centre = corners.mean(axis=0)
        face_corners[m] = centre + (corners - centre) * (settings.edge_m / settings.marker_m)
    map_x, map_y = _distortion_maps(camera)
    w, h = camera.image_size
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), settings.fps, (w, h))
    if not writer.isOpened():
        raise RuntimeError(f"{video}: OpenCV cannot write MP4 here")
    k = camera.camera_matrix
    # the texture's outer edges (pixel centres at integers, as OpenCV's projections)
    n_px = next(iter(textures.values())).shape[0]
    source = np.array([[0, 0], [n_px, 0], [n_px, n_px], [0, n_px]], np.float32) - 0.5
    try:
        for i in range(n):
            ideal = np.full((h, w), 90, np.uint8)  # a grey room
            r, p = rotation[i].as_matrix(), position[i]
            faces = []
            for m, corners in face_corners.items():
                cam = corners @ r.T + p
                normal = r @ np.cross(corners[3] - corners[0], corners[1] - corners[0])  # outward
                if np.dot(normal, -cam.mean(axis=0)) <= 0.15 * np.linalg.norm(normal) * np.linalg.norm(cam.mean(axis=0)):
                    continue  # the face looks away (or edge on)
                faces.append((float(cam[:, 2].mean()), m, cam))
            for _, m, cam in sorted(faces, reverse=True):  # far faces first
                pixels = (cam @ k.T)[:, :2] / cam[:, 2:3]
                x0, y0 = np.floor(pixels.min(axis=0)).astype(int) - 1
                x1, y1 = np.ceil(pixels.max(axis=0)).astype(int) + 1
                x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, w), min(y1, h)
                if x1 <= x0 or y1 <= y0:
                    continue
                homography = cv2.getPerspectiveTransform(source, (pixels - [x0, y0]).astype(np.float32))
                size = (x1 - x0, y1 - y0)
                patch = cv2.warpPerspective(textures[m], homography, size, flags=cv2.INTER_LINEAR)
                mask = cv2.warpPerspective(np.full(textures[m].shape, 255, np.uint8), homography, size) > 127
                roi = ideal[y0:y1, x0:x1]
                roi[mask] = patch[mask]
            frame = cv2.remap(ideal, map_x, map_y, cv2.INTER_LINEAR, borderValue=90)
            if settings.blur_sigma_px > 0:
                frame = cv2.GaussianBlur(frame, (0, 0), settings.blur_sigma_px)
            noisy = frame + rng.normal(0.0, settings.noise_std, frame.shape).astype(np.float32)
            writer.write(cv2.cvtColor(np.clip(noisy, 0, 255).astype(np.uint8), cv2.COLOR_GRAY2BGR))
    finally:
        writer.release()
    truth = TakeTruth(t, position, rotation, Rotation.from_rotvec(settings.imu_world_rotvec),
                      Rotation.from_rotvec(settings.imu_mount_rotvec), settings)
    if imu is not None:
        write_imu(imu, settings, truth, rng)
    return truth


def write_imu(path: str | Path, settings: TakeSettings, truth: TakeTruth, rng: np.random.Generator) -> None:
    """The IMU's CSV: orientation (IMU world <- IMU) and gyro (IMU frame, rad/s) on the IMU's clock."""
    first, last = settings.imu_span_s or (0.0, settings.duration_s)
    t_video = first + np.arange(0.0, last - first, 1.0 / settings.imu_rate_hz)
    _, camera_object = take_motion(settings, t_video)
    world_imu = truth.imu_world.inv() * camera_object * truth.imu_mount.inv()  # IMU world <- IMU
    noise = Rotation.from_rotvec(rng.normal(0, np.deg2rad(settings.imu_noise_deg), (t_video.size, 3)))
    measured = world_imu * noise
    dt = 1.0 / settings.imu_rate_hz
    gyro = (world_imu[:-1].inv() * world_imu[1:]).as_rotvec() / dt
    gyro = np.vstack([gyro, gyro[-1:]]) + rng.normal(0, settings.gyro_noise_rad_s, (t_video.size, 3))
    quat = measured.as_quat()
    with open(path, "w", newline="") as handle:
        out = csv.writer(handle)
        out.writerow(["t_s", "qx", "qy", "qz", "qw", "gx", "gy", "gz"])
        for k in range(t_video.size):
            clock = settings.imu_offset_s + (1.0 + 1e-6 * settings.imu_clock_ppm) * t_video[k]
            out.writerow([f"{clock:.6f}", *(f"{v:.8f}" for v in quat[k]),
                          *(f"{v:.6f}" for v in gyro[k])])


def pose_level_take(settings: TakeSettings, imu_csv: str | Path, *, seed: int = 0, noise_deg: float = 0.3):
    """A take without the video: (frame times, camera <- object with ``noise_deg`` of PnP-like
    rotation noise per axis, the IMU's times and rotations as read back from ``imu_csv``),
    for measuring the clock sync on many takes quickly."""
    from percussion_gym.demo.readers.video import read_imu_csv

    rng = np.random.default_rng(seed)
    t = np.arange(int(round(settings.duration_s * settings.fps))) / settings.fps
    _, rotation = take_motion(settings, t)
    camera = rotation * Rotation.from_rotvec(rng.normal(0.0, np.deg2rad(noise_deg), (t.size, 3)))
    truth = TakeTruth(t, None, rotation, Rotation.from_rotvec(settings.imu_world_rotvec),
                      Rotation.from_rotvec(settings.imu_mount_rotvec), settings)
    write_imu(imu_csv, settings, truth, rng)
    imu_t, imu_rotation = read_imu_csv(imu_csv)
    return t, camera, imu_t, imu_rotation


def render_checkerboards(folder: str | Path, settings: TakeSettings = TakeSettings(), *, pattern: tuple[int, int] = (9, 6),
                         square_m: float = 0.025, n_images: int = 12, seed: int = 0) -> list[Path]:
    """Photos of a checkerboard (``pattern`` inner corners, ``square_m`` squares) held at
    ``n_images`` random poses in front of the take's camera, through its lens (PNG)."""
    cv2 = import_cv2()
    rng = np.random.default_rng(seed)
    camera = settings.camera()
    cols, rows = pattern
    px = 40  # texture pixels per square
    squares = np.indices((rows + 1, cols + 1)).sum(axis=0) % 2
    texture = np.kron(squares, np.ones((px, px))).astype(np.uint8) * 255
    texture = cv2.copyMakeBorder(texture, px, px, px, px, cv2.BORDER_CONSTANT, value=255)  # a white margin
    h_t, w_t = texture.shape
    size_m = (w_t / px * square_m, h_t / px * square_m)
    corners = np.array([[0, 0, 0], [size_m[0], 0, 0], [size_m[0], size_m[1], 0], [0, size_m[1], 0]])
    corners -= [size_m[0] / 2, size_m[1] / 2, 0]
    source = np.array([[0, 0], [w_t, 0], [w_t, h_t], [0, h_t]], np.float32) - 0.5
    map_x, map_y = _distortion_maps(camera)
    w, h = camera.image_size
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for i in range(n_images):
        tilt = Rotation.from_euler("xyz", rng.uniform([-35, -35, -20], [35, 35, 20]), degrees=True)
        offset = rng.uniform([-0.08, -0.05, 0.45], [0.08, 0.05, 0.7])
        cam = corners @ tilt.as_matrix().T + offset
        pixels = (cam @ camera.camera_matrix.T)[:, :2] / cam[:, 2:3]
        homography = cv2.getPerspectiveTransform(source, pixels.astype(np.float32))
        ideal = cv2.warpPerspective(texture, homography, (w, h), borderValue=110)
        photo = cv2.remap(ideal, map_x, map_y, cv2.INTER_LINEAR, borderValue=110)
        photo = cv2.GaussianBlur(photo, (0, 0), settings.blur_sigma_px) if settings.blur_sigma_px > 0 else photo
        noisy = np.clip(photo + rng.normal(0, settings.noise_std, photo.shape), 0, 255).astype(np.uint8)
        path = folder / f"board_{i:02d}.png"
        cv2.imwrite(str(path), noisy)
        paths.append(path)
    return paths
