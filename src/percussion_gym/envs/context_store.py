"""An opt-in disk store of demonstration contexts, shared by processes and runs.

A context (the robot's GP, the target's renders, features and normalisers) costs 13–26 s
to build and about 50 MB to keep; a training run over a pool of performances builds one
per performance in every worker process, and again in the next run. With
``PERCUSSION_GYM_CONTEXT_CACHE=DIR`` each context is stored in DIR once built and loaded
by any later process that asks for the same one; the zero-action baselines played on it
are stored beside it, one file per baseline.

The file name hashes the context's key (demonstration content, every setting) together
with a fingerprint of what computes it: every source file of the package, the MJCF and
mesh assets the target is rendered from, the versions of numpy, scipy and MuJoCo, and the
BLAS thread settings (another thread count sums in another order, and the seeds' chaos
turns that into another target draw). A changed program never reads an old context.

Every entry is written once. The first process to ask for a key holds an exclusive
``flock`` on the key's lock file, builds and publishes the entry; a process that loses the
race waits for the winner's file and loads it, so that processes sharing a store get the
numbers of a serial build. The operating system releases a dead writer's lock, so exactly
one waiter takes over, and a lock file left empty or by another program is no lock at all.
A wait says whom it waits for (the host and process id the holder wrote into the lock
file) after ``WAIT_REPORT_S`` and ends with :class:`ContextStoreError` after
``WAIT_LIMIT_S``. On a network file system the lock is its server's (a host that died
holds it until the server's lease ends). A baseline is published by a hard link that
fails if the file exists (the first writer's stays). Off unless the variable is set: a
stored context is only as trustworthy as the folder it lies in (it is a pickle).
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import pickle
import socket
import time
import warnings
from functools import lru_cache
from pathlib import Path

from percussion_gym.errors import PercussionGymError

try:
    import fcntl
except ImportError:  # not POSIX: the store is refused when it is asked for
    fcntl = None

CACHE_VARIABLE = "PERCUSSION_GYM_CONTEXT_CACHE"
THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
WAIT_POLL_S = 0.2
WAIT_REPORT_S = 30.0  # a wait for another process's build says whom it waits for after this long
WAIT_LIMIT_S = 1800.0  # and gives up after this long (a context builds in 13-26 s, a long piece's in minutes)


class ContextStoreError(PercussionGymError):
    """The store cannot be used: a build held by another process for too long, or no file locks."""


def thread_settings() -> str:
    """The BLAS thread settings as they shape a float path: the variables and the cores."""
    return " ".join(f"{name}={os.environ.get(name, '')}" for name in THREAD_VARIABLES) + f" cores={os.cpu_count()}"


@lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """A hash of the package's source files, its assets and the numerical libraries' versions."""
    import numpy
    import scipy

    from percussion_gym.assets import assets_dir
    from percussion_gym.sim.ur3_model import import_mujoco

    mujoco = import_mujoco()

    h = hashlib.sha256(f"{numpy.__version__} {scipy.__version__} {mujoco.__version__}".encode())
    root = Path(__file__).resolve().parents[1]
    assets = assets_dir()
    files = [(root, p) for p in sorted(root.rglob("*.py"))]
    files += [(assets, p) for p in sorted(assets.rglob("*")) if p.is_file() and "__pycache__" not in p.parts]
    for base, path in files:
        h.update(str(path.relative_to(base)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def stored_path(key) -> Path | None:
    """Where the context of ``key`` is stored (None when the store is off)."""
    folder = os.environ.get(CACHE_VARIABLE)
    if not folder:
        return None
    digest = hashlib.sha256(repr(key).encode() + code_fingerprint().encode() + thread_settings().encode())
    return Path(folder) / f"context_{digest.hexdigest()[:32]}.pkl"


def load(path: Path | None):
    """The context stored at ``path``, or None (absent, or unreadable: warned, then rebuilt)."""
    if path is None or not path.is_file():
        return None
    try:
        with path.open("rb") as handle:
            return pickle.load(handle)
    except Exception as error:  # a truncated or foreign file: build it again
        warnings.warn(f"{path}: cannot load the stored context ({type(error).__name__}: {error}); rebuilding it",
                      stacklevel=2)
        return None


def _lock_path(path: Path) -> Path:
    return path.with_name(path.name + ".lock")


def _take_lock(lock: Path) -> int | None:
    """The descriptor of ``lock`` held by an exclusive ``flock`` (the holder's host and process id
    written into it), or None when another process holds it. A lock file unlinked by its
    finished holder after we opened it is not ours: None, and the caller looks again."""
    if fcntl is None:
        raise ContextStoreError(f"{CACHE_VARIABLE} needs POSIX file locks (fcntl), which this platform lacks")
    lock.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(lock, os.O_CREAT | os.O_RDWR, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        if os.fstat(fd).st_ino != os.stat(lock).st_ino:
            raise FileNotFoundError(lock)
    except (BlockingIOError, FileNotFoundError):
        os.close(fd)
        return None
    os.ftruncate(fd, 0)
    os.write(fd, f"{socket.gethostname()} {os.getpid()}\n".encode())
    return fd


def _release_lock(lock: Path, fd: int) -> None:
    """Unlink ``lock`` while still holding it (a waiter that locks the old file then sees it gone), then let go."""
    with contextlib.suppress(FileNotFoundError):
        lock.unlink()
    os.close(fd)


def lock_holder(lock: Path) -> str:
    """Who holds ``lock``, as its holder wrote it: "host HOST, process PID"."""
    try:
        host, pid = lock.read_text().split()
    except (OSError, ValueError):
        return "a process that has not written its name yet"
    return f"host {host}, process {pid}"


def load_or_build(path: Path | None, build):
    """The context stored at ``path``, else ``build()``'s, published once for every
    process: the lock's winner builds and stores it, the others wait and load the
    winner's file (module docstring). ``build`` alone when the store is off."""
    if path is None:
        return build()
    lock = _lock_path(path)
    start, reported = time.monotonic(), False
    while True:
        context = load(path)
        if context is not None:
            return context
        fd = _take_lock(lock)
        if fd is not None:
            try:
                context = load(path)  # published between our look and our lock
                if context is None:
                    context = build()
                    store(path, context)
                return context
            finally:
                _release_lock(lock, fd)
        waited = time.monotonic() - start
        if waited > WAIT_LIMIT_S:
            raise ContextStoreError(f"{lock}: still held by {lock_holder(lock)} after {waited:.0f} s, building the "
                                    f"context {path.name}; if that process no longer runs there, delete the lock file, "
                                    f"or unset {CACHE_VARIABLE} to build without the store")
        if not reported and waited > WAIT_REPORT_S:
            warnings.warn(f"{lock}: waiting for {lock_holder(lock)} to build the context {path.name} "
                          f"({waited:.0f} s so far; giving up after {WAIT_LIMIT_S:.0f} s)", stacklevel=2)
            reported = True
        time.sleep(WAIT_POLL_S)


def store(path: Path | None, context) -> None:
    """Write ``context`` to ``path`` atomically, without its baselines (they have their
    own files: :func:`store_baseline`); nothing when the store is off."""
    if path is None:
        return
    import dataclasses
    from collections import OrderedDict

    from percussion_gym.fileio import atomic_output

    bare = dataclasses.replace(context, baselines=OrderedDict(), stored_at=None)
    with atomic_output(path) as handle:
        pickle.dump(bare, handle, protocol=pickle.HIGHEST_PROTOCOL)


def baseline_path(context_path: Path, key) -> Path:
    """Where the baseline of ``key`` played on the context at ``context_path`` is stored."""
    digest = hashlib.sha256(repr(key).encode()).hexdigest()[:32]
    return context_path.with_suffix(".baselines") / f"baseline_{digest}.pkl"


def load_baseline(context_path: Path | None, key):
    """The stored baseline of ``key`` on that context, or None (off, absent, unreadable)."""
    if context_path is None:
        return None
    path = baseline_path(context_path, key)
    if not path.is_file():
        return None
    try:
        with path.open("rb") as handle:
            return pickle.load(handle)
    except Exception as error:
        warnings.warn(f"{path}: cannot load the stored baseline ({type(error).__name__}: {error}); playing it again",
                      stacklevel=2)
        return None


def store_baseline(context_path: Path | None, key, baseline):
    """Publish ``baseline`` once: written beside, then hard-linked into place, which fails
    when another process published it first; returns the stored one (the first writer's),
    or ``baseline`` itself when the store is off."""
    if context_path is None:
        return baseline
    import tempfile

    path = baseline_path(context_path, key)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as handle:
            pickle.dump(baseline, handle, protocol=pickle.HIGHEST_PROTOCOL)
        os.chmod(tmp, 0o644)
        os.link(tmp, path)
    except FileExistsError:
        return load_baseline(context_path, key) or baseline
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
    return baseline
