"""The marker object: which ArUco dictionary, and where each marker's corners sit on it.

A board file (JSON) holds ``dictionary`` (an OpenCV predefined name, e.g. ``DICT_4X4_50``)
and ``markers``: for each marker id, its four corners in the object frame, metres, in
the order ArUco reports them (top-left, top-right, bottom-right, bottom-left, as seen
looking at the marker's face), as ``cv2.aruco.Board`` takes them. :func:`cube_board`
makes one for the exoskeleton paper's cube: a marker centred on each of five faces (the
sixth holds the handle), object frame at the cube's centre.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from percussion_gym.errors import DemonstrationError

FORMAT = "percussion_gym.marker_board/1"
# the cube's faces: outward normal and the face's "up" (top edge direction), object frame
CUBE_FACES = {"+z": ((0, 0, 1), (0, 1, 0)), "+x": ((1, 0, 0), (0, 0, 1)), "-x": ((-1, 0, 0), (0, 0, 1)),
              "+y": ((0, 1, 0), (0, 0, 1)), "-y": ((0, -1, 0), (0, 0, 1)), "-z": ((0, 0, -1), (0, 1, 0))}


@dataclass(frozen=True)
class MarkerBoard:
    """An ArUco dictionary name and {marker id: (4, 3) corners in the object frame, m}."""

    dictionary: str
    corners: dict[int, np.ndarray]

    def __post_init__(self) -> None:
        _dictionary_id(self.dictionary)
        for marker, c in self.corners.items():
            c = np.asarray(c, dtype=float)
            if c.shape != (4, 3) or not np.all(np.isfinite(c)):
                raise DemonstrationError(f"board marker {marker}: corners must be 4 finite (x, y, z) points, got {c.shape}")
        if not self.corners:
            raise DemonstrationError("a marker board needs at least one marker")

    @property
    def ids(self) -> list[int]:
        return sorted(self.corners)

    def aruco_dictionary(self):
        import cv2

        return cv2.aruco.getPredefinedDictionary(_dictionary_id(self.dictionary))

    def save(self, path: str | Path) -> Path:
        from percussion_gym.fileio import write_text_atomic

        data = {"format": FORMAT, "dictionary": self.dictionary,
                "markers": {str(k): np.asarray(v).round(9).tolist() for k, v in sorted(self.corners.items())}}
        write_text_atomic(Path(path), json.dumps(data, indent=2))
        return Path(path)

    @classmethod
    def load(cls, path: str | Path) -> MarkerBoard:
        """A board file (module docstring); a :class:`DemonstrationError` naming the file otherwise."""
        from percussion_gym.fileio import read_json

        path = Path(path)
        data = read_json(path, "a marker board", DemonstrationError)
        if not isinstance(data, dict) or "dictionary" not in data or not isinstance(data.get("markers"), dict):
            raise DemonstrationError(f"{path}: a marker board needs \"dictionary\" and \"markers\" {{id: 4 corners}}")
        try:
            corners = {int(k): np.asarray(v, dtype=float) for k, v in data["markers"].items()}
            return cls(str(data["dictionary"]), corners)
        except (ValueError, TypeError, DemonstrationError) as error:
            raise DemonstrationError(f"{path}: {error}") from None


def _dictionary_id(name: str) -> int:
    import cv2

    value = getattr(cv2.aruco, str(name), None)
    if not str(name).startswith("DICT_") or not isinstance(value, int):
        raise DemonstrationError(f"unknown ArUco dictionary {name!r}; expected an OpenCV name such as DICT_4X4_50")
    return value


def cube_board(edge_m: float, marker_m: float, *, dictionary: str = "DICT_4X4_50", first_id: int = 0,
               faces: tuple[str, ...] = ("+z", "+x", "-x", "+y", "-y")) -> MarkerBoard:
    """A cube of edge ``edge_m`` with a marker of side ``marker_m`` centred on each of
    ``faces`` (ids from ``first_id`` in that order), object frame at the cube's centre."""
    if not (0 < marker_m <= edge_m):
        raise DemonstrationError(f"the marker ({marker_m} m) must be positive and fit the cube's face ({edge_m} m)")
    corners = {}
    for k, face in enumerate(faces):
        if face not in CUBE_FACES:
            raise DemonstrationError(f"unknown cube face {face!r}; expected some of {sorted(CUBE_FACES)}")
        normal, up = (np.asarray(v, dtype=float) for v in CUBE_FACES[face])
        right = np.cross(up, normal)  # seen from outside, x to the right, up the top edge
        centre, h = 0.5 * edge_m * normal, 0.5 * marker_m
        corners[first_id + k] = np.array([centre - h * right + h * up, centre + h * right + h * up,
                                          centre + h * right - h * up, centre - h * right - h * up])
    return MarkerBoard(dictionary, corners)


def write_printable_faces(board: MarkerBoard, folder: str | Path, edge_m: float, marker_m: float,
                          dpi: int = 600) -> list[Path]:
    """One PNG per marker, a face of ``edge_m`` with the marker of ``marker_m`` centred, at
    ``dpi`` (print at 100 % and glue each on its face, the marker's top edge as the board
    file says)."""
    import cv2

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    per_m = dpi / 0.0254
    side = int(round(marker_m * per_m))
    n = int(round(edge_m * per_m))
    paths = []
    for marker in board.ids:
        face = np.full((n, n), 255, np.uint8)
        start = (n - side) // 2
        face[start : start + side, start : start + side] = cv2.aruco.generateImageMarker(board.aruco_dictionary(),
                                                                                          marker, side)
        path = folder / f"marker_{marker}.png"
        cv2.imwrite(str(path), face, [cv2.IMWRITE_PNG_COMPRESSION, 9])
        paths.append(path)
    return paths
