"""The report shared by evaluate.py and cmaes.py: its JSON shape with the run's provenance,
and its plain-text table."""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np


def provenance() -> dict[str, Any]:
    """What a chaotic figure depends on besides its seeds: the checkout's commit (with
    ``+dirty`` for uncommitted changes; None outside a git checkout), the BLAS/OpenMP
    thread settings (None: the library's default, all cores), the library versions
    and the platform, so that a rerun can say whether it ran the same float path."""
    import mujoco
    import scipy

    def git(*args: str) -> str | None:
        try:
            done = subprocess.run(["git", *args], cwd=Path(__file__).resolve().parent, capture_output=True, text=True,
                                  timeout=10)
        except (OSError, subprocess.SubprocessError):
            return None
        return done.stdout.strip() if done.returncode == 0 else None

    commit = git("rev-parse", "--short", "HEAD")
    if commit and git("status", "--porcelain", "--untracked-files=no"):
        commit += "+dirty"
    return {
        "commit": commit,
        "blas_threads": {name: os.environ.get(name) for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")},
        "versions": {"python": sys.version.split()[0], "numpy": np.__version__, "scipy": scipy.__version__,
                     "mujoco": mujoco.__version__, "gymnasium": gym.__version__},
        "platform": platform.platform(),
    }


def report(env_id: str, env_kwargs: dict[str, Any], episodes: int, policies: dict[str, dict],
           split: str | None = None, seed_states: Sequence[int] | None = None,
           target_seeds: Sequence[int] | None = None) -> dict:
    """The JSON shape shared by evaluate.py and cmaes.py (``target_seeds``: the target
    draws the states were spread over; absent when every state heard the env's own;
    ``provenance``: :func:`provenance`)."""
    out = {"env_id": env_id, "env_kwargs": env_kwargs, "episodes": episodes}
    if split is not None:
        out["split"] = split
    if seed_states is not None:
        out["seed_states"] = [int(s) for s in seed_states]
    if target_seeds is not None:
        out["target_seeds"] = [int(t) for t in target_seeds]
    out["policies"] = policies
    out["provenance"] = provenance()
    return out


def _fmt(value: float | None, digits: int = 4) -> str:
    return "nan" if value is None else f"{value:.{digits}f}"


def _fmt_g(p: dict, key: str) -> str:
    """G, with its 95 % interval when the report has one."""
    if key not in p:
        return "-"
    ci = p.get(f"{key}_ci95")
    return _fmt(p[key], 3) + ("" if not ci else f" [{ci[0]:.2f}, {ci[1]:.2f}]")


def format_table(result: dict) -> str:
    """A plain-text table: policy, similarity ± std, baseline, ceiling, G [95 % CI], env steps."""
    header = ("policy", "similarity", "baseline", "ceiling", "G", "env steps", "G whole clip")
    rows = [header]
    for name, p in result["policies"].items():
        rows.append((
            name,
            f"{p['similarity']:.4f} ± {p['similarity_std']:.4f}",
            _fmt(p["baseline_similarity"]),
            _fmt(p["ceiling_similarity"]),
            _fmt_g(p, "gap_closure"),
            str(p["env_steps"]),
            _fmt_g(p, "clip_gap_closure"),
        ))
    widths = [max(len(r[i]) for r in rows) for i in range(len(header))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths)) for r in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    notes = {p["gap_closure_note"] for p in result["policies"].values() if "gap_closure_note" in p}
    notes |= {f"{name} saturates the motors more often than the zero action"
              for name, p in result["policies"].items() if p.get("saturates_more_than_zero")}
    lines += [f"note: {n}" for n in sorted(notes)]
    title = f"{result['env_id']}  {result['env_kwargs']}  episodes={result['episodes']}"
    if "split" in result:
        title += f"  split={result['split']} ({len(set(result.get('seed_states', [])))} distinct seed states)"
    if "target_seeds" in result:
        title += f"  over {len(result['target_seeds'])} target draws"
    return "\n".join([title, *lines])


def emit(result: dict, as_json: bool) -> None:
    """Print the JSON report (stdout) or the table (stdout); with JSON the table goes to stderr."""
    if as_json:
        print(format_table(result), file=sys.stderr)
        print(json.dumps(result, indent=2))
    else:
        print(format_table(result))
