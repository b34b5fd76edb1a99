"""Writing files so that nothing half-written is ever left behind."""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import BinaryIO


def current_umask() -> int:
    """The process's umask (read by setting it and setting it back)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike) -> Iterator[BinaryIO]:
    """Open a temporary file beside ``path`` for binary writing; on success it is
    renamed onto ``path`` with the mode an ordinary ``open`` would give (0666 less the
    umask, e.g. 0644; ``mkstemp`` makes it 0600), on any error it is removed and ``path``
    is untouched."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as handle:
            yield handle
        os.chmod(tmp, 0o666 & ~current_umask())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


@contextlib.contextmanager
def _staging_folder(parent: Path, prefix: str) -> Iterator[Path]:
    """A fresh hidden folder in ``parent`` (made if absent), removed with whatever is left in it."""
    parent.mkdir(parents=True, exist_ok=True)
    folder = Path(tempfile.mkdtemp(prefix=prefix, dir=parent))
    try:
        yield folder
    finally:
        shutil.rmtree(folder, ignore_errors=True)


@contextlib.contextmanager
def temporary_beside(path: str | os.PathLike, filename: str | None = None) -> Iterator[Path]:
    """A path (named ``filename`` or like ``path``) in a fresh temporary folder next
    to ``path``, for libraries that write to a path themselves; rename it onto
    ``path`` inside the block. The folder and whatever is left in it are removed."""
    path = Path(path)
    with _staging_folder(path.parent, f".{path.name}.") as folder:
        yield folder / (filename or path.name)


@contextlib.contextmanager
def atomic_files(folder: str | os.PathLike) -> Iterator:
    """Write a consistent set of files into ``folder``: ``stage(name)`` gives the
    temporary path to write the file ``name`` to (a library may write it itself); when
    the block ends without an error every staged file is renamed into place, in the order
    staged, else none is. The staging folder is removed either way."""
    folder = Path(folder)
    staged: list[tuple[Path, Path]] = []
    with _staging_folder(folder, ".staging.") as staging:

        def stage(name: str) -> Path:
            staged.append((staging / name, folder / name))
            return staging / name

        yield stage
        missing = [final.name for tmp, final in staged if not tmp.is_file()]
        if missing:
            raise FileNotFoundError(f"{folder}: the writer made no file for {', '.join(missing)}")
        for tmp, final in staged:
            os.replace(tmp, final)


def save_atomically(path: str | os.PathLike, save) -> Path:
    """Have ``save(temporary_path)`` (a library that writes to a path itself: a model's
    ``save``, ``np.save``) write the file, then rename it onto ``path``: a crash mid-write
    leaves the previous file. Returns the path."""
    path = Path(path)
    with atomic_files(path.parent) as stage:
        save(str(stage(path.name)))
    return path


def write_text_atomic(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` through :func:`atomic_output`; returns the path."""
    path = Path(path)
    with atomic_output(path) as handle:
        handle.write(text.encode())
    return path


def prepare_out_dir(path: str | os.PathLike, flag: str = "--out", overwrite: bool | None = None,
                    create: bool = True) -> Path:
    """The output folder ``path``, created if absent; a clear error before any work when
    it is an existing file or cannot be written to. ``overwrite=False`` (a command's
    export without ``--overwrite``) also refuses a folder that already holds files, so
    that an earlier export is never replaced by mistake; ``None`` does not look.
    ``create=False``: the same checks, nothing created (a command that checks its inputs
    first creates the folder once they pass)."""
    from percussion_gym.errors import PercussionGymError

    path = Path(path)
    if path.exists() and not path.is_dir():
        raise PercussionGymError(f"{flag} {path}: is an existing file, not a folder; choose another path")
    held = sorted(p.name for p in path.iterdir()) if overwrite is False and path.is_dir() else []
    if held:
        raise PercussionGymError(f"{flag} {path}: already holds an export ({', '.join(held[:4])}"
                                 f"{', ...' if len(held) > 4 else ''}): --overwrite replaces the "
                                 "files of the same names, or choose another folder")
    if not create:
        existing = next(p for p in (path, *path.parents) if p.exists())
        if not existing.is_dir() or not os.access(existing, os.W_OK | os.X_OK):
            raise PercussionGymError(f"{flag} {path}: {existing} is not a writable folder")
        return path
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise PercussionGymError(f"{flag} {path}: cannot create the folder ({exc.strerror})") from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise PercussionGymError(f"{flag} {path}: the folder is not writable")
    return path


def read_json(path: str | os.PathLike, what: str, error: type[Exception]):
    """The JSON document at ``path``; ``error`` naming the file and ``what`` it should hold
    when it cannot be read or parsed."""
    import json

    path = Path(path)
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise error(f"{path}: cannot read {what} ({exc})") from None
