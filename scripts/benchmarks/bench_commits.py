"""Window steps per second of env ids from two source trees, side by side (issue #37's
ratio: the newest window env against v6 at commit 96f7392).

Each side runs in its own process, with its tree first on ``PYTHONPATH`` (another commit's
tree is exported by ``git archive`` into a temporary folder; the working tree is used as it
is). Both build their env and play one warm-up step (context and baselines), then take
turns: one side plays ``--block`` window steps of small random actions (uniform in ±0.3 of
the action space, as bench_versions.py; an episode that ends is reset) while the other
waits, so that the shared machine's drift falls on both alike. A side's figure is the
median over its blocks of the time per step; the ratio is their quotient. One BLAS thread.

Run:  .venv/bin/python scripts/benchmarks/bench_commits.py --base 96f7392 --base-id PercussionGym/CaxixiRefine-v6
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

CHILD = r"""
import json, sys, time, warnings
import numpy as np
import gymnasium as gym
import percussion_gym
from percussion_gym.envs import WINDOW_ID
env_id = sys.argv[1] if sys.argv[1] != "newest" else WINDOW_ID
with warnings.catch_warnings():
    warnings.simplefilter("ignore", DeprecationWarning)
    env = gym.make(env_id, demo=sys.argv[2], disable_env_checker=True)
rng = np.random.default_rng(0)
episode = 0
env.reset(seed=episode)
env.step(np.zeros(env.action_space.shape, np.float32))
print(json.dumps({"id": env_id, "ready": True}), flush=True)
for line in sys.stdin:
    n = int(line)
    if n <= 0:
        break
    start = time.perf_counter()
    for _ in range(n):
        action = rng.uniform(-0.3, 0.3, env.action_space.shape).astype(np.float32)
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            episode += 1
            env.reset(seed=episode)
    print(json.dumps({"s_per_step": (time.perf_counter() - start) / n}), flush=True)
"""


def _tree(commit: str | None, scratch: Path) -> Path:
    """The source tree of ``commit`` (exported) or the working tree (None)."""
    if commit is None:
        return ROOT
    out = scratch / commit
    out.mkdir()
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", commit], check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(out)], input=archive, check=True)
    return out


def _start(tree: Path, env_id: str, demo: str) -> subprocess.Popen:
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", PERCUSSION_GYM_WORKERS="1",
               PYTHONPATH=f"{tree / 'src'}{os.pathsep}{tree}")
    return subprocess.Popen([sys.executable, "-c", CHILD, env_id, demo], cwd=tree, env=env, text=True,
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE)


def _ask(child: subprocess.Popen, n: int) -> dict:
    child.stdin.write(f"{n}\n")
    child.stdin.flush()
    line = child.stdout.readline()
    if not line:
        raise RuntimeError(f"a benchmark process ended early (exit {child.wait()})")
    return json.loads(line)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--base", default="96f7392", help="commit of the base side")
    parser.add_argument("--base-id", default="PercussionGym/CaxixiRefine-v6")
    parser.add_argument("--new", default=None, help="commit of the new side (default: the working tree)")
    parser.add_argument("--new-id", default="newest", help="env id of the new side (default: its newest window id)")
    parser.add_argument("--demo", default="builtin:samba")
    parser.add_argument("--blocks", type=int, default=8)
    parser.add_argument("--block", type=int, default=10, help="window steps per block")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as scratch:
        sides = {"base": (_tree(args.base, Path(scratch)), args.base_id), "new": (_tree(args.new, Path(scratch)), args.new_id)}
        children = {name: _start(tree, env_id, args.demo) for name, (tree, env_id) in sides.items()}
        try:
            ids = {name: json.loads(child.stdout.readline())["id"] for name, child in children.items()}
            times = {name: [] for name in children}
            for _ in range(args.blocks):
                for name, child in children.items():
                    times[name].append(_ask(child, args.block)["s_per_step"])
        finally:
            for child in children.values():
                if child.poll() is None:
                    child.stdin.write("0\n")
                    child.stdin.close()
                    child.wait(timeout=60)
    median = {name: statistics.median(values) for name, values in times.items()}
    print(f"`{args.demo}`, {args.blocks} blocks of {args.block} window steps each side, taking turns; one BLAS thread.")
    print("| side | tree | env id | ms per window step (median of blocks) | steps/s |")
    print("|---|---|---|---:|---:|")
    for name in sides:
        label = (args.base if name == "base" else args.new) or "working tree"
        print(f"| {name} | {label} | {ids[name]} | {1e3 * median[name]:.1f} | {1 / median[name]:.1f} |")
    print(f"\nnew / base steps per second: **{median['base'] / median['new']:.2f}×** (same run).")
    return 0


if __name__ == "__main__":
    sys.exit(main())
