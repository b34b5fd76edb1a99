"""Output files: atomic, ordinary modes, and --out folders checked before any work."""

from __future__ import annotations

import io
import os
import stat

import pytest

from percussion_gym.errors import PercussionGymError
from percussion_gym.fileio import atomic_output, prepare_out_dir, write_text_atomic
from percussion_gym.progress import PLAIN_LINES, progress


@pytest.mark.parametrize("mask", [0o022, 0o077, 0o002])
def test_atomic_files_get_the_mode_open_would_give(tmp_path, mask):
    old = os.umask(mask)
    try:
        path = write_text_atomic(tmp_path / "a.txt", "x")
    finally:
        os.umask(old)
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~mask
    assert os.umask(old) == old  # reading the umask left it as it was


def test_a_failed_write_leaves_nothing(tmp_path):
    with pytest.raises(RuntimeError), atomic_output(tmp_path / "b.bin") as handle:
        handle.write(b"half")
        raise RuntimeError("stop")
    assert list(tmp_path.iterdir()) == []


def test_out_dir_is_made_or_refused_with_a_clear_error(tmp_path):
    assert prepare_out_dir(tmp_path / "new" / "deep").is_dir()
    (tmp_path / "file").write_text("x")
    with pytest.raises(PercussionGymError, match="existing file"):
        prepare_out_dir(tmp_path / "file")
    with pytest.raises(PercussionGymError, match="cannot create"):
        prepare_out_dir(tmp_path / "file" / "below")
    if os.geteuid() != 0:  # root writes anywhere
        locked = tmp_path / "locked"
        locked.mkdir(mode=0o500)
        with pytest.raises(PercussionGymError, match="not writable"):
            prepare_out_dir(locked)


def test_progress_without_a_terminal_prints_a_few_plain_lines():
    stream = io.StringIO()
    assert list(progress(range(95), 95, "work", stream=stream)) == list(range(95))
    lines = stream.getvalue().splitlines()
    assert len(lines) <= PLAIN_LINES and lines[-1].strip() == "work: 95/95"
    quiet = io.StringIO()
    assert list(progress([1, 2], 2, "work", enabled=False, stream=quiet)) == [1, 2] and quiet.getvalue() == ""


def test_an_out_folder_can_be_checked_without_creating_it(tmp_path):
    from percussion_gym.errors import PercussionGymError
    from percussion_gym.fileio import prepare_out_dir

    assert prepare_out_dir(tmp_path / "a" / "b", create=False) == tmp_path / "a" / "b"
    assert not (tmp_path / "a").exists()
    (tmp_path / "file").write_text("x")
    with pytest.raises(PercussionGymError, match="is an existing file"):
        prepare_out_dir(tmp_path / "file", create=False)
    with pytest.raises(PercussionGymError, match="is not a writable folder"):
        prepare_out_dir(tmp_path / "file" / "under", create=False)
