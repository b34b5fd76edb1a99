"""An opt-in disk store of demonstration contexts, shared by processes and runs.

A context (the robot's GP, the target's renders, features and normalisers, the zero-action
baselines played so far) costs 13–26 s to build and about 50 MB to keep; a training run
over a pool of performances builds one per performance in every worker process, and
again in the next run. With ``PERCUSSION_GYM_CONTEXT_CACHE=DIR`` each context is stored
in DIR once built (and again when new baselines were played) and loaded by any later
process that asks for the same one.

The file name hashes the context's key (demonstration content, every setting) together
with a fingerprint of the code that computes it (every source file of the package and
the versions of numpy, scipy and MuJoCo), so that a changed program never reads an old
context. Off unless the variable is set: a stored context is only as trustworthy as the
folder it lies in (it is a pickle).
"""

from __future__ import annotations

import hashlib
import os
import pickle
import warnings
from functools import lru_cache
from pathlib import Path

CACHE_VARIABLE = "PERCUSSION_GYM_CONTEXT_CACHE"


@lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """A hash of the package's source files and the numerical libraries' versions."""
    import numpy
    import scipy

    from percussion_gym.sim.ur3_model import import_mujoco

    mujoco = import_mujoco()

    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256(f"{numpy.__version__} {scipy.__version__} {mujoco.__version__}".encode())
    for path in sorted(root.rglob("*.py")):
        h.update(str(path.relative_to(root)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def stored_path(key) -> Path | None:
    """Where the context of ``key`` is stored (None when the store is off)."""
    folder = os.environ.get(CACHE_VARIABLE)
    if not folder:
        return None
    digest = hashlib.sha256(repr(key).encode() + code_fingerprint().encode()).hexdigest()[:32]
    return Path(folder) / f"context_{digest}.pkl"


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


def store(path: Path | None, context) -> None:
    """Write ``context`` to ``path`` atomically (nothing when the store is off)."""
    if path is None:
        return
    from percussion_gym.fileio import atomic_output

    with atomic_output(path) as handle:
        pickle.dump(context, handle, protocol=pickle.HIGHEST_PROTOCOL)
