"""Camera intrinsics in and out: the ``cv::FileStorage`` file OpenCV's calibration
writes (YAML or JSON: ``camera_matrix``, ``distortion_coefficients``, ``image_width``,
``image_height``), and a calibration from checkerboard photos (``percussion-gym calibrate``).
OpenCV is the ``camera`` extra (``pip install 'percussion-gym[camera]'``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from percussion_gym.errors import DemonstrationError


def import_cv2():
    try:
        import cv2
    except ImportError:
        raise DemonstrationError("the camera reader needs OpenCV: pip install 'percussion-gym[camera]'") from None
    return cv2


@dataclass(frozen=True)
class CameraCalibration:
    """A pinhole camera with OpenCV's distortion model."""

    camera_matrix: np.ndarray  # (3, 3)
    distortion: np.ndarray  # (k,): k1 k2 p1 p2 [k3 ...]
    image_size: tuple[int, int]  # (width, height), pixels
    rms_px: float | None = None  # the calibration's reprojection error, when it made this

    def __post_init__(self) -> None:
        k = np.asarray(self.camera_matrix, dtype=float)
        d = np.asarray(self.distortion, dtype=float).ravel()
        if k.shape != (3, 3) or not np.all(np.isfinite(k)) or k[0, 0] <= 0 or k[1, 1] <= 0:
            raise DemonstrationError(f"camera_matrix must be a finite 3x3 matrix with positive focal lengths, got {k}")
        if d.size not in (4, 5, 8, 12, 14) or not np.all(np.isfinite(d)):
            raise DemonstrationError(f"distortion_coefficients must be 4, 5, 8, 12 or 14 finite numbers, got {d.size}")
        object.__setattr__(self, "camera_matrix", k)
        object.__setattr__(self, "distortion", d)
        object.__setattr__(self, "image_size", (int(self.image_size[0]), int(self.image_size[1])))

    def save(self, path: str | Path) -> Path:
        """Write the OpenCV file (YAML, or JSON by the suffix), atomically."""
        import os

        from percussion_gym.fileio import temporary_beside

        cv2 = import_cv2()
        path = Path(path)
        with temporary_beside(path) as tmp:  # OpenCV writes to a path itself
            storage = cv2.FileStorage(str(tmp), cv2.FILE_STORAGE_WRITE)
            storage.write("image_width", self.image_size[0])
            storage.write("image_height", self.image_size[1])
            storage.write("camera_matrix", self.camera_matrix)
            storage.write("distortion_coefficients", self.distortion.reshape(1, -1))
            if self.rms_px is not None:
                storage.write("avg_reprojection_error", float(self.rms_px))
            storage.release()
            os.replace(tmp, path)
        return path

    @classmethod
    def load(cls, path: str | Path) -> CameraCalibration:
        """An OpenCV calibration file; a :class:`DemonstrationError` naming the file and the
        missing or malformed entry otherwise."""
        cv2 = import_cv2()
        path = Path(path)
        if not path.is_file():
            raise DemonstrationError(f"{path}: no such camera calibration file")
        try:
            storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
        except (cv2.error, SystemError) as error:  # an empty file: OpenCV raises a SystemError around its own error
            cause = error.__cause__ if isinstance(error, SystemError) and error.__cause__ else error
            message = getattr(cause, "msg", str(cause)).strip().splitlines()[-1]
            raise DemonstrationError(f"{path}: not an OpenCV calibration file ({message})") from None
        if not storage.isOpened():
            raise DemonstrationError(f"{path}: not an OpenCV calibration file (OpenCV cannot open it)")
        try:
            values = {}
            for name in ("camera_matrix", "distortion_coefficients"):
                node = storage.getNode(name)
                if node.empty():
                    raise DemonstrationError(f"{path}: no {name!r} (expected OpenCV's calibration output)")
                if not node.isMap():  # a plain list or a number: node.mat() would fail inside OpenCV
                    kind = "list" if node.isSeq() else "single value" if node.isReal() or node.isInt() else "text"
                    raise DemonstrationError(
                        f"{path}: {name} is a {kind}, not an OpenCV matrix; OpenCV writes it as "
                        f"'{name}: !!opencv-matrix' with rows, cols, dt: d and data: [...] "
                        "(percussion-gym calibrate writes such a file)")
                try:
                    values[name] = node.mat()
                except cv2.error:
                    raise DemonstrationError(f"{path}: {name} is not a readable OpenCV matrix (rows, cols, dt, data)") \
                        from None
            size = [storage.getNode(n).real() for n in ("image_width", "image_height")]
            if not all(s > 0 for s in size):
                raise DemonstrationError(f"{path}: no image_width / image_height (the size the camera was calibrated at)")
            error_node = storage.getNode("avg_reprojection_error")
            rms = None if error_node.empty() else float(error_node.real())
        finally:
            storage.release()
        if values["camera_matrix"] is None or values["distortion_coefficients"] is None:
            raise DemonstrationError(f"{path}: camera_matrix / distortion_coefficients are not matrices")
        try:
            return cls(values["camera_matrix"], values["distortion_coefficients"], (int(size[0]), int(size[1])), rms)
        except DemonstrationError as error:
            raise DemonstrationError(f"{path}: {error}") from None


def calibrate(images: list[str | Path], pattern: tuple[int, int], square_m: float) -> tuple[CameraCalibration, dict]:
    """Intrinsics from photos of a checkerboard with ``pattern`` = (columns, rows) inner
    corners and squares of ``square_m``: corners found and refined in every image, then
    ``cv2.calibrateCamera``. Returns the calibration and a report (images used, skipped)."""
    cv2 = import_cv2()
    cols, rows = (int(v) for v in pattern)
    if cols < 2 or rows < 2 or not square_m > 0:
        raise DemonstrationError(f"--pattern needs at least 2x2 inner corners and --square a positive size, got "
                                 f"{cols}x{rows}, {square_m}")
    grid = np.zeros((rows * cols, 3), np.float32)
    grid[:, :2] = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2) * float(square_m)
    object_points, image_points, used, skipped, size = [], [], [], [], None
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-4)
    for image in images:
        gray = cv2.imread(str(image), cv2.IMREAD_GRAYSCALE)
        if gray is None:
            raise DemonstrationError(f"{image}: cannot be read as an image")
        this = (gray.shape[1], gray.shape[0])
        if size is not None and this != size:
            raise DemonstrationError(f"{image}: {this[0]}x{this[1]} pixels, the others {size[0]}x{size[1]}: "
                                     "calibrate one camera setting at a time")
        size = this
        found, corners = cv2.findChessboardCorners(gray, (cols, rows), flags=cv2.CALIB_CB_ADAPTIVE_THRESH)
        if not found:
            skipped.append(str(image))
            continue
        corners = cv2.cornerSubPix(gray, corners, (11, 11), (-1, -1), criteria)
        object_points.append(grid)
        image_points.append(corners)
        used.append(str(image))
    if len(used) < 3:
        raise DemonstrationError(f"the {cols}x{rows} checkerboard was found in {len(used)} of {len(images)} images; "
                                 "need at least 3 (check --pattern: inner corners, columns x rows)")
    rms, matrix, distortion, _, _ = cv2.calibrateCamera(object_points, image_points, size, None, None)
    return CameraCalibration(matrix, distortion.ravel(), size, float(rms)), {"used": used, "skipped": skipped,
                                                                             "rms_px": float(rms)}
