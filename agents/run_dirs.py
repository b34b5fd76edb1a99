"""The scripts' run folders: made before any work, an earlier run claimed only with
``--resume`` or ``--overwrite``, replaced artefacts removed."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path


def out_dir(path: Path, flag: str = "--out", overwrite: bool | None = None) -> Path:
    """The scripts' output folder, made now: an existing file or an unwritable folder
    there (and with ``overwrite=False`` a folder holding files) stops the script before
    any work (``percussion_gym.fileio.prepare_out_dir``)."""
    from percussion_gym.errors import PercussionGymError
    from percussion_gym.fileio import prepare_out_dir

    try:
        return prepare_out_dir(path, flag, overwrite)
    except PercussionGymError as exc:
        raise SystemExit(str(exc)) from None


def claim_run_dir(out: Path, artefacts: Sequence[str], *, resume: bool, overwrite: bool, what: str) -> list[Path]:
    """Refuse, before any work, a fresh ``what`` (a training run, a search) into ``out``
    when it already holds one: any of ``artefacts`` (file names, or folders that are not
    empty) there. ``resume`` continues it; ``overwrite`` replaces it. Returns what
    ``overwrite`` is to remove (:func:`remove_artefacts`, once the new work is ready to
    write), else []."""
    if resume and overwrite:
        raise SystemExit("--resume continues what --out holds and --overwrite replaces it: pick one")
    found = [out / name for name in artefacts
             if (out / name).is_file() or ((out / name).is_dir() and any((out / name).iterdir()))]
    if found and not (resume or overwrite):
        names = ", ".join(p.name + ("/" if p.is_dir() else "") for p in found)
        raise SystemExit(f"--out {out} already holds a {what} ({names}): --resume continues it, --overwrite "
                         "replaces it, or choose another folder")
    return found if overwrite else []


def remove_artefacts(paths: Iterable[Path]) -> None:
    """Delete the files and folders of a replaced run (``--overwrite``)."""
    import shutil

    for path in paths:
        if path.is_dir():
            shutil.rmtree(path)
        elif path.exists():
            path.unlink()
