"""The camera jobs: a camera's intrinsics from checkerboard photos (``calibrate``) and a
marker cube to print for the camera reader (``cube``), and their text."""

from __future__ import annotations

from pathlib import Path

from percussion_gym.errors import PercussionGymError


def _file_out(out: Path, example: str) -> Path:
    if out.is_dir():
        raise PercussionGymError(f"--out {out}: is a folder; give the calibration file's path, e.g. {example}")
    return out


def calibrate_camera(images, pattern: str, square_m: float, out: Path) -> dict:
    """OpenCV's calibration of the checkerboard ``pattern`` ("COLSxROWS" inner corners,
    squares of ``square_m``) from ``images``, saved to ``out``; the report."""
    from percussion_gym.demo.readers.camera_calibration import calibrate

    cols, sep, rows = pattern.lower().partition("x")
    if not sep or not cols.isdigit() or not rows.isdigit():
        raise PercussionGymError(f"--pattern {pattern!r}: expected COLSxROWS inner corners, e.g. 9x6")
    _file_out(out, "camera.yaml").parent.mkdir(parents=True, exist_ok=True)
    calibration, report = calibrate(images, (int(cols), int(rows)), square_m)
    calibration.save(out)
    return {**report, "file": str(out), "image_size": list(calibration.image_size),
            "camera_matrix": calibration.camera_matrix.tolist(), "distortion": calibration.distortion.tolist()}


def format_camera_calibration(report: dict, pattern: str, n_images: int) -> str:
    lines = [f"calibrated from {len(report['used'])} of {n_images} images (RMS reprojection "
             f"{report['rms_px']:.3f} px), wrote {report['file']}"]
    lines += [f"  no {pattern} checkerboard found in {skipped}" for skipped in report["skipped"]]
    return "\n".join(lines)


def make_cube(out: Path, edge_m: float, marker_m: float, *, dictionary: str = "DICT_4X4_50", first_id: int = 0,
              dpi: int = 600) -> str:
    """The marker cube's board file (cube.json) and its faces to print, in the folder ``out``; what was written."""
    from percussion_gym.demo.readers.marker_board import cube_board, write_printable_faces

    board = cube_board(edge_m, marker_m, dictionary=dictionary, first_id=first_id)
    board.save(out / "cube.json")
    faces = write_printable_faces(board, out, edge_m, marker_m, dpi=dpi)
    return (f"wrote {out / 'cube.json'} and {len(faces)} faces to print at {dpi} dpi (100 %): "
            + ", ".join(p.name for p in faces))
