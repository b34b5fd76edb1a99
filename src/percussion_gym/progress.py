"""Progress of long work: a bar on a terminal (tqdm, when installed), plain lines otherwise."""

from __future__ import annotations

import sys
from collections.abc import Iterable, Iterator
from typing import TypeVar

T = TypeVar("T")
PLAIN_LINES = 10  # lines per task without a terminal


def progress(items: Iterable[T], total: int, description: str, *, enabled: bool = True, stream=None) -> Iterator[T]:
    """Yield ``items``, showing how many of ``total`` are done: a tqdm bar when ``stream``
    (default stderr) is a terminal and tqdm is installed, else a line per item
    (``description: k/total``, at most about ``PLAIN_LINES`` of them) that a log file keeps
    readable. Nothing when not ``enabled``."""
    stream = stream or sys.stderr
    if not enabled:
        yield from items
        return
    if stream.isatty():
        try:
            from tqdm import tqdm
        except ImportError:
            pass
        else:
            yield from tqdm(items, total=total, desc=description, file=stream, leave=False)
            return
    every = max(1, -(-total // PLAIN_LINES))
    for k, item in enumerate(items, 1):
        yield item
        if k % every == 0 or k == total:
            print(f"  {description}: {k}/{total}", file=stream, flush=True)
