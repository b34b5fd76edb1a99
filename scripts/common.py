"""Helpers shared by the benchmark and reproduction scripts."""

from __future__ import annotations

import statistics
import time
from pathlib import Path
from typing import Callable


def median_time(fn: Callable[[], object], repeat: int) -> float:
    """Median wall time of ``fn()`` in seconds over ``repeat`` calls (one warm-up first)."""
    fn()
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def zero_action_program(style: str):
    """(context, program) of the newest window env's zero-action program of ``builtin:style``
    (its target, robot GP, placement and limits; seed state 0): a reference for the physics
    benchmarks and the sound-equivalence test."""
    from percussion_gym.demo.loading import load_demonstration
    from percussion_gym.envs.performance import demo_context
    from percussion_gym.envs.program import play
    from percussion_gym.envs.versions import NEWEST

    context = demo_context(load_demonstration(f"builtin:{style}"), **NEWEST.context_kwargs())
    program, _ = play(context, NEWEST.robot_model(), context.gp, 0, **NEWEST.play_kwargs())
    return context, program


def write_document(out: str | None, text: str) -> None:
    """Print ``text``; with ``out``, also write it as that whole file (a results page)."""
    if out:
        Path(out).write_text(text)
    print(text)


def write_section(out: str | None, heading: str, text: str) -> None:
    """Print ``text``; with ``out``, also replace its section in that markdown file."""
    print(text)
    if out:
        replace_section(Path(out), heading, text)


def replace_section(path: Path, heading: str, text: str) -> None:
    """Replace the markdown section that starts with ``heading`` (up to the next
    ``## `` heading) by ``text``, or append it; other sections stay as they are."""
    old = path.read_text() if path.exists() else "# Benchmarks\n\nLatest figures; each section names the command that produced it.\n\n"
    lines = old.splitlines()
    start = next((i for i, line in enumerate(lines) if line.startswith(heading)), None)
    if start is None:
        new = old.rstrip("\n") + "\n\n" + text.rstrip("\n") + "\n"
    else:
        stop = next((i for i in range(start + 1, len(lines)) if lines[i].startswith("## ")), len(lines))
        new = "\n".join(lines[:start] + text.rstrip("\n").splitlines() + [""] + lines[stop:]).rstrip("\n") + "\n"
    path.write_text(new)
